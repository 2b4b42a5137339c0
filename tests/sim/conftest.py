"""Fixtures of the simulation tests: one small real dataset (real PyBullet), shared per session."""

import os

import pytest

os.environ.setdefault("OMP_NUM_THREADS", "1")


@pytest.fixture(scope="session")
def tiny_dataset(tmp_path_factory):
    """3 test-split scenes written by the real CLI (`fsg data generate`)."""
    from fsg.cli import main

    out = tmp_path_factory.mktemp("sim") / "ds"
    rc = main(["data", "generate", "--out", str(out), "--scenes", "3", "--split", "test", "--seed", "7",
               "--shard-size", "2", "--quiet"])
    assert rc == 0
    return out


@pytest.fixture(scope="module")
def world():
    from fsg.sim.scene import SimWorld

    w = SimWorld(seed=0)
    yield w
    w.close()


