"""One scene of a synthetic dataset: scene i of a dataset with `seed` is built from the seed
sequence (seed, i) in a freshly reset world, so it depends on (seed, i) only: reset, table, the
world's draw (randomised world or the fixed layout changed by overrides), objects dropped and
settled, one capture, geometric labels. Arrays as in fsg.sim.dataset_reader's scene dict.
"""

from __future__ import annotations

import numpy as np


def scene_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of scene `index` of a dataset with `seed` (every draw of the scene)."""
    return np.random.default_rng([int(seed), int(index), 0x5CE7E])


def generate_scene(world, library, seed: int, index: int, clutter: int = 1, label_cfg=None,
                   world_kind: str = "fixed", sensor: str | None = None, overrides: dict | None = None) -> dict:
    """Build, settle, capture and label scene `index` of a dataset with `seed`; returns arrays.

    world_kind "random": a `fsg.sim.randomise.WorldDraw` per scene (camera, light, table, sensor;
    `sensor` "fuzzy" / "stereo" / "mix"), recorded under "draw", the recorded extrinsic and table
    plane carry its small calibration error; "fixed": the layout's camera and light, or with
    `overrides` (fsg.sim.randomise.fixed_draw: height_m, tilt_deg, table) the layout changed in
    just those (the out-of-distribution suites)."""
    from .labels import scene_grasps
    from .objects import sample_objects

    rng = scene_rng(seed, index)
    world.reset()
    world.new_table_appearance(rng)
    draw = None
    if world_kind == "random":
        from .randomise import draw_world

        draw = draw_world(rng, sensor or "mix")
    elif overrides:
        from .randomise import fixed_draw

        draw = fixed_draw(rng, sensor or world.sensor, **overrides)
    world.apply_draw(draw)
    if clutter <= 1:
        k = 1
    elif world_kind == "random":  # 40 % isolated objects, else 2..clutter
        k = 1 if rng.uniform() < 0.4 else int(rng.integers(2, clutter + 1))
    else:
        k = int(rng.integers(1, clutter + 1))
    specs = sample_objects(library, rng, k)
    world.spawn(specs, rng)
    frame = world.capture(rng)
    labels = scene_grasps(frame, label_cfg)
    body_to_idx = {o.body_id: i for i, o in enumerate(frame.objects)}
    seg = np.full(frame.seg.shape, -1, np.int16)
    for b, i in body_to_idx.items():
        seg[frame.seg == b] = i
    objs = [{"index": i, "body_id": int(o.body_id), "shape_id": o.spec.shape_id, "family": o.spec.family,
             "material": o.spec.material, "optical": o.spec.optical, "categories": sorted(o.spec.categories),
             "max_height_m": float(o.max_height_m), "pixels": int(o.pixels)} for i, o in enumerate(frame.objects)]
    k_ = frame.camera.intrinsics
    T_rec, plane_rec = frame.camera.T_world_camera, frame.table_plane
    if draw is not None and world_kind == "random":
        from .randomise import recorded_extrinsic, recorded_plane

        T_rec, plane_rec = recorded_extrinsic(T_rec, draw), recorded_plane(plane_rec, draw)
    return {
        "rgb": frame.rgb, "depth": frame.depth.astype(np.float32), "depth_ideal": frame.depth_ideal.astype(np.float32),
        "seg": seg, "objects": objs,
        "rects": labels.rects.astype(np.float32), "grasp_centres": labels.centres.astype(np.float32),
        "grasp_angles": labels.angles.astype(np.float32), "grasp_widths_px": labels.widths_px.astype(np.float32),
        "grasp_jaw_px": labels.jaw_px.astype(np.float32), "grasp_heights": labels.heights_m.astype(np.float32),
        "grasp_object": np.array([body_to_idx[int(b)] for b in labels.body_ids], np.int32),
        "intrinsics": np.array([k_.fx, k_.fy, k_.cx, k_.cy], np.float64),
        "image_size": np.array([k_.width, k_.height], np.int64),
        "T_world_camera": T_rec.astype(np.float64),
        "table_plane": np.array(plane_rec.coefficients, np.float64),
        "scene_index": int(index),
        "draw": None if draw is None else draw.to_dict(),
    }
