"""Synthetic fuzzy-depth dataset: generator (`fsg data generate`), reader, preview and stats.

On disk: DIR/manifest.json (generator version, split, seed, sensor, clutter, shard size, sensor
and label configs) and DIR/shard_00000.npz, ... (`shard_size` scenes each, the last one
shorter). Scene i is generated from the seed sequence (seed, i) in a freshly reset world, so a
dataset is deterministic for a seed and shards can be regenerated / resumed independently
(complete shards are skipped).

`iter_scenes(DIR)` / `load_dataset(DIR)[i]` give one dict per scene with these fields
(images are full 640 x 480, pixel frame of geometry.py, metres, world frame z up):

    rgb             (H, W, 3) uint8   composited colour image
    depth           (H, W) float32    sensor depth along the optical axis, m, 0 = invalid
                                      (fuzzy; true depth when sensor == "ideal"; IR stereo + SGBM
                                      when sensor == "stereo")
    depth_ideal     (H, W) float32    true depth, m
    seg             (H, W) int32      object index per pixel into `objects` (-1 = table/basket)
    objects         list[dict]        per object: index, body_id, shape_id, family, material,
                                      optical ("transparent"|"specular"|"diffuse"), categories
                                      (list of "transparent","specular","flat","small","opaque"),
                                      max_height_m (true), pixels (visible count)
    rects           (N, 4, 2) float32 grasp rectangles, corner (x, y) px in the full image;
                                      corners 0->1 along the closing line, 1->2 along the jaw
    grasp_centres   (N, 2) float32    rectangle centres (x, y) px
    grasp_angles    (N,) float32      closing-line angle, rad in (-pi/2, pi/2] (geometry.py)
    grasp_widths_px (N,) float32      opening width, px
    grasp_jaw_px    (N,) float32      jaw size (rectangle length), px
    grasp_heights   (N,) float32      true object height at the grasp (top between the fingers), m
    grasp_object    (N,) int32        index into `objects` of the grasped object
    intrinsics      (4,) float64      fx, fy, cx, cy (px); image_size (2,) int: width, height
    T_world_camera  (4, 4) float64    camera-to-world extrinsic (p_world = T @ p_camera)
    table_plane     (4,) float64      table plane (a, b, c, d) in the camera frame, n.p + d = 0
    scene_index     int; split "train"|"test"|"holdout"; seed int; sensor "fuzzy"|"ideal"|"stereo"|"mix";
                    generator_version str
    draw            dict | None       the scene's fsg.sim.randomise.WorldDraw (camera, light, table,
                                      sensor and its parameters; random world and OOD variants)

`scene_camera(scene)` / `scene_table_plane(scene)` rebuild the geometry objects.
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from . import GENERATOR_VERSION

SHARD_SIZE = 50
SCENE_FIELDS = (
    "rgb", "depth", "depth_ideal", "seg", "objects", "rects", "grasp_centres", "grasp_angles", "grasp_widths_px",
    "grasp_jaw_px", "grasp_heights", "grasp_object", "intrinsics", "image_size", "T_world_camera", "table_plane",
    "scene_index", "split", "seed", "sensor", "generator_version", "draw",
)


class DatasetError(ValueError):
    """A dataset directory that is missing, incomplete or of another configuration."""


# ----------------------------------------------------------------------------- generation

def scene_rng(seed: int, index: int) -> np.random.Generator:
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


def _pack_shard(scenes: list[dict], meta: dict) -> dict:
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


def _unpack_scene(z: dict, j: int, meta: dict) -> dict:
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


def _savez(path: Path, arrays: dict, level: int = 1) -> None:
    """np.savez with a chosen zlib level (1: fast, about 3x smaller than raw; 0: stored)."""
    import zipfile

    comp = zipfile.ZIP_DEFLATED if level > 0 else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, "w", compression=comp, compresslevel=level if level > 0 else None,
                         allowZip64=True) as zf:
        for key, val in arrays.items():
            with zf.open(key + ".npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(val), allow_pickle=False)


def _shard_path(out: Path, k: int) -> Path:
    return out / f"shard_{k:05d}.npz"


def _shard_complete(path: Path, n_expected: int) -> bool:
    if not path.exists():
        return False
    try:
        with np.load(path) as z:
            return int(len(z["scene_index"])) == n_expected
    except Exception:  # truncated / corrupt: regenerate
        return False


_WORKER = {}


def _worker_world(split: str, sensor: str, objects_file: str | None = None):
    key = (split, sensor, objects_file)
    if key not in _WORKER:
        from .objects import object_library
        from .scene import SimWorld

        _WORKER.clear()
        if objects_file:
            from .user_objects import load_objects_file

            library = load_objects_file(objects_file)
        else:
            library = object_library(split)
        _WORKER[key] = (SimWorld(seed=0, sensor="fuzzy" if sensor == "mix" else sensor), library)
    return _WORKER[key]


def _make_shard(args) -> tuple[int, int, float]:
    out, k, first, n, meta, compress, progress_cb = args
    world, library = _worker_world(meta["split"], meta["sensor"], meta.get("objects_file"))
    t0 = time.perf_counter()
    scenes = []
    for i in range(first, first + n):
        scenes.append(generate_scene(world, library, meta["seed"], i, meta["clutter"],
                                     world_kind=meta.get("world", "fixed"), sensor=meta["sensor"],
                                     overrides=meta.get("overrides")))
        if progress_cb is not None:
            progress_cb(1)
    arrays = _pack_shard(scenes, meta)
    path = _shard_path(Path(out), k)
    tmp = path.with_suffix(".tmp.npz")
    _savez(tmp, arrays, level=1 if compress else 0)
    os.replace(tmp, path)
    return k, n, time.perf_counter() - t0


def _mp_make_shard(args):
    return _make_shard((*args, None))


def _sensor_config_dict(sensor: str) -> dict:
    from .sensor import SensorConfig

    if sensor == "fuzzy":
        return SensorConfig().to_dict()
    if sensor == "stereo":
        from .stereo import StereoConfig

        return dict(asdict(StereoConfig()), model="stereo")
    if sensor == "mix":
        from .randomise import SENSOR_RANGES

        return {"model": "mix", "stereo_share": 0.4, "parametric_ranges": SENSOR_RANGES,
                "note": "per scene: stereo (40 %) or the parametric model with fields drawn from the ranges"}
    return SensorConfig.ideal().to_dict()


def generate(out, scenes: int, split: str = "train", seed: int = 0, sensor: str = "fuzzy", clutter: int = 1,
             shard_size: int = SHARD_SIZE, workers: int = 1, compress: bool = True, progress: bool = True,
             world: str = "fixed", overrides: dict | None = None, objects_file: str | None = None) -> dict:
    """Write (or complete) a dataset of `scenes` scenes in `out`; returns a summary dict.

    split: "train", "test" (24 unseen objects) or "holdout" (objects of families never trained on);
    sensor: "fuzzy", "ideal", "stereo" or "mix" (per scene; random world); world: "fixed" (the
    layout, `overrides` may change its camera height / tilt / table) or "random" (fsg.sim.randomise);
    objects_file: user objects (fsg.sim.user_objects) instead of the split's library.
    Resumable: existing complete shards of the same configuration are kept; a manifest of a
    different configuration raises DatasetError (use a new directory).
    """
    from tqdm import tqdm

    from .labels import LabelConfig

    if split not in ("train", "test", "holdout"):
        raise DatasetError(f"split must be 'train', 'test' or 'holdout', got {split!r}")
    if sensor not in ("fuzzy", "ideal", "stereo", "mix"):
        raise DatasetError(f"sensor must be 'fuzzy', 'ideal', 'stereo' or 'mix', got {sensor!r}")
    if world not in ("fixed", "random"):
        raise DatasetError(f"world must be 'fixed' or 'random', got {world!r}")
    if sensor == "mix" and world != "random":
        raise DatasetError("--sensor mix draws the sensor per scene of the randomised world: add --world random")
    if objects_file:
        from .user_objects import ObjectsFileError, load_objects_file

        try:
            load_objects_file(objects_file)  # every entry checked before anything runs
        except ObjectsFileError as exc:
            raise DatasetError(str(exc)) from None
        objects_file = str(Path(objects_file).resolve())
    if scenes <= 0 or shard_size <= 0 or clutter <= 0 or workers <= 0:
        raise DatasetError("scenes, shard_size, clutter and workers must be positive")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    meta = {"generator_version": GENERATOR_VERSION, "split": split, "seed": int(seed), "sensor": sensor,
            "clutter": int(clutter), "shard_size": int(shard_size), "world": world,
            "overrides": overrides or None, "objects_file": objects_file,
            "sensor_config": _sensor_config_dict(sensor),
            "label_config": asdict(LabelConfig())}
    man_path = out / "manifest.json"
    if man_path.exists():
        old = json.loads(man_path.read_text())
        for key in ("generator_version", "split", "seed", "sensor", "clutter", "shard_size", "world", "overrides",
                    "objects_file"):
            if old.get(key, {"world": "fixed"}.get(key)) != meta[key]:
                raise DatasetError(f"{out} holds a dataset with {key}={old.get(key)!r}, not {meta[key]!r}; "
                                   "use another --out")
    n_shards = math.ceil(scenes / shard_size)
    jobs = []
    for k in range(n_shards):
        first = k * shard_size
        n = min(shard_size, scenes - first)
        if not _shard_complete(_shard_path(out, k), n):
            jobs.append((str(out), k, first, n, meta, compress))
    man = dict(meta, scenes=int(scenes), shards=n_shards, complete=False)
    man_path.write_text(json.dumps(man, indent=1))
    todo = sum(j[3] for j in jobs)
    t0 = time.perf_counter()
    bar = tqdm(total=todo, unit="scene", desc=f"fsg data {split}", disable=not progress)
    if workers == 1 or len(jobs) <= 1:
        for j in jobs:
            _make_shard((*j, bar.update))
    else:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(workers) as pool:
            for _, n, _ in pool.imap_unordered(_mp_make_shard, jobs):
                bar.update(n)
    bar.close()
    dt = time.perf_counter() - t0
    man["complete"] = True
    man_path.write_text(json.dumps(man, indent=1))
    rate = todo / dt if dt > 0 and todo else float("nan")
    return {"out": str(out), "scenes": scenes, "generated": todo, "skipped": scenes - todo, "seconds": dt,
            "scenes_per_s": rate}


# ----------------------------------------------------------------------------- reading

def read_manifest(path) -> dict:
    p = Path(path) / "manifest.json"
    if not p.exists():
        raise DatasetError(f"{path} is not a dataset directory (no manifest.json)")
    return json.loads(p.read_text())


class SyntheticDataset:
    """Random access to the scenes of a dataset directory (shards are loaded lazily, one cached)."""

    def __init__(self, path):
        self.path = Path(path)
        self.manifest = read_manifest(self.path)
        self.shards = sorted(self.path.glob("shard_*.npz"))
        self.shards = [p for p in self.shards if not p.name.endswith(".tmp.npz")]
        if not self.shards:
            raise DatasetError(f"{path} holds no shards")
        self._sizes = []
        for p in self.shards:
            with np.load(p) as z:
                self._sizes.append(int(len(z["scene_index"])))
        self._starts = np.cumsum([0] + self._sizes)
        self._cache: tuple[int, dict] | None = None

    def __len__(self) -> int:
        return int(self._starts[-1])

    def _shard(self, k: int) -> dict:
        if self._cache is None or self._cache[0] != k:
            with np.load(self.shards[k]) as z:
                d = {key: z[key] for key in z.files}
            d["objects"] = json.loads(str(d.pop("objects_json")))
            d["draws"] = json.loads(str(d.pop("draws_json"))) if "draws_json" in d else None
            d["meta"] = json.loads(str(d.pop("meta_json")))
            self._cache = (k, d)
        return self._cache[1]

    def __getitem__(self, i: int) -> dict:
        if i < 0:
            i += len(self)
        if not 0 <= i < len(self):
            raise IndexError(f"scene {i} out of range 0..{len(self) - 1}")
        k = int(np.searchsorted(self._starts, i, side="right") - 1)
        z = self._shard(k)
        return _unpack_scene(z, i - int(self._starts[k]), z["meta"])

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]


def load_dataset(path) -> SyntheticDataset:
    return SyntheticDataset(path)


def iter_scenes(path):
    """Yield every scene dict of a dataset directory in order (see the module docstring)."""
    yield from SyntheticDataset(path)


def scene_camera(scene: dict):
    from ..geometry import CameraIntrinsics, PinholeCamera

    fx, fy, cx, cy = (float(v) for v in scene["intrinsics"])
    w, h = (int(v) for v in scene["image_size"])
    return PinholeCamera(CameraIntrinsics(fx, fy, cx, cy, w, h), scene["T_world_camera"])


def scene_table_plane(scene: dict):
    from ..geometry import TablePlane

    return TablePlane.from_coefficients(scene["table_plane"])
