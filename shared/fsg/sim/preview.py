"""PNG contact sheets of a dataset (`fsg data preview`): one row per scene,
RGB | fuzzy (sensor) depth | ideal depth | labels drawn on the RGB, each panel the centred
300 x 300 network crop (x0 = 170, y0 = 90) so objects are visible. Depth colour map: 0.15 m
above the table (red) .. the table (blue); invalid depth is black. Label rectangles: jaw sides
(where the fingers are) in red, closing sides in green.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

CROP = (170, 90, 300, 300)


def depth_to_colour(depth: np.ndarray, table_depth: float = 1.0, span: float = 0.15) -> np.ndarray:
    """Depth (m, 0 invalid) -> BGR uint8, jet map of height over the table; invalid black."""
    h = np.clip((table_depth - depth) / span, 0.0, 1.0)
    c = cv2.applyColorMap((h * 255).astype(np.uint8), cv2.COLORMAP_JET)
    c[depth <= 0] = 0
    return c


def draw_labels(bgr: np.ndarray, rects: np.ndarray, max_rects: int = 400) -> np.ndarray:
    out = bgr.copy()
    step = max(1, len(rects) // max_rects)
    for r in rects[::step]:
        p = np.round(r).astype(np.int32)
        cv2.line(out, tuple(p[0]), tuple(p[1]), (0, 200, 0), 1)
        cv2.line(out, tuple(p[2]), tuple(p[3]), (0, 200, 0), 1)
        cv2.line(out, tuple(p[1]), tuple(p[2]), (0, 0, 255), 1)
        cv2.line(out, tuple(p[3]), tuple(p[0]), (0, 0, 255), 1)
    return out


def scene_row(scene: dict, crop=CROP) -> np.ndarray:
    x0, y0, w, h = crop
    td = float(scene["table_plane"][3])  # the camera looks straight down: table depth = d
    rgb = cv2.cvtColor(scene["rgb"], cv2.COLOR_RGB2BGR)
    panels = [rgb, depth_to_colour(scene["depth"], td), depth_to_colour(scene["depth_ideal"], td),
              draw_labels(rgb, scene["rects"])]
    panels = [p[y0:y0 + h, x0:x0 + w] for p in panels]
    row = np.concatenate(panels, axis=1)
    names = ", ".join(f"{o['family']}[{'+'.join(o['categories'])}]" for o in scene["objects"])
    text = f"#{scene['scene_index']} {names} ({len(scene['rects'])} labels)"
    cv2.putText(row, text[:90], (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    return row


def contact_sheet(path, out, n_scenes: int = 8, start: int = 0) -> str:
    """Write a PNG of `n_scenes` scenes from `start` of the dataset at `path`; returns its path."""
    from .dataset_files import DatasetError
    from .dataset_reader import load_dataset

    ds = load_dataset(path)
    if not 0 <= start < len(ds):
        raise DatasetError(f"--start {start} is outside 0..{len(ds) - 1}")
    rows = [scene_row(ds[i]) for i in range(start, min(len(ds), start + n_scenes))]
    img = np.concatenate(rows, axis=0)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), img):
        raise DatasetError(f"could not write {out}")
    return str(out)
