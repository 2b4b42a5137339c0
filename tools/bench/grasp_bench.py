"""`fsg bench grasp`: the paper's closed-loop protocol (Table I) in the simulated world.

For each trial one unseen test object is dropped at a seeded random pose; the camera frame goes
through the running inference service (POST /grasp over HTTP, the chosen model); the top grasp
becomes a GraspPlan on Zenoh; the executor runs it on the PyBullet UR5 with the soft gripper and
the world judges success (lifted >= 10 cm, held 2 s, released into the basket). FSG executes its
primitives; the GG-CNN2 baselines read z from the measured depth (`use_primitives=False`), as in
the paper. Same seed, same trial scenes for every method. The plan carries the answer's
height.sigma_m (the uncertainty-aware primitive choice) unless the method ignores it
(`fsg-sigma-off`, or `--height-sigma off` for every method).

Harder worlds, same protocol and seeded trials for every method: `sensor` ("fuzzy", "stereo")
makes the world's camera render with that sensor model for every method except one whose own
sensor is "ideal" (fsg-ideal-sensor); world "random" draws per trial a camera, light, table and
sensor (`fsg.sim.randomise.draw_world`, sensor "mix" unless given) from the trial's seed, renders
it, and sends the service the drawn intrinsics with the recorded (slightly wrong) extrinsic and
table plane, as a calibrated cell would; each record carries its draw.

`record_dir` (`--record DIR`): each trial is also written as a recording (frame, answer, plan,
status events; fsg_tools.bench.trial_recording), so a failed trial can be replayed.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from fsg.bench.report import markdown_table, write_json
from fsg.schemas import FrameInfo, GraspPlan, PlanGrasp, PlanHeights, new_job_id

from ..sim_cell import capture_known
from .trials import CATEGORY_ORDER, Trial, make_trials, summarise

WORLDS = ("fixed", "random")
BENCH_SENSORS = ("fuzzy", "stereo", "mix")  # mix: the random world's draw picks fuzzy or stereo


@dataclass(frozen=True)
class Method:
    """A benchmarked method: model, whether it uses the primitives, the z2 rule, the sensor, whether
    the plan passes the height's sigma on (the uncertainty-aware primitive choice)."""

    label: str
    model: str
    use_primitives: bool = True
    z_rule: str = "paper"
    sensor: str = "fuzzy"
    height_sigma: bool = True


METHODS = {
    "fsg": Method("FSG", "fsg", True, "paper"),
    "ggcnn2-rgbd": Method("RGBD-based GG-CNN2", "ggcnn2-rgbd", False, "measured"),
    "ggcnn2-depth": Method("Depth-based GG-CNN2", "ggcnn2-depth", False, "measured"),
}
ABLATIONS = {
    "fsg-no-primitives": Method("FSG without primitives (z from depth)", "fsg", False, "measured"),
    "fsg-z-predicted": Method("FSG, z2 rule: predicted height only", "fsg", True, "predicted"),
    "fsg-z-consistent": Method("FSG, z2 rule: measured if consistent with h*", "fsg", True, "consistent"),
    "fsg-z-fused": Method("FSG, z2 rule: the fused height", "fsg", True, "fused"),
    "fsg-ideal-sensor": Method("FSG on the ideal sensor", "fsg", True, "paper", "ideal"),
    "fsg-sigma-off": Method("FSG, height sigma ignored", "fsg", True, "paper", height_sigma=False),
}


def without_sigma(m: Method) -> Method:
    """`m` with the height's sigma left out of its plans (labelled so, where it uses the primitives)."""
    if not m.height_sigma or not m.use_primitives:
        return replace(m, height_sigma=False)
    return replace(m, height_sigma=False, label=f"{m.label} (sigma off)")


def on_sensor(m: Method, sensor: str | None) -> Method:
    """`m` with the world's camera on `sensor` (BENCH_SENSORS), unless `m` keeps its own "ideal"
    sensor; None: `m` unchanged."""
    if sensor is None or m.sensor == "ideal":
        return m
    if sensor not in BENCH_SENSORS:
        raise ValueError(f"sensor must be one of {BENCH_SENSORS}, got {sensor!r}")
    return replace(m, sensor=sensor)


def bench_setup(world: str = "fixed", sensor: str | None = None) -> tuple[str, str]:
    """(world, sensor) of a run as reported: the sensor defaults to "fuzzy" in the fixed world and to
    "mix" (the draw's) in the random one; "mix" needs the random world."""
    if world not in WORLDS:
        raise ValueError(f"world must be one of {WORLDS}, got {world!r}")
    sensor = sensor or ("mix" if world == "random" else "fuzzy")
    if sensor not in BENCH_SENSORS:
        raise ValueError(f"sensor must be one of {BENCH_SENSORS}, got {sensor!r}")
    if sensor == "mix" and world != "random":
        raise ValueError("sensor 'mix' (drawn per trial) needs world 'random'")
    return world, sensor


def setup_title(world: str, sensor: str) -> str:
    """The run's world and sensor as the tables' and plots' titles show them."""
    return f"{world} world, {sensor} sensor"


def world_draw(seed: tuple[int, ...], sensor: str):
    """The random world of one trial / round, from its seed alone (the same for every method)."""
    from fsg.sim.randomise import draw_world

    return draw_world(np.random.default_rng([*seed, 13]), sensor)


class MethodCells:
    """The cells of one benchmark run: a method (key of METHODS / ABLATIONS) gets the cell of its
    sensor model, made on first use by `factory(sensor)` and shared with the other methods on that
    sensor; all are closed on exit. `factory` defaults to a `SimCell` (fsg_tools.sim_cell; "mix" builds a
    fuzzy one, the draw sets the sensor per trial). height_sigma=False: every method ignores the
    height's sigma (`without_sigma`); sensor: every method's world sensor (`on_sensor`); sigma_k: the
    default factory's executor hand `sigma_k` (None: the executor's configured one)."""

    def __init__(self, factory=None, seed: int = 0, models_dir: str = "models", height_sigma: bool = True,
                 sensor: str | None = None, sigma_k: float | None = None):
        if factory is None:
            from fsg.sim.scene import SENSORS

            from ..sim_cell import SimCell

            def factory(sensor):
                return SimCell(sensor=sensor if sensor in SENSORS else "fuzzy", seed=seed, models_dir=models_dir,
                               sigma_k=sigma_k)
        self.factory = factory
        self.height_sigma = height_sigma
        self.sensor = sensor
        self.cells: dict[str, object] = {}

    def get(self, key: str) -> tuple[Method, object]:
        catalogue = {**METHODS, **ABLATIONS}
        if key not in catalogue:
            raise ValueError(f"unknown method {key!r}; choose from {sorted(catalogue)}")
        m = catalogue[key] if self.height_sigma else without_sigma(catalogue[key])
        m = on_sensor(m, self.sensor)
        if m.sensor not in self.cells:
            self.cells[m.sensor] = self.factory(m.sensor)
        return m, self.cells[m.sensor]

    def hand(self) -> dict | None:
        """The primitive constants of the executor hand the trials ran with (m; sigma_k dimensionless),
        for the results' JSON; None where no cell has an executor."""
        import dataclasses

        for c in self.cells.values():
            worker = getattr(getattr(c, "executor", None), "worker", None)
            if worker is not None:  # the constants its primitive choice uses
                return dataclasses.asdict(worker.hand)
        return None

    def __enter__(self) -> MethodCells:
        return self

    def __exit__(self, *exc) -> None:
        for c in self.cells.values():
            c.close()


def plan_from_grasp(top: dict, method: Method, cell: str, request_id: str | None) -> GraspPlan | None:
    """The executor plan of the service's top grasp (None when it has no world pose)."""
    w = top.get("world")
    if w is None:
        return None
    h = top["height"]
    pred = h["predicted_m"] if h["predicted_m"] is not None else (h["measured_m"] or 0.0)
    sigma = h.get("sigma_m") if method.height_sigma else None
    return GraspPlan(
        job_id=new_job_id(), cell=cell,
        grasp=PlanGrasp(x=w["x"], y=w["y"], z=w["z"], yaw_rad=w["yaw_rad"], width_m=w["width_m"],
                        quality=top["quality"]),
        heights=PlanHeights(predicted_m=pred, measured_m=h["measured_m"], sigma_m=sigma),
        frame=FrameInfo(table_z_m=0.0, camera_id="sim"),
        use_primitives=method.use_primitives, z_rule=method.z_rule, source=method.model, request_id=request_id)


def grasp_on_object(frame, top: dict, body_id: int) -> bool:
    """Perception check: the top grasp centre lies on (within 3 px of) the object's mask."""
    x, y = int(round(top["pixel"]["x"])), int(round(top["pixel"]["y"]))
    m = frame.seg[max(0, y - 3):y + 4, max(0, x - 3):x + 4]
    return bool((m == body_id).any())


def run_trial(cell, trial: Trial, spec, method: Method, timeout_s: float = 120.0, draw=None, recording=None) -> dict:
    """One trial on a `SimCell` (fsg_tools.sim_cell): drop, capture, POST /grasp, plan, execute.
    draw: the trial's random world (`world_draw`), else the layout's camera; recording: a
    fsg_tools.bench.trial_recording.TrialRecording that gets the frame, the answer and the job."""
    world = cell.world
    with cell.scene():
        world.remove_all()
        (body,) = world.spawn([spec], trial.rng())
        frame, camera, plane = capture_known(world, np.random.default_rng([*trial.seed, 7]), draw, method.sensor)
    rec = {"trial": trial.index, "object": spec.shape_id, "family": spec.family,
           "categories": sorted(spec.categories), "method": method.label, "sensor": frame.sensor,
           "world": "fixed" if draw is None else "random"}
    if draw is not None:
        rec["draw"] = draw.to_dict()
    frame_seq = recording.frame(frame, camera, plane) if recording is not None else None
    t0 = time.perf_counter()
    answer = cell.grasp_client.grasp(frame.rgb, frame.depth, camera, plane, model=method.model, top_k=1)
    if recording is not None:
        recording.answer(answer, frame_seq)
    rec["inference_ms"] = answer["timings_ms"]["inference"]
    rec["model_sha256"] = answer["model"]["sha256"]
    rec["service_ms"] = (time.perf_counter() - t0) * 1000
    if not answer["grasps"]:
        return {**rec, "success": False, "reason": "no grasp"}
    top = answer["grasps"][0]
    rec.update(pixel=top["pixel"], quality=top["quality"], height=top["height"],
               on_object=grasp_on_object(frame, top, body))
    plan = plan_from_grasp(top, method, cell.cell, answer.get("request_id"))
    if plan is None:
        return {**rec, "success": False, "reason": "no world pose"}
    final = cell.execute(plan, timeout_s)
    if recording is not None:
        recording.job_done(plan.job_id)
    rec["primitive"] = final.get("primitive")
    with cell.scene():
        success = final["state"] == "succeeded" and world.is_in_basket(body)
    reason = "" if success else (final.get("reason") or final["state"])
    if not success and not rec["on_object"]:
        reason = f"perception: grasp off the object ({reason})"
    rec.update(success=success, reason=reason, final_state=final["state"])
    if not success:
        rec["_frame_rgb"] = frame.rgb
    return rec


def table_one(results: dict[str, dict]) -> str:
    rows = [[m, s["trials"], s["failures"], f"{100 * s['success_rate']:.0f}",
             f"{s['inference_ms_mean'] / 1000:.3f}" if s["inference_ms_mean"] is not None else "n/a"]
            for m, s in results.items()]
    return markdown_table(["Method", "Attempts", "Failures", "Success Rates (%)", "Time (s)"], rows)


def table_categories(results: dict[str, dict]) -> str:
    rows = []
    for m, s in results.items():
        row = [m]
        for c in CATEGORY_ORDER:
            b = s["by_category"].get(c)
            row.append(f"{100 * b['success_rate']:.0f} ({b['successes']}/{b['attempts']})" if b else "-")
        rows.append(row)
    return markdown_table(["Method", *CATEGORY_ORDER], rows)


def plot(results: dict[str, dict], path: Path, setup: str = "fixed world, fuzzy sensor") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cats = ["overall", *CATEGORY_ORDER]
    fig, ax = plt.subplots(figsize=(9, 4))
    width = 0.8 / max(1, len(results))
    for i, (m, s) in enumerate(results.items()):
        vals = [s["success_rate"]] + [s["by_category"].get(c, {}).get("success_rate", 0) for c in CATEGORY_ORDER]
        ax.bar(np.arange(len(cats)) + i * width, [100 * v for v in vals], width, label=m)
    ax.set_xticks(np.arange(len(cats)) + width * (len(results) - 1) / 2, cats)
    ax.set_ylabel("success %")
    ax.set_ylim(0, 118)  # headroom for the legend above the 100% bars
    ax.legend(fontsize=8, loc="upper center", ncol=3)
    ax.set_title(f"Closed-loop grasp success in simulation ({setup})")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def contact_sheet(failures: list[dict], path: Path, per_row: int = 4, max_items: int = 12) -> bool:
    """RGB crops of failed trials with the chosen grasp drawn (no video)."""
    import cv2
    from fsg.geometry import GraspRectangle

    tiles = []
    for r in failures[:max_items]:
        img = cv2.cvtColor(r["_frame_rgb"], cv2.COLOR_RGB2BGR).copy()
        if "pixel" in r:
            p = r["pixel"]
            rect = GraspRectangle.from_grasp(p["x"], p["y"], p["angle_rad"], max(p["width_px"], 2), 12)
            cv2.polylines(img, [np.round(rect.points).astype(np.int32)], True, (0, 0, 255), 2)
            cx, cy = int(p["x"]), int(p["y"])
            x0, y0 = int(np.clip(cx - 110, 0, img.shape[1] - 220)), int(np.clip(cy - 110, 0, img.shape[0] - 220))
        else:
            x0, y0 = 210, 130
        tile = img[y0:y0 + 220, x0:x0 + 220].copy()
        label = f"{r['method'][:14]} {r['object'][:16]}"
        cv2.putText(tile, label, (3, 12), cv2.FONT_HERSHEY_SIMPLEX, 0.35, (255, 255, 255), 1)
        cv2.putText(tile, r["reason"][:34], (3, 214), cv2.FONT_HERSHEY_SIMPLEX, 0.33, (0, 255, 255), 1)
        tiles.append(tile)
    if not tiles:
        return False
    while len(tiles) % per_row:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.hstack(tiles[i:i + per_row]) for i in range(0, len(tiles), per_row)]
    cv2.imwrite(str(path), np.vstack(rows))
    return True


def run(methods: list[str], trials_per_object: int = 5, seed: int = 0, objects: list[str] | None = None,
        out_dir: str = "bench-results", json_path: str | None = None, models_dir: str = "models",
        max_trials: int | None = None, cell_factory=None, specs=None, height_sigma: bool = True,
        sensor: str | None = None, world: str = "fixed", record_dir: str | None = None,
        sigma_k: float | None = None) -> dict:
    """Run the grasp benchmark for `methods` (keys of METHODS / ABLATIONS) on the same trials;
    height_sigma=False: no method passes the height's sigma to the executor; sigma_k: the executor
    hand's sigma_k (None: as configured); sensor / world: the harder worlds of the module docstring
    (`bench_setup`); record_dir: a recording per trial."""
    from fsg.sim.objects import object_library
    from tqdm import tqdm

    world, sensor_used = bench_setup(world, sensor)
    specs = object_library("test") if specs is None else list(specs)  # e.g. fsg.sim.user_objects
    trials = make_trials(specs, trials_per_object, seed, objects)
    if max_trials:
        trials = trials[:max_trials]
    draws = {t.index: world_draw(t.seed, sensor_used) for t in trials} if world == "random" else {}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    results, failures, records_all, method_sensors = {}, [], {}, {}
    recorder = None
    if record_dir:
        from .trial_recording import TrialRecorder

        recorder = TrialRecorder(record_dir)
    with MethodCells(cell_factory, seed, models_dir, height_sigma, sensor_used, sigma_k) as cells:
        for key in methods:
            m, cell = cells.get(key)
            method_sensors[m.label] = m.sensor
            recs = []
            bar = tqdm(trials, desc=f"bench grasp {key}", unit="trial")
            for t in bar:
                with recorder.trial(cell, key, t) if recorder else contextlib.nullcontext() as rec_t:
                    r = run_trial(cell, t, specs[t.object_index], m, draw=draws.get(t.index), recording=rec_t)
                    if rec_t is not None:
                        rec_t.outcome(r, key, t.seed)
                if recorder:
                    recorder.add(r, key, rec_t.path)
                recs.append(r)
                ok = sum(x["success"] for x in recs)
                bar.set_postfix(success=f"{ok}/{len(recs)}")
            failures += [r for r in recs if not r["success"]]
            results[m.label] = summarise(recs)
            records_all[m.label] = [{k: v for k, v in r.items() if not k.startswith("_")} for r in recs]
        hand = cells.hand()
    setup = setup_title(world, sensor_used)
    models = models_used(records_all)
    md = table_one_markdown(results, world, sensor_used, method_sensors, models)
    print(md, flush=True)
    (out / "grasp_bench.md").write_text(md)
    plot(results, out / "grasp_bench.png", setup)
    contact_sheet(failures, out / "grasp_failures.png")
    first = next(iter(results.values()))
    data = {"seed": seed, "trials_per_object": trials_per_object, "objects": len({t.shape_id for t in trials}),
            "world": world, "sensor": sensor_used, "method_sensors": method_sensors, "models": models,
            "success_rate": first["success_rate"], "trials": first["trials"], "by_category": first["by_category"],
            "hand": hand, "methods": results, "records": records_all}
    write_json(json_path or out / "grasp_bench.json", data)
    if recorder:
        failed = sum(1 for e in recorder.index if not e["success"])
        print(f"recorded {len(recorder.index)} trials ({failed} failed) to {recorder.root} (index.json)", flush=True)
    return data


def models_used(records: dict[str, list[dict]]) -> dict[str, list[str]]:
    """Method label -> the sha256 of the ONNX model(s) the service answered with."""
    return {m: sorted({r["model_sha256"] for r in rs if r.get("model_sha256")}) for m, rs in records.items()}


def table_one_markdown(results: dict[str, dict], world: str, sensor: str, method_sensors: dict[str, str] | None = None,
                       models: dict[str, list[str]] | None = None) -> str:
    """Table I, success by category and failure reasons, titled with the run's world and sensor; a
    method whose sensor differs from the run's (e.g. ideal) and the models' sha256 are listed."""
    setup = setup_title(world, sensor)
    md = f"## Table I (simulation, {setup})\n\n" + table_one(results) + "\n"
    own = {m: s for m, s in (method_sensors or {}).items() if s != sensor}
    if own:
        md += "\nOwn sensor: " + "; ".join(f"{m}: {s}" for m, s in own.items()) + "\n"
    if models:
        md += "\nModels (sha256): " + "; ".join(f"{m}: {', '.join(h[:12] for h in hs) or '-'}"
                                                 for m, hs in models.items()) + "\n"
    return md + f"\n## Success by category (%, {setup})\n\n" + table_categories(results) \
        + "\n\n## Failure reasons\n\n" + table_reasons(results) + "\n"


def merge(json_paths: list[str], out_dir: str) -> dict:
    """Combine grasp-bench JSON files (e.g. methods run in parallel processes on the same seed)
    into one Table I, category table and plot; refuses runs of different seeds or trial counts."""
    import json

    runs = [json.loads(Path(p).read_text()) for p in json_paths]
    keys = {(r["seed"], r["trials_per_object"], r["objects"], r.get("world", "fixed"), r.get("sensor", "fuzzy"))
            for r in runs}  # runs before the harder worlds: fixed world, fuzzy sensor
    if len(keys) != 1:
        raise ValueError(f"runs differ in (seed, trials per object, objects, world, sensor): {sorted(keys)}")
    ((*_, world, sensor),) = keys
    results = {m: (summarise(r["records"][m]) if m in r.get("records", {}) else s)
               for r in runs for m, s in r["methods"].items()}
    method_sensors = {m: s for r in runs for m, s in r.get("method_sensors", {}).items()}
    models = {m: h for r in runs for m, h in r.get("models", {}).items()}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = table_one_markdown(results, world, sensor, method_sensors, models)
    (out / "grasp_bench.md").write_text(md)
    plot(results, out / "grasp_bench.png", setup_title(world, sensor))
    print(md, flush=True)
    return results


def table_reasons(results: dict[str, dict], top: int = 4) -> str:
    rows = []
    for m, s in results.items():
        for reason, n in list(s["failure_reasons"].items())[:top]:
            rows.append([m, n, reason[:90]])
    return markdown_table(["Method", "Failures", "Reason"], rows)
