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
    """uvicorn serving `app` on http://host:port (port: a free one if None) in a daemon thread, with
    the connection limits of the app's settings (fsg_inference.serving) as `fsg serve` has them."""

    def __init__(self, app, host: str = "127.0.0.1", port: int | None = None):
        import uvicorn

        from .serving import uvicorn_options

        self.app = app
        self.port = port or free_port(host)
        settings = getattr(getattr(app.state, "fsg", None), "settings", None)
        opts = uvicorn_options(settings) if settings else {}
        self.url = f"{'https' if 'ssl_certfile' in opts else 'http'}://{host}:{self.port}"
        config = uvicorn.Config(app, host=host, port=self.port, log_level="warning", lifespan="on",
                                timeout_graceful_shutdown=5, **opts)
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
            # our own loopback server: its readiness, not its certificate, is waited for here
            wait_http(self.url + "/readyz", max(1.0, timeout - (time.monotonic() - t0)), interval=0.05,
                      verify=not self.url.startswith("https:"))
        return self

    def stop(self, timeout: float = 20.0) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=timeout)
