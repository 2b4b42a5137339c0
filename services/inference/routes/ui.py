"""The operator's page: GET /ui (plain HTML, a small script and a style sheet, all in the package
under fsg_inference/ui/, no CDN) and its API under /ui/api, on the service's port.

The page and its static files hold no cell data and load without a key; every /ui/api route is
behind the service's API key like the rest of the service (the page sends the key the operator
types in as X-API-Key, and reads the event stream with fetch, which can send it, not EventSource).
Execute and stop also need the `execute` scope where the service's keys carry scopes, and a
`{"confirm": true}` body (the page asks first).

    GET  /ui/api/frame            latest frame's info (queried from the camera when older than 1 s)
    GET  /ui/api/frame/rgb.png    that frame's colour image; depth.png: its depth as a colour map
    POST /ui/api/plan             capture a fresh frame and rank grasps on it (no motion)
    POST /ui/api/execute          the top grasp of that frame as a plan on Zenoh (as POST /grasp?execute=true)
    POST /ui/api/cancel           cancel a job (the body's job_id, else the executor's current job)
    POST /ui/api/stop             stop the executor's motion and clear its queue
    GET  /ui/api/state            executors alive (liveliness) and their ExecutorState
    GET  /ui/api/events           server-sent events: each status event of the cell as it arrives
                                  (?after=ID resumes after an event id; a stream lasts 15 s)
    GET  /ui/api/last             the last answer and the recent status events
"""

from __future__ import annotations

import asyncio
import contextvars
import functools
import json
import logging
import time
import uuid
from pathlib import Path

import cv2
import numpy as np
from fastapi import APIRouter, Body, Request
from fastapi.responses import FileResponse, Response, StreamingResponse
from fastapi.staticfiles import StaticFiles
from fsg.schemas import ControlCommand

from ..cell_view import CellView
from ..deps import StateDep
from ..errors import ApiError
from ..pipeline import GraspRequest
from ..state import ServiceState
from .grasp import _check_model_and_execute, _work

log = logging.getLogger("fsg_inference")
UI_DIR = Path(__file__).resolve().parents[1] / "ui"
STATIC_PREFIX = "/ui/static"
STREAM_MAX_S = 15.0  # an event stream's lifetime (the page reconnects at once, resuming after its last id)
KEEPALIVE_S = 5.0
OPEN_PATHS = {"/ui", "/ui/"}  # the page; its static files are under STATIC_PREFIX (both hold no cell data)


def make_view(state: ServiceState) -> CellView:
    s = state.settings
    return CellView(s.cell, s.zenoh_mode, s.zenoh_connect, s.zenoh_listen, s.zenoh_multicast_scouting,
                    config_file=getattr(s, "zenoh_config", None))


def _view(request: Request) -> CellView:
    return request.app.state.fsg_ui


def _require_scope(request: Request, scope: str) -> None:
    """403 unless the request's key carries `scope`, where the service has scoped keys
    (fsg_inference.auth, the state's `auth`); with no key configured every route is open."""
    auth = getattr(request.app.state.fsg, "auth", None)
    if auth is None or not auth.enabled:
        return
    key = auth.principal(dict(request.scope.get("headers") or []))
    if key is None:
        raise ApiError(401, "unauthorized", "missing or wrong API key (header X-API-Key)", "X-API-Key",
                       {"WWW-Authenticate": "ApiKey"})
    if scope not in key.scopes:
        raise ApiError(403, "forbidden", f"{scope}: the API key {key.name!r} lacks the {scope!r} scope", scope)


def _confirmed(body: dict | None, what: str) -> None:
    if not (isinstance(body, dict) and body.get("confirm") is True):
        raise ApiError(422, "not_confirmed", f"confirm: {what} needs {{\"confirm\": true}} (the page asks first)",
                       "confirm")


async def _in_thread(fn, *args):
    ctx = contextvars.copy_context()
    return await asyncio.get_running_loop().run_in_executor(None, functools.partial(ctx.run, fn, *args))


def _zenoh_error(exc: Exception) -> ApiError:
    return ApiError(503, "cell_unavailable", f"cell: {exc}", None, {"Retry-After": "1"})


async def _frame(view: CellView, fresh: bool = False):
    try:
        return await _in_thread(view.latest_frame, fresh)
    except (RuntimeError, TimeoutError) as exc:
        raise _zenoh_error(exc) from None


def _frame_info(frame, seq: int) -> dict:
    d = frame.depth_m()
    valid = d[d > 0]
    return {"seq": seq, "camera_id": frame.camera_id, "stamp_ns": frame.stamp_ns,
            "width": int(frame.rgb.shape[1]), "height": int(frame.rgb.shape[0]),
            "depth_range_m": [float(valid.min()), float(valid.max())] if valid.size else None}


def depth_colour_png(depth_m: np.ndarray) -> bytes:
    """Depth as a colour map (turbo, near = red, 2nd..98th percentile), invalid pixels black."""
    valid = depth_m > 0
    img = np.zeros((*depth_m.shape, 3), np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth_m[valid], [2, 98])
        t = np.clip((hi - depth_m) / max(hi - lo, 1e-6), 0, 1)
        img = cv2.applyColorMap((t * 255).astype(np.uint8), cv2.COLORMAP_TURBO)
        img[~valid] = 0
    return cv2.imencode(".png", img)[1].tobytes()


def _request_of(frame, execute: bool, top_k: int) -> GraspRequest:
    from fsg.geometry import PinholeCamera
    from fsg.grasp_client import encode_request

    cam = PinholeCamera(frame.intrinsics, frame.T_world_camera if frame.T_world_camera is not None else np.eye(4))
    files = encode_request(frame.rgb, frame.depth_m(), cam, with_extrinsic=frame.T_world_camera is not None)
    camera = json.loads(files["camera"][1])
    if frame.table_plane is not None:
        camera["table_plane"] = list(frame.table_plane)
    if frame.depth_filtered:  # filtered on the device: the service's filters stay off
        camera["depth_filtered"] = True
    return GraspRequest(files["rgb"][1], files["depth"][1], json.dumps(camera).encode(), top_k=top_k,
                        execute=execute)


def _check_ready(state: ServiceState, execute: bool):
    """The default model, admitted as POST /grasp admits it (and execute as execute=true is)."""
    return _check_model_and_execute(state, state.settings.default_model, execute)


async def _plan(request: Request, state: StateDep, execute: bool, top_k: int) -> dict:
    view = _view(request)
    lm = _check_ready(state, execute)
    if execute:
        if view.planned is None:
            raise ApiError(409, "no_plan", "execute: capture and plan first", None)
        frame, seq = view.planned  # the frame the operator planned on and looked at
    else:
        frame, seq = await _frame(view, fresh=True)
    rid = request.scope.get("state", {}).get("request_id") or uuid.uuid4().hex
    t0 = time.perf_counter()
    # the work of POST /grasp (fsg_inference.routes.grasp): the pipeline, then with execute the
    # plan published on Zenoh
    result = await _in_thread(_work, state, _request_of(frame, execute, top_k), lm, rid, t0)
    answer = result.answer.model_dump(mode="json")
    view.last_answer, view.last_answer_frame_seq, view.planned = answer, seq, (frame, seq)
    return {"answer": answer, "frame": _frame_info(frame, seq), "ms": round(1e3 * (time.perf_counter() - t0), 1)}


def router() -> APIRouter:
    """The page and its API: frame views, commands (plan, execute, cancel, stop), state, events."""
    r = APIRouter(include_in_schema=False)
    _frame_routes(r)
    _command_routes(r)
    _state_routes(r)
    return r


def _frame_routes(r: APIRouter) -> None:
    @r.get("/ui")
    @r.get("/ui/")
    async def page():
        return FileResponse(UI_DIR / "index.html", media_type="text/html")

    @r.get("/ui/api/frame")
    async def frame_info(request: Request):
        return _frame_info(*await _frame(_view(request)))

    @r.get("/ui/api/frame/{kind}.png")
    async def frame_png(request: Request, kind: str):
        view = _view(request)
        if kind not in ("rgb", "depth"):
            raise ApiError(404, "not_found", f"kind: {kind[:16]!r} is not rgb or depth", "kind")
        frame, seq = view.cached_frame()
        if frame is None:
            frame, seq = await _frame(view)
        if kind == "rgb":
            png = cv2.imencode(".png", cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))[1].tobytes()
        else:
            png = depth_colour_png(frame.depth_m())
        return Response(png, media_type="image/png", headers={"Cache-Control": "no-store",
                                                                  "X-Frame-Seq": str(seq)})


def _command_routes(r: APIRouter) -> None:
    @r.post("/ui/api/plan")
    async def plan(request: Request, state: StateDep, top_k: int = 5):
        return await _plan(request, state, False, max(1, min(50, top_k)))

    @r.post("/ui/api/execute")
    async def execute(request: Request, state: StateDep, body: dict | None = Body(None)):
        _require_scope(request, "execute")
        _confirmed(body, "execute")
        return await _plan(request, state, True, 5)

    @r.post("/ui/api/cancel")
    async def cancel(request: Request, body: dict | None = Body(None)):
        view = _view(request)
        job_id = (body or {}).get("job_id") if isinstance(body, dict) else None
        try:
            if not job_id:
                st = await _in_thread(view.executors)
                job_id = next((s["current_job"] for s in st["states"] if s.get("current_job")), None)
            if not job_id:
                raise ApiError(409, "no_job", "cancel: no job is running", "job_id")
            await _in_thread(view.control, ControlCommand(command="cancel", job_id=job_id, reason="operator (ui)"))
        except (RuntimeError, TimeoutError) as exc:
            raise _zenoh_error(exc) from None
        return {"sent": "cancel", "job_id": job_id}

    @r.post("/ui/api/stop")
    async def stop(request: Request, body: dict | None = Body(None)):
        _require_scope(request, "execute")
        _confirmed(body, "stop")
        try:
            await _in_thread(_view(request).control, ControlCommand(command="stop", reason="operator (ui)"))
        except (RuntimeError, TimeoutError) as exc:
            raise _zenoh_error(exc) from None
        return {"sent": "stop"}


def _state_routes(r: APIRouter) -> None:
    @r.get("/ui/api/state")
    async def cell_state(request: Request, state: StateDep):
        try:
            ex = await _in_thread(_view(request).executors)
        except (RuntimeError, TimeoutError) as exc:
            raise _zenoh_error(exc) from None
        s = state.settings
        return {**ex, "cell": s.cell, "model": s.default_model, "execute_enabled": s.execute_enabled,
                "keys": bool(s.api_key)}

    @r.get("/ui/api/last")
    async def last(request: Request):
        view = _view(request)
        return {"answer": view.last_answer, "frame_seq": view.last_answer_frame_seq,
                "events": view.recent_events()}

    @r.get("/ui/api/events")
    async def events(request: Request, after: int | None = None, max_s: float = STREAM_MAX_S):
        """Server-sent events (`event: status`, `id:` the event's id): with `after` (or the
        Last-Event-ID header) first the backlog's events since that id. A stream ends after
        `max_s` seconds (at most STREAM_MAX_S) and the page reconnects with `after`, so no open
        stream holds up the service's shutdown."""
        view = _view(request)
        if after is None:
            last = request.headers.get("last-event-id", "")
            after = int(last) if last.isdigit() else None
        max_s = max(0.1, min(float(max_s), STREAM_MAX_S))
        try:
            q = await _in_thread(view.listen, asyncio.get_running_loop())
        except RuntimeError as exc:
            raise _zenoh_error(exc) from None
        replay = view.recent_events(after) if after is not None else []

        def sse(item: dict) -> str:
            return f"id: {item['event_id']}\nevent: status\ndata: {json.dumps(item)}\n\n"

        async def stream():
            t_end = time.monotonic() + max_s
            seen = replay[-1]["event_id"] if replay else (after or 0)
            try:
                yield ": fsg status events\n\n"
                for item in replay:
                    yield sse(item)
                while (left := t_end - time.monotonic()) > 0:
                    try:
                        item = await asyncio.wait_for(q.get(), timeout=min(left, KEEPALIVE_S))
                    except TimeoutError:
                        yield ": keep-alive\n\n"
                        continue
                    if item["event_id"] > seen:  # not already replayed
                        seen = item["event_id"]
                        yield sse(item)
            finally:
                view.unlisten(q)

        return StreamingResponse(stream(), media_type="text/event-stream",
                                 headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"})


def install(app) -> None:
    """The page's router, its static files, and the view of the cell (opened on first use)."""
    app.state.fsg_ui = make_view(app.state.fsg)
    app.include_router(router())
    app.mount(STATIC_PREFIX, StaticFiles(directory=UI_DIR / "static"), name="ui-static")


def close(app) -> None:
    view = getattr(app.state, "fsg_ui", None)
    if view is not None:
        view.close()

