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
                    if self.requests == 1:
                        break  # close without an answer
                    body = json.dumps({"grasps": [], "request": self.requests}).encode()
                    conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Type: application/json\r\n"
                                 b"Content-Length: %d\r\n\r\n%s" % (len(body), body))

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
