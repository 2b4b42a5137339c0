"""GET /docs (Swagger UI) and /redoc (ReDoc) with their JavaScript and CSS served from the installed
`fastapi-offline` package under /docs/static (no CDN: most cells have no internet), and request /
response examples in the OpenAPI of POST /grasp: a real answer of the shipped fsg model on a
simulated frame, and one error body per status (fsg_inference/ui/openapi_examples.json).
"""

from __future__ import annotations

import json
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html, get_swagger_ui_oauth2_redirect_html
from fastapi.openapi.utils import get_openapi
from fastapi.staticfiles import StaticFiles

STATIC_PREFIX = "/docs/static"
EXAMPLES = Path(__file__).resolve().parents[1] / "ui" / "openapi_examples.json"


def asset_dir() -> Path:
    """The directory of swagger-ui-bundle.js, swagger-ui.css, redoc.standalone.js (fastapi-offline)."""
    import fastapi_offline

    return Path(fastapi_offline.__file__).resolve().parent / "static"


def add_examples(schema: dict, examples: dict) -> dict:
    """The examples put on POST /grasp and /v1/grasp: the 200 answer, each error status's body and
    the multipart request's camera part."""
    for path in ("/grasp", "/v1/grasp"):
        op = schema.get("paths", {}).get(path, {}).get("post")
        if not op:
            continue
        for status, resp in op.get("responses", {}).items():
            ex = examples["responses"].get(status)
            media = resp.get("content", {}).get("application/json")
            if ex is not None and media is not None:
                media["examples"] = ex
        mp = op.get("requestBody", {}).get("content", {}).get("multipart/form-data")
        if mp is not None:
            mp["encoding"].setdefault("camera", {})
            mp["schema"]["properties"]["camera"]["example"] = examples["camera"]
            op["description"] = examples["request_description"]
    err = schema.get("components", {}).get("schemas", {}).get("ErrorResponse")
    if err is not None:
        err["example"] = examples["responses"]["422"]["missing_part"]["value"]
    return schema


def install(app: FastAPI) -> None:
    """Offline /docs, /docs/oauth2-redirect and /redoc; the app must be built with docs_url=None,
    redoc_url=None. The OpenAPI document gets the examples (built once, as FastAPI does)."""
    app.mount(STATIC_PREFIX, StaticFiles(directory=asset_dir()), name="docs-static")
    examples = json.loads(EXAMPLES.read_text())

    def openapi() -> dict:
        if app.openapi_schema is None:
            app.openapi_schema = add_examples(
                get_openapi(title=app.title, version=app.version, description=app.description,
                            routes=app.routes), examples)
        return app.openapi_schema

    app.openapi = openapi

    @app.get("/docs", include_in_schema=False)
    async def swagger(request: Request):
        root = request.scope.get("root_path", "")
        return get_swagger_ui_html(openapi_url=f"{root}{app.openapi_url}", title=f"{app.title} - Swagger UI",
                                   oauth2_redirect_url=f"{root}/docs/oauth2-redirect",
                                   swagger_js_url=f"{root}{STATIC_PREFIX}/swagger-ui-bundle.js",
                                   swagger_css_url=f"{root}{STATIC_PREFIX}/swagger-ui.css",
                                   swagger_favicon_url=f"{root}{STATIC_PREFIX}/favicon.png")

    @app.get("/docs/oauth2-redirect", include_in_schema=False)
    async def oauth2_redirect():
        return get_swagger_ui_oauth2_redirect_html()

    @app.get("/redoc", include_in_schema=False)
    async def redoc(request: Request):
        root = request.scope.get("root_path", "")
        return get_redoc_html(openapi_url=f"{root}{app.openapi_url}", title=f"{app.title} - ReDoc",
                              redoc_js_url=f"{root}{STATIC_PREFIX}/redoc.standalone.js",
                              redoc_favicon_url=f"{root}{STATIC_PREFIX}/favicon.png", with_google_fonts=False)
