"""Synthetic fuzzy-depth dataset generator (`fsg data generate`).

Writes DIR/manifest.json and DIR/shard_00000.npz, ... (fsg.sim.dataset_files) of scenes made by
fsg.sim.dataset_scene: scene i from the seed sequence (seed, i) in a freshly reset world, so a
dataset is deterministic for a seed and shards can be regenerated / resumed independently
(complete shards are skipped). Read it with fsg.sim.dataset_reader (`load_dataset`).
"""

from __future__ import annotations

import json
import math
import os
import time
from dataclasses import asdict
from pathlib import Path

from . import GENERATOR_VERSION
from .dataset_files import DatasetError, pack_shard, savez, shard_complete, shard_path
from .dataset_scene import generate_scene

SHARD_SIZE = 50  # scenes per shard file (the last one shorter)

_WORKER = {}  # this process's (world, library), kept across the shards of one configuration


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
    arrays = pack_shard(scenes, meta)
    path = shard_path(Path(out), k)
    tmp = path.with_suffix(".tmp.npz")
    savez(tmp, arrays, level=1 if compress else 0)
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
        if not shard_complete(shard_path(out, k), n):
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
