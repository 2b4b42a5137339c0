"""POST /grasp (and /v1/grasp): one RGB-D upload -> the ranked grasps (fsg.schemas.GraspResponse),
with execute=true the top grasp published as a GraspPlan on Zenoh (docs/architecture.md follows
one such request from the upload to the executor's final status event).

The handler checks the request (model served, execute possible, content type and length), reads
the multipart parts (whole within FSG_BODY_TIMEOUT_S, else 408, without holding a queue slot), then
takes a queue slot (or 503) and runs the pipeline (fsg_inference.pipeline) in the worker
pool so the event loop stays free. The answer is the pydantic model's dump as JSON.
"""

from __future__ import annotations

import asyncio
import contextvars
import functools
import logging
import time
import uuid
from typing import Literal

import fsg
import numpy as np
from fastapi import APIRouter, Query, Request
from fastapi.responses import Response
from fsg import keys
from fsg.schemas import CameraInfo, ErrorResponse, GraspResponse
from starlette.requests import ClientDisconnect

from ..deps import StateDep
from ..errors import ApiError
from ..pipeline import GraspRequest, GraspResult, run_grasp
from ..settings import Settings
from ..state import ServiceState
from ..upload import check_content_length, check_content_type, read_parts

log = logging.getLogger("fsg_inference")
ModelName = Literal["fsg", "ggcnn2-rgbd", "ggcnn2-depth"]

_ERR = {"model": ErrorResponse}
RESPONSES = {
    200: {"model": GraspResponse, "description": "ranked grasps"},
    400: {**_ERR, "description": "malformed request"},
    401: {**_ERR, "description": "API key missing or wrong"},
    403: {**_ERR, "description": "the API key lacks the scope (execute=true needs `execute`)"},
    408: {**_ERR, "description": "the body did not arrive within FSG_BODY_TIMEOUT_S"},
    413: {**_ERR, "description": "upload or image too large"},
    415: {**_ERR, "description": "not multipart/form-data"},
    422: {**_ERR, "description": "invalid field (named in error.field)"},
    503: {**_ERR, "description": "not ready or queue full (Retry-After)"},
}


def _camera_schema() -> dict:
    sch = CameraInfo.model_json_schema()
    sch["properties"]["schema_version"] = {"const": fsg.SCHEMA_VERSION, "default": fsg.SCHEMA_VERSION}
    return sch


BODY = {
    "requestBody": {
        "required": True,
        "content": {"multipart/form-data": {
            "schema": {
                "type": "object", "required": ["rgb", "depth", "camera"],
                "properties": {
                    "rgb": {"type": "string", "format": "binary",
                            "description": "PNG or JPEG, 8-bit RGB; or .npy uint8 (H, W, 3) RGB"},
                    "depth": {"type": "string", "format": "binary",
                              "description": "16-bit PNG or .npy uint16 (H, W) (units x camera.depth_scale m), "
                                             "or .npy float32 (H, W) metres; 0 / NaN invalid; same size as rgb"},
                    "camera": {**_camera_schema(),
                               "description": 'JSON: {"fx", "fy", "cx", "cy", "depth_scale", '
                                              '"T_world_camera" (4x4 row-major, optional), '
                                              '"table_plane" ([a, b, c, d] camera frame, optional)}'},
                },
            },
            "encoding": {"camera": {"contentType": "application/json"},
                         "rgb": {"contentType": "image/png, image/jpeg, application/octet-stream"},
                         "depth": {"contentType": "image/png, application/octet-stream"}},
        }},
    }
}


def _check_model_and_execute(state: ServiceState, model: str, execute: bool):
    """The loaded model named `model`; ApiError while loading, for a model not served, or for
    execute=true without an enabled and connected Zenoh publisher."""
    s, reg = state.settings, state.registry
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
        if not state.publisher.executors_alive:  # a plan put now would reach nobody
            raise ApiError(503, "no_executor", f"execute: no executor of cell {s.cell} is alive (liveliness "
                           f"{keys.executor_liveliness_all(s.cell)})", "execute", {"Retry-After": str(s.retry_after_s)})
    return lm


async def _read_frame_parts(request: Request, boundary: bytes, max_bytes: int) -> dict:
    """The multipart parts rgb, depth and camera, each present and non-empty (else ApiError)."""
    try:
        parts = await read_parts(request.stream(), boundary, max_bytes)
    except ClientDisconnect:
        raise ApiError(400, "client_disconnected", "body: the client went away during the upload", "body") from None
    for name in ("rgb", "depth", "camera"):
        if name not in parts:
            raise ApiError(422, "missing_part", f"{name}: multipart part is missing", name)
        if not parts[name].data:
            raise ApiError(422, "empty_part", f"{name}: multipart part is empty", name)
    return parts


def max_uploads(s: Settings) -> int:
    """Uploads read at once (each up to max_upload_bytes): 4 per queue slot, at least 8."""
    return max(8, 4 * (s.workers + s.queue_size))


async def _read_body(state: ServiceState, request: Request, boundary: bytes) -> dict:
    """The parts of a body that arrives whole within `body_timeout_s` (else 408), read without a
    queue slot; at most `max_uploads` bodies are read at once (else 503)."""
    s = state.settings
    if state.uploading >= max_uploads(s):
        state.metrics.rejected.inc()
        raise ApiError(503, "overloaded", f"server busy: {state.uploading} uploads in progress", None,
                       {"Retry-After": str(s.retry_after_s)})
    state.uploading += 1
    try:
        return await asyncio.wait_for(_read_frame_parts(request, boundary, s.max_upload_bytes), s.body_timeout_s)
    except TimeoutError:
        raise ApiError(408, "body_timeout", f"body: the upload did not arrive whole within {s.body_timeout_s:g} s",
                       "body", {"Connection": "close"}) from None
    finally:
        state.uploading -= 1


def _work(state: ServiceState, req: GraspRequest, lm, rid: str, t_start: float) -> GraspResult:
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


def router(settings: Settings) -> APIRouter:
    """The grasp routes; `model` defaults to the settings' default model (shown in the OpenAPI)."""

    async def grasp(
        request: Request,
        state: StateDep,
        top_k: int = Query(5, ge=1, le=50, description="number of ranked grasps (1..50)"),
        model: ModelName = Query(settings.default_model,
                                 description="model: fsg, ggcnn2-rgbd or ggcnn2-depth (served ones: /v1/models)"),
        roi: str | None = Query(None, max_length=40,
                                description="'x0,y0': top-left of the 300x300 crop in the image; default centred"),
        overlay: bool = Query(False, description="return a PNG (base64) of the RGB with the grasps drawn"),
        execute: bool = Query(False, description="publish the top grasp as a GraspPlan on Zenoh fsg/<cell>/plans"),
        stream: str | None = Query(None, max_length=128, pattern=r"^[A-Za-z0-9_.\-]+$",
                                   description="stream id: enables the per-stream temporal depth filter"),
        avoid: str | None = Query(None, max_length=1000,
                                  description="'u,v;u,v': image pixels no answered grasp may lie near (up to 32), "
                                              "e.g. the pixel of a grasp that just failed"),
        avoid_radius_m: float = Query(0.03, gt=0, le=0.25,
                                      description="radius (m on the table) of each avoided point's disc"),
    ):
        t_start = time.perf_counter()
        s = state.settings
        lm = _check_model_and_execute(state, model, execute)
        boundary = check_content_type(request.headers.get("content-type"))
        check_content_length(request.headers.get("content-length"), s.max_upload_bytes)
        parts = await _read_body(state, request, boundary)
        if state.admitted >= s.workers + s.queue_size:  # a slot only for a body that arrived whole
            state.metrics.rejected.inc()
            raise ApiError(503, "overloaded", f"server busy: {state.admitted} requests queued", None,
                           {"Retry-After": str(s.retry_after_s)})
        state.admitted += 1
        state.metrics.queue_depth.set(state.admitted)
        try:
            req = GraspRequest(parts["rgb"].data, parts["depth"].data, parts["camera"].data, top_k, roi,
                               overlay, execute, stream, avoid, avoid_radius_m)
            rid = request.scope.get("state", {}).get("request_id") or uuid.uuid4().hex
            work = functools.partial(_work, state, req, lm, rid, t_start)
            ctx = contextvars.copy_context()
            result = await asyncio.get_running_loop().run_in_executor(state.pool, ctx.run, work)
        finally:
            state.admitted -= 1
            state.metrics.queue_depth.set(state.admitted)
        state.metrics.observe_timings(lm.card.name, result.timings_ms, lm.provider, lm.precision)
        state.metrics.grasps.labels(lm.card.name).inc(len(result.answer.grasps))
        if result.plan is not None:
            state.metrics.plans.inc()
        # pydantic's own JSON serialiser (compact; the values json.dumps of model_dump() gave, 6x faster)
        return Response(result.answer.model_dump_json().encode(), media_type="application/json")

    r = APIRouter()
    for path, op in (("/v1/grasp", "grasp_v1"), ("/grasp", "grasp")):
        r.add_api_route(path, grasp, methods=["POST"], operation_id=op, responses=RESPONSES, openapi_extra=BODY,
                        summary="ranked grasps of one RGB-D frame", response_model=None)
    return r
