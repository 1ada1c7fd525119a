"""Soundness of the observer-error analysis, checked independently of the bound engine.

Claims checked (robustpiezo.observer_error on the default tolerance box and a tighter
spec): no point of the box (parameters, ``y``, ``t``) escapes the error enclosure or its
envelope slab; for ``t <= T*`` the spec ``|e| <= spec`` holds at every sampled point
and the witness of a violation beyond ``T*`` is a real part (inside the exact
tolerance intervals) that violates rigorously; the force bias and the leakage gap
contain ``e(F) - e(0)`` and ``e_exact - e_first_order`` computed directly from two
evaluations of the model's observer error at the same point, at 50 digits where the
difference cancels; a tolerance box whose ``dp`` straddles 0 is refused.

Points: every corner of the 16-dimensional box (2^16, floats), random points with
corner-biased coordinates, hypothesis-drawn points confirmed with the 50-digit
reference (:func:`robustpiezo.testing.reference_value`).
"""

from __future__ import annotations

import math
import warnings
from fractions import Fraction

import numpy as np
import pytest
from exact_rounding import float_down, float_up
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robustpiezo import model
from robustpiezo.errors import SensorInsensitive
from robustpiezo.observer_error import ObserverAnalysis, ObserverSettings
from robustpiezo.testing import MPInterval, classify, reference_value
from robustpiezo.uncertainty import ToleranceSet

# ------------------------------------------------------------------ helpers
_down, _up = float_down, float_up  # tests/exact_rounding.py


class Box:
    """The analysis box from the tolerance set and settings themselves (exact rationals):
    the quantified names with their outer float bounds, and the exact values."""

    def __init__(self, a: ObserverAnalysis) -> None:
        s = a.settings
        self.exact: dict[str, Fraction] = {}
        self.bounds: dict[str, tuple[float, float]] = {}
        self.exact_bounds: dict[str, tuple[Fraction, Fraction]] = {}
        for name, u in a.tolerances.items():
            if u.is_exact:
                self.exact[name] = u.nominal
            else:
                self.bounds[name] = (_down(u.lo), _up(u.hi))
                self.exact_bounds[name] = (u.lo, u.hi)
        for name in ("y", "t", "F"):
            self.exact.pop(name, None)
        self.bounds["y"] = (_down(-s.ymax), _up(s.ymax))
        self.bounds["t"] = (0.0, _up(s.T))
        self.F = s.F
        self.names = list(self.bounds)

    def corners(self, fix: dict[str, float] | None = None) -> dict[str, np.ndarray]:
        """Every corner of the box (the names in ``fix`` held at the given values)."""
        fix = fix or {}
        names = [n for n in self.names if n not in fix]
        k = len(names)
        n = 1 << k
        bits = ((np.arange(n)[:, None] >> np.arange(k)) & 1).astype(bool)
        out = {nm: np.where(bits[:, j], self.bounds[nm][1], self.bounds[nm][0]) for j, nm in enumerate(names)}
        out.update({nm: np.full(n, float(v)) for nm, v in fix.items()})
        return out

    def random(self, n: int, rng: np.random.Generator, t: tuple[float, float] | None = None, corner: float = 0.2):
        out = {}
        for nm, (lo, hi) in self.bounds.items():
            if nm == "t" and t is not None:
                lo, hi = t
            u = rng.random(n)
            mode = rng.random(n)
            mid = np.clip(lo + (hi - lo) * u, lo, hi)
            out[nm] = np.where(mode < corner, lo, np.where(mode < 2 * corner, hi, mid))
        return out

    def floats(self, pts: dict[str, np.ndarray], F: float = 0.0) -> dict[str, np.ndarray]:  # noqa: N803
        n = next(iter(pts.values())).shape[0]
        m = {nm: np.full(n, float(v)) for nm, v in self.exact.items()}
        m.update(pts)
        m["F"] = np.full(n, float(F))
        return m

    def mp(self, pt: dict[str, float], F: Fraction | float = 0) -> dict[str, MPInterval]:  # noqa: N803
        m = {nm: MPInterval(v) for nm, v in self.exact.items()}
        m.update({nm: MPInterval(float(v)) for nm, v in pt.items()})
        m["F"] = MPInterval(F)
        return m


def _at(pts: dict[str, np.ndarray], i: int) -> dict[str, float]:
    return {k: float(v[i]) for k, v in pts.items()}


def _eval(f, m):
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        return np.asarray(f(m), dtype=float)


def _rigorous_in(ref, enc) -> str:
    return classify(ref, float(enc.lo), float(enc.hi))


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def default():
    a = ObserverAnalysis()
    return {
        "a": a,
        "box": Box(a),
        "error": a.error(),
        "envelope": a.envelope(),
        "horizon": a.horizon(),
        "force": a.force_bias(),
        "leak": a.leakage_gap(),
    }


@pytest.fixture(scope="module")
def tight():
    """A spec reached within the search: |e| <= 130 um (T* of a few seconds)."""
    a = ObserverAnalysis(settings=ObserverSettings(spec=Fraction(130, 10**6), T=Fraction(1)))
    return {"a": a, "box": Box(a), "horizon": a.horizon(), "envelope": a.envelope(slabs=6)}


# ------------------------------------------------------------------ error enclosure
def test_error_enclosure_contains_every_corner_and_random_point(default):
    a, box, enc = default["a"], default["box"], default["error"]
    f = a._error_first
    outer = enc.outer
    assert float(outer.lo) <= float(enc.inner.lo) <= float(enc.inner.hi) <= float(outer.hi)
    rng = np.random.default_rng(1)
    for pts in (box.corners(), box.random(40000, rng)):
        e = _eval(f, box.floats(pts))
        assert np.isfinite(e).all()
        # a float escape beyond 1e-12 relative is an escape of the exact value too
        tol = 1e-12 * max(abs(float(outer.lo)), abs(float(outer.hi)))
        assert e.min() >= float(outer.lo) - tol and e.max() <= float(outer.hi) + tol
        for i in (int(np.argmin(e)), int(np.argmax(e))):  # the extreme points, rigorously
            ref = reference_value(f, box.mp(_at(pts, i)))
            assert _rigorous_in(ref, outer) == "inside", f"e at {_at(pts, i)} escapes {outer}"
    # the inner estimate is attained: at argmin/argmax (points of the real box) e equals its ends
    for arg, end in ((enc.argmin, float(enc.inner.lo)), (enc.argmax, float(enc.inner.hi))):
        for nm, (lo, hi) in box.exact_bounds.items():
            assert lo <= Fraction(arg[nm]) <= hi, f"inner-estimate point {nm} = {arg[nm]!r} outside [{lo}, {hi}]"
        pt = {nm: arg[nm] for nm in box.names}
        ref = reference_value(f, box.mp(pt))
        assert float(ref.lo) == pytest.approx(end, rel=1e-12, abs=1e-20)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_error_enclosure_rigorous_hypothesis(default, data):
    """Hypothesis points (each coordinate an end point or anywhere inside), 50 digits."""
    a, box = default["a"], default["box"]
    pt = {}
    for nm, (lo, hi) in box.bounds.items():
        pt[nm] = data.draw(st.one_of(st.sampled_from([lo, hi]), st.floats(lo, hi)), label=nm)
    ref = reference_value(a._error_first, box.mp(pt))
    assert _rigorous_in(ref, default["error"].outer) == "inside"
    # and in the envelope slab(s) of its t
    for t0, t1, enc in default["envelope"]:
        if t0 <= pt["t"] <= t1:
            assert _rigorous_in(ref, enc.outer) == "inside", f"t = {pt['t']} escapes slab [{t0}, {t1}]"


def test_envelope_slabs_contain_their_points(default):
    a, box = default["a"], default["box"]
    env = default["envelope"]
    # the slabs tile [0, T]
    assert env[0][0] == 0.0 and env[-1][1] == pytest.approx(float(a.settings.T))
    assert all(env[i][1] == env[i + 1][0] for i in range(len(env) - 1))
    rng = np.random.default_rng(2)
    for t0, t1, enc in env:
        # every corner in the other 15 coordinates at both ends of the slab, plus random points
        for pts in (box.corners({"t": t0}), box.corners({"t": t1}), box.random(3000, rng, t=(t0, t1))):
            e = _eval(a._error_first, box.floats(pts))
            tol = 1e-12 * max(abs(float(enc.outer.lo)), abs(float(enc.outer.hi)))
            assert e.min() >= float(enc.outer.lo) - tol, f"slab [{t0}, {t1}]: {e.min()} < {enc.outer}"
            assert e.max() <= float(enc.outer.hi) + tol, f"slab [{t0}, {t1}]: {e.max()} > {enc.outer}"


# ------------------------------------------------------------------ horizon
def _check_horizon(a: ObserverAnalysis, box: Box, hz, rng) -> int:
    spec = a.settings.spec
    f = a._error_first
    checked = 0
    # the proof slabs cover [0, lo] without gaps
    if hz.lo > 0:
        assert hz.proof and hz.proof[0][0] == 0.0 and hz.proof[-1][1] == hz.lo
        assert all(hz.proof[i][1] == hz.proof[i + 1][0] for i in range(len(hz.proof) - 1))
        ts = [0.0, hz.lo, *rng.uniform(0, hz.lo, 6)]
        for t in ts:
            pts = box.corners({"t": t})
            e = _eval(f, box.floats(pts))
            checked += e.size
            i = int(np.argmax(np.abs(e)))
            assert abs(e[i]) <= float(spec) * (1 + 1e-12), f"|e| = {abs(e[i])} > spec at t = {t} <= T* = {hz.lo}"
            ref = abs(reference_value(f, box.mp(_at(pts, i))))
            assert classify(ref - spec, -math.inf, 0.0) == "inside", f"|e| > spec at t = {t} <= T* (50 digits)"
        pts = box.random(20000, rng, t=(0.0, hz.lo))
        e = _eval(f, box.floats(pts))
        checked += e.size
        assert np.abs(e).max() <= float(spec) * (1 + 1e-12)
    # the witness: a real part (exact tolerance intervals), y and t in range, |e| > spec at 50 digits
    if math.isfinite(hz.hi):
        w = hz.witness
        assert w is not None and w["t"] <= hz.hi and w["t"] >= hz.lo
        for nm, (lo, hi) in box.exact_bounds.items():
            assert lo <= Fraction(w[nm]) <= hi, f"witness {nm} = {w[nm]} is not a real part in [{lo}, {hi}]"
        assert abs(Fraction(w["y"])) <= a.settings.ymax and 0 <= Fraction(w["t"])
        pt = {nm: w[nm] for nm in box.names}
        ref = abs(reference_value(f, box.mp(pt)))
        assert classify(ref - spec, 0.0, math.inf) == "inside", "the witness does not violate the spec"
        assert classify(ref - spec, 0.0, 0.0) != "inside"
    return checked


def test_horizon_default(default):
    hz = default["horizon"]
    assert 0 < hz.lo <= hz.hi
    assert _check_horizon(default["a"], default["box"], hz, np.random.default_rng(3)) > 100000


def test_horizon_tight_spec(tight):
    hz = tight["horizon"]
    assert hz.lo <= hz.hi
    _check_horizon(tight["a"], tight["box"], hz, np.random.default_rng(4))


def test_horizon_consistent_with_envelope(tight):
    """A slab of the envelope proved within the spec lies below T*'s upper bound (the
    witness) - else the two analyses contradict each other - and a slab whose inner
    estimate exceeds the spec lies above T*'s guaranteed part."""
    hz = tight["horizon"]
    spec = float(tight["a"].settings.spec)
    for t0, t1, enc in tight["envelope"]:
        if float(enc.outer.hi) <= spec and float(enc.outer.lo) >= -spec:
            assert t0 < hz.hi, f"slab [{t0}, {t1}] proved inside the spec, but a violation is claimed at {hz.hi}"
        if float(enc.inner.hi) > spec * (1 + 1e-9) or float(enc.inner.lo) < -spec * (1 + 1e-9):
            assert t1 > hz.lo, f"slab [{t0}, {t1}] violates the spec below the guaranteed T* = {hz.lo}"


# ------------------------------------------------------------------ force bias and leakage gap
def _difference_points(box: Box, rng, n_random: int):
    """All corners except y (held at +-ymax and 0), and random points."""
    out = []
    for yv in (box.bounds["y"][0], 0.0, box.bounds["y"][1]):
        out.append(box.corners({"y": yv}))
    out.append(box.random(n_random, rng))
    return out


def test_force_bias_contains_the_difference_of_two_error_evaluations(default):
    """e(F) - e(0) at the same point (real parameters, y, t), for y anywhere in the stroke
    (the engine's enclosure was computed with y fixed to 0, claiming independence of y)."""
    a, box, enc = default["a"], default["box"], default["force"]
    f = a._error_first
    Fv = float(box.F)  # noqa: N806
    rng = np.random.default_rng(5)
    for pts in _difference_points(box, rng, 5000):
        d = _eval(f, box.floats(pts, Fv)) - _eval(f, box.floats(pts, 0.0))
        scale = np.abs(_eval(f, box.floats(pts, 0.0))).max() + abs(float(enc.outer.lo))
        tol = 1e-13 * scale  # float cancellation in the difference: confirm near-edges at 50 digits
        assert d.min() >= float(enc.outer.lo) - tol and d.max() <= float(enc.outer.hi) + tol
        for i in (int(np.argmin(d)), int(np.argmax(d))):
            pt = _at(pts, i)
            ref = reference_value(f, box.mp(pt, box.F)) - reference_value(f, box.mp(pt, 0))
            assert _rigorous_in(ref, enc.outer) == "inside", f"force bias at {pt} escapes {enc.outer}"


def test_force_bias_negative_force(default):
    """A pulling force (F < 0) at the largest corner search: the enclosure contains every corner."""
    a, box = default["a"], default["box"]
    Fm = Fraction(-2, 1000)  # noqa: N806
    enc = a.force_bias(F=Fm)
    f = a._error_first
    pts = box.corners({"y": 0.0})
    d = _eval(f, box.floats(pts, float(Fm))) - _eval(f, box.floats(pts, 0.0))
    tol = 1e-13 * np.abs(_eval(f, box.floats(pts, 0.0))).max()
    assert d.min() >= float(enc.outer.lo) - tol and d.max() <= float(enc.outer.hi) + tol
    assert float(enc.outer.lo) > 0  # the bias has the sign opposite to that of F > 0
    i = int(np.argmax(d))
    ref = reference_value(f, box.mp(_at(pts, i), Fm)) - reference_value(f, box.mp(_at(pts, i), 0))
    assert _rigorous_in(ref, enc.outer) == "inside"


def test_leakage_gap_contains_exact_minus_first_order(default):
    a, box, enc = default["a"], default["box"], default["leak"]
    f1 = model.make_yhat_error(a.observer, "first_order").func
    fx = model.make_yhat_error(a.observer, "exact").func
    rng = np.random.default_rng(6)
    for pts in _difference_points(box, rng, 3000):
        d = _eval(fx, box.floats(pts)) - _eval(f1, box.floats(pts))
        scale = np.abs(_eval(f1, box.floats(pts))).max()
        tol = 1e-13 * scale
        assert d.min() >= float(enc.outer.lo) - tol and d.max() <= float(enc.outer.hi) + tol
        for i in (int(np.argmin(d)), int(np.argmax(d))):
            pt = _at(pts, i)
            ref = reference_value(fx, box.mp(pt)) - reference_value(f1, box.mp(pt))
            assert _rigorous_in(ref, enc.outer) == "inside", f"leakage gap at {pt} escapes {enc.outer}"
    # the analysis' own error functions are the model's (same observer, same leakage law)
    pt = _at(box.random(1, rng), 0)
    assert float(a._error_first(box.floats({k: np.array([v]) for k, v in pt.items()}))[0]) == pytest.approx(
        float(_eval(f1, box.floats({k: np.array([v]) for k, v in pt.items()}))[0]), rel=1e-15
    )


# ------------------------------------------------------------------ headline table
def test_headline_enclosures_contain_every_corner(default):
    """The table's [inner, outer] of y, f_r, F_b, dp, uo: every corner of the box (static
    quantities at t = 1 s, y = 0 as documented; uo over t in [0, T] at y = 0) lies in the
    outer enclosure (the extremes confirmed at 50 digits) and the inner one is attained
    at its argmin/argmax, points of the real tolerance box."""
    a, box = default["a"], default["box"]
    head = a.headline()
    for name, enc in head.items():
        if name == "yhat_error":
            continue
        f = model.QUANTITIES[name].func
        fix = {"t": 1.0, "y": 0.0} if name in ("y", "f_r", "F_b", "dp") else {"y": 0.0}
        pts = box.corners(fix)
        v = _eval(f, box.floats(pts))
        tol = 1e-12 * max(abs(float(enc.outer.lo)), abs(float(enc.outer.hi)))
        assert v.min() >= float(enc.outer.lo) - tol and v.max() <= float(enc.outer.hi) + tol, name
        for i in (int(np.argmin(v)), int(np.argmax(v))):
            ref = reference_value(f, box.mp(_at(pts, i)))
            assert _rigorous_in(ref, enc.outer) == "inside", f"{name} at {_at(pts, i)} escapes {enc.outer}"
        # the inner estimate is attained: its end points are values at points of the real box
        for arg, end in ((enc.argmin, float(enc.inner.lo)), (enc.argmax, float(enc.inner.hi))):
            pt = {nm: float(arg.get(nm, fix.get(nm, np.nan))) for nm in box.names}
            for nm, (lo, hi) in box.exact_bounds.items():
                assert lo <= Fraction(pt[nm]) <= hi, f"{name}: inner-estimate point {nm} = {pt[nm]!r} not a real part"
            ref = reference_value(f, box.mp(pt))
            assert float(ref.lo) == pytest.approx(end, rel=1e-12), name


# ------------------------------------------------------------------ refusal
def test_straddling_dp_is_refused_not_bounded():
    """hah = 200 um, hal = 199 um with default tolerances: dp changes sign inside the box
    (the observer gain 1/dp is unbounded); every analysis must refuse, never return a bound."""
    a = ObserverAnalysis(ToleranceSet.defaults(hah=Fraction(200, 10**6), hal=Fraction(199, 10**6)))
    for method in (a.error, a.horizon, a.force_bias, a.leakage_gap, a.report):
        with pytest.raises(SensorInsensitive):
            method()


def test_envelope_refuses_straddling_dp(monkeypatch):
    import robustpiezo.observer_error as oe

    def reached(*_a, **_k):
        raise RuntimeError("envelope went on to bound the error although dp straddles 0")

    a = ObserverAnalysis(ToleranceSet.defaults(hah=Fraction(200, 10**6), hal=Fraction(199, 10**6)))
    monkeypatch.setattr(oe, "bound_many", reached)  # keep the test fast: stop where bounding starts
    with pytest.raises(SensorInsensitive):
        a.envelope(slabs=1)
