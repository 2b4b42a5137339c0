"""fsg.primitives.choose_primitive: the one primitive choice of a plan (the executor's intake)."""

import math

from fsg.primitives import HandConstants, Primitive, choose_primitive, select_primitive


def test_with_the_primitives_it_is_select_primitive():
    hand = HandConstants()
    for h_pred, h_meas, sigma in ((0.004, 0.003, None), (0.06, 0.05, None), (0.05, math.nan, 0.006)):
        assert choose_primitive(h_pred, h_meas, hand, h_sigma=sigma) == select_primitive(h_pred, h_meas, hand,
                                                                                          h_sigma=sigma)


def test_plain_execution_closes_grip_depth_below_the_depth_derived_height():
    hand = HandConstants()
    c = choose_primitive(0.0, None, hand, use_primitives=False, z_above_table_m=0.05)
    assert c.primitive == Primitive.NORMAL and math.isclose(c.close_height, 0.05 - hand.grip_depth)
    assert not c.close_while_lifting and c.reason.startswith("plain execution: close 15.0 mm")
    assert choose_primitive(0.0, None, hand, use_primitives=False, z_above_table_m=0.01).close_height == hand.z1
    assert choose_primitive(0.0, None, hand, use_primitives=False).close_height == hand.z1  # no height: z1
