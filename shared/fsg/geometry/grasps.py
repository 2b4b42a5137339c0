"""The grasp in pixels (paper Eq. 2), in the world (Eq. 1) and as a Cornell grasp rectangle.

Pixel frame: x right, y down, origin top-left of the full image; a grasp angle is the closing
line's direction, radians in (-pi/2, pi/2], counter-clockwise as the image is viewed (unit vector
(cos theta, -sin theta) in pixel coordinates). World frame: z up, metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .angles import wrap_angle
from .polygons import convex_iou, polygon_area
from .validation import GeometryError


@dataclass(frozen=True)
class PixelGrasp:
    """Paper Eq. (2): g_p = (x_p, y_p, theta_p, w_p, q) in the full image.

    x, y: centre in pixels; angle: radians in (-pi/2, pi/2] (see module docstring); width: finger
    opening in pixels (> 0); quality: 0..1; length: jaw size along the finger in pixels (used only
    to draw / match rectangles; defaults to width / 2 as GG-CNN does).
    """

    x: float
    y: float
    angle: float
    width: float
    quality: float = 1.0
    length: float | None = None

    def __post_init__(self):
        for name in ("x", "y", "angle", "width", "quality"):
            if not math.isfinite(getattr(self, name)):
                raise GeometryError(f"PixelGrasp.{name} must be finite, got {getattr(self, name)!r}")
        if self.width <= 0:
            raise GeometryError(f"PixelGrasp.width must be > 0 px, got {self.width}")
        object.__setattr__(self, "angle", wrap_angle(self.angle))
        if self.length is not None and not (math.isfinite(self.length) and self.length > 0):
            raise GeometryError(f"PixelGrasp.length must be > 0 px, got {self.length}")

    @property
    def jaw_length(self) -> float:
        return self.length if self.length is not None else self.width / 2.0

    def to_rectangle(self) -> GraspRectangle:
        return GraspRectangle.from_grasp(self.x, self.y, self.angle, self.width, self.jaw_length)


@dataclass(frozen=True)
class WorldGrasp:
    """Paper Eq. (1): g_w = (x_w, y_w, z_w, theta_w, w_w, q) in the world frame.

    x, y, z: gripper centre in metres (z up); yaw: rotation about world z of the closing line,
    radians in (-pi/2, pi/2]; width: opening in metres; quality: 0..1.
    """

    x: float
    y: float
    z: float
    yaw: float
    width: float
    quality: float = 1.0

    def __post_init__(self):
        for name in ("x", "y", "z", "yaw", "width", "quality"):
            if not math.isfinite(getattr(self, name)):
                raise GeometryError(f"WorldGrasp.{name} must be finite, got {getattr(self, name)!r}")
        if self.width <= 0:
            raise GeometryError(f"WorldGrasp.width must be > 0 m, got {self.width}")
        object.__setattr__(self, "yaw", wrap_angle(self.yaw))


@dataclass(frozen=True)
class GraspRectangle:
    """A grasp rectangle (Cornell convention): 4 corners (x, y) in pixels, in order.

    Corners 0->1 run along the closing line (the opening width), 1->2 along the jaw (length).
    """

    points: np.ndarray = field(repr=False)

    def __post_init__(self):
        pts = np.asarray(self.points, dtype=np.float64)
        if pts.shape != (4, 2) or not np.all(np.isfinite(pts)):
            raise GeometryError(f"a grasp rectangle needs 4 finite (x, y) corners, got shape {pts.shape}")
        object.__setattr__(self, "points", pts)

    @classmethod
    def from_grasp(cls, x: float, y: float, angle: float, width: float, length: float) -> GraspRectangle:
        if width <= 0 or length <= 0:
            raise GeometryError(f"rectangle width and length must be > 0, got {width}, {length}")
        u = np.array([math.cos(angle), -math.sin(angle)])  # closing direction (pixel frame)
        v = np.array([math.sin(angle), math.cos(angle)])  # jaw direction, perpendicular
        c = np.array([x, y], dtype=np.float64)
        hw, hl = width / 2.0, length / 2.0
        pts = np.stack([c - u * hw - v * hl, c + u * hw - v * hl, c + u * hw + v * hl, c - u * hw + v * hl])
        return cls(pts)

    @property
    def center(self) -> tuple[float, float]:
        c = self.points.mean(axis=0)
        return float(c[0]), float(c[1])

    @property
    def angle(self) -> float:
        dx, dy = self.points[1] - self.points[0]
        return wrap_angle(math.atan2(-dy, dx))

    @property
    def width(self) -> float:
        return float(np.linalg.norm(self.points[1] - self.points[0]))

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.points[2] - self.points[1]))

    def to_grasp(self, quality: float = 1.0) -> PixelGrasp:
        x, y = self.center
        return PixelGrasp(x, y, self.angle, self.width, quality, self.length)

    def area(self) -> float:
        return abs(polygon_area(self.points))

    def iou(self, other: GraspRectangle) -> float:
        return convex_iou(self.points, other.points)
