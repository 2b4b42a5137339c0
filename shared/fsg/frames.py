"""Binary layout of one RGB-D frame with its camera info (Zenoh camera queryable payload).

All fields little-endian. A fixed 256-byte header, then the RGB payload, then the depth payload:

| offset | type        | field                                                        |
|-------:|-------------|--------------------------------------------------------------|
| 0      | char[4]     | magic "FSGF"                                                 |
| 4      | uint16      | layout version (1)                                           |
| 6      | uint16      | flags: bit0 T_world_camera present, bit1 table plane present,|
|        |             | bit2 depth already filtered on the device                    |
| 8      | uint32      | width W (px)                                                 |
| 12     | uint32      | height H (px)                                                |
| 16     | uint8       | rgb encoding: 1 = rgb8 (H*W*3 bytes, row-major, R G B)       |
| 17     | uint8       | depth encoding: 1 = float32 metres, 2 = uint16 * depth_scale |
| 18     | uint16      | reserved (0)                                                 |
| 20     | uint32      | reserved (0)                                                 |
| 24     | uint64      | stamp, nanoseconds since the Unix epoch                      |
| 32     | float64[4]  | fx, fy, cx, cy (px)                                          |
| 64     | float64     | depth_scale (metres per uint16 unit)                         |
| 72     | float64[16] | T_world_camera, row-major (p_world = T p_camera)             |
| 200    | float64[4]  | table plane a, b, c, d (camera frame)                        |
| 232    | uint64      | rgb payload length in bytes                                  |
| 240    | uint64      | depth payload length in bytes                                |
| 248    | char[8]     | camera id, ASCII, NUL padded                                 |
| 256    | bytes       | rgb payload, then depth payload (row-major, 0 or NaN invalid)|
"""

from __future__ import annotations

import struct
import time
from dataclasses import dataclass

import numpy as np

from .geometry import CameraIntrinsics, check_rigid

MAGIC = b"FSGF"
LAYOUT_VERSION = 1
HEADER_SIZE = 256
_HEADER = struct.Struct("<4sHHIIBBHIQ4dd16d4dQQ8s")
assert _HEADER.size == HEADER_SIZE
FLAG_T, FLAG_PLANE, FLAG_DEPTH_FILTERED = 1, 2, 4
RGB8 = 1
DEPTH_F32 = 1
DEPTH_U16 = 2
MAX_PIXELS = 4096 * 4096


class FrameError(ValueError):
    """A frame payload that does not follow the layout."""


@dataclass
class RGBDFrame:
    """rgb (H, W, 3) uint8; depth (H, W) float32 metres or uint16 units; camera info.
    depth_filtered: the device already filtered the depth (e.g. RealSense post-processing), so the
    service skips its own spatial and temporal filters for it (CameraInfo.depth_filtered)."""

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: CameraIntrinsics
    T_world_camera: np.ndarray | None = None
    table_plane: tuple[float, float, float, float] | None = None
    stamp_ns: int = 0
    camera_id: str = ""
    depth_filtered: bool = False

    def depth_m(self) -> np.ndarray:
        """Depth in metres, float32, invalid pixels 0."""
        if self.depth.dtype == np.uint16:
            return self.depth.astype(np.float32) * np.float32(self.intrinsics.depth_scale)
        d = self.depth.astype(np.float32, copy=True)
        d[~np.isfinite(d)] = 0.0
        return d


def encode_frame(frame: RGBDFrame) -> bytes:
    rgb = np.ascontiguousarray(frame.rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise FrameError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    h, w = rgb.shape[:2]
    depth = np.ascontiguousarray(frame.depth)
    if depth.shape != (h, w):
        raise FrameError(f"depth shape {depth.shape} differs from rgb {(h, w)}")
    if depth.dtype == np.uint16:
        enc, dbytes = DEPTH_U16, depth.astype("<u2").tobytes()
    elif depth.dtype == np.float32:
        enc, dbytes = DEPTH_F32, depth.astype("<f4").tobytes()
    else:
        raise FrameError(f"depth must be float32 metres or uint16, got {depth.dtype}")
    flags = 0
    T = np.eye(4)
    if frame.T_world_camera is not None:
        T = check_rigid(frame.T_world_camera)
        flags |= FLAG_T
    plane = (0.0, 0.0, 0.0, 0.0)
    if frame.table_plane is not None:
        plane = tuple(float(x) for x in frame.table_plane)
        flags |= FLAG_PLANE
    if frame.depth_filtered:
        flags |= FLAG_DEPTH_FILTERED
    k = frame.intrinsics
    cam_id = frame.camera_id.encode("ascii", "replace")[:8]
    header = _HEADER.pack(MAGIC, LAYOUT_VERSION, flags, w, h, RGB8, enc, 0, 0,
                          int(frame.stamp_ns or time.time_ns()), k.fx, k.fy, k.cx, k.cy, k.depth_scale,
                          *T.reshape(-1).tolist(), *plane, rgb.nbytes, len(dbytes), cam_id)
    return header + rgb.tobytes() + dbytes


def decode_frame(payload: bytes) -> RGBDFrame:
    buf = memoryview(payload)
    if len(buf) < HEADER_SIZE:
        raise FrameError(f"frame shorter than its {HEADER_SIZE}-byte header ({len(buf)} bytes)")
    (magic, version, flags, w, h, rgb_enc, depth_enc, _r0, _r1, stamp, fx, fy, cx, cy, ds,
     *rest) = _HEADER.unpack_from(buf, 0)
    T = np.array(rest[:16], dtype=np.float64).reshape(4, 4)
    plane = tuple(rest[16:20])
    rgb_len, depth_len, cam_id = rest[20], rest[21], rest[22]
    if magic != MAGIC:
        raise FrameError(f"bad magic {magic!r}, expected {MAGIC!r}")
    if version != LAYOUT_VERSION:
        raise FrameError(f"unsupported frame layout version {version}")
    if w == 0 or h == 0 or w * h > MAX_PIXELS:
        raise FrameError(f"bad frame size {w}x{h}")
    if rgb_enc != RGB8:
        raise FrameError(f"unsupported rgb encoding {rgb_enc}")
    bpp = {DEPTH_F32: 4, DEPTH_U16: 2}.get(depth_enc)
    if bpp is None:
        raise FrameError(f"unsupported depth encoding {depth_enc}")
    if rgb_len != w * h * 3 or depth_len != w * h * bpp:
        raise FrameError("payload lengths do not match the frame size")
    if len(buf) != HEADER_SIZE + rgb_len + depth_len:
        raise FrameError(f"frame is {len(buf)} bytes, header announces {HEADER_SIZE + rgb_len + depth_len}")
    rgb = np.frombuffer(buf, np.uint8, rgb_len, HEADER_SIZE).reshape(h, w, 3).copy()
    dtype = "<f4" if depth_enc == DEPTH_F32 else "<u2"
    depth = np.frombuffer(buf, dtype, w * h, HEADER_SIZE + rgb_len).reshape(h, w)
    depth = depth.astype(np.float32 if depth_enc == DEPTH_F32 else np.uint16)
    intr = CameraIntrinsics(fx, fy, cx, cy, w, h, ds)
    return RGBDFrame(rgb, depth, intr, check_rigid(T) if flags & FLAG_T else None,
                     plane if flags & FLAG_PLANE else None, stamp, cam_id.rstrip(b"\0").decode("ascii", "replace"),
                     bool(flags & FLAG_DEPTH_FILTERED))
