"""Paper Eq. (3): a grasp between the pixel frame and the world frame, and opening widths
between pixels and metres at a depth (metres) and focal length (pixels)."""

from __future__ import annotations

import math

import numpy as np

from .angles import wrap_angle
from .grasps import PixelGrasp, WorldGrasp
from .pinhole import PinholeCamera
from .validation import GeometryError


def width_px_to_m(width_px, depth_m, focal_px):
    """Opening width in pixels -> metres at a given depth (metres) and focal length (pixels)."""
    if np.any(np.asarray(focal_px) <= 0):
        raise GeometryError("focal length must be > 0")
    return np.asarray(width_px) * np.asarray(depth_m) / np.asarray(focal_px)


def width_m_to_px(width_m, depth_m, focal_px):
    """Opening width in metres -> pixels at a given depth (metres) and focal length (pixels)."""
    if np.any(np.asarray(depth_m) <= 0):
        raise GeometryError("depth must be > 0 to convert a width to pixels")
    return np.asarray(width_m) * np.asarray(focal_px) / np.asarray(depth_m)


def pixel_grasp_to_world(grasp: PixelGrasp, z: float, camera: PinholeCamera) -> WorldGrasp:
    """Paper Eq. (3): g_w = T_p^w(g_p, z), with z the depth (metres) at the grasp centre.

    The centre is deprojected at depth z and moved to the world; the yaw is the world angle of
    the closing line (both fingertips deprojected at depth z); the width is scaled by z / f
    (the mean focal length along the closing direction).
    """
    if not (math.isfinite(z) and z > 0):
        raise GeometryError(f"grasp depth z must be finite and > 0 m, got {z}")
    k = camera.intrinsics
    u = np.array([math.cos(grasp.angle), -math.sin(grasp.angle)])
    half = grasp.width / 2.0
    ends_px = np.array([[grasp.x, grasp.y], [grasp.x, grasp.y]]) + np.array([-u * half, u * half])
    centre_w = camera.pixel_to_world(grasp.x, grasp.y, z)
    ends_w = camera.pixel_to_world(ends_px[:, 0], ends_px[:, 1], np.array([z, z]))
    d = ends_w[1] - ends_w[0]
    yaw = wrap_angle(math.atan2(d[1], d[0]))
    f_along = math.hypot(k.fx * u[0], k.fy * u[1]) / math.hypot(u[0], u[1])
    # Width measured along the closing line in the camera frame, robust to anisotropic pixels.
    width_m = float(grasp.width * z / f_along) if f_along > 0 else float(np.linalg.norm(d))
    return WorldGrasp(float(centre_w[0]), float(centre_w[1]), float(centre_w[2]), yaw, width_m, grasp.quality)


def world_grasp_to_pixel(grasp: WorldGrasp, camera: PinholeCamera) -> PixelGrasp:
    """Inverse of Eq. (3) for a camera looking roughly down: project centre and fingertips."""
    c = np.array([grasp.x, grasp.y, grasp.z])
    d = np.array([math.cos(grasp.yaw), math.sin(grasp.yaw), 0.0]) * grasp.width / 2.0
    u, v, _ = camera.world_to_pixel(np.stack([c, c - d, c + d]))
    dx, dy = u[2] - u[1], v[2] - v[1]
    return PixelGrasp(float(u[0]), float(v[0]), math.atan2(-dy, dx), float(math.hypot(dx, dy)), grasp.quality)
