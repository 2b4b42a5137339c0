"""Fixtures of the simulation tests: one small real dataset (real PyBullet), shared per session."""

import os

import numpy as np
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


def spec_of(family: str, split: str = "test"):
    from fsg.sim.objects import object_library

    return next(s for s in object_library(split) if s.family == family)


def place(world, spec, xy=(0.0, 0.0), yaw=0.3, seed=0):
    """Put one object upright at a known pose, settle it and capture a frame."""
    import pybullet as pb

    world.reset()
    b = world.add_object(spec, (xy[0], xy[1], spec.dims[2] / 2 + 0.002), pb.getQuaternionFromEuler((0, 0, yaw)))
    world.settle(120, 480)
    return b, world.capture(np.random.default_rng(seed))
