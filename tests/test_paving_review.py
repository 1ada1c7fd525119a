"""Review of the paving changes of 2026-12-13 (smear bisection, final [0, 0] boxes,
min_level re-bisection, directional refinement, one outside test per box with P in
pieces, time-limited chunking, parallel refinement; design.py signed |q| and the
insensitive observer rows).

Every check is against an exact closed form: inside boxes hold for the whole tolerance
box (exact worst case over the box), outside boxes have one parameter value violating
on the whole box (exact minimum over the box, for p on a grid that contains the
engine's candidate points), and inside + boundary + outside tile the design box.
"""

from __future__ import annotations

import numpy as np
import pytest
from paving_checks import assert_same_paving, in_boxes, xy

from robustpiezo import numeric
from robustpiezo.intervals import Interval
from robustpiezo.paving import Constraint, Problem, Uncertain, Variable, pave

_xy, _in_boxes = xy, in_boxes  # tests/paving_checks.py


def _tiles(pv):
    """inside + boundary + outside tile the design box: volume, and no sampled point lost."""
    lo = np.array([v.lo for v in pv.variables])
    hi = np.array([v.hi for v in pv.variables])
    assert pv.total_volume == pytest.approx(float(np.prod(hi - lo)), rel=1e-12)
    pts = lo + (hi - lo) * np.random.default_rng(3).random((4000, len(lo)))
    allb = np.concatenate([pv.inside, pv.boundary, pv.outside])
    assert _in_boxes(pts, allb).all()
    # no overlap of positive volume: the volumes add up exactly and every point is hit
    # at least once; additionally, decided boxes never overlap boxes of the other status
    if len(pv.inside) and len(pv.outside):
        mids = 0.5 * (pv.inside[:, :, 0] + pv.inside[:, :, 1])
        assert not _in_boxes(mids, pv.outside).any()


def _same(a, b):
    assert_same_paving(a, b)


# ------------------------------------------------- 1. derivative exactly [0, 0] on parts
def _relu(u):
    # max(u, 0) written with |.|: the AD derivative is exactly [0, 0] where u < 0
    return 0.5 * (numeric.abs(u) + u)


def _relu_problem():
    c = Constraint("g", lambda p: _relu(p["x"] - 1.0) ** 2 + p["y"] ** 2, hi=0.5)
    return Problem(_xy(), (c,))


def _relu_f(x, y):
    return np.maximum(x - 1.0, 0.0) ** 2 + y**2


@pytest.mark.parametrize("refine", [0, 1, 2, 16])
@pytest.mark.parametrize("min_level", [1, 4096])
def test_zero_derivative_region_sound(refine, min_level):
    pv = pave(_relu_problem(), refine_slices=refine, min_level=min_level)
    assert pv.complete
    _tiles(pv)
    b = pv.inside
    # convex: max over the box at a corner
    fmax = np.maximum(_relu_f(b[:, 0, 0], 0 * b[:, 1, 0]), _relu_f(b[:, 0, 1], 0 * b[:, 1, 0])) + np.maximum(
        b[:, 1, 0] ** 2, b[:, 1, 1] ** 2
    )
    assert np.all(fmax <= 0.5)
    o = pv.outside
    # exact min over the box (nearest point to the minimiser set)
    xn = np.clip(1.0, o[:, 0, 0], o[:, 0, 1])
    xn = np.where(o[:, 0, 1] < 1.0, o[:, 0, 1], xn)  # relu 0 anyway there
    yn = np.clip(0.0, o[:, 1, 0], o[:, 1, 1])
    assert np.all(_relu_f(np.minimum(xn, np.maximum(o[:, 0, 0], 1.0)), yn) > 0.5)
    # the set is covered
    rng = np.random.default_rng(5)
    pts = rng.uniform(-2, 2, (20000, 2))
    true = _relu_f(pts[:, 0], pts[:, 1]) <= 0.5
    assert _in_boxes(pts[true], np.concatenate([pv.inside, pv.boundary])).all()


def test_zero_derivative_depends_elsewhere_not_inherited():
    """x has a [0, 0] derivative on x < 1 only: the boxes across x = 1 must still be cut
    in x (the set's right edge x = 1 + sqrt(0.5 - y^2) is resolved)."""
    pv = pave(_relu_problem(), refine_slices=0)
    bd = pv.boundary
    # every boundary box meeting x > 1.05 is narrow in x (at most eps): it was bisected
    right = bd[:, 0, 1] > 1.05
    assert right.any()
    assert np.all(bd[right, 0, 1] - bd[right, 0, 0] <= 0.05 + 1e-12)


def test_variable_unused_by_every_constraint():
    c = Constraint("g", lambda p: p["y"] ** 2, hi=0.5)
    pv = pave(Problem(_xy(), (c,)))
    _tiles(pv)
    assert np.all(np.maximum(pv.inside[:, 1, 0] ** 2, pv.inside[:, 1, 1] ** 2) <= 0.5)
    # boxes stay full width in x (never cut)
    assert np.all(pv.inside[:, 0, 0] == -2.0) and np.all(pv.inside[:, 0, 1] == 2.0)


def test_second_constraint_uses_x_after_first_is_done():
    # c1 (y only) is decided inside early; c2 needs x: x must still be bisected there
    c1 = Constraint("c1", lambda p: p["y"] ** 2, hi=3.0)
    c2 = Constraint("c2", lambda p: _relu(p["x"]) + 0.0 * p["y"], hi=0.7)
    pv = pave(Problem(_xy(), (c1, c2)))
    _tiles(pv)
    b = pv.inside
    assert np.all(b[:, 0, 1] <= 0.7) and np.all(np.maximum(b[:, 1, 0] ** 2, b[:, 1, 1] ** 2) <= 3.0)
    o = pv.outside
    assert np.all(
        (o[:, 0, 0] > 0.7) | (np.minimum(o[:, 1, 0] ** 2, o[:, 1, 1] ** 2) * (o[:, 1, 0] * o[:, 1, 1] > 0) > 3.0)
    )
    assert pv.inside_volume > 0.9 * (2.7 * 2 * np.sqrt(3.0)) - 0.5


# ------------------------------------ 2. non-monotone in p with param_splits (outside)
def _nm_problem(m=4):
    c = Constraint("g", lambda p: p["x"] ** 2 + p["y"] ** 2 + (p["p"] - 0.3 * p["x"]) ** 2, hi=1.5)
    return Problem(_xy(eps=0.04), (c,), (Uncertain("p", -1.0, 1.0),), {}, {"p": m})


def _nm_check(pv):
    _tiles(pv)
    b = pv.inside
    # robust f = x^2 + y^2 + (1 + 0.3|x|)^2: convex, max at a corner
    bx, by = b[:, 0, :], b[:, 1, :]
    fmax = np.max(bx**2 + (1 + 0.3 * np.abs(bx)) ** 2, axis=1) + np.max(by**2, axis=1)
    assert np.all(fmax <= 1.5)
    o = pv.outside
    ps = np.union1d(np.linspace(-1, 1, 801), [-0.875, -0.625, -0.375, -0.125, 0.125, 0.375, 0.625, 0.875])
    # exact min over the box for fixed p: x^2 + (p - 0.3x)^2 = 1.09 x^2 - 0.6 p x + p^2
    xv = np.clip((0.3 * ps[None, :]) / 1.09, o[:, 0, 0, None], o[:, 0, 1, None])
    gx = 1.09 * xv**2 - 0.6 * ps[None, :] * xv + ps[None, :] ** 2
    yv = np.clip(0.0, o[:, 1, 0], o[:, 1, 1])
    some_p = (gx + (yv**2)[:, None] > 1.5).any(axis=1)
    assert some_p.all(), f"{(~some_p).sum()} outside boxes without a violating p"


@pytest.mark.parametrize("m", [1, 2, 4, 7])
def test_nonmonotone_param_splits_sound(m):
    _nm_check(pave(_nm_problem(m)))


def test_nonmonotone_param_splits_small_chunks_sound():
    # small chunks: the single-phase path (every piece's outside test) on every call
    _nm_check(pave(_nm_problem(4), chunk=200))


def test_param_splits_workers_sound():
    _nm_check(pave(_nm_problem(4), workers=2, parallel_threshold=512))


def test_param_splits_workers_identity():
    """workers=2 gives the same paving as workers=1 (documented: "with the same result")."""
    a = pave(_nm_problem(4), workers=1, parallel_threshold=512)
    b = pave(_nm_problem(4), workers=2, parallel_threshold=512)
    _same(a, b)


def test_param_splits_chunk_independence():
    """Decisions do not depend on the batch size (they did with P in pieces: one outside
    test per box in batches of >= _TWO_PHASE_ROWS rows, all pieces in smaller ones)."""
    a = pave(_nm_problem(4))
    b = pave(_nm_problem(4), chunk=200)
    _same(a, b)


# ------------------------------------------------------------- 3. two-sided, monotone p
def test_two_sided_linear_in_p():
    c = Constraint("g", lambda p: p["x"] * p["p"] + p["y"], lo=-0.5, hi=0.5)
    pv = pave(Problem(_xy(eps=0.04), (c,), (Uncertain("p", 0.5, 1.5),), {}, {"p": 3}))
    _tiles(pv)
    b = pv.inside
    for pp in (0.5, 1.5):
        v = b[:, 0, :, None] * pp + b[:, 1, None, :]
        assert np.all(v >= -0.5) and np.all(v <= 0.5)
    o = pv.outside
    ps = np.linspace(0.5, 1.5, 401)
    mn = np.minimum(o[:, 0, 0, None] * ps, o[:, 0, 1, None] * ps) + o[:, 1, 0, None]
    mx = np.maximum(o[:, 0, 0, None] * ps, o[:, 0, 1, None] * ps) + o[:, 1, 1, None]
    assert ((mn > 0.5) | (mx < -0.5)).any(axis=1).all()


# ------------------------------------------------------------------ 4. discrete variable
@pytest.mark.parametrize("min_level", [1, 1024])
def test_discrete_with_zero_derivative(min_level):
    xs = (-1.5, -0.5, 0.0, 0.7, 1.9)
    v = (Variable("x", 0, 0, 0, choices=xs), Variable("y", -2.0, 2.0, 0.05))
    c = Constraint("g", lambda p: _relu(p["x"] - 0.5) ** 2 + p["y"] ** 2, hi=1.0)
    pv = pave(Problem(v, (c,)), min_level=min_level, refine_slices=16)
    for x in xs:
        w = 0.0
        for key in ("inside", "boundary", "outside"):
            bx = getattr(pv, key)
            sel = bx[:, 0, 0] == x
            assert np.all(bx[sel, 0, 1] == x)
            w += float(np.sum(bx[sel, 1, 1] - bx[sel, 1, 0]))
        assert w == pytest.approx(4.0, rel=1e-12)
        f0 = max(x - 0.5, 0.0) ** 2
        ins = pv.inside[pv.inside[:, 0, 0] == x]
        assert np.all(f0 + np.maximum(ins[:, 1, 0] ** 2, ins[:, 1, 1] ** 2) <= 1.0)
        out = pv.outside[pv.outside[:, 0, 0] == x]
        yn = np.clip(0.0, out[:, 1, 0], out[:, 1, 1])
        assert np.all(f0 + yn**2 > 1.0)


# ------------------------------------------------------------------------ 5. early stops
@pytest.mark.parametrize("max_boxes", [1, 10, 100, 1000, 5000])
def test_max_boxes_tiles(max_boxes):
    pv = pave(_nm_problem(4), max_boxes=max_boxes)
    _tiles(pv)


@pytest.mark.parametrize("max_seconds", [0.0, 1e-4, 0.01, 0.05, 0.1, 0.2])
def test_max_seconds_tiles(max_seconds):
    pv = pave(_nm_problem(4), max_seconds=max_seconds)
    _nm_check(pv)


def test_max_seconds_during_final_refinement_tiles():
    # a refinement long enough to be cut: many final boxes, refine_slices large
    prob = _relu_problem()
    import time

    t = time.perf_counter()
    full = pave(prob, refine_slices=16)
    elapsed = time.perf_counter() - t
    _tiles(full)
    for frac in (0.5, 0.8, 0.95):
        pv = pave(prob, refine_slices=16, max_seconds=frac * elapsed, chunk=64)
        _tiles(pv)


# --------------------------------------------------------------- 6. workers identity
@pytest.mark.parametrize("refine", [0, 2, 8])
def test_workers_identity_no_splits(refine):
    a = pave(_relu_problem(), workers=1, parallel_threshold=64, refine_slices=refine)
    b = pave(_relu_problem(), workers=2, parallel_threshold=64, refine_slices=refine)
    _same(a, b)


# -------------------------------------------------------------------- 7. design.py rows
def test_insensitive_rows_take_scatter():
    from robustpiezo.autodiff import Dual
    from robustpiezo.design import _insensitive_rows, _scatter, _take

    dp0 = Interval._make(np.array([1.0, -1.0, 2.0, np.nan]), np.array([2.0, 1.0, 3.0, np.nan]))
    bad = _insensitive_rows(dp0)
    assert bad.tolist() == [False, True, False, True]
    assert _insensitive_rows(Interval._make(np.array([1.0, 2.0]), np.array([2.0, 3.0]))) is None
    assert _insensitive_rows(Interval._make(np.array([-1.0, -2.0]), np.array([2.0, 3.0]))) is None
    good = np.flatnonzero(~bad)
    v = Interval._make(np.arange(4.0), np.arange(4.0) + 1)
    t = _take(v, good, 4)
    assert t.lo.tolist() == [0.0, 2.0]
    assert _take(3.0, good, 4) == 3.0
    s = _scatter(t, good, 4)
    assert s.lo.tolist() == [0.0, -np.inf, 2.0, -np.inf] and s.hi.tolist() == [1.0, np.inf, 3.0, np.inf]
    d = Dual(v, np.ones((4, 2)))
    dt = _take(d, good, 4)
    ds = _scatter(dt, good, 4)
    assert ds.grad.lo.shape == (4, 2)
    assert np.all(np.isinf(ds.grad.lo[1])) and np.all(ds.grad.lo[0] == 1.0)


def test_signed_abs_equivalent_bounds():
    # |q| <= h paved as -h <= q <= h: same set; check on a closed form through the engine
    q = lambda p: p["x"] * p["p"] - p["y"]  # noqa: E731
    unc = (Uncertain("p", -1.0, 1.0),)
    a = pave(Problem(_xy(eps=0.04), (Constraint("a", lambda p: numeric.abs(q(p)), hi=0.8),), unc))
    s = pave(Problem(_xy(eps=0.04), (Constraint("s", q, lo=-0.8, hi=0.8),), unc))
    for pv in (a, s):
        _tiles(pv)
        b = pv.inside
        # robust: |x| + |y| <= 0.8 on the whole box (x p - y, p in [-1, 1])
        assert np.all(np.max(np.abs(b[:, 0, :]), 1) + np.max(np.abs(b[:, 1, :]), 1) <= 0.8)
        o = pv.outside
        ps = np.linspace(-1, 1, 401)
        # min over box of |x p - y| > 0.8 for some p: q's range over the box misses [-0.8, 0.8]
        qmin = np.minimum(o[:, 0, 0, None] * ps, o[:, 0, 1, None] * ps) - o[:, 1, 1, None]
        qmax = np.maximum(o[:, 0, 0, None] * ps, o[:, 0, 1, None] * ps) - o[:, 1, 0, None]
        assert ((qmin > 0.8) | (qmax < -0.8)).any(axis=1).all()
    # the signed form decides at least as much volume
    assert s.outside_volume >= a.outside_volume - 1e-12
    assert numeric is not None


def test_abs_requirement_with_negative_at_most_is_accepted():
    """|q| <= at_most < 0 is infeasible (every design outside), not an empty target."""
    from robustpiezo.design import DesignSpec, Requirement, VariableSpec

    spec = DesignSpec(
        "abs negative",
        (VariableSpec("L", (10e-3, 30e-3), 2e-3),),
        (Requirement("y", at_most=-1e-6, abs=True, inputs={"u": -100.0}),),
        None,
    )
    c = spec.problem().constraints[0]
    assert c.lo <= c.hi


@pytest.mark.parametrize("m", [1, 3, 8])
def test_forall_split_nonmonotone_two_sided(m):
    # |x t - y| <= 0.8 for every t in [-1, 1] (a forall input, split in m pieces) and
    # a non-monotone uncertain p: (p^2 - 0.25) x <= 0.3 for every p in [-1, 1], split 3
    c1 = Constraint("q", lambda p: p["x"] * p["t"] - p["y"], lo=-0.8, hi=0.8, forall={"t": (-1.0, 1.0)})
    c2 = Constraint("r", lambda p: (p["p"] ** 2 - 0.25) * p["x"], hi=0.3)
    prob = Problem(_xy(eps=0.04), (c1, c2), (Uncertain("p", -1.0, 1.0),), {}, {"t": m, "p": 3})
    for pv in (pave(prob), pave(prob, chunk=100, min_level=1, refine_slices=2)):
        _tiles(pv)
        b = pv.inside
        ax = np.max(np.abs(b[:, 0, :]), 1)
        # robust: |x| + |y| <= 0.8 and max_p (p^2 - 1/4) x = 0.75 x (x > 0), 0.25 |x| (x < 0)
        assert np.all(ax + np.max(np.abs(b[:, 1, :]), 1) <= 0.8)
        assert np.all(np.maximum(0.75 * b[:, 0, 1], -0.25 * b[:, 0, 0]) <= 0.3)
        o = pv.outside
        ts = np.linspace(-1, 1, 401)
        qmin = np.minimum(o[:, 0, 0, None] * ts, o[:, 0, 1, None] * ts) - o[:, 1, 1, None]
        qmax = np.maximum(o[:, 0, 0, None] * ts, o[:, 0, 1, None] * ts) - o[:, 1, 0, None]
        f1 = ((qmin > 0.8) | (qmax < -0.8)).any(axis=1)
        cs = np.linspace(-0.25, 0.75, 401)  # p^2 - 1/4 over p in [-1, 1]
        rmin = np.minimum(o[:, 0, 0, None] * cs, o[:, 0, 1, None] * cs)
        f2 = (rmin > 0.3).any(axis=1)
        assert (f1 | f2).all()
