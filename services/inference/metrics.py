"""Prometheus metrics of one app instance (own CollectorRegistry, so several apps can coexist)."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

STAGES = ("decode", "preprocess", "inference", "postprocess", "total")
_BUCKETS = (0.001, 0.0025, 0.005, 0.01, 0.02, 0.03, 0.05, 0.075, 0.1, 0.15, 0.25, 0.5, 1.0, 2.5, 5.0)


class Metrics:
    def __init__(self):
        self.registry = CollectorRegistry()
        r = self.registry
        self.requests = Counter("fsg_http_requests", "HTTP requests by route, method and status",
                                ["route", "method", "status"], registry=r)
        self.request_seconds = Histogram("fsg_http_request_duration_seconds", "HTTP request latency",
                                         ["route"], buckets=_BUCKETS, registry=r)
        self.stage_seconds = Histogram("fsg_grasp_stage_seconds", "POST /grasp latency per pipeline stage",
                                       ["stage"], buckets=_BUCKETS, registry=r)
        self.inference_seconds = Histogram("fsg_model_inference_seconds",
                                           "onnxruntime session run time by model, execution provider, precision",
                                           ["model", "provider", "precision"], buckets=_BUCKETS, registry=r)
        self.in_flight = Gauge("fsg_http_requests_in_flight", "HTTP requests being served", registry=r)
        self.queue_depth = Gauge("fsg_grasp_queue_depth", "grasp requests admitted (running + waiting)",
                                 registry=r)
        self.rejected = Counter("fsg_grasp_rejected", "grasp requests refused with 503 (queue full)", registry=r)
        self.grasps = Counter("fsg_grasps_returned", "grasps returned", ["model"], registry=r)
        self.plans = Counter("fsg_plans_published", "grasp plans published on Zenoh", registry=r)
        self.models_ready = Gauge("fsg_models_ready", "1 when all models are loaded and warm", registry=r)

    def observe_timings(self, model: str, timings_ms: dict[str, float], provider: str, precision: str) -> None:
        for stage in STAGES:
            if stage in timings_ms:
                self.stage_seconds.labels(stage).observe(timings_ms[stage] / 1000.0)
        if "inference" in timings_ms:
            self.inference_seconds.labels(model, provider, precision).observe(timings_ms["inference"] / 1000.0)

    def render(self) -> tuple[bytes, str]:
        return generate_latest(self.registry), CONTENT_TYPE_LATEST
