"""Where the CPU of POST /grasp goes outside the pipeline: the HTTP layer (uvicorn's protocol,
Starlette / FastAPI, the multipart reader, the middleware, the response), by CPU time.

`ab`: one uvicorn child process per configuration (the app of fsg_inference.app.create_app, served
with `uvicorn_options(settings)` as `fsg serve` does, the http protocol overridable), sent the same
.npy uploads over loopback by raw-socket keep-alive clients, the configurations interleaved round
by round (in rotation, each after a few unmeasured requests). CPU per request (ms) from
/proc/<pid>/task/<tid>/schedstat (ns, exact): the event-loop thread (the main thread: every HTTP step runs there), the rest (the pipeline's
worker, its colour-decode helper, onnxruntime / OpenVINO and Zenoh threads) and the total. With
`--stub` the pipeline is replaced by a cached answer (its first real result), so the total is the
HTTP layer alone. `--profile DIR`: cProfile of the event-loop thread with a CPU-time timer, its own
time per layer (scaled to the measured, unprofiled loop CPU).

`micro`: the layers alone, in this process (thread_time): the multipart reader on one upload, the
middleware around an empty app, the response's JSON.

  python -m fsg_tools.bench.http_overhead ab --data data/test5 --configs guarded,httptools --stub
  python -m fsg_tools.bench.http_overhead micro --data data/test5
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

from .serve_bench import dataset_frames, encode_request, multipart_body

HARNESS_THREAD = "http-overhead-names"  # the child's own helper thread: not counted
HTTP = {"guarded": None, "h11": "h11", "httptools": "httptools"}  # None: uvicorn_options' own (fsg serve's)


# ---------------------------------------------------------------- the server child


def _stub_pipeline() -> None:
    """Replace the route's run_grasp by its first real answer, re-stamped with each request id."""
    from fsg_inference.pipeline import GraspResult
    from fsg_inference.routes import grasp as route

    real, cache = route.run_grasp, {}

    def stub(req, lm, **kw):
        if "r" not in cache:
            cache["r"] = real(req, lm, **kw)
        r = cache["r"]
        return GraspResult(r.answer.model_copy(update={"request_id": kw["request_id"]}), None, r.timings_ms)

    route.run_grasp = stub


def _write_thread_names(path: Path, stop: threading.Event) -> None:
    """{native thread id: Python thread name} of this process, rewritten every 0.5 s."""
    last: dict = {}
    while not stop.wait(0.5):
        names = {t.native_id: t.name for t in threading.enumerate()}
        if names != last:
            path.with_suffix(".tmp").write_text(json.dumps(names))
            path.with_suffix(".tmp").replace(path)
            last = names


def _exit_on_stdin_eof(server) -> None:
    """Stop `server` when the parent closes our stdin (a signal would end the process before the profile's dump)."""
    sys.stdin.buffer.read()
    server.should_exit = True


def serve(port: int, http: str, stub: bool, profile: str | None, names_file: str | None) -> None:
    """The service on 127.0.0.1:`port` as `fsg serve` runs it (uvicorn_options), `http` overriding the protocol."""
    import cProfile

    import fsg_inference
    import uvicorn
    from fsg_inference.app import create_app
    from fsg_inference.serving import uvicorn_options
    from fsg_inference.settings import Settings

    print(f"http_overhead child: {http}, fsg_inference from {Path(fsg_inference.__file__).parent}", file=sys.stderr)
    settings = Settings()
    app = create_app(settings)
    if stub:
        _stub_pipeline()
    opts = uvicorn_options(settings)
    if HTTP[http] is not None:
        opts["http"] = HTTP[http]
    print(f"http_overhead child: protocol {opts['http'] if isinstance(opts['http'], str) else opts['http'].__mro__[1]}",
          file=sys.stderr)
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", access_log=False,
                                           lifespan="on", **opts))
    stop = threading.Event()
    threading.Thread(target=_exit_on_stdin_eof, args=(server,), daemon=True).start()
    if names_file:
        threading.Thread(target=_write_thread_names, args=(Path(names_file), stop), name=HARNESS_THREAD,
                         daemon=True).start()
    prof = cProfile.Profile(timer=time.thread_time) if profile else None
    if prof:
        prof.enable()
    try:
        server.run()
    finally:
        stop.set()
        if prof:
            prof.disable()
            prof.dump_stats(profile)


# ---------------------------------------------------------------- CPU of a child's threads


def thread_cpu_ns(pid: int) -> dict[int, tuple[str, int]]:
    """{tid: (comm, ns on CPU)} of every live thread of `pid` (schedstat: exact, not tick-sampled)."""
    out = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            ns = int((task / "schedstat").read_text().split()[0])
            out[int(task.name)] = ((task / "comm").read_text().strip(), ns)
        except (OSError, ValueError):
            continue  # the thread ended meanwhile
    return out


def thread_group(tid: int, pid: int, comm: str, names: dict[int, str]) -> str:
    """The event loop (main thread), the pipeline's Python threads by name, or the native ones by comm."""
    if tid == pid:
        return "loop"
    name = names.get(tid)
    if name is None:
        return f"native:{comm}"
    if name == HARNESS_THREAD:
        return "harness"
    return "python:" + re.sub(r"[-_ ]?\d+.*$", "", name.split(" (")[0])  # fsg-grasp_0 -> fsg-grasp


def cpu_by_group(before: dict, after: dict, pid: int, names: dict[int, str]) -> dict[str, float]:
    """CPU ns between two thread_cpu_ns snapshots per thread_group (threads that ended are lost)."""
    out: dict[str, float] = {}
    for tid, (comm, ns) in after.items():
        g = thread_group(tid, pid, comm, names)
        out[g] = out.get(g, 0) + ns - before.get(tid, (comm, 0))[1]
    return out


# ---------------------------------------------------------------- the client


def request_bytes(port: int, body: bytes, ctype: str, query: str = "model=fsg&top_k=5") -> bytes:
    """One POST /grasp with the headers httpx sends."""
    head = (f"POST /grasp?{query} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nAccept: */*\r\n"
            f"Accept-Encoding: gzip, deflate\r\nConnection: keep-alive\r\nUser-Agent: python-httpx/0.28.1\r\n"
            f"Content-Type: {ctype}\r\nContent-Length: {len(body)}\r\n\r\n")
    return head.encode() + body


def _read_response(sock: socket.socket, buf: bytearray) -> int:
    """The status of the next response on `sock` (its body read and dropped); `buf` keeps the surplus."""
    while b"\r\n\r\n" not in buf:
        chunk = sock.recv(65536)
        if not chunk:
            raise ConnectionError("server closed the connection")
        buf += chunk
    end = buf.index(b"\r\n\r\n") + 4
    head = bytes(buf[:end]).decode("latin-1").split("\r\n")
    status = int(head[0].split()[1])
    length = next(int(h.split(":", 1)[1]) for h in head if h.lower().startswith("content-length:"))
    while len(buf) < end + length:
        chunk = sock.recv(65536)
        if not chunk:
            raise ConnectionError("server closed the connection")
        buf += chunk
    del buf[:end + length]
    return status


class Clients:
    """`n` keep-alive connections to 127.0.0.1:`port`, sending `requests` (bytes) in turn."""

    def __init__(self, port: int, n: int):
        self.socks = [socket.create_connection(("127.0.0.1", port)) for _ in range(n)]
        self.bufs = [bytearray() for _ in range(n)]

    def send(self, requests: list[bytes], total: int) -> dict[int, int]:
        """`total` requests split over the connections, at once; {status: count}."""
        counts: dict[int, int] = {}
        lock = threading.Lock()

        def one(i: int, n: int):
            for j in range(n):
                self.socks[i].sendall(requests[(i + j) % len(requests)])
                st = _read_response(self.socks[i], self.bufs[i])
                with lock:
                    counts[st] = counts.get(st, 0) + 1

        k = len(self.socks)
        ts = [threading.Thread(target=one, args=(i, total // k + (i < total % k))) for i in range(k)]
        for t in ts:
            t.start()
        for t in ts:
            t.join()
        return counts

    def close(self) -> None:
        for s in self.socks:
            s.close()


# ---------------------------------------------------------------- the A/B run


def source_at(rev: str, tmp: Path) -> Path:
    """A directory holding fsg_inference as it was at git revision `rev` (for the child's PYTHONPATH)."""
    out = tmp / f"src-{rev}"
    if not out.exists():
        root = Path(subprocess.check_output(["git", "rev-parse", "--show-toplevel"], text=True).strip())
        (out / "x").mkdir(parents=True)
        tar = subprocess.run(["git", "-C", str(root), "archive", rev, "services/inference"], check=True,
                             capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(out / "x")], input=tar, check=True)
        (out / "x" / "services" / "inference").rename(out / "fsg_inference")
    return out


class Child:
    """One configuration's server process: `label` is PROTOCOL (of HTTP) or PROTOCOL@REV, the
    service's code as of git revision REV (the working tree's otherwise)."""

    def __init__(self, label: str, stub: bool, env: dict, profile_dir: str | None, tmp: Path):
        from fsg.net import free_port

        self.http, self.port = label, free_port()
        proto, _, rev = label.partition("@")
        if rev:
            env = {**env, "PYTHONPATH": os.pathsep.join(filter(None, [str(source_at(rev, tmp)),
                                                                      env.get("PYTHONPATH")]))}
        safe = re.sub(r"[^A-Za-z0-9_.-]", "_", label)
        self.names_file = tmp / f"names-{safe}-{self.port}.json"
        self.profile = str(Path(profile_dir) / f"{safe}{'-stub' if stub else ''}.pstats") if profile_dir else None
        cmd = [sys.executable, "-m", "fsg_tools.bench.http_overhead", "serve", "--port", str(self.port),
               "--http", proto, "--names-file", str(self.names_file), *(["--stub"] if stub else []),
               *(["--profile", self.profile] if self.profile else [])]
        self.proc = subprocess.Popen(cmd, env=env, stdin=subprocess.PIPE)

    def names(self) -> dict[int, str]:
        try:
            return {int(k): v for k, v in json.loads(self.names_file.read_text()).items()}
        except (OSError, ValueError):
            return {}

    def close(self) -> None:
        """Stop the child through its stdin (it then writes its profile), else terminate it."""
        self.proc.stdin.close()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.terminate()
            self.proc.wait(timeout=30)


def rotation(items: list, r: int) -> list:
    """Round r's order: rotated by r (A B, B A; A B C, B C A, C A B): each is first, last and in
    between equally often."""
    k = r % len(items)
    return items[k:] + items[:k]


def _send(ch: Child, reqs: list[bytes], concurrency: int, n: int) -> dict[int, int]:
    """`n` requests on fresh connections (an idle one would meet the keep-alive timeout meanwhile)."""
    clients = Clients(ch.port, concurrency)
    try:
        return clients.send(reqs, n)
    finally:
        clients.close()


def _measured_round(ch: Child, reqs: list[bytes], concurrency: int, n: int) -> dict:
    """One round of `n` requests to `ch`: statuses, wall s and CPU ms per request per thread group."""
    names = ch.names()
    before, t0 = thread_cpu_ns(ch.proc.pid), time.perf_counter()
    counts = _send(ch, reqs, concurrency, n)
    wall = time.perf_counter() - t0
    groups = cpu_by_group(before, thread_cpu_ns(ch.proc.pid), ch.proc.pid, names)
    return {"statuses": counts, "wall_s": wall, "cpu_ms_per_request": {g: ns / 1e6 / n for g, ns in groups.items()}}


def child_env(log_level: str, models_dir: str, threads: int | None) -> dict:
    """The environment of `fsg bench serve`'s service (no execute; Zenoh grasp queryable as default)."""
    env = {**os.environ, "FSG_MODELS_DIR": models_dir, "FSG_MODELS": "fsg", "FSG_DEFAULT_MODEL": "fsg",
           "FSG_EXECUTE_ENABLED": "false", "FSG_LOG_LEVEL": log_level, "FSG_QUEUE_SIZE": "16"}
    if threads is not None:
        env["FSG_INTRA_OP_THREADS"] = str(threads)
    return env


def run_ab(configs: list[str], data: str, frames: int, requests: int, rounds: int, concurrency: int, stub: bool,
           log_level: str, models_dir: str, threads: int | None, profile_dir: str | None) -> dict:
    """Per configuration and round: CPU ms per request per thread group (see the module docstring)."""
    import tempfile

    from fsg.net import wait_http

    bodies = [multipart_body(encode_request(r, d, cam, "npy")) for r, d, cam in dataset_frames(data, frames)]
    tmp = Path(tempfile.mkdtemp(prefix="fsg-http-overhead-"))
    if profile_dir:
        Path(profile_dir).mkdir(parents=True, exist_ok=True)
    env = child_env(log_level, models_dir, threads)
    children = [Child(c, stub, env, profile_dir, tmp) for c in configs]
    per: dict[str, list[dict]] = {c: [] for c in configs}
    try:
        for ch in children:
            wait_http(f"http://127.0.0.1:{ch.port}/readyz", 300, proc=ch.proc)
        reqs = {ch.http: [request_bytes(ch.port, b, ct) for b, ct in bodies] for ch in children}
        for ch in children:  # warm-up: the pools' threads, the first (real) answer of a stub
            _send(ch, reqs[ch.http], concurrency, 4 * concurrency)
        for r in range(rounds):
            for ch in rotation(children, r):
                _send(ch, reqs[ch.http], concurrency, 2 * concurrency)  # its caches warm again, not measured
                per[ch.http].append({"round": r, **_measured_round(ch, reqs[ch.http], concurrency, requests)})
    finally:
        for ch in children:
            ch.close()
        shutil.rmtree(tmp, ignore_errors=True)
    out = {"configs": configs, "stub": stub, "log_level": log_level, "requests_per_round": requests,
           "rounds": rounds, "concurrency": concurrency, "frames": frames, "data": data,
           "upload_bytes": round(float(np.mean([len(b) for b, _ in bodies]))), "runs": per,
           "summary": {c: summarise(v) for c, v in per.items()},
           "paired_vs_first": {c: paired(per[configs[0]], per[c]) for c in configs[1:]}}
    if profile_dir:
        out["profile_layer_shares"] = {ch.http: profile_layers(ch.profile) for ch in children}
    return out


def summarise(runs: list[dict]) -> dict[str, dict]:
    """Median, min and max over the rounds of each thread group's and the total CPU ms per request."""
    return {g: {"median": float(np.median(v)), "min": float(np.min(v)), "max": float(np.max(v))}
            for g, v in summarise_rows(runs).items()}


def paired(a: list[dict], b: list[dict]) -> dict[str, dict]:
    """B - A per round (ms per request; run next to each other, so the machine's drift cancels):
    the median, the quartiles and the rounds B was cheaper in, for the loop thread and the total."""
    sa, sb = summarise_rows(a), summarise_rows(b)
    out = {}
    for g in ("loop", "total"):
        d = np.asarray(sb[g]) - np.asarray(sa[g])
        out[g] = {"median": float(np.median(d)), "q25": float(np.percentile(d, 25)),
                  "q75": float(np.percentile(d, 75)), "b_cheaper_rounds": int((d < 0).sum()), "rounds": int(d.size)}
    return out


def summarise_rows(runs: list[dict]) -> dict[str, list[float]]:
    """Per round: each thread group's CPU ms per request, "total" (the harness thread excluded) and "not loop"."""
    groups = sorted({g for r in runs for g in r["cpu_ms_per_request"]} - {"harness"})
    rows = {g: [r["cpu_ms_per_request"].get(g, 0.0) for r in runs] for g in groups}
    rows["total"] = [sum(r["cpu_ms_per_request"].get(g, 0.0) for g in groups) for r in runs]
    rows["not loop"] = [t - r["cpu_ms_per_request"].get("loop", 0.0) for t, r in zip(rows["total"], runs)]
    return rows


# ---------------------------------------------------------------- the profile, per layer

LAYERS = (  # (layer, substrings of a function's file); the first match wins; others go to their callers'
    ("multipart reader", ("python_multipart", "inference/upload.py")),
    ("uvicorn protocol (parser, body, response)", ("uvicorn/", "h11/", "httptools", "inference/serving.py")),
    ("middleware: auth, metrics, logs", ("inference/middleware.py", "inference/auth.py", "inference/logs.py",
                                         "inference/metrics.py", "prometheus_client", "logging/", "uuid.py")),
    ("response JSON (pydantic)", ("pydantic", "fsg/schemas")),
    ("Starlette / FastAPI (routing, parameters)", ("starlette/", "fastapi/", "anyio/", "opentelemetry")),
    ("route (routes/grasp.py)", ("inference/routes/grasp.py", "inference/deps.py", "inference/handlers.py")),
    ("event loop (uvloop C: socket reads, writes, scheduling)", ("asyncio/runners.py",)),
    ("asyncio / executor hand-offs", ("asyncio/", "uvloop", "concurrent/", "threading.py", "queue.py")),
)


def _layer_of(func: tuple[str, int, str]) -> str | None:
    """The LAYERS layer of a profiled function by its file, None for a builtin or another module."""
    path = func[0]
    for layer, keys in LAYERS:
        if path != "~" and any(k in path for k in keys):
            return layer
    return None


def _layer_mix(func, stats: dict, memo: dict, depth: int = 0) -> dict[str, float]:
    """{layer: fraction} of `func`'s own time: its layer, else its callers' (by the time each caller
    spent in it), up to 6 calls up; "other" beyond."""
    if func in memo:
        return memo[func]
    layer = _layer_of(func)
    if layer is not None or depth >= 6:
        return {layer or "other": 1.0}
    callers = stats[func][4]
    total = sum(v[2] for v in callers.values())
    mix: dict[str, float] = {}
    for caller, v in callers.items():
        w = v[2] / total if total > 0 else 1.0 / len(callers)
        for k, f in (_layer_mix(caller, stats, memo, depth + 1) if caller in stats else {"other": 1.0}).items():
            mix[k] = mix.get(k, 0.0) + w * f
    memo[func] = mix or {"other": 1.0}
    return memo[func]


def profile_layers(path: str) -> dict[str, float]:
    """Each LAYERS layer's share of the profiled loop thread's own (tottime) CPU, builtins and other
    modules counted in their callers' layers. cProfile inflates Python calls, not C work (copies,
    searches, syscalls): shares, not milliseconds."""
    import pstats

    stats = pstats.Stats(path).stats  # type: ignore[attr-defined]
    own: dict[str, float] = {}
    memo: dict = {}
    for func, (_, _, tt, _, _) in stats.items():
        for layer, f in _layer_mix(func, stats, memo).items():
            own[layer] = own.get(layer, 0.0) + tt * f
    total = sum(own.values()) or 1.0
    return {k: v / total for k, v in sorted(own.items(), key=lambda kv: -kv[1])}


# ---------------------------------------------------------------- micro: each layer alone


def _cpu_ms(fn, n: int) -> float:
    """CPU ms (this thread) per call of fn() over n calls, after 3 warm-up calls."""
    for _ in range(3):
        fn()
    t = time.thread_time()
    for _ in range(n):
        fn()
    return (time.thread_time() - t) * 1e3 / n


def micro_multipart(body: bytes, ctype: str, chunk: int, n: int) -> float:
    """CPU ms of fsg_inference.upload.read_parts on `body` streamed in `chunk`-byte pieces."""
    import asyncio

    from fsg_inference.upload import check_content_type, read_parts

    boundary = check_content_type(ctype)
    pieces = [body[i:i + chunk] for i in range(0, len(body), chunk)]

    async def stream():
        for p in pieces:
            yield p

    loop = asyncio.new_event_loop()
    try:
        return _cpu_ms(lambda: loop.run_until_complete(read_parts(stream(), boundary, 16 * 2**20)), n)
    finally:
        loop.close()


def micro_middleware(n: int, log_level: str) -> float:
    """CPU ms of ServiceMiddleware around an app that answers an empty 200 (no key, /grasp)."""
    import asyncio
    import logging

    from fsg_inference.logs import setup_logging
    from fsg_inference.middleware import ServiceMiddleware
    from fsg_inference.settings import Settings
    from fsg_inference.state import ServiceState

    setup_logging(log_level, True)
    logging.getLogger("fsg_inference").handlers[0].stream = open(os.devnull, "w")  # noqa: SIM115
    state = ServiceState(Settings(execute_enabled=False, models=["none"]))

    async def app(scope, receive, send):
        await send({"type": "http.response.start", "status": 200, "headers": [(b"content-length", b"0")]})
        await send({"type": "http.response.body", "body": b""})

    async def send(_m):
        pass

    mw = ServiceMiddleware(app, state)
    scope = {"type": "http", "path": "/grasp", "method": "POST", "query_string": b"model=fsg&top_k=5",
             "headers": [(b"host", b"127.0.0.1"), (b"content-type", b"multipart/form-data; boundary=x"),
                         (b"content-length", b"1500000"), (b"user-agent", b"python-httpx/0.28.1")]}
    loop = asyncio.new_event_loop()
    try:
        return _cpu_ms(lambda: loop.run_until_complete(mw(dict(scope), None, send)), n)
    finally:
        loop.close()


def micro_response_json(answer, n: int) -> float:
    """CPU ms of the route's serialisation: model_dump_json().encode()."""
    return _cpu_ms(lambda: answer.model_dump_json().encode(), n)


def run_micro(data: str, n: int, models_dir: str) -> dict:
    """The layers alone (see the module docstring); CPU ms per call."""
    body, ctype = multipart_body(encode_request(*dataset_frames(data, 1)[0], upload="npy"))
    out = {"upload_bytes": len(body)}
    for chunk in (65536, 262144):
        out[f"multipart_reader_{chunk // 1024}KiB_chunks"] = micro_multipart(body, ctype, chunk, n)
    for level in ("WARNING", "INFO"):
        out[f"middleware_log_{level}"] = micro_middleware(n * 20, level)
    out["response_json"] = micro_response_json(_one_answer(data, models_dir), n * 20)
    return out


def _one_answer(data: str, models_dir: str):
    """A GraspResponse of the first frame of `data` (the real pipeline, CPU provider)."""
    from fsg_inference.model_registry import ModelRegistry
    from fsg_inference.pipeline import GraspRequest, run_grasp

    frame = dataset_frames(data, 1)[0]
    parts = encode_request(*frame, upload="npy")
    reg = ModelRegistry(Path(models_dir), ["fsg"], 1, True, 0, "cpu", "fp32")
    reg.load_all()
    req = GraspRequest(parts["rgb"][1], parts["depth"][1], parts["camera"][1].encode())
    return run_grasp(req, reg.get("fsg"), request_id="x" * 32, max_pixels=4096 * 4096, max_camera_bytes=65536,
                     filters=None, cell="cell1").answer


# ---------------------------------------------------------------- output


def format_ab(r: dict) -> str:
    """The A/B run as a table of CPU ms per request (median over the rounds, [min, max])."""
    cfgs = r["configs"]
    groups = sorted({g for c in cfgs for g, v in r["summary"][c].items() if v["max"] >= 0.005},
                    key=lambda g: (g in ("not loop", "total"), g))
    lines = [f"CPU ms per request (median over {r['rounds']} rounds of {r['requests_per_round']}, [min, max]); "
             f"{'stub pipeline' if r['stub'] else 'real pipeline'}, log {r['log_level']}, concurrency "
             f"{r['concurrency']}, {r['upload_bytes']} B .npy uploads",
             f"{'thread group':<24}" + "".join(f"{c:>26}" for c in cfgs)]
    for g in groups:
        cells = []
        for c in cfgs:
            s = r["summary"][c].get(g)
            cells.append(f"{s['median']:8.2f} [{s['min']:6.2f},{s['max']:6.2f}]" if s else f"{'-':>24}")
        lines.append(f"{g:<24}" + "".join(f"{x:>26}" for x in cells))
    for c, p in r.get("paired_vs_first", {}).items():
        lines.append(f"{c} - {cfgs[0]}, paired by round: " + "; ".join(
            f"{g} {v['median']:+.2f} ms [{v['q25']:+.2f}, {v['q75']:+.2f}], cheaper in {v['b_cheaper_rounds']}/"
            f"{v['rounds']}" for g, v in p.items()))
    bad = {c: sum(n for run in r["runs"][c] for st, n in run["statuses"].items() if st != 200) for c in cfgs}
    lines.append(f"{'answers other than 200':<24}" + "".join(f"{bad[c]:>26}" for c in cfgs))
    for c, layers in r.get("profile_layer_shares", {}).items():
        lines.append(f"loop thread of {c} by layer (share of cProfile's own time; the profiled run above is slower):")
        lines += [f"  {k:<56} {v:6.1%}" for k, v in layers.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("serve", help="(internal) the server child")
    s.add_argument("--port", type=int, required=True)
    s.add_argument("--http", choices=list(HTTP), default="guarded")
    s.add_argument("--stub", action="store_true")
    s.add_argument("--profile", default=None)
    s.add_argument("--names-file", default=None)
    a = sub.add_parser("ab", help="CPU per request of configurations, interleaved")
    a.add_argument("--configs", default="guarded,httptools",
                   help=f"comma separated, each PROTOCOL or PROTOCOL@GITREV (protocols: {', '.join(HTTP)})")
    a.add_argument("--data", required=True)
    a.add_argument("--frames", type=int, default=10)
    a.add_argument("--requests", type=int, default=100, help="per round and configuration")
    a.add_argument("--rounds", type=int, default=6)
    a.add_argument("--concurrency", type=int, default=4)
    a.add_argument("--stub", action="store_true", help="the pipeline replaced by a cached answer")
    a.add_argument("--log-level", default="WARNING", help="FSG_LOG_LEVEL of the service (bench serve: WARNING)")
    a.add_argument("--models", default="models")
    a.add_argument("--threads", type=int, default=None)
    a.add_argument("--profile", default=None, help="directory for a cProfile of each loop thread")
    a.add_argument("--json", default=None)
    m = sub.add_parser("micro", help="the layers alone, in this process")
    m.add_argument("--data", required=True)
    m.add_argument("--n", type=int, default=100)
    m.add_argument("--models", default="models")
    m.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if args.cmd == "serve":
        serve(args.port, args.http, args.stub, args.profile, args.names_file)
        return 0
    if args.cmd == "ab":
        res = run_ab(args.configs.split(","), args.data, args.frames, args.requests, args.rounds, args.concurrency,
                     args.stub, args.log_level, args.models, args.threads, args.profile)
        print(format_ab(res))
    else:
        res = run_micro(args.data, args.n, args.models)
        print("\n".join(f"{k:<36} {v:8.3f}" if isinstance(v, float) else f"{k:<36} {v}" for k, v in res.items()))
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
