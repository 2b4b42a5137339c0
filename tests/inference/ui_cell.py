"""A small fake cell on a real loopback Zenoh peer for the tests of the operator's page: a camera
queryable serving one RGB-D frame (fsg.frames), an executor's liveliness token and state queryable,
a subscriber recording the control commands, and a put of status events."""

from __future__ import annotations

import contextlib
import queue

import numpy as np
from fsg import keys
from fsg.frames import RGBDFrame, encode_frame
from fsg.geometry import CameraIntrinsics
from fsg.schemas import ControlCommand, ExecutorState, StatusEvent, dumps, loads

from .helpers import D435, T_WORLD_CAMERA, box_scene, zenoh_peer

CELL = "uicell"


def scene_frame(**scene) -> RGBDFrame:
    rgb, depth = box_scene(**scene)
    intr = CameraIntrinsics(D435["fx"], D435["fy"], D435["cx"], D435["cy"], rgb.shape[1], rgb.shape[0], 0.001)
    return RGBDFrame(rgb, depth, intr, np.array(T_WORLD_CAMERA, float), None, 0, "cam0")


class FakeCell:
    def __init__(self, session, frame: RGBDFrame):
        self.session = session
        self.frame = frame
        self.controls: queue.Queue = queue.Queue()
        self.plans: queue.Queue = queue.Queue()
        self.frames_served = 0
        self.state = ExecutorState(executor_id="ex0", adapter="fake", state="idle", queue_capacity=8)
        self._ents = [
            session.declare_queryable(keys.camera_frame(CELL, "cam0"), self._frame),
            session.declare_queryable(keys.executor_state(CELL, "ex0"), self._state),
            session.liveliness().declare_token(keys.executor_liveliness(CELL, "ex0")),
            session.declare_subscriber(keys.control(CELL),
                                       lambda s: self.controls.put(loads(ControlCommand, s.payload.to_bytes()))),
            session.declare_subscriber(keys.plans(CELL), lambda s: self.plans.put(s.payload.to_bytes())),
        ]

    def _frame(self, query) -> None:
        self.frames_served += 1
        query.reply(keys.camera_frame(CELL, "cam0"), encode_frame(self.frame))

    def _state(self, query) -> None:
        query.reply(keys.executor_state(CELL, "ex0"), dumps(self.state))

    def put_status(self, ev: StatusEvent) -> None:
        self.session.put(keys.status(CELL, ev.job_id), dumps(ev))

    def close(self) -> None:
        for e in self._ents:
            e.undeclare()


@contextlib.contextmanager
def fake_cell(port: int):
    with zenoh_peer(listen_port=port) as z:
        cell = FakeCell(z, scene_frame())
        try:
            yield cell
        finally:
            cell.close()
