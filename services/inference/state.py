"""What one app instance owns (`ServiceState`): settings, metrics, the model registry, the temporal
filters, the worker pool, the Zenoh session (the plan publisher's) and the grasp queryable on it;
started and stopped by the app's lifespan. Handlers reach it through fsg_inference.deps."""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

from .auth import Auth
from .metrics import Metrics
from .model_registry import ModelRegistry
from .pipeline import TemporalFilters
from .publisher import PlanPublisher
from .settings import Settings


class ServiceState:
    """Everything one app instance owns."""

    def __init__(self, settings: Settings):
        self.settings = settings
        self.metrics = Metrics()
        self.auth = Auth(settings)
        self.registry = ModelRegistry(settings.models_dir, settings.models, settings.intra_op_threads,
                                      settings.verify_sha256, settings.warmup_runs, settings.provider,
                                      settings.precision, settings.openvino_device, settings.openvino_streams)
        self.filters = TemporalFilters(settings.max_streams, int(settings.stream_state_mb * 2**20))
        self.pool: ThreadPoolExecutor | None = None
        self.publisher: PlanPublisher | None = None
        self.grasp_queryable = None  # fsg_inference.zenoh_grasp.GraspQueryable (FSG_GRASP_QUERYABLE)
        self.admitted = 0  # requests holding a queue slot (body read, waiting for or in the pool)
        self.uploading = 0  # bodies being read (no slot yet)
        self._loader: threading.Thread | None = None

    def start(self) -> None:
        s = self.settings
        self.pool = ThreadPoolExecutor(max_workers=s.workers, thread_name_prefix="fsg-grasp")

        def load():
            self.registry.load_all()
            self.metrics.models_ready.set(1 if self.registry.ready else 0)

        self._loader = threading.Thread(target=load, name="fsg-model-loader", daemon=True)
        self._loader.start()
        if s.execute_enabled or s.grasp_queryable:  # one Zenoh session: the plans and the grasp queryable
            self.publisher = PlanPublisher(s.cell, s.zenoh_mode, s.zenoh_connect, s.zenoh_listen,
                                           s.zenoh_multicast_scouting, s.zenoh_config)
            if s.grasp_queryable:
                from .zenoh_grasp import GraspQueryable

                self.grasp_queryable = GraspQueryable(self)
                self.publisher.on_open(self.grasp_queryable.declare)
            self.publisher.open()

    def stop(self) -> None:
        if self._loader is not None:
            self._loader.join(timeout=60)
        if self.grasp_queryable is not None:  # no new queries; the ones in hand answered first
            self.grasp_queryable.close()
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
        if self.publisher is not None:
            self.publisher.close()
        self.registry.close()

    def readiness(self, detail: bool = True) -> dict:
        """Ready or not and why. `detail` False (a caller without a key where keys are set): states
        only, each internal error message replaced by "error"."""
        reg = self.registry
        err = self.publisher.error if self.publisher else None
        zen = {"enabled": self.settings.execute_enabled,
               "connected": bool(self.publisher and self.publisher.connected),
               "error": err if detail or err is None else "error",
               "executors_alive": len(self.publisher.executors_alive) if self.publisher else 0}
        ready = reg.ready and (not zen["enabled"] or zen["connected"])
        return {"ready": ready, "models_loaded": reg.loaded.is_set(),
                "models": {n: {"warm": m.warm, "version": m.card.version, "provider": m.provider,
                               "precision": m.precision} for n, m in reg.models.items()},
                "model_errors": reg.errors if detail else {n: "error" for n in reg.errors}, "zenoh": zen}
