"""Guaranteed, tight enclosures of a model quantity over a box of parameters.

``bound(f, box)`` returns an :class:`Enclosure`: an *outer* interval that provably
contains ``f(p)`` for every ``p`` of the box, an *inner* interval of values that ``f``
provably attains in the box, their width ratio (how close the guarantee is to the
truth) and the parameters that drive the width. ``f`` is any function of one parameter
mapping written with the math layer (e.g. ``model.QUANTITIES["y"].func``); it is
evaluated on three kinds: interval duals (:mod:`robustpiezo.autodiff`, value and
gradient enclosures), intervals, and floats (sampling, local search).

Method (each step is a sound refinement of the natural interval evaluation):

(a) *Monotonicity.* If the gradient enclosure of ``f`` over a box has
    ``df/dx_j >= 0`` everywhere, the minimum over the box is attained on the face
    ``x_j = lo_j`` and the maximum on ``x_j = hi_j`` (for fixed other coordinates
    ``f`` is non-decreasing in ``x_j`` along the segment, which stays in the box). So
    the box of the minimum problem collapses to that face without losing its minimum;
    likewise for ``<= 0``. Applied to the whole box first, then to every sub-box.
(b) *Mean-value (centred) form.* For ``c`` in a box ``X`` and ``G`` the gradient
    enclosure over ``X`` (convex), ``f(x) = f(c) + grad f(xi).(x - c)`` with ``xi``
    on the segment ``[c, x]`` inside ``X``, so ``f(X) subset f(c) + sum_j G_j (X_j - c_j)``
    (``f(c)`` evaluated in interval arithmetic). The lower bound of a box is the max of
    this form's and the natural evaluation's lower bounds (both are valid, hence so is
    their max). The centre is Baumann's optimal one for the lower bound
    (``c_j = (G_hi lo - G_lo hi)/(G_hi - G_lo)``), computed from the parent's
    gradient; any point of the box is a valid centre, so using an older gradient only
    affects tightness.
(c) *Branch and bound.* Sub-boxes of the min (and, on ``-f``, of the max) problem are
    kept with their lower bounds; the ones with the lowest bounds are bisected along the
    dimension of largest ``mag(G_j) wid(X_j)`` (the width it contributes, "smear"),
    a whole batch of sub-boxes in one vectorised call of ``f``. A sub-box whose lower
    bound exceeds a value of ``f`` attained at some point (upper bound of its interval
    point evaluation) cannot hold the minimum and is dropped. The minimum over the box
    lies in some kept sub-box, so the least kept lower bound is <= the true minimum:
    the outer bound stays guaranteed at every iteration, whenever the loop stops.

:func:`bound_many` is these steps as a pipeline of named functions (``_problems``,
``_monotone_start``, ``_inner_estimate``, ``_branch_and_bound`` with ``_bisect``,
``_enclosures``); the steps (a) and (b) themselves, :func:`monotone_faces`,
:func:`centred_form_centres` and :func:`centred_lower`, are public so that other
engines apply the same rules (:mod:`robustpiezo.profiles`: the dynamics tubes).

Inner estimate: vertices of the undecided dimensions and random points of the reduced
boxes (floats), then ``scipy.optimize.minimize`` (L-BFGS-B, exact float gradients by
AD) from the best ones, then the branch-and-bound centres. Every candidate is
re-evaluated in interval arithmetic at a point of the *real* box (sampling is done in
the box shrunk by one float, which lies inside the exact decimal box that the float
box encloses); for the minimum we keep the upper end of that point enclosure: the real
value ``f(p)`` is below it, and ``f`` is continuous on the connected box, so every value
between ``inner.lo`` and ``inner.hi`` is attained.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .autodiff import mean_value_form, value_and_gradient
from .intervals import Interval, interval

__all__ = [
    "Enclosure",
    "as_box",
    "bound",
    "bound_many",
    "centred_form_centres",
    "centred_lower",
    "monotone_faces",
    "natural",
    "readable_unit",
]

Function = Callable[[Mapping[str, Any]], Any]


@dataclass(frozen=True)
class Enclosure:
    """The result of :func:`bound` (values in the unit of ``f``).

    ``outer``: guaranteed enclosure of ``f`` over the box. ``inner``: values ``f``
    attains in the box (``inner subset range subset outer``). ``ratio``:
    ``wid(outer)/wid(inner) >= 1`` (1 is exact; ``inf`` if ``inner`` is a point and
    ``outer`` is not). ``drivers``: ``(name, share)`` pairs, the first-order share of
    the width ``mag(df/dx) wid(x)`` of each variable over the whole box, largest first.
    ``argmin``/``argmax``: points of the box (floats) where ``inner``'s ends are attained.
    ``monotone``: ``+1``/``-1`` where ``f`` is monotone in a variable over the whole box.
    ``natural``: the plain interval evaluation over the box, for comparison.
    """

    outer: Interval
    inner: Interval
    ratio: float
    drivers: tuple[tuple[str, float], ...]
    argmin: dict[str, float]
    argmax: dict[str, float]
    monotone: dict[str, int]
    natural: Interval
    converged: bool
    calls: int
    boxes: int
    elapsed: float
    variables: tuple[str, ...] = field(default=())
    unit: str = ""  # SI unit of f when f says it (a model.Quantity), else ""
    #: boxes and points ``f`` was evaluated on, over every problem of the batch
    #: (``bound_many``'s ``max_evaluations`` bounds it)
    evaluations: int = 0

    def __str__(self) -> str:
        """One line: the guaranteed range rounded outward, the attained one inward (at the
        digits shown, :mod:`robustpiezo.formatting`), in a readable multiple of the unit;
        then the ratio, the main drivers and whether the goal was met."""
        from .formatting import format_enclosure

        unit = readable_unit(self.unit, self.outer)
        drivers = ", ".join(f"{n} {100 * s:.0f}%" for n, s in self.drivers[:3] if s > 0) or "-"
        return (
            f"outer {format_enclosure(self.outer, unit, kind='outer', with_unit=True)} (guaranteed), "
            f"inner {format_enclosure(self.inner, unit, kind='inner', with_unit=True)} (attained), "
            f"ratio {self.ratio:.5g}, drivers {drivers}, {'converged' if self.converged else 'NOT converged'} "
            f"in {self.elapsed:.2g} s"
        )

    @property
    def lo(self) -> float:
        return float(self.outer.lo)

    @property
    def hi(self) -> float:
        return float(self.outer.hi)

    def overestimation(self) -> float:
        """``ratio - 1``: relative excess width of the guarantee over the attained range."""
        return self.ratio - 1.0

    def as_dict(self) -> dict[str, Any]:
        """A JSON-ready summary."""
        return {
            "outer": [float(self.outer.lo), float(self.outer.hi)],
            "inner": [float(self.inner.lo), float(self.inner.hi)],
            "natural": [float(self.natural.lo), float(self.natural.hi)],
            "ratio": self.ratio,
            "converged": self.converged,
            "drivers": [[n, s] for n, s in self.drivers],
            "monotone": dict(self.monotone),
            "argmin": dict(self.argmin),
            "argmax": dict(self.argmax),
            "calls": self.calls,
            "boxes": self.boxes,
            "evaluations": self.evaluations,
            "elapsed_s": self.elapsed,
        }


#: SI unit -> the display units :func:`readable_unit` chooses from (formatting.UNIT_EXPONENTS).
_DISPLAY_CHOICES: dict[str, tuple[str, ...]] = {
    "m": ("m", "mm", "µm", "nm"),
    "N": ("N", "mN", "µN"),
    "V": ("kV", "V", "mV"),
    "C": ("C", "nC", "pC"),
    "C/m": ("C/m", "µC/m", "nC/m", "pC/m"),
    "Hz": ("kHz", "Hz"),
    "s": ("s", "ms", "µs"),
    "F": ("F", "nF", "pF"),
    "A": ("A", "nA", "pA"),
}


def readable_unit(unit: str, x: Interval) -> str:
    """The multiple of the SI ``unit`` in which the larger end of ``x`` reads 1-999 (or
    the nearest choice), e.g. ``"µm"`` for 3e-4 m; ``unit`` itself when it has no choices.
    Only the text changes: the value is scaled by an exact power of ten when printed."""
    from .formatting import UNIT_EXPONENTS

    choices = _DISPLAY_CHOICES.get(unit)
    ends = [abs(float(v)) for v in (x.lo, x.hi) if math.isfinite(float(v)) and float(v) != 0]
    if not choices or not ends:
        return unit
    e = math.floor(math.log10(max(ends)))
    fitting = [u for u in choices if UNIT_EXPONENTS[u] <= e]  # largest multiple not above x
    return max(fitting, key=lambda u: UNIT_EXPONENTS[u]) if fitting else choices[-1]


# ---------------------------------------------------------------------------------
# boxes
# ---------------------------------------------------------------------------------


def as_box(box: Mapping[str, Any] | Any) -> dict[str, Interval]:
    """``name -> scalar Interval`` from a mapping of Intervals, numbers or decimal strings,
    or from anything with ``to_box()`` (a :class:`~robustpiezo.uncertainty.ToleranceSet`).

    Decimal strings are enclosed exactly; floats are taken as the binary numbers they are.
    """
    if hasattr(box, "to_box"):
        box = box.to_box()
    out: dict[str, Interval] = {}
    for name, v in box.items():
        iv = v if isinstance(v, Interval) else interval(v)
        if iv.shape != ():
            raise ValueError(f"{name}: bound() takes scalar intervals, got shape {iv.shape} (use bound_many)")
        if bool(iv.is_empty()):
            raise ValueError(f"{name}: empty interval in the box")
        if not (np.isfinite(iv.lo) and np.isfinite(iv.hi)):
            raise ValueError(f"{name} = {iv}: unbounded interval in the box (no finite enclosure to search)")
        out[name] = iv
    return out


def _is_variable(iv: Interval) -> bool:
    # An exact decimal enclosure (two adjacent floats) is a constant, not a variable:
    # it is carried as an Interval through every evaluation (sound), never sampled.
    lo, hi = float(iv.lo), float(iv.hi)
    return hi > math.nextafter(math.nextafter(lo, math.inf), math.inf)


def natural(f: Function, box: Mapping[str, Any]) -> Interval:
    """The plain interval evaluation ``f(box)``: sound, usually wide."""
    return f(as_box(box))


# ---------------------------------------------------------------------------------
# the engine
# ---------------------------------------------------------------------------------


class _OutOfBudgetError(Exception):
    """An evaluation that would exceed ``bound_many``'s ``max_evaluations`` (not made)."""


class _Evaluator:
    """Evaluates ``f`` on batches of boxes / points of the variables ``names``; counts the
    rows evaluated (``rows``) and refuses (:class:`_OutOfBudgetError`, before evaluating) a
    batch that would take them beyond ``limit``."""

    def __init__(
        self, f: Function, constants: Mapping[str, Interval], names: Sequence[str], limit: int | None = None
    ) -> None:
        self.f = f
        self.names = list(names)
        self.constants = dict(constants)
        self.float_constants = {k: float(v.mid()) for k, v in constants.items()}
        self.calls = 0
        self.rows = 0
        self.limit = limit

    def remaining(self) -> float:
        """Rows that may still be evaluated (``inf`` without a limit)."""
        return math.inf if self.limit is None else self.limit - self.rows

    def _spend(self, m: int) -> None:
        if m > self.remaining():
            raise _OutOfBudgetError
        self.rows += m

    def _interval_map(self, lo: np.ndarray, hi: np.ndarray) -> dict[str, Any]:
        p: dict[str, Any] = dict(self.constants)
        for j, name in enumerate(self.names):
            p[name] = Interval._make(lo[:, j], hi[:, j])
        return p

    def ad(self, lo: np.ndarray, hi: np.ndarray) -> tuple[Interval, Interval]:
        """Value ``(m,)`` and gradient ``(m, k)`` enclosures over ``m`` boxes."""
        m = lo.shape[0]
        self._spend(m)
        self.calls += 1
        value, grads = value_and_gradient(self.f, self._interval_map(lo, hi), self.names)
        value = _as_batch(value, m)
        if self.names:
            g_lo = np.stack([np.broadcast_to(_as_batch(grads[n], m).lo, (m,)) for n in self.names], -1)
            g_hi = np.stack([np.broadcast_to(_as_batch(grads[n], m).hi, (m,)) for n in self.names], -1)
        else:
            g_lo = g_hi = np.zeros((m, 0))
        # An empty (NaN) enclosure means f is undefined somewhere in the box: no
        # information, which is encoded soundly as the whole real line.
        bad_v = np.isnan(value.lo) | np.isnan(value.hi)
        bad_g = np.isnan(g_lo) | np.isnan(g_hi)
        value = Interval._make(np.where(bad_v, -np.inf, value.lo), np.where(bad_v, np.inf, value.hi))
        g = Interval._make(np.where(bad_g, -np.inf, g_lo), np.where(bad_g, np.inf, g_hi))
        return value, g

    def floats(self, x: np.ndarray) -> np.ndarray:
        """``f`` at ``m`` points (rows of ``x``), in floating point (not guaranteed)."""
        self._spend(x.shape[0])
        self.calls += 1
        p: dict[str, Any] = dict(self.float_constants)
        for j, name in enumerate(self.names):
            p[name] = x[:, j]
        with np.errstate(all="ignore"):
            out = np.broadcast_to(np.asarray(self.f(p), dtype=np.float64), (x.shape[0],))
        return np.where(np.isfinite(out), out, np.nan)

    def float_value_and_gradient(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        self._spend(1)
        self.calls += 1
        p: dict[str, Any] = dict(self.float_constants)
        for j, name in enumerate(self.names):
            p[name] = float(x[j])
        with np.errstate(all="ignore"):
            v, g = value_and_gradient(self.f, p, self.names)
        return float(v), np.array([float(g[n]) for n in self.names])


def _as_batch(x: Any, m: int) -> Interval:
    if not isinstance(x, Interval):
        # a result that does not depend on the box at all (e.g. a float constant):
        # exact binary value, enclosed by itself.
        x = Interval(np.asarray(x, dtype=np.float64))
    return Interval._make(np.broadcast_to(x.lo, (m,)), np.broadcast_to(x.hi, (m,)))


def monotone_faces(lo: np.ndarray, hi: np.ndarray, g_lo: np.ndarray, g_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step (a) for a minimum: move each box to the face where ``f`` is least.

    ``g`` encloses the gradient of the objective over the box (or over a superset).
    """
    up = g_lo >= 0  # non-decreasing: the minimum is on the lower face
    down = (g_hi <= 0) & ~up  # non-increasing: upper face
    return np.where(down, hi, lo), np.where(up, lo, hi)


def centred_form_centres(lo: np.ndarray, hi: np.ndarray, g_lo: np.ndarray, g_hi: np.ndarray) -> np.ndarray:
    """Baumann's lower-bound-optimal centre of the mean-value form (any point is valid)."""
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        c = (g_hi * lo - g_lo * hi) / (g_hi - g_lo)
    mid = 0.5 * lo + 0.5 * hi
    c = np.where(np.isfinite(c), c, mid)
    c = np.where(g_lo >= 0, lo, np.where(g_hi <= 0, hi, c))
    return np.clip(c, lo, hi)


def centred_lower(
    fc: Interval, g_lo: np.ndarray, g_hi: np.ndarray, lo: np.ndarray, hi: np.ndarray, c: np.ndarray
) -> np.ndarray:
    """Lower end of the mean-value form ``f(c) + sum_j G_j (X_j - c_j)``: the lower
    end of :func:`robustpiezo.autodiff.mean_value_form`, the project's one centred form
    (its docstring gives the soundness argument; the kernel rounds every step outward)."""
    return mean_value_form(fc, g_lo, g_hi, lo, hi, c).lo


@dataclass
class _Problem:
    lo: np.ndarray  # (k,) float box (encloses the real box)
    hi: np.ndarray
    lo_in: np.ndarray  # (k,) box shrunk by one float: inside the real box
    hi_in: np.ndarray


def _check_settings(ratio_goal: Any, max_time: Any, max_iter: Any, batch: Any, samples: Any, decide: Any) -> None:
    """Refuse engine settings that would loop forever, stop at once or mean nothing (ValueError naming them)."""

    def real(x: Any) -> bool:
        return not isinstance(x, bool) and isinstance(x, (int, float, np.integer, np.floating)) and math.isfinite(x)

    def count(x: Any, least: int) -> bool:
        return not isinstance(x, bool) and isinstance(x, (int, np.integer)) and x >= least

    if not (real(ratio_goal) and ratio_goal >= 1):
        raise ValueError(f"ratio_goal = {ratio_goal!r}: must be a finite number >= 1 (outer width / inner width)")
    if max_time is not None and not (real(max_time) and max_time > 0):
        raise ValueError(f"max_time = {max_time!r} s: must be a finite number > 0 (or None: no time limit)")
    if not count(max_iter, 0):
        raise ValueError(f"max_iter = {max_iter!r}: must be an integer >= 0 (batches)")
    if not count(batch, 1):
        raise ValueError(f"batch = {batch!r}: must be an integer >= 1 (sub-boxes per side and iteration)")
    if not count(samples, 0):
        raise ValueError(f"samples = {samples!r}: must be an integer >= 0 (random points per side)")
    if decide is not None:
        ok = isinstance(decide, (tuple, list)) and len(decide) == 2
        if not ok or any(isinstance(x, bool) or not isinstance(x, (int, float)) or math.isnan(x) for x in decide):
            raise ValueError(f"decide = {decide!r}: must be a pair (a, b) of numbers with a <= b")
        if decide[0] > decide[1]:
            raise ValueError(f"decide = {decide!r}: must be a pair (a, b) of numbers with a <= b")


def bound(
    f: Function,
    box: Mapping[str, Any] | Any,
    *,
    wrt: Sequence[str] | None = None,
    ratio_goal: float = 1.005,
    max_time: float | None = None,
    max_iter: int = 400,
    batch: int = 48,
    samples: int = 128,
    local: bool = True,
    seed: int = 0,
) -> Enclosure:
    """Guaranteed enclosure of ``f`` over ``box`` (outer) with an inner estimate.

    ``box``: ``name -> Interval`` (or numbers, decimal strings, a ToleranceSet) for
    every parameter ``f`` reads; ``wrt``: the variables (default: every entry wider
    than an exact-decimal enclosure; the others are carried as constant intervals).
    Stops when ``wid(outer)/wid(inner) <= ratio_goal`` or after ``max_iter`` batches,
    so that the result is a deterministic function of the input; ``max_time`` (seconds,
    wall clock, checked between batches; default none) is an optional extra cap that
    makes the result depend on the machine's speed. The outer bound is guaranteed
    whenever it stops (``converged`` says whether the goal was met).
    ``batch`` sub-boxes per side are bisected per iteration; ``samples`` random points
    per side seed the inner estimate; ``local`` runs ``scipy.optimize`` from the best.
    """
    return bound_many(
        f,
        [box],
        wrt=wrt,
        ratio_goal=ratio_goal,
        max_time=max_time,
        max_iter=max_iter,
        batch=batch,
        samples=samples,
        local=local,
        seed=seed,
    )[0]


def bound_many(
    f: Function,
    boxes: Sequence[Mapping[str, Any] | Any],
    *,
    wrt: Sequence[str] | None = None,
    ratio_goal: float = 1.005,
    max_time: float | None = None,
    max_iter: int = 400,
    batch: int = 48,
    samples: int = 128,
    local: bool = True,
    seed: int = 0,
    decide: tuple[float, float] | None = None,
    max_evaluations: int | None = None,
) -> list[Enclosure]:
    """:func:`bound` for several boxes sharing the same parameter names, in shared batches.

    Each box is its own problem (its own enclosure); the sub-boxes of all problems are
    evaluated together, one call of ``f`` per iteration. ``max_time`` is the total.
    ``decide=(a, b)``: a problem also stops as soon as its outer enclosure is proved
    inside ``[a, b]`` or its inner one is proved to leave it (set inversion tests).
    ``max_evaluations``: the most boxes and points ``f`` is evaluated on, over every
    stage and problem (at least one per box: the boxes themselves); each stage stops
    before a batch that would exceed it. The outer enclosures stay guaranteed whenever
    the engine stops (they are the least lower bounds over the pieces kept, which cover
    the box); only their tightness and the attained side depend on the budget.

    The pipeline (module docstring): :func:`_problems` (the boxes as arrays, two tasks
    per box: its minimum and its maximum), :func:`_monotone_start` (step (a) on the
    whole box), :func:`_inner_estimate` (attained points), :func:`_branch_and_bound`
    (steps (a), (b), (c) on sub-boxes: :func:`monotone_faces`, :func:`centred_lower`,
    :func:`_bisect`) and :func:`_enclosures` (the results).
    """
    start = time.perf_counter()
    _check_settings(ratio_goal, max_time, max_iter, batch, samples, decide)
    if max_evaluations is not None and (
        isinstance(max_evaluations, bool)
        or not isinstance(max_evaluations, (int, np.integer))
        or max_evaluations < len(boxes)
    ):
        raise ValueError(
            f"max_evaluations = {max_evaluations!r}: must be an integer >= {len(boxes)}"
            " (one evaluation per box at least)"
        )
    if not boxes:
        return []
    pr = _problems(f, boxes, wrt, max_evaluations)
    st = _monotone_start(pr)
    inner = _inner_estimate(pr, st, samples, local, seed)
    search = _branch_and_bound(pr, st, inner, ratio_goal, max_time, max_iter, batch, decide, start)
    return _enclosures(f, pr, st, inner, search, ratio_goal, start)


@dataclass
class _Problems:
    """The boxes of :func:`bound_many` as arrays: problem ``p`` has the tasks ``2p`` (its
    minimum, objective ``+f``) and ``2p + 1`` (its maximum, objective ``-f``)."""

    names: list[str]
    ev: _Evaluator
    lo0: np.ndarray  # (P, k) float boxes (enclosing the real ones)
    hi0: np.ndarray
    lo_in: np.ndarray  # (P, k) boxes shrunk by one float: inside the real boxes
    hi_in: np.ndarray
    task_prob: np.ndarray  # (2P,) problem of each task
    task_sign: np.ndarray  # (2P,) +1 (minimum of f) or -1 (minimum of -f)

    @property
    def k(self) -> int:
        return len(self.names)

    @property
    def n_prob(self) -> int:
        return self.lo0.shape[0]

    @property
    def n_task(self) -> int:
        return 2 * self.n_prob


def _problems(
    f: Function, boxes: Sequence[Mapping[str, Any] | Any], wrt: Sequence[str] | None, limit: int | None = None
) -> _Problems:
    """The variables (``wrt``, or every entry wider than an exact-decimal enclosure or not
    the same in every box), the constants, and the boxes as float arrays; ``limit``: the
    evaluator's budget of rows."""
    bxs = [as_box(b) for b in boxes]
    keys = set(bxs[0])
    for b in bxs[1:]:
        if set(b) != keys:
            raise ValueError(f"boxes name different parameters: {sorted(keys ^ set(b))}")
    if wrt is None:
        names = [
            n
            for n in bxs[0]
            if any(_is_variable(b[n]) for b in bxs) or any(not bool(b[n].set_equal(bxs[0][n])) for b in bxs[1:])
        ]
    else:
        names = list(wrt)
        unknown = [n for n in names if n not in keys]
        if unknown:
            raise KeyError(f"wrt names {unknown} are not in the box; box has {sorted(keys)}")
    constants = {n: v for n, v in bxs[0].items() if n not in names}
    k = len(names)
    n_prob = len(bxs)
    lo0 = np.array([[float(b[n].lo) for n in names] for b in bxs]).reshape(n_prob, k)
    hi0 = np.array([[float(b[n].hi) for n in names] for b in bxs]).reshape(n_prob, k)
    lo_in = np.where(lo0 < hi0, np.nextafter(lo0, np.inf), lo0)
    hi_in = np.where(lo0 < hi0, np.nextafter(hi0, -np.inf), hi0)
    bad = lo_in > hi_in  # a box two floats wide: take its midpoint, inside the real box
    lo_in = np.where(bad, 0.5 * lo0 + 0.5 * hi0, lo_in)
    hi_in = np.where(bad, lo_in, hi_in)
    task_prob = np.repeat(np.arange(n_prob), 2)
    task_sign = np.tile([1.0, -1.0], n_prob)
    return _Problems(names, _Evaluator(f, constants, names, limit), lo0, hi0, lo_in, hi_in, task_prob, task_sign)


def _signed(v: Interval, g: Interval, s: np.ndarray) -> tuple[Interval, np.ndarray, np.ndarray]:
    """``s*f`` and ``s*grad f`` from enclosures of ``f`` and ``grad f`` (negation is exact)."""
    v_lo = np.where(s > 0, v.lo, -v.hi)
    v_hi = np.where(s > 0, v.hi, -v.lo)
    sc = s[:, None]
    return Interval._make(v_lo, v_hi), np.where(sc > 0, g.lo, -g.hi), np.where(sc > 0, g.hi, -g.lo)


@dataclass
class _Start:
    """Step (a) on the whole boxes: the natural enclosure and gradient of each problem,
    and each task's box collapsed by monotonicity with its value and gradient there."""

    v0: Interval  # (P,)
    g0: Interval  # (P, k)
    t_lo: np.ndarray  # (2P, k)
    t_hi: np.ndarray
    tv: Interval  # (2P,) enclosure of s*f over the task's box
    tg_lo: np.ndarray  # (2P, k) enclosure of s*grad f
    tg_hi: np.ndarray


def _monotone_start(pr: _Problems) -> _Start:
    """Whole-box evaluation (natural enclosure, drivers, global monotonicity), then each
    task's box collapsed to its monotone faces until stable (at most ``k + 1`` rounds)."""
    v0, g0 = pr.ev.ad(pr.lo0, pr.hi0)
    t_lo, t_hi = pr.lo0[pr.task_prob].copy(), pr.hi0[pr.task_prob].copy()
    tv, tg_lo, tg_hi = _signed(v0[pr.task_prob], g0[pr.task_prob], pr.task_sign)
    for _ in range(pr.k + 1):
        new_lo, new_hi = monotone_faces(t_lo, t_hi, tg_lo, tg_hi)
        if np.array_equal(new_lo, t_lo) and np.array_equal(new_hi, t_hi):
            break
        if new_lo.shape[0] > pr.ev.remaining():
            break  # out of evaluations: the boxes and enclosures of the last round are kept
        t_lo, t_hi = new_lo, new_hi
        v, g = pr.ev.ad(t_lo, t_hi)
        tv, tg_lo, tg_hi = _signed(v, g, pr.task_sign)
    return _Start(v0, g0, t_lo, t_hi, tv, tg_lo, tg_hi)


@dataclass
class _Inner:
    """The attained side: per task the least upper bound of ``s*f`` at a real point and
    that point, and the candidate points still to be re-evaluated rigorously."""

    best_ub: np.ndarray  # (2P,)
    best_x: np.ndarray  # (2P, k)
    pending_x: np.ndarray
    pending_t: np.ndarray


def _inner_estimate(pr: _Problems, st: _Start, samples: int, local: bool, seed: int) -> _Inner:
    """Vertices and random points of each task's collapsed box (floats), a greedy vertex
    descent from the best, ``scipy.optimize`` from those (``local``); the best four
    candidates per task are kept for the rigorous re-evaluation (the first batch of the
    branch and bound evaluates them in interval arithmetic). Out of evaluations, it
    keeps what it has (the attained side is a heuristic: no guarantee depends on it)."""
    if pr.ev.remaining() < math.inf:
        try:
            return _inner_points(pr, st, samples, local, seed)
        except _OutOfBudgetError:
            # the candidates: each task's collapsed box's centre (re-evaluated rigorously
            # by the branch and bound while the budget lasts)
            centre = np.clip(0.5 * st.t_lo + 0.5 * st.t_hi, pr.lo_in[pr.task_prob], pr.hi_in[pr.task_prob])
            return _Inner(np.full(pr.n_task, np.inf), np.zeros((pr.n_task, pr.k)), centre, np.arange(pr.n_task))
    return _inner_points(pr, st, samples, local, seed)


def _inner_points(pr: _Problems, st: _Start, samples: int, local: bool, seed: int) -> _Inner:
    """:func:`_inner_estimate`'s candidates (raises :class:`_OutOfBudgetError` when they do not fit)."""
    ev, n_task, task_prob, task_sign = pr.ev, pr.n_task, pr.task_prob, pr.task_sign
    lo_in, hi_in, t_lo, t_hi = pr.lo_in, pr.hi_in, st.t_lo, st.t_hi
    rng = np.random.default_rng(seed)
    cand_x: list[np.ndarray] = []
    cand_t: list[np.ndarray] = []
    for t in range(n_task):
        pts = _sample(t_lo[t], t_hi[t], lo_in[task_prob[t]], hi_in[task_prob[t]], samples, rng)
        cand_x.append(pts)
        cand_t.append(np.full(len(pts), t))
    px, pt = np.concatenate(cand_x), np.concatenate(cand_t)
    fvals = ev.floats(px) * task_sign[pt]
    starts = []
    for t in range(n_task):
        sel = np.flatnonzero(pt == t)
        vals = fvals[sel]
        if np.all(np.isnan(vals)):
            continue
        i = sel[int(np.nanargmin(vals))]
        starts.append((t, px[i]))
    # vertex descent from the best sampled points: most model quantities are monotone
    # in each coordinate on the reduced box, so their extremes sit at vertices
    if starts:
        vx = _vertex_descent(
            ev,
            np.array([x for _, x in starts]),
            np.array([t for t, _ in starts]),
            t_lo,
            t_hi,
            lo_in[task_prob],
            hi_in[task_prob],
            task_sign,
        )
        px = np.concatenate([px, vx])
        pt = np.concatenate([pt, np.array([t for t, _ in starts])])
        starts = [(t, vx[i]) for i, (t, _) in enumerate(starts)]
    extra_x: list[np.ndarray] = [px]
    extra_t: list[np.ndarray] = [pt]
    if local:
        for t, x0 in starts:
            x_opt = _local_search(ev, x0, t_lo[t], t_hi[t], lo_in[task_prob[t]], hi_in[task_prob[t]], task_sign[t])
            if x_opt is not None:
                extra_x.append(x_opt[None, :])
                extra_t.append(np.array([t]))
    # keep the best few candidates per task for the rigorous re-evaluation
    px, pt = np.concatenate(extra_x), np.concatenate(extra_t)
    fv = ev.floats(px) * task_sign[pt] if len(px) else np.zeros(0)
    keep = []
    for t in range(n_task):
        sel = np.flatnonzero(pt == t)
        if sel.size:
            order = np.argsort(np.where(np.isnan(fv[sel]), np.inf, fv[sel]))
            keep.extend(sel[order[:4]].tolist())
    return _Inner(np.full(n_task, np.inf), np.zeros((n_task, pr.k)), px[keep], pt[keep])


@dataclass
class _Pool:
    """The branch and bound's kept sub-boxes: box, task, lower bound of ``s*f`` and the
    gradient enclosure (of ``s*f``) over the box or a superset of it."""

    lo: np.ndarray
    hi: np.ndarray
    task: np.ndarray
    lb: np.ndarray
    g_lo: np.ndarray
    g_hi: np.ndarray

    def replace(self, chosen: np.ndarray, children: _Pool) -> _Pool:
        """The pool with the ``chosen`` boxes replaced by ``children``."""
        keep = np.ones(len(self.lb), dtype=bool)
        keep[chosen] = False
        return _Pool(*(np.concatenate([getattr(self, n)[keep], getattr(children, n)]) for n in _POOL_FIELDS))

    def prune(self, best_ub: np.ndarray) -> _Pool:
        """Drop the boxes whose lower bound exceeds an attained value of their task: they
        cannot hold its minimum."""
        alive = ~(self.lb > best_ub[self.task])
        return _Pool(*(getattr(self, n)[alive] for n in _POOL_FIELDS))


_POOL_FIELDS = ("lo", "hi", "task", "lb", "g_lo", "g_hi")


@dataclass
class _Search:
    """What the branch and bound ends with: per task the least lower bound over its kept
    boxes (``inf`` once nothing is kept), and the number of boxes processed."""

    lb_task: np.ndarray
    processed: int


def _task_lower_bounds(pool: _Pool, n_task: int) -> np.ndarray:
    lb_min = np.full(n_task, np.inf)
    np.minimum.at(lb_min, pool.task, pool.lb)
    return lb_min


def _problems_done(
    lb_task: np.ndarray, best_ub: np.ndarray, ratio_goal: float, decide: tuple[float, float] | None
) -> tuple[np.ndarray, np.ndarray]:
    """Per problem: whether it is done (ratio goal met, outer width at the level of
    rounding, or ``decide`` settled), and its attained width."""
    outer_lo = lb_task[0::2]
    outer_hi = -lb_task[1::2]
    inner_lo = best_ub[0::2]
    inner_hi = -best_ub[1::2]
    w_in = inner_hi - inner_lo
    w_out = outer_hi - outer_lo
    ratio = np.where(w_in > 0, w_out / np.where(w_in > 0, w_in, 1.0), np.where(w_out <= 0, 1.0, np.inf))
    done = ratio <= ratio_goal
    # an outer width at the level of rounding cannot be improved: stop there too
    mag = np.maximum(np.abs(outer_lo), np.abs(outer_hi))
    done |= np.isfinite(w_out) & (w_out <= 1e-13 * mag)
    if decide is not None:
        done |= (outer_lo >= decide[0]) & (outer_hi <= decide[1])
        done |= (inner_lo < decide[0]) | (inner_hi > decide[1])
    return done, w_in


def _bisect(pool: _Pool, chosen: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Step (c): each chosen box collapsed by (a) with its gradient, then cut in half
    along the dimension of largest ``mag(G_j) wid(X_j)``; the children (both halves
    where cut, the collapsed parent alone otherwise) collapsed again with the parent's
    gradient (valid on a subset). Returns the children's boxes, tasks and gradients."""
    k = pool.lo.shape[1]
    c_lo, c_hi = pool.lo[chosen], pool.hi[chosen]
    c_glo, c_ghi = pool.g_lo[chosen], pool.g_hi[chosen]
    c_task = pool.task[chosen]
    c_lo, c_hi = monotone_faces(c_lo, c_hi, c_glo, c_ghi)  # (a) on the parent, with its gradient
    mag = np.maximum(np.abs(c_glo), np.abs(c_ghi))
    smear = np.where(c_hi > c_lo, np.where(np.isfinite(mag), mag, 1e300) * (c_hi - c_lo), -1.0)
    dim = np.argmax(smear, axis=1) if k else np.zeros(len(chosen), dtype=int)
    can = smear[np.arange(len(chosen)), dim] > 0 if k else np.zeros(len(chosen), dtype=bool)
    left_lo, left_hi, right_lo, right_hi = c_lo.copy(), c_hi.copy(), c_lo.copy(), c_hi.copy()
    rows = np.arange(len(chosen))
    cut = 0.5 * c_lo[rows, dim] + 0.5 * c_hi[rows, dim]
    cut = np.clip(cut, c_lo[rows, dim], c_hi[rows, dim])
    left_hi[rows, dim] = np.where(can, cut, left_hi[rows, dim])
    right_lo[rows, dim] = np.where(can, cut, right_lo[rows, dim])
    ch_lo = np.concatenate([left_lo, right_lo[can]])
    ch_hi = np.concatenate([left_hi, right_hi[can]])
    ch_task = np.concatenate([c_task, c_task[can]])
    ch_glo = np.concatenate([c_glo, c_glo[can]])
    ch_ghi = np.concatenate([c_ghi, c_ghi[can]])
    ch_lo, ch_hi = monotone_faces(ch_lo, ch_hi, ch_glo, ch_ghi)
    return ch_lo, ch_hi, ch_task, ch_glo, ch_ghi


def _branch_and_bound(
    pr: _Problems,
    st: _Start,
    inner: _Inner,
    ratio_goal: float,
    max_time: float | None,
    max_iter: int,
    batch: int,
    decide: tuple[float, float] | None,
    start: float,
) -> _Search:
    """Steps (a)-(c) on sub-boxes, every problem in shared batches: per iteration, the
    pending children and points are evaluated in ONE interval-AD call of ``f``; each
    child's lower bound is the max of its natural and mean-value (centred) bounds
    (:func:`centred_lower`, Baumann's centre); points improve the attained side (the
    upper end of a point's enclosure, when the point is inside the real box). Stops when
    every problem is done, after ``max_iter`` batches or ``max_time`` seconds: the
    least kept lower bound is <= the true minimum whenever it stops."""
    ev, k, n_task, task_prob, task_sign = pr.ev, pr.k, pr.n_task, pr.task_prob, pr.task_sign
    best_ub, best_x = inner.best_ub, inner.best_x
    pending_x, pending_t = inner.pending_x, inner.pending_t
    pool = _Pool(st.t_lo, st.t_hi, np.arange(n_task), st.tv.lo.copy(), st.tg_lo, st.tg_hi)
    processed = n_task
    iters = 0
    while True:
        iters += 1
        prob_done, w_in = _problems_done(_task_lower_bounds(pool, n_task), best_ub, ratio_goal, decide)
        if pending_x.shape[0] == 0:
            elapsed = time.perf_counter() - start
            if prob_done.all() or (max_time is not None and elapsed > max_time) or iters > max_iter:
                break
        # choose boxes to split: per unfinished task, those with lb < ub - tol
        tol = (ratio_goal - 1.0) * np.where(np.isfinite(w_in) & (w_in > 0), w_in, 0.0) / 2.0
        tol_task = np.repeat(tol, 2)
        width = pool.hi - pool.lo
        splittable = width.max(axis=1) > 0 if k else np.zeros(len(pool.lb), dtype=bool)
        want = ~prob_done[task_prob[pool.task]] & (pool.lb < best_ub[pool.task] - tol_task[pool.task]) & splittable
        chosen = _choose(np.flatnonzero(want), pool.task, pool.lb, batch)
        if chosen.size == 0 and pending_x.shape[0] == 0:
            break
        elapsed = time.perf_counter() - start
        if (max_time is not None and elapsed > max_time) or iters > max_iter:
            chosen = chosen[:0]
            if pending_x.shape[0] == 0:
                break
        # within the evaluation budget: the pending points first (at most what is left),
        # then the boxes whose children (two each, plus a centre each) still fit
        room = ev.remaining()
        if pending_x.shape[0] > room:
            pending_x, pending_t = pending_x[: int(room)], pending_t[: int(room)]
        if 4 * chosen.size > room - pending_x.shape[0]:
            chosen = chosen[: max(int(room - pending_x.shape[0]) // 4, 0)]
            if chosen.size == 0 and pending_x.shape[0] == 0:
                break
        ch_lo, ch_hi, ch_task, ch_glo, ch_ghi = _bisect(pool, chosen)
        centre = centred_form_centres(ch_lo, ch_hi, ch_glo, ch_ghi)
        inside = _inside(centre, pr.lo_in[task_prob[ch_task]], pr.hi_in[task_prob[ch_task]])
        n_ch = ch_lo.shape[0]
        n_pt = pending_x.shape[0]
        all_lo = np.concatenate([ch_lo, centre, pending_x]) if k else np.zeros((n_ch * 2 + n_pt, 0))
        all_hi = np.concatenate([ch_hi, centre, pending_x]) if k else np.zeros((n_ch * 2 + n_pt, 0))
        all_task = np.concatenate([ch_task, ch_task, pending_t]).astype(int)
        v, g = ev.ad(all_lo, all_hi)
        sv, sg_lo, sg_hi = _signed(v, g, task_sign[all_task])
        processed += n_ch
        # points: attained values of s*f are below the upper ends of their enclosures
        pt_ub = sv.hi[n_ch:]
        pt_task = all_task[n_ch:]
        pt_x = all_lo[n_ch:]
        pt_ok = np.concatenate([inside, np.ones(n_pt, dtype=bool)])
        for t in np.unique(pt_task[pt_ok]):
            sel = np.flatnonzero(pt_ok & (pt_task == t))
            i = sel[int(np.argmin(pt_ub[sel]))]
            if pt_ub[i] < best_ub[t]:
                best_ub[t] = pt_ub[i]
                best_x[t] = pt_x[i]
        # children lower bounds: max(natural, mean-value form), step (b)
        fc = sv[n_ch : 2 * n_ch]
        lb_nat = sv.lo[:n_ch]
        lb_mv = centred_lower(fc, sg_lo[:n_ch], sg_hi[:n_ch], ch_lo, ch_hi, centre)
        lb = np.fmax(lb_nat, np.where(np.isnan(lb_mv), -np.inf, lb_mv))
        children = _Pool(ch_lo, ch_hi, ch_task, lb, sg_lo[:n_ch], sg_hi[:n_ch])
        pool = pool.replace(chosen, children).prune(best_ub)
        pending_x, pending_t = np.zeros((0, k)), np.zeros(0, dtype=int)
    return _Search(_task_lower_bounds(pool, n_task), processed)


def _enclosures(
    f: Function, pr: _Problems, st: _Start, inner: _Inner, search: _Search, ratio_goal: float, start: float
) -> list[Enclosure]:
    """One :class:`Enclosure` per problem: the outer bound (the search's, intersected with
    the natural enclosure: both are valid), the attained range, the drivers and the
    monotone variables from the whole-box gradient."""
    names, k, lo0, hi0, v0, g0 = pr.names, pr.k, pr.lo0, pr.hi0, st.v0, st.g0
    lb_task, best_ub, best_x = search.lb_task, inner.best_ub, inner.best_x
    elapsed = time.perf_counter() - start
    results = []
    for p in range(pr.n_prob):
        t_min, t_max = 2 * p, 2 * p + 1
        nat = Interval._make(v0.lo[p], v0.hi[p])
        # the natural enclosure is valid too: intersecting two valid enclosures is valid
        o_lo = max(float(lb_task[t_min]), float(nat.lo))
        o_hi = min(float(-lb_task[t_max]), float(nat.hi))
        i_lo, i_hi = float(best_ub[t_min]), float(-best_ub[t_max])
        if i_lo > i_hi or not (math.isfinite(i_lo) and math.isfinite(i_hi)):
            # thinner than rounding (or nothing attained): report a point of the enclosure
            i_lo = i_hi = min(max(i_lo if math.isfinite(i_lo) else o_lo, o_lo), o_hi)
        if i_lo < o_lo or i_hi > o_hi:
            # An attained value outside the guaranteed enclosure would prove a bug in the
            # kernel, the AD rules or this engine: fail loudly rather than return it.
            raise RuntimeError(
                f"internal soundness check failed: attained [{i_lo!r}, {i_hi!r}] not inside "
                f"the enclosure [{o_lo!r}, {o_hi!r}]; please report"
            )
        w_in, w_out = i_hi - i_lo, o_hi - o_lo
        ratio = w_out / w_in if w_in > 0 else (1.0 if w_out == 0 else math.inf)
        contrib = []
        for j in range(k):
            m = max(abs(float(g0.lo[p, j])), abs(float(g0.hi[p, j])))
            w = float(hi0[p, j] - lo0[p, j])
            contrib.append(m * w if w > 0 else 0.0)
        total = sum(c for c in contrib if math.isfinite(c))
        drivers = tuple(
            sorted(
                (
                    (n, (c / total if total > 0 and math.isfinite(c) else (1.0 if not math.isfinite(c) else 0.0)))
                    for n, c in zip(names, contrib, strict=False)
                ),
                key=lambda item: -item[1],
            )
        )
        mono = {}
        for j, n in enumerate(names):
            if g0.lo[p, j] >= 0 and hi0[p, j] > lo0[p, j]:
                mono[n] = 1
            elif g0.hi[p, j] <= 0 and hi0[p, j] > lo0[p, j]:
                mono[n] = -1
        results.append(
            Enclosure(
                outer=Interval._make(np.float64(o_lo), np.float64(o_hi)),
                inner=Interval._make(np.float64(i_lo), np.float64(i_hi)),
                ratio=ratio,
                drivers=drivers,
                argmin={n: float(best_x[t_min, j]) for j, n in enumerate(names)},
                argmax={n: float(best_x[t_max, j]) for j, n in enumerate(names)},
                monotone=mono,
                natural=nat,
                converged=bool(ratio <= ratio_goal),
                calls=pr.ev.calls,
                boxes=search.processed,
                evaluations=pr.ev.rows,
                elapsed=elapsed,
                variables=tuple(names),
                unit=str(getattr(f, "unit", "") or ""),
            )
        )
    return results


def _inside(x: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    if x.shape[1] == 0:
        return np.ones(x.shape[0], dtype=bool)
    return np.all((x >= lo) & (x <= hi), axis=1)


def _choose(cands: np.ndarray, task: np.ndarray, lb: np.ndarray, batch: int) -> np.ndarray:
    """Up to ``batch`` candidates per task, those with the lowest lower bounds."""
    if cands.size == 0:
        return cands
    order = np.lexsort((lb[cands], task[cands]))
    c = cands[order]
    t = task[c]
    # rank within each task
    first = np.r_[0, np.flatnonzero(t[1:] != t[:-1]) + 1]
    starts = np.repeat(first, np.diff(np.r_[first, len(t)]))
    rank = np.arange(len(t)) - starts
    return c[rank < batch]


def _sample(
    lo: np.ndarray, hi: np.ndarray, lo_in: np.ndarray, hi_in: np.ndarray, n: int, rng: np.random.Generator
) -> np.ndarray:
    """Centre, vertices of the undecided dimensions and random points of ``[lo, hi]``,
    moved inside the real box ``[lo_in, hi_in]``."""
    k = lo.shape[0]
    a, b = np.clip(lo, lo_in, hi_in), np.clip(hi, lo_in, hi_in)
    free = np.flatnonzero(b > a)
    pts = [0.5 * a + 0.5 * b, a.copy(), b.copy()]
    if free.size:
        if free.size <= 8:
            bits = (np.arange(2**free.size)[:, None] >> np.arange(free.size)) & 1
        else:
            bits = rng.integers(0, 2, size=(256, free.size))
        vert = np.tile(a, (bits.shape[0], 1))
        vert[:, free] = np.where(bits == 1, b[free], a[free])
        pts.append(vert)
        u = rng.random((n, k))
        pts.append(a + u * (b - a))
    out = np.vstack([np.atleast_2d(p) for p in pts])
    return np.clip(out, a, b)


def _vertex_descent(
    ev: _Evaluator,
    x: np.ndarray,
    tasks: np.ndarray,
    t_lo: np.ndarray,
    t_hi: np.ndarray,
    lo_in: np.ndarray,
    hi_in: np.ndarray,
    sign: np.ndarray,
    rounds: int = 12,
) -> np.ndarray:
    """Greedy descent of ``sign*f`` over the vertices of each task's reduced box.

    Each round tries every single-coordinate move to the opposite end (all tasks and
    coordinates in one float call) and keeps the best improving one per task.
    """
    m, k = x.shape
    if k == 0:
        return x.copy()
    a = np.clip(t_lo[tasks], lo_in[tasks], hi_in[tasks])
    b = np.clip(t_hi[tasks], lo_in[tasks], hi_in[tasks])
    s = sign[tasks]
    # start from the vertex nearest to the starting point
    cur = np.where(x - a <= b - x, a, b)
    cur_v = ev.floats(cur) * s
    for _ in range(rounds):
        cand = np.repeat(cur[:, None, :], k, axis=1)  # (m, k, k)
        idx = np.arange(k)
        flip = np.where(cand[:, idx, idx] == a, b, a)
        cand[:, idx, idx] = flip
        vals = (ev.floats(cand.reshape(m * k, k)) * np.repeat(s, k)).reshape(m, k)
        vals = np.where(np.isnan(vals) | (b <= a), np.inf, vals)
        j = np.argmin(vals, axis=1)
        best = vals[np.arange(m), j]
        better = best < cur_v
        if not better.any():
            break
        cur[better] = cand[np.flatnonzero(better), j[better]]
        cur_v = np.where(better, best, cur_v)
    return cur


def _local_search(
    ev: _Evaluator,
    x0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    lo_in: np.ndarray,
    hi_in: np.ndarray,
    sign: float,
) -> np.ndarray | None:
    """L-BFGS-B on ``sign*f`` over the free dimensions, scaled to the unit cube."""
    from scipy.optimize import minimize

    a, b = np.clip(lo, lo_in, hi_in), np.clip(hi, lo_in, hi_in)
    free = np.flatnonzero(b > a)
    if free.size == 0:
        return None
    span = b[free] - a[free]
    if ev.remaining() < 2:
        return None
    f0, g0 = ev.float_value_and_gradient(x0)
    scale = float(np.sum(np.abs(g0[free]) * span)) or (abs(f0) or 1.0)

    def fun(z: np.ndarray) -> tuple[float, np.ndarray]:
        x = x0.copy()
        x[free] = np.clip(a[free] + z * span, a[free], b[free])
        v, g = ev.float_value_and_gradient(x)
        if not math.isfinite(v):
            return math.inf, np.zeros_like(z)
        return sign * (v - f0) / scale, sign * g[free] * span / scale

    z0 = (x0[free] - a[free]) / span
    try:
        res = minimize(
            fun,
            np.clip(z0, 0, 1),
            jac=True,
            method="L-BFGS-B",
            bounds=[(0.0, 1.0)] * free.size,
            options={"maxiter": 30, "maxfun": 40},
        )
    except (ValueError, ArithmeticError, _OutOfBudgetError):  # a failed local search loses nothing
        return None
    x = x0.copy()
    x[free] = np.clip(a[free] + res.x * span, a[free], b[free])
    return x
