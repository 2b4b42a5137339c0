"""The Kubernetes manifests of deploy/k8s (README "Many cells and replicas"): every object
validates against the Kubernetes JSON schemas shipped by the `kubernetes-validate` package (strict:
an unknown field fails too), a broken one fails, and what the schemas cannot see holds: probes on
/readyz and /healthz of the served port, selectors that match, one executor StatefulSet per cell
with its journal volume and governing Service, commands the fsg parser takes, FSG_* variables that
are real settings, the router as docker-compose.yml runs it."""

from __future__ import annotations

import copy

import pytest
import yaml

from .files import ROOT, interpolate, load_compose
from .test_container_files import _check_env, fsg_args, secrets  # noqa: F401 - secrets: a fixture

K8S = ROOT / "deploy" / "k8s"


def _docs() -> list[tuple[str, dict]]:
    out = []
    for p in sorted(K8S.glob("*.yaml")):
        out += [(p.name, d) for d in yaml.safe_load_all(p.read_text()) if d]
    return out


def _one(kind: str, name: str) -> dict:
    (d,) = [d for _, d in _docs() if d["kind"] == kind and d["metadata"]["name"] == name]
    return d


def _validate(doc: dict) -> None:
    """kubernetes_validate.utils.ValidationError unless `doc` is valid for the latest Kubernetes
    release the package has schemas of (strict: unknown fields are errors)."""
    kv = pytest.importorskip("kubernetes_validate", reason="the Kubernetes schemas come with the dev extra's "
                                                           "kubernetes-validate package (pip install -e '.[dev]')")
    from kubernetes_validate.utils import latest_version

    kv.validate(doc, latest_version(), strict=True)


def _env(container: dict) -> dict[str, str]:
    return {e["name"]: e["value"] for e in container.get("env", [])}


@pytest.mark.parametrize("name, doc", _docs(), ids=lambda v: v if isinstance(v, str) else v["kind"])
def test_every_manifest_validates_against_the_kubernetes_schemas(name, doc):
    _validate(doc)


@pytest.mark.parametrize("kind, name, path, value", [
    ("Deployment", "inference", ["spec", "replicas"], "two"),  # not an integer
    ("Deployment", "inference", ["spec", "template", "spec", "containers", 0, "readinessProbee"], {}),  # unknown
    ("StatefulSet", "executor-cell1", ["spec", "template", "spec", "containers"], None),  # required
    ("Service", "inference", ["spec", "ports", 0, "port"], "http"),  # a Service port is a number
])
def test_a_broken_manifest_fails(kind, name, path, value):
    pytest.importorskip("kubernetes_validate", reason="no kubernetes-validate (dev extra)")
    from kubernetes_validate.utils import ValidationError

    doc = copy.deepcopy(_one(kind, name))
    node = doc
    for k in path[:-1]:
        node = node[k]
    if value is None:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    with pytest.raises(ValidationError):
        _validate(doc)


def _matches(selector: dict, labels: dict) -> bool:
    return all(labels.get(k) == v for k, v in selector.items())


def test_services_select_their_pods_and_name_served_ports():
    docs = [d for _, d in _docs()]
    workloads = [d for d in docs if d["kind"] in ("Deployment", "StatefulSet")]
    for w in workloads:
        assert _matches(w["spec"]["selector"]["matchLabels"], w["spec"]["template"]["metadata"]["labels"])
    for svc in (d for d in docs if d["kind"] == "Service"):
        pods = [w for w in workloads if _matches(svc["spec"]["selector"], w["spec"]["template"]["metadata"]["labels"])]
        assert len(pods) == 1, svc["metadata"]["name"]
        names = {p["name"] for c in pods[0]["spec"]["template"]["spec"]["containers"] for p in c.get("ports", [])}
        for port in svc["spec"].get("ports", []):
            assert port["targetPort"] in names, (svc["metadata"]["name"], port)


def test_inference_replicas_probe_readyz_and_healthz_of_the_served_port(monkeypatch, secrets):  # noqa: F811
    from fsg_inference.settings import Settings

    dep = _one("Deployment", "inference")
    assert dep["spec"]["replicas"] >= 2
    (c,) = dep["spec"]["template"]["spec"]["containers"]
    (port,) = c["ports"]
    assert port["containerPort"] == 8000  # the image's CMD: fsg serve --port 8000
    assert c["readinessProbe"]["httpGet"] == {"path": "/readyz", "port": port["name"]}
    assert c["livenessProbe"]["httpGet"] == {"path": "/healthz", "port": port["name"]}
    env = _env(c)
    _check_env(Settings, "FSG_", {k: secrets.get(v, v) for k, v in env.items()}, monkeypatch)
    compose = load_compose()["services"]["inference"]["environment"]
    for k in ("FSG_CELL", "FSG_ZENOH_MODE", "FSG_ZENOH_CONNECT", "FSG_ZENOH_CONFIG", "FSG_API_KEYS_FILE"):
        assert env[k] == compose[k]
    assert "FSG_REPLICA_ID" not in env  # each pod its own default id (<pod name>-<pid>)


def test_one_executor_statefulset_per_cell_with_its_journal(monkeypatch, secrets):  # noqa: F811
    from fsg_executor.cli import _cmd_run, _cmd_state, build_config
    from fsg_executor.config import ExecutorConfig

    sets = [d for _, d in _docs() if d["kind"] == "StatefulSet"]
    cells = [_env(s["spec"]["template"]["spec"]["containers"][0])["FSG_EXECUTOR_CELL"] for s in sets]
    assert len(cells) == len(set(cells)) and "cell1" in cells
    for s in sets:
        cell = _env(s["spec"]["template"]["spec"]["containers"][0])["FSG_EXECUTOR_CELL"]
        assert s["spec"]["replicas"] == 1 and s["metadata"]["name"] == f"executor-{cell}"
        gov = _one("Service", s["spec"]["serviceName"])
        assert gov["spec"]["clusterIP"] == "None"
        (c,) = s["spec"]["template"]["spec"]["containers"]
        env = {k: secrets.get(v, v) for k, v in _env(c).items()}
        assert env.pop("FSG_ZENOH_CONFIG") == env["FSG_EXECUTOR_ZENOH__CONFIG"]  # the probes' client: its user
        _check_env(ExecutorConfig, "FSG_EXECUTOR_", env, monkeypatch)
        monkeypatch.setattr("os.environ", env)
        args = fsg_args(c["command"])
        assert args.func is _cmd_run
        cfg = build_config(args)
        (claim,) = s["spec"]["volumeClaimTemplates"]
        (mount,) = [m for m in c["volumeMounts"] if m["name"] == claim["metadata"]["name"]]
        assert str(cfg.journal_path).startswith(mount["mountPath"].rstrip("/") + "/")
        for probe in ("readinessProbe", "livenessProbe"):
            hc = fsg_args(c[probe]["exec"]["command"])
            assert hc.func is _cmd_state and (hc.cell, hc.mode, hc.connect) == (cell, "client", cfg.zenoh.connect)


def test_the_router_runs_as_in_compose():
    compose = load_compose()["services"]["zenoh"]
    (c,) = _one("Deployment", "zenoh")["spec"]["template"]["spec"]["containers"]
    assert c["args"] == compose["command"]
    assert c["image"] == interpolate(compose["image"])  # the release the compose file defaults to
    assert _one("Service", "zenoh")["spec"]["ports"][0]["port"] == 7447



def _pods():
    return [(d["metadata"]["name"], d["spec"]["template"]["spec"]) for _, d in _docs()
            if d["kind"] in ("Deployment", "StatefulSet")]


def test_every_secret_a_pod_names_is_mounted_from_the_cells_secret_of_compose_names():
    """As docker-compose.yml's: each /run/secrets/<name> a pod's environment or arguments name is
    an item <name> of the cell's Secret mounted at /run/secrets, <name> a secret of the compose file
    (a file `fsg security init` writes), and the Secret's documented `kubectl create secret` takes
    each from the compose file's own file."""
    import re

    compose_secrets = load_compose()["secrets"]
    secret_names = set()
    for name, spec in _pods():
        named = set()
        for c in spec["containers"]:
            vals = [e["value"] for e in c.get("env", [])] + c.get("args", []) + c.get("command", [])
            named |= {v.removeprefix("/run/secrets/") for v in vals if v.startswith("/run/secrets/")}
            mounts = {m["name"]: m for m in c.get("volumeMounts", [])}
            if named:
                assert mounts["secrets"]["mountPath"] == "/run/secrets" and mounts["secrets"]["readOnly"], name
        assert named, f"{name} names no credentials: the cell is secured by default"
        if "zenoh_router" in named:  # and what the router's config names (its credentials dictionary)
            named |= set(re.findall(r"/run/secrets/(\w+)", (ROOT / "deploy" / "zenoh" / "router.json5").read_text()))
        vol = next(v for v in spec["volumes"] if v["name"] == "secrets")["secret"]
        items = {i["key"]: i["path"] for i in vol["items"]}
        assert named == set(items) and all(k == p for k, p in items.items()), (name, named, items)
        assert set(items) <= set(compose_secrets), name
        secret_names.add(vol["secretName"])
    assert secret_names == {"fsg-cell1-secrets"}
    text = (K8S / "zenoh.yaml").read_text()
    made = dict(re.findall(r"--from-file=(\w+)=(\S+)", text))
    used = {i["key"] for _, spec in _pods() for v in spec["volumes"] if v["name"] == "secrets"
            for i in v["secret"]["items"]}
    assert set(made) == used
    for key, path in made.items():
        assert "./" + path == compose_secrets[key]["file"], key
