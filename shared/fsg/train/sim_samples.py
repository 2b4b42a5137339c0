"""fsg.sim.dataset_reader scenes -> GraspSample in the network view of the scene's camera.

The view (fsg.view.network_view) is the metric, rectified one at `resolution_m` m/px centred on
the image centre (the camera aims at the workspace), or with resolution_m=None the plain centred
300 x 300 crop of the old cards. Uses the scene's sensor depth (what the camera reports) through the
service's pre-processing; rectangles come in full-image pixels and are mapped into the view; heights are
the true object height at each grasp (`grasp_heights`, metres above the table); categories are
those of the grasped object (`objects[grasp_object]["categories"]`); the glass mask holds the
view pixels of the scene's transparent objects (from its segmentation).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from fsg.geometry import GraspRectangle
from fsg.view import DEFAULT_GROUND_RESOLUTION_M, network_view

from .samples import GraspSample, sample_from_view


def scene_to_sample(scene: dict, resolution_m: float | None = DEFAULT_GROUND_RESOLUTION_M) -> GraspSample:
    rects = [GraspRectangle(np.asarray(p, np.float64)) for p in scene["rects"]]
    objs = scene["objects"]
    by_index = {int(o["index"]): o for o in objs}
    gobj = [int(i) for i in np.asarray(scene["grasp_object"]).ravel()]
    cats = [tuple(by_index[i]["categories"]) if i in by_index else () for i in gobj]
    from fsg.sim.dataset_reader import scene_camera, scene_table_plane

    # the random world draws cameras whose view fits the image for the true plane; the recorded
    # plane (with its fit error) may move it a pixel or two past the border (network_view's margin)
    view = network_view(scene_camera(scene).intrinsics, scene_table_plane(scene), 300, resolution_m)
    sample = sample_from_view(scene["rgb"], scene["depth"], rects, view,
                               heights_m=[float(h) for h in np.asarray(scene["grasp_heights"]).ravel()],
                               categories=cats, object_ids=gobj, glass_mask=glass_mask(scene, view),
                               scene_id=f"{scene.get('split', '')}{int(scene['scene_index'])}")
    if not rects:  # keep the scene's object classes for per-class reporting
        sample.categories = [tuple(o["categories"]) for o in objs]
    return sample


def glass_mask(scene: dict, view) -> np.ndarray | None:
    """(S, S) bool: the view pixels of the scene's transparent objects (None when it has none)."""
    import cv2

    glass = [int(o["index"]) for o in scene["objects"] if "transparent" in o["categories"]]
    if not glass or "seg" not in scene:
        return None
    m = np.isin(np.asarray(scene["seg"]), glass).astype(np.uint8)
    return view.warp_image(m, cv2.INTER_NEAREST) > 0


def iter_samples(data_dir: str | Path, limit: int | None = None,
                 resolution_m: float | None = DEFAULT_GROUND_RESOLUTION_M) -> Iterator[GraspSample]:
    from fsg.sim.dataset_reader import load_dataset

    ds = load_dataset(data_dir)
    n = len(ds) if limit is None else min(limit, len(ds))
    for i in range(n):
        yield scene_to_sample(ds[i], resolution_m)
