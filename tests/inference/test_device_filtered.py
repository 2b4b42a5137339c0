"""A stream filtered on the device (RealSense post-processing, `fsg camera run --device-filters`):
camera.depth_filtered true turns the service's own spatial and temporal depth filters off for it
(issue 18). Real app under uvicorn, random-weight models: any change of the network's input shows
in the answer's floats."""

from __future__ import annotations

import httpx
import numpy as np
import pytest

from .helpers import D435, box_scene, files_for, npy_bytes, png_rgb


@pytest.fixture(scope="module")
def srv(make_server):
    return make_server()


def _grasps(srv, rgb, depth, filtered: bool, stream: str | None = None) -> list[dict]:
    """The ranked grasps; the table plane is given (a stream would otherwise keep its first fit)."""
    cam = {**D435, "table_plane": [0.0, 0.0, 1.0, -1.0]}
    if filtered:
        cam["depth_filtered"] = True
    params = {"top_k": 5, "model": "ggcnn2-depth", **({"stream": stream} if stream else {})}
    r = httpx.post(srv.url + "/grasp", params=params, timeout=60,
                   files=files_for(png_rgb(rgb), npy_bytes(depth), cam, "depth.npy"))
    assert r.status_code == 200, r.text
    return r.json()["grasps"]


def test_the_spatial_filter_is_off_for_a_device_filtered_frame(srv):
    noisy_rgb, noisy = box_scene(seed=2)  # 1 mm noise: the spatial filter smooths it
    assert _grasps(srv, noisy_rgb, noisy, True) != _grasps(srv, noisy_rgb, noisy, False)
    flat = np.full((480, 640), 1.0, np.float32)  # no noise: the spatial filter changes nothing
    flat[200:260, 290:350] = 0.95
    assert _grasps(srv, noisy_rgb, flat, True) == _grasps(srv, noisy_rgb, flat, False)


def test_the_temporal_filter_is_off_for_a_device_filtered_stream(srv):
    rgb, first = box_scene(seed=3)
    second = first.copy()
    second[second > 0] += 0.005  # 5 mm further: within the temporal filter's delta, it blends
    filters = srv.app.state.fsg.filters
    # filtered on the device: the second frame ranks as if it came alone, no filter state is kept
    _grasps(srv, rgb, first, True, stream="dev")
    assert _grasps(srv, rgb, second, True, stream="dev") == _grasps(srv, rgb, second, True)
    assert filters._nbytes(filters.get("dev")) == 0
    # the same frames unfiltered: the service's temporal filter blends them
    _grasps(srv, rgb, first, False, stream="raw")
    assert _grasps(srv, rgb, second, False, stream="raw") != _grasps(srv, rgb, second, False)
    assert filters._nbytes(filters.get("raw")) > 0
