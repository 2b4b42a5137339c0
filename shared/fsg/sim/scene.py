"""`SimWorld`: the PyBullet world of the cell (DIRECT mode, headless) and its overhead camera.

World frame (README "Conventions", docs/sim.md): z up, metres, table top z = 0 (a 1.4 x 1.0 m slab), basket centred at
(0, 0.40, 0) (inner 0.20 x 0.20 m, walls 0.08 m), objects dropped in |x|, |y| <= 0.15 m.
Camera: at (0, 0, 1.0) looking straight down (optical x = world +x, optical y = world -y,
optical z = world -z), 640 x 480 with `fsg.geometry.D435_640x480` intrinsics (fsg.sim.layout).
The OpenGL projection is built from the pinhole intrinsics so that a world point projects to
exactly the pixel `PinholeCamera.world_to_pixel` gives (fsg.sim.gl_camera).

`capture()` renders once with TinyRenderer (RGB, depth buffer, segmentation), converts the
depth buffer to metric depth along the optical axis (`depth_ideal`), applies the fuzzy-depth
sensor model (`fsg.sim.sensor`) and composites the RGB of transparent / specular materials
(`fsg.sim.rgb_compositing`); the frame is a `SimFrame` (fsg.sim.sim_frame).
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb

from ..geometry import PinholeCamera, TablePlane
from .bodies import build_basket, build_table, object_shapes
from .gl_camera import depth_buffer_to_metres, projection_matrix, view_matrix
from .layout import BASKET_CENTER, BASKET_INNER, BASKET_WALL_H, WORKSPACE_HALF, default_camera
from .objects import ObjectSpec
from .rgb_compositing import composite_rgb, table_texture
from .sensor import SensorConfig, fuzzy_depth
from .sim_frame import SimFrame, VisibleObject
from .world_plane import plane_world_to_camera, table_height_image

SENSORS = ("fuzzy", "ideal", "stereo")
#: What `SimWorld.apply_draw` changes and `apply_draw(None)` gives back.
_DRAWN_STATE = ("camera", "light", "sensor", "sensor_config", "stereo_config", "table_rgb", "table_kind",
                "table_pattern")
DEFAULT_LIGHT = {"direction": (0.3, 0.2, 1.0), "ambient": 0.55, "diffuse": 0.45, "specular": 0.05, "shadow": 0}


def check_substeps(n, name: str = "substeps") -> int:
    """A physics substep count as an int >= 1 (ValueError naming `name` otherwise)."""
    if int(n) < 1:
        raise ValueError(f"{name} must be >= 1, got {n}")
    return int(n)


class SimWorld:
    """The simulated cell: table, basket, dropped objects and the overhead fuzzy-depth camera.

    seed: seeds the sensor noise and the table texture of each capture sequence;
    sensor: "fuzzy" (parametric D435-like artefacts), "ideal" (true depth, same composited RGB) or
    "stereo" (rendered IR dot-pattern pair + SGBM, fsg.sim.stereo);
    client: an existing PyBullet physics client id to build into (else a new DIRECT one);
    time_step: seconds per `step`; substeps: solver substeps per step (the executor uses 2).
    """

    def __init__(self, seed: int = 0, sensor: str = "fuzzy", client: int | None = None,
                 camera: PinholeCamera | None = None, sensor_config: SensorConfig | None = None,
                 time_step: float = 1.0 / 240.0, substeps: int = 1):
        if sensor not in SENSORS:
            raise ValueError(f"sensor must be one of {SENSORS}, got {sensor!r}")
        self.sensor = sensor
        self.sensor_config = sensor_config or SensorConfig()
        self.rng = np.random.default_rng(seed)
        self._own_client = client is None
        self.client = pb.connect(pb.DIRECT) if client is None else int(client)
        self._time_step = time_step
        self.set_substeps(substeps)
        self.camera = camera or default_camera()
        self._proj = projection_matrix(self.camera.intrinsics).T.flatten().tolist()  # column-major
        self._view = view_matrix(self.camera).T.flatten().tolist()
        self._specs: dict[int, ObjectSpec] = {}
        self._shape_cache: dict[tuple, tuple[int, int]] = {}
        self.table_id = build_table(self.client)
        self.basket_id = build_basket(self.client)
        self.table_rgb = np.array([0.55, 0.45, 0.35])
        self.table_kind: str | None = None
        self.table_pattern: str | None = None  # fsg.sim.table_patterns name (randomised world only)
        self.light = dict(DEFAULT_LIGHT)
        self.draw = None  # the WorldDraw of a randomised scene (fsg.sim.randomise), else None
        self.stereo_config = None  # fsg.sim.stereo.StereoConfig of a drawn stereo sensor (None: defaults)
        self.new_table_appearance()

    def set_camera(self, camera: PinholeCamera) -> None:
        """Render from another camera (intrinsics and pose) from now on."""
        self.camera = camera
        self._proj = projection_matrix(camera.intrinsics).T.flatten().tolist()  # column-major
        self._view = view_matrix(camera).T.flatten().tolist()
        self.__dict__.pop("_table_depth", None)

    def apply_draw(self, draw) -> None:
        """Take a randomised scene's camera, table, light and sensor (fsg.sim.randomise.WorldDraw);
        None gives back what the world had before the first draw (camera, light, table, sensor and
        its configs; nothing to do when no draw is applied)."""
        from . import randomise

        if draw is None:
            if self.draw is not None:
                saved = self._pre_draw
                self.set_camera(saved.pop("camera"))
                for k, v in saved.items():
                    setattr(self, k, v)
            self.draw = None
            return
        if self.draw is None:
            self._pre_draw = {k: getattr(self, k) for k in _DRAWN_STATE}
        self.draw = draw
        T = randomise.camera_pose(draw.height_m, draw.tilt_deg, draw.tilt_azimuth_deg, draw.roll_deg, draw.aim_xy_m)
        self.set_camera(PinholeCamera(draw.camera_intrinsics, T))
        if draw.table is not None:
            self.table_rgb = np.asarray(draw.table_rgb, float)
            self.table_kind = draw.table
            self.table_pattern = draw.table_pattern
        self.light = dict(draw.light)
        if draw.sensor not in SENSORS:
            raise ValueError(f"draw sensor must be one of {SENSORS}, got {draw.sensor!r}")
        self.sensor = draw.sensor
        self.sensor_config = randomise.sensor_config(draw)
        self.stereo_config = randomise.stereo_config(draw) if draw.sensor == "stereo" else None

    def reset(self) -> None:
        """Empty the physics world and rebuild table and basket (bit-identical scenes per seed).

        Only for a world this object created (it resets the whole PyBullet client)."""
        if not self._own_client:
            self.remove_all()
            return
        pb.resetSimulation(physicsClientId=self.client)
        self._physics()
        self._specs.clear()
        self._shape_cache.clear()
        self.table_id = build_table(self.client)
        self.basket_id = build_basket(self.client)

    def _physics(self) -> None:
        pb.setGravity(0, 0, -9.81, physicsClientId=self.client)
        pb.setTimeStep(self._time_step, physicsClientId=self.client)
        pb.setPhysicsEngineParameter(numSubSteps=self._substeps, physicsClientId=self.client)

    @property
    def substeps(self) -> int:
        return self._substeps

    def set_substeps(self, n: int) -> None:
        """Split each `step` (time_step s) into n solver substeps: finer contacts for manipulation
        (a 0.2 m/s finger moves 0.8 mm per 1/240 s step, close to a card's thickness)."""
        self._substeps = check_substeps(n)
        self._physics()

    def new_table_appearance(self, rng: np.random.Generator | None = None) -> None:
        """Random table colour (wood / grey / white-ish) and texture for the next captures."""
        rng = self.rng if rng is None else rng
        choices = np.array([[0.62, 0.48, 0.34], [0.55, 0.55, 0.55], [0.80, 0.78, 0.74], [0.35, 0.38, 0.42],
                            [0.70, 0.60, 0.45]])
        self.table_rgb = np.clip(choices[int(rng.integers(len(choices)))] + rng.uniform(-0.06, 0.06, 3), 0, 1)
        self._texture_seed = int(rng.integers(2**31))
        self.table_kind = None
        self.table_pattern = None

    # ------------------------------------------------------------------ objects
    def _shapes(self, spec: ObjectSpec) -> tuple[int, int]:
        """(collision, visual) shape ids of `spec`, built once per shape in this client."""
        key = (spec.shape_id, spec.parts)
        if key not in self._shape_cache:
            self._shape_cache[key] = object_shapes(self.client, spec)
        return self._shape_cache[key]

    def add_object(self, spec: ObjectSpec, position, orientation=(0, 0, 0, 1)) -> int:
        """Create the body of `spec` at a world pose (position m, quaternion xyzw); returns its id."""
        col, vis = self._shapes(spec)
        c = self.client
        b = pb.createMultiBody(spec.mass, col, vis, basePosition=position, baseOrientation=orientation,
                               physicsClientId=c)
        pb.changeDynamics(b, -1, lateralFriction=spec.friction, spinningFriction=0.001, rollingFriction=0.0005,
                          restitution=0.05, linearDamping=0.1, angularDamping=0.2, physicsClientId=c)
        self._specs[b] = spec
        return b

    def spawn(self, specs: list[ObjectSpec], rng: np.random.Generator, settle_steps: int = 240,
              max_steps: int = 720) -> list[int]:
        """Drop objects at random poses over the workspace (one after the other), then settle.

        Objects are placed with a random yaw, upright with probability `spec.upright_prob` else
        tumbled, |x|, |y| <= 0.15 - half their size, a few centimetres above the table (or the
        objects already there). Objects that leave the workspace while settling are pulled back.
        """
        ids = []
        for spec in specs:
            if rng.uniform() < spec.upright_prob:
                q = pb.getQuaternionFromEuler((0, 0, rng.uniform(-math.pi, math.pi)))
            else:
                q = pb.getQuaternionFromEuler((rng.uniform(-math.pi, math.pi), rng.uniform(-math.pi, math.pi),
                                               rng.uniform(-math.pi, math.pi)))
            r = 0.5 * math.hypot(spec.dims[0], spec.dims[1])
            lim = max(0.02, WORKSPACE_HALF - min(r, 0.06))
            x, y = rng.uniform(-lim, lim, 2)
            z = 0.5 * max(spec.dims) + 0.005 + 0.04 * len(ids)
            ids.append(self.add_object(spec, (float(x), float(y), float(z)), q))
            self.step(40)
        self.settle(settle_steps, max_steps)
        for b in ids:
            (x, y, z), q = pb.getBasePositionAndOrientation(b, physicsClientId=self.client)
            if abs(x) > WORKSPACE_HALF or abs(y) > WORKSPACE_HALF:
                x, y = float(np.clip(x, -0.12, 0.12)), float(np.clip(y, -0.12, 0.12))
                pb.resetBasePositionAndOrientation(b, (x, y, z + 0.01), q, physicsClientId=self.client)
                self.settle(120, 240)
        return ids

    def settle(self, min_steps: int = 240, max_steps: int = 720, v_tol: float = 0.005) -> None:
        """Step at least `min_steps` and until all objects are slower than v_tol (m/s, rad/s)."""
        self.step(min_steps)
        n = min_steps
        while n < max_steps:
            moving = False
            for b in self._specs:
                v, w = pb.getBaseVelocity(b, physicsClientId=self.client)
                if max(map(abs, v)) > v_tol or max(map(abs, w)) > 10 * v_tol:
                    moving = True
                    break
            if not moving:
                return
            self.step(60)
            n += 60

    def remove_all(self) -> None:
        for b in list(self._specs):
            pb.removeBody(b, physicsClientId=self.client)
        self._specs.clear()

    def remove(self, body_id: int) -> None:
        pb.removeBody(body_id, physicsClientId=self.client)
        self._specs.pop(body_id, None)

    @property
    def object_ids(self) -> list[int]:
        return list(self._specs)

    def object_spec(self, body_id: int) -> ObjectSpec:
        try:
            return self._specs[body_id]
        except KeyError:
            raise KeyError(f"body {body_id} is not an object of this world") from None

    def object_pose(self, body_id: int):
        return pb.getBasePositionAndOrientation(body_id, physicsClientId=self.client)

    def object_height_above_table(self, body_id: int) -> float:
        """Height (m) of the lowest point of the body's bounding box above the table (z = 0)."""
        lo, _ = pb.getAABB(body_id, physicsClientId=self.client)
        return float(lo[2])

    def object_top_height(self, body_id: int) -> float:
        _, hi = pb.getAABB(body_id, physicsClientId=self.client)
        return float(hi[2])

    def is_in_basket(self, body_id: int) -> bool:
        """True when the body's centre lies inside the basket walls and below their top."""
        (x, y, z), _ = pb.getBasePositionAndOrientation(body_id, physicsClientId=self.client)
        a = BASKET_INNER / 2
        return abs(x - BASKET_CENTER[0]) <= a and abs(y - BASKET_CENTER[1]) <= a and 0.0 <= z <= BASKET_WALL_H + 0.05

    def objects_on_table(self, margin: float = 0.03) -> list[int]:
        """Objects whose centre lies over the drop area (|x|, |y| <= WORKSPACE_HALF + margin, m)
        and below 10 cm above the table: what is left to clear (not in the basket, not fallen off)."""
        out = []
        for b in self._specs:
            (x, y, z), _ = pb.getBasePositionAndOrientation(b, physicsClientId=self.client)
            if abs(x) <= WORKSPACE_HALF + margin and abs(y) <= WORKSPACE_HALF + margin and -0.01 <= z <= 0.10:
                out.append(b)
        return out

    def step(self, n: int = 1) -> None:
        for _ in range(int(n)):
            pb.stepSimulation(physicsClientId=self.client)

    # ------------------------------------------------------------------ camera
    @property
    def table_plane_camera(self) -> TablePlane:
        """The table plane z = 0 in the camera frame."""
        return plane_world_to_camera(self.camera)

    def render(self, T_world_camera: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb uint8 (H, W, 3), true depth float32 m, seg int32) of one TinyRenderer pass.

        T_world_camera: render from another pose with the same intrinsics (default: the camera)."""
        k = self.camera.intrinsics
        view = self._view if T_world_camera is None else \
            view_matrix(PinholeCamera(k, T_world_camera)).T.flatten().tolist()
        _, _, rgba, buf, seg = pb.getCameraImage(
            k.width, k.height, viewMatrix=view, projectionMatrix=self._proj,
            renderer=pb.ER_TINY_RENDERER, shadow=int(self.light["shadow"]),
            lightDirection=tuple(self.light["direction"]), lightAmbientCoeff=self.light["ambient"],
            lightDiffuseCoeff=self.light["diffuse"], lightSpecularCoeff=self.light["specular"],
            physicsClientId=self.client)
        rgb = np.asarray(rgba, dtype=np.uint8).reshape(k.height, k.width, 4)[..., :3]
        depth = depth_buffer_to_metres(np.asarray(buf, dtype=np.float32).reshape(k.height, k.width))
        seg = np.asarray(seg, dtype=np.int32).reshape(k.height, k.width)
        return rgb, depth, seg

    def capture(self, rng: np.random.Generator | None = None) -> SimFrame:
        """Render the scene and apply the sensor model (`self.sensor`) and the RGB compositing."""
        rng = self.rng if rng is None else rng
        rgb, depth_ideal, seg = self.render()
        static = (self.table_id, self.basket_id)
        materials = {b: s.material for b, s in self._specs.items()}
        tex = table_texture(depth_ideal.shape, self.table_rgb, self._texture_seed, self.table_kind,
                            self.table_pattern)
        rgb = composite_rgb(rgb, depth_ideal, seg, materials, self.camera.intrinsics, rng,
                            table_id=self.table_id, table_image=tex, cfg=self.sensor_config,
                            tints={b: s.rgba for b, s in self._specs.items()})
        if self.draw is not None:
            from .randomise import camera_effects

            rgb = camera_effects(rgb, self.draw)
        if self.sensor == "fuzzy":
            depth = fuzzy_depth(depth_ideal, seg, materials, rng, self.sensor_config,
                                intrinsics=self.camera.intrinsics, table_depth=self.table_depth_image())
        elif self.sensor == "stereo":
            depth = self._stereo_depth(rgb, depth_ideal, seg, materials, rng)
        else:
            depth = depth_ideal.copy()
        seg_out = seg.copy()
        seg_out[~np.isin(seg, list(self._specs))] = -1  # table, basket, a robot in view: background
        objs = []
        height = self.height_image(depth_ideal)
        for b, spec in self._specs.items():
            m = seg_out == b
            n = int(m.sum())
            if n:
                objs.append(VisibleObject(b, spec, n, float(height[m].max())))
        return SimFrame(rgb=rgb, depth=depth.astype(np.float32), depth_ideal=depth_ideal, seg=seg_out,
                        camera=self.camera, table_plane=plane_world_to_camera(self.camera), objects=objs,
                        static_ids=static, sensor=self.sensor)

    def _stereo_depth(self, rgb, depth_ideal, seg, materials, rng) -> np.ndarray:
        from .stereo import StereoConfig, ir_pair, sgbm_depth

        cfg = getattr(self, "stereo_config", None) or StereoConfig()
        T_r = self.camera.T_world_camera.copy()
        T_r[:3, 3] += T_r[:3, 0] * cfg.baseline_m  # right imager: +baseline along optical x
        _, depth_r, seg_r = self.render(T_r)
        left, right = ir_pair(rgb, depth_ideal, seg, depth_r, seg_r, materials, self.camera.intrinsics,
                              self.table_depth_image(), rng, cfg)
        self.last_ir_pair = (left, right)
        return sgbm_depth(left, right, self.camera.intrinsics, cfg)

    def height_image(self, depth: np.ndarray) -> np.ndarray:
        """Height (m) above the table z = 0 of every pixel's point at `depth` (m along the axis)."""
        return table_height_image(self.camera, depth)

    def table_depth_image(self) -> np.ndarray:
        """Depth (m) of the table plane z = 0 at every pixel, float32 (H, W)."""
        if not hasattr(self, "_table_depth"):
            k = self.camera.intrinsics
            vv, uu = np.mgrid[0:k.height, 0:k.width]
            self._table_depth = plane_world_to_camera(self.camera).depth_at(k, uu, vv).astype(np.float32)
        return self._table_depth

    def close(self) -> None:
        if self._own_client and self.client is not None:
            try:
                pb.disconnect(physicsClientId=self.client)
            except pb.error:
                pass
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
