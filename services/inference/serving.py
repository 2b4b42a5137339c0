"""How the service's uvicorn is configured (`fsg serve` and fsg_inference.server_thread): connection
timeouts and limits against slow and hostile clients, and TLS.

- An idle keep-alive connection is closed after `FSG_KEEP_ALIVE_S` (uvicorn's timeout_keep_alive).
- A request's head (request line and headers) must arrive whole within `FSG_HEADER_TIMEOUT_S` of
  the connection opening or of the previous response (else 408 and the connection is closed) and
  within `FSG_MAX_HEADER_BYTES` (else 431 and closed). uvicorn itself has no such timeout: a client
  that opens a connection and trickles its headers would hold it for ever. The body has its own
  bound (`FSG_BODY_TIMEOUT_S`, fsg_inference.upload); one connection's slowness never holds up
  another's (one event loop, no thread per connection).
- `FSG_TLS_CERTFILE` / `FSG_TLS_KEYFILE`: HTTPS (e.g. the certificates `fsg security init` writes).

The guard (`HeadGuard`) is mixed into uvicorn's HTTP protocols (`http=` of uvicorn.Config):
`FSG_HTTP_PARSER` = `auto` (default: httptools where installed, else h11) | `httptools` | `h11`.
httptools (llhttp, C) costs ~0.9 ms less CPU per 1.5 MB upload than h11 (pure Python;
docs/bench/http_overhead.md). With h11 its states and buffer tell exactly whether a head is
arriving and its size; with httptools the parser's callbacks tell whether a head is arriving and
the bytes read since it opened are counted. Either way the size is checked after each read, so a
head that ends within the read that passes the bound is served (h11's own bound: ours + one read).
httptools does not count the bytes of a pipelined head that came in the read that ended the
previous request (at most one read more).
"""

from __future__ import annotations

import asyncio

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

from .settings import Settings

# after a refusal the connection stays half open this long (its input read and dropped), so that the
# client reads the answer before the close: closing with unread input would send it a reset
_LINGER_S = 1.0
# one transport read adds at most this much (asyncio's selector transports read 256 KiB at most):
# h11's own bound sits above ours so that ours answers first, with 431
_READ_MAX = 256 * 1024


def _raw_response(status: int, reason: str) -> bytes:
    body = f"{status} {reason}\n".encode()
    return (f"HTTP/1.1 {status} {reason}\r\ncontent-type: text/plain; charset=utf-8\r\nconnection: close\r\n"
            f"content-length: {len(body)}\r\n\r\n").encode() + body


class HeadGuard:
    """A deadline and a size bound on each request's head, mixed into a uvicorn HTTP protocol, which
    says whether part of a head has arrived (`_head_pending`) and checks the size as it reads."""

    header_timeout_s: float = 10.0
    max_header_bytes: int = 16 * 1024

    _head_timer: asyncio.TimerHandle | None = None
    _refused = False

    def connection_made(self, transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm_head_timer()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():
            self._arm_head_timer()  # the next request's head, from now on

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_head_timer()
        super().connection_lost(exc)

    def _head_pending(self) -> bool:
        raise NotImplementedError

    def _arm_head_timer(self) -> None:
        self._cancel_head_timer()
        self._head_timer = self.loop.call_later(self.header_timeout_s, self._head_timeout)

    def _cancel_head_timer(self) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None

    def _head_timeout(self) -> None:
        self._head_timer = None
        if self.transport.is_closing():
            return
        if self.cycle is not None and not self.cycle.response_complete:
            return  # a request is being served; its response re-arms the timer
        if self._head_pending():
            self._refuse(408, "Request Timeout")  # part of a head, not the rest in time
        else:
            self.transport.close()  # idle, or still sending the body of a request already answered

    def _refuse(self, status: int, reason: str) -> None:
        self.logger.warning("closing connection from %s: %d %s (request head)",
                            f"{self.client[0]}:{self.client[1]}" if self.client else "?", status, reason)
        self._refused = True
        self._cancel_head_timer()
        self.transport.write(_raw_response(status, reason))
        if self.transport.can_write_eof():  # plain TCP: FIN after the answer, close a little later
            self.transport.write_eof()
            self.loop.call_later(_LINGER_S, self.transport.close)
        else:  # TLS
            self.transport.close()


class GuardedH11Protocol(HeadGuard, H11Protocol):
    """uvicorn's h11 protocol with a deadline and a size bound on each request's head."""

    def data_received(self, data: bytes) -> None:
        if self._refused:
            return  # answered 408 / 431: the rest is dropped until the close
        super().data_received(data)
        if self.transport.is_closing() or self.conn.their_state is not h11.IDLE:
            return  # closed (a bad request), or the head arrived: the timer waits for the response
        if len(self.conn.trailing_data[0]) > self.max_header_bytes:
            self._refuse(431, "Request Header Fields Too Large")

    def _head_pending(self) -> bool:
        return self.conn.their_state is h11.IDLE and bool(self.conn.trailing_data[0])


def _httptools_base() -> type | None:
    """uvicorn's httptools protocol, None where httptools is not installed."""
    try:
        from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol
    except ImportError:
        return None
    return HttpToolsProtocol


_HttpTools = _httptools_base()


if _HttpTools is not None:

    class GuardedHttpToolsProtocol(HeadGuard, _HttpTools):  # type: ignore[valid-type, misc]
        """uvicorn's httptools protocol with a deadline and a size bound on each request's head."""

        _head_open = True  # awaiting or reading a request's head (not its body)
        _head_begun = False  # that head's first byte arrived (the parser's on_message_begin)
        _head_bytes = 0  # bytes read since the head opened, bar the read that opened it
        _reopened = False  # a request ended in the current read (the next head opened in it)

        def data_received(self, data: bytes) -> None:
            if self._refused:
                return  # answered 408 / 431: the rest is dropped until the close
            was_open, self._reopened = self._head_open, False
            super().data_received(data)
            if self.transport.is_closing() or not self._head_open:
                return  # closed (a bad request), or the head arrived: the timer waits for the response
            if was_open and not self._reopened:
                self._head_bytes += len(data)
            if self._head_bytes > self.max_header_bytes:
                self._refuse(431, "Request Header Fields Too Large")

        def on_message_begin(self) -> None:
            super().on_message_begin()
            self._head_begun = True

        def on_headers_complete(self) -> None:
            self._head_open = self._head_begun = False
            self._head_bytes = 0
            super().on_headers_complete()

        def on_message_complete(self) -> None:
            super().on_message_complete()
            self._head_open, self._head_bytes, self._reopened = True, 0, True

        def _head_pending(self) -> bool:
            return self._head_open and (self._head_begun or self._head_bytes > 0)


def guarded_base(parser: str) -> type[HeadGuard]:
    """The guarded protocol of FSG_HTTP_PARSER: auto (httptools where installed, else h11), httptools or h11."""
    if parser == "h11" or (parser == "auto" and _HttpTools is None):
        return GuardedH11Protocol
    if _HttpTools is None:
        raise RuntimeError("FSG_HTTP_PARSER=httptools: httptools is not installed")
    return GuardedHttpToolsProtocol


def protocol_class(settings: Settings) -> type[HeadGuard]:
    """The guarded protocol of the settings' parser with their head timeout and size."""
    return type("FSGHttpProtocol", (guarded_base(settings.http_parser),),
                {"header_timeout_s": settings.header_timeout_s, "max_header_bytes": settings.max_header_bytes})


def uvicorn_options(settings: Settings) -> dict:
    """Keyword arguments for uvicorn.run / uvicorn.Config from the settings (see the module docstring)."""
    opts = {"http": protocol_class(settings), "timeout_keep_alive": settings.keep_alive_s,
            "h11_max_incomplete_event_size": settings.max_header_bytes + _READ_MAX}
    if settings.tls_certfile is not None:
        opts.update(ssl_certfile=str(settings.tls_certfile), ssl_keyfile=str(settings.tls_keyfile))
    return opts
