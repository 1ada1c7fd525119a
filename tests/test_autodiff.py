"""Forward-mode AD: exact derivatives on floats, derivative enclosures on intervals."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robustpiezo import model, numeric, parameters
from robustpiezo.autodiff import Dual, FloatDual, IntervalDual, mean_value_form, value_and_gradient
from robustpiezo.intervals import Interval


def g(p):
    x, y = p["x"], p["y"]
    return x * y / (x + y) + numeric.sqrt(x) * numeric.exp(-y) + numeric.log(x) * y**3 - 2 / x + numeric.abs(x - 3)


def g_grad(x, y):
    # hand-derived partial derivatives of g
    dx = y**2 / (x + y) ** 2 + numeric.exp(-y) / (2 * math.sqrt(x)) + y**3 / x + 2 / x**2 + math.copysign(1, x - 3)
    dy = x**2 / (x + y) ** 2 - math.sqrt(x) * math.exp(-y) + 3 * math.log(x) * y**2
    return dx, dy


def test_float_gradient_matches_closed_form():
    for x, y in [(0.5, 0.25), (2.0, 1.5), (4.0, 0.1)]:
        v, grad = value_and_gradient(g, {"x": x, "y": y}, ["x", "y"])
        dx, dy = g_grad(x, y)
        assert v == pytest.approx(g({"x": x, "y": y}), rel=1e-14)
        assert grad["x"] == pytest.approx(dx, rel=1e-12)
        assert grad["y"] == pytest.approx(dy, rel=1e-12)


@settings(max_examples=60, deadline=None)
@given(
    st.floats(0.2, 2.5),
    st.floats(0.05, 1.0),
    st.floats(0.0, 0.3),
    st.floats(0.0, 0.2),
    st.floats(0.0, 1.0),
    st.floats(0.0, 1.0),
)
def test_interval_gradient_encloses_exact_derivatives(x0, y0, wx, wy, ux, uy):
    box = {"x": Interval(x0, x0 + wx), "y": Interval(y0, y0 + wy)}
    v, grad = value_and_gradient(g, box, ["x", "y"])
    x, y = x0 + ux * wx, y0 + uy * wy
    x, y = min(x, x0 + wx), min(y, y0 + wy)
    dx, dy = g_grad(x, y)
    tol = 1e-9  # the closed form is evaluated in floats: allow its own rounding
    assert grad["x"].lo - tol * (1 + abs(dx)) <= dx <= grad["x"].hi + tol * (1 + abs(dx))
    assert grad["y"].lo - tol * (1 + abs(dy)) <= dy <= grad["y"].hi + tol * (1 + abs(dy))
    fv = g({"x": x, "y": y})
    assert v.lo - 1e-12 <= fv <= v.hi + 1e-12


def test_exact_derivative_of_polynomial_is_enclosed_tightly():
    # d/dx (x**3 - 4x) at the degenerate interval [2, 2] is exactly 8; value 0
    v, grad = value_and_gradient(lambda p: p["x"] ** 3 - 4 * p["x"], {"x": Interval(2.0)}, ["x"])
    assert bool(v.contains(0.0)) and float(v.wid()) < 1e-14
    assert float(grad["x"].lo) <= 8.0 <= float(grad["x"].hi) and float(grad["x"].wid()) < 1e-13


@pytest.mark.parametrize("name", ["y", "f_r", "F_b", "dp", "uo", "yhat_error", "Qp"])
def test_model_gradients_match_finite_differences(name):
    p = parameters.nominal(hal=150e-6, y=100e-6, t=5.0, F=1e-3)
    f = model.QUANTITIES[name].func
    names = ["L", "hah", "hal", "hs", "d31a", "s11a", "s11s", "C", "Rp", "ibias", "y", "t"]
    _, grad = value_and_gradient(f, p, names)
    for n in names:
        h = abs(p[n]) * 1e-6
        pp, pm = dict(p), dict(p)
        pp[n] += h
        pm[n] -= h
        fd = (f(pp) - f(pm)) / (2 * h)
        scale = abs(f(p)) / abs(p[n]) + abs(fd)
        assert abs(grad[n] - fd) <= 1e-5 * scale + 1e-300, (n, grad[n], fd)


def test_model_interval_gradient_encloses_float_gradients():
    p = parameters.nominal(hal=150e-6, y=100e-6, t=5.0)
    names = ["hah", "hal", "s11a", "C", "y"]
    box = {k: Interval(v) for k, v in p.items()}
    for n in names:
        a, b = sorted((p[n] * 0.98, p[n] * 1.02))
        box[n] = Interval(a, b)
    f = model.QUANTITIES["yhat_error"].func
    _, gi = value_and_gradient(f, box, names)
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = dict(p)
        for n in names:
            q[n] = rng.uniform(float(box[n].lo), float(box[n].hi))
        _, gf = value_and_gradient(f, q, names)
        for n in names:
            assert float(gi[n].lo) <= gf[n] * (1 + 1e-9) + 1e-30 or float(gi[n].lo) <= gf[n] * (1 - 1e-9) - 1e-30
            assert gf[n] - 1e-9 * abs(gf[n]) <= float(gi[n].hi) or gf[n] + 1e-9 * abs(gf[n]) <= float(gi[n].hi)


def test_batch_shape_and_kinds():
    box = {"x": Interval(np.linspace(1, 2, 5), np.linspace(1, 2, 5) + 0.1), "y": Interval(3.0, 4.0)}
    v, grad = value_and_gradient(lambda p: p["x"] * p["y"], box, ["x", "y"])
    assert v.shape == (5,) and grad["x"].shape == (5,) and grad["y"].shape == (5,)
    # d(xy)/dx = y in [3, 4]; d/dy = x
    assert np.all(grad["x"].lo <= 3.0) and np.all(grad["x"].hi >= 4.0)
    assert np.all(grad["y"].lo <= box["x"].lo) and np.all(grad["y"].hi >= box["x"].hi)


def test_constants_take_the_value_kind():
    xi = Dual(Interval(1.0, 2.0), Interval(np.ones(1)))
    xf = Dual(1.5, np.ones(1))
    assert isinstance(xi, IntervalDual) and isinstance(xf, FloatDual)
    pi_i = numeric.constant("pi", xi)
    assert (isinstance(pi_i, Interval) and float(pi_i.lo) < math.pi <= float(pi_i.hi)) or float(pi_i.lo) <= math.pi
    assert isinstance(numeric.constant("pi", xf), float)
    # reflected operators with Interval and float constants
    r = Interval(2.0, 3.0) * xi + 1.0 - xi / 2.0
    assert isinstance(r, IntervalDual)
    assert bool(r.grad[..., 0].contains(2.5))


def test_bad_operations():
    x = Dual(1.0, np.ones(1))
    with pytest.raises(TypeError):
        x**0.5
    with pytest.raises(TypeError):
        x + True
    with pytest.raises(TypeError):
        bool(x)
    with pytest.raises(KeyError):
        value_and_gradient(lambda p: p["x"], {"x": 1.0}, ["z"])


def test_abs_derivative_hull_at_zero():
    _, grad = value_and_gradient(lambda p: numeric.abs(p["x"]), {"x": Interval(-1.0, 2.0)}, ["x"])
    # [-1, 1] (up to the kernel's outward rounding of the products)
    assert float(grad["x"].lo) == pytest.approx(-1, abs=1e-15) and float(grad["x"].hi) == pytest.approx(1, abs=1e-15)
    _, grad = value_and_gradient(lambda p: numeric.abs(p["x"]), {"x": Interval(0.0, 2.0)}, ["x"])
    # |x| == x on [0, 2]: the derivative is exactly 1, not the hull [-1, 1]
    assert float(grad["x"].lo) == pytest.approx(1, abs=1e-15) and float(grad["x"].hi) == pytest.approx(1, abs=1e-15)


def trig(p):
    x, y = p["x"], p["y"]
    return numeric.sin(x * y) + numeric.cos(x) ** 2 + numeric.atan(y - x)


def trig_grad(x, y):
    # hand-derived: d sin(xy) = cos(xy) (y dx + x dy); d cos(x)^2 = -2 cos x sin x dx;
    # d atan(y - x) = (dy - dx) / (1 + (y - x)^2)
    a = 1 / (1 + (y - x) ** 2)
    return y * math.cos(x * y) - 2 * math.cos(x) * math.sin(x) - a, x * math.cos(x * y) + a


def test_trig_chain_rule_on_floats():
    for x, y in [(0.3, 1.2), (-2.0, 0.5), (10.0, 3.0)]:
        v, grad = value_and_gradient(trig, {"x": x, "y": y}, ["x", "y"])
        dx, dy = trig_grad(x, y)
        assert v == pytest.approx(trig({"x": x, "y": y}), rel=1e-14)
        assert grad["x"] == pytest.approx(dx, rel=1e-12, abs=1e-14)
        assert grad["y"] == pytest.approx(dy, rel=1e-12, abs=1e-14)


@settings(max_examples=40, deadline=None)
@given(st.floats(-4.0, 4.0), st.floats(-4.0, 4.0), st.floats(0.0, 0.5), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_trig_interval_gradient_encloses_exact_derivatives(x0, y0, w, ux, uy):
    box = {"x": Interval(x0, x0 + w), "y": Interval(y0, y0 + w)}
    v, grad = value_and_gradient(trig, box, ["x", "y"])
    x, y = min(x0 + ux * w, x0 + w), min(y0 + uy * w, y0 + w)
    dx, dy = trig_grad(x, y)
    tol = 1e-12  # the closed form is evaluated in floats
    assert grad["x"].lo - tol <= dx <= grad["x"].hi + tol
    assert grad["y"].lo - tol <= dy <= grad["y"].hi + tol
    assert v.lo - tol <= trig({"x": x, "y": y}) <= v.hi + tol


def test_atan2_chain_rule_floats_and_intervals():
    def phase(p):
        return numeric.atan2(p["y"], p["x"] - 1.0)

    for x, y in [(0.3, 1.2), (-2.0, 0.5), (3.0, -4.0)]:
        _, grad = value_and_gradient(phase, {"x": x, "y": y}, ["x", "y"])
        den = (x - 1.0) ** 2 + y**2
        assert grad["x"] == pytest.approx(-y / den, rel=1e-13)
        assert grad["y"] == pytest.approx((x - 1.0) / den, rel=1e-13)
    box = {"x": Interval(2.0, 2.5), "y": Interval(0.5, 1.0)}
    v, grad = value_and_gradient(phase, box, ["x", "y"])
    for x, y in [(2.0, 0.5), (2.5, 1.0), (2.2, 0.7)]:
        den = (x - 1.0) ** 2 + y**2
        assert grad["x"].lo <= -y / den <= grad["x"].hi
        assert grad["y"].lo <= (x - 1.0) / den <= grad["y"].hi
        assert v.lo <= math.atan2(y, x - 1.0) <= v.hi


def _cubic(p):
    """x^3 - 3 x y + y^2 (polynomial: exact rational values at float points)."""
    x, y = p["x"], p["y"]
    return x * x * x - 3 * x * y + y * y


def _cubic_exact(x: float, y: float) -> Fraction:
    fx, fy = Fraction(x), Fraction(y)
    return fx**3 - 3 * fx * fy + fy**2


def test_mean_value_form_encloses_the_function_over_the_box():
    # boxes straddling the saddle at (0, 0) and (1, 1), gradients from AD on the box;
    # the form must hold the exact value at every sampled point and at the corners
    rng = np.random.default_rng(7)
    m = 200
    lo = rng.uniform(-2.0, 1.5, (m, 2))
    hi = lo + rng.uniform(0.0, 1.0, (m, 2))
    c = np.clip(0.5 * lo + 0.5 * hi, lo, hi)
    _v, grads = value_and_gradient(
        _cubic, {"x": Interval._make(lo[:, 0], hi[:, 0]), "y": Interval._make(lo[:, 1], hi[:, 1])}, ["x", "y"]
    )
    fc = _cubic({"x": Interval(c[:, 0]), "y": Interval(c[:, 1])})
    g_lo = np.stack([grads["x"].lo, grads["y"].lo], axis=1)
    g_hi = np.stack([grads["x"].hi, grads["y"].hi], axis=1)
    enc = mean_value_form(fc, g_lo, g_hi, lo, hi, c)
    for i in range(m):
        pts = [(lo[i, 0], lo[i, 1]), (lo[i, 0], hi[i, 1]), (hi[i, 0], lo[i, 1]), (hi[i, 0], hi[i, 1])]
        pts += [tuple(lo[i] + (hi[i] - lo[i]) * rng.random(2)) for _ in range(8)]
        for x, y in pts:
            exact = _cubic_exact(float(x), float(y))
            assert Fraction(enc.lo[i]) <= exact <= Fraction(enc.hi[i]), (i, x, y)
    # and it is a centred form: on narrow boxes its width is O(width), far below the
    # natural evaluation's on the same boxes would be on wide ones (here: at most the
    # gradient's magnitude times the box width, plus rounding)
    wid = enc.hi - enc.lo
    bound = np.sum(np.maximum(np.abs(g_lo), np.abs(g_hi)) * (hi - lo), axis=1) + (fc.hi - fc.lo)
    assert np.all(wid <= bound * (1 + 1e-12) + 1e-300)


def test_mean_value_form_skips_a_thin_column_with_an_unknown_derivative():
    # x thin on every row: its term is exactly 0 even with the enclosure [-inf, inf]
    lo = np.array([[1.0, 0.0], [2.0, -1.0]])
    hi = np.array([[1.0, 0.5], [2.0, 1.0]])
    c = np.array([[1.0, 0.25], [2.0, 0.0]])
    fc = Interval(np.array([3.0, 4.0]))
    g_lo = np.array([[-np.inf, 2.0], [-np.inf, -1.0]])
    g_hi = np.array([[np.inf, 2.0], [np.inf, 1.0]])
    enc = mean_value_form(fc, g_lo, g_hi, lo, hi, c)
    # f(c) + G_y (Y - c_y): [3 + 2 * -0.25, 3 + 2 * 0.25] and [4 - 1, 4 + 1], rounded
    # outward by a few ulps at most (never the whole line)
    exact_lo, exact_hi = np.array([2.5, 3.0]), np.array([3.5, 5.0])
    assert np.all(enc.lo <= exact_lo) and np.all(enc.hi >= exact_hi)
    assert np.all(exact_lo - enc.lo <= 8 * np.spacing(exact_lo)) and np.all(
        enc.hi - exact_hi <= 8 * np.spacing(exact_hi)
    )
