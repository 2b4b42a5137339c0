"""The exception handlers of the service, in one place: every error is
`{"error": {"code", "message", "field"}}` (fsg.schemas.ErrorResponse) with its status."""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from .errors import ApiError

log = logging.getLogger("fsg_inference")


def _error(exc: ApiError) -> JSONResponse:
    return JSONResponse(exc.body(), status_code=exc.status, headers=exc.headers or None)


def _field_of(loc) -> str | None:
    parts = [str(p) for p in loc if p not in ("query", "body", "path", "header")]
    return ".".join(parts) or None


async def api_error(request: Request, exc: ApiError):
    return _error(exc)


async def validation_error(request: Request, exc: RequestValidationError):
    errs = exc.errors()
    e = errs[0] if errs else {}
    field = _field_of(e.get("loc", ()))
    msg = f"{field}: {e.get('msg', 'invalid value')}" if field else e.get("msg", "invalid request")
    return _error(ApiError(422, "invalid_parameter", msg, field))


async def http_error(request: Request, exc: StarletteHTTPException):
    code = {404: "not_found", 405: "method_not_allowed"}.get(exc.status_code, "http_error")
    return _error(ApiError(exc.status_code, code, str(exc.detail), None, dict(exc.headers) if exc.headers else None))


async def internal_error(request: Request, exc: Exception):
    log.exception("internal error")
    return _error(ApiError(500, "internal", f"internal error ({type(exc).__name__})", None))


def add_exception_handlers(app: FastAPI) -> None:
    app.add_exception_handler(ApiError, api_error)
    app.add_exception_handler(RequestValidationError, validation_error)
    app.add_exception_handler(StarletteHTTPException, http_error)
    app.add_exception_handler(Exception, internal_error)
