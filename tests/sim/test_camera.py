"""The rendered camera matches the pinhole model of fsg.geometry exactly."""

import numpy as np
import pybullet as pb
from fsg.geometry import D435_640x480
from fsg.sim.layout import default_camera
from fsg.sim.objects import ObjectSpec, Part
from fsg.sim.scene import SimWorld


def _marker(size=0.01, h=0.02):
    return ObjectSpec("probe/marker/0", "marker", frozenset({"small"}), "plastic", (size, size, h), h, 0.01,
                      (1, 0, 0, 1), 0.8, (Part("box", (size / 2, size / 2, h / 2)),))


def test_known_world_point_projects_to_the_pinhole_pixel():
    """A thin square patch at known world points: its rendered centroid is the pinhole pixel.

    One centroid carries up to 0.5 px of rasterisation quantisation, so the mean error over
    random sub-pixel positions measures the systematic offset."""
    cam = default_camera()
    assert cam.intrinsics == D435_640x480
    rng = np.random.default_rng(0)
    errs = []
    with SimWorld(seed=0, sensor="ideal") as w:
        for xw, yw in rng.uniform(-0.25, 0.25, (10, 2)):
            w.reset()
            spec = _marker(0.03, 0.0005)
            b = w.add_object(spec, (xw, yw, spec.dims[2] / 2))
            pb.changeDynamics(b, -1, mass=0, physicsClientId=w.client)  # keep it exactly in place
            rgb, depth, seg = w.render()
            ys, xs = np.nonzero(seg == b)
            u, v, z = cam.world_to_pixel(np.array([xw, yw, spec.dims[2]]))
            errs.append((xs.mean() - float(u), ys.mean() - float(v)))
            # depth along the optical axis of the patch and of the table
            assert abs(float(np.median(depth[seg == b])) - float(z)) < 5e-4
            assert abs(float(np.median(depth[seg == w.table_id])) - 1.0) < 5e-4
    e = np.asarray(errs)
    assert np.all(np.abs(e) < 0.6), e
    assert np.all(np.abs(e.mean(axis=0)) < 0.12), e.mean(axis=0)


def test_extrinsic_matches_layout():
    T = default_camera().T_world_camera
    assert np.allclose(T[:3, 3], [0, 0, 1.0])
    assert np.allclose(T[:3, 0], [1, 0, 0]) and np.allclose(T[:3, 1], [0, -1, 0]) and np.allclose(T[:3, 2], [0, 0, -1])
