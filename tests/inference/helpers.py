"""What the inference-service tests share besides fixtures (those are in conftest.py): the
repository's paths, the test camera (D435 intrinsics in pixels; the camera 1 m above the table
looking down, metres), synthetic RGB-D scenes (metres) and their multipart encodings, one sample
of the service's Prometheus metrics, and a loopback Zenoh peer. Imported as `from .helpers import
...` (tests/inference is a package)."""

from __future__ import annotations

import contextlib
import json
import re
from pathlib import Path

import cv2
import numpy as np
from fsg.grasp_client import npy_bytes  # noqa: F401 - the tests' .npy uploads, as the client encodes them

REPO = Path(__file__).resolve().parents[2]  # the repository root
SHIPPED = REPO / "models"
D435 = {"fx": 609.7, "fy": 608.6, "cx": 324.0, "cy": 227.5, "depth_scale": 0.001}
# Camera at (0, 0, 1) looking down: optical x = world +x, optical y = world -y, optical z = world -z.
T_WORLD_CAMERA = [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]]


# ----------------------------------------------------------------------------- synthetic scenes

def box_scene(h: int = 480, w: int = 640, box=(290, 200, 350, 260), box_height: float = 0.05,
              table_depth: float = 1.0, seed: int = 0):
    """A box (x0, y0, x1, y1 px) of `box_height` m on a table plane `table_depth` m below the camera.

    Returns rgb (H, W, 3) uint8 and depth (H, W) float32 metres with a few invalid (0) pixels."""
    rng = np.random.default_rng(seed)
    depth = np.full((h, w), table_depth, np.float32)
    depth += rng.normal(0, 0.001, depth.shape).astype(np.float32)
    x0, y0, x1, y1 = box
    depth[y0:y1, x0:x1] = table_depth - box_height
    depth[rng.random(depth.shape) < 0.01] = 0.0  # dropouts
    rgb = np.full((h, w, 3), (150, 140, 120), np.uint8)
    rgb[y0:y1, x0:x1] = (200, 40, 40)
    return rgb, depth


def png_rgb(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    assert ok
    return buf.tobytes()


def jpeg_rgb(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[..., ::-1]))
    assert ok
    return buf.tobytes()


def png_depth(depth_m: np.ndarray, scale: float = 0.001) -> bytes:
    ok, buf = cv2.imencode(".png", np.round(depth_m / scale).astype(np.uint16), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    assert ok
    return buf.tobytes()


def files_for(rgb_bytes: bytes | None, depth_bytes: bytes | None, camera: dict | str | None,
              depth_name: str = "depth.png") -> dict:
    files = {}
    if rgb_bytes is not None:
        files["rgb"] = ("rgb.png", rgb_bytes, "image/png")
    if depth_bytes is not None:
        files["depth"] = (depth_name, depth_bytes, "application/octet-stream")
    if camera is not None:
        files["camera"] = ("camera.json", camera if isinstance(camera, str) else json.dumps(camera),
                           "application/json")
    return files


def metric(text: str, name: str, **labels) -> float:
    """Value of one sample of a Prometheus text exposition (0 when absent)."""
    for line in text.splitlines():
        if line.startswith("#") or not line.startswith(name):
            continue
        m = re.match(r"^([a-zA-Z_:][\w:]*)(\{[^}]*\})?\s+(\S+)$", line)
        if not m or m.group(1) != name:
            continue
        got = dict(re.findall(r'(\w+)="([^"]*)"', m.group(2) or ""))
        if all(got.get(k) == str(v) for k, v in labels.items()):
            return float(m.group(3))
    return 0.0


@contextlib.contextmanager
def zenoh_peer(listen_port: int | None = None, connect_port: int | None = None):
    import zenoh
    from fsg.zenoh_config import zenoh_config

    conf = zenoh_config("peer", [f"tcp/127.0.0.1:{connect_port}"] if connect_port else None,
                        [f"tcp/127.0.0.1:{listen_port}"] if listen_port else None, False)
    s = zenoh.open(conf)
    try:
        yield s
    finally:
        s.close()
