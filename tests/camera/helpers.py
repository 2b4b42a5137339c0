"""Helpers of the camera tests: loopback Zenoh endpoints and sessions (multicast scouting off),
frame queries, synthetic frames."""

from __future__ import annotations

import time

import numpy as np
from fsg.net import free_port


def endpoint() -> str:
    return f"tcp/127.0.0.1:{free_port()}"


def node_conf(listen: str):
    from fsg.camera.node import zenoh_config
    return zenoh_config("peer", listen=[listen])


def client_session(connect: str):
    import zenoh
    from fsg.camera.node import zenoh_config
    return zenoh.open(zenoh_config("peer", connect=[connect]))


def query_frame(session, key: str, timeout: float = 5.0):
    """(payload bytes, None) or (None, error text) of one get on `key`; (None, None) if no answer."""
    for r in session.get(key, timeout=timeout):
        if r.ok is not None:
            return r.ok.payload.to_bytes(), None
        return None, r.err.payload.to_bytes().decode(errors="replace")
    return None, None


def wait_until(pred, timeout: float, step: float = 0.02) -> bool:
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(step)
    return bool(pred())


def synthetic_frames(n: int = 3, w: int = 64, h: int = 48):
    """n small RGB-D frames (uint16 depth, 1 mm units) with a camera 1 m above the table."""
    from fsg.frames import RGBDFrame
    from fsg.geometry import CameraIntrinsics
    T = np.array([[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]], float)
    out = []
    for i in range(n):
        rgb = np.zeros((h, w, 3), np.uint8)
        rgb[..., 0] = i * 40
        rgb[..., 1] = np.arange(w, dtype=np.uint8)[None, :]
        depth = np.full((h, w), 1000 - i, np.uint16)
        depth[0, 0] = 0
        out.append(RGBDFrame(rgb, depth, CameraIntrinsics(60.0, 61.0, 31.5, 23.5, w, h, 0.001), T,
                             (0.0, 0.0, -1.0, 1.0)))
    return out

