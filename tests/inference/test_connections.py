"""Connection limits of the service's uvicorn (fsg_inference.serving, issue 16): a client that
trickles its request head is answered 408 and cut off once FSG_HEADER_TIMEOUT_S has passed, one
whose head outgrows FSG_MAX_HEADER_BYTES gets 431, an idle keep-alive connection is closed after
FSG_KEEP_ALIVE_S, and none of them keeps other clients from being served; with each HTTP parser
(FSG_HTTP_PARSER). Real uvicorn on loopback, raw sockets for the hostile clients."""

from __future__ import annotations

import select
import socket
import threading
import time

import httpx
import pytest
from fsg_inference.settings import Settings, settings_error
from pydantic import ValidationError

from .helpers import files_for

HEAD = b"POST /grasp HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: multipart/form-data; boundary=b\r\n"


@pytest.fixture(scope="module", params=["httptools", "h11"])
def srv(make_server, request):
    s = make_server(models=["fsg"], header_timeout_s=1.5, keep_alive_s=1.0, max_header_bytes=4096,
                    http_parser=request.param)
    yield s
    s.stop()


def connect(srv) -> socket.socket:
    host, port = srv.url.removeprefix("http://").split(":")
    return socket.create_connection((host, int(port)), timeout=10)


def read_until_closed(s: socket.socket, limit_s: float = 20.0) -> bytes:
    """Everything the server sends until it closes the connection (TimeoutError past limit_s)."""
    s.settimeout(limit_s)
    out = b""
    while chunk := s.recv(65536):
        out += chunk
    return out


class Trickler(threading.Thread):
    """Sends the first line of a request head, then one header byte every 0.1 s, never the end;
    reads what the server answers until it closes the connection. `first`: what it sends first
    (the request line and its CRLF; without the CRLF the bytes that follow make it invalid)."""

    def __init__(self, srv, first: bytes = HEAD[:22]):
        super().__init__(daemon=True)
        self.sock = connect(srv)
        self.sock.sendall(first)
        self.stop = threading.Event()
        self.closed = threading.Event()  # the server closed the connection (end of stream or reset)
        self.got = b""

    def run(self):
        while not self.stop.is_set():
            try:
                if select.select([self.sock], [], [], 0.1)[0]:
                    data = self.sock.recv(65536)
                    if not data:
                        break
                    self.got += data
                else:
                    self.sock.sendall(b"X")
            except OSError:
                break
        self.closed.set()


def test_a_trickled_head_gets_408_and_is_cut_off_while_others_are_served(srv, scene):
    files = files_for(scene["rgb_png"], scene["depth_png"], scene["camera"])
    slow = [Trickler(srv) for _ in range(8)]
    for t in slow:
        t.start()
    try:
        with httpx.Client(base_url=srv.url, timeout=30) as c:  # served while eight heads dawdle
            assert c.get("/healthz").status_code == 200
            r = c.post("/grasp", files=files)
            assert r.status_code == 200, r.text
            assert c.get("/readyz").status_code == 200
        for t in slow:
            assert t.closed.wait(20), "a trickling client was not cut off"
            assert t.got.startswith(b"HTTP/1.1 408 Request Timeout"), t.got
            assert b"connection: close" in t.got.lower()
    finally:
        for t in slow:
            t.stop.set()
            t.join(5)
            t.sock.close()


def test_a_trickled_invalid_head_is_cut_off(srv):
    # "POST /grasp HTTP/1.1XXX...": h11 waits for the line's end (408 at the deadline), httptools
    # parses as the bytes come and refuses the request line at once (400)
    t = Trickler(srv, first=HEAD[:20])
    t.start()
    try:
        assert t.closed.wait(20), "a trickling client was not cut off"
        want = b"HTTP/1.1 408 Request Timeout" if srv.app.state.fsg.settings.http_parser == "h11" else b"HTTP/1.1 400 Bad Request"
        assert t.got.startswith(want), t.got
        assert b"connection: close" in t.got.lower()
    finally:
        t.stop.set()
        t.join(5)
        t.sock.close()


def test_a_connection_that_sends_nothing_is_closed(srv):
    s = connect(srv)
    try:
        assert read_until_closed(s) == b""  # closed silently: no request was begun
    finally:
        s.close()


def test_a_head_past_the_size_bound_gets_431(srv):
    s = connect(srv)
    try:
        s.sendall(HEAD + b"X-Padding: " + b"a" * 5000)  # never ends its head; 5 kB > 4096
        got = read_until_closed(s)
        assert got.startswith(b"HTTP/1.1 431 Request Header Fields Too Large"), got
    finally:
        s.close()


def test_a_large_head_within_the_bound_is_served(srv):
    r = httpx.get(srv.url + "/healthz", headers={"X-Padding": "a" * 3000}, timeout=10)
    assert r.status_code == 200


def test_keep_alive_serves_several_requests_then_closes_when_idle(srv):
    s = connect(srv)
    try:
        for _ in range(3):  # one connection, three requests (the head timer re-arms after each)
            s.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
            s.settimeout(10)
            got = s.recv(65536)
            assert got.startswith(b"HTTP/1.1 200"), got
            time.sleep(0.5)  # idle, but less than the keep-alive timeout
        assert read_until_closed(s) == b""  # then idle past FSG_KEEP_ALIVE_S: closed
    finally:
        s.close()


def _served_once(s: socket.socket) -> None:
    """One GET /healthz on `s`, its 200 read whole."""
    s.sendall(b"GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
    s.settimeout(10)
    got = s.recv(65536)
    assert got.startswith(b"HTTP/1.1 200") and got.endswith(b"}"), got


def test_the_next_head_on_a_kept_alive_connection_is_bounded_too(srv):
    s = connect(srv)
    try:
        _served_once(s)
        s.sendall(HEAD + b"X-Padding: " + b"a" * 5000)  # the second request's head: too large, never ends
        assert read_until_closed(s).startswith(b"HTTP/1.1 431 Request Header Fields Too Large")
    finally:
        s.close()
    s = connect(srv)
    try:
        _served_once(s)
        s.sendall(HEAD[:40])  # the second request's head, begun and never finished
        assert read_until_closed(s).startswith(b"HTTP/1.1 408 Request Timeout")
    finally:
        s.close()


def test_pipelined_requests_are_all_answered(srv):
    s = connect(srv)
    try:
        s.sendall(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n" * 2 + b"GET /healthz HTTP/1.1\r\nHost: x\r\n"
                  b"Connection: close\r\n\r\n")
        assert read_until_closed(s).count(b"HTTP/1.1 200 OK") == 3
    finally:
        s.close()


def test_a_request_that_takes_longer_than_the_head_timeout_is_not_cut(srv, scene):
    # the head timeout bounds the head only: a slow upload of the body is FSG_BODY_TIMEOUT_S's (30 s)
    files = files_for(scene["rgb_png"], scene["depth_png"], scene["camera"])
    req = httpx.Request("POST", "http://x/grasp", files=files)
    ctype = req.headers["content-type"]
    body = req.read()
    s = connect(srv)
    try:
        s.sendall(f"POST /grasp HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: {ctype}\r\n"
                  f"Content-Length: {len(body)}\r\nConnection: close\r\n\r\n".encode())
        half = len(body) // 2
        s.sendall(body[:half])
        time.sleep(2.5)  # past the 1.5 s head timeout, within the body timeout
        s.sendall(body[half:])
        got = read_until_closed(s)
        assert got.startswith(b"HTTP/1.1 200"), got[:300]
    finally:
        s.close()


@pytest.mark.parametrize("field,value", [("header_timeout_s", 0), ("keep_alive_s", -1), ("max_header_bytes", 10)])
def test_bad_connection_settings_name_the_variable(field, value):
    with pytest.raises(ValidationError) as e:
        Settings(**{field: value})
    assert settings_error(e.value).startswith(f"FSG_{field.upper()}: "), settings_error(e.value)
