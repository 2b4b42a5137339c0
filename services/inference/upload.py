"""Streaming multipart/form-data reader with limits, in memory (no temporary files).

The request body is read chunk by chunk; the byte count is checked against the limit while
streaming (413 before the rest is read) as well as the Content-Length header up front.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from dataclasses import dataclass, field

from python_multipart.exceptions import FormParserError
from python_multipart.multipart import MultipartParser, parse_options_header

from .errors import ApiError, BodyTooLarge


@dataclass
class Part:
    name: str
    filename: str | None
    content_type: str | None
    data: bytearray = field(default_factory=bytearray)


def check_content_type(content_type: str | None) -> bytes:
    """The multipart boundary; 415 for any other content type, 400 without a boundary."""
    ctype, params = parse_options_header(content_type or "")
    if ctype != b"multipart/form-data":
        shown = (content_type or "none")[:60]
        raise ApiError(415, "unsupported_media_type",
                       f"Content-Type must be multipart/form-data with parts rgb, depth, camera (got {shown})",
                       "content-type")
    boundary = params.get(b"boundary")
    if not boundary:
        raise ApiError(400, "bad_multipart", "Content-Type: multipart/form-data without a boundary", "content-type")
    return boundary


def check_content_length(value: str | None, limit: int) -> None:
    if value is None:
        return
    try:
        n = int(value)
    except ValueError:
        raise ApiError(400, "bad_request", "Content-Length is not an integer", "content-length") from None
    if n > limit:
        raise BodyTooLarge(limit)


async def read_parts(stream: AsyncIterator[bytes], boundary: bytes, limit: int, max_parts: int = 8,
                     wanted: tuple[str, ...] = ("rgb", "depth", "camera")) -> dict[str, Part]:
    """Parse the body into {name: Part} for the `wanted` names (other parts are skipped);
    a wanted name twice -> 422, more than `max_parts` parts -> 400."""
    parts: dict[str, Part] = {}
    state = {"hname": b"", "hval": b"", "headers": {}, "cur": None, "count": 0}
    errors: list[ApiError] = []

    def on_part_begin():
        state["headers"] = {}
        state["cur"] = None

    def on_header_field(data, start, end):
        state["hname"] += data[start:end]

    def on_header_value(data, start, end):
        state["hval"] += data[start:end]

    def on_header_end():
        state["headers"][state["hname"].lower()] = state["hval"]
        state["hname"] = b""
        state["hval"] = b""

    def on_headers_finished():
        disp, opts = parse_options_header(state["headers"].get(b"content-disposition", b""))
        name = opts.get(b"name")
        if name is None:
            errors.append(ApiError(400, "bad_multipart", "a multipart part has no name", "body"))
            return
        name = name.decode("utf-8", "replace")
        fname = opts.get(b"filename")
        ct = state["headers"].get(b"content-type")
        part = Part(name, fname.decode("utf-8", "replace") if fname is not None else None,
                    ct.decode("latin-1") if ct else None)
        state["count"] += 1
        if state["count"] > max_parts:
            errors.append(ApiError(400, "too_many_parts", f"body: more than {max_parts} multipart parts", "body"))
        state["cur"] = None
        if name not in wanted:
            return
        if name in parts:
            errors.append(ApiError(422, "duplicate_part", f"{name}: part sent more than once", name))
            return
        parts[name] = part
        state["cur"] = part

    def on_part_data(data, start, end):
        cur = state["cur"]
        if cur is not None:
            cur.data += data[start:end]

    callbacks = {"on_part_begin": on_part_begin, "on_header_field": on_header_field,
                 "on_header_value": on_header_value, "on_header_end": on_header_end,
                 "on_headers_finished": on_headers_finished, "on_part_data": on_part_data}
    parser = MultipartParser(boundary, callbacks)
    received = 0
    try:
        async for chunk in stream:
            received += len(chunk)
            if received > limit:
                raise BodyTooLarge(limit)
            parser.write(chunk)
            if errors:
                raise errors[0]
        parser.finalize()
    except FormParserError as exc:
        raise ApiError(400, "bad_multipart", f"invalid multipart body: {exc}", "body") from None
    if errors:
        raise errors[0]
    return parts
