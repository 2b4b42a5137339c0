"""Reading a synthetic dataset directory (fsg.sim.dataset_files): `load_dataset(DIR)[i]` /
`iter_scenes(DIR)` give one dict per scene.

The fields of a scene dict (images are full 640 x 480, pixel frame of fsg.geometry, metres, world
frame z up):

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
    grasp_angles    (N,) float32      closing-line angle, rad in (-pi/2, pi/2] (fsg.geometry)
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
from pathlib import Path

import numpy as np

from .dataset_files import DatasetError, read_manifest, unpack_scene

SCENE_FIELDS = (
    "rgb", "depth", "depth_ideal", "seg", "objects", "rects", "grasp_centres", "grasp_angles", "grasp_widths_px",
    "grasp_jaw_px", "grasp_heights", "grasp_object", "intrinsics", "image_size", "T_world_camera", "table_plane",
    "scene_index", "split", "seed", "sensor", "generator_version", "draw",
)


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
        return unpack_scene(z, i - int(self._starts[k]), z["meta"])

    def __iter__(self):
        for i in range(len(self)):
            yield self[i]


def load_dataset(path) -> SyntheticDataset:
    """The dataset in directory `path` (DatasetError when it is none or holds no shards)."""
    return SyntheticDataset(path)


def iter_scenes(path):
    """Yield every scene dict of a dataset directory in order (see the module docstring)."""
    yield from SyntheticDataset(path)


#: Scene draw fields `scene_draw_labels` reads (fsg.sim.randomise.WorldDraw): categorical ones, and
#: "tilt": "straight" (the camera straight down, tilt_deg 0) or "tilted".
DRAW_LABEL_FIELDS = ("sensor", "camera", "table", "table_pattern", "tilt")


def scene_draw_labels(path, field: str) -> dict[str, str]:
    """{scene id ("<split><scene_index>", as the training samples name them): the scene's value of
    draw `field` (DRAW_LABEL_FIELDS)} for every scene of a dataset directory, read from the shards'
    draws without their images. A scene without a recorded draw (the layout's own world) has the
    layout's value (WorldDraw's default; its sensor is the manifest's); None reads "none"."""
    from .randomise import WorldDraw

    if field not in DRAW_LABEL_FIELDS:
        raise ValueError(f"draw field must be one of {', '.join(DRAW_LABEL_FIELDS)}, got {field!r}")
    ds = SyntheticDataset(path)
    split = str(ds.manifest.get("split", ""))
    layout = WorldDraw(sensor=str(ds.manifest.get("sensor", "fuzzy"))).to_dict()
    out: dict[str, str] = {}
    for shard in ds.shards:
        with np.load(shard) as z:
            index = [int(i) for i in z["scene_index"]]
            draws = json.loads(str(z["draws_json"])) if "draws_json" in z.files else [None] * len(index)
        for i, d in zip(index, draws):
            d = d or layout
            value = ("straight" if float(d["tilt_deg"]) == 0.0 else "tilted") if field == "tilt" else d.get(field)
            out[f"{split}{i}"] = "none" if value is None else str(value)
    return out


def scene_camera(scene: dict):
    """The scene's recorded camera: PinholeCamera(intrinsics, T_world_camera)."""
    from ..geometry import CameraIntrinsics, PinholeCamera

    fx, fy, cx, cy = (float(v) for v in scene["intrinsics"])
    w, h = (int(v) for v in scene["image_size"])
    return PinholeCamera(CameraIntrinsics(fx, fy, cx, cy, w, h), scene["T_world_camera"])


def scene_table_plane(scene: dict):
    """The scene's recorded table plane (camera frame, m) as a TablePlane."""
    from ..geometry import TablePlane

    return TablePlane.from_coefficients(scene["table_plane"])
