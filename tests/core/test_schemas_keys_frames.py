"""Message schemas, Zenoh keys and the binary RGB-D frame layout."""

import json
import struct

import numpy as np
import pytest
from fsg import keys
from fsg.frames import HEADER_SIZE, FrameError, RGBDFrame, decode_frame, encode_frame
from fsg.geometry import D435_640x480
from fsg.schemas import (
    CameraInfo,
    ControlCommand,
    FrameInfo,
    GraspPlan,
    JobState,
    PlanGrasp,
    PlanHeights,
    StatusEvent,
    dumps,
    loads,
)
from pydantic import ValidationError


def _plan(**kw):
    return GraspPlan(job_id="job-1", grasp=PlanGrasp(x=0.0, y=0.0, z=0.02, yaw_rad=0.3, width_m=0.05),
                     heights=PlanHeights(predicted_m=0.02, measured_m=0.019), frame=FrameInfo(), **kw)


def test_plan_roundtrip_json():
    p = _plan()
    q = loads(GraspPlan, dumps(p))
    assert q == p
    assert json.loads(dumps(p))["schema_version"] == 1


def test_schema_version_enforced():
    payload = json.loads(dumps(_plan()))
    payload["schema_version"] = 99
    with pytest.raises(ValidationError, match="schema_version"):
        GraspPlan.model_validate(payload)


def test_plan_rejects_bad_fields():
    with pytest.raises(ValidationError, match="width_m"):
        GraspPlan(job_id="j", grasp=PlanGrasp(x=0, y=0, z=0, yaw_rad=0, width_m=-0.01),
                  heights=PlanHeights(predicted_m=0.0), frame=FrameInfo())
    with pytest.raises(ValidationError, match="job_id"):
        _plan().model_copy(update={}).model_validate({**json.loads(dumps(_plan())), "job_id": "a/b"})


def test_height_sigma_is_optional_and_validated():
    assert _plan().heights.sigma_m is None  # plans without it (older senders) still parse
    p = _plan().model_copy(update={"heights": PlanHeights(predicted_m=0.05, measured_m=None, sigma_m=0.004)})
    assert loads(GraspPlan, dumps(p)).heights.sigma_m == 0.004
    for bad in ('-0.001', 'NaN', 'Infinity'):
        payload = dumps(p).decode().replace('"sigma_m":0.004', f'"sigma_m":{bad}')
        with pytest.raises(ValidationError, match="sigma_m"):
            loads(GraspPlan, payload)
    from fsg.schemas import GraspOut, Heights

    assert list(Heights.model_fields) == ["predicted_m", "measured_m", "sigma_m", "fused_m"]  # new fields last
    assert Heights(predicted_m=0.05, measured_m=None).sigma_m is None
    assert Heights(predicted_m=0.05, measured_m=None).fused_m is None  # older producers still parse
    assert GraspOut.model_json_schema()["$defs"]["Heights"]["properties"]["sigma_m"]


def test_camera_info_validation():
    CameraInfo(fx=600, fy=600, cx=320, cy=240)
    with pytest.raises(ValidationError, match="fx"):
        CameraInfo(fx=-1, fy=600, cx=320, cy=240)
    with pytest.raises(ValidationError, match="rigid"):
        CameraInfo(fx=600, fy=600, cx=320, cy=240, T_world_camera=[[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]])
    with pytest.raises(ValidationError):
        CameraInfo.model_validate_json('{"fx": NaN, "fy": 600, "cx": 320, "cy": 240}')


def test_status_and_control():
    with pytest.raises(ValidationError, match="reason"):
        StatusEvent(job_id="j", seq=3, state=JobState.FAILED)
    e = StatusEvent(job_id="j", seq=0, state="accepted")
    assert not e.final and StatusEvent(job_id="j", seq=1, state="cancelled").final
    with pytest.raises(ValidationError):
        ControlCommand(command="cancel")
    assert ControlCommand(command="stop").job_id is None


def test_keys():
    assert keys.plans("cell1") == "fsg/cell1/plans"
    assert keys.status("c", "j1") == "fsg/c/status/j1"
    assert keys.job_id_from_status_key(keys.status("c", "j1")) == "j1"
    assert keys.executor_state("c", "ex") == "fsg/c/executor/ex/state"
    assert keys.camera_frame("c", "sim") == "fsg/c/camera/sim/frame"
    assert keys.camera_liveliness("c", "cam0") == "fsg/c/camera/cam0"  # the camera node's token
    assert keys.grasp("c") == "fsg/c/grasp" and keys.inference_grasp("c", "r1") == "fsg/c/inference/r1/grasp"
    assert keys.replica_id_from_liveliness_key(keys.inference_liveliness("c", "r1")) == "r1"
    with pytest.raises(ValueError):
        keys.replica_id_from_liveliness_key("fsg/c/executor/r1")
    with pytest.raises(ValueError):
        keys.status("c", "a/b")
    with pytest.raises(ValueError):
        keys.plans("*")


@pytest.mark.parametrize("dtype", [np.float32, np.uint16])
def test_frame_roundtrip(dtype):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    depth = (rng.random((48, 64)) * (1000 if dtype == np.uint16 else 1.0)).astype(dtype)
    T = np.eye(4)
    T[:3, 3] = [0, 0, 1]
    f = RGBDFrame(rgb, depth, D435_640x480, T, (0.0, 0.0, -1.0, 1.0), 123, "sim")
    blob = encode_frame(f)
    assert len(blob) == HEADER_SIZE + rgb.nbytes + depth.nbytes
    g = decode_frame(blob)
    assert np.array_equal(g.rgb, rgb) and np.array_equal(g.depth, depth) and g.depth.dtype == dtype
    assert g.intrinsics.fx == D435_640x480.fx and g.stamp_ns == 123 and g.camera_id == "sim"
    assert np.allclose(g.T_world_camera, T) and g.table_plane == (0.0, 0.0, -1.0, 1.0)
    # the header is plain little-endian: a non-Python reader can parse it with the documented offsets
    assert blob[:4] == b"FSGF" and struct.unpack_from("<II", blob, 8) == (64, 48)
    assert g.depth_filtered is False and struct.unpack_from("<H", blob, 6)[0] == 3


def test_frame_says_its_depth_was_filtered_on_the_device():
    f = RGBDFrame(np.zeros((4, 4, 3), np.uint8), np.ones((4, 4), np.uint16), D435_640x480, depth_filtered=True)
    blob = encode_frame(f)
    assert struct.unpack_from("<H", blob, 6)[0] == 4  # flags bit2, no extrinsic, no plane
    g = decode_frame(blob)
    assert g.depth_filtered is True and g.T_world_camera is None and g.table_plane is None


def test_frame_errors():
    f = RGBDFrame(np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.float32), D435_640x480)
    blob = encode_frame(f)
    with pytest.raises(FrameError, match="magic"):
        decode_frame(b"XXXX" + blob[4:])
    with pytest.raises(FrameError):
        decode_frame(blob[:-1])
    with pytest.raises(FrameError):
        decode_frame(blob[:10])
    with pytest.raises(FrameError):
        encode_frame(RGBDFrame(np.zeros((4, 4, 3), np.uint8), np.zeros((4, 5), np.float32), D435_640x480))
