"""The service's one middleware: request id, API key, in-flight gauge, request metrics and one
JSON access-log line per request (plain ASGI, so it also sees what the routes never reach)."""

from __future__ import annotations

import logging
import re
import time
import uuid

from fastapi.responses import JSONResponse

from .logs import request_id_var
from .state import ServiceState

log = logging.getLogger("fsg_inference")
_ID = re.compile(r"^[A-Za-z0-9_.\-]{1,128}$")
# never need a key (fsg_inference.auth decides /healthz, /readyz, /metrics and the docs first)
OPEN_PATHS = {"/healthz", "/readyz", "/ui", "/ui/"}
# static files of the docs and the operator's page (no cell data; the page's /ui/api needs the key)
OPEN_PREFIXES = ("/docs/static/", "/ui/static/")
KNOWN_ROUTES = {"/grasp", "/v1/grasp", "/healthz", "/readyz", "/metrics", "/v1/models", "/openapi.json", "/docs"}
class ServiceMiddleware:
    """Request id, API key, in-flight gauge, request metrics and one JSON access-log line."""

    def __init__(self, app, state: ServiceState):
        self.app = app
        self.state = state

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        st = self.state
        headers = dict(scope.get("headers") or [])
        rid = headers.get(b"x-request-id", b"").decode("latin-1")
        if not _ID.match(rid):
            rid = uuid.uuid4().hex
        scope.setdefault("state", {})["request_id"] = rid
        token = request_id_var.set(rid)
        path = scope.get("path", "")
        route = path if path in KNOWN_ROUTES else "other"
        status = {"code": 500}
        t0 = time.perf_counter()

        async def send_wrapper(message):
            if message["type"] == "http.response.start":
                status["code"] = message["status"]
                message.setdefault("headers", [])
                message["headers"] = list(message["headers"]) + [(b"x-request-id", rid.encode())]
            await send(message)

        st.metrics.in_flight.inc()
        try:
            err = st.auth.check(path, scope.get("query_string", b""), headers,
                                path in OPEN_PATHS or path.startswith(OPEN_PREFIXES))
            if err is not None:  # 401 no / wrong key, 403 the key lacks the route's scope (fsg_inference.auth)
                resp = JSONResponse(err.body(), status_code=err.status, headers=err.headers)
                return await resp(scope, receive, send_wrapper)
            await self.app(scope, receive, send_wrapper)
        finally:
            dt = time.perf_counter() - t0
            st.metrics.in_flight.dec()
            st.metrics.requests.labels(route, scope.get("method", ""), str(status["code"])).inc()
            st.metrics.request_seconds.labels(route).observe(dt)
            if route != "/metrics":
                log.info("request", extra={"method": scope.get("method"), "path": path, "status": status["code"],
                                           "duration_ms": round(dt * 1e3, 2)})
            request_id_var.reset(token)
