"""The per-stream temporal filter's memory is bounded in bytes (FSG_STREAM_STATE_MB, least recently
used streams evicted; issue 16)."""

from __future__ import annotations

import httpx
import numpy as np
from fsg_inference.pipeline import TemporalFilters

from .helpers import files_for

MB = 2**20


def test_200_distinct_streams_stay_under_the_cap():
    f = TemporalFilters(max_streams=1000, max_bytes=8 * MB)
    frame = np.full((480, 640), 1.0, np.float32)  # 2.4 MB of state each
    for i in range(200):
        st = f.get(f"cam{i}")
        with st.lock:
            st.temporal(frame)
            f.account(f"cam{i}")
        assert f.nbytes() <= 8 * MB
    assert len(f) == 3 and f.get("cam199").temporal._state is not None  # the most recent ones stay


def test_a_stream_larger_than_the_cap_is_not_kept():
    f = TemporalFilters(max_bytes=1 * MB)
    st = f.get("big")
    with st.lock:
        out = st.temporal(np.ones((600, 600), np.float32))  # 2.9 MB
        f.account("big")
    assert out.shape == (600, 600) and f.nbytes() == 0


def test_the_service_keeps_its_streams_under_the_cap(make_server, scene):
    srv = make_server(stream_state_mb=6, models=["ggcnn2-depth"], default_model="ggcnn2-depth")
    files = files_for(scene["rgb_png"], scene["depth_png"], scene["camera"])
    filters = srv.app.state.fsg.filters
    for i in range(8):
        r = httpx.post(srv.url + "/grasp", params={"stream": f"s{i}"}, files=files, timeout=30)
        assert r.status_code == 200, r.text
        assert filters.nbytes() <= 6 * MB
    assert 1 <= len(filters) < 8
    srv.stop()
