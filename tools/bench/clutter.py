"""`fsg bench grasp --clutter N`: clearing a cluttered table (GG-CNN's clutter protocol).

Each round drops N unseen test objects (seeded: which objects and where) at once; then, until
the table is clear (no object left in the drop area), K attempts in a row failed, or 2N + K
attempts were made: capture, POST /grasp (the method's model, top grasp), plan on Zenoh, execute
on the UR5. An attempt succeeds when the executor reports success and the object it judged lies
in the basket. Figures per method: clearance rate (objects in the basket / objects dropped, over
all rounds), grasp success rate (successes / attempts), both by round too. Same seed, same rounds
for every method. `sensor` / world "random" as in fsg_tools.bench.grasp_bench: the draw of a round
(seeded by the round) holds for all its attempts, as a cell's camera does not move between picks.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from fsg.bench.report import markdown_table, write_json

from ..sim_cell import capture_known
from .grasp_bench import Method, MethodCells, bench_setup, plan_from_grasp, setup_title, world_draw


def make_rounds(n_specs: int, objects: int, rounds: int, seed: int) -> list[tuple[list[int], tuple[int, ...]]]:
    """Per round: the test-object indices dropped (distinct) and the seed of their drop."""
    if objects < 1 or objects > n_specs:
        raise ValueError(f"clutter needs 1..{n_specs} objects per round, got {objects}")
    out = []
    for r in range(rounds):
        rng = np.random.default_rng([int(seed), 99, r])
        out.append((sorted(int(i) for i in rng.choice(n_specs, objects, replace=False)), (int(seed), 99, r, 1)))
    return out


def clear_table(cell, specs, drop_seed, method: Method, max_failures: int = 3, timeout_s: float = 120.0,
                draw=None, avoid_failed: bool = True) -> dict:
    """One round on a `SimCell`: drop `specs`, pick until clear / K failures in a row / 2N + K attempts;
    draw: the round's random world (fsg_tools.bench.grasp_bench.world_draw), else the layout's camera;
    avoid_failed: each request avoids the grasps that failed since the last success
    (fsg.grasp_client.FailedGrasps), as a cell controller would."""
    from fsg.grasp_client import FailedGrasps

    world = cell.world
    with cell.scene():
        world.remove_all()
        bodies = world.spawn(list(specs), np.random.default_rng(list(drop_seed)))
    n = len(bodies)
    memory = FailedGrasps(avoid_failed)
    attempts, picked, fails_in_row, log = 0, 0, 0, []
    stop, seen_sensor = "", None
    while True:
        with cell.scene():
            left = world.objects_on_table()
        if not left:
            stop = "table clear"
            break
        if fails_in_row >= max_failures:
            stop = f"{max_failures} failures in a row"
            break
        if attempts >= 2 * n + max_failures:
            stop = "attempt limit"
            break
        with cell.scene():
            frame, camera, plane = capture_known(world, np.random.default_rng([*drop_seed, attempts]), draw,
                                                 method.sensor)
        attempts += 1
        seen_sensor = frame.sensor
        answer = cell.grasp_client.grasp(frame.rgb, frame.depth, camera, plane, model=method.model, top_k=1,
                                         avoid=memory.param())
        ok, reason, obj = False, "no grasp", None
        if answer["grasps"]:
            plan = plan_from_grasp(answer["grasps"][0], method, cell.cell, answer.get("request_id"))
            reason = "no world pose"
            if plan is not None:
                final = cell.execute(plan, timeout_s)
                obj = (final.get("detail") or {}).get("object")
                with cell.scene():
                    ok = (final["state"] == "succeeded" and obj is not None and world.is_in_basket(obj["body_id"]))
                reason = "" if ok else (final.get("reason") or final["state"])
        log.append({"attempt": attempts, "success": ok, "reason": reason,
                    "object": obj["shape_id"] if obj else None, "avoided": len(memory)})
        if ok:
            memory.succeeded()
        elif answer["grasps"]:
            memory.failed(answer["grasps"][0])
        picked += ok
        fails_in_row = 0 if ok else fails_in_row + 1
    with cell.scene():
        in_basket = sum(world.is_in_basket(b) for b in bodies)
    return {"objects": n, "attempts": attempts, "picked": picked, "in_basket": int(in_basket), "stop": stop,
            "sensor": seen_sensor, "draw": None if draw is None else draw.to_dict(),
            "log": log}


def run(methods: list[str], objects: int = 5, rounds: int = 10, seed: int = 0, max_failures: int = 3,
        out_dir: str = "bench-results", json_path: str | None = None, models_dir: str = "models",
        cell_factory=None, height_sigma: bool = True, sensor: str | None = None, world: str = "fixed",
        sigma_k: float | None = None, avoid_failed: bool = True) -> dict:
    """Clutter clearing for `methods` on the same seeded rounds; writes Markdown + JSON
    (height_sigma=False: no method passes the height's sigma to the executor; sigma_k: the executor
    hand's, None: as configured; sensor / world: the harder worlds, fsg_tools.bench.grasp_bench.bench_setup;
    avoid_failed=False: no memory of failed grasps, the ablation)."""
    from fsg.sim.objects import object_library
    from tqdm import tqdm

    world, sensor_used = bench_setup(world, sensor)
    specs = object_library("test")
    plan = make_rounds(len(specs), objects, rounds, seed)
    draws = [world_draw(drop_seed, sensor_used) if world == "random" else None for _, drop_seed in plan]
    results: dict[str, dict] = {}
    method_sensors: dict[str, str] = {}
    with MethodCells(cell_factory, seed, models_dir, height_sigma, sensor_used, sigma_k) as cells:
        for key in methods:
            m, cell = cells.get(key)
            method_sensors[m.label] = m.sensor
            recs = []
            bar = tqdm(list(zip(plan, draws)), desc=f"bench clutter {key}", unit="round")
            for (idx, drop_seed), draw in bar:
                recs.append(clear_table(cell, [specs[i] for i in idx], drop_seed, m, max_failures, draw=draw,
                                        avoid_failed=avoid_failed))
                recs[-1]["shape_ids"] = [specs[i].shape_id for i in idx]
                done = sum(r["in_basket"] for r in recs)
                bar.set_postfix(cleared=f"{done}/{objects * len(recs)}")
            results[m.label] = summarise_rounds(recs)
        hand = cells.hand()
    setup = setup_title(world, sensor_used)
    md = f"## Clutter clearing ({objects} objects per round, {rounds} rounds, {setup})\n\n" \
        + table_clutter(results) + "\n"
    print(md, flush=True)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "clutter_bench.md").write_text(md)
    plot(results, out / "clutter_bench.png", objects, setup)
    first = next(iter(results.values()))
    data = {"seed": seed, "objects_per_round": objects, "rounds": rounds, "max_failures": max_failures,
            "avoid_failed": avoid_failed,
            "world": world, "sensor": sensor_used, "method_sensors": method_sensors,
            "clearance_rate": first["clearance_rate"], "success_rate": first["success_rate"], "hand": hand,
            "methods": results}
    write_json(json_path or out / "clutter_bench.json", data)
    return data


def summarise_rounds(recs: list[dict]) -> dict:
    dropped = sum(r["objects"] for r in recs)
    cleared = sum(r["in_basket"] for r in recs)
    attempts = sum(r["attempts"] for r in recs)
    picked = sum(r["picked"] for r in recs)
    return {"rounds": len(recs), "objects": dropped, "cleared": cleared, "attempts": attempts, "successes": picked,
            "clearance_rate": cleared / dropped if dropped else 0.0,
            "success_rate": picked / attempts if attempts else 0.0, "by_round": recs}


def table_clutter(results: dict[str, dict]) -> str:
    rows = [[m, s["rounds"], s["objects"], s["cleared"], f"{100 * s['clearance_rate']:.0f}", s["attempts"],
             f"{100 * s['success_rate']:.0f}"] for m, s in results.items()]
    return markdown_table(["Method", "Rounds", "Objects", "In basket", "Clearance (%)", "Attempts",
                           "Grasp success (%)"], rows)


def plot(results: dict[str, dict], path: Path, objects: int, setup: str = "fixed world, fuzzy sensor") -> None:
    """Clearance and grasp success per method (bars), with each round's clearance as dots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6))
    names = list(results)
    x = np.arange(len(names))
    ax.bar(x - 0.2, [100 * results[m]["clearance_rate"] for m in names], 0.4, label="clearance")
    ax.bar(x + 0.2, [100 * results[m]["success_rate"] for m in names], 0.4, label="grasp success")
    for i, m in enumerate(names):
        per = [100 * r["in_basket"] / r["objects"] for r in results[m]["by_round"]]
        ax.plot(np.full(len(per), i - 0.2), per, "k.", alpha=0.4)
    ax.set_xticks(x, names, fontsize=8)
    ax.set_ylabel("%")
    ax.set_ylim(0, 118)
    ax.set_title(f"Clearing {objects} objects per round (simulation, {setup})")
    ax.legend(fontsize=8, loc="upper center", ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
