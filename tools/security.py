"""A cell's credentials and configs for the secured deployment (README "Security"):

    fsg security init deploy/secrets [--cell cell1] [--force]
    (python -m fsg_tools.security init ... is the same command)

writes into DIR (files readable by their owner only; nothing here is committed, deploy/secrets/ is
ignored by git):

- `zenoh_credentials`: the router's user/password dictionary ("user:password" lines) for the
  users `inference`, `executor` and `cell` (random passwords);
- `zenoh_inference.json5`, `zenoh_executor.json5`, `zenoh_cell.json5`: each part's Zenoh config
  with its credentials (`FSG_ZENOH_CONFIG` / `FSG_EXECUTOR_ZENOH__CONFIG`);
- `router.json5`: deploy/zenoh/router.json5 for the cell (its access-control policy);
- `api_keys.json`: the service's keys, hashed (`FSG_API_KEYS_FILE`): `operator` (read, execute),
  `viewer` (read), `prometheus` (metrics);
- `api_keys.txt`: the plain keys, to hand out once; `.env`: `FSG_API_KEYS` (the hashes) and
  `FSG_DEMO_API_KEY` (the operator's key, for the compose demo); copy it next to docker-compose.yml.
"""

from __future__ import annotations

import argparse
import json
import os
import secrets
import sys
from pathlib import Path

from fsg import keys

ROOT = Path(__file__).resolve().parents[1]
ROUTER_TEMPLATE = ROOT / "deploy" / "zenoh" / "router.json5"
ZENOH_USERS = ("inference", "executor", "cell")
API_KEYS = (("operator", ["read", "execute"]), ("viewer", ["read"]), ("prometheus", ["metrics"]))


def _write(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)


def init(out: Path, cell: str = keys.DEFAULT_CELL, force: bool = False) -> dict[str, Path]:
    """Write the files (see the module docstring); FileExistsError if DIR holds them and not `force`."""
    from fsg_inference.auth import new_entry

    keys.segment(cell, "cell")
    if not ROUTER_TEMPLATE.is_file():
        raise FileNotFoundError(f"{ROUTER_TEMPLATE}: the router template is missing (run from a checkout)")
    out.mkdir(parents=True, exist_ok=True)
    if (out / "zenoh_credentials").exists() and not force:
        raise FileExistsError(f"{out}: credentials exist already (--force replaces them)")
    written: dict[str, Path] = {}
    passwords = {u: secrets.token_urlsafe(24) for u in ZENOH_USERS}
    _write(out / "zenoh_credentials", "".join(f"{u}:{p}\n" for u, p in passwords.items()))
    written["zenoh_credentials"] = out / "zenoh_credentials"
    for u, p in passwords.items():
        f = out / f"zenoh_{u}.json5"
        _write(f, json.dumps({"transport": {"auth": {"usrpwd": {"user": u, "password": p}}}}, indent=2) + "\n")
        written[f"zenoh_{u}"] = f
    router = ROUTER_TEMPLATE.read_text().replace("fsg/cell1/", f"fsg/{cell}/")
    _write(out / "router.json5", router)
    written["router"] = out / "router.json5"
    entries, plain = [], {}
    for name, scopes in API_KEYS:
        key, entry = new_entry(name, scopes)
        entries.append(entry)
        plain[name] = key
    _write(out / "api_keys.json", json.dumps(entries, indent=2) + "\n")
    _write(out / "api_keys.txt", "".join(f"{n} {k}\n" for n, k in plain.items()))
    _write(out / ".env", f"FSG_API_KEYS='{json.dumps(entries, separators=(',', ':'))}'\n"
                         f"FSG_DEMO_API_KEY={plain['operator']}\n")
    written.update(api_keys=out / "api_keys.json", api_keys_txt=out / "api_keys.txt", env=out / ".env")
    return written


def register(sub) -> None:
    """`fsg security init DIR` (fsg.cli)."""
    p = sub.add_parser("security", help="a cell's credentials: Zenoh users, router ACL config, API keys")
    ss = p.add_subparsers(dest="security_command", metavar="ACTION")
    q = ss.add_parser("init", help="write a cell's Zenoh credentials, router config and API keys into DIR")
    q.add_argument("dir", type=Path)
    q.add_argument("--cell", default=keys.DEFAULT_CELL)
    q.add_argument("--force", action="store_true", help="replace existing credentials")
    q.set_defaults(func=run_init)
    p.set_defaults(func=lambda args: p.print_help() or 2)


def run_init(args) -> int:
    try:
        keys.segment(args.cell, "--cell")
    except ValueError as exc:
        print(f"fsg security init: {exc}", file=sys.stderr)
        return 2
    try:
        written = init(args.dir, args.cell, args.force)
    except (FileExistsError, FileNotFoundError, ValueError) as exc:
        print(f"fsg security init: {exc}", file=sys.stderr)
        return 1
    for name, path in written.items():
        print(f"{name}: {path}")
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fsg_tools.security", description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="command", required=True)
    register(sub)
    args = ap.parse_args(["security", *(sys.argv[1:] if argv is None else argv)])
    return int(args.func(args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
