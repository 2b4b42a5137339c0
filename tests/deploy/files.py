"""Readers of the container files (Dockerfile, docker-compose.yml, Makefile) for the deploy tests:
no Docker engine runs here, so the tests read these files and run what they name."""

from __future__ import annotations

import json
import os
import re
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
DOCKERFILE = ROOT / "Dockerfile"
COMPOSE = ROOT / "docker-compose.yml"
DEV_OVERRIDE = ROOT / "deploy" / "docker-compose.dev.yml"  # the development override: no credentials
SECRETS_DIR = "./deploy/secrets/"  # where docker-compose.yml's secret files lie (fsg security init)
MAKEFILE = ROOT / "Makefile"
INSTALL_SCRIPT = "scripts/install_runtime.sh"
IMAGE = "fsg-cell:latest"  # the tag docker-compose.yml gives the image built from our Dockerfile


def load_compose(dev: bool = False) -> dict:
    """docker-compose.yml; `dev`: with deploy/docker-compose.dev.yml merged over it as compose does
    (it only replaces the files of top-level secrets)."""
    compose = yaml.safe_load(COMPOSE.read_text())
    if dev:
        over = yaml.safe_load(DEV_OVERRIDE.read_text())
        assert set(over) == {"secrets"}, "the dev override is expected to swap secret files only"
        for name, spec in over["secrets"].items():
            compose["secrets"][name].update(spec)
    return compose


def secret_files(compose: dict, secrets_dir: Path) -> dict[str, str]:
    """`/run/secrets/<name>` (where a container finds a secret) -> the file on this machine: those of
    deploy/secrets/ in `secrets_dir` (where the test ran `fsg security init`), others in the tree."""
    out = {}
    for name, spec in compose["secrets"].items():
        f = spec["file"]
        out[f"/run/secrets/{name}"] = (str(secrets_dir / f.removeprefix(SECRETS_DIR)) if f.startswith(SECRETS_DIR)
                                       else str((ROOT / f).resolve()))
    return out


def read_dotenv(path: Path) -> dict[str, str]:
    """KEY=VALUE lines of a .env file (quotes around a value dropped), as compose reads them."""
    out = {}
    for line in path.read_text().splitlines():
        if line.strip() and not line.lstrip().startswith("#"):
            k, _, v = line.partition("=")
            out[k.strip()] = v.strip().strip("'\"")
    return out


def local_router_config(router_json5: Path, credentials: Path | None, endpoint: str, out: Path) -> Path:
    """A router config (the container's /run/secrets/zenoh_router) for an in-process router on this
    machine: its listen endpoint and its dictionary file mapped here."""
    text = router_json5.read_text()
    assert '"tcp/0.0.0.0:7447"' in text, router_json5
    text = text.replace('"tcp/0.0.0.0:7447"', json.dumps(endpoint))
    if credentials is not None:
        text = text.replace('"/run/secrets/zenoh_credentials"', json.dumps(str(credentials)))
    out.write_text(text)
    return out


_VAR = re.compile(r"\$\{(\w+)(?::?-([^}]*))?\}")


def interpolate(value: str, env: dict[str, str] | None = None) -> str:
    """Compose's `${VAR}` / `${VAR:-default}` interpolation (the subset used in docker-compose.yml)."""
    env = {} if env is None else env
    return _VAR.sub(lambda m: env.get(m.group(1)) or (m.group(2) or ""), value)


def our_services(compose: dict) -> dict[str, dict]:
    """The compose services that run the image built from our Dockerfile."""
    return {n: s for n, s in compose["services"].items() if s.get("image") == IMAGE or "build" in s}


@dataclass
class Stage:
    name: str
    base: str
    instructions: list[tuple[str, str]] = field(default_factory=list)  # (INSTRUCTION, arguments)

    def all(self, instr: str) -> list[str]:
        return [a for i, a in self.instructions if i == instr]

    def last(self, instr: str) -> str | None:
        found = self.all(instr)
        return found[-1] if found else None

    def env(self) -> dict[str, str]:
        out: dict[str, str] = {}
        for args in self.all("ENV"):
            for kv in shlex.split(args):
                k, _, v = kv.partition("=")
                out[k] = v
        return out

    def healthcheck(self) -> list[str] | None:
        hc = self.last("HEALTHCHECK")
        if hc is None:
            return None
        _, _, cmd = hc.partition("CMD ")
        return json.loads(cmd)  # exec form

    def cmd(self) -> list[str]:
        return json.loads(self.last("CMD"))


def dockerfile_stages(text: str | None = None) -> list[Stage]:
    """The Dockerfile's stages with their instructions (line continuations joined, comments dropped)."""
    text = DOCKERFILE.read_text() if text is None else text
    logical, buf = [], ""
    for raw in text.splitlines():
        s = raw.strip()
        if not s or s.startswith("#"):
            continue  # Docker drops comment lines, also inside a continued instruction
        if s.endswith("\\"):
            buf += s[:-1].rstrip() + " "
            continue
        logical.append(buf + s)
        buf = ""
    stages: list[Stage] = []
    for line in logical:
        instr, _, args = line.partition(" ")
        instr, args = instr.upper(), args.strip()
        if instr == "FROM":
            parts = args.split()
            base = [p for p in parts if not p.startswith("--")][0]
            name = parts[-1] if len(parts) >= 3 and parts[-2].upper() == "AS" else str(len(stages))
            stages.append(Stage(name, base))
        elif stages:
            stages[-1].instructions.append((instr, args))
    return stages


def make_recipe(target: str = "$(STAMP)") -> list[str]:
    """The recipe lines of a Makefile rule."""
    lines = MAKEFILE.read_text().splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(target + ":"))
    out = []
    for ln in lines[start + 1:]:
        if not ln.startswith("\t"):
            break
        out.append(ln[1:])
    return out


def image_env() -> dict[str, str]:
    """The environment the final stage of the Dockerfile sets (ENV)."""
    return dockerfile_stages()[-1].env()


def container_env(service: dict, dotenv: dict[str, str] | None = None,
                  secrets: dict[str, str] | None = None) -> dict[str, str]:
    """FSG_* environment of a compose service of our image: the image's ENV, then the service's
    (compose's ${VAR:-default} with the variables of `dotenv`, none by default); `secrets`
    (secret_files) maps /run/secrets/<name> values to files on this machine."""
    env = {k: v for k, v in image_env().items() if k.startswith("FSG_")}
    svc = service.get("environment") or {}
    if isinstance(svc, list):
        svc = dict(item.split("=", 1) for item in svc)
    env.update({k: interpolate(str(v), dotenv) for k, v in svc.items()})
    if secrets:
        env = {k: secrets.get(v, v) for k, v in env.items()}
    return env


def clean_env() -> dict[str, str]:
    """This process's environment without FSG_* variables (so only the container's apply)."""
    return {k: v for k, v in os.environ.items() if not k.startswith("FSG_")}


# pip's messages when no package index can be reached (the tests that resolve or install then skip)
NETWORK_ERRORS = ("NewConnectionError", "Temporary failure in name resolution", "Network is unreachable",
                  "Max retries exceeded", "ConnectTimeout", "ProxyError")
