"""Execution: the memory check, the level loop over a share of the frontier, the
sub-paving tasks and their driver, early stops and interrupts, and :func:`pave`."""

from __future__ import annotations

import concurrent.futures as cf
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..files import deferred_interrupt as _deferred_interrupt
from ..progress import Progress, levels_left, remaining_bisections
from .bisection import _bisect, _bisection_plan, _initial_boxes, _joined, _refine
from .classify import _classify, _prepare, _Prepared, _State, _take
from .problem import BOUNDARY, INSIDE, OUTSIDE, Problem, Variable
from .result import Paving

__all__ = [
    "SPLIT_BYTES_PER_COLUMN",
    "SubPaving",
    "Task",
    "TaskOptions",
    "available_memory",
    "estimate_boxes",
    "pave",
    "split_memory",
    "subpave",
]


# ---------------------------------------------------------------------- memory checks
def available_memory() -> int:
    """Bytes of memory available to this process (MemAvailable, or a 2 GB guess)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 2 * 1024**3


def estimate_boxes(variables: Sequence[Variable], n_constraints: int = 1) -> float:
    """Estimated number of boundary boxes at resolution ``eps`` (before any work).

    A constraint's boundary is a hypersurface; at the final level it crosses about
    ``sum_i prod_{j != i} n_j`` cells of the ``eps`` grid (``n_j = range_j/eps_j``
    cells per continuous variable), times the number of discrete combinations, times a
    safety factor 4 per constraint (curvature, several crossings).
    """
    cells = [max(1.0, (v.hi - v.lo) / v.eps) for v in variables if not v.discrete]
    combos = math.prod(len(v.choices) for v in variables if v.discrete)
    if not cells:
        return float(combos)
    total = math.prod(cells)
    surface = sum(total / c for c in cells) if len(cells) > 1 else 1.0
    return 4.0 * max(1, n_constraints) * surface * combos


#: Peak bytes per sub-box of the uncertain box (``param_splits``) and per derivative
#: column (the value, each variable, each uncertain parameter or forall input) while a
#: constraint is classified: every box of a batch is evaluated on every sub-box, in
#: interval AD. Measured as peak RSS of one process on the default design spec: 1.5 GB
#: for 4096 sub-boxes x 5 columns, 4.4 GB for 4096 x 14, 5.9 GB for 16384 x 5, i.e.
#: 72-78 KiB; rounded up to 80 KiB.
SPLIT_BYTES_PER_COLUMN = 80 * 1024


def split_memory(n_pieces: int, n_variables: int, n_uncertain: int) -> int:
    """Estimated peak bytes (see :data:`SPLIT_BYTES_PER_COLUMN`) of classifying one constraint
    whose uncertain box (``n_uncertain`` parameters and forall inputs) is cut into
    ``n_pieces`` sub-boxes, with ``n_variables`` design variables."""
    return int(n_pieces) * (1 + int(n_variables) + int(n_uncertain)) * SPLIT_BYTES_PER_COLUMN


def _check_memory(problem: Problem, chunk: int, max_memory: int | None) -> float:
    budget = max_memory if max_memory is not None else available_memory() // 2
    for c in problem.constraints:
        unc = [u.name for u in problem.uncertain] + [u.name for u in c.forall.values()]
        pieces = math.prod(int(problem.param_splits.get(n, 1)) for n in unc)
        need = split_memory(pieces, len(problem.variables), len(unc))
        if need > budget:
            raise MemoryError(
                f"{problem.name}: param_splits = {dict(problem.param_splits)}: {pieces} sub-boxes of the uncertain "
                f"box need ~{need / 2**30:.2f} GB for constraint {c.name}, more than the {budget / 2**30:.2f} GB "
                "allowed; split fewer parameters or into fewer pieces"
            )
    est = estimate_boxes(problem.variables, len(problem.constraints))
    d = len(problem.variables)
    # frontier (lo, hi) + its children + streamed decided boxes: ~ 6 * 16 d bytes per box
    per_box = 6 * 16 * d + 16
    need = est * per_box
    if need > budget:
        worst = max((v for v in problem.variables if not v.discrete), key=lambda v: (v.hi - v.lo) / v.eps)
        raise MemoryError(
            f"{problem.name}: about {est:.3g} boundary boxes at this eps need ~{need / 2**30:.2f} GB, "
            f"more than the {budget / 2**30:.2f} GB allowed; raise eps (finest: variable {worst.name}, "
            f"eps = {worst.eps!r} {worst.unit})"
        )
    return est


def _chunk_size(chunk_seconds: float, per_box: float, least: int, most: int) -> int:
    """Boxes for about ``chunk_seconds`` of work at ``per_box`` seconds each, in [least, most]."""
    return int(min(most, max(least, chunk_seconds / max(per_box, 1e-9))))


#: Rows (box x P-piece) of the first slice of a stoppable run (a time limit or the
#: caller's stop): a few milliseconds of model calls whatever the constraint, before any
#: rate is measured. The slices grow from there towards ``chunk_seconds`` of work
#: (:meth:`_Part._next_slice`).
FIRST_SLICE_ROWS = 4096

#: Most growth of a slice over the one planned before it, unless the measured rate puts
#: it under a fourth of ``chunk_seconds`` (:meth:`_Part._next_slice`): the next slice is
#: planned from the rate measured on the last, which the cheap boxes of one slice can
#: flatter.
SLICE_GROWTH = 4

#: Seconds of work per slice when only the caller's stop (``should_stop``) asks for
#: slicing (no time limit): the stop is checked about this often.
STOP_SLICE_SECONDS = 0.5


def _slice_seconds(max_seconds: float | None, should_stop: Callable[[], bool] | None) -> float | None:
    """Seconds of work per slice between two checks of the stops (None: no slicing).

    A twentieth of the time limit, at least 0.25 s (a slice then holds at least
    :data:`FIRST_SLICE_ROWS` rows of a cheap constraint, so the per-call overhead stays
    small) and at most 2 s (the overshoot of a long run); :data:`STOP_SLICE_SECONDS`
    with ``should_stop`` and no time limit."""
    if max_seconds is not None:
        return min(2.0, max(0.25, max_seconds / 20))
    return STOP_SLICE_SECONDS if should_stop is not None else None


class _Stops:
    """The early stops checked between slices: the ``deadline`` (perf_counter seconds)
    and the caller's ``should_stop``. Calling it gives the reason to stop, or None."""

    def __init__(self, deadline: float | None, should_stop: Callable[[], bool] | None) -> None:
        self.deadline, self.should_stop = deadline, should_stop

    def __call__(self) -> str | None:
        if self.deadline is not None and time.perf_counter() >= self.deadline:  # >=: no time left is none
            return "time limit"
        if self.should_stop is not None and self.should_stop():
            return "stopped by caller"
        return None


class _Part:
    """A share of the frontier and every box that came out of it: the engine's unit of work.

    The driver runs one part for the first levels; each sub-paving task runs one part
    on its share of the frontier (:func:`subpave`). A box and its descendants stay in
    their part, so a level moves no boxes or derivative caches. Every decision is per
    box (the classification of a box does not depend on the batch it is in); the only
    choice that depends on the whole part (bisect again before classifying while it is
    small, :func:`_level_loop`) is taken on the part's own frontier, so a task gives the
    same boxes wherever it runs.
    """

    def __init__(
        self,
        prepared: list[_Prepared],
        eps: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
        state: _State,
        chunk: int,
        refine_slices: int,
    ) -> None:
        self.prepared, self.eps = prepared, eps
        self.lo, self.hi, self.state = lo, hi, state
        self.chunk, self.refine_slices = chunk, refine_slices
        # Derivative enclosures recomputed on the wide faces (an AD call with every
        # partial, the costliest part of a classification) only in the final refinement
        # when there is one: a box the levels leave undecided without them is bisected
        # and decided further down. Measured on the benchmark queries: the same inside
        # and boundary volumes, 7-26 % less time (single runs).
        self.for_levels = prepared if refine_slices <= 1 else [replace(pc, face_grad=False) for pc in prepared]
        self.step: int | None = None  # boxes per slice of a level (planned at the first level)
        self._grow_step: int | None = None  # boxes per slice of a bisection without classification
        self.finals: list[tuple[np.ndarray, np.ndarray, _State]] = []  # at eps, refined last
        self._refined = 0  # boxes of finals[0] already refined (during refine only)
        self.out: dict[str, list[np.ndarray]] = {"inside": [], "boundary": [], "outside": [], "margin": []}
        self.counts = {"inside": 0, "boundary": 0, "outside": 0}
        self.evals = 0
        self._plan: tuple[np.ndarray, np.ndarray] | None = None

    def size(self) -> int:
        return int(self.lo.shape[0])

    def _emit(self, key: str, lo: np.ndarray, hi: np.ndarray, margin: np.ndarray | None = None) -> None:
        self._add(key, np.stack([lo, hi], -1), margin)

    def _add(self, key: str, boxes: np.ndarray, margin: np.ndarray | None = None) -> None:
        """Output ``boxes`` (``(n, d, 2)``) as ``key`` (with their margins when inside)."""
        if boxes.shape[0]:
            self.out[key].append(boxes)
            self.counts[key] += boxes.shape[0]
            if margin is not None:
                self.out["margin"].append(margin)

    def _take(self, idx: np.ndarray) -> None:
        self.lo, self.hi, self.state = self.lo[idx], self.hi[idx], self.state.take(idx)

    def _first_slice(self, per_box: int = 1) -> int:
        """Boxes of the first slice of a stoppable level or refinement: about
        :data:`FIRST_SLICE_ROWS` rows, ``per_box`` classifications of every P-piece a
        box (at least one box, at most ``self.chunk``)."""
        pieces = max((len(pc.pieces) for pc in self.prepared), default=1)
        return max(1, min(self.chunk, FIRST_SLICE_ROWS // (per_box * pieces)))

    @staticmethod
    def _next_slice(chunk_seconds: float, seconds: float, boxes: int, planned: int, most: int) -> int:
        """Boxes of the next slice: about ``chunk_seconds`` of work at the rate just measured
        (``seconds`` for ``boxes``), at least one box, at most ``most``, and at most
        :data:`SLICE_GROWTH` times the slice planned (``planned`` boxes; the last slice of
        a frontier may hold fewer) unless that rate puts it under a
        :data:`SLICE_GROWTH`-th of ``chunk_seconds``: a rate flattered by cheap boxes
        (up to that factor) still keeps the slice within ``chunk_seconds``, and the
        first slices of a cheap query (whose per-call overhead makes its rate
        pessimistic) do not climb by fourfold steps."""
        per_box = seconds / boxes
        quarter = chunk_seconds / (SLICE_GROWTH * max(per_box, 1e-9))
        cap = max(SLICE_GROWTH * max(boxes, planned), quarter)
        return _chunk_size(chunk_seconds, per_box, 1, int(min(most, cap)))

    def level(self, stops: _Stops, chunk_seconds: float | None) -> tuple[str | None, dict[str, int], int]:
        """Classify the frontier, stream out the decided boxes, bisect the others.

        The frontier is classified in slices of at most ``self.step`` boxes, and the
        stops (the deadline, the caller's stop) are checked between two slices and once
        more before the bisection. When one strikes, the level ends there: the decided
        boxes of the classified slices are kept and every other box of the part
        (undecided, not classified yet, finals) becomes boundary.

        Bounded work between two checks: under a stop (``chunk_seconds`` not None) the
        first slice holds about :data:`FIRST_SLICE_ROWS` rows (box x P-piece: a query
        whose uncertain box is cut into thousands of sub-boxes gets a slice of a few
        boxes, not a batch of ``chunk`` boxes times every sub-box), and each next one about
        ``chunk_seconds`` of work at the rate measured on the last, its growth bounded
        (:meth:`_next_slice`): a stop waits for one slice at most.

        Why slicing keeps the guarantee: every decision is per box (a box's status does
        not depend on the other boxes of its batch: :mod:`robustpiezo.paving.classify`),
        so the same boxes come out whatever the slicing, and a run that is not stopped
        gives the same boxes with or without slices. A stop only turns boxes not decided
        yet into boundary boxes, which cover them: nothing is dropped, nothing is decided
        without its proof. (The inside margins, each a proved lower bound, are not
        batch-independent everywhere: the 4-D benchmark query with ``chunk=300`` gives
        the same boxes with other margins, before slicing as now; a run without a stop
        does not slice, so its margins are those of the unsliced engine.)

        The part changes only at the end, with Ctrl-C deferred (:func:`_deferred_interrupt`):
        an interrupt leaves it as it was before the level or as it is after, never with a
        box both output and in the frontier. Returns (the stop's reason or None, counts
        so far, frontier size after the level).
        """
        n = self.size()
        res = []
        i = 0
        cut = None
        why = None
        if self.step is None:
            self.step = self.chunk if chunk_seconds is None else self._first_slice()
        while i < n:
            if i and (why := stops()) is not None:
                cut = i
                break
            e = min(n, i + self.step)
            tc = time.perf_counter()
            st = self.state if (i, e) == (0, n) else self.state.take(np.arange(i, e))
            res.append(_classify(self.for_levels, self.lo[i:e], self.hi[i:e], st))
            if chunk_seconds is not None:
                self.step = self._next_slice(chunk_seconds, time.perf_counter() - tc, e - i, self.step, self.chunk)
            i = e
        if not res:
            return None, dict(self.counts), 0
        if cut is None and (why := stops()) is not None:
            cut = n  # classified, not bisected: the undecided boxes become boundary
        status = np.concatenate([r[0] for r in res])
        margin = np.concatenate([r[1] for r in res])
        m = status.shape[0]
        lo, hi = self.lo[:m], self.hi[:m]
        ins, outs, und = status == INSIDE, status == OUTSIDE, status == BOUNDARY
        if cut is None:
            state = res[0][3] if len(res) == 1 else _State.concat([r[3] for r in res])
            j_all, small = _bisection_plan(self.prepared, lo, hi, state, self.eps)
            fin = np.flatnonzero(und & small)
            split = np.flatnonzero(und & ~small)
            nxt = _bisect(lo, hi, state, j_all[split], split)
        with _deferred_interrupt():
            self.evals += sum(r[2] for r in res)
            self._emit("inside", _take(lo, ins), _take(hi, ins), margin[ins])
            self._emit("outside", _take(lo, outs), _take(hi, outs))
            if cut is not None:
                self._emit("boundary", _take(lo, und), _take(hi, und))
                self._emit("boundary", self.lo[cut:], self.hi[cut:])
                self._take(np.zeros(0, dtype=np.intp))
                self.drop_finals()
                return why, dict(self.counts), 0
            if fin.size:
                if self.refine_slices > 1:
                    self.finals.append((_take(lo, fin), _take(hi, fin), state.take(fin)))
                else:
                    self._emit("boundary", _take(lo, fin), _take(hi, fin))
            self.lo, self.hi, self.state = nxt
        return None, dict(self.counts), self.size()

    def all_final(self) -> bool:
        """Whether no box of the frontier can be bisected (the plan is kept for grow)."""
        self._plan = _bisection_plan(self.prepared, self.lo, self.hi, self.state, self.eps)
        return bool(self._plan[1].all())

    def grow(self, stops: _Stops | None = None, chunk_seconds: float | None = None) -> str | None:
        """Bisect every box that can be, without classifying (after :meth:`all_final`).

        Under a stop (``chunk_seconds`` not None) in slices planned like the levels'
        (:meth:`_next_slice`, from the bisection's own measured rate; first: the levels'
        slice), with ``stops`` checked between two (else in one piece): a bisection
        copies the derivative cache of every box and P-piece, seconds for a frontier of a
        thousand boxes whose uncertain box is cut into thousands of sub-boxes. A stop
        leaves the part as it was (its frontier, not bisected, is then reported as
        boundary) and gives its reason; None when the frontier was bisected. The new
        frontier is the one an unsliced bisection gives, in the same order: the boxes
        kept, then the lower halves, then the upper halves (the states of a slice's
        halves are taken apart, one more copy, in the sliced case only).
        """
        assert self._plan is not None
        j_all, small = self._plan
        self._plan = None
        keep, go = np.flatnonzero(small), np.flatnonzero(~small)
        if stops is None or chunk_seconds is None:
            blo, bhi, bst = _bisect(self.lo, self.hi, self.state, j_all[go], go)
            lo = np.concatenate([self.lo[keep], blo])
            hi = np.concatenate([self.hi[keep], bhi])
            state = _State.concat([self.state.take(keep), bst])
        else:
            if self._grow_step is None:
                self._grow_step = max(1, self.step or 1)
            lows: list[tuple[np.ndarray, np.ndarray, _State]] = []
            ups: list[tuple[np.ndarray, np.ndarray, _State]] = []
            i = 0
            while i < go.size:
                if i and (why := stops()) is not None:
                    return why
                e = min(go.size, i + self._grow_step)
                m = e - i
                tc = time.perf_counter()
                blo, bhi, bst = _bisect(self.lo, self.hi, self.state, j_all[go[i:e]], go[i:e])
                lows.append((blo[:m], bhi[:m], bst.take(np.arange(m))))
                ups.append((blo[m:], bhi[m:], bst.take(np.arange(m, 2 * m))))
                self._grow_step = self._next_slice(
                    chunk_seconds, time.perf_counter() - tc, m, self._grow_step, max(1, self.chunk)
                )
                i = e
            parts = [(self.lo[keep], self.hi[keep], self.state.take(keep)), *lows, *ups]
            lo = np.concatenate([p[0] for p in parts])
            hi = np.concatenate([p[1] for p in parts])
            state = _State.concat([p[2] for p in parts])
        with _deferred_interrupt():
            self.lo, self.hi, self.state = lo, hi, state
        return None

    def stop(self) -> None:
        """Early stop: the frontier and the finals become boundary boxes."""
        self._emit("boundary", self.lo, self.hi)
        self._take(np.zeros(0, dtype=np.intp))
        self.drop_finals()

    def drop_finals(self) -> None:
        """The finals (the part of them not refined yet) become boundary boxes."""
        for flo, fhi, _st in self.finals:
            self._emit("boundary", flo[self._refined :], fhi[self._refined :])
            self._refined = 0
        self.finals.clear()

    def refine(
        self,
        stops: _Stops,
        chunk_seconds: float | None,
        report: Callable[[int, int], None] | None = None,
    ) -> str | None:
        """The final refinement of the finals (:func:`_refine`), in slices; when a stop
        strikes (checked between slices) the rest stay boundary boxes at eps. Returns the
        stop's reason, or None when it refined every final box.

        Under a stop (``chunk_seconds`` not None) the slices are bounded as in
        :meth:`level`: the first holds about :data:`FIRST_SLICE_ROWS` rows (a slice's
        rounds classify both halves of each box: 2 rows per box and P-piece; at most 64
        boxes), the next ones about ``chunk_seconds`` of work at the rate measured on the
        last, its growth bounded (:meth:`_next_slice`; a refinement slice of a costly
        constraint could otherwise overrun the limit by minutes). The refinement of a box
        does not depend on the others of its slice, so the slicing changes no box. A slice
        leaves the finals only when its pieces are output (Ctrl-C deferred), so an
        interrupt (:meth:`stop`) reports every box not refined yet as boundary.
        ``report(done, total)``: after each slice.
        """
        if not self.finals:
            return None
        flo = np.concatenate([f[0] for f in self.finals])
        fhi = np.concatenate([f[1] for f in self.finals])
        fst = self.finals[0][2] if len(self.finals) == 1 else _State.concat([f[2] for f in self.finals])
        self.finals, self._refined = [(flo, fhi, fst)], 0
        most = max(1, self.chunk // 2)  # a round classifies both halves: 2 * most boxes
        step = most if chunk_seconds is None else min(most, 64, self._first_slice(2))
        n = flo.shape[0]
        while self._refined < n:
            i = self._refined
            if i and (why := stops()) is not None:
                self.drop_finals()
                return why
            e = min(n, i + step)
            tc = time.perf_counter()
            ev, parts = _refine(
                self.prepared, flo[i:e], fhi[i:e], fst.take(np.arange(i, e)), self.eps, self.refine_slices
            )
            if chunk_seconds is not None:
                step = self._next_slice(chunk_seconds, time.perf_counter() - tc, e - i, step, most)
            with _deferred_interrupt():
                self.evals += ev
                self._add("inside", parts["inside"], parts["margin"])
                self._add("boundary", parts["boundary"])
                self._add("outside", parts["outside"])
                self._refined = e
            if report is not None:
                report(e, n)
        self.finals, self._refined = [], 0
        return None

    def collect(self) -> tuple[dict[str, np.ndarray], int]:
        """The output boxes (concatenated) and the evaluation count."""
        return _joined(self.out, self.lo.shape[1]), self.evals


# ------------------------------------------------------------------- sub-paving tasks
@dataclass(frozen=True)
class TaskOptions:
    """What a sub-paving needs besides its problem and boxes (plain data, picklable).

    ``deadline``: wall-clock time (``time.time()`` seconds) past which the task stops and
    reports its unfinished boxes as boundary (a wall clock, so that it means the same on
    another machine); ``max_boxes``: its share of the box limit.
    """

    use_gradient: bool
    chunk: int
    refine_slices: int
    min_level: int
    deadline: float | None = None
    chunk_seconds: float | None = None
    max_boxes: int | None = None
    warning_filters: tuple[Any, ...] = ()  # the driver's, applied in the task


@dataclass
class Task:
    """A sub-paving to run: frontier boxes ``lo, hi`` (``(n, d)``, SI) and their state."""

    index: int
    lo: np.ndarray
    hi: np.ndarray
    state: _State
    options: TaskOptions


@dataclass
class SubPaving:
    """The compact result of a task: boxes by status (``(n, d, 2)``), the inside margins,
    counts, and whether it ran to the end (else ``reason`` says why not); ``seconds`` and
    ``cpu_seconds``: the task's wall and CPU time (s) where it ran (its thread's CPU)."""

    inside: np.ndarray
    boundary: np.ndarray
    outside: np.ndarray
    margin: np.ndarray
    evals: int
    processed: int
    levels: int
    complete: bool
    reason: str
    seconds: float = 0.0
    cpu_seconds: float = 0.0


def _level_loop(
    part: _Part,
    *,
    deadline: float | None,
    chunk_seconds: float | None,
    max_boxes: int | None,
    should_stop: Callable[[], bool] | None,
    min_level: int,
    split_at: int | None = None,
    report: Callable[[int, dict[str, int], int], None] | None = None,
) -> tuple[bool, str, int, int]:
    """Levels on ``part`` until its frontier is empty, a stop strikes (the frontier and the
    finals become boundary) or the frontier holds ``split_at`` boxes (left as it is).

    The stops are checked before each level, between the slices of a level
    (:meth:`_Part.level`) and between the bisections that grow a small frontier, so the
    work between two checks is one slice or one bisection of the frontier.
    Returns (complete, reason, levels, boxes processed)."""
    level = processed = 0
    total = part.size()
    stops = _Stops(deadline, should_stop)
    while total:
        stop = None
        if deadline is not None and time.perf_counter() >= deadline:
            stop = "time limit"
        elif max_boxes is not None and processed + total > max_boxes:
            stop = f"box limit {max_boxes}"
        elif should_stop is not None and should_stop():
            stop = "stopped by caller"
        if stop:
            part.stop()
            return False, stop, level, processed
        if split_at is not None and total >= split_at:
            break
        cut, counts, total_next = part.level(stops, chunk_seconds)
        processed += total
        if cut is not None:
            return False, cut, level, processed
        total = total_next
        # a small frontier costs a level about as much as a large one (per-call overhead
        # of the kernel): bisect it again, without classifying in between, until it has
        # min_level boxes (final boxes stay as they are). A bisection of a frontier whose
        # uncertain box is cut into thousands of sub-boxes costs as much as a slice (the
        # derivative cache of every box and sub-box is copied): the stops are checked
        # between two.
        why = None
        while 0 < total < min_level:
            if (why := stops()) is not None or part.all_final() or (why := stops()) is not None:
                break
            if (why := part.grow(stops, chunk_seconds)) is not None:
                break
            total = part.size()
        level += 1
        if report is not None:
            report(level, counts, total)
        if why is not None:
            part.stop()
            return False, why, level, processed
    return True, "resolution eps reached", level, processed


def _refined_reason(reason: str, why: str | None) -> str:
    """The reason of a paving whose levels ran to the end, after its final refinement
    (``why``: the stop that cut the refinement short, or None)."""
    if why is None:
        return reason
    cut = "at the time limit" if why == "time limit" else f"by a stop: {why}"
    return f"resolution eps reached (final refinement cut short {cut})"


def subpave(problem: Problem, task: Task, should_stop: Callable[[], bool] | None = None) -> SubPaving:
    """Pave the boxes of ``task`` to the end: a pure function of (problem, boxes, options).

    The levels, then the final refinement, exactly as one process paves any share of the
    frontier; past the deadline or the box budget the unfinished boxes are boundary.
    ``should_stop``: the caller's stop, checked between levels (in this process only).
    """
    o = task.options
    with warnings.catch_warnings():
        # the driver's warning filters (e.g. design.solve ignores the depolarisation
        # warning of every batch); a worker process has its own otherwise
        warnings.filters[:] = list(o.warning_filters)
        return _subpave(problem, task, should_stop)


def _subpave(problem: Problem, task: Task, should_stop: Callable[[], bool] | None) -> SubPaving:
    t0, cpu0 = time.perf_counter(), time.thread_time()
    o = task.options
    prepared = _prepare(problem, o.use_gradient)
    eps = np.array([v.eps for v in problem.variables])
    part = _Part(prepared, eps, task.lo, task.hi, task.state, o.chunk, o.refine_slices)
    deadline = None if o.deadline is None else time.perf_counter() + (o.deadline - time.time())
    # the driver's slices under its time limit; this process's own stop slices too
    chunk_seconds = o.chunk_seconds if o.chunk_seconds is not None else _slice_seconds(None, should_stop)
    complete, reason, levels, processed = _level_loop(
        part,
        deadline=deadline,
        chunk_seconds=chunk_seconds,
        max_boxes=o.max_boxes,
        should_stop=should_stop,
        min_level=o.min_level,
    )
    if complete:
        reason = _refined_reason(reason, part.refine(_Stops(deadline, should_stop), chunk_seconds))
    out, evals = part.collect()
    return SubPaving(
        out["inside"],
        out["boundary"],
        out["outside"],
        out["margin"],
        evals,
        processed,
        levels,
        complete,
        reason,
        time.perf_counter() - t0,
        time.thread_time() - cpu0,
    )


def _portable_filters() -> tuple[Any, ...]:
    """The driver's warning filters on Python's and robustpiezo's own categories (a
    category from elsewhere might not import on a remote worker)."""
    return tuple(f for f in warnings.filters if f[2].__module__.split(".")[0] in ("builtins", "robustpiezo"))


def _split(part: _Part, tasks: int, options: TaskOptions) -> list[Task]:
    """The frontier of ``part`` dealt out to ``tasks`` tasks (interleaved, so that each
    gets a share of every region); the part keeps no frontier. A function of the frontier
    and ``tasks`` only, never of what will run the tasks."""
    n = part.size()
    out = []
    for t in range(tasks):
        idx = np.arange(t, n, tasks)
        out.append(Task(t, part.lo[idx], part.hi[idx], part.state.take(idx), options))
    part._take(np.zeros(0, dtype=np.intp))
    return out


def _run_tasks(
    runner: Any,
    which: int,
    tasks: list[Task],
    *,
    should_stop: Callable[[], bool] | None,
    give_up_at: float | None,
    report: Callable[[int, int, dict[str, int]], None] | None,
) -> tuple[list[SubPaving | None], str | None]:
    """Run ``tasks`` on ``runner``; the results by task index (None: not finished).

    At most ``runner.slots`` tasks are in flight, so that the stops are checked between
    tasks: ``should_stop``, the time ``give_up_at`` (perf_counter; the tasks stop at the
    deadline themselves, this is for a task that does not come back), Ctrl-C. A task of a
    lost worker is run again when the runner can restart, else left unfinished. A task
    that raised re-raises here. Returns (results, stop reason or None).
    """
    results: list[SubPaving | None] = [None] * len(tasks)
    waiting = list(range(len(tasks)))
    running: dict[cf.Future, int] = {}
    reason = None
    counts = {"inside": 0, "boundary": 0, "outside": 0}
    finished = 0
    abandon = False
    try:
        while waiting or running:
            if should_stop is not None and should_stop():
                reason = "stopped by caller"
            elif give_up_at is not None and time.perf_counter() > give_up_at:
                reason = "time limit (tasks in flight given up)"
            if reason:
                abandon = True
                break
            while waiting and len(running) < runner.slots:
                i = waiting.pop(0)
                running[runner.submit(which, tasks[i])] = i
            done, _ = cf.wait(list(running), timeout=0.25, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                if fut not in running:  # given up by a restart below: it runs again
                    continue
                i = running.pop(fut)
                try:
                    results[i] = fut.result()
                except Exception as exc:
                    if not runner.lost(exc):
                        exc.add_note(f"in a paving worker (task {i} of {len(tasks)})")
                        cause = exc.__cause__
                        if cause is not None and str(cause).strip():
                            exc.add_note(str(cause))
                        abandon = True
                        raise
                    if runner.restart():  # a new pool: every task in flight goes again
                        waiting = sorted(set(waiting) | {i} | set(running.values()))
                        running.clear()
                    # else: left unfinished (its boxes become boundary)
                    continue
                finished += 1
                r = results[i]
                assert r is not None
                for key in counts:
                    counts[key] += len(getattr(r, key))
                if report is not None:
                    report(finished, len(tasks), counts)
    except KeyboardInterrupt:
        reason, abandon = "interrupted (Ctrl-C)", True
    finally:
        if abandon:  # given up: cancel what has not started, end what has
            for fut in running:
                fut.cancel()
            runner.abandon()
    return results, reason


def _run(
    problem: Problem,
    which: int,
    runner: Callable[[], Any],
    *,
    use_gradient: bool,
    chunk: int,
    parallel_threshold: int,
    tasks: int,
    max_seconds: float | None,
    max_boxes: int | None,
    progress: bool | Callable[[str], Progress],
    should_stop: Callable[[], bool] | None,
    label: str,
    refine_slices: int,
    min_level: int,
) -> dict[str, Any]:
    """One paving: levels in this process until the frontier holds ``parallel_threshold``
    boxes, then ``tasks`` sub-pavings of it (:func:`subpave`) on the runner that
    ``runner()`` gives, then the final refinement of the finals left by the first levels.

    Every box is in the output exactly once: the boxes of a task not finished (stopped,
    interrupted, its worker lost) are reported as boundary (they cover all that came out
    of it)."""
    t0 = time.perf_counter()
    wall0 = time.time()
    prepared = _prepare(problem, use_gradient)
    eps = np.array([v.eps for v in problem.variables])
    d = len(problem.variables)
    lo, hi = _initial_boxes(problem.variables)
    part = _Part(prepared, eps, lo, hi, _State.fresh(prepared, lo.shape[0], d), chunk, refine_slices)
    deadline = None if max_seconds is None else t0 + max_seconds
    chunk_seconds = _slice_seconds(max_seconds, should_stop)

    # progress (robustpiezo.progress): one line per stage, each with its fraction and time left
    make = progress if callable(progress) else (Progress if progress else None)
    lines: list[Progress] = []

    def stage(name: str | None) -> Progress | None:
        """Close the open line; start the line of stage ``name`` (None: none)."""
        for line in lines:
            line.close()
        lines.clear()
        if make is not None and name is not None:
            lines.append(make(f"{label} {name}"))
        return lines[0] if lines else None

    levels_line = stage("paving")
    cut_dims = max(1, int(np.sum(np.isfinite(eps) & (eps > 0))))
    seen = {"t": levels_line.clock() if levels_line else 0.0, "front": part.size(), "done": 0}

    def report_level(level: int, c: dict[str, int], total: int) -> None:
        assert levels_line is not None
        now = levels_line.clock()
        boxes = max(1, seen["front"])
        seen["done"] += boxes
        # the levels to come, from the frontier's growth and the bisections it still needs
        left_boxes, left_s = levels_left(
            total, boxes, (now - seen["t"]) / boxes, remaining_bisections(part.lo, part.hi, eps), cut_dims
        )
        seen["t"], seen["front"] = now, total
        early = level < 3  # the first levels grow the frontier without classifying: no rate yet
        levels_line.update(
            0.0 if early else seen["done"] / (seen["done"] + left_boxes),
            f"level {level:3d}  frontier {total:8d}  inside {c['inside']:8d}  boundary {c['boundary']:8d}  "
            f"outside {c['outside']:8d}",
            left=None if early else left_s,
        )

    def report_task(done: int, total: int, c: dict[str, int]) -> None:
        if lines:
            lines[0].count(
                done,
                total,
                "tasks",
                f"inside {c['inside']:8d}  boundary {c['boundary']:8d}  outside {c['outside']:8d}",
                force=done == total,
            )

    def report_refined(done: int, total: int) -> None:
        if lines:
            lines[0].count(done, total, "boxes", force=done == total)

    results: list[SubPaving | None] = []
    shares: list[Task] = []
    levels = 0
    try:
        try:
            complete, reason, levels, processed = _level_loop(
                part,
                deadline=deadline,
                chunk_seconds=chunk_seconds,
                max_boxes=max_boxes,
                should_stop=should_stop,
                min_level=min_level,
                split_at=parallel_threshold,
                report=report_level if progress else None,
            )
            if part.size():  # large enough to split
                n_tasks = tasks  # a function of the options only, never of the workers
                options = TaskOptions(
                    use_gradient,
                    chunk,
                    refine_slices,
                    max(1, min_level // n_tasks),
                    None if max_seconds is None else wall0 + max_seconds,
                    _slice_seconds(max_seconds, None),  # a task slices for its own stop (subpave)
                    None if max_boxes is None else max(0, max_boxes - processed) // n_tasks,
                    _portable_filters(),
                )
                shares = _split(part, n_tasks, options)
                stage(f"paving, {n_tasks} sub-pavings")
                results, stop = _run_tasks(
                    runner(),
                    which,
                    shares,
                    should_stop=should_stop,
                    give_up_at=None if deadline is None else deadline + max(5.0, 0.1 * max_seconds),
                    report=report_task if progress else None,
                )
                finished = [r for r in results if r is not None]
                levels += max((r.levels for r in finished), default=0)
                if stop is not None:
                    complete, reason = False, stop
                elif len(finished) < len(results):
                    complete, reason = False, "worker lost (its boxes reported as boundary)"
                else:
                    first = next((r for r in finished if not r.complete or "cut short" in r.reason), None)
                    if first is not None:
                        complete, reason = first.complete, first.reason
                        if reason.startswith("box limit"):  # a task's share: name the caller's limit
                            reason = f"box limit {max_boxes}"
                finished = first = None  # _merge releases each result once copied: no other reference
            if complete:
                if part.finals:
                    stage("final refinement")
                why = part.refine(_Stops(deadline, should_stop), chunk_seconds, report=report_refined if make else None)
                reason = _refined_reason(reason, why)
            else:
                part.stop()
        except KeyboardInterrupt:
            complete, reason = False, "interrupted (Ctrl-C)"
            part.stop()
    finally:
        stage(None)
    if reason.startswith("time limit"):
        reason = reason.replace("time limit", f"time limit {max_seconds} s", 1)
    reason = reason.replace("at the time limit", f"at {max_seconds} s")
    out, evals = part.collect()
    results = results or [None] * len(shares)
    times = tuple((r.seconds, r.cpu_seconds) for r in results if r is not None)
    evals += sum(r.evals for r in results if r is not None)
    return {
        **_merge(out, shares, results),
        "complete": complete,
        "reason": reason,
        "levels": levels,
        "evals": evals,
        "task_times": times,
    }


def _merge(first: dict[str, np.ndarray], shares: list[Task], results: list[SubPaving | None]) -> dict[str, np.ndarray]:
    """The boxes of the driver's own part (``first``) and then of each task, in task order,
    as one array per status; a task not finished (None) gives its boxes as boundary (they
    cover all that came out of it).

    Each task's arrays are copied into the final ones and released at once (``results`` is
    emptied), and the memory they held handed back to the system (:func:`_trim_heap`):
    the paving is held once plus one task's share, not twice as a concatenation of the
    held results was (the parent's peak RSS of the 5-D benchmark query was at this
    merge). The final arrays are allocated untouched, so their pages count only as they
    are filled.
    """
    keys = ("inside", "boundary", "outside", "margin")

    def size(i: int, key: str) -> int:
        r = results[i]
        if r is None:
            return len(shares[i].lo) if key == "boundary" else 0
        return len(getattr(r, key))

    merged = {
        key: np.empty(
            (len(first[key]) + sum(size(i, key) for i in range(len(shares))), *first[key].shape[1:]),
            dtype=np.float64,
        )
        for key in keys
    }
    at = dict.fromkeys(keys, 0)

    def put(key: str, piece: np.ndarray) -> None:
        merged[key][at[key] : at[key] + len(piece)] = piece
        at[key] += len(piece)

    for key in keys:
        put(key, first.pop(key))
    for i, task in enumerate(shares):
        r, results[i] = results[i], None
        if r is None:
            put("boundary", np.stack([task.lo, task.hi], -1))
            continue
        for key in keys:
            put(key, getattr(r, key))
        del r  # the last reference: its arrays are freed here
        _trim_heap()
    return merged


_MALLOC_TRIM: list[Any] = []  # glibc's malloc_trim, once looked up ([None] where there is none)


def _trim_heap() -> None:
    """Hand the free pages of the C heap back to the system (glibc's ``malloc_trim(0)``;
    nothing elsewhere). Arrays below glibc's mmap threshold (up to 32 MB once it has
    adapted) live in the heap, whose freed pages stay resident otherwise: measured on the
    5-D query at eps 6 (2 local processes, 148 MB of task results), the merge raised the
    parent's RSS by 108 MB without the trims."""
    if not _MALLOC_TRIM:
        import ctypes

        try:
            trim = ctypes.CDLL(None).malloc_trim
            trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
        except (OSError, AttributeError):
            trim = None
        _MALLOC_TRIM.append(trim)
    if _MALLOC_TRIM[0] is not None:
        _MALLOC_TRIM[0](0)


def _make_runner(
    problems: Sequence[Problem],
    workers: int,
    executor: Any,
    scheduler: str | None,
    should_stop: Callable[[], bool] | None = None,
) -> tuple[Callable[[], Any], Callable[[], None]]:
    """A factory of the runner (started at its first use) and the function that closes it."""
    from . import executors

    made: list[Any] = []
    if scheduler is not None or executor is not None:
        # connect before any work: a scheduler that does not answer is an error now
        client = executors.connect(scheduler) if scheduler is not None else executor
        made.append(executors.Cluster(problems, client, own=scheduler is not None))
    elif workers == 1:
        made.append(executors.InProcess(problems, should_stop))

    def get() -> Any:
        if not made:
            made.append(executors.LocalProcesses(problems, workers))
        return made[0]

    def close() -> None:
        for r in made:
            r.close()

    return get, close


def pave(
    problem: Problem,
    *,
    nominal: bool = True,
    use_gradient: bool = True,
    chunk: int = 65536,
    workers: int | None = None,
    executor: Any = None,
    scheduler: str | None = None,
    parallel_threshold: int = 32768,
    tasks: int = 16,
    max_seconds: float | None = None,
    max_boxes: int | None = None,
    progress: bool | Callable[[str], Progress] = False,
    should_stop: Callable[[], bool] | None = None,
    max_memory: int | None = None,
    refine_slices: int = 8,
    min_level: int = 1024,
) -> Paving:
    """Pave the robust feasible set of ``problem`` (see the package docstring).

    ``nominal``: also pave with the uncertain parameters at their nominal values (not after
    a Ctrl-C of the robust paving).
    ``use_gradient``: derivative enclosures for monotonicity (faces and worst corners).
    ``chunk``: boxes per kernel call (bounds the transient memory).

    Where it runs: the first levels run in this process; once the frontier holds
    ``parallel_threshold`` boxes it is dealt out to ``tasks`` independent sub-pavings
    (a task's levels cost about as much for 100 boxes as for 1000: keep
    ``parallel_threshold / tasks`` near 2000; measured on the 4-D benchmark query in one
    process, CPU time: 7.5 s unsplit, 7.0 s at 32768/16, 8.0 s at 16384/16), which run on local
    worker processes (``workers``: ``None`` = every core this process may use, capped at
    that number; 1 = this process only), or on a dask cluster (``executor``: a
    ``distributed.Client``; ``scheduler``: its address, e.g. ``"tcp://host:8786"``). A
    query that never reaches ``parallel_threshold`` boxes starts no process. The tasks
    are a function of the query and these options only, so the paving holds the same
    boxes whatever runs it (in the same order).

    ``max_seconds``/``max_boxes``/``should_stop``: early stop (shared by both pavings;
    unfinished boxes become boundary, never dropped; a task's share of ``max_boxes`` is
    the rest of the budget over the tasks). Under a time limit or ``should_stop`` the
    levels and the final refinement run in slices of bounded work, and the stops are
    checked between them (:meth:`_Part.level`): a stop waits for one slice (about a
    twentieth of ``max_seconds``, 0.25-2 s; ``should_stop`` alone: about
    :data:`STOP_SLICE_SECONDS`), and the slicing changes no box. ``max_memory`` (bytes): refuse, before any
    work, a query whose estimated box count (:func:`estimate_boxes`) would not fit
    (default: half the available memory). ``refine_slices``: slabs per final boundary
    box, cut by bisection across the boundary (0 or 1: no final refinement).
    ``min_level``: while the frontier holds fewer boxes, it is bisected again before
    being classified (1: classify after every bisection; a task uses its share).
    ``progress``: True for one line per stage on stderr (levels, sub-pavings, final
    refinement: the fraction done and the time left, :mod:`robustpiezo.progress`), or a
    function ``label -> Progress`` making the lines (e.g. with another stream or clock).
    """
    from .executors import available_cores

    if min_level < 1:
        raise ValueError(f"min_level = {min_level!r} must be >= 1")
    if refine_slices < 0:
        raise ValueError(f"refine_slices = {refine_slices!r} must be >= 0")
    if chunk < 1:
        raise ValueError(f"chunk = {chunk!r} must be >= 1")
    cores = available_cores()
    if workers is None:
        workers = cores
    elif isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"workers = {workers!r} must be an integer >= 1 (None: every core)")
    workers = min(int(workers), cores)  # more processes than cores only compete for them
    if parallel_threshold < 1:
        raise ValueError(f"parallel_threshold = {parallel_threshold!r} boxes must be >= 1")
    if isinstance(tasks, bool) or int(tasks) != tasks or tasks < 1:
        raise ValueError(f"tasks = {tasks!r} must be an integer >= 1")
    if executor is not None and scheduler is not None:
        raise ValueError("pave: give executor (a dask Client) or scheduler (its address), not both")
    if executor is not None and not all(hasattr(executor, a) for a in ("submit", "scatter", "gather", "loop")):
        raise TypeError(f"executor = {executor!r} must be a distributed.Client (local processes: workers=N)")
    _check_memory(problem, chunk, max_memory)
    nominal_problem = problem.nominal() if nominal and problem.uncertain else None
    problems = [problem] + ([nominal_problem] if nominal_problem is not None else [])
    get_runner, close_runner = _make_runner(problems, workers, executor, scheduler, should_stop)
    t0 = time.perf_counter()
    kw = dict(
        use_gradient=use_gradient,
        chunk=chunk,
        parallel_threshold=parallel_threshold,
        tasks=int(tasks),
        max_boxes=max_boxes,
        progress=progress,
        should_stop=should_stop,
        refine_slices=int(refine_slices),
        min_level=int(min_level),
    )
    try:
        r = _run(problem, 0, get_runner, max_seconds=max_seconds, label="robust", **kw)
        nom = None
        if r["reason"].startswith("interrupted"):
            pass  # Ctrl-C stops the whole run: no nominal paving after it
        elif nominal_problem is not None:
            left = None if max_seconds is None else max(0.0, max_seconds - (time.perf_counter() - t0))
            nom = _run(nominal_problem, 1, get_runner, max_seconds=left, label="nominal", **kw)
        elif nominal:
            nom = r
    finally:
        close_runner()
    complete = r["complete"] and (nom is None or nom["complete"])
    reason = r["reason"] if not r["complete"] else (nom["reason"] if nom is not None else r["reason"])
    if r["complete"] and nom is not None and not nom["complete"] and nom["reason"].startswith("time limit"):
        # the nominal paving ran on what the robust one left of the budget
        reason = f"time limit {max_seconds} s (reached in the nominal paving)"
    return Paving(
        variables=problem.variables,
        constraints=tuple(c.text for c in problem.constraints),
        inside=r["inside"],
        boundary=r["boundary"],
        outside=r["outside"],
        inside_margin=r["margin"],
        nominal_inside=None if nom is None else nom["inside"],
        nominal_boundary=None if nom is None else nom["boundary"],
        complete=complete,
        stop_reason=reason,
        levels=r["levels"],
        evaluations=r["evals"] + (0 if nom is None or nom is r else nom["evals"]),
        elapsed=time.perf_counter() - t0,
        uncertain=tuple(u.name for u in problem.uncertain),
        name=problem.name,
        task_times=r["task_times"] + (() if nom is None or nom is r else nom["task_times"]),
    )
