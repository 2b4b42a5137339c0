"""The randomised world of `fsg data generate --world random` (generator fsg-sim-6).

One `WorldDraw` per scene, drawn from the scene's seeded generator and stored with the scene
(`draw` field, JSON), holds everything that varies besides the objects:

- camera: one of `CAMERA_PRESETS` (common RGB-D cameras at their colour-stream intrinsics, fx
  jittered +-3 %, principal point +-6 px), height 0.55-1.25 m above the table, tilt 0-15 deg
  (half the scenes straight down), any roll about the optical axis, aimed at the drop area's
  centre +-3 cm; drawn again until the network view (fsg.view, DEFAULT_GROUND_RESOLUTION_M) fits
  the image;
- extrinsic error: the recorded T_world_camera and table plane are off the true ones by up to
  0.5 deg and 3 mm (a calibration / plane fit is never exact);
- appearance: table kind (`TABLE_KINDS`: grey, white, black, wood, green mat) and colour jitter
  (40 % of tables any colour instead), a pattern on top (fsg.sim.table_patterns: planks, grid
  lines, stripes, dots, stains, speckle, decals; plain for 3 in 11), how glass looks
  (`GLASS_RANGES`: tint, refraction, rim; with the stereo sensor `GLASS_IR_RANGES`: the IR its
  surface returns and its refraction of the dots),
  light direction, ambient / diffuse / specular share, TinyRenderer shadows, exposure, white
  balance, gamma, RGB noise;
- sensor: "fuzzy" (the parametric model, `SensorConfig` fields drawn from `SENSOR_RANGES`) or
  "stereo" (IR pair + SGBM, baseline and matcher range from the camera and its height; dot
  density one of three projector patterns, so the pattern cache hits), with
  `--sensor mix` 40 % stereo.

`OOD_TABLE_KINDS` are never drawn here: the out-of-distribution suite uses them. Lengths in
metres, angles in degrees unless the name says radians.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from ..geometry import CameraIntrinsics, PinholeCamera
from .sensor import SensorConfig
from .table_patterns import draw_pattern, random_colour

#: (name, width, height, fx, fy, cx, cy, stereo baseline m): colour-stream intrinsics of common
#: RGB-D cameras (nominal values of their data sheets' fields of view).
CAMERA_PRESETS = (
    ("d435_640x480", 640, 480, 609.7, 608.6, 324.0, 227.5, 0.050),
    ("d435_848x480", 848, 480, 611.0, 611.0, 424.0, 240.0, 0.050),
    ("d415_640x480", 640, 480, 598.0, 598.0, 320.0, 240.0, 0.055),
    ("d405_640x480", 640, 480, 385.0, 385.0, 320.0, 240.0, 0.018),
    ("d405_848x480", 848, 480, 428.0, 428.0, 424.0, 240.0, 0.018),
    ("femto_640x576", 640, 576, 504.0, 504.0, 320.0, 288.0, 0.050),
)
HEIGHT_RANGE_M = (0.55, 1.25)
MAX_TILT_DEG = 15.0
TABLE_KINDS = {
    "grey": (0.55, 0.55, 0.55), "white": (0.82, 0.80, 0.77), "black": (0.12, 0.12, 0.13),
    "wood": (0.62, 0.48, 0.34), "green_mat": (0.18, 0.42, 0.30),
}
OOD_TABLE_KINDS = {"red_checker": (0.70, 0.16, 0.12)}
#: glass appearance drawn per scene (SensorConfig's RGB fields; the layout: 0.12, 6, 6, 0.15)
GLASS_RANGES = {"transparent_alpha": (0.05, 0.35), "transparent_refraction_px": (2.0, 14.0),
                "transparent_band_px": (3.0, 10.0), "transparent_rim": (0.05, 0.45)}
#: ... and in the IR of the stereo sensor (StereoConfig; the layout: 0, 0)
GLASS_IR_RANGES = {"ir_glass_reflect": (0.0, 0.25), "ir_refraction_px": (0.0, 8.0)}
#: share of random-world tables whose colour is any colour (random_colour), not a kind's jittered one.
RANDOM_TABLE_COLOUR_P = 0.4
#: SensorConfig field -> (low, high) drawn uniformly per scene (the defaults lie inside).
SENSOR_RANGES = {
    "sigma_1m": (0.0008, 0.0030), "bias_sigma_1m": (0.0004, 0.0020), "bias_scale_px": (30.0, 90.0),
    "edge_dropout": (0.15, 0.55), "edge_flying": (0.10, 0.40), "relief_delta_m": (0.005, 0.012),
    "transparent_hole": (0.15, 0.55), "transparent_surface": (0.01, 0.12), "transparent_refraction_m": (0.01, 0.05),
    "specular_saturation": (0.35, 0.85), "specular_tilted_missing": (0.55, 0.95), "specular_spike": (0.05, 0.25),
}


@dataclass
class WorldDraw:
    """Everything random about one scene except its objects (see the module docstring)."""

    camera: str = "d435_640x480"
    intrinsics: tuple = (609.7, 608.6, 324.0, 227.5, 640, 480)  # fx, fy, cx, cy, width, height
    height_m: float = 1.0
    tilt_deg: float = 0.0
    tilt_azimuth_deg: float = 0.0
    roll_deg: float = 0.0
    aim_xy_m: tuple = (0.0, 0.0)
    extrinsic_error: dict = field(default_factory=lambda: {"rot_deg": [0.0, 0.0, 0.0], "trans_m": [0.0, 0.0, 0.0],
                                                           "plane_tilt_deg": [0.0, 0.0], "plane_offset_m": 0.0})
    table: str | None = "wood"  # None: keep the world's own table appearance
    table_rgb: tuple | None = (0.62, 0.48, 0.34)
    table_pattern: str | None = None  # fsg.sim.table_patterns.TABLE_PATTERNS; None: the kind's own texture
    light: dict = field(default_factory=lambda: {"direction": [0.3, 0.2, 1.0], "ambient": 0.55, "diffuse": 0.45,
                                                 "specular": 0.05, "shadow": 0})
    exposure: float = 1.0
    white_balance: tuple = (1.0, 1.0, 1.0)
    gamma: float = 1.0
    rgb_noise: float = 2.0
    sensor: str = "fuzzy"
    sensor_params: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> WorldDraw:
        return cls(**{k: (tuple(v) if isinstance(v, list) and k in ("intrinsics", "aim_xy_m", "table_rgb",
                                                                         "white_balance") else v)
                      for k, v in d.items()})

    @property
    def camera_intrinsics(self) -> CameraIntrinsics:
        fx, fy, cx, cy, w, h = self.intrinsics
        return CameraIntrinsics(float(fx), float(fy), float(cx), float(cy), int(w), int(h))


def _rot(axis, deg: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    t = math.radians(deg)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K


def camera_pose(height_m: float, tilt_deg: float, azimuth_deg: float, roll_deg: float,
                aim_xy_m=(0.0, 0.0)) -> np.ndarray:
    """T_world_camera (4x4) of a camera `height_m` above the table, its optical axis `tilt_deg` off
    the vertical towards azimuth `azimuth_deg`, rolled by `roll_deg`, looking at (aim_x, aim_y, 0).
    Roll 0 and tilt 0 give the layout's camera (optical x = world +x, optical y = world -y)."""
    R0 = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # straight down, the layout's camera
    R = R0 @ _rot((0, 0, 1), roll_deg)  # roll about the optical axis
    az = math.radians(azimuth_deg)
    axis_w = np.array([-math.sin(az), math.cos(az), 0.0])  # horizontal axis perpendicular to the azimuth
    R = _rot(axis_w, tilt_deg) @ R
    z_w = R[:, 2]  # optical axis in the world, pointing down
    t = -z_w * (height_m / -z_w[2])  # from the aim point back along the axis to the camera height
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.array([aim_xy_m[0], aim_xy_m[1], 0.0]) + t
    return T


def draw_camera(rng: np.random.Generator, draw: WorldDraw, heights=HEIGHT_RANGE_M, max_tilt_deg=MAX_TILT_DEG,
                presets=CAMERA_PRESETS, resolution_m: float | None = None, tries: int = 30) -> WorldDraw:
    """Camera preset, jittered intrinsics and pose, drawn until the network view fits the image."""
    from ..view import DEFAULT_GROUND_RESOLUTION_M, ViewError, metric_view
    from .world_plane import plane_world_to_camera

    res = resolution_m or DEFAULT_GROUND_RESOLUTION_M
    last = None
    for _ in range(tries):
        name, w, h, fx, fy, cx, cy, _ = presets[int(rng.integers(len(presets)))]
        s = rng.uniform(0.97, 1.03)
        intr = (fx * s, fy * s * rng.uniform(0.998, 1.002), cx + rng.uniform(-6, 6), cy + rng.uniform(-6, 6), w, h)
        tilt = 0.0 if rng.uniform() < 0.5 else float(rng.uniform(0.0, max_tilt_deg))
        d = replace(draw, camera=name, intrinsics=tuple(float(v) for v in intr[:4]) + (int(w), int(h)),
                    height_m=float(rng.uniform(*heights)), tilt_deg=tilt,
                    tilt_azimuth_deg=float(rng.uniform(-180, 180)), roll_deg=float(rng.uniform(-180, 180)),
                    aim_xy_m=tuple(float(v) for v in rng.uniform(-0.03, 0.03, 2)))
        cam = PinholeCamera(d.camera_intrinsics, camera_pose(d.height_m, d.tilt_deg, d.tilt_azimuth_deg,
                                                             d.roll_deg, d.aim_xy_m))
        k = cam.intrinsics
        try:
            metric_view(k, plane_world_to_camera(cam), ((k.width - 1) / 2, (k.height - 1) / 2), res, 300)
            return d
        except ViewError as exc:
            last = exc
    raise RuntimeError(f"no camera draw fits the network view in {tries} tries: {last}")


def draw_stereo_params(draw: WorldDraw) -> dict:
    """StereoConfig overrides for the drawn camera: its baseline and a matcher disparity range that
    covers the table and objects up to 0.2 m at this height (disparity = fx * b / z)."""
    preset = {p[0]: p for p in CAMERA_PRESETS}.get(draw.camera)
    b = preset[7] if preset else 0.050
    fx = draw.intrinsics[0]
    z_far = draw.height_m / max(math.cos(math.radians(draw.tilt_deg + 25.0)), 0.3) * 1.1
    z_near = max(0.2, (draw.height_m - 0.2) * 0.9)
    d_min, d_max = fx * b / z_far, fx * b / z_near
    lo = max(0, int(math.floor(d_min)) - 2)
    n = max(16, int(math.ceil((d_max - lo + 2) / 16.0)) * 16)
    return {"baseline_m": b, "min_disparity": lo, "num_disparities": n}


def draw_world(rng: np.random.Generator, sensor: str = "fuzzy", table_kinds: dict | None = None,
               **camera_kw) -> WorldDraw:
    """A full `WorldDraw` for one scene. sensor: "fuzzy", "ideal", "stereo" or "mix" (40 % stereo)."""
    d = draw_camera(rng, WorldDraw(), **camera_kw)
    kinds = table_kinds or TABLE_KINDS
    name = sorted(kinds)[int(rng.integers(len(kinds)))]
    rgb = np.clip(np.asarray(kinds[name]) + rng.uniform(-0.06, 0.06, 3), 0, 1)
    if rng.uniform() < RANDOM_TABLE_COLOUR_P:  # a mat / board of any colour instead of the kind's
        rgb = random_colour(rng)
    pattern = draw_pattern(rng)
    el, az = math.radians(rng.uniform(30, 90)), rng.uniform(-math.pi, math.pi)
    light = {"direction": [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)],
             "ambient": float(rng.uniform(0.35, 0.75)), "diffuse": float(rng.uniform(0.25, 0.6)),
             "specular": float(rng.uniform(0.0, 0.2)), "shadow": int(rng.uniform() < 0.5)}
    err = {"rot_deg": [float(v) for v in rng.uniform(-0.5, 0.5, 3)],
           "trans_m": [float(v) for v in rng.uniform(-0.003, 0.003, 3)],
           "plane_tilt_deg": [float(v) for v in rng.uniform(-0.5, 0.5, 2)],
           "plane_offset_m": float(rng.uniform(-0.003, 0.003))}
    kind = sensor if sensor != "mix" else ("stereo" if rng.uniform() < 0.4 else "fuzzy")
    params: dict = {}
    if kind == "fuzzy":
        params = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in SENSOR_RANGES.items()}
    elif kind == "stereo":
        params = draw_stereo_params(d)
        params.update(noise_sigma=float(rng.uniform(0.005, 0.02)), dot_density=float((0.10, 0.15, 0.20)[int(rng.integers(3))]),
                      ambient=float(rng.uniform(0.15, 0.35)))
    params.update(draw_glass(rng, kind))
    return replace(d, table=name, table_rgb=tuple(float(v) for v in rgb), table_pattern=pattern, light=light,
                   exposure=float(rng.uniform(0.7, 1.3)),
                   white_balance=tuple(float(v) for v in rng.uniform(0.85, 1.15, 3)),
                   gamma=float(rng.uniform(0.85, 1.15)), rgb_noise=float(rng.uniform(1.0, 6.0)),
                   extrinsic_error=err, sensor=kind, sensor_params=params)


def draw_glass(rng: np.random.Generator, sensor: str) -> dict:
    """How glass looks in this scene (`GLASS_RANGES`): its RGB tint, refraction and rim
    (SensorConfig fields, both sensors) and, for the stereo sensor, its IR reflection and
    refraction (StereoConfig fields). The layout's values lie inside the ranges."""
    out = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in GLASS_RANGES.items()}
    ir = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in GLASS_IR_RANGES.items()}
    return out | (ir if sensor == "stereo" else {})


def fixed_draw(rng: np.random.Generator, sensor: str = "fuzzy", height_m: float = 1.0, tilt_deg: float = 0.0,
               table: str | None = None) -> WorldDraw:
    """The layout's world (D435 640 x 480, straight down at 1.0 m, default light and sensor) with
    only the given camera height, tilt (azimuth drawn) or table kind (`TABLE_KINDS` or
    `OOD_TABLE_KINDS`) changed: the out-of-distribution suites, one change each."""
    name, w, h, fx, fy, cx, cy, _ = CAMERA_PRESETS[0]
    kinds = {**TABLE_KINDS, **OOD_TABLE_KINDS}
    if table is not None and table not in kinds:
        raise ValueError(f"table must be one of {sorted(kinds)}, got {table!r}")
    az = float(rng.uniform(-180, 180)) if tilt_deg else 0.0
    rgb = None if table is None else tuple(float(v) for v in np.clip(np.asarray(kinds[table]) +
                                                                     rng.uniform(-0.04, 0.04, 3), 0, 1))
    d = WorldDraw(camera=name, intrinsics=(fx, fy, cx, cy, w, h), height_m=float(height_m), tilt_deg=float(tilt_deg),
                  tilt_azimuth_deg=az, table=table, table_rgb=rgb, sensor=sensor)
    d.light = {"direction": [0.3, 0.2, 1.0], "ambient": 0.55, "diffuse": 0.45, "specular": 0.05, "shadow": 0}
    d.exposure, d.white_balance, d.gamma = 1.0, (1.0, 1.0, 1.0), 1.0
    if sensor == "stereo":
        d.sensor_params = {}
    return d


def sensor_config(draw: WorldDraw) -> SensorConfig:
    """The parametric sensor of a draw (defaults where the draw sets nothing)."""
    if draw.sensor == "ideal":
        return SensorConfig.ideal()
    fields = {k: v for k, v in draw.sensor_params.items() if k in SensorConfig.__dataclass_fields__}
    return SensorConfig().with_(rgb_noise_sigma=float(draw.rgb_noise), **fields)


def stereo_config(draw: WorldDraw):
    from .stereo import StereoConfig

    fields = {k: v for k, v in draw.sensor_params.items() if k in StereoConfig.__dataclass_fields__}
    return replace(StereoConfig(), **fields)


def recorded_extrinsic(T_true: np.ndarray, draw: WorldDraw) -> np.ndarray:
    """T_world_camera as a calibration would report it: the true pose with the draw's small error."""
    e = draw.extrinsic_error
    R = _rot((1, 0, 0), e["rot_deg"][0]) @ _rot((0, 1, 0), e["rot_deg"][1]) @ _rot((0, 0, 1), e["rot_deg"][2])
    T = np.array(T_true, float)
    T[:3, :3] = T[:3, :3] @ R
    T[:3, 3] += np.asarray(e["trans_m"])
    return T


def recorded_plane(plane, draw: WorldDraw):
    """The table plane (camera frame) as a fit would report it: tilted / offset by the draw's error."""
    from ..geometry import TablePlane

    e = draw.extrinsic_error
    n = _rot((1, 0, 0), e["plane_tilt_deg"][0]) @ _rot((0, 1, 0), e["plane_tilt_deg"][1]) @ np.asarray(plane.normal)
    return TablePlane(tuple(n), float(plane.d + e["plane_offset_m"]))


def camera_effects(rgb: np.ndarray, draw: WorldDraw) -> np.ndarray:
    """Exposure, white balance and gamma of the colour camera applied to a uint8 image (noise is
    added by the compositing, `SensorConfig.rgb_noise_sigma`)."""
    x = rgb.astype(np.float32) / 255.0
    x *= np.asarray(draw.white_balance, np.float32)[None, None, :] * np.float32(draw.exposure)
    x = np.clip(x, 0, 1) ** np.float32(draw.gamma)
    return (x * 255.0 + 0.5).astype(np.uint8)
