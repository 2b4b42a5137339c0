"""FastAPI application: POST /grasp (+ /v1/grasp), /healthz, /readyz, /metrics, /v1/models.

`create_app(settings=None)` builds an independent app (own metrics registry, model registry,
worker pool: fsg_inference.state); uvicorn: `uvicorn --factory fsg_inference.app:create_app`.
Models load and warm up in a background thread at start-up (/readyz turns 200 when done). The CPU
work of a request runs in a bounded worker pool so the event loop stays free; at most
`workers + queue_size` requests are admitted, the next get 503 with Retry-After. Every error is
`{"error": {"code", "message", "field"}}` (fsg_inference.handlers).

The rooms (FastAPI's full-stack template's shape; docs/architecture.md): settings.py (the
configuration), state.py and deps.py (what handlers depend on), middleware.py, handlers.py,
routes/grasp.py, routes/ops.py, routes/docs.py (offline /docs, /redoc) and routes/ui.py (the
operator's page /ui); pipeline.py is the work of one request.
"""

from __future__ import annotations

from contextlib import asynccontextmanager

import fsg
from fastapi import FastAPI

from .handlers import add_exception_handlers
from .logs import setup_logging
from .middleware import ServiceMiddleware
from .routes import docs, grasp, ops, ui
from .settings import Settings
from .state import ServiceState


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings()
    setup_logging(settings.log_level, settings.log_json)
    state = ServiceState(settings)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        state.start()
        try:
            yield
        finally:
            ui.close(app)
            state.stop()

    app = FastAPI(title="FSG inference service", version=fsg.__version__, lifespan=lifespan,
                  docs_url=None, redoc_url=None,  # offline ones: routes/docs.py
                  description="Grasp detection for fuzzy-depth objects (FSG). Errors: "
                              '{"error": {"code", "message", "field"}}.')
    app.state.fsg = state
    app.add_middleware(ServiceMiddleware, state=state)
    add_exception_handlers(app)
    app.include_router(grasp.router(settings))
    app.include_router(ops.router)
    docs.install(app)
    ui.install(app)  # the operator's page /ui (routes/ui.py)
    return app
