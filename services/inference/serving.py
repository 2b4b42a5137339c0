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

The guard is a subclass of uvicorn's h11 protocol (`http=` of uvicorn.Config); h11 states tell
exactly whether a request's head is still arriving.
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


class GuardedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol with a deadline and a size bound on each request's head."""

    header_timeout_s: float = 10.0
    max_header_bytes: int = 16 * 1024

    _head_timer: asyncio.TimerHandle | None = None
    _refused = False

    def connection_made(self, transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm_head_timer()

    def data_received(self, data: bytes) -> None:
        if self._refused:
            return  # answered 408 / 431: the rest is dropped until the close
        super().data_received(data)
        if self.transport.is_closing() or self.conn.their_state is not h11.IDLE:
            return  # closed (a bad request), or the head arrived: the timer waits for the response
        if len(self.conn.trailing_data[0]) > self.max_header_bytes:
            self._refuse(431, "Request Header Fields Too Large")

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if not self.transport.is_closing():
            self._arm_head_timer()  # the next request's head, from now on

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_head_timer()
        super().connection_lost(exc)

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
        if self.conn.their_state is h11.IDLE and self.conn.trailing_data[0]:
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


def protocol_class(settings: Settings) -> type[GuardedH11Protocol]:
    """GuardedH11Protocol with the settings' head timeout and size."""
    return type("FSGHttpProtocol", (GuardedH11Protocol,), {"header_timeout_s": settings.header_timeout_s,
                                                         "max_header_bytes": settings.max_header_bytes})


def uvicorn_options(settings: Settings) -> dict:
    """Keyword arguments for uvicorn.run / uvicorn.Config from the settings (see the module docstring)."""
    opts = {"http": protocol_class(settings), "timeout_keep_alive": settings.keep_alive_s,
            "h11_max_incomplete_event_size": settings.max_header_bytes + _READ_MAX}
    if settings.tls_certfile is not None:
        opts.update(ssl_certfile=str(settings.tls_certfile), ssl_keyfile=str(settings.tls_keyfile))
    return opts
