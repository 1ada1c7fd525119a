"""Robust paving engine: sets known in closed form, quantifiers, determinism, bad input.

Every check is against an independent closed form: an inside box must lie in the true
set (decided from the box's extreme points, exactly), and densely sampled points of the
true set must lie in inside + boundary.
"""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
from guards import FakeClock
from paving_checks import assert_same_paving, in_boxes, xy

from robustpiezo.intervals import Interval, interval
from robustpiezo.parameters import PARAMETERS
from robustpiezo.paving import (
    Constraint,
    ModelQuantity,
    Paving,
    Problem,
    Uncertain,
    Variable,
    estimate_boxes,
    pave,
)

_xy, _in_boxes = xy, in_boxes  # tests/paving_checks.py


def _check_cover(pv: Paving, member, n=20000, seed=1):
    """True set (sampled) inside inside+boundary; sampled points of outside boxes not in it."""
    rng = np.random.default_rng(seed)
    lo = np.array([v.lo for v in pv.variables])
    hi = np.array([v.hi for v in pv.variables])
    pts = lo + (hi - lo) * rng.random((n, len(lo)))
    true = member(pts)
    assert true.any() and (~true).any()  # the test is not vacuous
    covered = _in_boxes(pts[true], np.concatenate([pv.inside, pv.boundary]))
    assert covered.all(), f"{(~covered).sum()} points of the set escape inside+boundary"
    # no volume lost: the three parts tile the design box
    total = float(np.prod(hi - lo))
    assert pv.total_volume == pytest.approx(total, rel=1e-12)


def _corners(boxes: np.ndarray) -> np.ndarray:
    """All 2^d corners of each box: (n, 2^d, d)."""
    d = boxes.shape[1]
    idx = np.array(np.meshgrid(*[[0, 1]] * d, indexing="ij")).reshape(d, -1).T
    return np.stack([boxes[:, j, idx[:, j]] for j in range(d)], axis=-1)


def test_disc():
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, hi=1.0)
    pv = pave(Problem(_xy(), (c,)))
    # the disc is convex: a box is in it iff its four corners are
    corners = _corners(pv.inside)
    assert np.all((corners**2).sum(-1) <= 1.0)
    _check_cover(pv, lambda q: (q**2).sum(1) <= 1.0)
    assert pv.inside_volume < math.pi < pv.inside_volume + pv.boundary_volume


def test_annulus_two_sided():
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, lo=0.25, hi=1.0)
    pv = pave(Problem(_xy(), (c,)))
    b = pv.inside
    # exact min and max of x^2 + y^2 over each box
    nearest = np.clip(0.0, b[:, :, 0], b[:, :, 1])
    rmin = (nearest**2).sum(1)
    rmax = np.maximum(b[:, :, 0] ** 2, b[:, :, 1] ** 2).sum(1)
    assert np.all(rmin >= 0.25) and np.all(rmax <= 1.0)
    r2 = lambda q: (q**2).sum(1)  # noqa: E731
    _check_cover(pv, lambda q: (r2(q) >= 0.25) & (r2(q) <= 1.0))
    # outside boxes really miss the annulus
    o = pv.outside
    near = np.clip(0.0, o[:, :, 0], o[:, :, 1])
    omin = (near**2).sum(1)
    omax = np.maximum(o[:, :, 0] ** 2, o[:, :, 1] ** 2).sum(1)
    assert np.all((omax < 0.25) | (omin > 1.0))
    exact = math.pi * (1.0 - 0.25)
    assert pv.inside_volume <= exact <= pv.inside_volume + pv.boundary_volume


def test_half_planes_intersection():
    cs = (
        Constraint("a", lambda p: p["x"] + 2 * p["y"], lo=1.0),
        Constraint("b", lambda p: p["x"] - p["y"], hi=0.5),
    )
    pv = pave(Problem(_xy(-1, 1, 0.02), cs))
    cn = _corners(pv.inside)
    assert np.all(cn[..., 0] + 2 * cn[..., 1] >= 1.0) and np.all(cn[..., 0] - cn[..., 1] <= 0.5)
    _check_cover(pv, lambda q: (q[:, 0] + 2 * q[:, 1] >= 1.0) & (q[:, 0] - q[:, 1] <= 0.5))


def _robust_linear(**kw):
    # x1 + p x2 <= 1 for every p in [1, 2], x in [0, 1]^2: exactly x1 + 2 x2 <= 1
    c = Constraint("g", lambda p: p["x1"] + p["p"] * p["x2"], hi=1.0)
    vs = (Variable("x1", 0, 1, 0.01), Variable("x2", 0, 1, 0.01))
    return Problem(vs, (c,), uncertain=(Uncertain("p", 1.0, 2.0),), **kw)


def test_robust_query_with_analytic_answer():
    pv = pave(_robust_linear())
    cn = _corners(pv.inside)
    assert np.all(cn[..., 0] + 2 * cn[..., 1] <= 1.0)  # robust: the worst p = 2
    # outside boxes: at p = 2 every point of the box violates
    o = pv.outside
    assert np.all(o[:, 0, 0] + 2 * o[:, 1, 0] > 1.0)
    pts = np.random.default_rng(3).random((20000, 2))
    true = pts[:, 0] + 2 * pts[:, 1] <= 1.0
    assert _in_boxes(pts[true], np.concatenate([pv.inside, pv.boundary])).all()
    exact = 0.25
    assert pv.inside_volume <= exact <= pv.inside_volume + pv.boundary_volume
    # the nominal set (p at its midpoint 1.5): x2 <= (1 - x1)/1.5, area 1/3
    nominal_exact = 1.0 / 3.0
    assert pv.nominal_inside_volume <= nominal_exact <= pv.nominal_inside_volume + pv.nominal_boundary_volume
    # plain SIVIA would leave the band between p = 1 and p = 2 undecided (area 0.25);
    # the quantified outside test decides it: boundary comparable to the p = 2 query
    plain = pave(
        Problem(_robust_linear().variables, (Constraint("g", lambda p: p["x1"] + 2.0 * p["x2"], hi=1.0),)),
        nominal=False,
    )
    assert pv.boundary_volume <= 1.5 * plain.boundary_volume + 1e-12


def test_robust_without_gradients_is_still_sound():
    pv = pave(_robust_linear(), use_gradient=False, nominal=False)
    cn = _corners(pv.inside)
    assert np.all(cn[..., 0] + 2 * cn[..., 1] <= 1.0)
    o = pv.outside
    assert np.all(o[:, 0, 0] + 2 * o[:, 1, 0] > 1.0)


def test_p_splits_sound():
    pv = pave(_robust_linear(param_splits={"p": 3}), nominal=False)
    cn = _corners(pv.inside)
    assert np.all(cn[..., 0] + 2 * cn[..., 1] <= 1.0)


def test_discrete_variable():
    vs = (Variable("x", -2, 2, 0.05), Variable("k", 0, 0, 0, choices=(0.0, 1.0, 1.25)))
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["k"] ** 2, hi=2.0)
    pv = pave(Problem(vs, (c,)), nominal=False)
    for k in (0.0, 1.0, 1.25):
        sel = pv.inside[pv.inside[:, 1, 0] == k]
        half = math.sqrt(2.0 - k * k)
        assert np.all(np.abs(sel[:, 0, :]) <= half)
        assert (sel[:, 0, 1] - sel[:, 0, 0]).sum() > 2 * half - 0.2
    assert pv.total_volume == pytest.approx(3 * 4.0)


def test_variable_no_constraint_depends_on_is_not_bisected():
    # z enters no constraint (its derivative is exactly 0): bisecting it could decide
    # nothing, so every box keeps z's whole range, and the paving is still right
    vs = (*_xy(), Variable("z", 0.0, 1.0, 0.01))
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2 + 0.0 * p["z"], hi=1.0)
    pv = pave(Problem(vs, (c,)), nominal=False)
    for arr in (pv.inside, pv.boundary, pv.outside):
        assert np.all(arr[:, 2, 0] == 0.0) and np.all(arr[:, 2, 1] == 1.0)
    assert np.all((_corners(pv.inside[:, :2]) ** 2).sum(-1) <= 1.0)
    _check_cover(pv, lambda q: (q[:, :2] ** 2).sum(1) <= 1.0)
    flat = pave(Problem(_xy(), (Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, hi=1.0),)), nominal=False)
    assert pv.inside_volume == pytest.approx(flat.inside_volume, rel=1e-12)  # the z range is 1


def test_bisection_follows_what_the_constraint_varies_with():
    # g = x + 1e-3 y: y has the finer eps (1000 cells against 100) but g hardly varies
    # with it. Bisecting the widest variable relative to eps would cut y 3 times before
    # x; the smear rule cuts x first, so boxes away from the boundary are decided with
    # y's whole range, and only the boundary boxes are cut in y (down to its eps)
    vs = (Variable("x", 0.0, 1.0, 0.01), Variable("y", 0.0, 1.0, 0.001))
    c = Constraint("g", lambda p: p["x"] + 1e-3 * p["y"], hi=0.5)
    pv = pave(Problem(vs, (c,)), nominal=False, refine_slices=0, min_level=1)
    for arr in (pv.inside, pv.outside):
        full = (arr[:, 1, 0] == 0.0) & (arr[:, 1, 1] == 1.0)
        assert np.sum(arr[full, 0, 1] - arr[full, 0, 0]) > 0.45  # most of the area, uncut in y
    exact = 0.5 - 0.5e-3
    assert pv.inside_volume <= exact <= pv.inside_volume + pv.boundary_volume
    _check_cover(pv, lambda q: q[:, 0] + 1e-3 * q[:, 1] <= 0.5)


@pytest.mark.parametrize("min_level", [1, 64, 4096])
def test_classifying_every_level_or_a_few_gives_the_same_set(min_level):
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, lo=0.25, hi=1.0)
    pv = pave(Problem(_xy(), (c,)), nominal=False, min_level=min_level)
    r2 = lambda q: (q**2).sum(1)  # noqa: E731
    _check_cover(pv, lambda q: (r2(q) >= 0.25) & (r2(q) <= 1.0))
    near = np.clip(0.0, pv.inside[:, :, 0], pv.inside[:, :, 1])
    assert np.all((near**2).sum(1) >= 0.25) and np.all((_corners(pv.inside) ** 2).sum(-1) <= 1.0)
    base = pave(Problem(_xy(), (c,)), nominal=False, min_level=1)
    # the boundary is decided at the same resolution whatever the batching (the boxes
    # differ: without classification in between, no box is decided early)
    assert 0.5 * base.boundary_volume <= pv.boundary_volume <= 2 * base.boundary_volume


def test_final_refinement_thins_the_boundary():
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, hi=1.0)
    coarse = pave(Problem(_xy(), (c,)), nominal=False, refine_slices=0)
    fine = pave(Problem(_xy(), (c,)), nominal=False, refine_slices=8)
    # up to 3 cuts across the boundary per box (fewer where the circle crosses the box
    # at a slant and both halves stay undecided): measured 1.95x thinner here
    assert fine.boundary_volume < coarse.boundary_volume / 1.5
    assert coarse.inside_volume < fine.inside_volume < math.pi < fine.inside_volume + fine.boundary_volume
    assert np.all((_corners(fine.inside) ** 2).sum(-1) <= 1.0)
    _check_cover(fine, lambda q: (q**2).sum(1) <= 1.0)


def test_worker_processes_give_the_same_paving():
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, lo=0.25, hi=1.0)
    one = pave(Problem(_xy(eps=0.02), (c,)), nominal=False, workers=1, parallel_threshold=64)
    two = pave(Problem(_xy(eps=0.02), (c,)), nominal=False, workers=2, parallel_threshold=64)
    assert_same_paving(one, two)


def _disc_in_workers(**kw):
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, hi=1.0)
    return pave(Problem(_xy(eps=0.001), (c,)), nominal=False, workers=2, parallel_threshold=64, **kw)


def _check_partial(pv: Paving, reason: str) -> None:
    """An early-stopped paving: nothing dropped (the boxes tile the 4 x 4 design box),
    the inside boxes really inside the disc, the stop reported."""
    assert not pv.complete and reason in pv.stop_reason
    assert pv.total_volume == pytest.approx(16.0, rel=1e-12)
    assert np.all((_corners(pv.inside) ** 2).sum(-1) <= 1.0)
    _check_cover(pv, lambda q: (q**2).sum(1) <= 1.0)


def test_workers_stop_by_caller_keeps_every_box():
    calls = []

    def stop():
        calls.append(1)
        return len(calls) > 6  # a few levels after the frontier was dealt out

    _check_partial(_disc_in_workers(should_stop=stop), "stopped by caller")


def test_workers_box_limit_keeps_every_box():
    _check_partial(_disc_in_workers(max_boxes=3000), "box limit")


def test_workers_interrupt_reports_their_boxes_as_boundary():
    # Ctrl-C while the workers hold the frontier: they are given up, and the boxes dealt
    # to them are reported as boundary (they cover everything that came out of them)
    calls = []

    def stop():
        calls.append(1)
        if len(calls) > 6:
            raise KeyboardInterrupt
        return False

    pv = _disc_in_workers(should_stop=stop)
    _check_partial(pv, "interrupted")


@pytest.mark.parametrize("chunk", [65536, 64])  # 64: the limit strikes inside a level
def test_workers_time_limit_keeps_every_box(chunk):
    import time as _time

    def slow(p):
        _time.sleep(0.05)
        return p["x"] ** 2 + p["y"] ** 2

    c = Constraint("r2", slow, hi=1.0)
    pv = pave(
        Problem(_xy(eps=0.0005), (c,)), nominal=False, workers=2, parallel_threshold=64, max_seconds=0.4, chunk=chunk
    )
    _check_partial(pv, "time limit")


def test_worker_exception_is_raised_in_the_caller():
    import os

    parent = os.getpid()

    def fails_in_worker(p):
        if os.getpid() != parent:
            raise RuntimeError("model bug in a worker")
        return p["x"] ** 2 + p["y"] ** 2

    c = Constraint("r2", fails_in_worker, hi=1.0)
    with pytest.raises(RuntimeError, match="model bug in a worker") as info:
        pave(Problem(_xy(eps=0.01), (c,)), nominal=False, workers=2, parallel_threshold=64)
    assert any("paving worker" in n for n in getattr(info.value, "__notes__", []))


def test_determinism():
    a = pave(_robust_linear())
    b = pave(_robust_linear())
    for key in ("inside", "boundary", "outside", "nominal_inside"):
        assert np.array_equal(getattr(a, key), getattr(b, key))


def test_early_stop_keeps_unfinished_boxes_as_boundary():
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, hi=1.0)
    _check_partial(pave(Problem(_xy(eps=0.001), (c,)), max_boxes=2000, nominal=False), "box limit")


def test_best_inside_box_has_largest_margin():
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, hi=1.0)
    pv = pave(Problem(_xy(eps=0.1), (c,)), nominal=False)
    best = pv.best_inside_box()
    # the margin 1 - max r^2 is largest for the box nearest the centre
    far = max(max(a**2, b**2) for a, b in best.values())
    rmax = np.max(np.maximum(pv.inside[:, :, 0] ** 2, pv.inside[:, :, 1] ** 2), axis=1)
    assert far <= rmax.min() + 1e-12 or np.isclose(
        sum(max(a**2, b**2) for a, b in best.values()),
        np.sum(np.maximum(pv.inside[:, :, 0] ** 2, pv.inside[:, :, 1] ** 2), axis=1).min(),
    )


def test_exports_and_plot(tmp_path):
    pv = pave(_robust_linear())
    text = pv.to_json(tmp_path / "p.json")
    data = json.loads((tmp_path / "p.json").read_text())
    assert data == json.loads(text)
    assert len(data["inside"]) == len(pv.inside)
    assert data["inside_volume"] == pytest.approx(pv.inside_volume)
    pv.save_npz(tmp_path / "p.npz")
    z = np.load(tmp_path / "p.npz")
    assert np.array_equal(z["boundary"], pv.boundary)
    pv.plot(tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 1000
    assert sorted(f.name for f in tmp_path.iterdir()) == ["p.json", "p.npz", "p.png"]  # no temp files left


@pytest.mark.parametrize(
    ("make", "field"),
    [
        (lambda: Variable("L", 0.03, 0.005, 1e-4, "m"), "L"),
        (lambda: Variable("L", 0.005, 0.005, 1e-4, "m"), "L"),
        (lambda: Variable("L", 0.005, 0.03, 0.0, "m"), "eps"),
        (lambda: Variable("L", 0.005, 0.03, -1.0, "m"), "eps"),
        (lambda: Variable("L", 0.005, 0.03, 1.0, "m"), "eps"),
        (lambda: Variable("L", 0.005, math.inf, 1e-4, "m"), "L"),
        (lambda: Constraint("y", lambda p: p, lo=2.0, hi=1.0), "y"),
        (lambda: Uncertain("d31a", 2.0, 1.0), "d31a"),
        (lambda: pave(_robust_linear(), min_level=0), "min_level"),
        (lambda: pave(_robust_linear(), refine_slices=-1), "refine_slices"),
        (lambda: pave(_robust_linear(), chunk=0), "chunk"),
        (lambda: _robust_linear(param_splits={"q": 2}), "q"),
    ],
)
def test_bad_input_names_the_field(make, field):
    with pytest.raises(ValueError, match=field):
        make()


def test_memory_estimate_refuses_before_work():
    vs = tuple(Variable(n, 0, 1, 1e-6) for n in "abc")
    called = []
    c = Constraint("g", lambda p: called.append(1) or p["a"], hi=0.5)
    assert estimate_boxes(vs) > 1e12
    with pytest.raises(MemoryError, match="eps"):
        pave(Problem(vs, (c,)))
    assert not called


# ------------------------------------------------------- P-pieces reduced per box
def _saturating_problem(lo: float, hi: float) -> Problem:
    """g = x + y p/(1+p), p in [0, 3] in 4 pieces. dg/dp = y/(1+p)^2 has the sign of y,
    but its AD enclosure on the whole [0, 3] contains 0 ((1+p) - p is [-2, 4] there):
    only the pieces prove the sign, the same on all of them, so boxes with a known sign
    of y are classified on the one piece holding the worst corner."""
    c = Constraint("g", lambda p: p["x"] + p["y"] * (p["p"] / (1 + p["p"])), lo=lo, hi=hi)
    return Problem(_xy(eps=0.02), (c,), (Uncertain("p", 0.0, 3.0),), {}, {"p": 4})


@pytest.mark.parametrize("lo", [-math.inf, -1.0])
def test_pieces_reduced_to_the_worst_corner_sound(lo, monkeypatch):
    import robustpiezo.paving.classify as paving_module

    reduced = []
    original = paving_module._corner_pieces

    def spy(*args):
        need = original(*args)
        reduced.append(int((~need).sum()))
        return need

    monkeypatch.setattr(paving_module, "_corner_pieces", spy)
    pv = pave(_saturating_problem(lo, 1.0), nominal=False, workers=1)  # the spy sees this process only
    assert sum(reduced) > 0  # the reduction did happen

    # exact robust set: sup_p g = x + 0.75 max(y, 0), inf_p g = x + 0.75 min(y, 0)
    def worst(b, side):
        x, y = b[:, 0, :], b[:, 1, :]
        if side == "hi":  # max over the box of sup_p g
            return x[:, 1] + 0.75 * np.maximum(y[:, 1], 0)
        return x[:, 0] + 0.75 * np.minimum(y[:, 0], 0)  # min over the box of inf_p g

    assert np.all(worst(pv.inside, "hi") <= 1.0) and np.all(worst(pv.inside, "lo") >= lo)
    # an outside box: every point fails for some p (min over the box of sup_p g > 1, or
    # max over the box of inf_p g < lo)
    x, y = pv.outside[:, 0, :], pv.outside[:, 1, :]
    fails_hi = x[:, 0] + 0.75 * np.maximum(y[:, 0], 0) > 1.0
    fails_lo = x[:, 1] + 0.75 * np.minimum(y[:, 1], 0) < lo
    assert np.all(fails_hi | fails_lo)

    def member(q):
        return (q[:, 0] + 0.75 * np.maximum(q[:, 1], 0) <= 1.0) & (q[:, 0] + 0.75 * np.minimum(q[:, 1], 0) >= lo)

    _check_cover(pv, member)
    # the band that only some p violate is decided, not left at eps
    assert pv.boundary_volume < 0.05 * pv.total_volume


@pytest.mark.parametrize("bad", [0, -2, 1.5, True])
def test_bad_workers_refused(bad):
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, hi=1.0)
    with pytest.raises(ValueError, match="workers"):
        pave(Problem(_xy(eps=0.1), (c,)), workers=bad)


def test_bad_parallel_threshold_refused():
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, hi=1.0)
    with pytest.raises(ValueError, match="parallel_threshold"):
        pave(Problem(_xy(eps=0.1), (c,)), parallel_threshold=0)


def test_interrupt_is_held_back_while_boxes_move():
    import os
    import signal

    from robustpiezo.paving.execution import _deferred_interrupt

    moved = []
    with pytest.raises(KeyboardInterrupt):
        with _deferred_interrupt():
            os.kill(os.getpid(), signal.SIGINT)  # delivered now, raised only after the block
            moved.append("first list")
            moved.append("second list")
    assert moved == ["first list", "second list"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_interrupt_during_final_refinement_keeps_every_box(monkeypatch):
    # Ctrl-C in the middle of the final refinement (serial): the chunks not refined yet
    # are reported as boundary, none is dropped
    import robustpiezo.paving.execution as paving_module

    calls = []
    original = paving_module._refine

    def interrupted(*args):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return original(*args)

    monkeypatch.setattr(paving_module, "_refine", interrupted)
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, hi=1.0)
    pv = pave(Problem(_xy(eps=0.002), (c,)), nominal=False, workers=1, chunk=512)
    assert len(calls) == 2
    _check_partial(pv, "interrupted")


def test_time_limit_in_refinement_of_a_costly_constraint_is_kept(monkeypatch):
    # a constraint that is cheap on the levels but costs 1 ms per row in the final
    # refinement: the refinement chunks are sized to the time limit, so the run stops
    # near the limit (chunks of about 1 s of work) instead of after one chunk of up to
    # 32768 boxes (~9 s here: all of the finals), and every box is kept. The seconds are
    # simulated (tests/guards.FakeClock): the budget holds at any load of the machine.
    import robustpiezo.paving.execution as paving_module

    clock = FakeClock()
    monkeypatch.setattr(paving_module, "time", clock)
    refining = []
    original = paving_module._refine

    def marked(*args):
        refining.append(1)
        return original(*args)

    monkeypatch.setattr(paving_module, "_refine", marked)

    def costly(p):
        if refining:
            x = p["x"]
            clock.advance(1e-3 * getattr(x, "value", x).lo.size)  # AD numbers carry the interval
        return p["x"] ** 2 + p["y"] ** 2

    c = Constraint("r2", costly, hi=1.0)
    t = clock.perf_counter()
    pv = pave(Problem(_xy(eps=0.01), (c,)), nominal=False, workers=1, max_seconds=1.0)
    assert clock.perf_counter() - t < 1.0 + 1.5  # the limit and one chunk of about 1 s (1.39 s here; 6.5 s unsized)
    assert "final refinement cut short" in pv.stop_reason
    assert pv.total_volume == pytest.approx(16.0, rel=1e-12)
    assert np.all((_corners(pv.inside) ** 2).sum(-1) <= 1.0)
    _check_cover(pv, lambda q: (q**2).sum(1) <= 1.0)


def test_nominal_paving_reports_the_callers_time_limit():
    import time as _time

    def slow(p):
        _time.sleep(0.05)
        return p["x"] + p["y"] * p["p"]

    c = Constraint("g", slow, hi=1.0)
    prob = Problem(_xy(eps=0.01), (c,), (Uncertain("p", 0.5, 1.5),))
    pv = pave(prob, workers=1, max_seconds=0.3)
    assert not pv.complete and "time limit 0.3 s" in pv.stop_reason


def test_plot_shows_the_boundary_thresholds_partial_and_projection(tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    vs = (
        Variable("x", -2, 2, 0.05, "m", "um", 1e-6),
        Variable("y", -2, 2, 0.05),
        Variable("z", -2, 2, 0.05),
    )
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2 + p["z"] ** 2, hi=1.0)
    pv = pave(Problem(vs, (c,), name="ball"), max_boxes=3000, workers=1)
    ax = pv.plot(tmp_path / "p.png")
    title = ax.get_title()
    assert "r2 <= 1" in title  # the threshold
    assert "PARTIAL" in title and "box limit 3000" in title
    assert "projection onto (x, y)" in title and "over z" in title
    assert ax.get_xlabel() == "x [µm]"
    # the boundary boxes carry an edge line of their colour (visible below a pixel)
    (bnd,) = [col for col in ax.collections if str(col.get_label()).startswith("boundary")]
    assert bnd.get_linewidths()[0] > 0 and tuple(bnd.get_edgecolors()[0]) == tuple(bnd.get_facecolors()[0])
    # no uncertain parameter: no "nominal parts only" layer
    assert not [col for col in ax.collections if "nominal" in str(col.get_label())]
    full = pave(Problem(vs[:2], (Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, hi=1.0),)), workers=1)
    title2 = full.plot(tmp_path / "q.png").get_title()
    assert "PARTIAL" not in title2 and "projection" not in title2


def _in_task_levels() -> bool:
    """Whether the caller's caller runs inside the level loop of a sub-paving task."""
    import sys

    names = set()
    f = sys._getframe(2)
    while f is not None:
        names.add(f.f_code.co_name)
        f = f.f_back
    return {"_subpave", "_level_loop"} <= names


def test_stop_by_caller_inside_an_in_process_task():
    # in this process the caller's stop is also checked inside the levels of a task
    # (between levels, slices and bisections): a stop that strikes there leaves a
    # partial paving that keeps every box
    c = Constraint("r2", lambda p: p["x"] ** 2 + p["y"] ** 2, hi=1.0)
    prob = Problem(_xy(eps=0.001), (c,))
    split = {"workers": 1, "parallel_threshold": 64, "tasks": 1, "nominal": False}
    calls = []
    pave(prob, should_stop=lambda: calls.append(_in_task_levels()) and False, **split)
    levels = pave(prob, max_boxes=10**9, **split).levels
    assert sum(calls) > 4 and levels > 4
    last = max(i for i, inside in enumerate(calls) if inside) + 1  # the last call in the task's levels
    seen = []
    pv = pave(prob, should_stop=lambda: seen.append(1) is None and len(seen) >= last, **split)
    _check_partial(pv, "stopped by caller")
    assert len(seen) == last  # stopped at that call, inside the task's levels


# ------------------------------------------------ model quantities: checks once per query
_TIED = {"hah": "h", "hal": "h"}
_FIXED = {k: interval(s.nominal) for k, s in PARAMETERS.items() if k not in ("L", "hah", "hal")}


def _library_query() -> Problem:
    """The bench's 2-D plain query with the library model, at a coarse eps: L in [5, 30]
    mm, h = hah = hal in [50, 300] um, y(100 V) >= 100 um, f_r >= 400 Hz."""
    vs = (Variable("L", 5e-3, 30e-3, 1e-3), Variable("h", 50e-6, 300e-6, 10e-6))
    cs = (
        Constraint("y", ModelQuantity("y", sets=_TIED), lo=100e-6),
        Constraint("f_r", ModelQuantity("f_r", sets=_TIED), lo=400.0),
    )
    return Problem(vs, cs, (), _FIXED)


def test_model_quantity_checked_once_per_query_gives_the_same_paving(monkeypatch):
    from robustpiezo.physics import _checks

    calls = []
    original = _checks.check_parameter_values

    def counting(p, names=None):
        calls.append(1)
        return original(p, names)

    monkeypatch.setattr(_checks, "check_parameter_values", counting)
    monkeypatch.setattr("robustpiezo.model.check_parameter_values", counting)
    prob = _library_query()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # depolarisation at the thinnest layers
        once = pave(prob, nominal=False, workers=1)
        checks_once = len(calls)
        monkeypatch.setattr(ModelQuantity, "prechecked", lambda self, hull: None)  # checks on every call
        calls.clear()
        every = pave(prob, nominal=False, workers=1)
    assert len(once.inside) and len(once.outside)  # the query decides boxes of both kinds
    for key in ("inside", "boundary", "outside", "inside_margin"):
        assert np.array_equal(getattr(once, key), getattr(every, key)), key
    assert checks_once == len(prob.constraints)  # once per constraint, on the whole query
    assert len(calls) > 10 * checks_once  # against once per batch and per AD call


def test_query_refused_as_a_whole_keeps_the_checks_per_call():
    # L up to 18 m, beyond the plausible 10 m: the whole query fails the checks, so every
    # batch is checked, and a batch holding a box beyond 10 m is refused (left
    # undecided), never claimed; without the checks y >= 0.1 m holds on every box
    vs = (Variable("L", 2.0, 18.0, 0.5), Variable("h", 50e-6, 300e-6, 10e-6))
    y = ModelQuantity("y", sets=_TIED)
    prob = Problem(vs, (Constraint("y", y, lo=0.1),), (), _FIXED)
    assert y.prechecked({**_FIXED, "L": Interval(2.0, 18.0), "h": Interval(50e-6, 300e-6)}) is None
    assert y.prechecked({**_FIXED, "L": Interval(2.0, 9.0), "h": Interval(50e-6, 300e-6)}) is not None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pv = pave(prob, nominal=False, workers=1)
    assert not len(pv.inside) or pv.inside[:, 0, 1].max() <= 10.0


# ------------------------------------------- faces shared with the parent: not re-evaluated
def _no_known_faces(monkeypatch) -> None:
    from robustpiezo.paving import classify

    original = classify._known_faces

    def nothing_known(pc, rw, sx, known):
        return None, None, original(pc, rw, sx, known)[2]

    monkeypatch.setattr(classify, "_known_faces", nothing_known)


def _disc(p):
    """x^2 + y^2 (a disc for hi, its outside for lo)."""
    return p["x"] ** 2 + p["y"] ** 2


@pytest.mark.parametrize(
    "make",
    [
        _library_query,  # two lower bounds, the library model
        lambda: Problem(xy(eps=0.01), (Constraint("r2", _disc, hi=1.0),)),  # an upper bound
        lambda: Problem(  # a lower bound with an uncertain parameter (one piece)
            xy(eps=0.01), (Constraint("g", lambda p: p["x"] + p["q"] * p["y"], lo=0.3),), (Uncertain("q", 0.5, 1.5),)
        ),
    ],
)
def test_faces_known_from_the_parent_give_the_same_paving_with_fewer_evaluations(monkeypatch, make):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reused = pave(make(), workers=1)
        _no_known_faces(monkeypatch)
        full = pave(make(), workers=1)
    for key in ("inside", "boundary", "outside", "inside_margin", "nominal_inside", "nominal_boundary"):
        a, b = getattr(reused, key), getattr(full, key)
        assert (a is None) == (b is None), key
        if a is not None:
            assert np.array_equal(a, b), key
    assert len(reused.inside) and len(reused.outside)
    assert reused.evaluations < full.evaluations  # and it did skip some
