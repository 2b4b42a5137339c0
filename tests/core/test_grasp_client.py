"""GraspClient against a real loopback HTTP peer that drops the first connection unanswered
(what a server closing an idle kept-alive connection looks like to a client sending on it)."""

from __future__ import annotations

import json
import socket
import threading

import numpy as np
import pytest
from fsg.geometry import CameraIntrinsics, PinholeCamera
from fsg.grasp_client import GraspClient


class DropFirstServer:
    """Accepts connections; reads each request; closes the first without a reply, answers the rest."""

    def __init__(self):
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.url = f"http://127.0.0.1:{self.sock.getsockname()[1]}"
        self.requests = 0
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _read_request(self, conn) -> bytes:
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = conn.recv(65536)
            if not chunk:
                return data
            data += chunk
        head, body = data.split(b"\r\n\r\n", 1)
        length = next(int(line.split(b":")[1]) for line in head.split(b"\r\n")
                      if line.lower().startswith(b"content-length"))
        while len(body) < length:
            body += conn.recv(65536)
        return head

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            with conn:
                while self._read_request(conn):
                    self.requests += 1
                    if not self._answer(conn):
                        break  # close without an answer

    def _answer(self, conn) -> bool:
        if self.requests == 1:
            return False
        self._send(conn, b"200 OK", json.dumps({"grasps": [], "request": self.requests}).encode())
        return True

    @staticmethod
    def _send(conn, status: bytes, body: bytes) -> None:
        conn.sendall(b"HTTP/1.1 %s\r\nContent-Type: application/json\r\nContent-Length: %d\r\n\r\n%s"
                     % (status, len(body), body))

    def close(self):
        self.sock.close()


@pytest.fixture
def frame():
    cam = PinholeCamera(CameraIntrinsics(fx=600.0, fy=600.0, cx=32.0, cy=24.0, width=64, height=48))
    return np.zeros((48, 64, 3), np.uint8), np.full((48, 64), 0.7, np.float32), cam


@pytest.fixture
def server():
    srv = DropFirstServer()
    yield srv
    srv.close()


def test_a_dropped_connection_is_retried_once_without_execute(server, frame):
    with GraspClient(server.url) as client:
        answer = client.grasp(*frame, execute=False)
    assert answer == {"grasps": [], "request": 2} and server.requests == 2


def test_a_dropped_connection_with_execute_is_an_error_not_a_second_plan(server, frame):
    with GraspClient(server.url) as client, pytest.raises(RuntimeError, match="may or may not have been published"):
        client.grasp(*frame, execute=True)
    assert server.requests == 1


class BusyServer(DropFirstServer):
    """Answers the first `busy` requests 503 with Retry-After: 0 (queue full), then 200."""

    def __init__(self, busy: int):
        self.busy = busy
        super().__init__()

    def _answer(self, conn) -> bool:
        if self.requests <= self.busy:
            self._send(conn, b"503 Service Unavailable\r\nRetry-After: 0", b'{"error": {"code": "overloaded"}}')
        else:
            self._send(conn, b"200 OK", json.dumps({"grasps": [], "request": self.requests}).encode())
        return True


def test_retry_after_is_honoured_without_execute(frame):
    srv = BusyServer(busy=2)
    try:
        with GraspClient(srv.url) as client:
            assert client.grasp(*frame)["request"] == 3
    finally:
        srv.close()


def test_retry_after_is_not_retried_with_execute_or_beyond_the_limit(frame):
    srv = BusyServer(busy=10)
    try:
        with GraspClient(srv.url, retries=2) as client:
            with pytest.raises(RuntimeError, match="503"):
                client.grasp(*frame, execute=True)
            assert srv.requests == 1
            with pytest.raises(RuntimeError, match="503"):
                client.grasp(*frame)
            assert srv.requests == 4  # one and two retries
    finally:
        srv.close()


def test_the_key_comes_from_the_environment(monkeypatch):
    monkeypatch.setenv("FSG_CLIENT_API_KEY", "k-env")
    with GraspClient("http://127.0.0.1:9") as client:
        assert client._http.headers["x-api-key"] == "k-env"
    with GraspClient("http://127.0.0.1:9", api_key="k-arg") as client:
        assert client._http.headers["x-api-key"] == "k-arg"


def test_failed_grasps_memory_gives_the_avoid_parameter():
    from fsg.grasp_client import MAX_AVOID_POINTS, FailedGrasps

    m = FailedGrasps()
    assert m.param() is None and len(m) == 0
    m.failed({"pixel": {"x": 101.25, "y": 40.0}})
    m.failed({"pixel": {"x": 7, "y": 8.04}})
    assert m.param() == "101.2,40.0;7.0,8.0" and len(m) == 2
    m.succeeded()  # the scene has changed: nothing to avoid
    assert m.param() is None
    for i in range(MAX_AVOID_POINTS + 5):
        m.failed({"pixel": {"x": i, "y": 0}})
    pts = m.param().split(";")
    assert len(pts) == MAX_AVOID_POINTS and pts[0] == "5.0,0.0"  # the latest are kept
    off = FailedGrasps(enabled=False)
    off.failed({"pixel": {"x": 1, "y": 2}})
    assert off.param() is None


def test_the_clients_avoid_limit_is_the_services():
    from fsg.grasp_client import MAX_AVOID_POINTS
    from fsg_inference.decode import MAX_AVOID_POINTS as SERVICE_LIMIT

    assert MAX_AVOID_POINTS == SERVICE_LIMIT
