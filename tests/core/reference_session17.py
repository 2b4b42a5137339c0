"""The frozen reference (reference_pipeline.py, never edited) with session 17's two changes of
fsg.postprocess.rank_grasps composed around it from the outside, so the equivalence tests hold the
fast code to the old code plus exactly these changes:

- the opening limit (fsg.postprocess.limit_openings) on each detected grasp, at its h*;
- a depth reading behind the table (metric view: beyond camera_height_m) gives the grasp's pose
  and opening at the table (fsg.postprocess._geometry_depth), while its measured height, I_d and
  primitive stay the reading's.

A grasp whose reading lies behind the table gets its source grasp, d_t and world pose again from
the reference's own functions at the table's view depth.
"""

from __future__ import annotations

import dataclasses
import math

import reference_pipeline as ref
from fsg.geometry import pixel_grasp_to_world
from fsg.postprocess import limit_openings


def rank_grasps(maps, view, depth_view, plane, T_world_camera=None, top_k=5, postprocess=None, **kw):
    """ref.rank_grasps with session 17's changes (module docstring); grasps need their h* (FSG)."""
    old_detect = ref.detect_grasps
    crop = []

    def detect(m, k=5, pp=None):
        grasps = old_detect(m, k, pp)
        assert all(math.isfinite(g.h_pred) for g in grasps), "the composed oracle needs h* (a height head)"
        crop[:] = limit_openings(grasps, pp, view.resolution_m, view.camera_height_m, [g.h_pred for g in grasps])
        return list(crop)

    ref.detect_grasps = detect
    try:
        raw = ref.rank_grasps(maps, view, depth_view, plane, T_world_camera, top_k=top_k, postprocess=postprocess, **kw)
    finally:
        ref.detect_grasps = old_detect
    c = view.camera_height_m
    out = []
    for r, cg in zip(raw, crop, strict=True):
        if not view.is_crop and r.depth_m > c:  # behind the table: the geometry at the table
            full = ref.grasp_to_source(view, cg.grasp, c)
            world = (pixel_grasp_to_world(cg.grasp, c, view.view_camera(T_world_camera))
                     if T_world_camera is not None else None)
            r = dataclasses.replace(r, grasp=full, table_depth_m=float(plane.depth_at(view.source, full.x, full.y)),
                                    world=world)
        out.append(r)
    return out
