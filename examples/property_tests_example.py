"""Property-based tests of YOUR OWN model function with robustpiezo.testing.

Run it as a script (``python examples/property_tests_example.py``): it runs the
hypothesis tests defined below and prints what each checked. The same functions are
ordinary pytest tests if you copy them into your own test suite.

The model function below is written once, with operators and ``robustpiezo.numeric``,
so it runs on floats, on kernel ``Interval`` boxes and on the kit's rigorous 50-digit
reference numbers. The inclusion property -- for every point of the box, the value at
the point lies in the enclosure computed on the box -- then takes three lines.
"""

from __future__ import annotations

from hypothesis import given, settings

from robustpiezo import model, numeric
from robustpiezo.intervals import Interval
from robustpiezo.testing import (
    EnclosureViolation,
    assert_encloses,
    box_and_point,
    physical_boxes,
    tolerance_box,
)


def gripper_stiffness_margin(p):
    """A user's own quantity (N/m): the blocking stiffness F_b/y of the actuator minus
    a spring load k = 40 N/m, with the actuator's rigidity D from robustpiezo's model and
    the user's own lumped formula k_act = 3 D / L^3 (clamped-free beam, tip load).
    """
    d = model.QUANTITIES["D"].func(p)
    k_act = 3 * d / p["L"] ** 3
    return k_act - numeric.constant("40", k_act)


def sensor_bandwidth(p):
    """Another user function (Hz): the geometric mean of the charge amplifier's leakage
    corner 1/(2 pi Rp Cp) and the resonance f_r, a crude bandwidth figure (uses sqrt, pi).
    """
    corner = 1 / (2 * numeric.constant("pi", p["Rp"]) * p["Rp"] * p["Cp"])
    return numeric.sqrt(corner * model.QUANTITIES["f_r"].func(p))


# The box of the user's design: the default tolerances, and the asymmetric stack.
MY_BOX = tolerance_box(overrides={"hal": Interval(148e-6, 152e-6)})


# --- the three lines ---------------------------------------------------------------
@settings(max_examples=50, deadline=None)
@given(box_and_point(MY_BOX))
def test_gripper_margin_is_enclosed(bp):
    assert_encloses(gripper_stiffness_margin, *bp)


@settings(max_examples=50, deadline=None)
@given(box_and_point(physical_boxes()))  # random boxes over the physical ranges
def test_bandwidth_is_enclosed(bp):
    assert_encloses(sensor_bandwidth, *bp)


def test_a_wrong_enclosure_is_caught():
    """What a failure looks like: a 'bound' computed at the box midpoint only."""

    def midpoint_only(p):
        mid = {k: float(v.mid()) for k, v in p.items()}
        x = gripper_stiffness_margin(mid)
        return Interval(x, x)

    try:
        assert_encloses(midpoint_only, gripper_stiffness_margin, MY_BOX)
    except EnclosureViolation as err:
        print("    caught, as it should be:", str(err).splitlines()[0][:110], "...")
    else:  # pragma: no cover - the kit is broken if we get here
        raise AssertionError("assert_encloses accepted an unsound enclosure")


if __name__ == "__main__":
    for test in (test_gripper_margin_is_enclosed, test_bandwidth_is_enclosed, test_a_wrong_enclosure_is_caught):
        print(f"running {test.__name__}")
        test()
        print("    ok")
    print("all property tests passed")
