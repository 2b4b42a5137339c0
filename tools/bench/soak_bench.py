"""`fsg bench soak`: the cell under load for a while, and under faults.

1. **HTTP soak.** `fsg serve --no-execute` (a real process, the given model) and `clients`
   concurrent callers (one keep-alive httpx connection each) posting the serve benchmark's frame
   (a synthetic 640 x 480 box scene, PNG RGB + 16-bit PNG depth) to POST /grasp for `duration_s`
   seconds. Counted: every answer that is not 200 and every transport error; latency p50 / p95 /
   p99 / max, also for the first and last third of the run; the service's resident memory (RSS,
   /proc) sampled every second from the end of the warm-up to the end: start, end, peak, growth,
   and a least-squares slope (MiB/min).
2. **Fault soak.** A Zenoh router, the executor (`fsg executor run`, PyBullet sim) and a cell
   software client, real processes on loopback (fsg_tools.cell_processes); `plans` plans put one
   after the other (at most two unfinished), with faults: duplicates (a plan put twice at once,
   again after it finished, and again after an executor restart), the executor SIGKILLed while a
   job moves (and started again on the same journal), the router SIGKILLed while a job moves (and
   started again on the same endpoint). Each job's events are collected live and, where the
   router was gone when they were sent, caught up from the executor's status queryable. Each job
   must end exactly once: one final event (one distinct final seq), at most one execution (one
   'accepted', one 'moving'), no seq with two states, no event after the final, and the
   executor's journal holds it finished.

Targets (`TARGETS`): 0 HTTP errors, p99 <= 5 x p50; every job one final event, none run twice.
Times in milliseconds, memory in MiB.
"""

from __future__ import annotations

import random
import sqlite3
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

TARGETS = {"http_errors": 0, "p99_over_p50": 5.0}
FULL = {"duration_s": 60.0, "clients": 8, "plans": 100, "executor_kills": 3, "router_restarts": 3}
REDUCED = {"duration_s": 15.0, "clients": 8, "plans": 12, "executor_kills": 1, "router_restarts": 1}


def rss_mib(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError(f"no VmRSS for pid {pid}")


def _pct(v: list[float]) -> dict:
    a = np.asarray(v, float)
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "p50": float(np.percentile(a, 50)), "p95": float(np.percentile(a, 95)),
            "p99": float(np.percentile(a, 99)), "max": float(a.max()), "mean": float(a.mean())}


# ---------------------------------------------------------------------------------- HTTP soak


def http_soak(models_dir: Path, model: str = "fsg", clients: int = 8, duration_s: float = 60.0, seed: int = 0,
              log_dir: Path | None = None, warmup_per_client: int = 3) -> dict:
    import logging

    import httpx
    from fsg_tools.cell_processes import ServiceProcess

    from .serve_bench import encode_request, ensure_model, multipart_body, synthetic_frame

    logging.getLogger("httpx").setLevel(logging.WARNING)  # no log line per request in the measured loop
    mdir, random_weights = ensure_model(Path(models_dir), model, seed)
    body, ctype = multipart_body(encode_request(*synthetic_frame(seed)))
    headers = {"content-type": ctype}
    params = {"model": model, "top_k": 5}
    svc = ServiceProcess(mdir, None, model=model, log=log_dir / "soak_service.log" if log_dir else None,
                         extra_env={"FSG_QUEUE_SIZE": str(max(16, 2 * clients))})
    svc.start()
    lat: list[tuple[float, float]] = []  # (seconds since start, ms)
    errors: dict[str, int] = {}
    rss: list[tuple[float, float]] = []
    lock = threading.Lock()
    start_gate = threading.Barrier(clients + 1)
    t0 = [0.0]
    stop = threading.Event()

    def caller() -> None:
        with httpx.Client(base_url=svc.url, timeout=60) as c:
            for _ in range(warmup_per_client):  # connection up, the model's threads warm: not counted
                c.post("/grasp", content=body, headers=headers, params=params)
            start_gate.wait()
            while not stop.is_set():
                t = time.perf_counter()
                try:
                    r = c.post("/grasp", content=body, headers=headers, params=params)
                    kind = None if r.status_code == 200 else str(r.status_code)
                except httpx.HTTPError as exc:
                    kind = type(exc).__name__
                dt = (time.perf_counter() - t) * 1e3
                with lock:
                    if kind is None:
                        lat.append((t - t0[0], dt))
                    else:
                        errors[kind] = errors.get(kind, 0) + 1

    def sampler() -> None:
        while not stop.is_set():
            rss.append((time.perf_counter() - t0[0], rss_mib(svc.proc.pid)))
            stop.wait(1.0)

    try:
        svc.wait_ready(180)
        threads = [threading.Thread(target=caller, daemon=True) for _ in range(clients)]
        for th in threads:
            th.start()
        start_gate.wait(timeout=300)
        t0[0] = time.perf_counter()
        sam = threading.Thread(target=sampler, daemon=True)
        sam.start()
        time.sleep(duration_s)
        stop.set()
        for th in threads:
            th.join(120)
        sam.join(10)
        rss.append((time.perf_counter() - t0[0], rss_mib(svc.proc.pid)))
        wall = time.perf_counter() - t0[0]
    finally:
        svc.stop()
    ms = [v for _, v in lat]
    third = duration_s / 3
    times = np.array([t for t, _ in rss])
    mem = np.array([m for _, m in rss])
    slope = float(np.polyfit(times / 60.0, mem, 1)[0]) if len(rss) >= 3 else None
    stats = _pct(ms)
    return {
        "model": model, "random_weights": random_weights, "clients": clients, "duration_s": duration_s,
        "wall_s": wall, "requests": len(ms) + sum(errors.values()), "ok": len(ms), "errors": errors,
        "error_count": sum(errors.values()), "throughput_rps": len(ms) / wall, "latency_ms": stats,
        "latency_first_third_ms": _pct([v for t, v in lat if t < third]),
        "latency_last_third_ms": _pct([v for t, v in lat if t >= 2 * third]),
        "p99_over_p50": stats["p99"] / stats["p50"] if stats["n"] else None,
        "rss_mib": {"start": float(mem[0]), "end": float(mem[-1]), "peak": float(mem.max()),
                    "growth": float(mem[-1] - mem[0]), "growth_pct": float(100 * (mem[-1] - mem[0]) / mem[0]),
                    "slope_per_min": slope, "samples": len(rss)},
    }


# ---------------------------------------------------------------------------------- fault soak


def _plan(rng: random.Random, job_id: str):
    from fsg.schemas import FrameInfo, GraspPlan, PlanGrasp, PlanHeights

    # an empty spot of the table: the whole motion runs, the hand closes on nothing (a failed job)
    # or on an object left there by an earlier job
    x, y = rng.uniform(-0.12, 0.12), rng.uniform(-0.12, 0.12)
    return GraspPlan(job_id=job_id, grasp=PlanGrasp(x=x, y=y, z=0.05, yaw_rad=rng.uniform(-3.1, 3.1), width_m=0.06),
                     heights=PlanHeights(predicted_m=0.05, measured_m=0.05), frame=FrameInfo())


def _schedule(plans: int, kills: int, restarts: int) -> dict[int, str]:
    """Plan index -> the fault injected while that job moves, spread over the run."""
    faults = ["kill_executor"] * kills + ["restart_router"] * restarts
    rng = random.Random(1)
    rng.shuffle(faults)
    n = len(faults)
    return {max(1, round((k + 1) * plans / (n + 1))): f for k, f in enumerate(faults)} if n else {}


class _Tracker:
    """The jobs put, their events (fsg_tools.cell_processes.EventLog) and catch-up queries."""

    def __init__(self, client, log):
        self.client, self.log = client, log
        self.put_at: dict[str, float] = {}
        self.caught_up = 0

    def final(self, job: str):
        return next((e for e in self.log.of(job) if e.final), None)

    def catch_up(self, job: str) -> None:
        try:
            ev = self.client.last_status(job, timeout=1.0)
        except Exception:  # noqa: BLE001 - the router may be gone just now
            return
        if ev is not None and all(e.seq != ev.seq for e in self.log.of(job)):
            self.log.add(ev)
            self.caught_up += 1

    def unfinished(self) -> list[str]:
        return [j for j in self.put_at if self.final(j) is None]

    def wait(self, cond, timeout: float, poll_every: float = 2.0) -> bool:
        """Wait for cond(); every `poll_every` s catch up the jobs with no final event yet."""
        t_end, next_poll = time.monotonic() + timeout, time.monotonic() + poll_every
        while time.monotonic() < t_end:
            if cond():
                return True
            if time.monotonic() >= next_poll:
                for j in self.unfinished():
                    self.catch_up(j)
                next_poll = time.monotonic() + poll_every
            time.sleep(0.05)
        return bool(cond())

    def state_seen(self, job: str, *states: str) -> bool:
        return any(e.state.value in states for e in self.log.of(job))


def fault_soak(plans: int = 100, executor_kills: int = 3, router_restarts: int = 3, seed: int = 0,
               log_dir: Path | None = None, dup_every: int = 5, late_dup_every: int = 10,
               show: bool = True) -> dict:
    from fsg_executor.client import ExecutorClient
    from fsg_tools.cell_processes import EventLog, ExecutorProcess, RouterProcess

    work = Path(tempfile.mkdtemp(prefix="fsg-soak-"))
    log_dir = log_dir or work
    journal = work / "journal.sqlite"
    router = RouterProcess(log=log_dir / "soak_router.log").start()
    router.wait_listening()
    ex = ExecutorProcess(router.endpoint, journal, executor_id="soak1", hold_s=0.0, log=log_dir / "soak_executor.log")
    ex.start()
    client = ExecutorClient("cell1", connect=[router.endpoint], mode="client")
    rng = random.Random(seed)
    schedule = _schedule(plans, executor_kills, router_restarts)
    faults: list[dict] = []
    dups = {"immediate": 0, "late": 0, "after_restart": 0}
    lost: list[str] = []
    t0 = time.perf_counter()
    log = None
    try:
        client.wait_for_executor("soak1", timeout=180)
        log = EventLog(client.session)
        tr = _Tracker(client, log)
        time.sleep(0.3)  # the status subscription reaches the router
        sent = {}
        for i in range(plans):
            job = f"soak-{seed}-{i:03d}"
            plan = _plan(rng, job)
            sent[job] = plan
            tr.wait(lambda: len(tr.unfinished()) <= 1, 120)  # at most two unfinished jobs
            tr.put_at[job] = time.perf_counter()
            client.publish_plan(plan)
            if dup_every and i % dup_every == dup_every - 1:
                client.publish_plan(plan)  # delivered twice at once
                dups["immediate"] += 1
            if not tr.wait(lambda j=job: tr.state_seen(j, "accepted", "failed", "succeeded", "cancelled"), 60):
                lost.append(job)  # never answered: counted below as a job that did not end
                continue
            fault = schedule.get(i)
            if fault is None:
                continue
            moving = tr.wait(lambda j=job: tr.state_seen(j, "moving", "approaching", "closing"), 60)
            f = {"plan": i, "job": job, "fault": fault, "while": "moving" if moving else "queued"}
            t_f = time.perf_counter()
            if fault == "kill_executor":
                ex.kill()
                ex.start()
                client.wait_for_executor("soak1", timeout=180)
                client.publish_plan(plan)  # the interrupted job delivered again after the restart
                dups["after_restart"] += 1
            else:
                router.kill()
                time.sleep(1.0)
                router.start()
                router.wait_listening()
                client.wait_for_executor("soak1", timeout=120)
                time.sleep(0.3)
            f["recovery_s"] = time.perf_counter() - t_f
            faults.append(f)
            if show:
                print(f"soak: plan {i}: {fault} while {f['while']}, back after {f['recovery_s']:.1f} s", flush=True)
        tr.wait(lambda: not tr.unfinished(), 180)
        for k, job in enumerate(sent):  # delivered again long after it finished
            if late_dup_every and k % late_dup_every == 0:
                client.publish_plan(sent[job])
                dups["late"] += 1
        time.sleep(3.0)  # a second run or a second final would show by now
        for job in tr.unfinished():
            tr.catch_up(job)
        audits = {job: log.audit(job) for job in sent}
        wall = time.perf_counter() - t0
    finally:
        if log is not None:
            log.close()
        client.close()
        ex.stop()
        router.stop()
    rows = _journal_rows(journal)
    for f in faults:  # how the job each fault hit ended
        f.update(final=audits[f["job"]]["final_state"], final_reason=audits[f["job"]]["final_reason"])
    bad = {}
    for job, a in audits.items():
        why = []
        if a["finals"] != 1:
            why.append(f"{a['finals']} final events")
        if a["runs"] > 1 or a["motions"] > 1:
            why.append(f"run {max(a['runs'], a['motions'])} times")
        if a["conflicts"]:
            why.append(f"seqs {a['conflicts']} with two states")
        if a["after_final"]:
            why.append(f"{a['after_final']} events after the final")
        if rows.get(job) is None or rows[job][1] is None:
            why.append("not finished in the journal")
        elif a["final_state"] and rows[job][0] != a["final_state"]:
            why.append(f"journal {rows[job][0]} != final event {a['final_state']}")
        if why:
            bad[job] = why
    finals = [a["final_state"] for a in audits.values()]
    reasons: dict[str, int] = {}
    for a in audits.values():
        if a["final_reason"]:
            r = a["final_reason"].split(" (")[0][:60]
            reasons[r] = reasons.get(r, 0) + 1
    return {
        "plans": plans, "wall_s": wall, "faults": faults, "duplicates": dups, "lost": lost,
        "final_states": {s: finals.count(s) for s in sorted(set(filter(None, finals)))}, "final_reasons": reasons,
        "jobs_ending_once": sum(1 for a in audits.values() if a["finals"] == 1),
        "jobs_run_twice": sum(1 for a in audits.values() if a["runs"] > 1 or a["motions"] > 1),
        "finals_caught_up": tr.caught_up, "violations": bad,
    }


def _journal_rows(path: Path) -> dict[str, tuple[str, float | None]]:
    """job_id -> (state, finished_at), read-only, from the executor's journal."""
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        return {j: (s, f) for j, s, f in db.execute("SELECT job_id, state, finished_at FROM jobs")}
    finally:
        db.close()


# ---------------------------------------------------------------------------------- report


def check_targets(http: dict | None, faults: dict | None) -> dict:
    out = {}
    if http is not None:
        out["http_errors"] = {"value": http["error_count"], "limit": 0, "met": http["error_count"] == 0}
        r = http["p99_over_p50"]
        out["p99_over_p50"] = {"value": None if r is None else round(r, 3), "limit": TARGETS["p99_over_p50"],
                               "met": r is not None and r <= TARGETS["p99_over_p50"]}
    if faults is not None:
        ok = not faults["violations"] and not faults["lost"]
        out["every_job_ends_once"] = {"value": f"{faults['jobs_ending_once']}/{faults['plans']}", "met": ok}
        out["none_run_twice"] = {"value": faults["jobs_run_twice"], "limit": 0, "met": faults["jobs_run_twice"] == 0}
    return out


def tables(result: dict) -> list[tuple[list[str], list[list]]]:
    """(headers, rows) of the printed tables."""
    out = []
    h = result.get("http")
    if h:
        lt, l1, l3, m = h["latency_ms"], h["latency_first_third_ms"], h["latency_last_third_ms"], h["rss_mib"]
        slope = "n/a" if m["slope_per_min"] is None else f"{m['slope_per_min']:+.2f}"
        out.append((["clients", "s", "requests", "errors", "req/s", "p50", "p95", "p99", "max", "p99/p50",
                     "p50 first/last third", "RSS start", "RSS end", "RSS peak", "growth", "MiB/min"],
                    [[h["clients"], f"{h['duration_s']:.0f}", h["requests"], h["error_count"],
                      f"{h['throughput_rps']:.1f}", f"{lt['p50']:.0f}", f"{lt['p95']:.0f}", f"{lt['p99']:.0f}",
                      f"{lt['max']:.0f}", f"{h['p99_over_p50']:.2f}",
                      f"{l1.get('p50', 0):.0f} / {l3.get('p50', 0):.0f}", f"{m['start']:.0f}", f"{m['end']:.0f}",
                      f"{m['peak']:.0f}", f"{m['growth']:+.1f} ({m['growth_pct']:+.1f} %)", slope]]))
    f = result.get("faults")
    if f:
        kinds = [x["fault"] for x in f["faults"]]
        out.append((["plans", "executor SIGKILLs", "router restarts", "duplicates (now/after restart/late)",
                     "ended once", "run twice", "finals caught up", "final states", "violations", "s"],
                    [[f["plans"], kinds.count("kill_executor"), kinds.count("restart_router"),
                      f"{f['duplicates']['immediate']}/{f['duplicates']['after_restart']}/{f['duplicates']['late']}",
                      f"{f['jobs_ending_once']}/{f['plans']}", f["jobs_run_twice"], f["finals_caught_up"],
                      ", ".join(f"{k} {v}" for k, v in f["final_states"].items()),
                      len(f["violations"]) + len(f["lost"]), f"{f['wall_s']:.0f}"]]))
    return out


def run(models_dir: str | Path = "models", model: str = "fsg", duration_s: float = 60.0, clients: int = 8,
        plans: int = 100, executor_kills: int = 3, router_restarts: int = 3, seed: int = 0,
        out: str | Path = "bench-results", json_path: str | None = None, show: bool = True) -> dict:
    from fsg.bench.report import markdown_table, print_table, write_json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    result: dict = {"benchmark": "soak", "seed": seed}
    result["http"] = http_soak(Path(models_dir), model, clients, duration_s, seed, out) if duration_s > 0 else None
    result["faults"] = (fault_soak(plans, executor_kills, router_restarts, seed, out, show=show)
                        if plans > 0 else None)
    result["targets"] = check_targets(result["http"], result["faults"])
    md = []
    for headers, rows in tables(result):
        md.append(print_table(headers, rows) if show else markdown_table(headers, rows))
    for k, t in result["targets"].items():
        limit = f" (limit {t['limit']})" if "limit" in t else ""
        md.append(f"target {k}: {t['value']}{limit}: {'met' if t['met'] else 'NOT met'}")
        if show:
            print(md[-1], flush=True)
    if result["faults"] and result["faults"]["violations"] and show:
        for job, why in list(result["faults"]["violations"].items())[:10]:
            print(f"  {job}: {'; '.join(why)}", flush=True)
    (out / "soak_bench.md").write_text("\n\n".join(md) + "\n")
    write_json(json_path or out / "soak_bench.json", result)
    return result


def main(**kw) -> int:
    """Entry point of `fsg bench soak` (fsg_tools.bench.cli): 0 when every target is met, else 1."""
    r = run(**kw)
    return 0 if all(t["met"] for t in r["targets"].values()) else 1
