"""POST /grasp on the real app under uvicorn: answer fields, inputs formats, options."""

from __future__ import annotations

import base64
import math

import cv2
import numpy as np
import pytest

from .helpers import T_WORLD_CAMERA, files_for, jpeg_rgb, npy_bytes

REQUIRED = {"request_id", "model", "table_depth_m", "timings_ms", "grasps", "job_id"}


def check_answer(body: dict, top_k: int, w: int = 640, h: int = 480, world: bool = False) -> None:
    assert REQUIRED <= set(body)
    assert set(body["model"]) >= {"name", "version", "sha256"} and len(body["model"]["sha256"]) == 64
    assert set(body["timings_ms"]) >= {"decode", "preprocess", "inference", "postprocess", "total"}
    assert all(v >= 0 for v in body["timings_ms"].values())
    assert body["timings_ms"]["total"] >= body["timings_ms"]["inference"]
    assert 1 <= len(body["grasps"]) <= top_k
    assert body["table_depth_m"] == pytest.approx(1.0, abs=0.01)
    qs = [g["quality"] for g in body["grasps"]]
    assert qs == sorted(qs, reverse=True)
    for i, g in enumerate(body["grasps"], start=1):
        assert g["rank"] == i
        p = g["pixel"]
        assert 0 <= p["x"] < w and 0 <= p["y"] < h and p["width_px"] > 0
        assert -math.pi / 2 - 1e-9 < p["angle_rad"] <= math.pi / 2 + 1e-9
        # pixel coordinates are in the uploaded image: inside the default centred crop
        assert 170 <= p["x"] < 470 and 90 <= p["y"] < 390
        hd = g["height"]
        assert set(hd) == {"predicted_m", "measured_m", "sigma_m", "fused_m"}
        if body["model"]["name"] == "fsg":  # its height head predicts its own spread (1 sigma, m)
            assert hd["sigma_m"] is not None and 0 < hd["sigma_m"] < 1.0
        else:
            assert hd["sigma_m"] is None
        # the fused estimate is the reading where it agrees with h* (fsg.height_fusion), else h*
        if hd["measured_m"] is not None and abs(hd["measured_m"] - hd["predicted_m"]) <= max(0.01, hd["sigma_m"] or 0):
            assert min(hd["measured_m"], hd["predicted_m"]) - 1e-9 <= hd["fused_m"] <= \
                max(hd["measured_m"], hd["predicted_m"]) + 1e-9
        else:
            assert hd["fused_m"] == pytest.approx(hd["predicted_m"])
        assert g["primitive"]["id"] in (1, 2) and g["primitive"]["name"] in ("flat_small", "normal")
        assert math.isfinite(g["primitive"]["close_height_m"])
        if world:
            wd = g["world"]
            assert set(wd) >= {"x", "y", "z", "yaw_rad", "width_m"} and wd["width_m"] > 0
            # camera at (0, 0, 1) looking down: world x = (u - cx) z / fx
            z = 1.0 - wd["z"]
            assert wd["x"] == pytest.approx((p["x"] - 324.0) * z / 609.7, abs=2e-3)
            assert wd["y"] == pytest.approx(-(p["y"] - 227.5) * z / 608.6, abs=2e-3)
        else:
            assert g["world"] is None


def test_grasp_png_ranked_fields(client, scene):
    r = client.post("/grasp", files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"]),
                    params={"top_k": 5})
    assert r.status_code == 200, r.text
    body = r.json()
    check_answer(body, 5)
    assert body["model"]["name"] == "fsg" and body["job_id"] is None
    # the metric view of the card: 1.4 mm/px on the table, its outline in the uploaded image's pixels
    roi = body["roi"]
    assert roi["ground_resolution_m"] == pytest.approx(0.0014)
    (x0, y0), (x1, _), (_, y2) = roi["corners_px"][0], roi["corners_px"][1], roi["corners_px"][2]
    assert x1 - x0 == pytest.approx(299 * 0.0014 * 609.7 / 1.0, rel=0.02)  # table 1.0 m away
    assert y2 - y0 == pytest.approx(299 * 0.0014 * 608.6 / 1.0, rel=0.02)
    assert r.headers["x-request-id"] == body["request_id"]


def test_v1_route_npy_depth_jpeg_rgb_world_pose(client, scene):
    cam = {**scene["camera"], "T_world_camera": T_WORLD_CAMERA}
    files = files_for(jpeg_rgb(scene["rgb"]), scene["depth_npy"], cam, depth_name="depth.npy")
    r = client.post("/v1/grasp", files=files, params={"top_k": 3}, headers={"X-Request-ID": "abc-123"})
    assert r.status_code == 200, r.text
    body = r.json()
    check_answer(body, 3, world=True)
    assert body["request_id"] == "abc-123"


@pytest.mark.parametrize("model", ["ggcnn2-rgbd", "ggcnn2-depth"])
def test_baseline_models(client, scene, model):
    r = client.post("/grasp", files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"]),
                    params={"model": model, "top_k": 2})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["model"]["name"] == model
    check_answer(body, 2)
    # no height head: h* falls back to the measured height
    g = body["grasps"][0]
    assert g["height"]["predicted_m"] == pytest.approx(g["height"]["measured_m"] or 0.0, abs=1e-9)


def test_roi_moves_the_crop_and_overlay(client, scene):
    r = client.post("/grasp", files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"]),
                    params={"roi": "0,0", "overlay": "true"})
    assert r.status_code == 200, r.text
    body = r.json()
    for g in body["grasps"]:
        assert 0 <= g["pixel"]["x"] < 300 and 0 <= g["pixel"]["y"] < 300
    png = base64.b64decode(body["overlay_png_base64"])
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (480, 640, 3)
    assert not np.array_equal(img[..., ::-1], scene["rgb"])  # grasps are drawn


def test_avoid_moves_the_answer_off_a_failed_grasp(client, scene):
    """The cell's memory of a failed grasp: with its pixel in `avoid`, no answered grasp lies within
    avoid_radius_m of it on the table, and the others keep their rank order."""
    files = files_for(scene["rgb_png"], scene["depth_png"], scene["camera"])
    first = client.post("/grasp", files=files, params={"top_k": 5})
    assert first.status_code == 200, first.text
    gs = first.json()["grasps"]
    top = gs[0]["pixel"]
    radius_m = 0.03
    r_px = radius_m * 609.7 / 1.0  # the table 1 m away
    r = client.post("/grasp", files=files, params={"top_k": 5, "avoid": f"{top['x']:.1f},{top['y']:.1f}",
                                                   "avoid_radius_m": radius_m})
    assert r.status_code == 200, r.text
    again = r.json()["grasps"]
    assert again, "the scene has grasps away from the avoided one"
    for g in again:  # the view maps source pixels through a homography: allow a pixel
        assert math.hypot(g["pixel"]["x"] - top["x"], g["pixel"]["y"] - top["y"]) > r_px - 1.5
    # the grasps of the first answer that lie well clear of the disc are answered again, in order
    far = [(g["pixel"]["x"], g["pixel"]["y"]) for g in gs
           if math.hypot(g["pixel"]["x"] - top["x"], g["pixel"]["y"] - top["y"]) > r_px + 15]
    kept = [(g["pixel"]["x"], g["pixel"]["y"]) for g in again]
    assert [p for p in kept if p in far] == [p for p in far if p in kept]
    # the overlay draws the avoided disc (magenta) around the avoided pixel, at its radius
    def magenta(body):
        img = cv2.imdecode(np.frombuffer(base64.b64decode(body["overlay_png_base64"]), np.uint8), cv2.IMREAD_COLOR)
        ys, xs = np.nonzero((img[..., 0] > 150) & (img[..., 1] < 60) & (img[..., 2] > 150))
        return np.hypot(xs - top["x"], ys - top["y"])

    drawn = client.post("/grasp", files=files, params={"top_k": 5, "avoid": f"{top['x']:.1f},{top['y']:.1f}",
                                                       "avoid_radius_m": radius_m, "overlay": "true"})
    ring = magenta(drawn.json())
    assert np.sum(np.abs(ring - r_px) < 3) > 50  # the circle
    assert magenta(client.post("/grasp", files=files, params={"overlay": "true"}).json()).size == 0
    # an empty list avoids nothing
    blank = client.post("/grasp", files=files, params={"top_k": 5, "avoid": " ; "})
    assert blank.status_code == 200 and blank.json()["grasps"] == gs


def test_given_table_plane_is_used(client, scene):
    cam = {**scene["camera"], "table_plane": [0.0, 0.0, -1.0, 0.9]}  # table at 0.9 m
    r = client.post("/grasp", files=files_for(scene["rgb_png"], scene["depth_png"], cam))
    assert r.status_code == 200, r.text
    assert r.json()["table_depth_m"] == pytest.approx(0.9, abs=1e-6)


def test_uint16_depth_scale(client, scene):
    d = np.round(scene["depth"] / 0.0001).astype(np.uint16)  # 0.1 mm units
    ok, buf = cv2.imencode(".png", d)
    cam = {**scene["camera"], "depth_scale": 0.0001}
    r = client.post("/grasp", files=files_for(scene["rgb_png"], buf.tobytes(), cam))
    assert r.status_code == 200, r.text
    assert r.json()["table_depth_m"] == pytest.approx(1.0, abs=0.01)


def test_temporal_stream(client, scene):
    for _ in range(3):
        r = client.post("/grasp", files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"]),
                        params={"stream": "cam-1"})
        assert r.status_code == 200, r.text


def test_stream_keeps_its_fitted_table_plane(client, scene):
    """A stream's table plane is fitted once and reused (re-fitted every 30 frames): a frame of the
    same stream whose table moved 5 cm still reports the first plane; a request without a stream
    fits the new one."""
    from fsg_inference.pipeline import PLANE_REFIT_FRAMES

    assert PLANE_REFIT_FRAMES > 1
    lower = np.where(scene["depth"] > 0, scene["depth"] + 0.05, 0).astype(np.float32)
    far = {"depth": ("d.npy", npy_bytes(lower), "application/octet-stream")}

    def post(depth_files, stream):
        files = files_for(scene["rgb_png"], scene["depth_png"], scene["camera"])
        files.update(depth_files)
        r = client.post("/grasp", files=files, params={"stream": stream} if stream else {})
        assert r.status_code == 200, r.text
        return r.json()["table_depth_m"]

    assert post({}, "cam-plane") == pytest.approx(1.0, abs=0.01)
    assert post(far, "cam-plane") == pytest.approx(1.0, abs=0.01)  # the cached plane
    assert post(far, None) == pytest.approx(1.05, abs=0.01)  # no stream: fitted anew


def test_models_endpoint(client, models_dir):
    r = client.get("/v1/models")
    assert r.status_code == 200
    cards = {m["name"]: m for m in r.json()["models"]}
    assert set(cards) == {"fsg", "ggcnn2-rgbd", "ggcnn2-depth"}
    for _name, c in cards.items():
        assert c["warm"] is True and len(c["sha256"]) == 64
        assert c["input"]["channels"][0] == "depth"


def test_npy_depth_equals_png_depth(client, scene):
    """Both depth encodings of the same frame give the same answer (1 mm quantisation aside)."""
    q = np.round(scene["depth"] * 1000) / 1000
    a = client.post("/grasp", files=files_for(scene["rgb_png"], npy_bytes(q.astype(np.float32)), scene["camera"],
                                              depth_name="d.npy")).json()
    b = client.post("/grasp", files=files_for(scene["rgb_png"], scene["depth_png"], scene["camera"])).json()
    def flat(body):
        return [v for g in body["grasps"] for v in (g["pixel"]["x"], g["pixel"]["y"], g["pixel"]["width_px"])]

    assert flat(a) == pytest.approx(flat(b), abs=1e-3)
