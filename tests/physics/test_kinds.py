"""The same model functions on floats, numpy arrays, kernel Intervals and pyinterval scalars.

Every interval result must enclose the float result at points of the box (corners,
centre, random interior points); the numpy-array evaluation of all points at once must
equal the point-by-point float evaluation.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from robustpiezo import model, numeric, parameters

NAMES = ["zb", "D", "m", "y", "slope", "F_b", "mu", "f_r", "e_s", "dp", "dp_F", "dp_q", "Qp", "Q", "uo", "yhat_error"]
INPUTS = {"u": ("-100", "100"), "t": ("0", "2"), "F": ("0", "1e-3"), "y": ("-2e-4", "2e-4")}
CENTRE = {"hal": "150e-6"}  # the observer design point of "yhat_error" (an asymmetric stack)


def box() -> dict[str, tuple[float, float]]:
    """Float bounds (outward) of the default tolerance box around the observer design point."""
    out = {}
    for name, spec in parameters.PARAMETERS.items():
        nom = Fraction(CENTRE.get(name, spec.nominal))
        if name in INPUTS:
            lo, hi = (Fraction(v) for v in INPUTS[name])
        elif spec.tolerance is None:
            lo = hi = nom
        else:
            mode, amount = spec.tolerance
            delta = abs(nom) * Fraction(amount) if mode == "rel" else Fraction(amount)
            lo, hi = nom - delta, nom + delta
        out[name] = (numeric.exact_bounds(lo)[0], numeric.exact_bounds(hi)[1])
    return out


def sample_points(b: dict[str, tuple[float, float]], n_random: int = 40) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(1)
    names = list(b)
    pts = {k: [] for k in names}
    for corner in range(16):  # 16 corners of the most influential parameters, others random
        for k in names:
            lo, hi = b[k]
            bit = {"hal": 0, "hah": 1, "hs": 2, "ibias": 3}.get(k)
            pts[k].append((hi if corner >> bit & 1 else lo) if bit is not None else rng.uniform(lo, hi))
    for k in names:
        lo, hi = b[k]
        pts[k].append(0.5 * lo + 0.5 * hi)
        pts[k].extend(rng.uniform(lo, hi, n_random))
    return {k: np.clip(np.array(v), *b[k]) for k, v in pts.items()}


@pytest.fixture(scope="module")
def points():
    return sample_points(box())


@pytest.fixture(scope="module")
def float_results(points):
    n = len(points["L"])
    return {
        name: np.array([model.QUANTITIES[name]({k: float(v[i]) for k, v in points.items()}) for i in range(n)])
        for name in NAMES
    }


def test_numpy_arrays_equal_pointwise_floats(points, float_results):
    for name in NAMES:
        vec = model.QUANTITIES[name](points)
        np.testing.assert_allclose(vec, float_results[name], rtol=1e-12, atol=1e-30, err_msg=name)


def test_kernel_intervals_enclose_floats(points, float_results):
    intervals = pytest.importorskip("robustpiezo.intervals", reason="interval kernel not available")
    p = {k: intervals.Interval(lo, hi) for k, (lo, hi) in box().items()}
    for name in NAMES:
        enc = model.QUANTITIES[name](p)
        assert np.all(enc.lo <= enc.hi), name
        assert np.all(np.isfinite(enc.lo)) and np.all(np.isfinite(enc.hi)), name
        vals = float_results[name]
        assert np.all((enc.lo <= vals) & (vals <= enc.hi)), (name, enc, vals.min(), vals.max())


def test_kernel_interval_arrays_broadcast(points):
    intervals = pytest.importorskip("robustpiezo.intervals", reason="interval kernel not available")
    # an array of thin intervals, one per point: each encloses its float
    p = {k: intervals.Interval(v, v) for k, v in points.items()}
    enc = model.QUANTITIES["y"](p)
    vals = model.QUANTITIES["y"](points)
    assert enc.shape == vals.shape
    assert np.all((enc.lo <= vals) & (vals <= enc.hi))
    assert np.all(enc.hi - enc.lo <= 1e-12 * np.abs(vals) + 1e-20)  # thin inputs: rounding-only width


def test_pyinterval_scalars_enclose_floats(float_results):
    pyi = pytest.importorskip("interval", reason="pyinterval not installed (it does not build on Python >= 3.12)")
    pytest.importorskip("robustpiezo.intervals", reason="pyinterval kind is registered by robustpiezo.intervals")
    p = {k: pyi.interval[lo, hi] for k, (lo, hi) in box().items()}
    for name in ["zb", "D", "y", "f_r", "dp", "Qp", "uo"]:
        enc = model.QUANTITIES[name](p)
        lo, hi = enc[0].inf, enc[-1].sup
        vals = float_results[name]
        assert np.all((lo <= vals) & (vals <= hi)), name


def test_symmetric_stack_interval_dp_contains_zero_and_observer_gain_refused():
    intervals = pytest.importorskip("robustpiezo.intervals", reason="interval kernel not available")
    from robustpiezo.errors import SensorInsensitive

    p = {k: intervals.Interval(v) for k, v in parameters.nominal().items()}
    dp = model.QUANTITIES["dp"](p)
    assert bool(dp.contains(0.0))
    with pytest.raises(SensorInsensitive, match="sensor insensitive: dp contains 0"):
        model.QUANTITIES["observer_gain"](p)
    # a thickness tolerance on the symmetric stack: dp straddles 0 widely
    p["hal"] = intervals.Interval(198e-6, 202e-6)
    dp = model.QUANTITIES["dp"](p)
    assert float(dp.lo) < 0 < float(dp.hi)


def test_interval_bad_input_uses_bounds():
    intervals = pytest.importorskip("robustpiezo.intervals", reason="interval kernel not available")
    from robustpiezo.errors import InputError

    p = {k: intervals.Interval(v) for k, v in parameters.nominal(hal=150e-6).items()}
    p["hs"] = intervals.Interval(-1e-6, 50e-6)
    with pytest.raises(InputError, match="hs"):
        model.QUANTITIES["y"](p)
    p["hs"] = intervals.Interval(50e-6)
    p["t"] = intervals.Interval(0.0, 5000.0)  # upper bound beyond Rp*Cp = 3583 s
    with pytest.raises(InputError, match="t = "):
        model.QUANTITIES["uo"](p)
