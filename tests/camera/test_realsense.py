"""The RealSense driver against a fake of the pyrealsense2 classes it uses (no camera here),
whose signatures are checked against the installed bindings; the node's reconnection after a
simulated unplug, with its log lines and liveliness token."""

from __future__ import annotations

import inspect
import re

import numpy as np
import pytest
from fsg import keys
from fsg.camera.node import CameraNode
from fsg.camera.realsense import RealSenseSource
from fsg.camera.source import CameraError, CameraInputError, DeviceLost
from fsg.frames import decode_frame
from fsg.keys import camera_liveliness

from . import fake_realsense as fake
from .helpers import client_session, endpoint, node_conf, query_frame, wait_until

# (class name, methods) of pyrealsense2 that fsg.camera.realsense calls; "__init__" = the constructor
USED = {
    "pipeline": ["__init__", "start", "stop", "wait_for_frames"],
    "config": ["__init__", "enable_stream", "enable_device"],
    "pipeline_profile": ["get_device", "get_stream"],
    "device": ["first_depth_sensor", "get_info"],
    "depth_sensor": ["get_depth_scale"],
    "stream_profile": ["as_video_stream_profile", "fps"],
    "video_stream_profile": ["get_intrinsics"],
    "align": ["__init__", "process"],
    "composite_frame": ["get_color_frame", "get_depth_frame"],
    "frame": ["get_data", "as_frameset", "__bool__"],
    "filter": ["process"],
    "spatial_filter": ["__init__"],
    "temporal_filter": ["__init__"],
    "hole_filling_filter": ["__init__"],
    "disparity_transform": ["__init__"],
    "context": ["__init__"],
}
ENUMS = {"stream": ["color", "depth"], "format": ["rgb8", "z16"], "camera_info": ["name", "serial_number"]}
INTRINSICS = ["fx", "fy", "ppx", "ppy", "width", "height", "coeffs"]


def _real_params(cls, name) -> list[list[str]]:
    """Parameter names of each overload of a pybind11 method, from its docstring."""
    doc = getattr(cls, name).__doc__ or ""
    sigs = re.findall(rf"{name}\(self: [^,)]+(?:, )?(.*?)\) ->", doc)
    # a hyphen is no Python name (context's "json-settings"); the driver passes no such argument by name
    return [[p.split(":")[0].strip().replace("-", "_") for p in s.split(", ") if p] for s in sigs]


def _import_rs():
    try:
        import pyrealsense2 as rs
    except ImportError as exc:  # not installed, or libusb-1.0 missing
        pytest.skip(f"pyrealsense2 not importable: {exc}")
    return rs


def test_fake_matches_the_real_pyrealsense2_signatures():
    rs = _import_rs()
    for cls_name, names in USED.items():
        real, mock = getattr(rs, cls_name), getattr(fake, cls_name)
        for name in names:
            assert hasattr(real, name), f"pyrealsense2.{cls_name} has no {name}"
            if name == "__bool__":
                continue
            fake_params = [p for p in inspect.signature(getattr(mock, name)).parameters if p != "self"]
            overloads = _real_params(real, name)
            assert fake_params in overloads, f"{cls_name}.{name}: fake {fake_params} vs real {overloads}"
    for enum_name, members in ENUMS.items():
        for m in members:
            assert hasattr(getattr(rs, enum_name), m), f"pyrealsense2.{enum_name}.{m}"
            assert hasattr(getattr(fake, enum_name), m)
    k = fake.intrinsics()
    for attr in INTRINSICS:
        assert hasattr(rs.intrinsics(), attr) and hasattr(k, attr), attr
    # the module-level names the driver looks up
    for name in vars(fake.module()):
        assert hasattr(rs, name), name


@pytest.fixture
def device():
    d = fake.FakeDevice()
    fake.plug(d)
    yield d
    fake._DEVICES.clear()


def test_frames_carry_the_device_intrinsics_scale_and_alignment(device):
    device.depth_scale = 0.000125  # an L515-like / high-accuracy preset scale
    src = RealSenseSource(640, 480, 30, rs=fake.module())
    src.open()
    f = src.read(1.0)
    k = f.intrinsics
    assert (k.fx, k.fy, k.cx, k.cy, k.width, k.height) == (615.2, 614.9, 321.7, 238.4, 640, 480)
    assert k.depth_scale == 0.000125
    assert f.rgb.shape == (480, 640, 3) and f.rgb.dtype == np.uint8 and f.depth.dtype == np.uint16
    assert f.depth_m()[240, 320] == pytest.approx(0.96, abs=1e-3) and f.depth_m()[0, 0] == 0
    assert fake.LAST["aligned_to"] is fake.stream.color and fake.LAST["filtered"] == ()
    assert "serial 123456789012" in src.describe() and "device filters off" in src.describe()
    assert f.depth_filtered is False  # the service filters this depth itself
    src.close()
    assert not device.streaming


def test_device_filters_run_before_the_alignment(device):
    src = RealSenseSource(rs=fake.module(), filters=True)
    src.open()
    f = src.read(1.0)
    assert fake.LAST["filtered"] == ("to_disparity", "spatial", "temporal", "to_depth", "hole_filling")
    assert f.depth_filtered is True  # so the service skips its own filters
    src.close()


def test_a_device_filtered_stream_says_so_in_every_served_frame(device):
    ep = endpoint()
    with CameraNode(RealSenseSource(rs=fake.module(), filters=True), "rscell", "cam0", node_conf(ep)) as node:
        assert node.wait_streaming(5.0)
        s = client_session(ep)
        try:
            payload, err = None, None
            assert wait_until(lambda: query_frame(s, keys.camera_frame("rscell", "cam0"))[0] is not None, 10.0)
            payload, err = query_frame(s, keys.camera_frame("rscell", "cam0"))
        finally:
            s.close()
    assert err is None and decode_frame(payload).depth_filtered is True


def test_open_errors(device):
    device.plugged = False
    with pytest.raises(CameraError, match="No device connected"):
        RealSenseSource(rs=fake.module()).open()
    device.plugged = True
    with pytest.raises(CameraError, match="1280x720 @ 30 Hz"):
        RealSenseSource(1280, 720, rs=fake.module()).open()
    with pytest.raises(CameraError, match="serial 999"):
        RealSenseSource(serial="999", rs=fake.module()).open()
    with pytest.raises(CameraInputError, match="width"):
        RealSenseSource(width=0, rs=fake.module())


def test_unplug_during_read_is_device_lost(device):
    src = RealSenseSource(rs=fake.module())
    src.open()
    src.read(1.0)
    device.plugged = False
    with pytest.raises(DeviceLost, match="didn't arrive"):
        src.read(0.1)
    src.close()


def test_without_pyrealsense2_the_error_names_the_extra(monkeypatch):
    import builtins
    real_import = builtins.__import__

    def no_rs(name, *a, **kw):
        if name == "pyrealsense2":
            raise ImportError("No module named 'pyrealsense2'")
        return real_import(name, *a, **kw)

    monkeypatch.setattr(builtins, "__import__", no_rs)
    with pytest.raises(CameraInputError, match=r"fsg-cell\[realsense\]"):
        RealSenseSource().open()


def test_node_reconnects_after_an_unplug(device, caplog_info):
    ep = endpoint()
    cell, cam = "cell1", "rs0"
    key = keys.camera_frame(cell, cam)
    node = CameraNode(RealSenseSource(rs=fake.module()), cell, cam, node_conf(ep), read_timeout_s=0.3,
                      reconnect_s=0.05, reconnect_max_s=0.2)
    with node:
        s = client_session(ep)
        try:
            def alive():
                return any(r.ok is not None for r in s.liveliness().get(camera_liveliness(cell, cam), timeout=1.0))

            assert node.wait_streaming(10.0) and wait_until(alive, 5.0)
            f = decode_frame(query_frame(s, key)[0])
            assert f.intrinsics.fx == 615.2 and f.intrinsics.depth_scale == 0.001 and f.camera_id == cam
            device.plugged = False  # unplug
            assert wait_until(lambda: not node.streaming, 5.0)
            assert wait_until(lambda: not alive(), 5.0)
            payload, err = query_frame(s, key)
            assert payload is None and "device lost, reconnecting" in err
            assert wait_until(lambda: "reconnect attempt 2 failed" in caplog_info.text, 5.0)
            n = node.frames
            device.plugged = True  # plug back
            assert wait_until(lambda: node.streaming and node.frames > n, 10.0)
            assert wait_until(alive, 5.0)
            assert decode_frame(query_frame(s, key)[0]).rgb.shape == (480, 640, 3)
        finally:
            s.close()
    text = caplog_info.text
    assert "camera rs0: device lost (Frame didn't arrive within 300)" in text
    assert "liveliness token withdrawn, reconnecting" in text
    assert "No device connected" in text and "camera rs0: device back after" in text
    assert text.count("camera rs0: streaming: RealSense") == 2
    assert node.reconnects == 1 and device.starts == 2 and not device.streaming
