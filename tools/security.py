"""A cell's credentials and configs for the secured deployment (README "Security"):

    fsg security init deploy/secrets [--cell cell1] [--force] [--tls-name HOST ...] [--no-tls]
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
  `FSG_DEMO_API_KEY` (the operator's key, for the compose demo); copy it next to docker-compose.yml;
- `tls/ca.pem`, `tls/ca.key`: the cell's own certificate authority (ECDSA P-256, 10 years; keep the
  key offline once the certificates are made); `tls/service.pem`, `tls/service.key`: the service's
  HTTPS certificate signed by it (`FSG_TLS_CERTFILE`, `FSG_TLS_KEYFILE`) for localhost, 127.0.0.1,
  ::1, `inference` (the compose host name) and every `--tls-name`; clients verify with `tls/ca.pem`.
  Made with the `openssl` command; `--no-tls` skips them.
"""

from __future__ import annotations

import argparse
import ipaddress
import json
import os
import secrets
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from fsg import keys

ROOT = Path(__file__).resolve().parents[1]
ROUTER_TEMPLATE = ROOT / "deploy" / "zenoh" / "router.json5"
ZENOH_USERS = ("inference", "executor", "cell")
API_KEYS = (("operator", ["read", "execute"]), ("viewer", ["read"]), ("prometheus", ["metrics"]))
TLS_NAMES = ("localhost", "127.0.0.1", "::1", "inference")  # the service's certificate is valid for these


def _write(path: Path, text: str) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)


def _openssl(*args: str) -> None:
    r = subprocess.run(["openssl", *args], capture_output=True, text=True, umask=0o077, timeout=60)
    if r.returncode != 0:
        raise RuntimeError(f"openssl {args[0]} failed: {r.stderr.strip()[-400:]}")


def _alt_names(names) -> str:
    out = []
    for n in names:
        try:
            out.append(f"IP:{ipaddress.ip_address(n)}")
        except ValueError:
            out.append(f"DNS:{n}")
    return ",".join(out)


def write_tls(out: Path, cell: str, names=()) -> dict[str, Path]:
    """The cell's CA and the service's certificate for TLS_NAMES + `names` under out/tls (owner only)."""
    tls = out / "tls"
    tls.mkdir(mode=0o700, exist_ok=True)
    ca, ca_key, cert, key = tls / "ca.pem", tls / "ca.key", tls / "service.pem", tls / "service.key"
    ec = ("-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes")
    _openssl("req", "-x509", *ec, "-keyout", str(ca_key), "-out", str(ca), "-days", "3650",
             "-subj", f"/O=FSG cell/CN={cell} CA", "-addext", "basicConstraints=critical,CA:TRUE",
             "-addext", "keyUsage=critical,keyCertSign,cRLSign")
    with tempfile.TemporaryDirectory() as tmp:
        csr, ext = Path(tmp) / "service.csr", Path(tmp) / "ext.cnf"
        ext.write_text(f"basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\n"
                       f"extendedKeyUsage=serverAuth\nsubjectKeyIdentifier=hash\n"
                       f"authorityKeyIdentifier=keyid,issuer\n"
                       f"subjectAltName={_alt_names(dict.fromkeys([*TLS_NAMES, *names]))}\n")
        _openssl("req", *ec, "-keyout", str(key), "-out", str(csr), "-subj", f"/O=FSG cell/CN={cell} inference")
        _openssl("x509", "-req", "-in", str(csr), "-CA", str(ca), "-CAkey", str(ca_key), "-set_serial",
                 str(secrets.randbits(63)), "-days", "825", "-sha256", "-extfile", str(ext), "-out", str(cert))
    for f in (ca, ca_key, cert, key):
        f.chmod(0o600)
    return {"tls_ca": ca, "tls_ca_key": ca_key, "tls_cert": cert, "tls_key": key}


def init(out: Path, cell: str = keys.DEFAULT_CELL, force: bool = False, tls: bool = True,
         tls_names=()) -> dict[str, Path]:
    """Write the files (see the module docstring); FileExistsError if DIR holds them and not `force`."""
    from fsg_inference.auth import new_entry

    keys.segment(cell, "cell")
    for n in tls_names:
        if not n or any(c in n for c in ",/ \n") or n.startswith("-"):
            raise ValueError(f"--tls-name {n!r} is not a host name or an IP address")
    if not ROUTER_TEMPLATE.is_file():
        raise FileNotFoundError(f"{ROUTER_TEMPLATE}: the router template is missing (run from a checkout)")
    if tls and shutil.which("openssl") is None:
        raise FileNotFoundError("openssl: the command is not installed (the TLS certificates need it; --no-tls skips them)")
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
    if tls:
        written.update(write_tls(out, cell, tls_names))
    return written


def register(sub) -> None:
    """`fsg security init DIR` (fsg.cli)."""
    p = sub.add_parser("security", help="a cell's credentials: Zenoh users, router ACL config, API keys")
    ss = p.add_subparsers(dest="security_command", metavar="ACTION")
    q = ss.add_parser("init", help="write a cell's Zenoh credentials, router config and API keys into DIR")
    q.add_argument("dir", type=Path)
    q.add_argument("--cell", default=keys.DEFAULT_CELL)
    q.add_argument("--force", action="store_true", help="replace existing credentials")
    q.add_argument("--tls-name", action="append", default=[], metavar="HOST",
                   help="another DNS name or IP address for the service's HTTPS certificate (repeatable)")
    q.add_argument("--no-tls", action="store_true", help="no CA and no HTTPS certificate")
    q.set_defaults(func=run_init)
    p.set_defaults(func=lambda args: p.print_help() or 2)


def run_init(args) -> int:
    try:
        keys.segment(args.cell, "--cell")
    except ValueError as exc:
        print(f"fsg security init: {exc}", file=sys.stderr)
        return 2
    try:
        written = init(args.dir, args.cell, args.force, tls=not args.no_tls, tls_names=args.tls_name)
    except (FileExistsError, FileNotFoundError, ValueError, RuntimeError) as exc:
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
