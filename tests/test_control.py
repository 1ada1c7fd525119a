"""robustpiezo.control: exported plants, the robust-stability verdict and the gain margin.

Known answers are derived by hand here (Routh-Hurwitz of the closed-loop polynomial of
the plant ``K wr^2/(s^2 + 2 zeta wr s + wr^2)``), in exact rational arithmetic, and
python-control's own pole computations check the exported plants and the verdicts.
"""

from __future__ import annotations

import math
import sys
from fractions import Fraction

import numpy as np
import pytest

from robustpiezo.control import (
    ControlExtraMissing,
    Controller,
    IntervalPlant,
    Verdict,
    controller_from,
    pid,
)
from robustpiezo.errors import InputError
from robustpiezo.model import QUANTITIES
from robustpiezo.uncertainty import ToleranceSet

control = pytest.importorskip("control")


@pytest.fixture(scope="module")
def default_plant() -> IntervalPlant:
    return IntervalPlant()


def _thin_plant(zeta: str = "0.02") -> tuple[IntervalPlant, Fraction, Fraction, Fraction]:
    """Every parameter exact (observer stack, hal = 150 um); returns the plant and the
    nominal K (m/V), wr (rad/s) and zeta as rationals of the floats the model gives."""
    tol = ToleranceSet.exact_nominal(hal="150e-6", zeta=zeta)
    p = tol.nominal()
    gain = QUANTITIES["K"](p)
    wr = 2 * math.pi * QUANTITIES["f_r"](p)
    return IntervalPlant(tol), Fraction(gain), Fraction(wr), Fraction(zeta)


def _closed_loop_poles(ctrl, plant_tf) -> np.ndarray:
    return np.asarray(control.poles(control.feedback(ctrl.transfer_function() * plant_tf, 1)))


def _inside_box(tol: ToleranceSet, part: dict[str, float]) -> bool:
    return all(tol[n].lo <= Fraction(v) <= tol[n].hi for n, v in part.items() if n in tol)


# -- exported plants -----------------------------------------------------------------------


def test_corner_plants_poles_and_dc_gain_agree_with_the_closed_form(default_plant):
    points = default_plant.corner_points(limit=8)
    plants = default_plant.corners(limit=8)
    assert len(plants) == len(points) == 8
    for p, g in zip(points, plants, strict=True):
        gain = QUANTITIES["K"](p | {"u": 1.0})
        wr = 2 * math.pi * QUANTITIES["f_r"](p)
        zeta = p["zeta"]
        # underdamped pair -zeta wr +- j wr sqrt(1 - zeta^2)
        expected = np.sort_complex(np.array([complex(-zeta * wr, s * wr * math.sqrt(1 - zeta**2)) for s in (1, -1)]))
        got = np.sort_complex(np.asarray(control.poles(g)))
        np.testing.assert_allclose(got, expected, rtol=1e-9)
        assert control.dcgain(g) == pytest.approx(gain, rel=1e-12)


def test_nominal_and_samples_lie_in_the_hull(default_plant):
    hull = default_plant.hull()
    for g in [default_plant.nominal(), *default_plant.samples(20, seed=3)]:
        den = np.asarray(g.den[0][0], dtype=float)
        wr = math.sqrt(den[2])
        assert float(hull["wr"].lo) <= wr * (1 + 1e-12) and wr * (1 - 1e-12) <= float(hull["wr"].hi)
        assert float(hull["zeta"].lo) <= den[1] / (2 * wr) * (1 + 1e-12)
        gain = control.dcgain(g)
        assert float(hull["K"].lo) <= gain * (1 + 1e-12) and gain * (1 - 1e-12) <= float(hull["K"].hi)


def test_samples_are_seeded_and_inside_the_real_box(default_plant):
    a = default_plant.sample_points(5, seed=1)
    assert a == default_plant.sample_points(5, seed=1) != default_plant.sample_points(5, seed=2)
    tol = default_plant.tolerances
    assert all(_inside_box(tol, {n: p[n] for n in tol.uncertain_names()}) for p in a)
    assert all(_inside_box(tol, {n: p[n] for n in tol.uncertain_names()}) for p in default_plant.corner_points(16))


# -- robust stability: textbook cases --------------------------------------------------------


@pytest.mark.parametrize("kp", [1.0, 1e3, 1e6, 1e9, 1e12])
def test_proportional_gain_positive_is_proved_stable(default_plant, kp):
    # s^2 + 2 zeta wr s + wr^2 (1 + K kp): every coefficient > 0 for kp > 0 (Routh, degree 2)
    res = default_plant.robust_stability(pid(kp))
    assert res.verdict is Verdict.STABLE, str(res)


def test_proportional_gain_below_minus_one_over_k_is_unstable_with_confirmed_part(default_plant):
    # wr^2 (1 + K kp) < 0 for K kp < -1: a real positive pole, for every part
    ctrl = pid(-1e6)  # K kp in [-3.1, -2.4]
    res = default_plant.robust_stability(ctrl)
    assert res.verdict is Verdict.UNSTABLE
    assert _inside_box(default_plant.tolerances, res.witness)
    assert any(p.real > 0 for p in res.poles)


def _pi_limit(gain: Fraction, wr: Fraction, zeta: Fraction, kp: Fraction) -> Fraction:
    """Routh on s^3 + a1 s^2 + (a0 + b0 kp) s + b0 ki (a1 = 2 zeta wr, a0 = wr^2,
    b0 = K wr^2): stable iff ki > 0 and a1 (a0 + b0 kp) > b0 ki, i.e.
    ki < 2 zeta wr (1/K + kp)."""
    return 2 * zeta * wr * (1 / gain + kp)


@pytest.mark.parametrize("factor, expected", [(0.98, Verdict.STABLE), (1.02, Verdict.UNSTABLE)])
def test_pi_verdict_flips_at_the_routh_limit_thin_box(factor, expected):
    plant, gain, wr, zeta = _thin_plant()
    kp = Fraction(1e5)
    ki = float(_pi_limit(gain, wr, zeta, kp) * Fraction(factor))
    res = plant.robust_stability(pid(float(kp), ki))
    assert res.verdict is expected, str(res)


def test_pi_verdict_flips_at_the_routh_limit_over_zeta():
    # zeta in [0.01, 0.03], all else exact: the limit is that of the smallest zeta
    tol = ToleranceSet.exact_nominal(hal="150e-6").updated(zeta={"interval": ["0.01", "0.03"]})
    plant = IntervalPlant(tol)
    _, gain, wr, _ = _thin_plant()
    kp = Fraction(2e5)
    limit = _pi_limit(gain, wr, Fraction("0.01"), kp)
    assert plant.robust_stability(pid(float(kp), float(limit * Fraction("0.99")))).verdict is Verdict.STABLE
    res = plant.robust_stability(pid(float(kp), float(limit * Fraction("1.01"))))
    assert res.verdict is Verdict.UNSTABLE
    # the witness's own zeta violates the hand limit
    assert float(_pi_limit(gain, wr, Fraction(res.witness["zeta"]), kp)) < float(limit * Fraction("1.01"))


def _quartic_stable(c: list[Fraction]) -> bool:
    """Routh-Hurwitz of c4 s^4 + c3 s^3 + c2 s^2 + c1 s + c0 (c4 > 0): every ci > 0,
    c3 c2 > c4 c1 and c1 (c3 c2 - c4 c1) > c0 c3^2."""
    c4, c3, c2, c1, c0 = c
    return all(x > 0 for x in c) and c3 * c2 > c4 * c1 and c1 * (c3 * c2 - c4 * c1) > c0 * c3**2


def test_filtered_pid_verdicts_match_the_quartic_routh_conditions():
    plant, gain, wr, zeta = _thin_plant()
    kp, kd, tau = Fraction(1e5), Fraction(20.0), Fraction(1e-4)
    a1, a0, b0 = 2 * zeta * wr, wr * wr, gain * wr * wr
    seen = set()
    for ki_f in np.geomspace(1e5, 1e11, 25):
        ki = Fraction(float(ki_f))
        # s (tau s + 1)(s^2 + a1 s + a0) + b0 ((kp tau + kd) s^2 + (kp + ki tau) s + ki)
        c = [tau, tau * a1 + 1, tau * a0 + a1 + b0 * (kp * tau + kd), a0 + b0 * (kp + ki * tau), b0 * ki]
        hand = _quartic_stable(c)
        # skip gains within 1e-6 (relative) of the boundary: there the float model matters
        near = [float(ki * Fraction(1 + s * 1e-6)) for s in (-1, 1)]
        nearby = {_quartic_stable([*c[:3], a0 + b0 * (kp + Fraction(k) * tau), b0 * Fraction(k)]) for k in near}
        if len(nearby) > 1:
            continue
        res = plant.robust_stability(pid(float(kp), float(ki), float(kd), float(tau)))
        assert res.verdict is (Verdict.STABLE if hand else Verdict.UNSTABLE), (float(ki), str(res))
        seen.add(hand)
    assert seen == {True, False}  # the sweep crosses the limit


def test_monte_carlo_plants_are_stable_where_the_verdict_is_stable(default_plant):
    ctrl = pid(1e5, 1e8, 10.0, 1e-4)
    res = default_plant.robust_stability(ctrl)
    assert res.verdict is Verdict.STABLE, str(res)
    for g in default_plant.samples(200, seed=7) + default_plant.corners(64):
        assert np.all(_closed_loop_poles(ctrl, g).real < 0)


def test_unstable_controller_gets_a_confirmed_counterexample(default_plant):
    ctrl = pid(1e5, 1e9)  # ki far above 2 zeta wr (1/K + kp) for every part
    res = default_plant.robust_stability(ctrl)
    assert res.verdict is Verdict.UNSTABLE
    assert _inside_box(default_plant.tolerances, res.witness)
    g = default_plant._tf(default_plant.tolerances.nominal() | res.witness)
    assert np.any(_closed_loop_poles(ctrl, g).real > 0)
    assert "UNSTABLE" in str(res) and "confirmed" in str(res)


def test_budget_exhausted_is_undecided_never_stable(default_plant):
    # a loop close to its limit over the hull with a budget of one round: no proof
    ctrl = pid(1e5, 1e7)
    margin = default_plant.gain_margin(ctrl, rel_tol=1e-2)
    k = margin.lower * (1 + (margin.upper / margin.lower - 1) / 2) if margin.upper else margin.lower
    near = pid(1e5 * k, 1e7 * k)
    res = default_plant.robust_stability(near, max_pieces=1)
    assert res.verdict in (Verdict.UNDECIDED, Verdict.UNSTABLE)
    if res.verdict is Verdict.UNDECIDED:
        assert "budget" in res.reason and "not decided" in str(res)


def test_python_control_systems_are_accepted(default_plant):
    ctrl_tf = control.tf([1e5 * 1e-4 + 10, 1e5 + 1e8 * 1e-4, 1e8], [1e-4, 1, 0])
    assert default_plant.robust_stability(ctrl_tf).verdict is Verdict.STABLE
    ss = control.tf2ss(control.tf([1e5, 1e7], [1e-5, 1, 0]))
    c = controller_from(ss)
    assert len(c.den) == 3 and c.den[-1] == pytest.approx(0, abs=1e-9)
    assert default_plant.robust_stability(ss).verdict is Verdict.STABLE


# -- gain margin -----------------------------------------------------------------------------


def test_gain_margin_brackets_the_hand_value_on_a_thin_box():
    # PI on the thin plant: k C G stable iff a1 (a0 + k b0 kp) > k b0 ki, i.e.
    # k < a1 a0 / (b0 (ki - a1 kp)) when ki > a1 kp
    plant, gain, wr, zeta = _thin_plant()
    kp, ki = Fraction(1e5), Fraction(2e7)
    a1, a0, b0 = 2 * zeta * wr, wr * wr, gain * wr * wr
    assert ki > a1 * kp
    exact = a1 * a0 / (b0 * (ki - a1 * kp))
    gm = plant.gain_margin(pid(float(kp), float(ki)), rel_tol=1e-3)
    assert gm.upper is not None
    assert Fraction(gm.lower) <= exact * (1 + Fraction(1, 10**9))
    assert exact * (1 - Fraction(1, 10**9)) <= Fraction(gm.upper)
    assert gm.upper / gm.lower - 1 < 2e-3


def test_gain_margin_lower_bound_holds_for_sampled_plants(default_plant):
    ctrl = pid(1e5, 1e7)
    gm = default_plant.gain_margin(ctrl, rel_tol=1e-2)
    assert gm.upper is not None and gm.lower <= gm.upper
    for g in default_plant.samples(60, seed=11) + default_plant.corners(32):
        assert control.stability_margins(ctrl.transfer_function() * g)[0] >= gm.lower * (1 - 1e-9)
    # the witness is unstable at its gain factor
    part = {n: v for n, v in gm.witness.items() if n != "k"}
    g = default_plant._tf(default_plant.tolerances.nominal() | part)
    loop = control.feedback(gm.witness["k"] * ctrl.transfer_function() * g, 1)
    assert np.any(np.asarray(control.poles(loop)).real > 0)
    text = str(gm)
    assert "guaranteed" in text and "attained" in text


def test_proportional_gain_margin_reaches_k_max(default_plant):
    gm = default_plant.gain_margin(pid(1e5), k_max=1e3)
    assert gm.lower == 1e3 and gm.upper is None
    assert "no unstable part found" in str(gm)


# -- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make, words",
    [
        (lambda: controller_from(control.tf([1, 0, 0], [1, 1])), ["improper", "controller"]),
        (lambda: Controller((1.0, 2.0), (1.0,)), ["improper"]),
        (lambda: Controller((float("nan"),), (1.0, 1.0)), ["finite", "numerator"]),
        (lambda: Controller((1.0,), (float("inf"), 1.0)), ["finite", "denominator"]),
        (lambda: Controller((1.0,), (0.0, 0.0)), ["denominator", "zero"]),
        (lambda: Controller(("1",), (1.0,)), ["not a real number"]),
        (lambda: controller_from(control.tf([[[1], [1]]], [[[1, 1], [1, 2]]])), ["SISO"]),
        (lambda: controller_from(control.tf([1], [1, 1], 0.01)), ["continuous-time"]),
        (lambda: controller_from("kp=1"), ["LTI system"]),
        (lambda: pid(1.0, 0.0, 1.0), ["tau", "improper"]),
        (lambda: pid(1.0, 0.0, 1.0, 0.0), ["tau", "> 0"]),
        (lambda: pid(float("inf")), ["kp", "finite"]),
        (lambda: pid(True), ["kp", "real number"]),
        (lambda: IntervalPlant().gain_margin(pid(1e5), k_max=1.0), ["k_max", "> 1"]),
        (lambda: IntervalPlant().gain_margin(pid(1e5, 1e9)), ["not proved stable"]),
        (lambda: IntervalPlant().sample_points(-1), ["n", "-1"]),
        (lambda: IntervalPlant({"zeta": 0.02}), ["ToleranceSet"]),
    ],
    ids=[
        "control-improper-tf",
        "control-improper-coefficients",
        "control-nan-coefficient",
        "control-inf-coefficient",
        "control-zero-denominator",
        "control-string-coefficient",
        "control-mimo",
        "control-discrete-time",
        "control-not-lti",
        "control-pid-kd-without-tau",
        "control-pid-tau-zero",
        "control-pid-inf-gain",
        "control-pid-boolean-gain",
        "control-k-max",
        "control-margin-of-unstable-loop",
        "control-negative-sample-count",
        "control-not-a-tolerance-set",
    ],
)
def test_bad_input_is_refused_naming_field_and_value(make, words):
    with pytest.raises(InputError) as info:
        make()
    for w in words:
        assert w in str(info.value), str(info.value)


def test_missing_extra_names_it(monkeypatch, default_plant):
    monkeypatch.setitem(sys.modules, "control", None)  # import control now fails
    with pytest.raises(ControlExtraMissing, match=r"pip install 'robustpiezo\[control\]'"):
        default_plant.nominal()
    # the proof itself needs no python-control
    assert default_plant.robust_stability(pid(1e5)).verdict is Verdict.STABLE


def test_readme_control_example_prints_what_it_says():
    import contextlib
    import io
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    section = readme.split("## Control", 1)[1].split("\n## ", 1)[0]
    code, printed = re.findall(r"```(?:python)?\n(.*?)```", section, flags=re.S)[:2]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        exec(compile(code, "README control example", "exec"), {})

    def untimed(text: str) -> list[str]:
        return [re.sub(r" \([0-9.e+-]+ s\)$", "", line) for line in text.strip().splitlines()]

    assert untimed(out.getvalue()) == untimed(printed)


# -- phase margin ------------------------------------------------------------------------------


def _p_control_margins(a: float, zeta: float) -> list[tuple[float, float]]:
    """Crossovers ``r = w/wr`` and phase margins (deg) of ``L = a/(1 - r^2 + 2j zeta r)``
    (proportional control, ``a = kp K``), by hand: ``|L| = 1`` is
    ``x^2 - (2 - 4 zeta^2) x + 1 - a^2 = 0`` in ``x = r^2``, and the margin is
    ``180 + arg L = 180 - atan2(2 zeta r, 1 - r^2)``."""
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 40
    a, z = mp.mpf(a), mp.mpf(zeta)
    disc = (1 - 2 * z**2) ** 2 - 1 + a**2
    out = []
    for sign in (1, -1):
        x = (1 - 2 * z**2) + sign * mp.sqrt(disc)
        if x > 0:
            r = mp.sqrt(x)
            out.append((float(r), float(180 - mp.degrees(mp.atan2(2 * z * r, 1 - x)))))
    return out


def test_phase_margin_of_proportional_control_matches_the_closed_form_thin_box():
    plant, gain, wr, zeta = _thin_plant()
    kp = 0.5 / float(gain)  # kp K = 0.5: two crossovers, either side of the resonance
    exact = _p_control_margins(float(gain) * kp, float(zeta))
    assert len(exact) == 2
    pm = plant.phase_margin(pid(kp), tol_deg=0.01)
    lo_exact, hi_exact = min(m for _, m in exact), max(m for _, m in exact)
    # guaranteed: every crossover's margin inside; tight: within 2 tol of the hand values
    assert pm.lower <= lo_exact <= pm.lower + 0.02
    assert pm.upper - 0.02 <= hi_exact <= pm.upper
    assert lo_exact - 1e-9 <= pm.attained <= lo_exact + 1e-6  # a proved enclosure's upper end
    lo_w, hi_w = pm.crossovers
    assert all(lo_w <= r * float(wr) <= hi_w for r, _ in exact)
    # python-control reports the crossover of the smallest |margin|: the same number
    g = plant.nominal()
    assert control.stability_margins(pid(kp).transfer_function() * g)[1] == pytest.approx(lo_exact, abs=1e-6)
    assert "guaranteed" in str(pm) and "attained" in str(pm)


def test_phase_margin_over_a_zeta_interval_contains_the_closed_form_range():
    tol = ToleranceSet.exact_nominal(hal="150e-6").updated(zeta={"interval": ["0.01", "0.03"]})
    plant = IntervalPlant(tol)
    _, gain, _, _ = _thin_plant()
    kp = 0.5 / float(gain)
    values = [m for z in np.linspace(0.01, 0.03, 201) for _, m in _p_control_margins(0.5, float(z))]
    pm = plant.phase_margin(pid(kp), tol_deg=0.01)
    assert pm.lower <= min(values) <= pm.lower + 0.02
    assert max(values) <= pm.upper


@pytest.fixture(scope="module")
def pi_phase_margin(default_plant):
    return default_plant.phase_margin(pid(1e5, 1e7))


def test_phase_margin_encloses_python_control_margins_of_sampled_and_corner_plants(default_plant, pi_phase_margin):
    pm = pi_phase_margin
    assert pm.decided and pm.stability.verdict is Verdict.STABLE
    ctrl = pid(1e5, 1e7).transfer_function()
    seen = []
    for g in default_plant.samples(150, seed=21) + default_plant.corners(64):
        reported = control.stability_margins(ctrl * g)[1]
        every = control.stability_margins(ctrl * g, returnall=True)[1]
        assert len(every) == 3  # low-frequency crossover and two around the resonance
        for m in [reported, *every]:
            assert pm.lower <= m <= pm.upper, (m, str(pm))
        lo_w, hi_w = pm.crossovers
        assert all(lo_w <= w <= hi_w for w in control.stability_margins(ctrl * g, returnall=True)[4])
        seen.append(reported)
    # the worst part is bracketed tightly: lower <= worst <= attained, 0.05 deg apart
    assert pm.lower <= pm.attained <= pm.lower + 0.05
    assert pm.lower <= min(seen)


def test_phase_margin_attained_witness_is_a_real_part_with_that_margin(default_plant, pi_phase_margin):
    pm = pi_phase_margin
    part = {n: v for n, v in pm.witness.items() if n != "w"}
    assert _inside_box(default_plant.tolerances, part)
    g = default_plant._tf(default_plant.tolerances.nominal() | part)
    margins = control.stability_margins(pid(1e5, 1e7).transfer_function() * g, returnall=True)
    near = [m for m, w in zip(margins[1], margins[4], strict=True) if abs(w / pm.witness["w"] - 1) < 1e-6]
    assert near and near[0] <= pm.attained + 1e-9 and near[0] >= pm.lower


def test_phase_margin_without_crossover_is_infinite(default_plant):
    # |L| <= K kp / (2 zeta) ~ 1e-4 everywhere: no gain crossover for any part
    pm = default_plant.phase_margin(pid(1.0))
    assert pm.lower == pm.upper == math.inf
    assert control.stability_margins(pid(1.0).transfer_function() * default_plant.nominal())[1] == math.inf
    assert "no gain crossover" in str(pm)


@pytest.mark.parametrize("budget", [{"max_boxes": 1}, {"max_boxes": 3000}])
def test_phase_margin_on_a_small_budget_still_holds_or_is_undecided(default_plant, budget):
    ctrl = pid(1e5, 1e7)
    pm = default_plant.phase_margin(ctrl, **budget)
    if not pm.decided:
        assert "not resolved" in pm.reason and "UNDECIDED" in str(pm)
        return
    assert "budget exhausted" in pm.reason
    for g in default_plant.samples(40, seed=4):
        for m in control.stability_margins(ctrl.transfer_function() * g, returnall=True)[1]:
            assert pm.lower <= m <= pm.upper


def test_angle_enclosures_contain_the_angles_of_sampled_points():
    from robustpiezo.control import _angle, _wrap_degrees
    from robustpiezo.intervals import Interval

    rng = np.random.default_rng(3)
    lo = rng.uniform(-2, 2, size=(2, 400))
    hi = lo + rng.uniform(0, 1.5, size=(2, 400))
    re, im = Interval(lo[0], hi[0]), Interval(lo[1], hi[1])
    ang, defined = _angle(re, im)
    deg_lo, deg_hi = _wrap_degrees(ang, defined)
    for k in range(400):
        x = rng.uniform(lo[0, k], hi[0, k], 50)
        y = rng.uniform(lo[1, k], hi[1, k], 50)
        # the representative in [-180, 180) of the angle
        t = np.remainder(np.degrees(np.arctan2(y, x)) + 180.0, 360.0) - 180.0
        assert np.all((deg_lo[k] <= t) & (t <= deg_hi[k])), (k, deg_lo[k], deg_hi[k], t.min(), t.max())
        if defined[k]:  # the angle itself, modulo 2 pi, in the unwrapped enclosure
            a = np.arctan2(y, x)
            a = a + 2 * np.pi * np.ceil((ang.lo[k] - a) / (2 * np.pi))  # the first congruent value >= lo
            assert np.all(a <= ang.hi[k] + 1e-12)
    # boxes across the negative real axis are resolved (less than half a turn), though
    # their margins then straddle the +-180 deg wrap
    cut = defined & (hi[0] < 0) & (lo[1] < 0) & (hi[1] > 0)
    assert np.any(cut) and np.all(ang.hi[cut] - ang.lo[cut] < np.pi)


# -- downward gain margin ----------------------------------------------------------------------


def _routh_stable(c: list[Fraction]) -> bool:
    """Exact Routh test (highest power first, c[0] > 0): every first-column entry > 0
    (a zero entry counts as not stable: it is a boundary case)."""
    rows = [c[0::2], c[1::2] + [Fraction(0)] * (len(c[0::2]) - len(c[1::2]))]
    while len(rows) < len(c):
        up, lo = rows[-2], rows[-1]
        if lo[0] <= 0:
            return False
        new = [(lo[0] * up[j + 1] - up[0] * (lo[j + 1] if j + 1 < len(lo) else 0)) / lo[0] for j in range(len(up) - 1)]
        rows.append((new or [Fraction(0)]) + [Fraction(0)])
    return all(r[0] > 0 for r in rows)


def _conditional_controller(gain: Fraction) -> tuple[Controller, Fraction, Fraction]:
    """``C = kc (s + a)^2 / s^3``: at low frequency ``k L ~ k kc K (s + a)^2/s^3``, stable
    only for ``k kc K > a/2`` (Routh of ``s^3 + g s^2 + 2 g a s + g a^2``): conditionally
    stable, with a downward gain margin near ``a / (2 kc K)``."""
    a = Fraction(10)
    kc = Fraction(float(20 / gain))
    ctrl = controller_from(control.tf([float(kc), float(2 * kc * a), float(kc * a * a)], [1, 0, 0, 0]))
    return ctrl, kc, a


def test_downward_gain_margin_brackets_the_exact_routh_limit_thin_box():
    plant, gain, wr, zeta = _thin_plant()
    ctrl, kc, a = _conditional_controller(gain)
    a1, a0, b0 = 2 * zeta * wr, wr * wr, gain * wr * wr

    def stable(k: Fraction) -> bool:
        g = k * b0 * kc
        return _routh_stable([Fraction(1), a1, a0, g, 2 * g * a, g * a * a])

    assert stable(Fraction(1)) and not stable(Fraction(1, 10))
    lo, hi = Fraction(1, 10), Fraction(1)
    for _ in range(60):
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if stable(mid) else (mid, hi)
    exact = hi  # within 2^-60 of the limit
    dm = plant.downward_gain_margin(ctrl, rel_tol=1e-4)
    assert dm.lower is not None
    assert Fraction(dm.lower) <= exact <= Fraction(dm.upper) * (1 + Fraction(1, 10**12))
    assert dm.upper / dm.lower - 1 < 1e-3
    assert float(exact) == pytest.approx(float(a / (2 * kc * gain)), rel=0.01)  # the low-frequency estimate


def test_downward_gain_margin_holds_for_sampled_plants(default_plant):
    _, gain, _, _ = _thin_plant()
    ctrl, _, _ = _conditional_controller(gain)
    dm = default_plant.downward_gain_margin(ctrl, rel_tol=1e-3)
    assert dm.lower is not None and dm.lower <= dm.upper < 1
    c_tf = ctrl.transfer_function()
    worst = 0.0
    for g in default_plant.samples(100, seed=13) + default_plant.corners(64):
        gms = control.stability_margins(c_tf * g, returnall=True)[0]
        down = max((m for m in gms if m < 1), default=0.0)  # the largest gain reduction that destabilises
        assert down <= dm.upper
        worst = max(worst, down)
    assert dm.lower <= dm.upper and worst > 0
    # the witness is unstable at its factor
    part = {n: v for n, v in dm.witness.items() if n != "k"}
    assert _inside_box(default_plant.tolerances, part)
    g = default_plant._tf(default_plant.tolerances.nominal() | part)
    assert np.any(np.asarray(control.poles(control.feedback(dm.witness["k"] * c_tf * g, 1))).real > 0)
    assert "guaranteed" in str(dm) and "attained" in str(dm)


def test_downward_gain_margin_of_a_pi_loop_reaches_k_min(default_plant):
    # s^3 + a1 s^2 + (a0 + k b0 kp) s + k b0 ki is Hurwitz for every small k > 0
    dm = default_plant.downward_gain_margin(pid(1e5, 1e7), k_min=1e-3)
    assert dm.upper == 1e-3 and dm.lower is None
    assert "no unstable part found" in str(dm)


@pytest.mark.parametrize(
    "call, words",
    [
        ({"tol_deg": 0.0}, ["tol_deg", "deg", "> 0"]),
        ({"tol_deg": float("nan")}, ["tol_deg", "finite"]),
        ({"band": (0.0, 1e4)}, ["band", "rad/s", "w_lo", "> 0"]),
        ({"band": (-10.0, 1e4)}, ["band", "rad/s", "> 0"]),
        ({"band": (1e4, 10.0)}, ["band", "w_hi", "> w_lo"]),
        ({"band": (10.0, float("inf"))}, ["band", "finite"]),
        ({"band": 100.0}, ["band", "pair"]),
        ({"cells": 0}, ["cells", "whole number"]),
        ({"cells": 10**9}, ["cells", "GiB", "limit"]),
        ({"max_boxes": 10**9}, ["max_boxes", "GiB", "limit"]),
        ({"max_seconds": -1.0}, ["max_seconds", " s:", "> 0"]),
    ],
    ids=[
        "control-pm-tol-zero",
        "control-pm-tol-nan",
        "control-pm-band-zero",
        "control-pm-band-negative",
        "control-pm-band-reversed",
        "control-pm-band-inf",
        "control-pm-band-not-pair",
        "control-pm-cells-zero",
        "control-pm-cells-memory",
        "control-pm-boxes-memory",
        "control-pm-seconds-negative",
    ],
)
def test_phase_margin_bad_input_is_refused_before_work(call, words):
    with pytest.raises(InputError) as info:
        IntervalPlant().phase_margin(pid(1e5, 1e7), **call)
    for w in words:
        assert w in str(info.value), str(info.value)


@pytest.mark.parametrize(
    "make, words",
    [
        (lambda: IntervalPlant().phase_margin(control.tf([1, 0, 0], [1, 1])), ["improper"]),
        (lambda: IntervalPlant().phase_margin(pid(float("nan"))), ["kp", "finite"]),
        (lambda: IntervalPlant().downward_gain_margin(pid(1e5, 1e7), k_min=1.0), ["k_min", "(0, 1)"]),
        (lambda: IntervalPlant().downward_gain_margin(pid(1e5, 1e7), k_min=0.0), ["k_min", "(0, 1)"]),
        (lambda: IntervalPlant().downward_gain_margin(pid(1e5, 1e7), rel_tol=0.0), ["rel_tol", "> 0"]),
        (lambda: IntervalPlant().downward_gain_margin(pid(1e5, 1e9)), ["not proved stable"]),
    ],
    ids=[
        "control-pm-improper",
        "control-pm-nan-gain",
        "control-dgm-k-min-one",
        "control-dgm-k-min-zero",
        "control-dgm-rel-tol",
        "control-dgm-unstable-loop",
    ],
)
def test_margin_bad_input_is_refused(make, words):
    with pytest.raises(InputError) as info:
        make()
    for w in words:
        assert w in str(info.value), str(info.value)


def test_control_margins_example_refuses_a_negative_sample_count(tmp_path):
    import subprocess
    from pathlib import Path

    script = Path(__file__).resolve().parent.parent / "examples" / "control_margins.py"
    proc = subprocess.run(
        [sys.executable, str(script), "--samples", "-1"], capture_output=True, text=True, cwd=tmp_path, timeout=120
    )
    assert proc.returncode == 2 and "--samples = -1 plants" in proc.stderr and "Traceback" not in proc.stderr


def test_phase_margin_at_the_wrap_is_undecided_not_a_bound(default_plant):
    # kp K spans 1 over the box: parts with kp K just below 1 cross |L| = 1 near w = 0
    # where L ~ +1, a margin just below +180 deg (next to -180 in [-180, 180)); the
    # enclosures there straddle the wrap, so no bound is claimed
    kp = 1 / QUANTITIES["K"](default_plant.tolerances.nominal() | {"u": 1.0})
    pm = default_plant.phase_margin(pid(kp), max_boxes=5000)
    assert not pm.decided and pm.lower is None and pm.upper is None
    assert "wrap" in pm.reason and "UNDECIDED" in str(pm)
    # python-control agrees: a part with kp K < 1 has a crossover with a margin near 180 deg
    nominal = default_plant.tolerances.nominal()
    below = [p for p in default_plant.sample_points(20, seed=0) if QUANTITIES["K"](nominal | p | {"u": 1.0}) * kp < 1]
    part = below[0]
    every = control.stability_margins(pid(kp).transfer_function() * default_plant._tf(nominal | part), returnall=True)
    assert max(every[1]) > 170
