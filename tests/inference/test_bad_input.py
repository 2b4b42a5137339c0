"""Every way a client can get a request wrong: a 4xx whose error names the field, never a 5xx."""

from __future__ import annotations

import json
import socket

import cv2
import numpy as np
import pytest

from .helpers import D435, T_WORLD_CAMERA, files_for, npy_bytes, png_depth, png_rgb


def err(r, status: int, field: str | None, *words: str) -> dict:
    assert r.status_code == status, r.text
    e = r.json()["error"]
    assert set(e) == {"code", "message", "field"}
    assert e["field"] == field, e
    for w in words:
        assert w.lower() in e["message"].lower(), e
    if field:
        assert field.split(".")[-1].lower() in e["message"].lower(), e
    return e


def post(client, rgb, depth, camera, params=None, depth_name="depth.png"):
    return client.post("/grasp", files=files_for(rgb, depth, camera, depth_name), params=params or {})


@pytest.mark.parametrize("missing", ["rgb", "depth", "camera"])
def test_missing_part(client, scene, missing):
    parts = {"rgb": scene["rgb_png"], "depth": scene["depth_png"], "camera": scene["camera"]}
    parts[missing] = None
    err(post(client, parts["rgb"], parts["depth"], parts["camera"]), 422, missing, "missing")


def test_undecodable_images(client, scene):
    err(post(client, b"definitely not an image", scene["depth_png"], scene["camera"]), 422, "rgb", "png or jpeg")
    truncated = scene["rgb_png"][: len(scene["rgb_png"]) // 3]
    err(post(client, truncated, scene["depth_png"], scene["camera"]), 422, "rgb", "decoded")
    err(post(client, scene["rgb_png"], b"\x89PNG\r\n\x1a\nxx", scene["camera"]), 422, "depth", "truncated")
    err(post(client, scene["rgb_png"], b"\x93NUMPY\x01\x00\x10\x00{'descr': 'bad", scene["camera"]), 422, "depth")
    jpeg_junk = b"\xff\xd8\xff\xe0\x00\x10JFIF" + b"\x00" * 40
    err(post(client, jpeg_junk, scene["depth_png"], scene["camera"]), 422, "rgb", "jpeg")


def test_size_mismatch(client, scene):
    small = cv2.resize(scene["depth"], (320, 240), interpolation=cv2.INTER_NEAREST)
    err(post(client, scene["rgb_png"], png_depth(small), scene["camera"]), 422, "depth", "differs", "320x240")


def test_depth_all_invalid(client, scene):
    zeros = np.zeros((480, 640), np.float32)
    err(post(client, scene["rgb_png"], png_depth(zeros), scene["camera"]), 422, "depth", "no valid")
    nan = np.full((480, 640), np.nan, np.float32)
    err(post(client, scene["rgb_png"], npy_bytes(nan), scene["camera"], depth_name="d.npy"), 422, "depth", "no valid")


def test_wrong_dtype_or_channels(client, scene):
    depth8 = cv2.imencode(".png", np.full((480, 640), 100, np.uint8))[1].tobytes()
    err(post(client, scene["rgb_png"], depth8, scene["camera"]), 422, "depth", "16-bit")
    f64 = npy_bytes(scene["depth"].astype(np.float64))
    err(post(client, scene["rgb_png"], f64, scene["camera"], depth_name="d.npy"), 422, "depth", "float32")
    d3 = npy_bytes(np.repeat(scene["depth"][..., None], 3, axis=2))
    err(post(client, scene["rgb_png"], d3, scene["camera"], depth_name="d.npy"), 422, "depth", "2-d")
    gray = cv2.imencode(".png", scene["rgb"][..., 0])[1].tobytes()
    err(post(client, gray, scene["depth_png"], scene["camera"]), 422, "rgb", "3 channels")
    rgb16 = cv2.imencode(".png", scene["rgb"].astype(np.uint16) * 256)[1].tobytes()
    err(post(client, rgb16, scene["depth_png"], scene["camera"]), 422, "rgb", "8-bit")


@pytest.mark.parametrize("key,value,words", [
    ("fx", -609.7, ["greater than 0"]),
    ("fy", 0, ["greater than 0"]),
    ("cx", "NaN", ["finite"]),
    ("fx", "Infinity", ["finite"]),
    ("cy", "centre", []),
    ("depth_scale", -0.001, ["greater than 0"]),
])
def test_bad_intrinsics(client, scene, key, value, words):
    cam = json.dumps(D435).replace(f'"{key}": {json.dumps(D435[key])}', f'"{key}": ' + (
        value if value in ("NaN", "Infinity") else json.dumps(value)))
    assert cam != json.dumps(D435)
    err(post(client, scene["rgb_png"], scene["depth_png"], cam), 422, f"camera.{key}", *words)


def test_camera_json(client, scene):
    err(post(client, scene["rgb_png"], scene["depth_png"], "{not json"), 422, "camera", "json")
    err(post(client, scene["rgb_png"], scene["depth_png"], "[1, 2]"), 422, "camera", "object")
    cam = {k: v for k, v in D435.items() if k != "fy"}
    err(post(client, scene["rgb_png"], scene["depth_png"], cam), 422, "camera.fy", "required")


def test_extreme_numbers_are_4xx(client, scene):
    """Found by the fuzz run: huge plane coefficients overflowed inside validation (was a 500); a
    schema-valid extreme camera is answered (possibly with no world pose) or refused, never a 5xx."""
    for cam in ({**D435, "table_plane": [1e200, 1e200, 1e200, 1.0]}, {**D435, "fx": 1e-300, "fy": 1e300},
                {**D435, "table_plane": [1e-200, 0, 0, 1.0]}):
        r = post(client, scene["rgb_png"], scene["depth_png"], cam)
        assert r.status_code < 500, r.text
        if r.status_code != 200:
            assert r.json()["error"]["field"].startswith("camera")


def test_non_rigid_extrinsic(client, scene):
    T = [row[:] for row in T_WORLD_CAMERA]
    T[0][0] = 2.0  # scaled
    err(post(client, scene["rgb_png"], scene["depth_png"], {**D435, "T_world_camera": T}), 422,
        "camera.T_world_camera", "rigid")
    err(post(client, scene["rgb_png"], scene["depth_png"], {**D435, "T_world_camera": [[1, 0], [0, 1]]}), 422,
        "camera.T_world_camera", "4x4")


@pytest.mark.parametrize("top_k", [0, 51, -3, "many"])
def test_top_k_out_of_range(client, scene, top_k):
    err(post(client, scene["rgb_png"], scene["depth_png"], scene["camera"], {"top_k": top_k}), 422, "top_k")


def test_unknown_model(client, scene):
    err(post(client, scene["rgb_png"], scene["depth_png"], scene["camera"], {"model": "resnet"}), 422, "model",
        "fsg", "ggcnn2-depth")


def test_known_model_not_loaded(make_server, scene):
    import httpx

    srv = make_server(models=["ggcnn2-depth"])
    r = httpx.post(srv.url + "/grasp", files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"]),
                   params={"model": "fsg"}, timeout=30)
    err(r, 422, "model", "not served", "available: ggcnn2-depth")
    srv.stop()


@pytest.mark.parametrize("roi,words", [("400,0", ["outside", "640x480"]), ("0,181", ["outside"]),
                                       ("-1,0", ["outside"]), ("12", ["x0,y0"]), ("a,b", ["x0,y0"])])
def test_roi(client, scene, roi, words):
    err(post(client, scene["rgb_png"], scene["depth_png"], scene["camera"], {"roi": roi}), 422, "roi", *words)


@pytest.mark.parametrize("avoid,words", [("700,10", ["outside", "640x480"]), ("10,-2", ["outside"]),
                                         ("10", ["u,v"]), ("a,b", ["u,v"]), ("1,2;nan,3", ["point 1"]),
                                         (";".join(["5,5"] * 33), ["at most 32"])])
def test_avoid(client, scene, avoid, words):
    err(post(client, scene["rgb_png"], scene["depth_png"], scene["camera"], {"avoid": avoid}), 422, "avoid", *words)


@pytest.mark.parametrize("radius", [0, -0.01, 0.3, "wide"])
def test_avoid_radius_out_of_range(client, scene, radius):
    err(post(client, scene["rgb_png"], scene["depth_png"], scene["camera"], {"avoid": "300,200",
                                                                             "avoid_radius_m": radius}),
        422, "avoid_radius_m")


def test_image_smaller_than_network_input(client):
    rgb = np.zeros((200, 200, 3), np.uint8)
    d = np.ones((200, 200), np.float32)
    err(post(client, png_rgb(rgb), png_depth(d), D435), 422, "depth", "smaller")


def test_decompression_bomb(client, scene):
    """A small PNG / JPEG whose header says 4200 x 4200 px is refused before it is decoded."""
    big = np.zeros((4200, 4200, 3), np.uint8)
    bomb = cv2.imencode(".png", big, [cv2.IMWRITE_PNG_COMPRESSION, 9])[1].tobytes()
    assert len(bomb) < 200_000
    err(post(client, bomb, scene["depth_png"], scene["camera"]), 413, "rgb", "pixels")
    jbomb = cv2.imencode(".jpg", big, [cv2.IMWRITE_JPEG_QUALITY, 10])[1].tobytes()
    err(post(client, jbomb, scene["depth_png"], scene["camera"]), 413, "rgb", "pixels")
    dbomb = cv2.imencode(".png", np.zeros((4200, 4200), np.uint16), [cv2.IMWRITE_PNG_COMPRESSION, 9])[1].tobytes()
    err(post(client, scene["rgb_png"], dbomb, scene["camera"]), 413, "depth", "pixels")
    # a .npy header claiming a huge array with no data behind it
    hdr = b"{'descr': '<f4', 'fortran_order': False, 'shape': (100000, 100000), }"
    hdr = hdr + b" " * (118 - len(hdr)) + b"\n"
    fake = b"\x93NUMPY\x01\x00" + len(hdr).to_bytes(2, "little") + hdr
    err(post(client, scene["rgb_png"], fake, scene["camera"], depth_name="d.npy"), 413, "depth", "pixels")


def test_wrong_content_type(client):
    r = client.post("/grasp", json={"rgb": "x"})
    err(r, 415, "content-type", "multipart/form-data")
    r = client.post("/grasp", data={"rgb": "x"})  # urlencoded
    err(r, 415, "content-type")
    r = client.post("/grasp", content=b"--x\r\n", headers={"content-type": "multipart/form-data"})
    err(r, 400, "content-type", "boundary")


def test_execute_needs_extrinsic_or_zenoh(client, scene):
    # This server has execute disabled.
    err(post(client, scene["rgb_png"], scene["depth_png"], scene["camera"], {"execute": "true"}), 422, "execute",
        "disabled")


def test_duplicate_and_empty_parts(client, scene):
    files = [("rgb", ("a.png", scene["rgb_png"], "image/png")), ("rgb", ("b.png", scene["rgb_png"], "image/png")),
             ("depth", ("d.png", scene["depth_png"], "image/png")), ("camera", ("c.json", json.dumps(D435)))]
    err(client.post("/grasp", files=files), 422, "rgb", "more than once")
    err(post(client, b"", scene["depth_png"], scene["camera"]), 422, "rgb", "empty")


# ----------------------------------------------------------------------------- size limit (raw sockets)

def _raw(url: str, head: bytes, body: bytes, timeout: float = 10.0) -> bytes:
    host, port = url.removeprefix("http://").split(":")
    with socket.create_connection((host, int(port)), timeout=timeout) as s:
        s.sendall(head + body)
        data = b""
        while b"\r\n\r\n" not in data:
            chunk = s.recv(65536)
            if not chunk:
                break
            data += chunk
        while not data.rstrip().endswith(b"}"):  # read the (small) JSON body too
            try:
                chunk = s.recv(65536)
            except (TimeoutError, ConnectionResetError):
                break
            if not chunk:
                break
            data += chunk
        return data


@pytest.fixture(scope="module")
def small_limit_server(make_server):
    return make_server(max_upload_bytes=200_000)


def test_upload_over_limit_by_content_length(small_limit_server):
    """Content-Length over the limit: 413 at once, without sending (or reading) the body."""
    head = (b"POST /grasp HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=b\r\n"
            b"Content-Length: 50000000\r\n\r\n")
    resp = _raw(small_limit_server.url, head, b"")
    assert resp.startswith(b"HTTP/1.1 413"), resp[:200]
    assert b'"field":"body"' in resp.replace(b" ", b"")


def test_upload_over_limit_while_streaming(small_limit_server):
    """Chunked upload without Content-Length: 413 once 200 kB are counted; the rest is never sent."""
    head = (b"POST /grasp HTTP/1.1\r\nHost: x\r\nContent-Type: multipart/form-data; boundary=b\r\n"
            b"Transfer-Encoding: chunked\r\n\r\n")
    part = b"--b\r\nContent-Disposition: form-data; name=\"rgb\"; filename=\"a.png\"\r\n\r\n"
    chunk = b"\x00" * 65536
    body = b"%x\r\n%s\r\n" % (len(part), part) + (b"%x\r\n%s\r\n" % (len(chunk), chunk)) * 5  # 320 kB, unfinished
    resp = _raw(small_limit_server.url, head, body)
    assert resp.startswith(b"HTTP/1.1 413"), resp[:200]


def test_under_limit_still_works(small_limit_server, scene):
    import httpx

    d = png_depth(np.ones((300, 300), np.float32))
    rgb = png_rgb(np.zeros((300, 300, 3), np.uint8))
    r = httpx.post(small_limit_server.url + "/grasp", files=files_for(rgb, d, D435), timeout=30)
    assert r.status_code == 200, r.text


def test_api_key(make_server, scene):
    import httpx

    srv = make_server(api_key="s3cret")
    files = files_for(scene["rgb_png"], scene["depth_png"], scene["camera"])
    r = httpx.post(srv.url + "/grasp", files=files, timeout=30)
    err(r, 401, "X-API-Key", "api key")
    r = httpx.post(srv.url + "/grasp", files=files, headers={"X-API-Key": "wrong"}, timeout=30)
    assert r.status_code == 401
    assert httpx.get(srv.url + "/v1/models", timeout=30).status_code == 401
    r = httpx.post(srv.url + "/grasp", files=files, headers={"X-API-Key": "s3cret"}, timeout=30)
    assert r.status_code == 200, r.text
    assert httpx.get(srv.url + "/healthz", timeout=30).status_code == 200  # probes stay open
    srv.stop()


def test_table_plane_behind_or_beside_the_camera(client, scene):
    """The metric view needs the table in front of the camera (the shipped cards' ground resolution)."""
    for plane in ([0, 0, 1.0, 1.0], [1.0, 0, 0, 0.5]):  # behind; edge-on (90 deg off the optical axis)
        cam = dict(scene["camera"], table_plane=plane)
        err(post(client, scene["rgb_png"], scene["depth_png"], cam), 422, "camera.table_plane", "table plane")


def test_view_that_needs_more_than_the_image(client):
    """A table 0.35 m below the camera: 420 mm of table need more than the 640 x 480 image holds."""
    from .helpers import box_scene

    rgb, depth = box_scene(table_depth=0.35, box_height=0.03)
    cam = dict(D435, table_plane=[0, 0, -1.0, 0.35])
    e = err(post(client, png_rgb(rgb), png_depth(depth), cam), 422, "roi", "outside the 640x480 image")
    assert "mm/px" in e["message"]
