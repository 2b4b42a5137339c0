"""fsg.view: the metric, rectified network view (geometry only, no simulator)."""

import math

import numpy as np
import pytest
from fsg.geometry import (
    CameraIntrinsics,
    D435_640x480,
    PinholeCamera,
    PixelGrasp,
    TablePlane,
    angle_difference,
)
from fsg.sim.randomise import camera_pose
from fsg.sim.world_plane import plane_world_to_camera
from fsg.view import ViewError, crop_view, metric_view, network_view

RES = 0.0014


def _camera(height, tilt=0.0, az=0.0, roll=0.0, k=D435_640x480):
    return PinholeCamera(k, camera_pose(height, tilt, az, roll))


def _view(cam, res=RES):
    k = cam.intrinsics
    return metric_view(k, plane_world_to_camera(cam), ((k.width - 1) / 2, (k.height - 1) / 2), res, 300)


def test_straight_camera_at_native_resolution_is_the_plain_crop():
    cam = _camera(1.0)
    k = cam.intrinsics
    v = _view(cam, res=1.0 / k.fx)
    # a pure rotation of identity and the same focal length: the homography is a shift
    H = v.H_vs / v.H_vs[2, 2]
    assert np.allclose(H[:2, :2], [[1, 0], [0, k.fx / k.fy]], atol=1e-9)
    assert np.allclose(v.depth_factor(), 1.0, atol=1e-6)


@pytest.mark.parametrize("height,tilt,az,roll", [(0.6, 0, 0, 0), (1.2, 0, 0, 90), (1.0, 15, 30, -40), (0.7, 12, 200, 10)])
def test_table_points_land_at_the_ground_resolution(height, tilt, az, roll):
    cam = _camera(height, tilt, az, roll)
    v = _view(cam)
    vcam = v.view_camera(cam.T_world_camera)
    # two view pixels 100 px apart are 100 * RES metres apart on the table, whatever the camera
    pts = vcam.pixel_to_world(np.array([100.0, 200.0, 100.0]), np.array([150.0, 150.0, 250.0]),
                              np.full(3, v.camera_height_m))
    assert np.allclose(pts[:, 2], 0.0, atol=1e-9)  # on the table
    assert np.linalg.norm(pts[1] - pts[0]) == pytest.approx(100 * RES, rel=1e-9)
    assert np.linalg.norm(pts[2] - pts[0]) == pytest.approx(100 * RES, rel=1e-9)
    # the view centre looks at the table point the image centre sees
    k = cam.intrinsics
    centre_table = cam.pixel_to_world((k.width - 1) / 2, (k.height - 1) / 2,
                                      plane_world_to_camera(cam).depth_at(k, (k.width - 1) / 2, (k.height - 1) / 2))
    assert np.allclose(vcam.pixel_to_world(149.5, 149.5, v.camera_height_m), centre_table, atol=1e-9)


def test_depth_warp_gives_heights_along_the_normal():
    cam = _camera(0.9, tilt=14, az=60, roll=25)
    k = cam.intrinsics
    plane = plane_world_to_camera(cam)
    vv, uu = np.mgrid[0:k.height, 0:k.width]
    depth = plane.depth_at(k, uu, vv).astype(np.float32)  # the bare table
    v = _view(cam)
    zv = v.warp_depth(depth)
    assert np.all(zv > 0)
    assert np.allclose(zv, v.camera_height_m, atol=2e-4)  # the table is at constant view depth
    assert np.allclose(v.table_height_map(plane, zv), 0.0, atol=2e-4)


def test_grasp_maps_back_to_the_same_world_pose_from_the_source_pixels():
    cam = _camera(1.1, tilt=10, az=-45, roll=70)
    v = _view(cam)
    g = PixelGrasp(180.0, 120.0, math.radians(25), 40.0, 0.9)
    z_v = v.camera_height_m - 0.05  # a grasp 5 cm above the table
    world = __import__("fsg.geometry", fromlist=["x"]).pixel_grasp_to_world(g, z_v, v.view_camera(cam.T_world_camera))
    assert world.z == pytest.approx(0.05, abs=1e-9)
    assert world.width == pytest.approx(40 * z_v / v.fx, rel=1e-9)
    src = v.grasp_to_source(g, z_v)
    # the source pixel of the grasp centre sees the grasp's world point
    p_c = cam.world_to_camera(np.array([world.x, world.y, world.z]))
    u, vv_, _ = cam.project(p_c)
    assert (src.x, src.y) == pytest.approx((float(u), float(vv_)), abs=1e-6)
    # rectangles go to the view and back
    rect = g.to_rectangle().points[None]
    back = v.rects_to_view(v.rects_to_source(rect))
    assert np.allclose(back, rect, atol=1e-3)


def test_a_view_that_needs_more_than_the_image_is_refused_naming_the_field():
    low = _camera(0.45)  # 420 mm of table need 583 px of a 480 px high image at 0.45 m
    with pytest.raises(ViewError) as e:
        _view(low)
    assert e.value.field == "roi" and "outside the 640x480 image" in str(e.value)
    k = D435_640x480
    with pytest.raises(ViewError) as e:  # the table plane behind the camera
        metric_view(k, TablePlane((0, 0, 1.0), 1.0), (320, 240), RES, 300)
    assert e.value.field == "camera.table_plane"


def test_plain_crop_for_cards_without_a_resolution():
    k = CameraIntrinsics(600, 600, 320, 240, 640, 480)
    v = network_view(k, TablePlane((0, 0, -1.0), 1.0), 300, None)
    assert v.is_crop and (v.x0, v.y0) == (170, 90)
    img = np.arange(480 * 640, dtype=np.float32).reshape(480, 640)
    assert np.array_equal(v.warp_image(img), img[90:390, 170:470])
    g = v.grasp_to_source(PixelGrasp(10, 20, 0.3, 30), 1.0)
    assert (g.x, g.y, g.width) == (180, 110, 30) and angle_difference(g.angle, 0.3) < 1e-12
    with pytest.raises(ViewError):
        crop_view(k, 400, 0, 300)
