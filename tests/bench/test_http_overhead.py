"""tools/bench/http_overhead.py's own pieces (no server): the rotation of the configurations, the
thread groups, the paired differences, the layers of a profile and the raw-socket client."""

from __future__ import annotations

import socket

from fsg_tools.bench import http_overhead as ho


def test_each_configuration_takes_each_place_equally_often():
    orders = [ho.rotation(["a", "b", "c"], r) for r in range(3)]
    assert orders == [["a", "b", "c"], ["b", "c", "a"], ["c", "a", "b"]]
    assert ho.rotation(["a", "b"], 1) == ["b", "a"]


def test_threads_are_grouped_by_role():
    names = {11: "fsg-grasp_0", 12: "fsg-rgb-decode_3", 13: ho.HARNESS_THREAD, 14: "AnyIO worker thread"}
    assert ho.thread_group(10, 10, "python", names) == "loop"
    assert ho.thread_group(11, 10, "python", names) == "python:fsg-grasp"
    assert ho.thread_group(12, 10, "python", names) == "python:fsg-rgb-decode"
    assert ho.thread_group(13, 10, "python", names) == "harness"
    assert ho.thread_group(14, 10, "python", names) == "python:AnyIO worker thread"
    assert ho.thread_group(15, 10, "net-0", names) == "native:net-0"


def test_paired_differences_and_the_harness_thread_not_counted():
    a = [{"cpu_ms_per_request": {"loop": 3.0, "harness": 9.0}}, {"cpu_ms_per_request": {"loop": 4.0}}]
    b = [{"cpu_ms_per_request": {"loop": 2.0, "python:x": 0.5}}, {"cpu_ms_per_request": {"loop": 3.5}}]
    assert ho.summarise(a)["total"]["max"] == 4.0  # harness excluded
    p = ho.paired(a, b)
    assert p["loop"]["median"] == -0.75 and p["loop"]["b_cheaper_rounds"] == 2
    assert p["total"]["median"] == -0.5


def test_builtins_count_in_their_callers_layer(tmp_path):
    import marshal

    mp = ("/x/site-packages/python_multipart/multipart.py", 1, "write")
    find = ("~", 0, "<method 'find' of 'bytes' objects>")
    fa = ("/x/site-packages/fastapi/routing.py", 2, "app")
    stats = {mp: (1, 1, 1.0, 3.0, {}), find: (1, 1, 2.0, 2.0, {mp: (1, 1, 2.0, 2.0)}), fa: (1, 1, 1.0, 1.0, {})}
    path = tmp_path / "p.pstats"
    path.write_bytes(marshal.dumps(stats))
    shares = ho.profile_layers(str(path))
    assert shares == {"multipart reader": 0.75, "Starlette / FastAPI (routing, parameters)": 0.25}


def test_the_client_reads_one_response_and_keeps_the_next():
    a, b = socket.socketpair()
    try:
        b.sendall(b"HTTP/1.1 200 OK\r\ncontent-length: 2\r\n\r\n{}HTTP/1.1 503 Service Unavailable\r\n"
                  b"Content-Length: 0\r\n\r\n")
        buf = bytearray()
        assert ho._read_response(a, buf) == 200
        assert ho._read_response(a, buf) == 503 and buf == b""
    finally:
        a.close()
        b.close()
    req = ho.request_bytes(8000, b"xyz", "multipart/form-data; boundary=b")
    assert req.startswith(b"POST /grasp?model=fsg&top_k=5 HTTP/1.1\r\n") and req.endswith(b"Content-Length: 3\r\n\r\nxyz")
