"""FastAPI application: POST /grasp (+ /v1/grasp), /healthz, /readyz, /metrics, /v1/models.

`create_app(settings=None)` builds an independent app (own metrics registry, model registry,
worker pool); uvicorn: `uvicorn --factory fsg_inference.app:create_app`. Models load and warm up
in a background thread at start-up (/readyz turns 200 when done). The CPU work of a request
(decoding, pre-processing, inference, post-processing) runs in a bounded worker pool so the event
loop stays free; at most `workers + queue_size` requests are admitted, the next get 503 with
Retry-After. Every error is `{"error": {"code", "message", "field"}}`.
"""

from __future__ import annotations

import asyncio
import contextvars
import functools
import hmac
import json
import logging
import re
import threading
import time
import uuid
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager
from typing import Literal

import fsg
import numpy as np
from fastapi import FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from fsg.schemas import CameraInfo, ErrorResponse, GraspResponse
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import ClientDisconnect

from .errors import ApiError
from .logs import request_id_var, setup_logging
from .metrics import Metrics
from .models import ModelRegistry
from .pipeline import GraspRequest, TemporalFilters, run_grasp
from .publisher import PlanPublisher
from .settings import Settings
from .upload import check_content_length, check_content_type, read_parts

log = logging.getLogger("fsg_inference")
ModelName = Literal["fsg", "ggcnn2-rgbd", "ggcnn2-depth"]
_ID = re.compile(r"^[A-Za-z0-9_.\-]{1,128}$")
OPEN_PATHS = {"/healthz", "/readyz", "/metrics", "/openapi.json", "/docs", "/docs/oauth2-redirect", "/redoc"}
KNOWN_ROUTES = {"/grasp", "/v1/grasp", "/healthz", "/readyz", "/metrics", "/v1/models", "/openapi.json", "/docs"}


class ServiceState:
    """Everything one app instance owns."""

    def __init__(self, settings: Settings):
        self.settings = settings
        self.metrics = Metrics()
        self.registry = ModelRegistry(settings.models_dir, settings.models, settings.intra_op_threads,
                                      settings.verify_sha256, settings.warmup_runs, settings.provider,
                                      settings.precision, settings.openvino_device, settings.openvino_streams)
        self.filters = TemporalFilters(settings.max_streams)
        self.pool: ThreadPoolExecutor | None = None
        self.publisher: PlanPublisher | None = None
        self.admitted = 0
        self._loader: threading.Thread | None = None

    def start(self) -> None:
        s = self.settings
        self.pool = ThreadPoolExecutor(max_workers=s.workers, thread_name_prefix="fsg-grasp")

        def load():
            self.registry.load_all()
            self.metrics.models_ready.set(1 if self.registry.ready else 0)

        self._loader = threading.Thread(target=load, name="fsg-model-loader", daemon=True)
        self._loader.start()
        if s.execute_enabled:
            self.publisher = PlanPublisher(s.cell, s.zenoh_mode, s.zenoh_connect, s.zenoh_listen,
                                           s.zenoh_multicast_scouting)
            self.publisher.open()

    def stop(self) -> None:
        if self._loader is not None:
            self._loader.join(timeout=60)
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
        if self.publisher is not None:
            self.publisher.close()
        self.registry.close()

    def readiness(self) -> dict:
        reg = self.registry
        zen = {"enabled": self.settings.execute_enabled,
               "connected": bool(self.publisher and self.publisher.connected),
               "error": self.publisher.error if self.publisher else None}
        ready = reg.ready and (not zen["enabled"] or zen["connected"])
        return {"ready": ready, "models_loaded": reg.loaded.is_set(),
                "models": {n: {"warm": m.warm, "version": m.card.version, "provider": m.provider,
                               "precision": m.precision} for n, m in reg.models.items()},
                "model_errors": reg.errors, "zenoh": zen}


class ServiceMiddleware:
    """Request id, API key, in-flight gauge, request metrics and one JSON access-log line."""

    def __init__(self, app, state: ServiceState):
        self.app = app
        self.state = state

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        st = self.state
        headers = dict(scope.get("headers") or [])
        rid = headers.get(b"x-request-id", b"").decode("latin-1")
        if not _ID.match(rid):
            rid = uuid.uuid4().hex
        scope.setdefault("state", {})["request_id"] = rid
        token = request_id_var.set(rid)
        path = scope.get("path", "")
        route = path if path in KNOWN_ROUTES else "other"
        status = {"code": 500}
        t0 = time.perf_counter()

        async def send_wrapper(message):
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
                message.setdefault("headers", [])
                message["headers"] = list(message["headers"]) + [(b"x-request-id", rid.encode())]
            await send(message)

        st.metrics.in_flight.inc()
        try:
            key = st.settings.api_key
            if key and path not in OPEN_PATHS:
                given = headers.get(b"x-api-key", b"")
                if not hmac.compare_digest(given, key.encode()):
                    err = ApiError(401, "unauthorized", "missing or wrong API key (header X-API-Key)", "X-API-Key")
                    resp = JSONResponse(err.body(), status_code=401, headers={"WWW-Authenticate": "ApiKey"})
                    return await resp(scope, receive, send_wrapper)
            await self.app(scope, receive, send_wrapper)
        finally:
            dt = time.perf_counter() - t0
            st.metrics.in_flight.dec()
            st.metrics.requests.labels(route, scope.get("method", ""), str(status["code"])).inc()
            st.metrics.request_seconds.labels(route).observe(dt)
            if route != "/metrics":
                log.info("request", extra={"method": scope.get("method"), "path": path, "status": status["code"],
                                           "duration_ms": round(dt * 1e3, 2)})
            request_id_var.reset(token)


def _error(exc: ApiError) -> JSONResponse:
    return JSONResponse(exc.body(), status_code=exc.status, headers=exc.headers or None)


def _field_of(loc) -> str | None:
    parts = [str(p) for p in loc if p not in ("query", "body", "path", "header")]
    return ".".join(parts) or None


_ERR = {"model": ErrorResponse}
_GRASP_RESPONSES = {
    200: {"model": GraspResponse, "description": "ranked grasps"},
    400: {**_ERR, "description": "malformed request"},
    401: {**_ERR, "description": "API key missing or wrong"},
    413: {**_ERR, "description": "upload or image too large"},
    415: {**_ERR, "description": "not multipart/form-data"},
    422: {**_ERR, "description": "invalid field (named in error.field)"},
    503: {**_ERR, "description": "not ready or queue full (Retry-After)"},
}
def _camera_schema() -> dict:
    sch = CameraInfo.model_json_schema()
    sch["properties"]["schema_version"] = {"const": fsg.SCHEMA_VERSION, "default": fsg.SCHEMA_VERSION}
    return sch


_GRASP_BODY = {
    "requestBody": {
        "required": True,
        "content": {"multipart/form-data": {
            "schema": {
                "type": "object", "required": ["rgb", "depth", "camera"],
                "properties": {
                    "rgb": {"type": "string", "format": "binary", "description": "PNG or JPEG, 8-bit RGB"},
                    "depth": {"type": "string", "format": "binary",
                              "description": "16-bit PNG (units x camera.depth_scale m) or .npy float32 metres; "
                                             "0 / NaN invalid; same size as rgb"},
                    "camera": {**_camera_schema(),
                               "description": 'JSON: {"fx", "fy", "cx", "cy", "depth_scale", '
                                              '"T_world_camera" (4x4 row-major, optional), '
                                              '"table_plane" ([a, b, c, d] camera frame, optional)}'},
                },
            },
            "encoding": {"camera": {"contentType": "application/json"},
                         "rgb": {"contentType": "image/png, image/jpeg"},
                         "depth": {"contentType": "image/png, application/octet-stream"}},
        }},
    }
}


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    setup_logging(settings.log_level, settings.log_json)
    state = ServiceState(settings)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        state.start()
        try:
            yield
        finally:
            state.stop()

    app = FastAPI(title="FSG inference service", version=fsg.__version__, lifespan=lifespan,
                  description="Grasp detection for fuzzy-depth objects (FSG). Errors: "
                              '{"error": {"code", "message", "field"}}.')
    app.state.fsg = state
    app.add_middleware(ServiceMiddleware, state=state)

    @app.exception_handler(ApiError)
    async def _api_error(request: Request, exc: ApiError):
        return _error(exc)

    @app.exception_handler(RequestValidationError)
    async def _validation(request: Request, exc: RequestValidationError):
        errs = exc.errors()
        e = errs[0] if errs else {}
        field = _field_of(e.get("loc", ()))
        msg = f"{field}: {e.get('msg', 'invalid value')}" if field else e.get("msg", "invalid request")
        return _error(ApiError(422, "invalid_parameter", msg, field))

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        code = {404: "not_found", 405: "method_not_allowed"}.get(exc.status_code, "http_error")
        return _error(ApiError(exc.status_code, code, str(exc.detail), None,
                               dict(exc.headers) if exc.headers else None))

    @app.exception_handler(Exception)
    async def _internal(request: Request, exc: Exception):
        log.exception("internal error")
        return _error(ApiError(500, "internal", f"internal error ({type(exc).__name__})", None))

    async def grasp(
        request: Request,
        top_k: int = Query(5, ge=1, le=50, description="number of ranked grasps (1..50)"),
        model: ModelName = Query(settings.default_model,
                                 description="model: fsg, ggcnn2-rgbd or ggcnn2-depth (served ones: /v1/models)"),
        roi: str | None = Query(None, max_length=40,
                                description="'x0,y0': top-left of the 300x300 crop in the image; default centred"),
        overlay: bool = Query(False, description="return a PNG (base64) of the RGB with the grasps drawn"),
        execute: bool = Query(False, description="publish the top grasp as a GraspPlan on Zenoh fsg/<cell>/plans"),
        stream: str | None = Query(None, max_length=128, pattern=r"^[A-Za-z0-9_.\-]+$",
                                   description="stream id: enables the per-stream temporal depth filter"),
    ):
        t_start = time.perf_counter()
        s = state.settings
        reg = state.registry
        if not reg.loaded.is_set():
            raise ApiError(503, "not_ready", "models are still loading", None, {"Retry-After": str(s.retry_after_s)})
        lm = reg.get(model)
        if lm is None:
            avail = ", ".join(sorted(reg.models)) or "none"
            raise ApiError(422, "unknown_model", f"model: {model[:64]!r} is not served here (available: {avail})",
                           "model")
        if execute:
            if not s.execute_enabled:
                raise ApiError(422, "execute_disabled", "execute: publishing plans is disabled on this service",
                               "execute")
            if state.publisher is None or not state.publisher.connected:
                raise ApiError(503, "zenoh_unavailable", "execute: the Zenoh session is not connected", "execute",
                               {"Retry-After": str(s.retry_after_s)})
        boundary = check_content_type(request.headers.get("content-type"))
        check_content_length(request.headers.get("content-length"), s.max_upload_bytes)
        if state.admitted >= s.workers + s.queue_size:
            state.metrics.rejected.inc()
            raise ApiError(503, "overloaded", f"server busy: {state.admitted} requests queued", None,
                           {"Retry-After": str(s.retry_after_s)})
        state.admitted += 1
        state.metrics.queue_depth.set(state.admitted)
        try:
            try:
                parts = await read_parts(request.stream(), boundary, s.max_upload_bytes)
            except ClientDisconnect:
                raise ApiError(400, "client_disconnected", "body: the client went away during the upload",
                               "body") from None
            for name in ("rgb", "depth", "camera"):
                if name not in parts:
                    raise ApiError(422, "missing_part", f"{name}: multipart part is missing", name)
                if not parts[name].data:
                    raise ApiError(422, "empty_part", f"{name}: multipart part is empty", name)
            req = GraspRequest(parts["rgb"].data, parts["depth"].data, parts["camera"].data, top_k, roi,
                               overlay, execute, stream)
            rid = request.scope.get("state", {}).get("request_id") or uuid.uuid4().hex
            work = functools.partial(_work, state, req, lm, rid, t_start)
            ctx = contextvars.copy_context()
            result = await asyncio.get_running_loop().run_in_executor(state.pool, ctx.run, work)
        finally:
            state.admitted -= 1
            state.metrics.queue_depth.set(state.admitted)
        state.metrics.observe_timings(lm.card.name, result.timings_ms, lm.provider, lm.precision)
        state.metrics.grasps.labels(lm.card.name).inc(len(result.body["grasps"]))
        if result.plan is not None:
            state.metrics.plans.inc()
        return Response(json.dumps(result.body).encode(), media_type="application/json")

    for path, op in (("/v1/grasp", "grasp_v1"), ("/grasp", "grasp")):
        app.add_api_route(path, grasp, methods=["POST"], operation_id=op, responses=_GRASP_RESPONSES,
                          openapi_extra=_GRASP_BODY, summary="ranked grasps of one RGB-D frame",
                          response_model=None)

    @app.get("/healthz", summary="liveness")
    async def healthz():
        return {"status": "ok"}

    @app.get("/readyz", summary="readiness: models loaded and warm; Zenoh connected when execute is enabled",
             responses={503: {"description": "not ready"}})
    async def readyz():
        r = state.readiness()
        state.metrics.models_ready.set(1 if state.registry.ready else 0)
        return JSONResponse(r, status_code=200 if r["ready"] else 503)

    @app.get("/metrics", summary="Prometheus metrics")
    async def metrics():
        data, ctype = state.metrics.render()
        return Response(data, media_type=ctype)

    @app.get("/v1/models", summary="model cards of the served models")
    async def models():
        return {"models": [{**m.card.raw, "name": m.card.name, "version": m.card.version,
                            "sha256": m.card.sha256, "warm": m.warm, "provider": m.provider,
                            "precision": m.precision} for m in state.registry.models.values()],
                "errors": state.registry.errors}

    return app


def _work(state: ServiceState, req: GraspRequest, lm, rid: str, t_start: float):
    """Worker-thread part of a request: the pipeline, then the Zenoh publish of the plan."""
    s = state.settings
    try:
        with np.errstate(all="ignore"):
            result = run_grasp(req, lm, request_id=rid, max_pixels=s.max_pixels,
                               max_camera_bytes=s.max_camera_json_bytes, filters=state.filters, cell=s.cell,
                               t_start=t_start)
    except ArithmeticError as exc:  # overflow / division by zero from extreme (but schema-valid) numbers
        raise ApiError(422, "numeric_error", f"camera: values lead to a numeric error ({exc})", "camera") from None
    if result.plan is not None:
        try:
            state.publisher.publish(result.plan)
        except Exception as exc:  # noqa: BLE001
            raise ApiError(503, "zenoh_unavailable", f"execute: publishing the plan failed: {exc}", "execute",
                           {"Retry-After": str(s.retry_after_s)}) from None
        log.info("plan published", extra={"job_id": result.plan.job_id, "key": state.publisher.key})
    return result
