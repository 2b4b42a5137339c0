"""A fake of the few pyrealsense2 classes `fsg.camera.realsense` uses (the one allowed fake: no
RealSense here). Same class, method and parameter names as pyrealsense2 2.5x
(test_realsense.py checks them against the installed bindings when they import). A `FakeDevice`
stands for the hardware: `plugged` False makes `pipeline.start` fail with "No device connected"
and a running `wait_for_frames` time out, as librealsense does on an unplug."""

from __future__ import annotations

import enum
import threading
import time
from types import SimpleNamespace

import numpy as np


class stream(enum.Enum):  # noqa: N801 - pyrealsense2's names
    any = 0
    depth = 1
    color = 2


class format(enum.Enum):  # noqa: N801,A001
    any = 0
    z16 = 1
    rgb8 = 5


class camera_info(enum.Enum):  # noqa: N801
    name = 0
    serial_number = 1


class FakeDevice:
    """The hardware: intrinsics of a D435 colour stream at 640 x 480, depth scale 1 mm; a table
    at `table_m` with a 40 mm box in the middle; `plugged` toggles the USB connection."""

    def __init__(self, width=640, height=480, fx=615.2, fy=614.9, cx=321.7, cy=238.4, depth_scale=0.001,
                 table_m=1.0, serial="123456789012", name="Intel RealSense D435"):
        self.width, self.height = width, height
        self.fx, self.fy, self.cx, self.cy = fx, fy, cx, cy
        self.depth_scale = depth_scale
        self.table_m = table_m
        self.serial, self.name = serial, name
        self.plugged = True
        self.streaming = False
        self.frame_number = 0
        self.starts = 0
        self.lock = threading.Lock()
        self.fps = 30

    def make(self):
        self.frame_number += 1
        h, w = self.height, self.width
        depth = np.full((h, w), round(self.table_m / self.depth_scale), np.uint16)
        depth[h // 2 - 30:h // 2 + 30, w // 2 - 30:w // 2 + 30] = round((self.table_m - 0.04) / self.depth_scale)
        depth[:4, :] = 0  # invalid rows, as a real sensor has
        rgb = np.zeros((h, w, 3), np.uint8)
        rgb[..., 0] = (np.arange(w) * 255 // w)[None, :]
        rgb[..., 1] = (np.arange(h) * 255 // h)[:, None]
        rgb[..., 2] = self.frame_number % 256
        return rgb, depth


_DEVICES: list[FakeDevice] = []
LAST: dict = {}  # what the last align.process saw: aligned_to, filtered (the filter chain's names)


def plug(device: FakeDevice) -> None:
    """Make `device` the one a fake context finds (tests call this)."""
    _DEVICES.clear()
    _DEVICES.append(device)


class BufData:
    def __init__(self, arr):
        self._arr = arr

    def __array__(self, dtype=None, copy=None):
        return self._arr if dtype is None else self._arr.astype(dtype)


class frame:  # noqa: N801
    def __init__(self, data=None, kind=None, number=0):
        self._data, self._kind, self._number = data, kind, number

    def __bool__(self):
        return self._data is not None

    def get_data(self):
        return BufData(self._data)

    def get_timestamp(self):
        return time.time() * 1000.0

    def get_frame_number(self):
        return self._number

    def as_frameset(self):
        return self


class composite_frame(frame):  # noqa: N801
    def __init__(self, color, depth, number=0, aligned_to=None, filtered=()):
        super().__init__(True, "frameset", number)
        self.color, self.depth = color, depth
        self.aligned_to = aligned_to
        self.filtered = tuple(filtered)

    def get_color_frame(self, index=0):
        return self.color

    def get_depth_frame(self):
        return self.depth


class intrinsics:  # noqa: N801
    def __init__(self):
        self.width = self.height = 0
        self.ppx = self.ppy = self.fx = self.fy = 0.0
        self.model = "inverse_brown_conrady"
        self.coeffs = [0.0] * 5


class stream_profile:  # noqa: N801
    def __init__(self, device: FakeDevice, kind: stream):
        self._device, self._kind = device, kind

    def as_video_stream_profile(self):
        return video_stream_profile(self._device, self._kind)

    def fps(self):
        return self._device.fps


class video_stream_profile(stream_profile):  # noqa: N801
    def get_intrinsics(self):
        d = self._device
        k = intrinsics()
        k.width, k.height, k.fx, k.fy, k.ppx, k.ppy = d.width, d.height, d.fx, d.fy, d.cx, d.cy
        return k


class depth_sensor:  # noqa: N801
    def __init__(self, device):
        self._device = device

    def get_depth_scale(self):
        return self._device.depth_scale


class device:  # noqa: N801
    def __init__(self, d: FakeDevice):
        self._d = d

    def first_depth_sensor(self):
        return depth_sensor(self._d)

    def get_info(self, info):
        return {camera_info.name: self._d.name, camera_info.serial_number: self._d.serial}[info]


class pipeline_profile:  # noqa: N801
    def __init__(self, d: FakeDevice):
        self._d = d

    def get_device(self):
        return device(self._d)

    def get_stream(self, stream_type, stream_index=-1):
        return stream_profile(self._d, stream_type)


class context:  # noqa: N801
    def __init__(self, json_settings=None):
        self.devices = [d for d in _DEVICES if d.plugged]

    def query_devices(self):
        return list(self.devices)


class config:  # noqa: N801
    def __init__(self):
        self.streams = []
        self.serial = None

    def enable_stream(self, stream_type, width, height, format, framerate):  # noqa: A002 - binding's name
        self.streams.append((stream_type, width, height, format, framerate))

    def enable_device(self, serial):
        self.serial = serial


class pipeline:  # noqa: N801
    def __init__(self, ctx=None):
        self.ctx = ctx or context()
        self._d: FakeDevice | None = None

    def start(self, config):
        devs = [d for d in _DEVICES if d.plugged and (config.serial is None or d.serial == config.serial)]
        if not devs:
            raise RuntimeError("No device connected")
        d = devs[0]
        for (kind, w, h, fmt, fps) in config.streams:
            if (w, h) != (d.width, d.height) or fps != d.fps:
                raise RuntimeError("Couldn't resolve requests")
            assert fmt == {stream.color: format.rgb8, stream.depth: format.z16}[kind]
        d.streaming = True
        d.starts += 1
        self._d = d
        return pipeline_profile(d)

    def stop(self):
        if self._d is None:
            raise RuntimeError("stop() cannot be called before start()")
        self._d.streaming = False
        self._d = None

    def wait_for_frames(self, timeout_ms=5000):
        d = self._d
        if d is None:
            raise RuntimeError("wait_for_frames cannot be called before start()")
        t_end = time.monotonic() + timeout_ms / 1000.0
        time.sleep(1.0 / d.fps)
        while not d.plugged:  # an unplugged device delivers nothing until the timeout
            if time.monotonic() >= t_end:
                raise RuntimeError(f"Frame didn't arrive within {timeout_ms}")
            time.sleep(0.005)
        rgb, dep = d.make()
        return composite_frame(frame(rgb, "color", d.frame_number), frame(dep, "depth", d.frame_number),
                               d.frame_number)


class align:  # noqa: N801
    def __init__(self, align_to):
        self.align_to = align_to

    def process(self, frames):
        LAST.update(aligned_to=self.align_to, filtered=frames.filtered)
        return composite_frame(frames.color, frames.depth, frames._number, aligned_to=self.align_to,
                               filtered=frames.filtered)


class filter:  # noqa: N801,A001
    name = "filter"

    def __init__(self):
        pass

    def process(self, frame):
        return composite_frame(frame.color, frame.depth, frame._number, filtered=frame.filtered + (self.name,))


class spatial_filter(filter):  # noqa: N801
    name = "spatial"


class temporal_filter(filter):  # noqa: N801
    name = "temporal"


class hole_filling_filter(filter):  # noqa: N801
    name = "hole_filling"


class disparity_transform(filter):  # noqa: N801
    def __init__(self, transform_to_disparity=True):
        self.name = "to_disparity" if transform_to_disparity else "to_depth"


def module() -> SimpleNamespace:
    """The fake as a module-like namespace for RealSenseSource(rs=...)."""
    return SimpleNamespace(stream=stream, format=format, camera_info=camera_info, context=context,
                           pipeline=pipeline, config=config, align=align, spatial_filter=spatial_filter,
                           temporal_filter=temporal_filter, hole_filling_filter=hole_filling_filter,
                           disparity_transform=disparity_transform, intrinsics=intrinsics)
