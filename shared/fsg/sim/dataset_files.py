"""The files of a synthetic dataset directory (written by fsg.sim.dataset, read by
fsg.sim.dataset_reader).

DIR/manifest.json (generator version, split, seed, sensor, clutter, shard size, sensor and label
configs) and DIR/shard_00000.npz, ... (`shard_size` scenes each, the last one shorter): the
scenes' images stacked (padded to the largest image, cut on reading), their camera and table
arrays stacked, their grasp arrays concatenated with `rect_offsets` (scene j's grasps are rows
rect_offsets[j]:rect_offsets[j + 1]), objects, draws and meta as JSON strings. A shard is
written to a temporary file and renamed, so a complete shard is never half written.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np


class DatasetError(ValueError):
    """A dataset directory that is missing, incomplete or of another configuration."""


def read_manifest(path) -> dict:
    """The manifest of dataset directory `path` (DatasetError when there is none)."""
    p = Path(path) / "manifest.json"
    if not p.exists():
        raise DatasetError(f"{path} is not a dataset directory (no manifest.json)")
    return json.loads(p.read_text())


def pack_shard(scenes: list[dict], meta: dict) -> dict:
    """The arrays of one shard file holding `scenes` (generate_scene's dicts) and the run's meta."""
    arrays = {}
    H = max(s["rgb"].shape[0] for s in scenes)
    W = max(s["rgb"].shape[1] for s in scenes)
    for key in ("rgb", "depth", "depth_ideal", "seg"):  # images of several sizes: padded, cut on reading
        arrays[key] = np.stack([np.pad(s[key], [(0, H - s[key].shape[0]), (0, W - s[key].shape[1])]
                                       + [(0, 0)] * (s[key].ndim - 2)) for s in scenes])
    for key in ("intrinsics", "image_size", "T_world_camera", "table_plane"):
        arrays[key] = np.stack([s[key] for s in scenes])
    arrays["scene_index"] = np.array([s["scene_index"] for s in scenes], np.int64)
    for key in ("rects", "grasp_centres", "grasp_angles", "grasp_widths_px", "grasp_jaw_px", "grasp_heights",
                "grasp_object"):
        arrays[key] = np.concatenate([s[key] for s in scenes])
    arrays["rect_offsets"] = np.cumsum([0] + [len(s["rects"]) for s in scenes]).astype(np.int64)
    arrays["objects_json"] = np.array(json.dumps([s["objects"] for s in scenes]))
    arrays["draws_json"] = np.array(json.dumps([s.get("draw") for s in scenes]))
    arrays["meta_json"] = np.array(json.dumps(meta))
    return arrays


def unpack_scene(z: dict, j: int, meta: dict) -> dict:
    """Scene j of a loaded shard `z` (JSON fields decoded) as the scene dict of fsg.sim.dataset_reader."""
    a, b = int(z["rect_offsets"][j]), int(z["rect_offsets"][j + 1])
    out = {key: z[key][j] for key in ("rgb", "depth", "depth_ideal", "intrinsics", "image_size", "T_world_camera",
                                      "table_plane")}
    w, h = (int(v) for v in out["image_size"])
    for key in ("rgb", "depth", "depth_ideal"):
        out[key] = out[key][:h, :w]
    out["seg"] = z["seg"][j][:h, :w].astype(np.int32)
    for key in ("rects", "grasp_centres", "grasp_angles", "grasp_widths_px", "grasp_jaw_px", "grasp_heights",
                "grasp_object"):
        out[key] = z[key][a:b]
    out["objects"] = z["objects"][j]
    out["draw"] = z["draws"][j] if z.get("draws") is not None else None
    out["scene_index"] = int(z["scene_index"][j])
    for key in ("split", "seed", "sensor", "generator_version"):
        out[key] = meta[key]
    return out


def savez(path: Path, arrays: dict, level: int = 1) -> None:
    """np.savez with a chosen zlib level (1: fast, about 3x smaller than raw; 0: stored)."""
    import zipfile

    comp = zipfile.ZIP_DEFLATED if level > 0 else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, "w", compression=comp, compresslevel=level if level > 0 else None,
                         allowZip64=True) as zf:
        for key, val in arrays.items():
            with zf.open(key + ".npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(val), allow_pickle=False)


def shard_path(out: Path, k: int) -> Path:
    """Path of shard k of dataset directory `out`."""
    return out / f"shard_{k:05d}.npz"


def shard_complete(path: Path, n_expected: int) -> bool:
    """True when the shard file at `path` is readable and holds `n_expected` scenes."""
    if not path.exists():
        return False
    try:
        with np.load(path) as z:
            return int(len(z["scene_index"])) == n_expected
    except Exception:  # truncated / corrupt: regenerate
        return False
