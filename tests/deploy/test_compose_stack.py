"""The compose project as processes on this machine (no Docker engine here): an in-process Zenoh
router with the router config secret stands in for the eclipse/zenoh container; the executor, the
inference service, their healthchecks and the demo run with the commands and FSG_* environments of
docker-compose.yml and the Dockerfile (ENV, CMD, HEALTHCHECK), only host names, ports and paths
mapped to this machine: zenoh:7447 and inference:8000 to free loopback ports, /app/models to
models/, /var/lib/fsg to a temporary directory, /run/secrets/<name> to the files `fsg security
init` wrote, `.env` to the one it wrote. Secured as by default: Zenoh authentication and access
control, the service's API keys. The order is compose's: the router, the executor until its
healthcheck passes, the service until its healthcheck passes, then the demo."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import httpx
import pytest
from fsg.net import free_port

from .files import (
    INSTALL_SCRIPT,
    NETWORK_ERRORS,
    ROOT,
    clean_env,
    container_env,
    dockerfile_stages,
    load_compose,
    local_router_config,
    read_dotenv,
    secret_files,
)


class Local:
    """Maps the compose project's names, ports and paths to this machine; `python` is the
    interpreter of the environment the commands run in (its `fsg` console script is the image's).
    The secrets and .env are those `fsg security init` writes into tmp/secrets."""

    def __init__(self, tmp: Path, python: str = sys.executable):
        from fsg_tools.security import init

        self.python = python
        self.zport, self.hport = free_port(), free_port()
        self.var = tmp / "var-lib-fsg"
        self.var.mkdir()
        self.files = init(tmp / "secrets")
        self.secrets = secret_files(load_compose(), tmp / "secrets")
        self.dotenv = read_dotenv(self.files["env"])  # `cp deploy/secrets/.env .env`
        self.subst = {
            **self.secrets,
            "tcp/zenoh:7447": f"tcp/127.0.0.1:{self.zport}",
            "http://inference:8000": f"http://127.0.0.1:{self.hport}",
            "http://127.0.0.1:8000/": f"http://127.0.0.1:{self.hport}/",
            "/var/lib/fsg": str(self.var),
            "/app/models": str(ROOT / "models"),
        }

    def value(self, v: str) -> str:
        for a, b in self.subst.items():
            v = v.replace(a, b)
        return v

    def argv(self, argv: list[str]) -> list[str]:
        out = []
        for i, a in enumerate(argv):
            if i and argv[i - 1] == "--port" and a == "8000":
                a = str(self.hport)
            elif i and argv[i - 1] == "--host" and a == "0.0.0.0":
                a = "127.0.0.1"
            out.append(self.value(a))
        if out[0] == "fsg":
            fsg = Path(self.python).with_name("fsg")
            return ([str(fsg)] if fsg.exists() else [self.python, "-m", "fsg.cli"]) + out[1:]
        if out[0] == "python":
            return [self.python, *out[1:]]
        return out

    def env(self, service: dict) -> dict[str, str]:
        return {**clean_env(), **{k: self.value(v) for k, v in container_env(service, self.dotenv).items()}}

    def router_config(self, service: dict, out: Path) -> Path:
        """The router service's config secret (`-c /run/secrets/...`), listening on the local port."""
        cmd = service["command"]
        conf = self.secrets[cmd[cmd.index("-c") + 1]]
        return local_router_config(Path(conf), Path(self.secrets["/run/secrets/zenoh_credentials"]),
                                   f"tcp/127.0.0.1:{self.zport}", out)


def _healthcheck(local: Local, service: dict, image_hc: list[str]) -> list[str]:
    test = (service.get("healthcheck") or {}).get("test") or ["CMD", *image_hc]
    assert test[0] == "CMD"
    return local.argv(test[1:])


def _wait_healthy(cmd, env, cwd, proc, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while True:
        assert proc.poll() is None, f"{cmd} : the service exited ({proc.returncode})"
        r = subprocess.run(cmd, env=env, cwd=cwd, capture_output=True, text=True, timeout=30)
        if r.returncode == 0:
            return
        assert time.monotonic() < deadline, f"healthcheck {cmd} still failing: {r.stdout[-500:]} {r.stderr[-1500:]}"
        time.sleep(1.0)


def _start(cmd, env, cwd, log: Path):
    proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=log.open("w"), stderr=subprocess.STDOUT, text=True)
    proc.log = log
    return proc


def _stop(proc) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


def test_compose_project_runs_as_processes_and_its_demo_picks(tmp_path):
    run_compose_project(tmp_path, sys.executable)


@pytest.mark.slow
def test_the_image_environment_runs_the_compose_project(tmp_path):
    """The image's environment as its builder stage makes it: a fresh venv, scripts/install_runtime.sh
    (not editable), no torch; the compose project then runs with its commands (minutes: installs
    the runtime from the package index)."""
    venv = tmp_path / "opt-venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True, timeout=120)
    py = str(venv / "bin" / "python")
    r = subprocess.run(["bash", str(ROOT / INSTALL_SCRIPT), "-q"], env={**clean_env(), "PIP": f"{py} -m pip"},
                       capture_output=True, text=True, timeout=1200)
    if r.returncode != 0 and any(m in r.stderr for m in NETWORK_ERRORS):
        pytest.skip("no package index reachable: " + r.stderr.strip().splitlines()[-1])
    assert r.returncode == 0, r.stderr[-3000:]
    r = subprocess.run([py, "-c", "import importlib.util as u; print(u.find_spec('torch') is None)"],
                       capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert r.stdout.strip() == "True", "torch in the runtime environment"
    run_compose_project(tmp_path / "run", py)


def run_compose_project(tmp_path: Path, python: str) -> None:
    import zenoh
    from fsg.zenoh_config import zenoh_config

    tmp_path.mkdir(exist_ok=True)
    (tmp_path / "none.json5").write_text("{}")  # no credentials
    compose = load_compose()
    services = compose["services"]
    final = dockerfile_stages()[-1]
    local = Local(tmp_path, python)
    workdir = tmp_path / "app"  # the image's WORKDIR (the demo writes runs/demo there)
    workdir.mkdir()

    # the router (stands in for the eclipse/zenoh container of the same release), with its config secret
    router = zenoh.open(zenoh.Config.from_file(str(local.router_config(services["zenoh"], tmp_path / "router.json5"))))
    procs = []
    try:
        ex, inf, demo = services["executor"], services["inference"], services["demo"]
        ex_env, inf_env, demo_env = local.env(ex), local.env(inf), local.env(demo)
        ex_hc = _healthcheck(local, ex, final.healthcheck())
        inf_hc = _healthcheck(local, inf, final.healthcheck())

        # the executor's healthcheck is real: it fails while no executor answers
        r = subprocess.run(ex_hc, env=ex_env, cwd=workdir, capture_output=True, text=True, timeout=60)
        assert r.returncode != 0, r.stdout

        procs.append(_start(local.argv(ex["command"]), ex_env, workdir, tmp_path / "executor.log"))
        _wait_healthy(ex_hc, ex_env, workdir, procs[-1], timeout=150)
        assert (local.var / "journal.sqlite").exists()  # FSG_EXECUTOR_JOURNAL_PATH on the volume

        procs.append(_start(local.argv(inf.get("command") or final.cmd()), inf_env, workdir,
                            tmp_path / "inference.log"))
        _wait_healthy(inf_hc, inf_env, workdir, procs[-1], timeout=150)
        ready = httpx.get(f"http://127.0.0.1:{local.hport}/readyz", timeout=5).json()
        assert ready["ready"] and ready["zenoh"]["connected"], ready
        # API keys on by default: no key, no grasp (the health routes stay open, as above)
        r = httpx.post(f"http://127.0.0.1:{local.hport}/grasp", timeout=10)
        assert r.status_code == 401, r.text
        # Zenoh authentication on by default: a client without credentials cannot connect
        with pytest.raises(Exception, match="Unable to connect"):
            zenoh.open(zenoh_config("client", [f"tcp/127.0.0.1:{local.zport}"], None, False, tmp_path / "none.json5"))

        # the demo profile: the pick loop against the running cell
        r = subprocess.run(local.argv(demo["command"]), env=demo_env, cwd=workdir, capture_output=True,
                           text=True, timeout=400)
        assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
        assert "dropped 3 objects" in r.stdout and "summary: picked" in r.stdout, r.stdout

        # `docker compose stop`: SIGTERM, the executor stops cleanly within its stop_grace_period
        for p in reversed(procs):
            _stop(p)
        grace = int(ex["stop_grace_period"].rstrip("s"))
        assert procs[0].wait(grace) == 0, procs[0].log.read_text()[-3000:]
    except BaseException:
        for p in procs:
            _stop(p)
            sys.stderr.write(f"--- {p.log.name}\n{p.log.read_text()[-3000:]}\n")
        raise
    finally:
        for p in procs:
            _stop(p)
        router.close()


def test_executor_without_router_exits_so_compose_restarts_it(tmp_path):
    """depends_on the router is only service_started: an executor that finds no router at start-up
    exits non-zero (restart: unless-stopped starts it again) instead of running unconnected."""
    ex = load_compose()["services"]["executor"]
    assert ex["restart"] == "unless-stopped"
    local = Local(tmp_path)  # nothing listens on its Zenoh port
    r = subprocess.run(local.argv(ex["command"]), env=local.env(ex), cwd=tmp_path, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode != 0, r.stdout[-2000:]
    assert "READY" not in r.stdout
    assert "Unable to connect" in r.stderr, r.stderr[-2000:]  # no router, not a missing secret


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))
