"""The worker on the fake robot (fake_adapter.py): its Zenoh entities, intake, job runner and
status publishing, without PyBullet; the capabilities it does not offer stay unregistered."""

from __future__ import annotations

import uuid

import pytest
from fsg.net import free_port
from fsg.schemas import FrameInfo, GraspPlan, PlanGrasp, PlanHeights

from .fake_adapter import FakeAdapter


class FakeCell:
    def __init__(self, tmp_path, adapter: FakeAdapter, **config):
        from fsg_executor.client import ExecutorClient
        from fsg_executor.config import ExecutorConfig, ZenohSettings
        from fsg_executor.grasp_sequence import MotionConfig
        from fsg_executor.worker import Worker

        endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.adapter = adapter
        cfg = ExecutorConfig(executor_id="fake1", journal_path=tmp_path / "journal.sqlite",
                             zenoh=ZenohSettings(listen=[endpoint]), motion=MotionConfig(hold_s=0.0), **config)
        self.worker = Worker(cfg, adapter).start()
        self.client = ExecutorClient("cell1", connect=[endpoint])
        self.client.wait_for_executor("fake1", timeout=15)

    def close(self):
        self.client.close()
        self.worker.stop()


@pytest.fixture
def fake_cell(tmp_path):
    cells = []

    def make(**kw):
        cells.append(FakeCell(tmp_path / str(len(cells)), FakeAdapter(**kw)))
        return cells[-1]

    yield make
    for c in cells:
        c.close()


def plan(**kw) -> GraspPlan:
    fields = dict(job_id=uuid.uuid4().hex, grasp=PlanGrasp(x=0.02, y=-0.03, z=0.05, yaw_rad=0.3, width_m=0.06),
                  heights=PlanHeights(predicted_m=0.05, measured_m=0.05), frame=FrameInfo())
    fields.update(kw)
    return GraspPlan(**fields)


def test_a_plan_runs_the_full_ordered_sequence_on_the_fake_robot(fake_cell):
    cell = fake_cell()
    events = cell.client.execute(plan(), timeout=30)
    assert [e.state.value for e in events] == ["accepted", "moving", "approaching", "closing", "lifting",
                                               "placing", "succeeded"]
    assert [e.seq for e in events] == list(range(7))
    assert events[0].primitive.name == "normal" and events[3].primitive is not None
    assert "object" not in events[-1].detail  # no simulated world judged it
    assert cell.adapter.calls[-1][0] == "home"
    state = cell.client.state("fake1")[0]
    assert state.adapter == "fake" and state.state == "idle" and state.objects_on_table is None


def test_an_empty_hand_fails_the_lift_and_the_arm_retreats(fake_cell):
    cell = fake_cell(holds=False)
    final = cell.client.execute(plan(), timeout=30)[-1]
    assert final.state.value == "failed" and final.reason.startswith("object not lifted")
    assert cell.adapter.calls[-1][0] == "home"


def test_a_rejected_plan_never_moves_the_arm(fake_cell):
    cell = fake_cell()
    moves = cell.adapter.motion_count
    events = cell.client.execute(plan(grasp=PlanGrasp(x=0.45, y=0.0, z=0.05, yaw_rad=0.0, width_m=0.06)), timeout=30)
    assert [e.state.value for e in events] == ["failed"]
    assert events[0].reason.startswith("grasp.x: 0.450 m outside the workspace")
    assert cell.adapter.motion_count == moves and cell.worker.executed == []


def test_plain_execution_closes_below_the_depth_derived_height(fake_cell):
    cell = fake_cell()
    events = cell.client.execute(plan(use_primitives=False, z_rule="measured"), timeout=30)
    assert events[0].primitive.reason.startswith("plain execution: close 15.0 mm")
    assert events[-1].state.value == "succeeded"


def test_no_camera_or_reset_service_without_the_capabilities(fake_cell):
    cell = fake_cell()
    with pytest.raises(TimeoutError):
        cell.client.capture("sim0", timeout=1.0)
    with pytest.raises(TimeoutError):
        cell.client.reset_scene("fake1", ["box"], timeout=1.0)
