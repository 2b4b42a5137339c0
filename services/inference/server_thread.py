"""The service's ASGI app under a real uvicorn server in a background thread, on a loopback port.

The one in-process server of the project: the simulated cell of the benchmarks (fsg_tools.sim_cell)
and the service's tests use it; production runs `fsg serve` (uvicorn in the foreground). See
docs/architecture.md.
"""

from __future__ import annotations

import threading
import time

from fsg.net import free_port, wait_http


class ServerThread:
    """uvicorn serving `app` on http://host:port (port: a free one if None) in a daemon thread."""

    def __init__(self, app, host: str = "127.0.0.1", port: int | None = None):
        import uvicorn

        self.app = app
        self.port = port or free_port(host)
        self.url = f"http://{host}:{self.port}"
        config = uvicorn.Config(app, host=host, port=self.port, log_level="warning", lifespan="on",
                                timeout_graceful_shutdown=5)
        self.server = uvicorn.Server(config)
        self.thread = threading.Thread(target=self.server.run, name=f"uvicorn-{self.port}", daemon=True)

    def start(self, wait_ready: bool = True, timeout: float = 120.0) -> ServerThread:
        """Start serving; with `wait_ready`, return once GET /readyz answers 200 (models loaded and
        warm). RuntimeError if uvicorn did not start or the service is not ready after `timeout` s."""
        self.thread.start()
        t0 = time.monotonic()
        while not self.server.started:
            if time.monotonic() - t0 > timeout or not self.thread.is_alive():
                raise RuntimeError("uvicorn did not start")
            time.sleep(0.02)
        if wait_ready:
            wait_http(self.url + "/readyz", max(1.0, timeout - (time.monotonic() - t0)), interval=0.05)
        return self

    def stop(self, timeout: float = 20.0) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=timeout)
