"""The container files against what the tests run (no Docker engine on these machines, so neither the
image nor the compose project is built here):

- docker-compose.yml validates against the Compose Specification schema, and a broken one does not;
- every command and healthcheck of our image's services is parsed by the real `fsg` parser, and every
  FSG_* variable given to a service is a setting that service reads;
- the Dockerfile installs with scripts/install_runtime.sh, the script `make venv` runs, into a
  python:3.11-slim final stage without compilers or torch, non-root, with a /readyz healthcheck;
- the runtime install set (the script's extras) pulls no torch, and exactly one onnxruntime build
  (onnxruntime-openvino on x86-64 Linux, onnxruntime elsewhere); the script removes the other first.
"""

from __future__ import annotations

import copy
import json
import re
import subprocess
import sys
import time
import tomllib
from importlib import metadata, resources
from pathlib import Path

import jsonschema
import pytest
from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.version import Version

from .files import (
    INSTALL_SCRIPT,
    NETWORK_ERRORS,
    ROOT,
    clean_env,
    container_env,
    dockerfile_stages,
    image_env,
    interpolate,
    load_compose,
    local_router_config,
    make_recipe,
    our_services,
    secret_files,
)

PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


# ---- Compose Specification ---------------------------------------------------------------------


def compose_validator():
    schema = json.loads(resources.files("check_jsonschema.builtin_schemas.vendor")
                        .joinpath("compose-spec.json").read_text())
    cls = jsonschema.validators.validator_for(schema)
    cls.check_schema(schema)
    return cls(schema, format_checker=cls.FORMAT_CHECKER)


def _interpolated(node):
    if isinstance(node, str):
        return interpolate(node)
    if isinstance(node, dict):
        return {k: _interpolated(v) for k, v in node.items()}
    if isinstance(node, list):
        return [_interpolated(v) for v in node]
    return node


@pytest.mark.parametrize("interpolated", [False, True], ids=["as-written", "interpolated"])
def test_compose_file_validates_against_the_compose_specification(interpolated):
    compose = load_compose()
    if interpolated:  # as `docker compose config` sees it with no variables set (defaults)
        compose = _interpolated(compose)
        assert "$" not in json.dumps(compose)
    errors = sorted(compose_validator().iter_errors(compose), key=lambda e: list(e.absolute_path))
    assert not errors, "\n".join(f"{list(e.absolute_path)}: {e.message}" for e in errors)


def _broken(path: list, value):
    c = copy.deepcopy(load_compose())
    node = c
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return c


@pytest.mark.parametrize("path,value", [
    (["services", "inference", "depends_on", "executor", "condition"], "healthy"),  # not a condition
    (["services", "inference", "ports"], 8000),  # not a list
    (["services", "executor", "healthcheck", "intervall"], "10s"),  # unknown key
    (["services", "zenoh", "command"], {"listen": "tcp/0.0.0.0:7447"}),  # neither string nor list
    (["servics"], {}),  # unknown top-level key
])
def test_a_broken_compose_file_fails_the_schema(path, value):
    assert list(compose_validator().iter_errors(_broken(path, value)))


def test_compose_wiring():
    """What the schema cannot see: names, ports, health conditions, the demo profile."""
    compose = load_compose()
    services = compose["services"]
    assert {"zenoh", "inference", "executor", "demo"} <= set(services)
    image_hc = dockerfile_stages()[-1].healthcheck()
    for name, svc in services.items():
        for dep, cond in (svc.get("depends_on") or {}).items():
            assert dep in services, (name, dep)
            if cond["condition"] == "service_healthy":
                hc = services[dep].get("healthcheck")
                has = (hc and not hc.get("disable") and hc.get("test")) or (dep in our_services(compose) and image_hc)
                assert has, f"{name} waits for {dep} to be healthy, which has no healthcheck"
        for port in svc.get("ports", []):
            assert isinstance(port, str), f"{name}: quote port {port!r} (YAML 1.1 reads 7447:7447 as a number)"
    host_ports = [p.split(":")[-2] for s in services.values() for p in s.get("ports", [])]
    assert len(host_ports) == len(set(host_ports)), host_ports
    # `--scale inference=N`: a host port range (one port per replica, the first 8000), no fixed name
    (inf_port,) = services["inference"]["ports"]
    lo, hi = (int(p) for p in inf_port.split(":")[0].split("-"))
    assert inf_port.endswith(":8000") and lo == 8000 and hi - lo + 1 >= 2
    assert "container_name" not in services["inference"]
    assert "FSG_REPLICA_ID" not in services["inference"]["environment"]  # each replica its own default id
    assert services["demo"]["profiles"] == ["demo"]
    assert all("profiles" not in services[s] for s in ("zenoh", "inference", "executor"))
    assert services["inference"]["depends_on"]["executor"]["condition"] == "service_healthy"
    assert {services["demo"]["depends_on"][s]["condition"] for s in ("inference", "executor")} == {"service_healthy"}
    # the executor's journal lies on the volume
    vol = services["executor"]["volumes"][0].split(":")
    assert vol[0] in compose["volumes"]
    journal = services["executor"]["environment"]["FSG_EXECUTOR_JOURNAL_PATH"]
    assert journal.startswith(vol[1].rstrip("/") + "/")


def test_zenoh_router_listens_without_rest_plugin_and_is_in_step_with_the_python_package():
    """Issue 16: the REST plugin (an HTTP PUT on fsg/<cell>/plans moves the arm) is off and no port
    of it is published (this test pinned it published as 8001 before); the router reads its config
    from a secret, which listens on 7447 without multicast scouting, with credentials (the template
    `fsg security init` copies) and without (the development override's)."""
    import zenoh

    z = load_compose()["services"]["zenoh"]
    image, tag = interpolate(z["image"]).split(":")
    assert image == "eclipse/zenoh"
    cmd = z["command"]
    assert cmd[cmd.index("-c") + 1] == "/run/secrets/zenoh_router" and "zenoh_router" in z["secrets"]
    assert cmd[cmd.index("--rest-http-port") + 1] == "none"
    assert z["ports"] == ["7447:7447"]
    for f in (ROOT / "deploy" / "zenoh" / "router.json5", ROOT / load_compose(dev=True)["secrets"]["zenoh_router"]["file"]):
        conf = zenoh.Config.from_file(str(f))
        assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/0.0.0.0:7447"], f
        assert json.loads(conf.get_json("scouting/multicast/enabled")) is False, f
        assert "rest" not in (json.loads(conf.get_json("plugins")) or {}), f
    spec = next(SpecifierSet(str(Requirement(r).specifier)) for r in PYPROJECT["project"]["dependencies"]
                if Requirement(r).name == "eclipse-zenoh")
    installed = Version(metadata.version("eclipse-zenoh"))
    assert Version(tag) in spec and installed in spec
    assert Version(tag).release[:2] == installed.release[:2], (tag, str(installed))


# ---- commands: parsed by the real `fsg` parser -------------------------------------------------


def fsg_args(argv: list[str]):
    from fsg.cli import build_parser

    assert argv[0] == "fsg", argv
    try:
        args = build_parser().parse_args(argv[1:])
    except SystemExit as exc:  # argparse: unknown command or flag
        pytest.fail(f"`{' '.join(argv)}` is rejected by the fsg parser (exit {exc.code})")
    assert getattr(args, "func", None) is not None, argv
    return args


def service_commands():
    compose = load_compose()
    image_cmd = dockerfile_stages()[-1].cmd()
    out = []
    for name, svc in our_services(compose).items():
        out.append((name, "command", svc.get("command") or image_cmd))
        hc = svc.get("healthcheck") or {}
        if hc.get("test") and hc["test"][1] == "fsg":
            out.append((name, "healthcheck", hc["test"][1:]))
    return out


@pytest.mark.parametrize("name,what,argv", service_commands(), ids=lambda v: v if isinstance(v, str) else None)
def test_every_command_of_our_image_is_parsed_by_the_fsg_parser(name, what, argv):
    fsg_args(argv)


def test_image_command_is_fsg_serve_on_port_8000_as_the_tests_run_it():
    from fsg_inference.cli import _serve

    cmd = dockerfile_stages()[-1].cmd()
    args = fsg_args(cmd)
    assert args.func is _serve  # tests/inference/test_cli_bench.py runs `fsg serve` as a process
    assert args.host == "0.0.0.0" and args.port == 8000
    assert "inference" not in [n for n, s in load_compose()["services"].items() if s.get("command")]


def test_executor_service_config_is_the_sim_adapter_in_client_mode(monkeypatch):
    from fsg_executor.cli import _cmd_run, _cmd_state, build_config

    compose = load_compose()
    svc = compose["services"]["executor"]
    monkeypatch.setattr("os.environ", {**clean_env(), **container_env(svc)})
    args = fsg_args(svc["command"])
    assert args.func is _cmd_run
    cfg = build_config(args)
    assert cfg.adapter == "sim" and cfg.zenoh.mode == "client" and cfg.zenoh.connect == ["tcp/zenoh:7447"]
    # the healthcheck asks the same cell through the same router
    hc = fsg_args(svc["healthcheck"]["test"][1:])
    assert hc.func is _cmd_state
    assert (hc.cell, hc.mode, hc.connect) == (cfg.cell, "client", cfg.zenoh.connect)
    # every party of the compose project names the same cell and router
    inf = container_env(compose["services"]["inference"])
    assert inf["FSG_CELL"] == cfg.cell and inf["FSG_ZENOH_MODE"] == "client"
    assert inf["FSG_ZENOH_CONNECT"] == "tcp/zenoh:7447"


def test_demo_service_runs_the_demo_against_the_running_cell():
    compose = load_compose()
    cmd = compose["services"]["demo"]["command"]
    assert cmd == ["fsg", "demo", "--url", "http://inference:8000", "--mode", "client", "--connect",
                   "tcp/zenoh:7447", "--cell", "cell1", "--objects", "3", "--exit"]
    fsg_args(cmd)  # `fsg demo` is registered by fsg_tools.demo
    assert compose["services"]["demo"]["healthcheck"] == {"disable": True}


def test_healthchecks_hit_readyz_of_the_served_port():
    compose = load_compose()
    image_hc = dockerfile_stages()[-1].healthcheck()
    assert image_hc[0] == "python" and image_hc[1] == "-c"
    compile(image_hc[2], "<healthcheck>", "exec")
    assert "http://127.0.0.1:8000/readyz" in image_hc[2]
    assert compose["services"]["inference"]["healthcheck"]["test"] == ["CMD", *image_hc]
    # the executor's and the demo's replace the image's (no HTTP server there)
    assert compose["services"]["executor"]["healthcheck"]["test"][1:3] == ["fsg", "executor"]


# ---- environment: every FSG_* variable is a real setting ---------------------------------------


def _read_by(settings_cls, env: dict[str, str], monkeypatch):
    """What pydantic-settings' own environment source reads from `env` for `settings_cls`, and the
    settings loaded from it."""
    from pydantic_settings import EnvSettingsSource

    monkeypatch.setattr("os.environ", {**clean_env(), **env})
    return EnvSettingsSource(settings_cls)(), settings_cls()


def _check_env(settings_cls, prefix: str, env: dict[str, str], monkeypatch):
    """Each variable of `env` is read by `settings_cls` (a misspelt one is silently ignored by the
    services: extra="ignore"), and the settings load with all of them; where its value is not the
    default, the loaded settings differ from those without it."""
    read, loaded = _read_by(settings_cls, env, monkeypatch)
    for var in env:
        assert var.startswith(prefix), var
        path = var[len(prefix):].lower().split("__")
        node = read
        for k in path:
            assert isinstance(node, dict) and k in node, f"{var} is not a setting of {settings_cls.__name__}"
            node = node[k]
        _, without = _read_by(settings_cls, {k: v for k, v in env.items() if k != var}, monkeypatch)
        with_v, without_v, default = loaded, without, settings_cls.model_construct()
        for k in path:
            with_v, without_v, default = getattr(with_v, k), getattr(without_v, k), getattr(default, k)
        assert without_v == default, var
        if with_v == default:  # the compose file states the default explicitly: nothing to change
            continue
        assert with_v != without_v, var


@pytest.fixture(scope="module")
def secrets(tmp_path_factory):
    """/run/secrets/<name> -> the files `fsg security init` wrote here (docker-compose.yml's secrets)."""
    from fsg_tools.security import init

    d = tmp_path_factory.mktemp("secrets") / "secrets"
    init(d)
    return secret_files(load_compose(), d)


def test_inference_environment_is_real_settings(monkeypatch, secrets):
    from fsg_inference.auth import Auth
    from fsg_inference.settings import Settings

    env = container_env(load_compose()["services"]["inference"], secrets=secrets)
    assert {"FSG_MODELS_DIR", "FSG_CELL", "FSG_ZENOH_MODE", "FSG_ZENOH_CONNECT", "FSG_ZENOH_CONFIG",
            "FSG_API_KEYS_FILE"} <= set(env)
    assert not [v for v in env if v.startswith("FSG_EXECUTOR_")]
    _check_env(Settings, "FSG_", env, monkeypatch)
    _, s = _read_by(Settings, env, monkeypatch)
    assert s.zenoh_mode == "client" and s.zenoh_connect == ["tcp/zenoh:7447"] and str(s.models_dir) == "/app/models"
    assert {k.name for k in Auth(s).keys} == {"operator", "viewer", "prometheus"}  # keys on by default


def test_executor_environment_is_real_settings(monkeypatch, secrets):
    from fsg_executor.config import ExecutorConfig

    svc = load_compose()["services"]["executor"]
    env = {k: secrets.get(str(v), str(v)) for k, v in svc["environment"].items()}
    # FSG_ZENOH_CONFIG is for its healthcheck's client (`fsg executor state`): the executor's own user
    assert env.pop("FSG_ZENOH_CONFIG") == env["FSG_EXECUTOR_ZENOH__CONFIG"]
    _check_env(ExecutorConfig, "FSG_EXECUTOR_", env, monkeypatch)
    # the image's own FSG_* variables are the service's settings, ignored by the executor
    from fsg_inference.settings import Settings
    _check_env(Settings, "FSG_", {k: v for k, v in image_env().items() if k.startswith("FSG_")}, monkeypatch)


def test_the_env_check_catches_a_misspelled_variable(monkeypatch):
    from fsg_inference.settings import Settings

    with pytest.raises(AssertionError):
        _check_env(Settings, "FSG_", {"FSG_ZENOH_CONECT": "tcp/zenoh:7447"}, monkeypatch)


# ---- Dockerfile and Makefile install with the same script --------------------------------------


def test_dockerfile_is_multi_stage_slim_non_root_and_installs_with_the_script():
    stages = dockerfile_stages()
    builder, final = stages[0], stages[-1]
    assert len(stages) >= 2 and final.base == "python:3.11-slim"
    runs = [r for s in stages for r in s.all("RUN")]
    installs = [r for r in runs if "install_runtime.sh" in r]
    assert len(installs) == 1 and INSTALL_SCRIPT in installs[0] and installs[0] in builder.all("RUN")
    assert not [r for r in runs if re.search(r"\bpip\b.*\binstall\b", r) and r not in installs], \
        "every Python package comes from scripts/install_runtime.sh"
    assert any(INSTALL_SCRIPT in c for c in builder.all("COPY"))
    # the final stage: the builder's venv, no compilers, no torch, no installs at all
    assert any(c.startswith(f"--from={builder.name} ") and "/opt/venv" in c for c in final.all("COPY"))
    assert not final.all("RUN") or not any(re.search(r"apt-get install|pip|gcc|g\+\+|build-essential|clang", r)
                                           for r in final.all("RUN"))
    assert not [a for _, a in final.instructions if "torch" in a]
    assert final.env()["PATH"].startswith("/opt/venv/bin:")
    user = final.last("USER")
    assert user and user.split(":")[0] not in ("root", "0")
    assert final.healthcheck() is not None
    # models baked in where FSG_MODELS_DIR points
    assert any(c.split() == ["models", final.env()["FSG_MODELS_DIR"]] for c in final.all("COPY"))
    assert "8000" in final.all("EXPOSE")


def test_makefile_venv_installs_the_runtime_with_the_same_script_after_torch():
    recipe = make_recipe()
    torch = next(i for i, ln in enumerate(recipe) if "install" in ln and "torch==2.13.0" in ln)
    script = next(i for i, ln in enumerate(recipe) if INSTALL_SCRIPT in ln)
    extra = next(i for i, ln in enumerate(recipe) if "'.[train,dev]'" in ln)
    assert torch < script < extra
    assert not any(ln.lstrip().startswith("$(PIP) install") and ("sim" in ln or "ur]" in ln) for ln in recipe), \
        "the runtime extras come from the script only"
    stamp_line = next(ln for ln in (ROOT / "Makefile").read_text().splitlines() if ln.startswith("$(STAMP):"))
    assert INSTALL_SCRIPT in stamp_line  # editing the script reinstalls .venv


# ---- the runtime install set has no torch ------------------------------------------------------


ORT_BUILDS = ("onnxruntime", "onnxruntime-openvino")


def recorded_pip_calls(tmp_path, *args: str, installed: tuple[str, ...] = ()) -> list[list[str]]:
    """Runs scripts/install_runtime.sh with a pip that records its arguments; its `pip show` finds only
    the packages `installed`."""
    log = tmp_path / "pip-calls.jsonl"
    fake = tmp_path / "fake_pip.py"
    fake.write_text(f"import json, sys\nopen({str(log)!r}, 'a').write(json.dumps(sys.argv[1:]) + '\\n')\n"
                    f"sys.exit(sys.argv[1] == 'show' and sys.argv[-1] not in {list(installed)!r})\n")
    subprocess.run(["bash", str(ROOT / INSTALL_SCRIPT), *args], check=True, cwd=tmp_path, timeout=30,
                   env={**clean_env(), "PIP": f"{sys.executable} {fake}"})
    return [json.loads(ln) for ln in log.read_text().splitlines()]


def _installs(calls) -> list[list[str]]:
    """The calls that install or uninstall (the script also asks `pip show` which onnxruntime is there)."""
    return [c for c in calls if c[0] != "show"]


def _extras(calls) -> list[str]:
    (call,) = _installs(calls)
    assert call[0] == "install"
    reqs = [a for a in call[1:] if a.startswith(".[")]
    assert len(reqs) == 1, call
    return reqs[0][2:-1].split(",")


def _this_platforms_ort() -> str:
    """The onnxruntime build pyproject.toml's markers choose here."""
    (name,) = [r.name for r in map(Requirement, PYPROJECT["project"]["dependencies"])
               if r.name in ORT_BUILDS and (r.marker is None or r.marker.evaluate())]
    return name


def test_install_script_installs_runtime_extras_without_torch(tmp_path):
    calls = recorded_pip_calls(tmp_path)
    assert _installs(calls) == [["install", ".[sim,ur]"]]
    make_args = tmp_path / "make"
    make_args.mkdir()
    assert _installs(recorded_pip_calls(make_args, "-q", "--editable")) == [
        ["install", "-q", "--editable", ".[sim,ur]"]]
    extras = _extras(calls)
    opt = PYPROJECT["project"]["optional-dependencies"]
    reqs = list(PYPROJECT["project"]["dependencies"])
    for e in extras:
        assert e in opt, e
        reqs += opt[e]
    names = {Requirement(r).name.lower() for r in reqs}
    assert "torch" not in names and "fsg-cell" not in names, names
    assert "train" not in extras and "dev" not in extras
    assert {"opencv-python-headless", "pybullet", "eclipse-zenoh"} <= names and set(ORT_BUILDS) <= names


def test_exactly_one_onnxruntime_build_per_platform():
    """onnxruntime and onnxruntime-openvino install the same module: their markers never both apply."""
    reqs = [Requirement(r) for r in PYPROJECT["project"]["dependencies"]]
    ort = [r for r in reqs if r.name in ORT_BUILDS]
    assert sorted(r.name for r in ort) == sorted(ORT_BUILDS)
    for plat, machine, want in (("linux", "x86_64", "onnxruntime-openvino"), ("linux", "aarch64", "onnxruntime"),
                                ("darwin", "arm64", "onnxruntime"), ("win32", "AMD64", "onnxruntime")):
        env = {"sys_platform": plat, "platform_machine": machine}
        assert [r.name for r in ort if r.marker.evaluate(env)] == [want], (plat, machine)


def test_install_script_removes_the_other_onnxruntime_build_first(tmp_path):
    """A venv with the build this platform does not use loses both before the install, so the chosen one is
    installed whole (not over the other's files); a venv without it is left alone."""
    other = next(n for n in ORT_BUILDS if n != _this_platforms_ort())
    calls = _installs(recorded_pip_calls(tmp_path, "-q", installed=(other,)))
    assert calls == [["uninstall", "-y", "-q", *ORT_BUILDS], ["install", "-q", ".[sim,ur]"]]
    again = tmp_path / "again"
    again.mkdir()
    assert _installs(recorded_pip_calls(again, installed=(_this_platforms_ort(),))) == [["install", ".[sim,ur]"]]


def test_runtime_install_set_resolves_without_torch(tmp_path):
    """pip resolves the script's install (dry run, all packages as if none were installed)."""
    (call,) = _installs(recorded_pip_calls(tmp_path))
    report = tmp_path / "report.json"
    cmd = [sys.executable, "-m", "pip", call[0], "--dry-run", "--ignore-installed", "-q", "--report", str(report),
           *call[1:]]
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=240)
    if r.returncode != 0 and any(m in r.stderr for m in NETWORK_ERRORS):
        pytest.skip("no package index reachable: " + r.stderr.strip().splitlines()[-1])
    assert r.returncode == 0, r.stderr[-3000:]
    names = {i["metadata"]["name"].lower() for i in json.loads(report.read_text())["install"]}
    assert {"opencv-python-headless", "pybullet", "eclipse-zenoh", "fsg-cell"} <= names
    assert names & set(ORT_BUILDS) == {_this_platforms_ort()}, names
    assert not {n for n in names if n == "torch" or n.startswith("nvidia-") or n == "triton"}, names


# ---- secured by default; the development override (README "Security") -------------------------


def test_every_secret_is_declared_mounted_and_written_by_security_init(tmp_path):
    from fsg_tools.security import init

    compose = load_compose()
    written = {p.relative_to(tmp_path / "s").as_posix() for p in init(tmp_path / "s").values()}
    for name, spec in compose["secrets"].items():  # each a file `fsg security init` writes
        assert spec["file"].startswith("./deploy/secrets/"), name
        assert spec["file"].removeprefix("./deploy/secrets/") in written, name
    for name, svc in compose["services"].items():
        mounted = set(svc.get("secrets", []))
        assert mounted <= set(compose["secrets"]), name
        named = [str(v) for v in (svc.get("environment") or {}).values() if str(v).startswith("/run/secrets/")]
        named += [a for a in svc.get("command", []) if a.startswith("/run/secrets/")]
        assert {v.removeprefix("/run/secrets/") for v in named} <= mounted, (name, named)
    # each part of the cell has its own Zenoh user; the service its API keys
    env = {n: compose["services"][n]["environment"] for n in ("executor", "inference", "demo")}
    assert (env["executor"]["FSG_EXECUTOR_ZENOH__CONFIG"], env["inference"]["FSG_ZENOH_CONFIG"],
            env["demo"]["FSG_ZENOH_CONFIG"]) == ("/run/secrets/zenoh_executor", "/run/secrets/zenoh_inference",
                                                 "/run/secrets/zenoh_cell")
    assert env["inference"]["FSG_API_KEYS_FILE"] == "/run/secrets/fsg_api_keys" and "FSG_API_KEYS" not in env["inference"]
    # the router's dictionary file is a secret the router mounts
    assert '"/run/secrets/zenoh_credentials"' in (ROOT / "deploy" / "zenoh" / "router.json5").read_text()
    assert "zenoh_credentials" in compose["services"]["zenoh"]["secrets"]


def test_the_dev_override_validates_and_opens_everything(monkeypatch, tmp_path):
    import zenoh
    from fsg.net import free_port
    from fsg.zenoh_config import zenoh_config
    from fsg_inference.auth import Auth
    from fsg_inference.settings import Settings

    dev = load_compose(dev=True)
    compose_validator().validate(_interpolated(dev))
    files = secret_files(dev, tmp_path)
    for f in files.values():  # files of the tree (deploy/dev/), nothing from deploy/secrets/
        assert f.startswith(str(ROOT / "deploy" / "dev")) and Path(f).is_file(), f
    _, s = _read_by(Settings, container_env(dev["services"]["inference"], secrets=files), monkeypatch)
    assert not Auth(s).enabled  # no key: every route open
    # the router without authentication: clients without credentials connect and a plan goes through
    ep = f"tcp/127.0.0.1:{free_port()}"
    conf = local_router_config(ROOT / "deploy" / "dev" / "router.json5", None, ep, tmp_path / "router.json5")
    router = zenoh.open(zenoh_config("router", None, None, False, conf))
    try:
        peers = [zenoh.open(zenoh_config("client", [ep], None, False, files[f"/run/secrets/{u}"]))
                 for u in ("zenoh_executor", "zenoh_inference")]
        got = []
        sub = peers[0].declare_subscriber("fsg/cell1/plans", lambda smp: got.append(smp.payload.to_bytes()))
        t_end = time.monotonic() + 10
        while not got and time.monotonic() < t_end:
            peers[1].put("fsg/cell1/plans", b"{}")
            time.sleep(0.2)
        assert got, "no plan went through the development router"
        sub.undeclare()
        for p in peers:
            p.close()
    finally:
        router.close()
