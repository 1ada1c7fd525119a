"""Time limits and stops that hold with large batches (issue 15, item 2).

A query whose uncertain box is cut into many sub-boxes (``param_splits``) makes every
box of a level cost one row per sub-box: a level of 1024 boxes times 64 pieces is
65536 rows, and with thousands of pieces one batch took many seconds. The engine now
classifies a level (and the final refinement) in slices of bounded work and checks its
stops between two slices, so a stop waits for one slice at most. The seconds here are
simulated (tests/guards.FakeClock): every row the constraint evaluates advances the
clock by a fixed cost, so the bounds below hold at any load of the machine.

Every test checks the guarantee as well: the stopped paving keeps every box (the
parts tile the design box), its inside boxes are inside the true robust set (from the
closed form), and every point of that set lies in inside + boundary.
"""

from __future__ import annotations

import numpy as np
import pytest
from guards import FakeClock
from paving_checks import assert_same_paving, in_boxes, xy

import robustpiezo.paving.bisection as bisection_module
import robustpiezo.paving.execution as execution
from robustpiezo.paving import Constraint, Problem, Uncertain, pave

PIECES = 32  # sub-boxes of the uncertain box: every box of a level is PIECES rows


def _rows(v) -> int:
    """Rows of one evaluation (an AD number carries its interval as ``value``)."""
    return int(np.size(getattr(v, "value", v).lo))


def _problem(clock: FakeClock | None = None, cost: float = 0.0, eps: float = 0.05) -> Problem:
    """x^2 + y^2 + p x <= 1 for every p in [-1/2, 1/2], the p box cut into PIECES; each row
    evaluated advances ``clock`` by ``cost`` simulated seconds."""

    def g(q):
        if clock is not None:
            clock.advance(cost * _rows(q["x"]))
        return q["x"] ** 2 + q["y"] ** 2 + q["p"] * q["x"]

    c = Constraint("g", g, hi=1.0)
    return Problem(xy(eps=eps), (c,), (Uncertain("p", -0.5, 0.5),), param_splits={"p": PIECES})


def _robust(points: np.ndarray) -> np.ndarray:
    """The true robust set: max over p of p x is |x| / 2."""
    x, y = points[..., 0], points[..., 1]
    return x**2 + 0.5 * np.abs(x) + y**2 <= 1.0


def _check_kept(pv, reason: str) -> None:
    """A stopped paving that keeps its guarantee: partial with ``reason``, the boxes tile
    the 4 x 4 design box, every inside box in the robust set (the function is convex in
    (x, y): its maximum over a box is at a corner), the sampled set in inside + boundary."""
    assert not pv.complete and reason in pv.stop_reason, pv.stop_reason
    assert pv.total_volume == pytest.approx(16.0, rel=1e-12)
    b = pv.inside
    corners = np.stack([np.stack([b[:, 0, i], b[:, 1, j]], -1) for i in (0, 1) for j in (0, 1)], 1)
    assert _robust(corners).all()
    rng = np.random.default_rng(3)
    pts = -2 + 4 * rng.random((20000, 2))
    true = _robust(pts)
    assert true.any() and (~true).any()
    assert in_boxes(pts[true], np.concatenate([pv.inside, pv.boundary])).all()


class _Slices:
    """Records the slices (a classification call of a level, a refinement call: the
    simulated time at their start), the boxes and rows (box x P-piece) of every
    classification (a refinement slice makes one per round)."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, clock: FakeClock | None = None) -> None:
        self.boxes: list[int] = []
        self.rows: list[int] = []
        self.starts: list[float] = []

        def now() -> float:
            return clock.perf_counter() if clock is not None else 0.0

        for module in (execution, bisection_module):
            original = module._classify

            def counted(prepared, lo, hi, state, _original=original, _level=module is execution):
                if _level:
                    self.starts.append(now())
                self.boxes.append(lo.shape[0])
                self.rows.append(lo.shape[0] * max(len(pc.pieces) for pc in prepared))
                return _original(prepared, lo, hi, state)

            monkeypatch.setattr(module, "_classify", counted)
        refine = execution._refine

        def refine_slice(*args):
            self.starts.append(now())
            return refine(*args)

        monkeypatch.setattr(execution, "_refine", refine_slice)


def test_slicing_changes_no_box(monkeypatch):
    # the same paving with and without slices (every decision is per box): slices of a
    # few boxes (a time limit never reached, a costly model) and the slices of a caller's
    # stop that never fires give the boxes of the unsliced run
    whole = pave(_problem(), workers=1)
    assert whole.complete
    clock = FakeClock()
    monkeypatch.setattr(execution, "time", clock)
    seen = _Slices(monkeypatch, clock)
    # 2 s a slice at most (the cap) at 1e-3 s a row: about 2000 rows, ~60 boxes of 32 pieces
    sliced = pave(_problem(clock, cost=1e-3), workers=1, max_seconds=1e9)
    assert sliced.complete and sliced.stop_reason == whole.stop_reason
    # many slices, none much longer than the 2 s planned (the first ones far shorter)
    assert len(seen.starts) > 4 * whole.levels and max(np.diff(seen.starts)) <= 2 * 2.0
    assert_same_paving(whole, sliced)  # the same boxes and margins (the refinement's order differs)
    never = pave(_problem(), workers=1, should_stop=lambda: False)
    assert never.complete
    assert_same_paving(whole, never)


@pytest.mark.parametrize("k", [1, 3, 8, 40])
def test_stop_after_the_kth_slice_keeps_every_box_and_does_no_more_work(monkeypatch, k):
    # the caller's stop fires once k classifications have run: no classification after
    # it (the stop is checked before every slice and every bisection), the boxes not
    # decided yet are boundary, nothing is dropped
    # (a model of 1e-3 simulated s a row: the stop's slices of 0.5 s hold ~15 boxes, so
    # the k-th classification is in the levels)
    clock = FakeClock()
    monkeypatch.setattr(execution, "time", clock)
    seen = _Slices(monkeypatch, clock)
    fired: list[int] = []

    def stop() -> bool:
        if len(seen.boxes) >= k and not fired:
            fired.append(len(seen.boxes))
        return bool(fired)

    pv = pave(_problem(clock, cost=1e-3, eps=0.01), workers=1, nominal=False, should_stop=stop)
    _check_kept(pv, "stopped by caller")
    assert fired == [k] and len(seen.boxes) == k  # the work after the stop: none
    # the first slice of a level is bounded in rows (box x piece), not in boxes
    assert seen.rows[0] <= execution.FIRST_SLICE_ROWS


@pytest.mark.parametrize("where", ["driver", "task"])
def test_time_limit_waits_for_one_slice_at_most(monkeypatch, where):
    # a model that costs 1e-4 s a row: a level of 1024 boxes x 32 pieces is 3.3 s of
    # one batch, which overran a 2 s limit by seconds before; now the run ends within one
    # slice (about a twentieth of the limit, at least 0.25 s) of the limit, in the
    # driver's levels and in a sub-paving task's own levels (its deadline: the task runs
    # in this process, like on a worker)
    clock = FakeClock()
    monkeypatch.setattr(execution, "time", clock)
    seen = _Slices(monkeypatch, clock)
    split = {"parallel_threshold": 256, "tasks": 2} if where == "task" else {}
    t0 = clock.perf_counter()
    pv = pave(_problem(clock, cost=1e-4, eps=0.002), workers=1, max_seconds=2.0, **split)
    _check_kept(pv, "time limit 2.0 s")
    deadline = t0 + 2.0
    assert all(t <= deadline for t in seen.starts)  # no slice starts after the limit
    slice_seconds = execution._slice_seconds(2.0, None)
    # the slice that ran over: planned at the measured rate for slice_seconds; a box's
    # rows differ in cost (faces evaluated or not), so allow twice that
    assert clock.perf_counter() - deadline <= 2 * slice_seconds
    if where == "task":
        assert pv.task_times  # the limit struck inside the tasks


def test_time_limit_in_a_grown_frontier(monkeypatch):
    # the bisections that grow a small frontier (no classification in between) check
    # the stops too: a limit that passes during them ends the run at the next one
    clock = FakeClock()
    monkeypatch.setattr(execution, "time", clock)
    grows = []
    original = execution._Part.grow

    def grow(self, *args):
        grows.append(1)
        clock.advance(1.0)  # simulated: each bisection of the frontier costs 1 s
        return original(self, *args)

    monkeypatch.setattr(execution._Part, "grow", grow)
    pv = pave(_problem(), workers=1, max_seconds=2.5, nominal=False)
    _check_kept(pv, "time limit 2.5 s")
    assert len(grows) == 3  # at 0, 1 and 2 s; the check at 3 s stops the run


def test_stop_during_the_final_refinement_keeps_every_box(monkeypatch):
    # the caller's stop is also checked between the slices of the final refinement: the
    # finals not refined yet stay boundary boxes at eps (the levels reached eps, so the
    # paving is complete, with the refinement's cut named)
    refining = []
    original = execution._refine

    def marked(*args):
        refining.append(args[1].shape[0])
        return original(*args)

    monkeypatch.setattr(execution, "_refine", marked)
    pv = pave(_problem(), workers=1, nominal=False, should_stop=lambda: len(refining) >= 1)
    assert len(refining) == 1
    assert pv.complete and "final refinement cut short by a stop: stopped by caller" in pv.stop_reason
    assert pv.total_volume == pytest.approx(16.0, rel=1e-12)
    full = pave(_problem(), workers=1, nominal=False)
    assert pv.boundary_volume > full.boundary_volume  # some finals were not refined
    assert pv.inside_volume <= full.inside_volume


def test_stop_inside_a_sliced_bisection_keeps_every_box(monkeypatch):
    # the bisection that grows a small frontier runs in slices under a stop (planned from
    # its own rate: here 0.05 simulated s a box, so slices of ~10 boxes for the stop's
    # 0.5 s); a stop between two of its slices leaves the frontier as it was, reported
    # as boundary
    import sys

    clock = FakeClock()
    monkeypatch.setattr(execution, "time", clock)
    bisect = execution._bisect

    def costly_bisect(lo, hi, state, j, rows=None):
        clock.advance(0.05 * (lo.shape[0] if rows is None else rows.size))
        return bisect(lo, hi, state, j, rows)

    monkeypatch.setattr(execution, "_bisect", costly_bisect)
    in_grow = []

    def stop() -> bool:
        f = sys._getframe(1)
        while f is not None and f.f_code.co_name != "grow":
            f = f.f_back
        if f is not None:
            in_grow.append(1)
        return len(in_grow) >= 2  # the second check inside a bisection

    pv = pave(_problem(clock, cost=1e-3), workers=1, nominal=False, should_stop=stop)
    assert len(in_grow) == 2
    _check_kept(pv, "stopped by caller")
