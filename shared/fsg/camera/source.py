"""The interface of a frame source (a camera driver) and its errors.

A source is opened, read frame by frame and closed; `CameraNode` owns the loop, the retries and
the Zenoh side. Each `read` returns an `fsg.frames.RGBDFrame`: rgb (H, W, 3) uint8 R G B, depth
(H, W) uint16 in units of `intrinsics.depth_scale` metres (0 = invalid) aligned to the colour
image, colour intrinsics in pixels, optional `T_world_camera` (camera-to-world, metres) and the
capture stamp in nanoseconds since the Unix epoch.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Protocol, runtime_checkable

from ..frames import RGBDFrame


class CameraError(RuntimeError):
    """A camera problem that is not the input's fault (device missing, stream failed)."""


class DeviceLost(CameraError):
    """The device stopped delivering frames (unplugged, USB reset, timeout): reopen it."""


class CameraInputError(ValueError):
    """Bad configuration or recorded data; the message names the file or the field."""


def read_json_file(path, kind: str = "", object_hint: str | None = None):
    """The parsed JSON of the file at `path`; CameraInputError names the file ("<path>: <kind> file
    missing", "not a JSON <kind> file"). With `object_hint` the document must be a JSON object
    ("must be a JSON object" + object_hint otherwise)."""
    noun = f"{kind} file" if kind else "file"
    try:
        doc = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise CameraInputError(f"{path}: {noun + ' ' if kind else ''}missing") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CameraInputError(f"{path}: not a JSON {noun} ({exc})") from None
    if object_hint is not None and not isinstance(doc, dict):
        raise CameraInputError(f"{path}: must be a JSON object{object_hint}")
    return doc


@runtime_checkable
class FrameSource(Protocol):
    """What a camera driver offers the node.

    `open()` raises CameraError (retried by the node) or CameraInputError (fatal); `read(timeout_s)`
    blocks until the next frame, at most `timeout_s` seconds, and raises DeviceLost when the device
    is gone; `close()` is idempotent. `period_s` is the nominal time between frames (s).
    `describe()` is a one-line summary for the log (device, resolution, rate).
    """

    period_s: float

    def open(self) -> None: ...

    def read(self, timeout_s: float) -> RGBDFrame: ...

    def close(self) -> None: ...

    def describe(self) -> str: ...
