"""The one mapping from the core's results to the wire models of fsg.schemas: a ranked grasp
(fsg.postprocess.RankedGrasp) -> `GraspOut`, a primitive choice (fsg.primitives.PrimitiveChoice)
-> `PrimitiveOut`. The service's answer (POST /grasp) and the executor's status events both use
it (docs/architecture.md). Units as in the models: metres, radians, pixels of the uploaded image.
"""

from __future__ import annotations

import math

from .height_fusion import fuse_height
from .postprocess import RankedGrasp
from .primitives import PrimitiveChoice
from .schemas import GraspOut, Heights, PixelPose, PrimitiveOut, WorldPose


def finite_or_none(x: float | None) -> float | None:
    """`x` as a float, or None where it is missing or not finite (NaN: no reading)."""
    return float(x) if x is not None and math.isfinite(x) else None


def primitive_out(choice: PrimitiveChoice) -> PrimitiveOut:
    """The primitive (id, name), its fingertip closing height (m above the table) and why."""
    return PrimitiveOut(id=int(choice.primitive), name=choice.name, close_height_m=float(choice.close_height),
                        reason=choice.reason)


def grasp_out(g: RankedGrasp) -> GraspOut:
    """One ranked grasp as the answer carries it; `world` only where the camera pose was known."""
    p, w = g.grasp, g.world
    fused = fuse_height(g.h_pred, g.h_sigma, g.h_meas).height_m if finite_or_none(g.h_pred) is not None else None
    return GraspOut(
        rank=g.rank, quality=float(p.quality),
        pixel=PixelPose(x=float(p.x), y=float(p.y), angle_rad=float(p.angle), width_px=float(p.width)),
        height=Heights(predicted_m=finite_or_none(g.h_pred), measured_m=finite_or_none(g.h_meas),
                       sigma_m=finite_or_none(g.h_sigma), fused_m=fused),
        primitive=primitive_out(g.primitive),
        world=None if w is None else WorldPose(x=w.x, y=w.y, z=w.z, yaw_rad=w.yaw, width_m=w.width))
