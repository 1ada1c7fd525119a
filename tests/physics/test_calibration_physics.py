"""The calibrated observer's physics (robustpiezo.physics.calibration).

Properties: a perfect calibration gives zero error for every part; each calibration
error alone gives the error derived by hand from Eqs. 12-15; the material-shift gain
agrees with the exact three-layer hand computation (tests/physics/conftest.py); the
rearranged closed form equals the step-by-step procedure; interval enclosures contain
the point values; bad calibration values are refused by name and unit.
"""

from __future__ import annotations

from fractions import Fraction as Fr

import numpy as np
import pytest

from robustpiezo import model, parameters
from robustpiezo.errors import InputError, SensorInsensitive
from robustpiezo.intervals import Interval
from robustpiezo.physics import calibration as cal
from robustpiezo.physics import sensing
from robustpiezo.physics.stack import cantilever_from_parameters

TOLERANT = ["Rp", "Cp", "C", "ibias", "d31s", "s11s", "hal", "hah", "hs", "L", "w", "s11a", "d31a"]


def part(rng: np.random.Generator, spread: float = 0.2) -> dict[str, float]:
    """A random real part around the observer design (hal = 150 um), each value +-spread."""
    p = parameters.nominal(**model.OBSERVER_DESIGN)
    for k in TOLERANT:
        p[k] *= 1 + spread * rng.uniform(-1, 1)
    p["obs_tau"] = p["Rp"] * p["Cp"]
    return p


@pytest.mark.parametrize("seed", range(5))
def test_perfect_calibration_has_no_error_for_any_part(seed):
    rng = np.random.default_rng(seed)
    p = part(rng)
    for y, t in ((1e-4, 0.0), (-2.5e-4, 1.0), (3e-4, 200.0)):
        q = {**p, "y": y, "t": t}
        assert cal.calibrated_error(q) == pytest.approx(0.0, abs=1e-18)
        assert cal.calibrated_error_direct(q) == pytest.approx(0.0, abs=1e-15)


def test_reference_error_scales_the_gain():
    # yhat = y (S + e_ref) / S: the observer believes the stroke was S + e_ref
    p = {**part(np.random.default_rng(7)), "cal_ref_error": 2e-7, "y": 2e-4, "t": 3.0}
    assert cal.calibrated_error(p) == pytest.approx(2e-4 * 2e-7 / p["cal_stroke"], rel=1e-9, abs=0)


def test_rest_noise_becomes_a_drift_of_the_estimate():
    # s0 is off by n/T (V/s); the observer integrates it: e = (n/T) t C / dp (y = 0),
    # the stroke gain being exact up to the relative error (n/T) ts / (dp S / C)
    p = {**part(np.random.default_rng(8)), "cal_rest_noise": 1e-3, "y": 0.0, "t": 5.0}
    dp = sensing.dp_voltage(cantilever_from_parameters(p))
    slope = 1e-3 / p["cal_rest_time"]
    ts = p["cal_stroke_time"]
    gain_error = slope * ts / (dp * p["cal_stroke"] / p["C"] * (1 - ts / p["obs_tau"]))
    expected = slope * 5.0 * p["C"] / dp / (1 + gain_error) * p["obs_tau"] / (p["obs_tau"] - 5.0)
    assert cal.calibrated_error(p) == pytest.approx(expected, rel=1e-9, abs=0)
    assert cal.calibrated_error_direct(p) == pytest.approx(expected, rel=1e-5, abs=0)


def test_stroke_noise_is_a_relative_gain_error():
    # uo_meas off by n: g0 off by -n/(dp S/C (1 - ts/tau)), yhat = y / (1 + that)
    p = {**part(np.random.default_rng(9)), "cal_stroke_noise": 2e-3, "y": 1e-4, "t": 0.0}
    dp = sensing.dp_voltage(cantilever_from_parameters(p))
    rel = -2e-3 / (dp * p["cal_stroke"] / p["C"] * (1 - p["cal_stroke_time"] / p["obs_tau"]))
    assert cal.calibrated_error(p) == pytest.approx(1e-4 * (1 / (1 + rel) - 1), rel=1e-9, abs=0)


def test_shift_gain_matches_the_exact_hand_stack(hand):
    # dp = 2 w (d31s/s11s)(zs - zb)/L from the printed Eq. 5, exact rationals
    base = {"hal": "150e-6"}
    shifted = {**base, "d31s": "20.6e-12", "s11s": "3.577e-10"}  # +3 %, -2 %
    a, b = hand(**base), hand(**shifted)

    def dp(g):
        return 2 * g["w"] * g["d31s"] / g["s11s"] * (g["zs"] - g["zb"]) / g["L"]

    exact = dp(b) / dp(a) - 1
    beam = cantilever_from_parameters(parameters.nominal(hal=150e-6))
    assert float(cal.shift_gain(beam, 0.03, -0.02)) == pytest.approx(float(exact), rel=1e-12, abs=0)
    assert exact != Fr(3, 100)  # the lever arm moves too: not the naive ratio


@pytest.mark.parametrize("seed", range(4))
def test_closed_form_equals_the_procedure(seed):
    rng = np.random.default_rng(100 + seed)
    for _ in range(25):
        p = part(rng)
        p.update(
            y=rng.uniform(-3e-4, 3e-4),
            t=rng.uniform(0, 100),
            F=rng.uniform(-1e-3, 1e-3),
            obs_tau=p["obs_tau"] * (1 + 0.3 * rng.uniform(-1, 1)),
            cal_ref_error=rng.uniform(-1e-6, 1e-6),
            cal_stroke_noise=rng.uniform(-1e-2, 1e-2),
            cal_rest_noise=rng.uniform(-1e-2, 1e-2),
            shift_d31s=rng.uniform(-0.1, 0.1),
            shift_s11s=rng.uniform(-0.1, 0.1),
            cal_stroke_time=rng.uniform(1e-3, 1),
        )
        direct = cal.calibrated_error_direct(p)
        # the step-by-step form loses ~1e-12 of |y| to cancellation
        assert cal.calibrated_error(p) == pytest.approx(direct, rel=1e-9, abs=1e-11 * abs(p["y"]) + 1e-18)


def test_calibrated_observer_reads_back_the_reference_stroke():
    # by construction yhat(ts) = y_ref when the tip is at the stroke (no shift)
    p = {**part(np.random.default_rng(3)), "cal_ref_error": 1e-7, "cal_stroke_noise": 5e-4, "cal_rest_noise": 1e-3}
    obs = cal.calibrate(p)
    uo = cal.stroke_reading(p)
    assert obs.estimate(uo, p["cal_stroke_time"]) == pytest.approx(p["cal_stroke"] + 1e-7, rel=1e-12, abs=0)


def test_interval_enclosure_contains_points():
    rng = np.random.default_rng(11)
    p = parameters.nominal(**model.OBSERVER_DESIGN)
    box = {k: Interval(v) for k, v in p.items()}
    widths = {"Rp": 0.2, "Cp": 0.1, "C": 0.05, "d31s": 0.1, "s11s": 0.1, "hal": 0.01}
    for k, r in widths.items():
        box[k] = Interval(p[k] * (1 - r), p[k] * (1 + r)) if p[k] > 0 else Interval(p[k] * (1 + r), p[k] * (1 - r))
    extra = {
        "y": (-3e-4, 3e-4),
        "t": (0.0, 10.0),
        "cal_ref_error": (-1e-7, 1e-7),
        "cal_stroke_noise": (-1e-3, 1e-3),
        "cal_rest_noise": (-1e-3, 1e-3),
        "shift_d31s": (-0.02, 0.02),
        "shift_s11s": (-0.02, 0.02),
    }
    for k, (lo, hi) in extra.items():
        box[k] = Interval(lo, hi)
    enc = cal.calibrated_error(box)
    for _ in range(300):
        q = {k: float(rng.uniform(float(v.lo), float(v.hi))) for k, v in box.items()}
        v = cal.calibrated_error_direct(q)
        assert float(enc.lo) <= v <= float(enc.hi)


@pytest.mark.parametrize(
    ("field", "value", "unit"),
    [("cal_stroke", 0.0, "m"), ("cal_stroke_time", 0.0, "s"), ("cal_rest_time", -1.0, "s")],
)
def test_nonpositive_procedure_values_are_refused(field, value, unit):
    p = {**part(np.random.default_rng(1)), "y": 1e-4, "t": 1.0, field: value}
    with pytest.raises(InputError) as exc:
        cal.calibrated_error(p)
    assert field in str(exc.value) and unit in str(exc.value)


def test_reference_reading_at_or_below_zero_is_refused():
    p = {**part(np.random.default_rng(1)), "y": 1e-4, "t": 1.0, "cal_ref_error": -1e-4}
    with pytest.raises(InputError, match="cal_stroke \\+ cal_ref_error"):
        cal.calibrated_error(p)


def test_gain_lost_in_the_reading_errors_is_refused():
    # a stroke reading error as large as the stroke's output (~6.6 V) leaves g0 straddling 0
    p = parameters.nominal(**model.OBSERVER_DESIGN)
    box = {k: Interval(v) for k, v in p.items()}
    box["cal_stroke_noise"] = Interval(-10.0, 10.0)
    with pytest.raises(SensorInsensitive, match="g0"):
        cal.calibrated_error(box)


def test_a_batch_row_without_gain_is_undecided_and_the_others_unchanged():
    # the paving evaluates many boxes at once: the box meeting hah = hal (dp may be 0)
    # gets the whole line, its neighbours the same enclosure as alone
    p = {**parameters.nominal(**model.OBSERVER_DESIGN), "obs_tau": 3583.4}
    hal = [(150e-6, 150e-6), (199e-6, 201e-6), (100e-6, 101e-6)]
    batch = {k: Interval(np.full(3, v)) for k, v in p.items()}
    batch["hal"] = Interval(np.array([a for a, _ in hal]), np.array([b for _, b in hal]))
    batch["y"] = Interval(np.zeros(3), np.full(3, 1e-4))
    batch["shift_d31s"] = Interval(np.full(3, -0.02), np.full(3, 0.02))
    enc = cal.calibrated_error(batch)
    assert np.isneginf(enc.lo[1]) and np.isposinf(enc.hi[1])
    for i in (0, 2):
        alone = {k: Interval(float(v.lo[i]), float(v.hi[i])) for k, v in batch.items()}
        one = cal.calibrated_error(alone)
        assert float(enc.lo[i]) == float(one.lo) and float(enc.hi[i]) == float(one.hi)


# ------------------------------------------------------------------ tau_p from a step

STEP = {"cal_tau_time": 100.0}


@pytest.mark.parametrize("seed", range(3))
def test_tau_step_makes_a_perfect_calibration_exact_whatever_obs_tau(seed):
    # the observer measures tau0 = Rp Cp itself: the assumed obs_tau no longer matters
    p = {**part(np.random.default_rng(50 + seed)), **STEP, "obs_tau": 1000.0}
    for y, t in ((1e-4, 0.0), (-2.5e-4, 1.0), (3e-4, 200.0)):
        q = {**p, "y": y, "t": t}
        assert cal.calibrated_error(q) == pytest.approx(0.0, abs=1e-18)
        assert cal.calibrated_error_direct(q) == pytest.approx(0.0, abs=1e-15)
    assert cal.calibrate(p).tau0 == pytest.approx(p["Rp"] * p["Cp"], rel=1e-12)


def test_tau_reading_error_alone_gives_the_hand_derived_tau_and_error():
    # by hand (Eq. 12, no other error): h(t) = A (1 - t/tau), A = dp S / C; the second
    # reading is n too high, so h2 = A (1 - t2/tau) - n and tau0 = ts + D h1 / (A D/tau + n);
    # the gain is exact at ts, so yhat(t)/y = [k0(t)/k0(ts)] (1 - t/tau)/(1 - ts/tau)
    p = {**part(np.random.default_rng(9)), **STEP, "cal_tau_noise": 1e-3, "y": 2e-4, "t": 50.0}
    tau, ts, d, n = p["Rp"] * p["Cp"], p["cal_stroke_time"], 100.0, 1e-3
    a = sensing.dp_voltage(cantilever_from_parameters(p)) * p["cal_stroke"] / p["C"]
    tau0 = ts + d * a * (1 - ts / tau) / (a * d / tau + n)
    assert cal.calibrate(p).tau0 == pytest.approx(tau0, rel=1e-10)
    ratio = (tau0 / (tau0 - 50.0)) / (tau0 / (tau0 - ts)) * (1 - 50.0 / tau) / (1 - ts / tau)
    expected = 2e-4 * (ratio - 1)
    assert abs(expected) > 1e-8  # a real effect, not a test of zero
    assert cal.calibrated_error(p) == pytest.approx(expected, rel=1e-8)
    assert cal.calibrated_error_direct(p) == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("seed", range(3))
def test_closed_form_equals_the_procedure_with_the_tau_step(seed):
    rng = np.random.default_rng(200 + seed)
    for _ in range(25):
        p = part(rng)
        p.update(
            y=rng.uniform(-3e-4, 3e-4),
            t=rng.uniform(0, 300),
            F=rng.uniform(-1e-3, 1e-3),
            obs_tau=p["obs_tau"] * (1 + 0.3 * rng.uniform(-1, 1)),
            cal_ref_error=rng.uniform(-1e-6, 1e-6),
            cal_stroke_noise=rng.uniform(-1e-3, 1e-3),
            cal_rest_noise=rng.uniform(-1e-3, 1e-3),
            cal_tau_noise=rng.uniform(-1e-3, 1e-3),
            cal_tau_time=rng.uniform(100, 500),  # (a decay well above the reading errors)
            shift_d31s=rng.uniform(-0.1, 0.1),
            shift_s11s=rng.uniform(-0.1, 0.1),
            cal_stroke_time=rng.uniform(1e-3, 1),
        )
        direct = cal.calibrated_error_direct(p)
        assert cal.calibrated_error(p) == pytest.approx(direct, rel=1e-8, abs=1e-10 * abs(p["y"]) + 1e-17)


def test_tau_step_enclosure_contains_the_50_digit_procedure():
    # the step-by-step procedure at 50 digits (robustpiezo.testing, mpmath) lies in the
    # interval kernel's enclosure of the rearranged form at the same point
    from robustpiezo.testing import classify, reference_value

    rng = np.random.default_rng(12)
    for _ in range(10):
        p = part(rng)
        p.update(
            y=float(rng.uniform(-3e-4, 3e-4)),
            t=float(rng.uniform(0, 300)),
            cal_tau_time=float(rng.uniform(10, 500)),
            cal_tau_noise=float(rng.uniform(-1e-3, 1e-3)),
            cal_stroke_noise=float(rng.uniform(-1e-3, 1e-3)),
            cal_rest_noise=float(rng.uniform(-1e-3, 1e-3)),
        )
        ref = reference_value(cal.calibrated_error_direct, p)
        enc = cal.calibrated_error({k: Interval(v) for k, v in p.items()})
        assert classify(ref, float(enc.lo), float(enc.hi)) == "inside"


def test_tau_step_interval_box_contains_sampled_procedures():
    rng = np.random.default_rng(13)
    p = parameters.nominal(**model.OBSERVER_DESIGN)
    box = {k: Interval(v) for k, v in p.items()}
    for k, r in {"Rp": 0.2, "Cp": 0.1, "C": 0.05, "d31s": 0.1, "s11s": 0.1}.items():
        box[k] = Interval(p[k] * (1 - r), p[k] * (1 + r)) if p[k] > 0 else Interval(p[k] * (1 + r), p[k] * (1 - r))
    extra = {
        "y": (-3e-4, 3e-4),
        "t": (0.0, 200.0),
        "cal_tau_noise": (-1e-3, 1e-3),
        "cal_stroke_noise": (-1e-3, 1e-3),
        "cal_rest_noise": (-1e-3, 1e-3),
    }
    for k, (lo, hi) in extra.items():
        box[k] = Interval(lo, hi)
    box["cal_tau_time"] = Interval(100.0)
    enc = cal.calibrated_error(box)
    for _ in range(300):
        q = {k: float(rng.uniform(float(v.lo), float(v.hi))) for k, v in box.items()}
        assert float(enc.lo) <= cal.calibrated_error_direct(q) <= float(enc.hi)


def test_tau_step_switch_and_lost_decay_are_refused():
    p = {**part(np.random.default_rng(4)), "y": 1e-4, "t": 1.0}
    with pytest.raises(InputError, match="cal_tau_time"):
        cal.calibrated_error({**p, "cal_tau_time": -1.0})
    with pytest.raises(InputError, match="either 0"):  # a box mixing 'no step' and 'step'
        cal.calibrated_error({**{k: Interval(v) for k, v in p.items()}, "cal_tau_time": Interval(0.0, 10.0)})
    with pytest.raises(InputError, match="cal_stroke_time \\+ cal_tau_time"):  # beyond Eq. 12's validity
        cal.calibrated_error({**p, "cal_tau_time": 1e5})
    # a second reading error as large as the whole decay: 1 + eta <= 0
    a = sensing.dp_voltage(cantilever_from_parameters(p)) * p["cal_stroke"] / p["C"]
    lost = -1.5 * a * 10.0 / (p["Rp"] * p["Cp"])
    with pytest.raises(InputError, match="1 \\+ eta"):
        cal.calibrated_error({**p, "cal_tau_time": 10.0, "cal_tau_noise": lost})
    with pytest.raises(InputError, match="decay measured"):
        cal.calibrate({**p, "cal_tau_time": 10.0, "cal_tau_noise": lost})


# ------------------------------------------------------------------ bias current changed since the calibration


def test_bias_current_shift_is_an_uncorrected_drift():
    # by hand: the output drifts b t / C more than measured at rest, so
    # s0 t - uo = (dp/C)(1 - t/tau) y - b t / C and, the gain being exact (g0 = dp/C),
    # yhat - y = -k0(t) b t / dp with k0(t) = tau/(tau - t)
    p = {**part(np.random.default_rng(21)), "shift_ibias": 2e-13, "y": 1e-4, "t": 30.0}
    p["obs_tau"] = p["Rp"] * p["Cp"]
    dp = sensing.dp_voltage(cantilever_from_parameters(p))
    tau = p["obs_tau"]
    expected = -(tau / (tau - 30.0)) * 2e-13 * 30.0 / dp
    assert cal.calibrated_error(p) == pytest.approx(expected, rel=1e-9)
    assert cal.calibrated_error_direct(p) == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("step", [{}, STEP])
def test_closed_form_equals_the_procedure_with_a_bias_shift(step):
    rng = np.random.default_rng(300)
    for _ in range(25):
        p = {**part(rng), **step}
        p.update(
            y=rng.uniform(-3e-4, 3e-4),
            t=rng.uniform(0, 100),
            shift_ibias=rng.uniform(-5e-13, 5e-13),
            cal_stroke_noise=rng.uniform(-1e-3, 1e-3),
            cal_rest_noise=rng.uniform(-1e-3, 1e-3),
        )
        direct = cal.calibrated_error_direct(p)
        assert cal.calibrated_error(p) == pytest.approx(direct, rel=1e-8, abs=1e-10 * abs(p["y"]) + 1e-17)
