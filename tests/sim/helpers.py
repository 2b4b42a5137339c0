"""Helpers of the simulation tests: an object of a family, placed upright at a known pose and
captured."""

import numpy as np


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

