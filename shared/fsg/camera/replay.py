"""The replay layout (recorded RGB-D frames on disk) and `ReplaySource`, which plays it.

Layout of a replay directory DIR:

    DIR/replay.json            optional: {"fps": 10.0}  (playback rate when the frames carry no stamps)
    DIR/<name>/rgb.png         colour, 8-bit, 3 channels (stored B G R as OpenCV writes PNGs)
    DIR/<name>/depth.png       depth, 16-bit single channel, metres = value * depth_scale, 0 = invalid,
                               aligned to rgb.png (same size)
    DIR/<name>/camera.json     the `POST /grasp` camera JSON (fsg.schemas.CameraInfo): fx, fy, cx, cy (px),
                               depth_scale (m per unit), optional T_world_camera (row-major 4x4,
                               p_world = T p_camera, metres), optional table_plane (a, b, c, d, camera
                               frame), optional depth_filtered (true: filtered on the device, the
                               service's filters off); optional extra field stamp_ns (capture
                               time, ns since the Unix epoch), which POST /grasp ignores

Frames are the sub-directories in name order (zero-padded numbers sort right). They play at the
rate of their stamps (median interval) when every frame has one and they increase, else at
replay.json's fps, else 10 Hz; an explicit fps overrides both. Playback loops. A played frame is
stamped with the time it is served (ns since the epoch), as a live camera's would be.

`export_dataset(...)` writes this layout from `fsg data generate` output; `write_frame(...)`
writes one `RGBDFrame` (used by the export and by `fsg camera record`).
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from ..frames import RGBDFrame
from ..geometry import CameraIntrinsics, GeometryError, check_rigid
from .source import CameraInputError, read_json_file

DEFAULT_FPS = 10.0
FILES = ("rgb.png", "depth.png", "camera.json")


def _cv2():
    import cv2
    return cv2


def read_camera_json(path: Path) -> dict:
    """camera.json -> {"intrinsics": (fx, fy, cx, cy), "depth_scale", "T_world_camera" (4x4 | None),
    "table_plane" (4-tuple | None), "stamp_ns" (int | None), "depth_filtered" (bool)}. CameraInputError
    names the file and field."""
    from pydantic import ValidationError

    from ..schemas import CameraInfo

    raw = read_json_file(path, object_hint=" with fx, fy, cx, cy, depth_scale")
    try:
        info = CameraInfo.model_validate(raw)
    except ValidationError as exc:
        err = exc.errors()[0]
        field = ".".join(str(p) for p in err.get("loc", ())) or "camera"
        raise CameraInputError(f"{path}: {field}: {err.get('msg')}") from None
    stamp = raw.get("stamp_ns")
    if stamp is not None and (isinstance(stamp, bool) or not isinstance(stamp, int) or stamp < 0):
        raise CameraInputError(f"{path}: stamp_ns must be a non-negative integer (ns since the epoch), got {stamp!r}")
    T = None
    if info.T_world_camera is not None:
        T = np.array(info.T_world_camera, dtype=np.float64)
    plane = tuple(float(v) for v in info.table_plane) if info.table_plane is not None else None
    return {"intrinsics": (info.fx, info.fy, info.cx, info.cy), "depth_scale": float(info.depth_scale),
            "T_world_camera": T, "table_plane": plane, "stamp_ns": stamp, "depth_filtered": info.depth_filtered}


def read_frame_dir(d: Path, camera_id: str = "") -> RGBDFrame:
    """One frame directory -> RGBDFrame (depth uint16). CameraInputError names the bad file."""
    cv2 = _cv2()
    d = Path(d)
    cam = read_camera_json(d / "camera.json")
    rgb_path, depth_path = d / "rgb.png", d / "depth.png"
    for p in (rgb_path, depth_path):
        if not p.is_file():
            raise CameraInputError(f"{p}: missing")
    bgr = cv2.imread(str(rgb_path), cv2.IMREAD_UNCHANGED)
    if bgr is None:
        raise CameraInputError(f"{rgb_path}: not a readable image")
    if bgr.dtype != np.uint8 or bgr.ndim != 3 or bgr.shape[2] not in (3, 4):
        raise CameraInputError(f"{rgb_path}: must be 8-bit colour (3 channels), got {bgr.dtype} shape {bgr.shape}")
    rgb = np.ascontiguousarray(cv2.cvtColor(bgr, cv2.COLOR_BGRA2RGB if bgr.shape[2] == 4 else cv2.COLOR_BGR2RGB))
    depth = cv2.imread(str(depth_path), cv2.IMREAD_UNCHANGED)
    if depth is None:
        raise CameraInputError(f"{depth_path}: not a readable image")
    if depth.dtype != np.uint16 or depth.ndim != 2:
        raise CameraInputError(f"{depth_path}: must be 16-bit single-channel (uint16 x depth_scale m), "
                               f"got {depth.dtype} shape {depth.shape}")
    if depth.shape != rgb.shape[:2]:
        raise CameraInputError(f"{depth_path}: size {depth.shape[1]}x{depth.shape[0]} differs from rgb.png "
                               f"{rgb.shape[1]}x{rgb.shape[0]} (depth must be aligned to colour)")
    fx, fy, cx, cy = cam["intrinsics"]
    h, w = depth.shape
    intr = CameraIntrinsics(fx, fy, cx, cy, w, h, cam["depth_scale"])
    return RGBDFrame(rgb, depth, intr, cam["T_world_camera"], cam["table_plane"], cam["stamp_ns"] or 0, camera_id,
                     cam["depth_filtered"])


def list_frames(root) -> list[Path]:
    """The frame sub-directories of a replay directory, in name order. CameraInputError if none."""
    root = Path(root)
    if not root.is_dir():
        raise CameraInputError(f"{root}: replay directory not found")
    frames = sorted(p for p in root.iterdir() if p.is_dir())
    if not frames:
        raise CameraInputError(f"{root}: no frame sub-directories (each with {', '.join(FILES)})")
    for p in frames:
        missing = [f for f in FILES if not (p / f).is_file()]
        if missing:
            raise CameraInputError(f"{p}: missing {', '.join(missing)}")
    return frames


def _replay_fps(root: Path) -> float | None:
    p = root / "replay.json"
    if not p.exists():
        return None
    try:
        fps = json.loads(p.read_text()).get("fps")
    except (OSError, json.JSONDecodeError, AttributeError) as exc:
        raise CameraInputError(f"{p}: not a JSON object ({exc})") from None
    if fps is None:
        return None
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0:
        raise CameraInputError(f"{p}: fps must be a positive number (frames per second), got {fps!r}")
    return float(fps)


class ReplaySource:
    """Plays a replay directory (module docstring) as a camera, looping.

    All frames are validated on `open()` (camera.json of each; the images of the first), each
    image is decoded when it is played. `fps` (frames per second) overrides the recorded rate.
    `T_world_camera` (4x4, camera-to-world, metres), when given, replaces the recorded extrinsic
    (the node passes the calibration file's)."""

    def __init__(self, root, camera_id: str = "replay", fps: float | None = None, loop: bool = True):
        self.root = Path(root)
        self.camera_id = camera_id
        if fps is not None and not (math.isfinite(fps) and fps > 0):
            raise CameraInputError(f"fps must be > 0, got {fps}")
        self._fps_override = fps
        self.loop = loop
        self.frames: list[Path] = []
        self.intervals_s: list[float] = []
        self.period_s = 1.0 / (fps or DEFAULT_FPS)
        self._i = 0
        self._next_t: float | None = None
        self._open = False

    def open(self) -> None:
        self.frames = list_frames(self.root)
        stamps = [read_camera_json(p / "camera.json")["stamp_ns"] for p in self.frames]
        read_frame_dir(self.frames[0])  # the images of the first frame decode
        if self._fps_override:
            period = 1.0 / self._fps_override
            self.intervals_s = [period] * len(self.frames)
        elif all(s is not None for s in stamps) and len(stamps) > 1 and all(b > a for a, b in zip(stamps, stamps[1:])):
            gaps = [(b - a) * 1e-9 for a, b in zip(stamps, stamps[1:])]
            median = float(np.median(gaps))
            self.intervals_s = gaps + [median]  # the loop's wrap-around waits one median interval
            period = median
        else:
            period = 1.0 / (_replay_fps(self.root) or DEFAULT_FPS)
            self.intervals_s = [period] * len(self.frames)
        self.period_s = period
        self._i = 0
        self._next_t = None
        self._open = True

    def describe(self) -> str:
        return f"replay {self.root} ({len(self.frames)} frames at {1.0 / self.period_s:.3g} Hz, looping={self.loop})"

    def read(self, timeout_s: float = 5.0) -> RGBDFrame:
        if not self._open:
            raise CameraInputError("replay source read before open()")
        if self._i >= len(self.frames):
            if not self.loop:
                raise EOFError(f"{self.root}: end of the recording ({len(self.frames)} frames)")
            self._i = 0
        now = time.monotonic()
        if self._next_t is None:
            self._next_t = now
        wait = self._next_t - now
        if wait > timeout_s:
            time.sleep(timeout_s)
            raise TimeoutError(f"replay: next frame due in {wait:.3f} s (> timeout {timeout_s} s)")
        if wait > 0:
            time.sleep(wait)
        frame = read_frame_dir(self.frames[self._i], self.camera_id)
        frame.stamp_ns = time.time_ns()
        self._next_t = max(self._next_t + self.intervals_s[self._i], time.monotonic() - 1.0)
        self._i += 1
        return frame

    def close(self) -> None:
        self._open = False


# ----------------------------------------------------------------------------- writing

def write_frame(d, frame: RGBDFrame, stamp_ns: int | None = None) -> Path:
    """Write one frame directory (rgb.png, depth.png, camera.json). float32 depth (metres) is
    stored as uint16 units of `frame.intrinsics.depth_scale`, rounded; depths that do not fit
    (> 65535 units) or are not finite become 0 (invalid)."""
    cv2 = _cv2()
    d = Path(d)
    d.mkdir(parents=True, exist_ok=True)
    k = frame.intrinsics
    depth = frame.depth
    if depth.dtype != np.uint16:
        m = np.asarray(depth, np.float64) / k.depth_scale
        m[~np.isfinite(m) | (m < 0) | (m > 65535)] = 0
        depth = np.round(m).astype(np.uint16)
    if not cv2.imwrite(str(d / "rgb.png"), cv2.cvtColor(np.ascontiguousarray(frame.rgb), cv2.COLOR_RGB2BGR)):
        raise OSError(f"{d / 'rgb.png'}: cannot write")
    if not cv2.imwrite(str(d / "depth.png"), depth):
        raise OSError(f"{d / 'depth.png'}: cannot write")
    cam = {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "depth_scale": k.depth_scale}
    if frame.T_world_camera is not None:
        cam["T_world_camera"] = np.asarray(frame.T_world_camera, float).tolist()
    if frame.table_plane is not None:
        cam["table_plane"] = [float(v) for v in frame.table_plane]
    if frame.depth_filtered:
        cam["depth_filtered"] = True
    stamp = stamp_ns if stamp_ns is not None else frame.stamp_ns
    if stamp:
        cam["stamp_ns"] = int(stamp)
    (d / "camera.json").write_text(json.dumps(cam, indent=1))
    return d


def export_dataset(data_dir, out_dir, limit: int | None = None, fps: float = DEFAULT_FPS,
                   depth_scale: float = 0.001, depth_key: str = "depth") -> int:
    """Write scenes of an `fsg data generate` directory as a replay directory: frame i is
    `out_dir/<i:06d>/`, stamped i / fps seconds apart; depth is the scene's sensor depth
    (`depth_key="depth_ideal"`: the true depth) in uint16 units of `depth_scale` metres.
    Returns the number of frames written."""
    from ..sim.dataset_files import DatasetError
    from ..sim.dataset_reader import load_dataset

    if not (math.isfinite(fps) and fps > 0):
        raise CameraInputError(f"fps must be > 0, got {fps}")
    if not (math.isfinite(depth_scale) and depth_scale > 0):
        raise CameraInputError(f"depth_scale must be > 0 (metres per unit), got {depth_scale}")
    try:
        ds = load_dataset(data_dir)
    except DatasetError as exc:
        raise CameraInputError(str(exc)) from None
    n = len(ds) if limit is None else min(limit, len(ds))
    if n <= 0:
        raise CameraInputError(f"{data_dir}: no scenes to export (limit {limit})")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.time_ns()
    period_ns = int(round(1e9 / fps))
    for i in range(n):
        s = ds[i]
        if depth_key not in s:
            raise CameraInputError(f"{data_dir}: scenes have no {depth_key!r} image")
        fx, fy, cx, cy = (float(v) for v in s["intrinsics"])
        h, w = s["rgb"].shape[:2]
        try:
            T = check_rigid(s["T_world_camera"])
        except GeometryError:
            T = None
        frame = RGBDFrame(s["rgb"], s[depth_key].astype(np.float32), CameraIntrinsics(fx, fy, cx, cy, w, h, depth_scale),
                          T, tuple(float(v) for v in s["table_plane"]))
        write_frame(out / f"{i:06d}", frame, stamp_ns=t0 + i * period_ns)
    (out / "replay.json").write_text(json.dumps({"fps": fps, "source": str(data_dir), "frames": n}, indent=1))
    return n
