"""Loopback networking helper shared by the services' tools, the benchmarks and the tests."""

from __future__ import annotations

import socket
import time


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free on `host` right now (the OS picks it)."""
    with socket.socket() as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def wait_http(url: str, timeout: float = 120.0, interval: float = 0.1, proc=None, verify=True) -> None:
    """Poll GET `url` until it answers 200. RuntimeError after `timeout` s, or as soon as `proc`
    (a subprocess.Popen serving it, optional) has exited. `verify`: httpx's (a CA file for HTTPS)."""
    import httpx

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and proc.poll() is not None:
            raise RuntimeError(f"{url}: the serving process exited with {proc.returncode}")
        try:
            if httpx.get(url, timeout=2.0, verify=verify).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(interval)
    raise RuntimeError(f"{url} not ready after {timeout:.0f} s")
