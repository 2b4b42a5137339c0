"""The Cornell / GG-CNN success test of a predicted grasp against ground-truth rectangles."""

from __future__ import annotations

import math

from .angles import angle_difference
from .grasps import GraspRectangle, PixelGrasp
from .polygons import convex_iou


def rectangle_iou(a: GraspRectangle, b: GraspRectangle) -> float:
    """Intersection over union of two (convex) grasp rectangles, 0..1."""
    return convex_iou(a.points, b.points)


def grasp_match(pred: GraspRectangle | PixelGrasp, truth: GraspRectangle | PixelGrasp,
                iou_threshold: float = 0.25, angle_threshold: float = math.radians(30.0)) -> bool:
    """Cornell / GG-CNN success: IoU > 0.25 and angle difference <= 30 deg (modulo pi)."""
    ra = pred.to_rectangle() if isinstance(pred, PixelGrasp) else pred
    rb = truth.to_rectangle() if isinstance(truth, PixelGrasp) else truth
    if angle_difference(ra.angle, rb.angle) > angle_threshold + 1e-12:
        return False
    return rectangle_iou(ra, rb) > iou_threshold


def any_match(pred, truths, **kw) -> bool:
    """True when `pred` matches at least one of the ground-truth rectangles."""
    return any(grasp_match(pred, t, **kw) for t in truths)
