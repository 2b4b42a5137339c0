"""A simulated scene (fsg.sim SimWorld, fuzzy-depth sensor) through the real service."""

from __future__ import annotations

import numpy as np
import pytest

from .helpers import SHIPPED, files_for, npy_bytes, png_rgb

pytest.importorskip("pybullet")


@pytest.fixture(scope="module")
def sim_frame():
    from fsg.sim.objects import object_library
    from fsg.sim.scene import SimWorld

    rng = np.random.default_rng(5)
    with SimWorld(seed=5) as w:
        lib = object_library("test")
        spec = next((s for s in lib if "normal" in s.categories or "opaque" in s.categories), lib[0])
        (body,) = w.spawn([spec], rng)
        frame = w.capture()
    assert frame.objects and frame.objects[0].body_id == body
    k = frame.camera.intrinsics
    cam = {"fx": k.fx, "fy": k.fy, "cx": k.cx, "cy": k.cy, "depth_scale": k.depth_scale,
           "T_world_camera": frame.camera.T_world_camera.tolist(),
           "table_plane": list(frame.table_plane.coefficients)}
    return frame, body, files_for(png_rgb(frame.rgb), npy_bytes(frame.depth.astype(np.float32)), cam, "depth.npy")


def _post(url, files, top_k=5):
    import httpx

    r = httpx.post(url + "/grasp", files=files, params={"top_k": top_k}, timeout=60)
    assert r.status_code == 200, r.text
    return r.json()


def test_sim_scene_answer(server, sim_frame):
    frame, body, files = sim_frame
    ans = _post(server.url, files)
    assert ans["table_depth_m"] == pytest.approx(1.0, abs=0.01)
    for g in ans["grasps"]:
        w = g["world"]
        assert w is not None and abs(w["x"]) < 0.3 and abs(w["y"]) < 0.3 and w["width_m"] > 0
        # the world pose is on the camera ray of the pixel, at the depth reading (z up, table z = 0)
        assert -0.02 < w["z"] < 0.3


def test_sim_top_grasp_on_object(make_server, sim_frame):
    if not ((SHIPPED / "fsg.onnx").exists() and (SHIPPED / "fsg.json").exists()):
        pytest.skip("no shipped models/fsg.onnx: a random-weight network cannot be expected to find the object")
    frame, body, files = sim_frame
    srv = make_server(models_dir=SHIPPED, models=["fsg"])
    top = _post(srv.url, files)["grasps"][0]
    x, y = int(round(top["pixel"]["x"])), int(round(top["pixel"]["y"]))
    win = frame.seg[max(0, y - 3):y + 4, max(0, x - 3):x + 4]
    assert (win == body).any(), f"top grasp at ({x}, {y}) is not on body {body}"
    srv.stop()
