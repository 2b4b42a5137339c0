"""Client errors of the service: each becomes `{"error": {"code", "message", "field"}}` (schemas.ErrorResponse)."""

from __future__ import annotations


class ApiError(Exception):
    """An error answered to the client. status: HTTP status; code: short machine-readable slug;
    field: the request field at fault (multipart part, query parameter or camera.<key>)."""

    def __init__(self, status: int, code: str, message: str, field: str | None = None,
                 headers: dict[str, str] | None = None):
        super().__init__(message)
        self.status = status
        self.code = code
        self.message = message
        self.field = field
        self.headers = headers or {}

    def body(self) -> dict:
        return {"error": {"code": self.code, "message": self.message, "field": self.field}}


def bad_input(message: str, field: str | None, code: str = "invalid_input") -> ApiError:
    """422: the request is well formed but a field's content is unusable."""
    return ApiError(422, code, message, field)


class BodyTooLarge(ApiError):
    def __init__(self, limit: int):
        super().__init__(413, "payload_too_large", f"body: request body exceeds the limit of {limit} bytes", "body",
                         {"Connection": "close"})  # the rest of the upload is not read
