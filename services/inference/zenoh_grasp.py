"""The service's grasp queryable on Zenoh (query format, replicas: fsg.grasp_query).

Declared on the service's one Zenoh session (the plan publisher's, fsg_inference.publisher) once
it opens:

- `fsg/<cell>/grasp`, complete: the cell's shared key (one replica answers each query);
- `fsg/<cell>/inference/<replica_id>/grasp`: this replica only (clients that spread their load);
- liveliness token `fsg/<cell>/inference/<replica_id>`.

A query takes the work of POST /grasp (fsg_inference.routes.grasp): the same admission (model
served, execute possible; admitted while HTTP's requests in hand and these number fewer than
`workers + queue_size`, else the error `overloaded`), the same worker pool and `_work` (the pipeline, then with
execute the plan published), the same answer JSON and error bodies. The Zenoh callback only reads
the query and hands it to a handler thread; the handler fetches the camera's frame where asked
(`camera_timeout_s`), runs the work in the pool, replies and drops the query (which finalises it).
"""

from __future__ import annotations

import contextvars
import functools
import json
import logging
import os
import re
import socket
import threading
import time
import uuid
from concurrent.futures import CancelledError, ThreadPoolExecutor

import numpy as np
from fsg import keys
from fsg.frames import FrameError, RGBDFrame, decode_frame
from fsg.geometry import GeometryError
from fsg.grasp_query import GraspOptions, OptionsError, is_frame, parse_options

from .errors import ApiError
from .pipeline import GraspRequest
from .routes.grasp import _check_model_and_execute, _work

log = logging.getLogger("fsg_inference")


def default_replica_id() -> str:
    """<hostname>-<pid>, as a key segment (a container's or pod's hostname is its own)."""
    host = re.sub(r"[^A-Za-z0-9_.\-]", "-", socket.gethostname())[:100] or "host"
    return f"{host}-{os.getpid()}"


def request_of_frame(frame: RGBDFrame, opts: GraspOptions) -> GraspRequest:
    """The pipeline's request for a decoded frame: its arrays (rgb uint8, depth float32 metres) and
    the camera JSON of its header (intrinsics px, depth scale, T_world_camera, table plane, and
    depth_filtered: the service's filters off for it)."""
    k = frame.intrinsics
    cam: dict = {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "depth_scale": k.depth_scale}
    if frame.T_world_camera is not None:
        cam["T_world_camera"] = np.asarray(frame.T_world_camera, dtype=float).tolist()
    if frame.table_plane is not None:
        cam["table_plane"] = [float(x) for x in frame.table_plane]
    if frame.depth_filtered:
        cam["depth_filtered"] = True
    return GraspRequest(frame.rgb, frame.depth_m(), json.dumps(cam).encode(), top_k=opts.top_k, roi=opts.roi,
                        overlay=opts.overlay, execute=opts.execute, stream=opts.stream, avoid=opts.avoid,
                        avoid_radius_m=opts.avoid_radius_m)


class GraspQueryable:
    """The grasp queryables and liveliness token of one service instance (module docstring)."""

    def __init__(self, state):
        s = state.settings
        self.state = state
        self.cell = s.cell
        self.replica_id = s.replica_id or default_replica_id()
        self.key = keys.grasp(s.cell)
        self.own_key = keys.inference_grasp(s.cell, self.replica_id)
        self.inflight = 0  # queries in hand (admitted, not yet answered)
        self.queries = 0
        self._lock = threading.Lock()
        self._session = None
        self._entities: list = []
        self._closed = False
        self._handlers = ThreadPoolExecutor(max_workers=s.workers + s.queue_size + 1,
                                            thread_name_prefix="fsg-zenoh-grasp")

    # ------------------------------------------------------------------ declaration
    def declare(self, session) -> None:
        """Declare the queryables and the token on `session` (the publisher's, once open)."""
        with self._lock:
            if self._closed or self._session is session:
                return
            try:
                ents = [session.declare_queryable(key, functools.partial(self._on_query, key), complete=True)
                        for key in (self.key, self.own_key)]
                ents.append(
                    session.liveliness().declare_token(keys.inference_liveliness(self.cell, self.replica_id)))
            except Exception as exc:  # noqa: BLE001 - the HTTP side serves on; /readyz shows the session
                log.error("zenoh: declaring the grasp queryable failed: %s", exc)
                return
            self._session, self._entities = session, ents
        log.info("zenoh: grasp queryable declared", extra={"key": self.key, "replica": self.replica_id})

    def close(self, timeout: float = 30.0) -> None:
        """Undeclare (no new queries), then answer the queries in hand."""
        with self._lock:
            self._closed = True
            ents, self._entities = self._entities, []
        for e in reversed(ents):
            try:
                e.undeclare()
            except Exception:  # noqa: BLE001 - a closing session
                pass
        self._handlers.shutdown(wait=True)

    # ------------------------------------------------------------------ queries
    def _on_query(self, key: str, query) -> None:
        """Zenoh's callback: admit the query and hand it to a handler thread; never blocks."""
        t_start = time.perf_counter()
        s = self.state.settings
        with self._lock:
            self.queries += 1
            busy = self.state.admitted + self.inflight
            full = self._closed or busy >= s.workers + s.queue_size
            if not full:
                self.inflight += 1
        if full:
            self.state.metrics.rejected.inc()
            why = "shutting down" if self._closed else f"{busy} requests queued"
            self._reply_error(query, ApiError(503, "overloaded", f"server busy: {why}", None))
            return
        try:
            self._handlers.submit(self._handle, key, query, t_start)
        except RuntimeError:  # the handler pool shut down meanwhile
            with self._lock:
                self.inflight -= 1
            self._reply_error(query, ApiError(503, "overloaded", "server busy: shutting down", None))

    def _reply_error(self, query, exc: ApiError) -> None:
        try:
            query.reply_err(json.dumps(exc.body()).encode(), encoding="application/json")
        except Exception as e:  # noqa: BLE001 - the querier is gone
            log.warning("zenoh: grasp error reply failed: %s", e)
        finally:
            query.drop()

    def _handle(self, key: str, query, t_start: float) -> None:
        state = self.state
        rid = uuid.uuid4().hex
        try:
            lm, req = self._request(query)
            ctx = contextvars.copy_context()
            result = state.pool.submit(ctx.run, _work, state, req, lm, rid, t_start).result()
        except ApiError as exc:
            self._finish()
            self._reply_error(query, exc)
            return
        except CancelledError:
            self._finish()
            self._reply_error(query, ApiError(503, "overloaded", "server busy: shutting down", None))
            return
        except Exception as exc:  # noqa: BLE001 - as POST /grasp's 500
            log.exception("zenoh grasp query: internal error")
            self._finish()
            self._reply_error(query, ApiError(500, "internal", f"internal error ({type(exc).__name__})", None))
            return
        self._finish()
        m = state.metrics
        m.observe_timings(lm.card.name, result.timings_ms, lm.provider, lm.precision)
        m.grasps.labels(lm.card.name).inc(len(result.answer.grasps))
        if result.plan is not None:
            m.plans.inc()
        try:
            query.reply(key, json.dumps(result.answer.model_dump()).encode(), encoding="application/json",
                        attachment=json.dumps({"replica": self.replica_id}).encode())
        except Exception as exc:  # noqa: BLE001 - the querier is gone
            log.warning("zenoh: grasp reply failed: %s", exc)
        finally:
            query.drop()

    def _finish(self) -> None:
        with self._lock:
            self.inflight -= 1

    def _request(self, query):
        """(loaded model, GraspRequest) of a query; ApiError naming the field at fault."""
        s = self.state.settings
        payload = query.payload.to_bytes() if query.payload is not None else b""
        if len(payload) > s.max_upload_bytes:
            raise ApiError(413, "payload_too_large", f"payload: {len(payload)} bytes exceeds the limit of "
                           f"{s.max_upload_bytes} bytes", "payload")
        framed = is_frame(payload)
        try:
            if framed:
                att = query.attachment
                opts = parse_options(att.to_bytes() if att is not None else None, "attachment")
            else:
                opts = parse_options(payload, "payload")
                if opts.camera_id is None:
                    raise OptionsError("camera_id: give the camera whose latest frame to use (or send a frame "
                                       "of fsg.frames as the payload)", "camera_id")
        except OptionsError as exc:
            raise ApiError(422, "invalid_parameter", str(exc), exc.field) from None
        lm = _check_model_and_execute(self.state, opts.model or s.default_model, opts.execute)
        if framed:
            try:
                frame = decode_frame(payload)
            except (FrameError, GeometryError) as exc:
                raise ApiError(422, "invalid_frame", f"payload: not a frame of fsg.frames ({exc})", "payload") from None
        else:
            frame = self._camera_frame(opts.camera_id)
        return lm, request_of_frame(frame, opts)

    def _camera_frame(self, camera_id: str) -> RGBDFrame:
        """The latest frame of the cell's camera `camera_id` (its frame queryable)."""
        s = self.state.settings
        key = keys.camera_frame(self.cell, camera_id)
        session = self._session
        if session is None:
            raise ApiError(503, "zenoh_unavailable", "camera_id: the Zenoh session is not open", "camera_id")
        for r in session.get(key, timeout=s.camera_timeout_s):
            if r.ok is None:
                msg = r.err.payload.to_bytes().decode(errors="replace")[:300]
                raise ApiError(503, "camera_unavailable", f"camera_id: camera {camera_id}: {msg}", "camera_id")
            try:
                return decode_frame(r.ok.payload.to_bytes())
            except (FrameError, GeometryError) as exc:
                raise ApiError(502, "bad_frame", f"camera_id: camera {camera_id} sent a bad frame ({exc})",
                               "camera_id") from None
        raise ApiError(504, "camera_timeout", f"camera_id: no camera {camera_id} of cell {self.cell} answered on "
                       f"{key} within {s.camera_timeout_s:g} s", "camera_id")
