"""Column-sparse gradients of :mod:`robustpiezo.autodiff`: same floats as the dense rules.

The dense reference is the public constructor ``Dual(value, dense_grad)``, which keeps
every column: on it each rule runs over all ``n`` columns exactly as a dense forward-mode
implementation does. Seeded duals (``seed``/``value_and_gradient``) carry only the
columns an operation touched; the kept columns must be bit-identical to the dense ones
and the others exactly ``[0, 0]``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from robustpiezo import numeric
from robustpiezo.autodiff import Dual, FloatDual, IntervalDual, seed, value_and_gradient
from robustpiezo.intervals import Interval

NAMES = ["x", "y", "z", "w"]


def dense_seed(box, wrt):
    """Duals with the full dense gradient ``e_i`` (every column kept)."""
    shape = np.broadcast_shapes(*(box[k].shape if isinstance(box[k], Interval) else np.shape(box[k]) for k in wrt))
    out = dict(box)
    for i, name in enumerate(wrt):
        e = np.zeros((*shape, len(wrt)))
        e[..., i] = 1.0
        x = box[name]
        out[name] = Dual(x, Interval._make(e, e.copy())) if isinstance(x, Interval) else Dual(x, e)
    return out


# expressions over x, y, z, w (w is never used: its partial must be an exact zero)
EXPRESSIONS = {
    "sum_mixed": lambda p: p["x"] + p["y"] - (p["z"] + p["x"]),
    "product_mixed": lambda p: p["x"] * p["y"] + p["z"] * (p["x"] + 1.5),
    "constants_left": lambda p: 2.0 - p["x"] + 3 * p["y"] + Interval(1.0, 2.0) * p["z"] - 4 / p["y"],
    "constants_right": lambda p: (p["x"] - 0.5) * 2 + p["y"] / 3.0 - p["z"] * Interval(-1.0, 1.0) + p["x"] / 7,
    "division": lambda p: p["x"] / p["y"] + (p["z"] + 2) / (p["x"] + p["y"]) - p["y"] / (p["z"] + 5),
    "pow": lambda p: p["x"] ** 3 - (p["y"] + p["z"]) ** 2 + p["z"] ** 1 + p["y"] ** 0 * p["x"] + p["x"] ** 2.0,
    "math": lambda p: (
        numeric.sqrt(p["y"] * p["y"] + 1) * numeric.exp(-p["x"])
        + numeric.log(p["z"] + 4) * numeric.abs(p["x"] - 0.2)
        - numeric.abs(p["y"])
    ),
    "chained": lambda p: ((p["x"] * p["y"] - p["z"]) / (1 + p["x"] * p["x"]) * (-p["y"]) + (-p["z"]) - p["x"]) ** 2,
    "one_variable": lambda p: (-p["z"]) * 3 - numeric.exp(p["z"]) / 2,
    "neg_zero_columns": lambda p: (-p["x"]) - p["y"] + (-p["z"]) - (-p["x"]),
}


def interval_box(n, rng, scalar=()):
    box = {}
    for k in NAMES:
        if k in scalar:
            box[k] = Interval(0.3, 0.6)
            continue
        a = rng.uniform(-1.0, 1.0, n) if k == "x" else rng.uniform(0.5, 2.0, n)
        box[k] = Interval._make(a, a + rng.uniform(0.0, 0.3, n) * (rng.random(n) < 0.9))
    return box


def assert_same(a, b):
    if isinstance(a, Interval):
        assert isinstance(b, Interval)
        assert np.array_equal(a.lo, b.lo, equal_nan=True) and np.array_equal(a.hi, b.hi, equal_nan=True)
    else:
        assert not isinstance(b, Interval)
        assert np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)


def check_against_dense(f, box, wrt):
    value, grads = value_and_gradient(f, box, wrt)
    ref = f(dense_seed(box, wrt))
    sparse = f(seed(box, wrt))
    if not isinstance(sparse, Dual):  # f uses none of wrt: a plain value, exact zero partials
        assert not isinstance(ref, Dual)
        assert_same(value, ref)
        for g in grads.values():
            assert np.all((g.lo == 0) & (g.hi == 0)) if isinstance(g, Interval) else np.all(np.asarray(g) == 0)
        return sparse
    assert sparse.cols == tuple(sorted(sparse.cols)) and set(sparse.cols) <= set(range(len(wrt)))
    assert ref.cols == tuple(range(len(wrt)))
    assert_same(value, ref.value)
    shape = value.shape if isinstance(value, Interval) else np.shape(value)
    for i, name in enumerate(wrt):
        g = grads[name]
        assert (g.shape if isinstance(g, Interval) else np.shape(g)) == shape
        dense = ref.grad[..., i]
        if isinstance(dense, Interval):
            dense = Interval._make(np.broadcast_to(dense.lo, shape), np.broadcast_to(dense.hi, shape))
        else:
            dense = np.broadcast_to(dense, shape)
        if i in sparse.cols:
            assert_same(g, dense)
        elif isinstance(g, Interval):
            # never touched: exactly [0, 0]; the dense column may have lost the exact zero
            # (empty values) but encloses 0
            assert np.all(g.lo == 0) and np.all(g.hi == 0)
            assert np.all(dense.lo <= 0) and np.all(dense.hi >= 0)
        else:
            assert np.all(np.asarray(g) == 0) and np.all(np.asarray(dense) == 0)
    return sparse


@pytest.mark.parametrize("name", sorted(EXPRESSIONS))
@pytest.mark.parametrize("n", [40, 3000])  # below and above the kernel's whole-array threshold
def test_interval_batches_match_dense(name, n):
    rng = np.random.default_rng(n)
    f = EXPRESSIONS[name]
    for wrt in (NAMES, ["w", "z", "y", "x"], ["z", "w"], ["x"], ["w"]):
        check_against_dense(f, interval_box(n, rng), wrt)
        # batch broadcasting: some variables scalar, others batched
        check_against_dense(f, interval_box(n, rng, scalar=("y", "w")), wrt)


@pytest.mark.parametrize("name", sorted(EXPRESSIONS))
def test_float_kinds_match_dense(name):
    rng = np.random.default_rng(7)
    f = EXPRESSIONS[name]
    scalar = {"x": 0.3, "y": 1.2, "z": 0.7, "w": 2.0}
    arrays = {"x": rng.uniform(-1, 1, 25), "y": rng.uniform(0.5, 2, 25), "z": rng.uniform(0, 1, 25), "w": 0.5}
    for box in (scalar, arrays):
        for wrt in (NAMES, ["y", "w"], ["w"]):
            d = check_against_dense(f, box, wrt)
            # an Interval constant (constants_*) makes an interval dual
            assert isinstance(d, IntervalDual if name.startswith("constants") else FloatDual) or not isinstance(d, Dual)


def test_column_sets():
    rng = np.random.default_rng(3)
    p = seed(interval_box(10, rng), NAMES)
    x, y, z = p["x"], p["y"], p["z"]
    assert x.cols == (0,) and x.part.shape == (10, 1) and x.n == 4
    assert (x + 1).cols == (0,) and (1 - x).cols == (0,) and (2 * x).cols == (0,) and (x / 3).cols == (0,)
    assert (3 / z).cols == (2,) and (Interval(1.0, 2.0) * z).cols == (2,) and (z - Interval(1.0)).cols == (2,)
    assert (x * y).cols == (0, 1) and (z / x).cols == (0, 2) and (z - y + x).cols == (0, 1, 2)
    assert numeric.sqrt(y).cols == (1,) and numeric.exp(z).cols == (2,) and numeric.log(y).cols == (1,)
    assert numeric.abs(x).cols == (0,) and (x**3).cols == (0,) and (y**0).cols == (1,)
    assert (y * 0).cols == (1,)  # an exact-zero enclosure is not a proof: the column stays
    assert (x**1) is x
    # the dense view: exact zeros outside the kept columns
    g = (x * y).grad
    assert g.shape == (10, 4)
    assert np.all(g.lo[:, 2:] == 0) and np.all(g.hi[:, 2:] == 0)
    assert np.all(g.lo[:, 0] <= y.value.lo) and np.all(g.hi[:, 0] >= y.value.hi)
    assert np.all(g.lo[:, 1] <= x.value.lo) and np.all(g.hi[:, 1] >= x.value.hi)


def test_ignored_variable_gets_exact_zero_of_the_right_kind():
    f = lambda p: p["x"] * p["x"] - numeric.sqrt(p["y"])  # noqa: E731
    n = 5000
    box = {"x": Interval(np.linspace(1, 2, n), np.linspace(1, 2, n) + 0.1), "y": Interval(2.0, 3.0), "z": 1.0}
    box["z"] = Interval(np.zeros(n), np.ones(n))
    _, g = value_and_gradient(f, box, ["z", "x", "y"])
    assert isinstance(g["z"], Interval) and g["z"].shape == (n,)
    assert np.all(g["z"].lo == 0) and np.all(g["z"].hi == 0)
    assert np.all(g["x"].lo <= 2 * box["x"].lo) and np.all(g["x"].hi >= 2 * box["x"].hi)
    # float kinds: 0.0 for scalars, a zeros array for batches
    _, g = value_and_gradient(f, {"x": 1.5, "y": 4.0, "z": 0.0}, ["z", "x", "y"])
    assert g["z"] == 0.0 and type(g["z"]) is float
    assert g["x"] == 3.0 and g["y"] == pytest.approx(-0.25, rel=1e-15)
    _, g = value_and_gradient(f, {"x": np.array([1.0, 2.0]), "y": 4.0, "z": 0.0}, ["z", "x"])
    assert isinstance(g["z"], np.ndarray) and g["z"].tolist() == [0.0, 0.0]
    assert g["x"].tolist() == [2.0, 4.0]


def test_negated_zero_column_stays_exact():
    # dense: -grad makes the untouched columns [-0, -0] (the blockwise kernel rounded
    # -0 - 0 out to [-5e-324, 0] before 917a677). The sparse column is never touched: [0, 0].
    n = 5000
    box = {k: Interval(np.full(n, 1.0), np.full(n, 2.0)) for k in ("x", "y", "z")}
    f = lambda p: (-p["x"]) - p["y"]  # noqa: E731
    _, g = value_and_gradient(f, box, ["x", "y", "z"])
    assert np.all(g["z"].lo == 0) and np.all(g["z"].hi == 0)
    assert np.all(g["x"].lo <= -1) and np.all(g["x"].hi >= -1) and np.all(g["y"].lo <= -1) and np.all(g["y"].hi >= -1)
    dense = f(dense_seed(box, ["x", "y", "z"])).grad[..., 2]
    assert np.all(dense.lo <= 0) and np.all(dense.hi >= 0)


def test_hand_derived_derivatives_enclosed():
    # f = x y / (x + z) + sqrt(y) exp(-z) - log(x) |z - 1/2|; w ignored
    def f(p):
        x, y, z = p["x"], p["y"], p["z"]
        return x * y / (x + z) + numeric.sqrt(y) * numeric.exp(-z) - numeric.log(x) * numeric.abs(z - 0.5)

    def grad(x, y, z):
        s = math.copysign(1.0, z - 0.5)
        dx = y * z / (x + z) ** 2 - abs(z - 0.5) / x
        dy = x / (x + z) + math.exp(-z) / (2 * math.sqrt(y))
        dz = -x * y / (x + z) ** 2 - math.sqrt(y) * math.exp(-z) - math.log(x) * s
        return dx, dy, dz

    rng = np.random.default_rng(11)
    n = 200
    lo = {"x": rng.uniform(0.5, 2, n), "y": rng.uniform(0.5, 2, n), "z": rng.uniform(0.6, 2, n), "w": np.zeros(n)}
    box = {k: Interval._make(v, v + 0.01) for k, v in lo.items()}
    _, gi = value_and_gradient(f, box, ["w", "z", "x", "y"])
    assert np.all(gi["w"].lo == 0) and np.all(gi["w"].hi == 0)
    for i in range(n):
        pt = {k: lo[k][i] + 0.005 for k in lo}
        want = dict(zip("xyz", grad(pt["x"], pt["y"], pt["z"]), strict=True))
        _, gf = value_and_gradient(f, pt, ["w", "z", "x", "y"])
        assert gf["w"] == 0.0
        for k in "xyz":
            assert gf[k] == pytest.approx(want[k], rel=1e-12, abs=1e-14)
            tol = 1e-12 * (1 + abs(want[k]))
            assert gi[k].lo[i] - tol <= want[k] <= gi[k].hi[i] + tol


def test_dense_constructor_grad_property_and_kinds():
    v = Interval(np.array([1.0, 2.0]), np.array([1.5, 2.5]))
    d = Dual(v, Interval._make(np.ones((2, 3)), np.ones((2, 3))))
    assert isinstance(d, IntervalDual) and d.cols == (0, 1, 2) and d.n == 3 and d.grad is d.part
    f = Dual(np.array([1.0, 2.0]), np.ones((2, 3)))
    assert isinstance(f, FloatDual) and f.cols == (0, 1, 2)
    f.grad = np.zeros((2, 2))
    assert f.n == 2 and f.cols == (0, 1)
    with pytest.raises(ValueError):
        Dual(1.0, 2.0)  # no variables axis
    p = seed({"x": 1.0, "y": 2.0}, ["x", "y"])
    with pytest.raises(ValueError):
        p["x"] + Dual(1.0, np.ones(3))  # different numbers of variables
    q = seed({"x": Interval(1.0, 2.0)}, ["x"])["x"] * Dual(Interval(3.0), Interval(np.ones(1)))
    assert isinstance(q, IntervalDual) and q.cols == (0,)
    # a float dual meeting an interval constant becomes an interval dual
    r = p["x"] * Interval(2.0, 3.0) + p["y"]
    assert isinstance(r, IntervalDual) and r.cols == (0, 1)
    assert float(r.grad[..., 0].lo) <= 2.0 and float(r.grad[..., 0].hi) >= 3.0
    assert "grad=" in repr(r)


def test_chain_is_the_rule_of_a_unary_function():
    # g = exp: chain(exp(v), exp(v)) gives the same dual as the math layer's rule
    rng = np.random.default_rng(3)
    box = interval_box(500, rng)
    d = seed(box, ["x", "y", "z"])
    u = d["x"] * d["y"]  # columns (0, 1): z's partial is an implicit zero
    v = numeric.exp(u.value)
    a, b = u.chain(v, v), numeric.exp(u)
    assert a.cols == b.cols == (0, 1)
    assert_same(a.value, b.value)
    assert_same(a.part, b.part)


def test_map_rows_keeps_the_columns_and_the_exact_zeros():
    rng = np.random.default_rng(4)
    box = interval_box(600, rng)
    rows = np.flatnonzero(rng.random(600) < 0.3)
    d = seed(box, ["x", "y", "z"])
    u = d["x"] * d["x"] + d["z"]  # y's partial is exactly zero
    sub = u.map_rows(lambda t: t[rows])
    ref = (lambda p: p["x"] * p["x"] + p["z"])(seed({k: box[k][rows] for k in NAMES}, ["x", "y", "z"]))
    assert sub.cols == ref.cols == (0, 2)
    assert_same(sub.value, ref.value)
    assert_same(sub.part, ref.part)
    g = sub.grad[..., 1]  # the dense view: the untouched column is the exact zero
    assert np.all(g.lo == 0) and np.all(g.hi == 0)
