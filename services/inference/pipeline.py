"""Glue of one POST /grasp: decode -> fsg.preprocess -> onnxruntime -> fsg.postprocess -> wire answer.

All algorithmic work is in the shared core (fsg.preprocess, fsg.postprocess, fsg.primitives), so
training evaluation and the service run the same code. Runs in a worker thread (blocking).
Timings are milliseconds; pixel coordinates are those of the uploaded image. The colour image
decodes on a helper thread while the depth decodes and is filtered: "decode" is the depth decode,
"preprocess" includes any wait for the colour image.
"""

from __future__ import annotations

import math
import threading
import time
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
from fsg.geometry import CameraIntrinsics, GeometryError, PinholeCamera, TablePlane
from fsg.postprocess import AvoidZone, RankedGrasp, decode_outputs, rank_grasps
from fsg.preprocess import (
    FilterConfig,
    PreprocessError,
    TemporalFilter,
    ensure_plane,
    normalise_input,
    view_depth_filled,
)
from fsg.schemas import (
    CameraInfo,
    FrameInfo,
    GraspPlan,
    GraspResponse,
    ModelIdentity,
    PlanGrasp,
    PlanHeights,
    Timings,
    new_job_id,
)
from fsg.view import NetworkView, ViewError, card_resolution, network_view
from fsg.wire import finite_or_none, grasp_out

from . import decode as dec
from .errors import ApiError, bad_input
from .model_registry import LoadedModel


@dataclass
class GraspRequest:
    """The raw parts and options of one request (already size-checked)."""

    rgb: bytes
    depth: bytes
    camera: bytes
    top_k: int = 5
    roi: str | None = None
    overlay: bool = False
    execute: bool = False
    stream: str | None = None
    avoid: str | None = None  # 'u,v;u,v': uploaded-image pixels no grasp may lie near (decode.parse_avoid)
    avoid_radius_m: float = 0.03  # the avoided discs' radius on the table plane (m)


@dataclass
class GraspResult:
    answer: GraspResponse  # the wire answer (fsg.schemas)
    plan: GraspPlan | None
    timings_ms: dict[str, float]


@dataclass
class StreamState:
    """What the service keeps per camera stream: its temporal filter and the last fitted table
    plane (re-fitted every PLANE_REFIT_FRAMES frames, so a moved camera is followed)."""

    temporal: TemporalFilter
    lock: threading.Lock
    plane: TablePlane | None = None
    frames_since_fit: int = 0


PLANE_REFIT_FRAMES = 30
DEVICE_FILTERED = FilterConfig(spatial=False)  # camera.depth_filtered: the device filtered it already


class TemporalFilters:
    """One StreamState per stream id, each with a lock; least recently used streams are evicted
    beyond `max_streams` or beyond `max_bytes` of filter state in all (a stream's state is its
    frame's float32 depth and int32 age: 8 bytes a pixel). A stream whose own state exceeds the cap
    is not kept between frames."""

    def __init__(self, max_streams: int = 64, max_bytes: int = 256 * 2**20):
        self.max_streams = max_streams
        self.max_bytes = max_bytes
        self._streams: OrderedDict[str, StreamState] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, stream: str) -> StreamState:
        with self._lock:
            st = self._streams.get(stream)
            if st is None:
                st = StreamState(TemporalFilter(), threading.Lock())
                self._streams[stream] = st
                while len(self._streams) > self.max_streams:
                    self._streams.popitem(last=False)
            else:
                self._streams.move_to_end(stream)
            return st

    @staticmethod
    def _nbytes(st: StreamState) -> int:
        t = st.temporal
        return sum(a.nbytes for a in (t._state, t._age) if a is not None)

    def nbytes(self) -> int:
        """The filter state kept, in bytes."""
        with self._lock:
            return sum(self._nbytes(st) for st in self._streams.values())

    def __len__(self) -> int:
        return len(self._streams)

    def account(self, stream: str) -> None:
        """After a frame of `stream` was filtered (its lock held): evict the least recently used
        other streams until the total is within `max_bytes`; drop this stream's state if it alone is
        larger."""
        with self._lock:
            st = self._streams.get(stream)
            if st is not None and self._nbytes(st) > self.max_bytes:
                st.temporal.reset()
            total = sum(self._nbytes(s) for s in self._streams.values())
            for sid in list(self._streams):
                if total <= self.max_bytes:
                    break
                if sid != stream:
                    total -= self._nbytes(self._streams.pop(sid))


def _intrinsics(cam: CameraInfo, width: int, height: int) -> CameraIntrinsics:
    try:
        return CameraIntrinsics(cam.fx, cam.fy, cam.cx, cam.cy, width, height, cam.depth_scale)
    except GeometryError as exc:
        raise bad_input(f"camera: {exc}", "camera", "invalid_camera") from None


_RGB_POOL = ThreadPoolExecutor(max_workers=4, thread_name_prefix="fsg-rgb-decode")

PLANE_STRIDE = 4  # the table-plane fit runs on every 4th pixel of every 4th row (exact intrinsics scaling)


def _plane(cam: CameraInfo, depth: np.ndarray, k: CameraIntrinsics) -> TablePlane:
    """The camera's table plane, else a RANSAC fit (fsg.preprocess.ensure_plane) on the filtered depth
    subsampled by PLANE_STRIDE: pixel (u, v) = (s u', s v') so fx' = fx / s, cx' = cx / s exactly."""
    if cam.table_plane is not None:
        try:
            return TablePlane.from_coefficients(cam.table_plane)
        except GeometryError as exc:
            raise bad_input(f"camera.table_plane: {exc}", "camera.table_plane", "invalid_camera") from None
    s = PLANE_STRIDE
    sub = depth[::s, ::s]
    ks = CameraIntrinsics(k.fx / s, k.fy / s, k.cx / s, k.cy / s, sub.shape[1], sub.shape[0], k.depth_scale)
    return ensure_plane(sub, ks, None, max_points=2000, iterations=60)


def _stream_plane(st: StreamState, cam: CameraInfo, depth: np.ndarray, k: CameraIntrinsics) -> TablePlane:
    """The camera's table plane if given, else the stream's fitted one (a fixed camera sees the same
    table), fitted anew every PLANE_REFIT_FRAMES frames. Call with st.lock held."""
    if cam.table_plane is None and st.plane is not None and st.frames_since_fit < PLANE_REFIT_FRAMES:
        st.frames_since_fit += 1
        return st.plane
    plane = _plane(cam, depth, k)
    if cam.table_plane is None:
        st.plane, st.frames_since_fit = plane, 1
    return plane


def _roi_dict(view: NetworkView, xy: tuple[int, int] | None) -> dict:
    """The answer's "roi": the requested (or centred) 300 px box's corner, its size, and for a metric
    view its ground resolution (m/px) and the source pixels of the view's four corners."""
    s = view.size
    if view.is_crop:
        return {"x0": view.x0, "y0": view.y0, "size": s}
    k = view.source
    x0, y0 = xy if xy else (int(round((k.width - 1) / 2.0 - (s - 1) / 2.0)), int(round((k.height - 1) / 2.0 - (s - 1) / 2.0)))
    u, v = view.view_to_source(np.array([0, s - 1, s - 1, 0]), np.array([0, 0, s - 1, s - 1]))
    return {"x0": int(x0), "y0": int(y0), "size": s, "ground_resolution_m": view.resolution_m,
            "corners_px": [[round(float(a), 2), round(float(b), 2)] for a, b in zip(u, v)]}


def make_plan(g: RankedGrasp, cam: CameraInfo, k: CameraIntrinsics, cell: str, model: str,
              request_id: str) -> GraspPlan:
    """GraspPlan of a grasp with a world pose (needs camera.T_world_camera)."""
    T = np.asarray(cam.T_world_camera, dtype=np.float64)
    pc = PinholeCamera(k, T)
    table_z = float(pc.pixel_to_world(g.grasp.x, g.grasp.y, g.table_depth_m)[2]) if math.isfinite(
        g.table_depth_m) and g.table_depth_m > 0 else 0.0
    w = g.world
    return GraspPlan(
        job_id=new_job_id(), cell=cell,
        grasp=PlanGrasp(x=w.x, y=w.y, z=w.z, yaw_rad=w.yaw, width_m=w.width, quality=float(g.grasp.quality)),
        heights=PlanHeights(predicted_m=float(g.h_pred), measured_m=finite_or_none(g.h_meas),
                            sigma_m=finite_or_none(g.h_sigma)),
        frame=FrameInfo(table_z_m=table_z, T_world_camera=cam.T_world_camera),
        source=model, request_id=request_id)


def _avoid_zone(view: NetworkView, avoid_px: np.ndarray | None, radius_m: float) -> AvoidZone | None:
    """The request's avoided source pixels as discs of the network view: the radius (m on the
    table plane) in view pixels at the table's distance (exact on a metric view; 1 m when the
    distance is unknown)."""
    if avoid_px is None:
        return None
    if not (math.isfinite(radius_m) and radius_m > 0):
        raise bad_input(f"avoid_radius_m: must be > 0 (metres), got {radius_m}", "avoid_radius_m", "invalid_avoid")
    u, v = view.source_to_view(avoid_px[:, 0], avoid_px[:, 1])
    d = view.camera_height_m
    r_px = radius_m * view.fx / d if (math.isfinite(d) and d > 0) else radius_m * view.fx
    return AvoidZone(np.stack([u, v], axis=1), float(r_px))


def run_grasp(req: GraspRequest, model: LoadedModel, *, request_id: str, max_pixels: int, max_camera_bytes: int,
              filters: TemporalFilters | None, cell: str, t_start: float | None = None) -> GraspResult:
    """The whole pipeline of one request; raises ApiError for anything wrong with the input."""
    t0 = time.perf_counter()
    t_start = t0 if t_start is None else t_start
    card = model.card
    cam = dec.parse_camera(req.camera, max_camera_bytes)
    if req.execute and cam.T_world_camera is None:
        raise bad_input("camera.T_world_camera: execute=true needs the camera-to-world extrinsic "
                        "to express the plan in the world frame", "camera.T_world_camera", "missing_extrinsic")
    # The colour image decodes on a helper thread (cv2 releases the GIL) while this thread decodes
    # and pre-processes the depth: at concurrency 1 the two halves overlap on two cores.
    rgb_job = _RGB_POOL.submit(dec.decode_rgb, req.rgb, max_pixels) if (card.needs_rgb or req.overlay) else None
    try:
        depth = dec.decode_depth(req.depth, cam.depth_scale, max_pixels)
        h, w = depth.shape
        rgb_size = dec.header_size(req.rgb) if rgb_job is not None else None
        if rgb_size is not None:  # before the depth checks, as if the colour image were decoded first
            dec.check_same_size(rgb_size, depth)
        dec.check_depth_valid(depth)
        size = card.size
        if w < size or h < size:
            raise bad_input(f"depth: image {w}x{h} is smaller than the {size}x{size} network input", "depth",
                            "image_too_small")
        xy = dec.parse_roi(req.roi, w, h, size)
        avoid_px = dec.parse_avoid(req.avoid, w, h)
        k = _intrinsics(cam, w, h)
        t1 = time.perf_counter()
        try:
            if req.stream:
                st = filters.get(req.stream)
                with st.lock:
                    d = depth if cam.depth_filtered else st.temporal(depth)
                    filters.account(req.stream)
                    plane = _stream_plane(st, cam, d, k)
            else:
                d = depth
                plane = _plane(cam, d, k)
            view = network_view(k, plane, size, card_resolution(card.input), roi_xy=xy)
            filled = view_depth_filled(d, view, DEVICE_FILTERED if cam.depth_filtered else FilterConfig())  # source window only
        except (PreprocessError, ViewError) as exc:
            raise bad_input(str(exc), exc.field or "depth", "preprocess_failed") from None
    finally:
        rgb = rgb_job.result() if rgb_job is not None else None  # its ApiError (bad rgb) surfaces here
    if rgb is not None:
        dec.check_same_size((rgb.shape[1], rgb.shape[0]), depth)
    rgb_view = view.warp_image(rgb) if rgb is not None else None
    net_input = normalise_input(rgb_view if card.needs_rgb else None, filled, card.input)
    t2 = time.perf_counter()

    outputs = model.run(net_input)
    t3 = time.perf_counter()

    maps = decode_outputs(outputs, card.output)
    T = np.asarray(cam.T_world_camera, dtype=np.float64) if cam.T_world_camera is not None else None
    try:
        zone = _avoid_zone(view, avoid_px, req.avoid_radius_m)
        ranked = rank_grasps(maps, view, filled, plane, T, top_k=req.top_k, postprocess=card.postprocess, avoid=zone)
    except GeometryError as exc:
        raise bad_input(f"no usable grasp geometry: {exc}", "depth", "geometry") from None
    grasps = [grasp_out(g) for g in ranked]
    if ranked:
        table_depth = ranked[0].table_depth_m
    else:
        cu, cv_ = view.view_to_source((size - 1) / 2.0, (size - 1) / 2.0)
        table_depth = float(plane.depth_at(k, float(cu), float(cv_)))
    plan = None
    if req.execute and ranked and ranked[0].world is not None:
        plan = make_plan(ranked[0], cam, k, cell, card.name, request_id)
    overlay_b64 = None
    if req.overlay:
        from .overlay import overlay_png_base64

        overlay_b64 = overlay_png_base64(rgb, [g.model_dump() for g in grasps], view, zone)
    t4 = time.perf_counter()
    timings = {"decode": (t1 - t0) * 1e3, "preprocess": (t2 - t1) * 1e3, "inference": (t3 - t2) * 1e3,
               "postprocess": (t4 - t3) * 1e3, "total": (t4 - t_start) * 1e3}
    answer = GraspResponse(
        request_id=request_id, model=ModelIdentity(name=card.name, version=card.version, sha256=card.sha256),
        table_depth_m=finite_or_none(table_depth), timings_ms=Timings(**{k_: round(v, 3) for k_, v in timings.items()}),
        grasps=grasps, job_id=plan.job_id if plan else None, overlay_png_base64=overlay_b64, roi=_roi_dict(view, xy))
    return GraspResult(answer, plan, timings)


__all__ = ["GraspRequest", "GraspResult", "TemporalFilters", "run_grasp", "ApiError"]
