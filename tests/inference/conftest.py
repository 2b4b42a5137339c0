"""Fixtures of the inference-service tests: random-weight ONNX models exported at test time
(fsg.model.export.export_random_model, the real network graphs), the real app under uvicorn on a
free loopback port, a synthetic RGB-D scene (the helpers: helpers.py)."""

from __future__ import annotations

import os
from pathlib import Path

import httpx
import pytest

from .helpers import D435, box_scene, npy_bytes, png_depth, png_rgb

os.environ.setdefault("OMP_NUM_THREADS", "1")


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


@pytest.fixture(scope="session")
def scene():
    rgb, depth = box_scene()
    return {"rgb": rgb, "depth": depth, "rgb_png": png_rgb(rgb), "depth_png": png_depth(depth),
            "depth_npy": npy_bytes(depth), "camera": dict(D435)}
