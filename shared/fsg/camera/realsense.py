"""`RealSenseSource`: an Intel RealSense (D4xx) through `pyrealsense2` (extra `realsense`).

Streams colour (rgb8) and depth (z16) at one resolution and rate, optionally the device's own
post-processing (depth -> disparity, spatial, temporal, disparity -> depth, hole filling; applied
to the depth frame before the alignment, as librealsense recommends), then aligns depth to colour
(`rs.align(rs.stream.color)`). Each frame: rgb (H, W, 3) uint8 R G B; depth (H, W) uint16 in device
units, `intrinsics.depth_scale` metres each (the depth sensor's `get_depth_scale()`), 0 = no depth;
intrinsics = the colour stream's (px), since depth is aligned to it; stamp = receipt time (ns since
the epoch). The colour stream's distortion coefficients are logged when non-zero (the service
assumes a pinhole; RealSense colour streams are rectified to near zero).

With the device filters on (`filters=True`) each frame says so (`RGBDFrame.depth_filtered`, the
frame header's flag, camera JSON `depth_filtered`), and the service skips its own spatial and
temporal filters for it: the depth is filtered once.

Only these pyrealsense2 names are used (a fake of them is in tests/camera/fake_realsense.py,
checked against the installed bindings): context, pipeline(ctx), config.enable_stream /
enable_device, pipeline.start / stop / wait_for_frames, pipeline_profile.get_device / get_stream,
device.first_depth_sensor / get_info, depth_sensor.get_depth_scale, stream_profile.
as_video_stream_profile / fps, video_stream_profile.get_intrinsics (fx, fy, ppx, ppy, width,
height, coeffs), align.process, composite_frame.get_color_frame / get_depth_frame, frame.get_data /
as_frameset, the filters' process, and the enums stream, format, camera_info.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from ..frames import RGBDFrame
from ..geometry import CameraIntrinsics
from .source import CameraError, CameraInputError, DeviceLost

log = logging.getLogger("fsg.camera.realsense")


def import_pyrealsense2():
    try:
        import pyrealsense2 as rs
    except ImportError as exc:
        raise CameraInputError(
            f"--driver realsense needs pyrealsense2 ({exc}); install the extra: pip install 'fsg-cell[realsense]' "
            "(on Linux it also needs libusb-1.0)") from None
    return rs


class RealSenseSource:
    """One RealSense device (module docstring). width x height px at fps Hz; serial: the device's
    serial number (default: the first one found); filters: the device's post-processing chain on
    depth; rs: the pyrealsense2 module (tests pass a fake)."""

    def __init__(self, width: int = 640, height: int = 480, fps: int = 30, serial: str | None = None,
                 filters: bool = False, rs=None):
        for name, v in (("width", width), ("height", height), ("fps", fps)):
            if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
                raise CameraInputError(f"realsense {name} must be a positive integer, got {v!r}")
        self.width, self.height, self.fps = width, height, fps
        self.serial = serial
        self.filters = filters
        self._rs = rs
        self.period_s = 1.0 / fps
        self._pipe = None
        self._align = None
        self._chain: list = []
        self.intrinsics: CameraIntrinsics | None = None
        self.device_name = ""
        self.device_serial = ""

    @property
    def rs(self):
        if self._rs is None:
            self._rs = import_pyrealsense2()
        return self._rs

    def open(self) -> None:
        rs = self.rs
        self.close()
        cfg = rs.config()
        if self.serial:
            cfg.enable_device(self.serial)
        cfg.enable_stream(rs.stream.color, self.width, self.height, rs.format.rgb8, self.fps)
        cfg.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        pipe = rs.pipeline(rs.context())
        try:
            profile = pipe.start(cfg)
        except RuntimeError as exc:  # no device, busy, or the mode is not offered
            raise CameraError(f"cannot start the RealSense pipeline "
                              f"({self.width}x{self.height} @ {self.fps} Hz{', serial ' + self.serial if self.serial else ''}): {exc}") from None
        try:
            device = profile.get_device()
            depth_scale = float(device.first_depth_sensor().get_depth_scale())
            self.device_name = str(device.get_info(rs.camera_info.name))
            self.device_serial = str(device.get_info(rs.camera_info.serial_number))
            color = profile.get_stream(rs.stream.color).as_video_stream_profile()
            k = color.get_intrinsics()
            if (k.width, k.height) != (self.width, self.height):
                raise CameraError(f"colour stream is {k.width}x{k.height}, asked {self.width}x{self.height}")
            if any(abs(c) > 1e-6 for c in list(k.coeffs)):
                log.warning("RealSense colour stream has distortion coefficients %s (the service assumes a pinhole)",
                            [round(float(c), 5) for c in k.coeffs])
            self.intrinsics = CameraIntrinsics(float(k.fx), float(k.fy), float(k.ppx), float(k.ppy),
                                               int(k.width), int(k.height), depth_scale)
            self.period_s = 1.0 / max(int(color.fps()), 1)
        except RuntimeError as exc:
            pipe.stop()
            raise CameraError(f"RealSense device query failed: {exc}") from None
        self._align = rs.align(rs.stream.color)
        self._chain = ([rs.disparity_transform(True), rs.spatial_filter(), rs.temporal_filter(),
                        rs.disparity_transform(False), rs.hole_filling_filter()] if self.filters else [])
        self._pipe = pipe

    def describe(self) -> str:
        k = self.intrinsics
        return (f"RealSense {self.device_name} serial {self.device_serial}, {self.width}x{self.height} @ "
                f"{1.0 / self.period_s:.0f} Hz, fx {k.fx:.1f} fy {k.fy:.1f} cx {k.cx:.1f} cy {k.cy:.1f}, "
                f"depth scale {k.depth_scale:g} m, device filters {'on' if self.filters else 'off'}")

    def read(self, timeout_s: float = 5.0) -> RGBDFrame:
        if self._pipe is None:
            raise DeviceLost("RealSense pipeline not started")
        try:
            frames = self._pipe.wait_for_frames(int(max(timeout_s, 0.001) * 1000))
            for f in self._chain:
                frames = f.process(frames).as_frameset()
            aligned = self._align.process(frames)
            color, depth = aligned.get_color_frame(), aligned.get_depth_frame()
            if not color or not depth:
                raise DeviceLost("frameset without a colour or a depth frame")
            rgb = np.asanyarray(color.get_data()).copy()
            d = np.asanyarray(depth.get_data()).copy()
        except RuntimeError as exc:  # timeout or the device went away
            raise DeviceLost(str(exc)) from None
        if rgb.shape != (self.height, self.width, 3) or d.shape != (self.height, self.width) or d.dtype != np.uint16:
            raise DeviceLost(f"unexpected frame shapes rgb {rgb.shape} depth {d.shape} {d.dtype}")
        return RGBDFrame(rgb, d, self.intrinsics, stamp_ns=time.time_ns(), depth_filtered=self.filters)

    def close(self) -> None:
        pipe, self._pipe = self._pipe, None
        if pipe is not None:
            try:
                pipe.stop()
            except RuntimeError:  # already stopped / device gone
                pass
