"""Fixtures of the camera tests: real Zenoh peers on loopback (free ports, multicast scouting off,
no router), a replay directory made from a few generated scenes (real PNG files)."""

from __future__ import annotations

import logging
import os

import pytest

from .helpers import synthetic_frames

os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture
def replay_dir(tmp_path):
    """A replay directory of 3 synthetic frames stamped 50 ms apart (20 Hz)."""
    from fsg.camera.replay import write_frame
    root = tmp_path / "replay"
    t0 = 1_700_000_000_000_000_000
    for i, f in enumerate(synthetic_frames()):
        write_frame(root / f"{i:04d}", f, stamp_ns=t0 + i * 50_000_000)
    return root


@pytest.fixture(scope="session")
def generated_data(tmp_path_factory):
    """`fsg data generate` output of 2 test scenes (real simulator; skipped without pybullet)."""
    pytest.importorskip("pybullet")
    from fsg.sim.dataset import generate
    out = tmp_path_factory.mktemp("data") / "gen"
    generate(out, scenes=2, split="test", seed=3, progress=False)
    return out


@pytest.fixture
def caplog_info(caplog):
    caplog.set_level(logging.INFO, logger="fsg.camera")
    return caplog
