"""Fixtures of the inference-service tests: random-weight ONNX models exported at test time
(fsg.model.export.export_random_model, the real network graphs), the real app under uvicorn on a
free loopback port, synthetic RGB-D scenes and their multipart encodings."""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

import cv2
import httpx
import numpy as np
import pytest
from fsg.net import free_port  # noqa: F401 - the tests take it from here

os.environ.setdefault("OMP_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "models"
D435 = {"fx": 609.7, "fy": 608.6, "cx": 324.0, "cy": 227.5, "depth_scale": 0.001}
# Camera at (0, 0, 1) looking down: optical x = world +x, optical y = world -y, optical z = world -z.
T_WORLD_CAMERA = [[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1.0], [0, 0, 0, 1]]




def write_card(models_dir: Path, name: str, version: str = "random-test") -> None:
    """The card of the release tooling (fsg.train.cards.base_card) for a test-time export."""
    from fsg.digest import sha256_file
    from fsg.train.cards import base_card
    from fsg.train.cards import write_card as _write

    card = base_card(name, version)
    card["onnx_sha256"] = sha256_file(models_dir / f"{name}.onnx")
    _write(card, models_dir / f"{name}.json")


@pytest.fixture(scope="session")
def models_dir(tmp_path_factory) -> Path:
    """Random-weight fsg, ggcnn2-rgbd and ggcnn2-depth models with cards (never a hand-written fake)."""
    import torch

    torch.set_num_threads(1)
    from fsg.model.export import export_random_model

    d = tmp_path_factory.mktemp("models")
    for i, name in enumerate(("fsg", "ggcnn2-rgbd", "ggcnn2-depth")):
        export_random_model(name, d / f"{name}.onnx", seed=i)
        write_card(d, name)
    return d


def Server(settings):
    """The real app under uvicorn in a thread, on 127.0.0.1:<free port> (fsg_inference.server_thread)."""
    from fsg_inference.app import create_app
    from fsg_inference.server_thread import ServerThread

    return ServerThread(create_app(settings))


@pytest.fixture(scope="session")
def make_server(models_dir):
    """make_server(**settings) -> a started Server (stopped at the end of the session)."""
    from fsg_inference.settings import Settings

    started: list = []

    def make(wait_ready: bool = True, **overrides) -> Server:
        kw = dict(models_dir=models_dir, intra_op_threads=1, warmup_runs=1, execute_enabled=False,
                  grasp_queryable=False, log_level="WARNING")
        kw.update(overrides)
        srv = Server(Settings(**kw)).start(wait_ready=wait_ready, timeout=60.0)
        started.append(srv)
        return srv

    yield make
    for s in started:
        s.stop()


@pytest.fixture(scope="session")
def server(make_server):
    return make_server()


@pytest.fixture(scope="session")
def client(server):
    with httpx.Client(base_url=server.url, timeout=60) as c:
        yield c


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


def npy_bytes(a: np.ndarray) -> bytes:
    import io

    b = io.BytesIO()
    np.save(b, a, allow_pickle=False)
    return b.getvalue()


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


@pytest.fixture(scope="session")
def scene():
    rgb, depth = box_scene()
    return {"rgb": rgb, "depth": depth, "rgb_png": png_rgb(rgb), "depth_png": png_depth(depth),
            "depth_npy": npy_bytes(depth), "camera": dict(D435)}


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
