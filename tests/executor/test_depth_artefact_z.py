"""A depth spike below the table moves the depth-derived z, not the primitive's closing height:
plain plans (z decides the depth of the hand) are rejected, primitive plans are judged by their
closing height."""

from __future__ import annotations

from fsg.schemas import GraspPlan, PlanGrasp

from .helpers import family_spec, place, truth_plan


def test_spike_below_table_rejects_plain_plan_but_not_primitive_plan(cell):
    spec = family_spec("box")
    body = place(cell.world, spec)
    good = truth_plan(cell.world, body, spec)
    g = good.grasp.model_dump()
    g["z"] = -0.13  # a specular spike read 13 cm below the table
    plain = GraspPlan(**{**good.model_dump(), "job_id": "spike-plain", "grasp": PlanGrasp(**g),
                         "use_primitives": False})
    ev = cell.client.execute(plain, timeout=20)
    assert [e.state.value for e in ev] == ["failed"] and "grasp.z" in ev[0].reason

    prim = GraspPlan(**{**good.model_dump(), "job_id": "spike-primitive", "grasp": PlanGrasp(**g),
                        "heights": {"predicted_m": good.heights.predicted_m, "measured_m": -0.13}})
    ev = cell.client.execute(prim, timeout=60)
    assert ev[0].state.value == "accepted", [(e.state.value, e.reason) for e in ev]
    assert ev[-1].final and ev[1].state.value == "moving"


def test_closing_height_above_the_workspace_is_rejected(cell):
    spec = family_spec("box")
    body = place(cell.world, spec)
    good = truth_plan(cell.world, body, spec)
    tall = GraspPlan(**{**good.model_dump(), "job_id": "too-tall",
                        "heights": {"predicted_m": 0.45, "measured_m": 0.45}})
    ev = cell.client.execute(tall, timeout=20)
    assert [e.state.value for e in ev] == ["failed"] and "closing height" in ev[0].reason
