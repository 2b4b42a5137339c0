"""Grasp datasets -> in-memory network crops.

Every reader yields `GraspSample`s in the frame of the 300 x 300 network crop, pre-processed
exactly as the inference service does (fsg.preprocess.preprocess_frame: spatial filter, crop,
OpenCV inpainting); normalisation happens later (fsg.preprocess.normalise_input) after online
augmentation, so training sees the same input as the service.

Readers:
- synthetic (fsg.sim.dataset): 640 x 480 frames, centred crop x0 = 170, y0 = 90; rectangles
  shifted into the crop; per-rectangle heights (metres above the table) and object categories.
- Cornell (`pcdNNNNr.png`, `pcdNNNNcpos.txt` with 4 "x y" lines per rectangle, depth from
  `pcdNNNN.txt` (PCD ascii: x y z rgb index, millimetres; depth = |p| as GG-CNN) or
  `pcdNNNNd.tiff` (metres)): centred crop of the 640 x 480 image.
- Jacquard (`*_RGB.png`, `*_perfect_depth.tiff` (metres), `*_grasps.txt` lines
  "x;y;theta_deg;w;h" with theta clockwise as viewed, w = opening, h = jaw size): the 1024 x 1024
  image is resized to 300 x 300 (rectangles scaled), as GG-CNN does.
Cornell and Jacquard carry no heights: their samples have heights_m = None (no height loss).
"""

from __future__ import annotations

import glob
import logging
import math
import os
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from fsg.geometry import GraspRectangle
from fsg.preprocess import Roi
from fsg.view import DEFAULT_GROUND_RESOLUTION_M

from .samples import (  # noqa: F401 - the sample type and its makers, read from here too
    CROP_SIZE,
    CROP_X0,
    CROP_Y0,
    SIM_ROI,
    GraspSample,
    sample_from_frame,
    sample_from_view,
    shift_rects,
)

log = logging.getLogger(__name__)


# ----------------------------------------------------------------------------- synthetic (fsg.sim)

def iter_synthetic(data_dir: str | Path, limit: int | None = None,
                   resolution_m: float | None = DEFAULT_GROUND_RESOLUTION_M) -> Iterator[GraspSample]:
    """Samples of a dataset written by `fsg data generate` (read with fsg.sim.dataset_reader) in the
    metric view at resolution_m (m/px; None: the plain centred crop)."""
    from . import sim_samples

    yield from sim_samples.iter_samples(data_dir, limit, resolution_m)


# ----------------------------------------------------------------------------- Cornell

def read_cornell_rects(path: str | Path) -> list[GraspRectangle]:
    """pcdNNNNcpos.txt: 4 lines "x y" per rectangle; rectangles with NaN corners are skipped."""
    vals = []
    with open(path) as f:
        for line in f:
            parts = line.split()
            if len(parts) >= 2:
                vals.append((float(parts[0]), float(parts[1])))
    rects = []
    for i in range(0, len(vals) - len(vals) % 4, 4):
        p = np.array(vals[i:i + 4])
        if np.all(np.isfinite(p)):
            rects.append(GraspRectangle(p))
    return rects


def read_cornell_pcd_depth(path: str | Path, shape=(480, 640)) -> np.ndarray:
    """Depth (metres) from a Cornell PCD ascii file: |(x, y, z)| / 1000 at pixel index (as GG-CNN)."""
    img = np.zeros(shape, np.float32)
    with open(path) as f:
        for line in f:
            ls = line.split()
            if len(ls) != 5:
                continue
            try:
                x, y, z = float(ls[0]), float(ls[1]), float(ls[2])
                i = int(ls[4])
            except ValueError:
                continue  # header line
            r, c = divmod(i, shape[1])
            if 0 <= r < shape[0]:
                img[r, c] = math.sqrt(x * x + y * y + z * z) / 1000.0
    return img


def read_tiff_depth(path: str | Path) -> np.ndarray:
    d = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if d is None:
        raise ValueError(f"cannot read depth tiff {path}")
    d = np.asarray(d, np.float32)
    if d.ndim == 3:
        d = d[..., 0]
    return d


def read_rgb(path: str | Path) -> np.ndarray:
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise ValueError(f"cannot read image {path}")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def iter_cornell(data_dir: str | Path, limit: int | None = None) -> Iterator[GraspSample]:
    files = sorted(glob.glob(os.path.join(str(data_dir), "**", "pcd*cpos.txt"), recursive=True))
    for n, gpath in enumerate(files):
        if limit is not None and n >= limit:
            break
        stem = gpath[: -len("cpos.txt")]
        rgb = read_rgb(stem + "r.png")
        if os.path.exists(stem + "d.tiff"):
            depth = read_tiff_depth(stem + "d.tiff")
        elif os.path.exists(stem + ".txt"):
            depth = read_cornell_pcd_depth(stem + ".txt", rgb.shape[:2])
        else:
            raise FileNotFoundError(f"no depth for {gpath}: need {stem}d.tiff or {stem}.txt")
        h, w = depth.shape
        roi = Roi((w - CROP_SIZE) // 2, (h - CROP_SIZE) // 2, CROP_SIZE)
        rects = read_cornell_rects(gpath)
        yield sample_from_frame(rgb, depth, rects, roi, categories=[("cornell",)] * len(rects),
                                scene_id=os.path.basename(stem))


# ----------------------------------------------------------------------------- Jacquard

def read_jacquard_rects(path: str | Path) -> list[GraspRectangle]:
    """*_grasps.txt: "x;y;theta_deg;w;h" (theta clockwise as viewed, w opening, h jaw) per line."""
    rects = []
    with open(path) as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            x, y, theta, w, h = (float(v) for v in line.split(";")[:5])
            rects.append(GraspRectangle.from_grasp(x, y, -math.radians(theta), w, h))
    return rects


def iter_jacquard(data_dir: str | Path, limit: int | None = None, size: int = CROP_SIZE) -> Iterator[GraspSample]:
    files = sorted(glob.glob(os.path.join(str(data_dir), "**", "*_grasps.txt"), recursive=True))
    for n, gpath in enumerate(files):
        if limit is not None and n >= limit:
            break
        stem = gpath[: -len("_grasps.txt")]
        rgb = read_rgb(stem + "_RGB.png")
        depth = read_tiff_depth(stem + "_perfect_depth.tiff")
        s = size / depth.shape[1]
        rgb_s = cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)
        depth_s = cv2.resize(depth, (size, size), interpolation=cv2.INTER_NEAREST)
        rects = shift_rects(read_jacquard_rects(gpath), 0, 0, s)
        yield sample_from_frame(rgb_s, depth_s, rects, Roi(0, 0, size), categories=[("jacquard",)] * len(rects),
                                scene_id=os.path.basename(stem))


# ----------------------------------------------------------------------------- dispatch

def detect_format(data_dir: str | Path) -> str:
    d = str(data_dir)
    if os.path.exists(os.path.join(d, "manifest.json")):
        return "synthetic"
    if glob.glob(os.path.join(d, "**", "pcd*cpos.txt"), recursive=True):
        return "cornell"
    if glob.glob(os.path.join(d, "**", "*_grasps.txt"), recursive=True):
        return "jacquard"
    return "synthetic"


def iter_dataset(data_dir: str | Path, fmt: str = "auto", limit: int | None = None,
                 resolution_m: float | None = DEFAULT_GROUND_RESOLUTION_M) -> Iterator[GraspSample]:
    """Samples of a dataset; synthetic scenes in the metric view at resolution_m (m/px, None: the
    plain crop); Cornell and Jacquard (no camera model) always as plain crops."""
    if not Path(data_dir).exists():
        raise FileNotFoundError(f"data directory {data_dir} does not exist")
    fmt = detect_format(data_dir) if fmt == "auto" else fmt
    readers = {"synthetic": iter_synthetic, "cornell": iter_cornell, "jacquard": iter_jacquard}
    if fmt not in readers:
        raise ValueError(f"data format must be one of {sorted(readers)} or auto, got {fmt!r}")
    if fmt == "synthetic":
        return iter_synthetic(data_dir, limit, resolution_m)
    return readers[fmt](data_dir, limit)


def load_samples(data_dir: str | Path, fmt: str = "auto", limit: int | None = None,
                 progress: bool = True, resolution_m: float | None = DEFAULT_GROUND_RESOLUTION_M) -> list[GraspSample]:
    from tqdm import tqdm

    it = iter_dataset(data_dir, fmt, limit, resolution_m)
    total = limit
    if total is None and detect_format(data_dir) == "synthetic" and fmt in ("auto", "synthetic"):
        try:
            from fsg.sim.dataset_reader import load_dataset

            total = len(load_dataset(data_dir))
        except Exception:  # noqa: BLE001 - only the progress bar total
            total = None
    return list(tqdm(it, desc=f"load {data_dir}", unit="scene", disable=not progress, total=total))


# ----------------------------------------------------------------------------- cache

#: what a cache's samples hold; a cache of another version is stale and made again
#: (2: `GraspSample.glass_mask`, session 8; 1: a bare list of samples, before)
CACHE_VERSION = 2


def save_cache(samples: list[GraspSample], path: str | Path) -> None:
    """Pickle the pre-processed samples (a few hundred MB for a few thousand scenes)."""
    import pickle

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    tmp = f"{path}.{os.getpid()}.tmp"  # two processes making the same cache never share a file
    with open(tmp, "wb") as f:
        pickle.dump({"cache_version": CACHE_VERSION, "samples": samples}, f, protocol=pickle.HIGHEST_PROTOCOL)
    os.replace(tmp, path)


def load_cache(path: str | Path) -> list[GraspSample] | None:
    """The samples of a cache written by `save_cache`, or None when it is of another version."""
    import pickle

    with open(path, "rb") as f:
        obj = pickle.load(f)
    if isinstance(obj, list):  # version 1: samples without glass masks
        obj = {"cache_version": 1, "samples": obj}
    if obj.get("cache_version") != CACHE_VERSION:
        return None
    return obj["samples"]


def load_samples_cached(data_dir, fmt="auto", limit=None, cache: str | Path | None = None,
                        resolution_m: float | None = DEFAULT_GROUND_RESOLUTION_M) -> list[GraspSample]:
    """`load_samples`, through a pickle cache at `cache` (made if missing or of another
    `CACHE_VERSION`; one cache per resolution)."""
    if cache is not None and Path(cache).exists():
        samples = load_cache(cache)
        if samples is not None:
            log.info("using pre-processed cache %s", cache)
            return samples
        log.warning("cache %s was made by an older version of the samples: making it again", cache)
    samples = load_samples(data_dir, fmt, limit, resolution_m=resolution_m)
    if cache is not None:
        save_cache(samples, cache)
    return samples
