"""Recordings of what a cell does, in MCAP (https://mcap.dev) with JSON messages: camera frames,
the service's answers with their grasps, plans, status events and executor states, each with the
time it was seen (log time, ns since the Unix epoch) and its own stamp (publish time). Open one in
Foxglove (the images, camera calibration and grasp annotations use Foxglove's schemas) or read it
back with `read_recording` (the tests do).

| topic                 | schema                    | what                                                     |
|-----------------------|---------------------------|----------------------------------------------------------|
| /camera/rgb           | foxglove.CompressedImage  | the frame's colour image (PNG)                           |
| /camera/depth         | foxglove.CompressedImage  | its depth, 16-bit PNG in units of `depth_scale` (lossless at 0.1 mm) |
| /camera/calibration   | foxglove.CameraCalibration| intrinsics of the frame                                  |
| /camera/info          | fsg.FrameInfo             | frame seq, camera id, stamp, intrinsics, T_world_camera, table plane |
| /grasp/answer         | fsg.GraspResponse         | an answer of POST /grasp (the frame seq it was computed on) |
| /grasp/annotations    | foxglove.ImageAnnotations | its ranked grasps as rectangles on /camera/rgb           |
| /cell/plans           | fsg.GraspPlan             | plans put on fsg/<cell>/plans                            |
| /cell/status          | fsg.StatusEvent           | status events of every job                               |
| /cell/executor        | fsg.ExecutorState         | executor states                                          |

Metadata records (`Recorder.metadata`: a name and string key / value pairs, e.g. a benchmark
trial's method, object and outcome) come back in `Recording.metadata`.

`mcap` is imported when a recording opens: the core imports without it.
"""

from __future__ import annotations

import base64
import json
import math
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from .frames import RGBDFrame
from .geometry import CameraIntrinsics

PROFILE = "fsg"
DEPTH_UNIT_M = 1e-4  # /camera/depth: uint16 in 0.1 mm (6.5 m range)
_FOXGLOVE = {
    "foxglove.CompressedImage": {
        "type": "object", "properties": {
            "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
            "frame_id": {"type": "string"}, "data": {"type": "string", "contentEncoding": "base64"},
            "format": {"type": "string"}}},
    "foxglove.CameraCalibration": {
        "type": "object", "properties": {
            "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
            "frame_id": {"type": "string"}, "width": {"type": "integer"}, "height": {"type": "integer"},
            "distortion_model": {"type": "string"}, "D": {"type": "array", "items": {"type": "number"}},
            "K": {"type": "array", "items": {"type": "number"}}, "R": {"type": "array", "items": {"type": "number"}},
            "P": {"type": "array", "items": {"type": "number"}}}},
    "foxglove.ImageAnnotations": {
        "type": "object", "properties": {"circles": {"type": "array"}, "points": {"type": "array"},
                                         "texts": {"type": "array"}}},
}
TOPICS = {
    "/camera/rgb": "foxglove.CompressedImage", "/camera/depth": "foxglove.CompressedImage",
    "/camera/calibration": "foxglove.CameraCalibration", "/camera/info": "fsg.FrameInfo",
    "/grasp/answer": "fsg.GraspResponse", "/grasp/annotations": "foxglove.ImageAnnotations",
    "/cell/plans": "fsg.GraspPlan", "/cell/status": "fsg.StatusEvent", "/cell/executor": "fsg.ExecutorState",
}


def _fsg_schema(name: str) -> dict:
    from . import schemas

    cls = {"fsg.GraspResponse": schemas.GraspResponse, "fsg.GraspPlan": schemas.GraspPlan,
           "fsg.StatusEvent": schemas.StatusEvent, "fsg.ExecutorState": schemas.ExecutorState}.get(name)
    if cls is None:  # fsg.FrameInfo
        return {"type": "object", "title": "fsg.FrameInfo"}
    return cls.model_json_schema()


def _stamp(ns: int) -> dict:
    return {"sec": int(ns // 1_000_000_000), "nsec": int(ns % 1_000_000_000)}


def _png(img: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:
        raise ValueError("PNG encoding failed")
    return buf.tobytes()


def grasp_annotations(answer: dict, stamp_ns: int) -> dict:
    """foxglove.ImageAnnotations of an answer's ranked grasps: a closed rectangle each (closing line
    across, jaws along), the rank and quality as text; rank 1 green, the others orange."""
    points, texts = [], []
    for g in answer.get("grasps", []):
        p = g["pixel"]
        a, w = p["angle_rad"], max(p["width_px"], 2.0)
        u, v, j = (math.cos(a), -math.sin(a)), (math.sin(a), math.cos(a)), max(w / 4, 3)
        corners = [(p["x"] + u[0] * s + v[0] * t, p["y"] + u[1] * s + v[1] * t)
                   for s, t in ((-w / 2, -j), (w / 2, -j), (w / 2, j), (-w / 2, j))]
        colour = {"r": 0, "g": 1, "b": 0.4, "a": 1} if g["rank"] == 1 else {"r": 1, "g": 0.7, "b": 0, "a": 1}
        points.append({"timestamp": _stamp(stamp_ns), "type": 2, "points": [{"x": x, "y": y} for x, y in corners],
                       "outline_color": colour, "outline_colors": [], "fill_color": {"r": 0, "g": 0, "b": 0, "a": 0},
                       "thickness": 3 if g["rank"] == 1 else 2})
        texts.append({"timestamp": _stamp(stamp_ns), "position": {"x": p["x"] + j + 4, "y": p["y"] - j - 4},
                      "text": f"{g['rank']} q{g['quality']:.2f}", "font_size": 14, "text_color": colour,
                      "background_color": {"r": 0, "g": 0, "b": 0, "a": 0.5}})
    return {"circles": [], "points": points, "texts": texts}


class Recorder:
    """An MCAP file being written; every method is thread-safe (Zenoh callbacks call them)."""

    def __init__(self, path: str | Path, library: str = "fsg"):
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fh = open(self.path, "wb")  # noqa: SIM115 - closed by close()
        self._w = Writer(self._fh)
        self._w.start(profile=PROFILE, library=library)
        self._lock = threading.Lock()
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.frame_seq = 0
        self.closed = False
        for topic, schema in TOPICS.items():
            body = _FOXGLOVE.get(schema) or _fsg_schema(schema)
            sid = self._w.register_schema(schema, "jsonschema", json.dumps(body).encode())
            self._channels[topic] = self._w.register_channel(topic, "json", sid)

    def write(self, topic: str, message: dict, publish_ns: int | None = None, log_ns: int | None = None) -> None:
        log_ns = time.time_ns() if log_ns is None else int(log_ns)
        with self._lock:
            if self.closed:
                return
            seq = self._seq.get(topic, 0)
            self._w.add_message(self._channels[topic], log_time=log_ns, data=json.dumps(message).encode(),
                                publish_time=int(publish_ns if publish_ns is not None else log_ns), sequence=seq)
            self._seq[topic] = seq + 1
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def frame(self, frame: RGBDFrame, log_ns: int | None = None) -> int:
        """Record one RGB-D frame; returns its seq (answers name it)."""
        log_ns = time.time_ns() if log_ns is None else log_ns
        stamp = int(frame.stamp_ns or log_ns)
        with self._lock:
            self.frame_seq += 1
            seq = self.frame_seq
        k, cam = frame.intrinsics, frame.camera_id or "camera"
        rgb = _png(cv2.cvtColor(np.ascontiguousarray(frame.rgb), cv2.COLOR_RGB2BGR))
        depth = _png(np.clip(np.round(frame.depth_m() / DEPTH_UNIT_M), 0, 65535).astype(np.uint16))
        ts = _stamp(stamp)
        self.write("/camera/rgb", {"timestamp": ts, "frame_id": cam, "format": "png",
                                   "data": base64.b64encode(rgb).decode()}, stamp, log_ns)
        self.write("/camera/depth", {"timestamp": ts, "frame_id": cam, "format": "png",
                                     "data": base64.b64encode(depth).decode()}, stamp, log_ns)
        self.write("/camera/calibration", {
            "timestamp": ts, "frame_id": cam, "width": int(frame.rgb.shape[1]), "height": int(frame.rgb.shape[0]),
            "distortion_model": "plumb_bob", "D": [0, 0, 0, 0, 0], "K": [k.fx, 0, k.cx, 0, k.fy, k.cy, 0, 0, 1],
            "R": [1, 0, 0, 0, 1, 0, 0, 0, 1], "P": [k.fx, 0, k.cx, 0, 0, k.fy, k.cy, 0, 0, 0, 1, 0]}, stamp, log_ns)
        self.write("/camera/info", {
            "seq": seq, "camera_id": frame.camera_id, "stamp_ns": stamp, "fx": k.fx, "fy": k.fy, "cx": k.cx,
            "cy": k.cy, "depth_unit_m": DEPTH_UNIT_M,
            "T_world_camera": None if frame.T_world_camera is None else np.asarray(frame.T_world_camera).tolist(),
            "table_plane": None if frame.table_plane is None else [float(x) for x in frame.table_plane]},
            stamp, log_ns)
        return seq

    def answer(self, answer: dict, frame_seq: int | None = None, log_ns: int | None = None) -> None:
        log_ns = time.time_ns() if log_ns is None else log_ns
        body = {k: v for k, v in answer.items() if k != "overlay_png_base64"}
        self.write("/grasp/answer", {**body, "frame_seq": frame_seq}, log_ns, log_ns)
        self.write("/grasp/annotations", grasp_annotations(body, log_ns), log_ns, log_ns)

    def plan(self, plan, log_ns: int | None = None) -> None:
        d = plan.model_dump(mode="json") if hasattr(plan, "model_dump") else json.loads(plan)
        created = d.get("created_at")
        self.write("/cell/plans", d, int(created * 1e9) if isinstance(created, (int, float)) else None, log_ns)

    def status(self, ev, log_ns: int | None = None) -> None:
        d = ev.model_dump(mode="json") if hasattr(ev, "model_dump") else json.loads(ev)
        stamp = d.get("stamp")
        self.write("/cell/status", d, int(stamp * 1e9) if isinstance(stamp, (int, float)) else None, log_ns)

    def executor_state(self, st, log_ns: int | None = None) -> None:
        self.write("/cell/executor", st.model_dump(mode="json") if hasattr(st, "model_dump") else dict(st),
                   None, log_ns)

    def metadata(self, name: str, data: dict) -> None:
        """A metadata record: `data`'s values are written as strings (JSON for non-strings)."""
        with self._lock:
            if not self.closed:
                self._w.add_metadata(name, {str(k): v if isinstance(v, str) else json.dumps(v) for k, v in data.items()})

    def close(self) -> None:
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self._w.finish()
            self._fh.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@dataclass
class Entry:
    topic: str
    log_ns: int
    publish_ns: int
    message: dict


@dataclass
class Recording:
    """A recording read back: every entry in log-time order, and its frames rebuilt."""

    path: Path
    entries: list[Entry] = field(default_factory=list)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)  # name -> its key / value pairs

    def topic(self, name: str) -> list[dict]:
        return [e.message for e in self.entries if e.topic == name]

    def frames(self) -> list[RGBDFrame]:
        """The recorded RGB-D frames (depth float32 metres at 0.1 mm), with their info."""
        rgbs, depths = self.topic("/camera/rgb"), self.topic("/camera/depth")
        out = []
        for info, rgb_msg, depth_msg in zip(self.topic("/camera/info"), rgbs, depths):
            rgb = cv2.imdecode(np.frombuffer(base64.b64decode(rgb_msg["data"]), np.uint8), cv2.IMREAD_COLOR)
            d = cv2.imdecode(np.frombuffer(base64.b64decode(depth_msg["data"]), np.uint8), cv2.IMREAD_UNCHANGED)
            h, w = d.shape
            intr = CameraIntrinsics(info["fx"], info["fy"], info["cx"], info["cy"], w, h, 0.001)
            T = np.array(info["T_world_camera"]) if info["T_world_camera"] is not None else None
            plane = tuple(info["table_plane"]) if info["table_plane"] is not None else None
            out.append(RGBDFrame(cv2.cvtColor(rgb, cv2.COLOR_BGR2RGB), d.astype(np.float32) * np.float32(
                info["depth_unit_m"]), intr, T, plane, info["stamp_ns"], info["camera_id"] or ""))
        return out


def read_recording(path: str | Path) -> Recording:
    """Every message of an fsg MCAP recording, in log-time order (ValueError for another profile)."""
    from mcap.reader import make_reader

    rec = Recording(Path(path))
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        profile = reader.get_header().profile
        if profile != PROFILE:
            raise ValueError(f"{path}: an MCAP file of profile {profile!r}, not an fsg recording")
        for _schema, channel, msg in reader.iter_messages(log_time_order=True):
            rec.entries.append(Entry(channel.topic, msg.log_time, msg.publish_time, json.loads(msg.data)))
        for m in reader.iter_metadata():
            rec.metadata[m.name] = dict(m.metadata)
    return rec
