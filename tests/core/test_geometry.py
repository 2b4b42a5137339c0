"""Grasp geometry: angles, rectangles, IoU match, camera model, Eq. 3, table plane."""

import math

import numpy as np
import pytest
from fsg.geometry import (
    CameraIntrinsics,
    D435_640x480,
    GeometryError,
    GraspRectangle,
    PinholeCamera,
    PixelGrasp,
    TablePlane,
    angle_difference,
    check_rigid,
    fit_table_plane,
    grasp_match,
    measured_height,
    pixel_grasp_to_world,
    rectangle_iou,
    validate_depth,
    width_m_to_px,
    width_px_to_m,
    world_grasp_to_pixel,
    wrap_angle,
)
from hypothesis import given, settings
from hypothesis import strategies as st

angles = st.floats(-20, 20, allow_nan=False)


def down_camera(height=1.0):
    """Camera at (0, 0, height) looking down: optical x = world x, y = -world y, z = -world z."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0, 0, height]
    return PinholeCamera(D435_640x480, T)


@given(angles)
def test_wrap_angle_range_and_equivalence(a):
    w = wrap_angle(a)
    assert -math.pi / 2 < w <= math.pi / 2 + 1e-12
    # same undirected line: differs by a multiple of pi
    k = (a - w) / math.pi
    assert abs(k - round(k)) < 1e-9


def test_wrap_angle_boundaries():
    assert wrap_angle(math.pi / 2) == pytest.approx(math.pi / 2)
    assert wrap_angle(-math.pi / 2) == pytest.approx(math.pi / 2)
    assert wrap_angle(math.pi) == pytest.approx(0.0, abs=1e-12)


def test_angle_gate_across_wraparound():
    a, b = math.radians(89), math.radians(-89)  # 2 degrees apart modulo pi
    assert angle_difference(a, b) == pytest.approx(math.radians(2))
    r1 = GraspRectangle.from_grasp(100, 100, a, 40, 20)
    r2 = GraspRectangle.from_grasp(100, 100, b, 40, 20)
    assert grasp_match(r1, r2)
    r3 = GraspRectangle.from_grasp(100, 100, math.radians(89 - 31), 40, 20)
    assert not grasp_match(r1, r3)  # 31 deg apart: rejected even if overlapping
    r4 = GraspRectangle.from_grasp(100, 100, math.radians(89 - 29), 40, 20)
    assert grasp_match(r1, r4)


@given(st.floats(0, 500), st.floats(0, 500), angles, st.floats(1, 200), st.floats(1, 100))
def test_rectangle_roundtrip(x, y, a, w, jaw):
    r = GraspRectangle.from_grasp(x, y, a, w, jaw)
    g = r.to_grasp()
    assert g.x == pytest.approx(x, abs=1e-6) and g.y == pytest.approx(y, abs=1e-6)
    assert angle_difference(g.angle, a) < 1e-6
    assert g.width == pytest.approx(w, rel=1e-6) and g.length == pytest.approx(jaw, rel=1e-6)


@given(st.floats(0, 300), st.floats(0, 300), angles, st.floats(2, 100), st.floats(2, 60),
       st.floats(0, 300), st.floats(0, 300), angles, st.floats(2, 100), st.floats(2, 60))
@settings(max_examples=200)
def test_iou_symmetric_and_bounded(x1, y1, a1, w1, l1, x2, y2, a2, w2, l2):
    r1 = GraspRectangle.from_grasp(x1, y1, a1, w1, l1)
    r2 = GraspRectangle.from_grasp(x2, y2, a2, w2, l2)
    i12, i21 = rectangle_iou(r1, r2), rectangle_iou(r2, r1)
    assert i12 == pytest.approx(i21, abs=1e-9)
    assert 0.0 <= i12 <= 1.0 + 1e-9
    assert rectangle_iou(r1, r1) == pytest.approx(1.0)


def test_iou_known_value():
    a = GraspRectangle.from_grasp(0, 0, 0, 4, 2)  # area 8
    b = GraspRectangle.from_grasp(2, 0, 0, 4, 2)  # overlap 2 x 2 = 4
    assert rectangle_iou(a, b) == pytest.approx(4 / 12)
    c = GraspRectangle.from_grasp(0, 0, math.pi / 2, 4, 2)  # rotated: overlap 2x2
    assert rectangle_iou(a, c) == pytest.approx(4 / 12)


def test_rectangle_angle_convention():
    # theta = +45 deg points towards -y (up in the image) for +x
    r = GraspRectangle.from_grasp(50, 50, math.radians(45), 20, 10)
    d = r.points[1] - r.points[0]
    assert d[0] > 0 and d[1] < 0


@given(st.floats(0, 639), st.floats(0, 479), st.floats(0.2, 3.0))
def test_project_deproject_roundtrip(u, v, z):
    cam = down_camera()
    p = cam.deproject(u, v, z)
    uu, vv, zz = cam.project(p)
    assert uu == pytest.approx(u, abs=1e-6) and vv == pytest.approx(v, abs=1e-6) and zz == pytest.approx(z)
    w = cam.pixel_to_world(u, v, z)
    uu, vv, _ = cam.world_to_pixel(w)
    assert uu == pytest.approx(u, abs=1e-6) and vv == pytest.approx(v, abs=1e-6)


def test_eq3_hand_computed_example():
    cam = down_camera(1.0)
    k = D435_640x480
    # A grasp 60.97 px right of and 30.43 px below the principal point, at 1.0 m depth:
    # camera x = 60.97/609.7 = 0.1 m, camera y = 30.43/608.6 = 0.05 m -> world (0.1, -0.05, 0.0).
    g = PixelGrasp(k.cx + 60.97, k.cy + 30.43, math.radians(30), 121.94)
    w = pixel_grasp_to_world(g, 1.0, cam)
    assert (w.x, w.y, w.z) == pytest.approx((0.1, -0.05, 0.0), abs=1e-9)
    # image CCW == world CCW looking down; fx != fy skews the metric angle slightly
    a = math.radians(30)
    assert w.yaw == pytest.approx(math.atan2(math.sin(a) / k.fy, math.cos(a) / k.fx))
    assert abs(w.yaw - a) < math.radians(0.1)
    assert w.width == pytest.approx(121.94 / 609.7, rel=1e-3)  # 0.2 m
    back = world_grasp_to_pixel(w, cam)
    assert back.x == pytest.approx(g.x, abs=1e-6) and back.y == pytest.approx(g.y, abs=1e-6)
    assert angle_difference(back.angle, g.angle) < 1e-6


def test_width_conversions():
    assert width_px_to_m(61.0, 1.0, 610.0) == pytest.approx(0.1)
    assert width_m_to_px(0.1, 0.5, 610.0) == pytest.approx(122.0)
    with pytest.raises(GeometryError):
        width_m_to_px(0.1, 0.0, 610.0)


@pytest.mark.parametrize("bad", [dict(fx=float("nan")), dict(fy=0.0), dict(cx=float("inf")), dict(depth_scale=-1)])
def test_invalid_intrinsics(bad):
    args = dict(fx=600.0, fy=600.0, cx=320.0, cy=240.0)
    args.update(bad)
    with pytest.raises(GeometryError):
        CameraIntrinsics(**args)


def test_non_rigid_extrinsic_rejected():
    T = np.eye(4)
    T[0, 0] = 2.0
    with pytest.raises(GeometryError, match="rigid"):
        check_rigid(T)
    with pytest.raises(GeometryError):
        PinholeCamera(D435_640x480, np.diag([1.0, 1.0, -1.0, 1.0]))  # reflection, det -1


def test_invalid_grasp_and_depth():
    with pytest.raises(GeometryError):
        PixelGrasp(1, 1, 0, 0.0)
    with pytest.raises(GeometryError):
        PixelGrasp(1, 1, 0, -3.0)
    with pytest.raises(GeometryError):
        validate_depth(np.zeros((0, 0)))
    with pytest.raises(GeometryError):
        fit_table_plane(np.zeros((48, 64)), D435_640x480)


def _tilted_table_depth(rng, invalid_fraction=0.3):
    """A plane tilted by ~10 deg, 1 m away, with boxes on it and 30% invalid pixels."""
    k = D435_640x480
    n = np.array([0.1, -0.15, -1.0])
    n /= np.linalg.norm(n)
    d = 1.0
    vv, uu = np.mgrid[0:480, 0:640]
    ray = np.stack([(uu - k.cx) / k.fx, (vv - k.cy) / k.fy, np.ones_like(uu, float)], -1)
    depth = -d / (ray @ n)
    depth[200:260, 300:380] -= 0.06  # objects standing on the table
    depth[100:130, 100:200] -= 0.12
    depth[rng.random(depth.shape) < invalid_fraction] = 0.0
    depth[300:360, 400:500] = np.nan
    return depth, TablePlane(tuple(n), d)


def test_plane_fit_recovers_known_plane():
    rng = np.random.default_rng(3)
    depth, truth = _tilted_table_depth(rng)
    depth = depth + np.where(depth > 0, rng.normal(0, 0.001, depth.shape), 0)
    fit = fit_table_plane(depth, D435_640x480, seed=1)
    assert np.degrees(np.arccos(np.clip(np.dot(fit.normal, truth.normal), -1, 1))) < 0.5
    assert fit.d == pytest.approx(truth.d, abs=0.005)
    # heights from the fitted plane: the 6 cm box measures ~6 cm
    cam = PinholeCamera(D435_640x480)
    p = cam.deproject(340, 230, float(depth[230, 340]) or 0.94)
    assert 0.045 < fit.height_of(p) < 0.07


def test_measured_height_camera_down():
    depth = np.full((480, 640), 1.0, np.float32)
    depth[240, 320] = 0.97
    depth[10, 10] = 0
    plane = TablePlane((0.0, 0.0, -1.0), 1.0)
    assert measured_height(depth, D435_640x480, plane, 320, 240) == pytest.approx(0.03, abs=1e-5)
    assert math.isnan(measured_height(depth, D435_640x480, plane, 10, 10))
    assert plane.depth_at(D435_640x480, 100, 100) == pytest.approx(1.0)
