"""HTTPS (issue 16): `fsg serve` with the certificate `fsg security init` makes; a client that
verifies with the cell's CA is served, one that trusts only the system's CAs or another cell's CA
is refused in the handshake, and plain HTTP on the port gets nothing. Real `fsg serve` processes
on loopback."""

from __future__ import annotations

import os
import socket
import ssl
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from fsg.net import free_port, wait_http
from fsg_tools.security import init

from .helpers import files_for

FSG = Path(sys.executable).with_name("fsg")


@pytest.fixture(scope="module")
def tls_cell(models_dir, tmp_path_factory):
    tmp = tmp_path_factory.mktemp("tls")
    files = init(tmp / "secrets", tls_names=["fsg-cell.test"])
    other = init(tmp / "other")  # another cell's CA
    port = free_port()
    env = {**os.environ, "FSG_TLS_CERTFILE": str(files["tls_cert"]), "FSG_TLS_KEYFILE": str(files["tls_key"]),
           "FSG_INTRA_OP_THREADS": "1", "FSG_WARMUP_RUNS": "1", "FSG_LOG_LEVEL": "WARNING"}
    proc = subprocess.Popen([str(FSG), "serve", "--port", str(port), "--models", str(models_dir), "--model", "fsg",
                             "--no-execute"], env=env)
    url = f"https://127.0.0.1:{port}"
    try:
        wait_http(url + "/readyz", 120, proc=proc, verify=str(files["tls_ca"]))
        yield {"url": url, "port": port, "ca": files["tls_ca"], "other_ca": other["tls_ca"]}
    finally:
        proc.terminate()
        proc.wait(timeout=30)


def test_a_client_verifying_with_the_cells_ca_is_served(tls_cell, scene):
    with httpx.Client(base_url=tls_cell["url"], verify=str(tls_cell["ca"]), timeout=60) as c:
        assert c.get("/healthz").status_code == 200
        r = c.post("/grasp", files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"]))
        assert r.status_code == 200, r.text
        assert r.json()["grasps"]
    # the certificate names localhost too (a client on the host)
    r = httpx.get(f"https://localhost:{tls_cell['port']}/healthz", verify=str(tls_cell["ca"]), timeout=30)
    assert r.status_code == 200


@pytest.mark.parametrize("trust", ["system", "other_ca"])
def test_a_client_without_the_cells_ca_is_refused(tls_cell, trust):
    verify = True if trust == "system" else str(tls_cell[trust])
    with pytest.raises(httpx.ConnectError, match="CERTIFICATE_VERIFY_FAILED"):
        httpx.get(tls_cell["url"] + "/healthz", verify=verify, timeout=30)


def test_a_name_not_on_the_certificate_is_refused(tls_cell):
    ctx = ssl.create_default_context(cafile=str(tls_cell["ca"]))
    with pytest.raises(ssl.SSLCertVerificationError, match="mismatch|doesn't match"):
        with socket.create_connection(("127.0.0.1", tls_cell["port"]), timeout=30) as raw:
            ctx.wrap_socket(raw, server_hostname="not-the-cell.test")


def test_plain_http_on_the_https_port_gets_no_answer(tls_cell):
    with pytest.raises(httpx.HTTPError):
        httpx.get(f"http://127.0.0.1:{tls_cell['port']}/healthz", timeout=30)


def test_a_certificate_without_its_key_is_a_named_error(tls_cell, models_dir):
    env = {**os.environ, "FSG_TLS_CERTFILE": str(tls_cell["ca"])}
    env.pop("FSG_TLS_KEYFILE", None)
    r = subprocess.run([str(FSG), "serve", "--models", str(models_dir), "--no-execute"], env=env,
                       capture_output=True, text=True, timeout=120)
    assert r.returncode != 0 and "FSG_TLS_CERTFILE, FSG_TLS_KEYFILE: give both or neither" in r.stderr, r.stderr
