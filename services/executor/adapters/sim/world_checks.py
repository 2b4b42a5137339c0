"""The simulated world's side of the simulation adapter (fsg_executor.capabilities.SimControl, and
RobotAdapter's success checks): which object a job targets, whether it is held and placed, how many
objects are left, and the reset that drops new ones. World frame, metres; every world access holds
the adapter's lock."""

from __future__ import annotations

import math

import numpy as np

from ..base import AdapterError


class SimWorldChecks:
    """Mixed into SimAdapter: uses its `world`, `lock`, `gripper`, `user_objects` and `_target`."""

    def begin_job(self, target_xy) -> None:
        with self.lock:
            self._target = None
            if self.world is None:
                return
            best, best_d = None, 0.10  # the object must be within 10 cm of the grasp
            for b in self.world.object_ids:
                (x, y, _z), _ = self.world.object_pose(b)
                d = math.hypot(x - target_xy[0], y - target_xy[1])
                if d < best_d:
                    best, best_d = b, d
            self._target = best

    @property
    def target(self) -> int | None:
        return self._target

    def target_info(self) -> dict | None:
        with self.lock:
            if self._target is None or self.world is None or self._target not in self.world.object_ids:
                return None
            spec = self.world.object_spec(self._target)
            return {"body_id": self._target, "shape_id": spec.shape_id, "family": spec.family,
                    "categories": sorted(spec.categories)}

    def objects_on_table(self) -> int | None:
        with self.lock:
            return None if self.world is None else len(self.world.objects_on_table())

    def reset_scene(self, families, seed: int = 0, split: str = "test") -> list[dict]:
        """Clear the table and drop one object per name: the user object of that name
        (`user_objects`, from `--objects-file`), else a seeded object of that family of the split.
        Returns the spawned objects (body id, shape id, family, categories, position in m)."""
        from fsg.sim.objects import object_library

        if self.world is None:
            raise AdapterError("this adapter has no simulated world")
        lib = object_library(split)
        user = self.user_objects or {}
        rng = np.random.default_rng(seed)
        specs = []
        for fam in families:
            if fam in user:
                specs.append(user[fam])
                continue
            pool = [s for s in lib if s.family == fam]
            if not pool:
                names = f" nor a user object ({', '.join(sorted(user))})" if user else ""
                raise ValueError(f"no object family {fam!r} in split {split!r}{names}")
            specs.append(pool[int(rng.integers(len(pool)))])
        with self.lock:
            self.world.remove_all()
            ids = self.world.spawn(specs, rng) if specs else []
            out = []
            for b, s in zip(ids, specs, strict=True):
                (x, y, z), _ = self.world.object_pose(b)
                out.append({"body_id": b, "shape_id": s.shape_id, "family": s.family,
                            "categories": sorted(s.categories), "position": [x, y, z]})
        return out

    def object_held(self, min_height: float) -> bool | None:
        with self.lock:
            if self._target is None:
                return False
            return (self.world.object_height_above_table(self._target) >= min_height
                    and self.gripper.touching(self._target))

    def object_placed(self) -> bool | None:
        with self.lock:
            return self._target is not None and self.world.is_in_basket(self._target)
