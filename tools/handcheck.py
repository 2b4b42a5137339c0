"""Ground-truth hand check: how often the simulated soft hand succeeds on labelled grasps.

For each object class (transparent, specular, flat, small, opaque) and trial: drop one object of
that class (seeded), capture the overhead frame, take a random geometric label of that object
(`fsg.sim.labels`, true geometry), convert it to the world with the true depth of the object's
top (`label_to_world`), choose the primitive from the true height (h* = h_m = truth) and run the
executor's job sequence through the sim adapter. Success is judged by the world exactly as for a
job: lifted >= 10 cm, held 2 s, released into the basket. Failures of later benchmarks with
these rates in mind can be blamed on perception, not on the hand.

A tool over the executor and the simulation (docs/architecture.md): `fsg executor hand-check`,
added to the executor's sub-commands by `register`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

CLASSES = ("transparent", "specular", "flat", "small", "opaque")


@dataclass(frozen=True)
class TrialRecord:
    """One trial: the object (family, shape id), whether it was dropped lying (tilted > 45 deg),
    label height h (m), width (m), primitive, closing height (m), outcome, failure reason, and the
    object's highest lift above the table during the job (m)."""

    family: str
    shape_id: str
    lying: bool
    height_m: float
    width_m: float
    primitive: int
    close_height_m: float
    ok: bool
    reason: str
    max_lift_m: float


@dataclass
class ClassResult:
    trials: int = 0
    successes: int = 0
    by_primitive: dict = field(default_factory=dict)  # primitive id -> [successes, trials]
    failures: dict = field(default_factory=dict)  # reason -> count
    records: list = field(default_factory=list)  # one TrialRecord per trial

    @property
    def rate(self) -> float:
        return self.successes / self.trials if self.trials else float("nan")


def _attempt(adapter, world, spec, rng, hand, motion) -> tuple[TrialRecord, int | None]:
    """One trial: drop `spec`, take one of its ground-truth labels at random, execute it with the
    true height; the record and the primitive used (None: the object got no label)."""
    import pybullet as pb
    from fsg.primitives import select_primitive
    from fsg.sim.labels import label_to_world, scene_grasps
    from fsg_executor.adapters.base import AdapterError
    from fsg_executor.grasp_sequence import GraspFailed, GraspTarget, run_grasp

    with adapter.lock:
        world.remove_all()
        (body,) = world.spawn([spec], rng)
        frame = world.capture(rng)
    labels = scene_grasps(frame)
    with adapter.lock:
        _pos, orn = world.object_pose(body)
    z_axis = np.array(pb.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 2]
    lying = bool(abs(z_axis[2]) < math.cos(math.radians(45)))
    idx = np.flatnonzero(labels.body_ids == body)
    if len(idx) == 0:
        nan = float("nan")
        return TrialRecord(spec.family, spec.shape_id, lying, nan, nan, 0, nan, False, "no label", nan), None
    i = int(idx[int(rng.integers(len(idx)))])
    h = float(labels.heights_m[i])
    wg = label_to_world(labels.grasp(i), h, frame.camera)
    choice = select_primitive(h, h, hand)
    width = min(max(wg.width, 0.003), 0.10)
    ok, reason = False, ""
    try:
        run_grasp(adapter, GraspTarget(wg.x, wg.y, wg.yaw, width), choice, motion, lambda *a, **k: None,
                  getattr(hand, "pressure", 1.0), getattr(hand, "flat_pressure", 1.0))
        ok = True
    except GraspFailed as exc:
        reason = str(exc)
    except AdapterError as exc:
        reason = f"robot: {exc}"
    with adapter.lock:
        lift = world.object_height_above_table(body) if body in world.object_ids else float("nan")
    return TrialRecord(spec.family, spec.shape_id, lying, h, width, int(choice.primitive),
                       float(choice.close_height), ok, reason, lift), int(choice.primitive)


def run_hand_check(trials: int = 10, classes=CLASSES, split: str = "test", arm: str = "floating",
                   seed: int = 0, progress: bool = True, hand=None, motion=None,
                   gripper_params=None) -> dict[str, ClassResult]:
    from fsg.sim.objects import object_library, objects_by_category
    from fsg.sim.scene import SimWorld
    from fsg_executor.adapters.base import AdapterError
    from fsg_executor.adapters.sim import SimAdapter
    from fsg_executor.grasp_sequence import retreat

    if hand is None or motion is None:
        from fsg_executor.config import ExecutorConfig
        cfg = ExecutorConfig()
        hand = hand or cfg.hand  # HandSettings: the primitive constants and the squeeze
        motion = motion or cfg.motion
    lib = object_library(split)
    results: dict[str, ClassResult] = {}
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=trials * len(classes), desc="hand check", unit="grasp")
    world = SimWorld(seed=seed, sensor="ideal")
    adapter = SimAdapter(world, arm=arm, gripper_params=gripper_params)
    adapter.connect()
    adapter.home()
    try:
        for ci, cls in enumerate(classes):
            pool = objects_by_category(lib, cls)
            res = results.setdefault(cls, ClassResult())
            rng = np.random.default_rng([seed, ci, 0xC4EC])
            for _t in range(trials):
                spec = pool[int(rng.integers(len(pool)))]
                record, prim = _attempt(adapter, world, spec, rng, hand, motion)
                res.trials += 1
                res.records.append(record)
                if prim is None:
                    res.failures["no label"] = res.failures.get("no label", 0) + 1
                    if bar:
                        bar.update(1)
                    continue
                try:
                    retreat(adapter, motion)
                except AdapterError:
                    adapter.disconnect()
                    adapter = SimAdapter(world, arm=arm, gripper_params=gripper_params)
                    adapter.connect()
                ok = record.ok
                s_, n_ = res.by_primitive.get(prim, (0, 0))
                res.by_primitive[prim] = (s_ + ok, n_ + 1)
                res.successes += ok
                if not ok:
                    res.failures[record.reason] = res.failures.get(record.reason, 0) + 1
                if bar:
                    bar.update(1)
                    bar.set_postfix_str(f"{cls} {res.successes}/{res.trials}")
    finally:
        if bar:
            bar.close()
        world.close()
    return results


def format_table(results: dict[str, ClassResult], trials: int, arm: str, split: str, wall_s: float) -> str:
    lines = [f"Soft-gripper success on ground-truth labels ({arm} hand, split {split}, {trials} trials per "
             f"class; lifted >= 10 cm, held 2 s, placed in the basket; {wall_s:.0f} s wall)", "",
             "| class | success | rate | primitive 1 | primitive 2 | main failure |",
             "|---|---|---|---|---|---|"]
    for cls, r in results.items():
        p1 = r.by_primitive.get(1, (0, 0))
        p2 = r.by_primitive.get(2, (0, 0))
        main = max(r.failures.items(), key=lambda kv: kv[1])[0] if r.failures else "-"
        rate = "n/a" if math.isnan(r.rate) else f"{100 * r.rate:.0f}%"
        lines.append(f"| {cls} | {r.successes}/{r.trials} | {rate} | {p1[0]}/{p1[1]} | {p2[0]}/{p2[1]} | {main} |")
    all_s = sum(r.successes for r in results.values())
    all_n = sum(r.trials for r in results.values())
    lines.append(f"| all | {all_s}/{all_n} | {100 * all_s / max(1, all_n):.0f}% | | | |")
    return "\n".join(lines)


def format_by_family(results: dict[str, ClassResult]) -> str:
    """Per object family (over all classes; an object counts once per class it is drawn for):
    successes / trials, lying (tumbled) trials, and the failed trials' details."""
    fam: dict[str, list[TrialRecord]] = {}
    for r in results.values():
        for t in r.records:
            fam.setdefault(t.family, []).append(t)
    lines = ["| family | success | lying ok | failures (h mm, width mm, primitive, close mm, lift mm: reason) |",
             "|---|---|---|---|"]
    for name in sorted(fam):
        ts = fam[name]
        ok = sum(t.ok for t in ts)
        ly = [t for t in ts if t.lying]
        fails = "; ".join(f"{t.height_m * 1e3:.0f},{t.width_m * 1e3:.0f},p{t.primitive},{t.close_height_m * 1e3:.0f},"
                          f"{t.max_lift_m * 1e3:.0f}{' lying' if t.lying else ''}: {t.reason}"
                          for t in ts if not t.ok)
        lines.append(f"| {name} | {ok}/{len(ts)} | {sum(t.ok for t in ly)}/{len(ly)} | {fails or '-'} |")
    return "\n".join(lines)


def main_hand_check(args) -> int:
    t0 = time.time()
    classes = tuple(args.classes.split(",")) if args.classes else CLASSES
    res = run_hand_check(args.trials, classes, args.split, args.arm, args.seed)
    table = format_table(res, args.trials, args.arm, args.split, time.time() - t0)
    print(table)
    print()
    print(format_by_family(res))
    if args.out:
        with open(args.out, "w") as f:
            f.write(table + "\n")
    return 0


def register(sub) -> None:
    """`fsg executor hand-check`, among the executor's sub-commands (fsg_executor.cli keeps them
    in `subcommands` on its parser); nothing where the executor's commands are not there."""
    ex = sub.choices.get("executor")
    if ex is None:
        return
    hc = ex.subcommands.add_parser("hand-check", help="success rates of the sim soft hand on ground-truth labels")
    hc.add_argument("--trials", type=int, default=10, help="trials per object class")
    hc.add_argument("--classes", default="", help="comma-separated classes (default all five)")
    hc.add_argument("--split", choices=["train", "test", "holdout"], default="test")
    hc.add_argument("--arm", choices=["floating", "ur5"], default="ur5")
    hc.add_argument("--seed", type=int, default=0)
    hc.add_argument("--out", default=None, help="write the markdown table to this file")
    hc.set_defaults(func=main_hand_check)
