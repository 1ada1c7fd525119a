# ruff: noqa: N803, N806 - K (static gain) keeps its usual name
"""Guaranteed response tubes and frequency-response envelopes over a tolerance box.

A *tube* (the name of codac's objects) is a sequence of *slices*: for each time cell
``[t_k, t_k+1]`` (its *tdomain*) the *codomain* encloses ``y(t)`` for every ``t`` of the
cell and every parameter of the box (outer, guaranteed), and the *attained* interval
holds values the model provably takes in the cell and the box (inner). An *envelope*
is the same over frequency cells (``|G|`` in dB re 1 um/V and the phase).

Method (the first mode depends on the material and geometry only through the static
gain ``K`` and ``wr = 2 pi f_r``):

1. *Modal enclosure*: ``K`` and ``wr`` are bounded over the whole box by the bound
   engine (:func:`robustpiezo.bounds.bound`, ratio ~1.001).
2. *Reduced outer bound*: the response is a function of ``(K, wr, zeta, t)`` (or of
   ``w``) only, and for every real parameter point ``(K(p), wr(p))`` lies in the product
   of the two enclosures: so bounding the response over the reduced box
   ``[K] x [wr] x [zeta] x cell`` (one :func:`bound_many` problem per cell, four
   variables) encloses the real tube. Decoupling ``K`` and ``wr`` can only widen it;
   the same is done with ``(K wr^a, wr)`` for ``a = 1, 2`` (:data:`REDUCTION_POWERS`,
   ``K = g/wr^a``), each again a valid outer bound, and the bounds are intersected.
3. *Attained values from real points*: an extremal point of a reduced box need not be
   attained by a real parameter point (``K`` and ``wr`` share the thicknesses and
   ``L``). So a zooming float grid of the reduced box finds each cell's candidate
   ``(wr, zeta, t)``; real points of a fixed sample of the box (corner-biased, plus the
   extremal points of ``K`` and ``wr``) nearest in ``wr``, and the best sample there,
   are tried; the best is improved by coordinate descent in the real parameters
   (floats choose points only, every point stays inside the box). The chosen points
   are re-evaluated in interval arithmetic (the exact value lies in that point
   enclosure; a maximum keeps its lower end, a minimum its upper end). The response is
   continuous on the connected box x cell, so every value between the two is attained.
   A vectorised projected-gradient ascent in every real parameter polishes the points.
4. *Full-box refinement*: cells whose ratio stays above :data:`REFINE_ABOVE` are
   re-bounded by :func:`bound_many` on the full box (every real parameter, ``zeta``,
   the drive and the cell: no decoupling), loosest first within :data:`REFINE_TIME`
   seconds; outer bounds intersected, attained ranges joined (:func:`_refine_full`).

Quantities that depend on more than ``(K, wr)`` (the amplifier output ``uo`` and the
observer error under the Sec. 4.2 drive) use the bound engine on the full box with
``t`` as one more parameter (:func:`quantity_tube`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustpiezo import model, numeric
from robustpiezo.bounds import Enclosure, as_box, bound, bound_many
from robustpiezo.errors import InputError
from robustpiezo.intervals import Interval, interval
from robustpiezo.physics import dynamics

__all__ = [
    "MEMORY_LIMIT_BYTES",
    "ModalEnclosure",
    "Tube",
    "TubeSlice",
    "dynamics_claims",
    "dynamics_coverage",
    "frequency_cells",
    "frequency_envelope",
    "modal_enclosure",
    "quantity_tube",
    "step_tube",
    "time_cells",
]

#: Refuse a grid whose evaluation would need more than this (bytes), before any work.
MEMORY_LIMIT_BYTES = 2 * 1024**3

#: Parameters the first mode does not read (circuit, inputs): not sampled for K, wr.
_NOT_MODAL = ("zeta", "u", "t", "f", "F", "y", "C", "Cp", "Rp", "ibias", "rail", "Rc", "Cc")


# --------------------------------------------------------------------------- cells
def _check_grid(name: str, n: int, per_cell_bytes: int, unit: str) -> None:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(name, n, unit, "must be a whole number >= 1")
    need = int(n) * per_cell_bytes
    if need > MEMORY_LIMIT_BYTES:
        raise InputError(
            name,
            int(n),
            unit,
            f"evaluating that grid needs about {need / 1024**3:.3g} GiB, over the "
            f"{MEMORY_LIMIT_BYTES / 1024**3:.3g} GiB limit: use fewer cells",
        )


#: Estimated peak bytes per cell of a tube: 2 tasks (min, max) x up to 8 boxes bisected
#: per iteration x 12 iterations x 2 children, each 5 interval columns (4 variables and
#: the value) of 2 float64 ends, times 4 for the AD temporaries: 2*8*12*2*5*2*8*4 B.
_BYTES_PER_CELL = 2 * 8 * 12 * 2 * 5 * 2 * 8 * 4


def time_cells(duration: float, n: int, breakpoints: Sequence[float] = ()) -> Interval:
    """``n`` equal time cells of ``[0, duration]`` (s), each also cut at ``breakpoints``
    (s, e.g. a piecewise-linear drive's: no cell straddles one). An Interval array."""
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise InputError("duration", duration, "s", "must be a finite number > 0")
    _check_grid("cells", n, _BYTES_PER_CELL, "time cells")
    cuts = np.linspace(0.0, float(duration), int(n) + 1)
    extra = [b for b in breakpoints if 0 < b < duration]
    cuts = np.unique(np.concatenate([cuts, np.asarray(extra, dtype=float)]))
    return Interval(cuts[:-1], cuts[1:])


def frequency_cells(f_lo: float, f_hi: float, n: int) -> Interval:
    """``n`` logarithmically equal frequency cells of ``[f_lo, f_hi]`` (Hz), an Interval array."""
    for name, v in (("f_lo", f_lo), ("f_hi", f_hi)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise InputError(name, v, "Hz", "must be a finite frequency > 0")
    if not f_hi > f_lo:
        raise InputError("f_hi", f_hi, "Hz", f"must be > f_lo = {f_lo!r} Hz")
    _check_grid("cells", n, _BYTES_PER_CELL, "frequency cells")
    cuts = np.geomspace(float(f_lo), float(f_hi), int(n) + 1)
    cuts[0], cuts[-1] = f_lo, f_hi
    return Interval(cuts[:-1], cuts[1:])


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class TubeSlice:
    """One cell: ``tdomain`` (s, or Hz for an envelope), ``codomain`` (guaranteed) and
    ``attained`` (values the model takes there), in the tube's unit."""

    tdomain: Interval
    codomain: Interval
    attained: Interval

    @property
    def ratio(self) -> float:
        """``wid(codomain)/wid(attained)`` (1 is exact)."""
        return _ratio(
            float(self.codomain.lo), float(self.codomain.hi), float(self.attained.lo), float(self.attained.hi)
        )


def _ratio(o_lo: float, o_hi: float, i_lo: float, i_hi: float) -> float:
    w_in, w_out = i_hi - i_lo, o_hi - o_lo
    return w_out / w_in if w_in > 0 else (1.0 if w_out == 0 else math.inf)


@dataclass(frozen=True)
class Tube:
    """A tube (or envelope) of ``quantity`` (in ``unit``) over the cells ``domain``
    (Interval array, s or Hz): ``codomain`` guaranteed, ``attained`` inner, per cell."""

    quantity: str
    unit: str
    domain: Interval
    codomain: Interval
    attained: Interval
    elapsed: float

    def __len__(self) -> int:
        return int(self.domain.lo.size)

    def __getitem__(self, k: int) -> TubeSlice:
        return TubeSlice(self.domain[k], self.codomain[k], self.attained[k])

    @property
    def ratios(self) -> np.ndarray:
        """Per-cell ``wid(codomain)/wid(attained)``."""
        return np.array(
            [
                _ratio(float(a), float(b), float(c), float(d))
                for a, b, c, d in zip(
                    self.codomain.lo, self.codomain.hi, self.attained.lo, self.attained.hi, strict=True
                )
            ]
        )

    def hull(self) -> Interval:
        """The guaranteed range over every cell (outer)."""
        return Interval(float(np.min(self.codomain.lo)), float(np.max(self.codomain.hi)))

    def attained_hull(self) -> Interval:
        """The attained range over every cell (inner)."""
        return Interval(float(np.min(self.attained.lo)), float(np.max(self.attained.hi)))

    def loosest(self) -> int:
        """Index of the cell whose guarantee is loosest (largest ratio)."""
        return int(np.argmax(self.ratios))

    def widest(self) -> int:
        """Index of the cell with the widest codomain."""
        return int(np.argmax(self.codomain.hi - self.codomain.lo))


@dataclass(frozen=True)
class ModalEnclosure:
    """Enclosures over the box of the static gain ``K`` (m/V) and ``omega_r`` (rad/s),
    the box itself, and real sample points with their float ``K``, ``wr``."""

    K: Enclosure
    omega_r: Enclosure
    box: dict[str, Interval]
    points: dict[str, np.ndarray]
    K_points: np.ndarray
    wr_points: np.ndarray
    #: ``(a, enclosure of K wr^a)`` for the further reductions (method step 2):
    #: ``a = 2`` is the high-frequency gain and the initial curvature of the step
    #: response, ``a = 1`` sits between it and ``K`` (the rising edge)
    reductions: tuple[tuple[int, Enclosure], ...] = ()


def _modal_box(box: Mapping[str, Any]) -> dict[str, Interval]:
    """The box with ``zeta`` checked (> 0) and the entries the first mode reads."""
    b = as_box(box)
    if "zeta" not in b:
        raise KeyError("the box has no 'zeta' (damping ratio of the first mode)")
    dynamics.regime(b["zeta"])
    return b


def modal_enclosure(box: Mapping[str, Any] | Any, samples: int = 4096, seed: int = 0) -> ModalEnclosure:
    """Bound ``K`` and ``omega_r`` over ``box`` and draw the real points used for the
    attained values (corner-biased: each coordinate at an end with probability 0.8)."""
    b = _modal_box(box)
    modal = {k: v for k, v in b.items() if k not in _NOT_MODAL}
    K_enc = bound(model.QUANTITIES["K"].func, modal)
    wr_enc = bound(model.QUANTITIES["omega_r"].func, modal)
    names = [n for n in modal if float(modal[n].hi) > float(modal[n].lo)]
    rng = np.random.default_rng(seed)
    pts: dict[str, np.ndarray] = {}
    for n in names:
        lo, hi = _inside_bounds(modal[n])
        u = rng.random(samples)
        pick = rng.random(samples)
        x = np.where(pick < 0.4, lo, np.where(pick < 0.8, hi, lo + u * (hi - lo)))
        for j, arg in enumerate((K_enc.argmin, K_enc.argmax, wr_enc.argmin, wr_enc.argmax)):
            x[j] = arg.get(n, x[j])
        pts[n] = np.clip(x, lo, hi)
    const = {n: float(modal[n].mid()) for n in modal if n not in names}
    p = {**const, **pts}
    K_pts = np.asarray(model.QUANTITIES["K"].func(p), dtype=float) * np.ones(samples)
    wr_pts = np.asarray(model.QUANTITIES["omega_r"].func(p), dtype=float) * np.ones(samples)
    reductions = tuple((a, bound(_gain_times_wr_power(a), modal)) for a in REDUCTION_POWERS)
    return ModalEnclosure(K_enc, wr_enc, b, pts, K_pts, wr_pts, reductions)


#: Cells whose ratio outer/inner exceeds this after the reduced bound are re-bounded on
#: the full box (method step 4), within :data:`REFINE_TIME` seconds per tube.
REFINE_ABOVE = 1.015
REFINE_TIME = 20.0


#: The powers ``a`` of the reductions ``(K wr^a, wr)`` bounded beside ``(K, wr)``.
REDUCTION_POWERS = (1, 2)


def _gain_times_wr_power(a: int) -> Callable[[Mapping[str, Any]], Any]:
    def g(p: Mapping[str, Any]) -> Any:
        """``K wr^a`` (m/V (rad/s)^a), one expression so that the engine sees the cancellations."""
        return model.QUANTITIES["K"].func(p) * model.QUANTITIES["omega_r"].func(p) ** a

    return g


def _inside_bounds(iv: Interval) -> tuple[float, float]:
    """Float ends of the box shrunk by one float: inside the exact (decimal) box."""
    lo, hi = float(iv.lo), float(iv.hi)
    if hi > lo:
        a, b = math.nextafter(lo, math.inf), math.nextafter(hi, -math.inf)
        return (a, b) if a <= b else (0.5 * lo + 0.5 * hi,) * 2
    return lo, hi


def _real_point(me: ModalEnclosure, i: int) -> dict[str, Any]:
    """Sample point ``i`` as a parameter mapping of scalar Intervals (exact floats)."""
    p: dict[str, Any] = {n: v for n, v in me.box.items()}
    for n, x in me.points.items():
        p[n] = Interval(float(x[i]))
    return p


# --------------------------------------------------------------------------- reduced tubes
def _reduced_tube(
    name: str,
    unit: str,
    shape: Callable[[Mapping[str, Any]], Any],
    me: ModalEnclosure,
    cell_name: str,
    cells: Interval,
    fixed: Mapping[str, Any],
    ratio_goal: float,
    max_iter: int,
    neighbours: int = 24,
    reads_gain: bool = True,
    full: str | None = None,
    refine_above: float = REFINE_ABOVE,
    refine_time: float = REFINE_TIME,
) -> Tube:
    """The tube of ``shape(q)`` over the reduced boxes ``{K, wr, zeta, cell_name: cell}``
    (method step 2), attained values from real points (step 3); cells whose ratio stays
    above ``refine_above`` re-bounded on the full box by ``model.QUANTITIES[full]``
    (step 4, at most ``refine_time`` s, loosest cells first)."""
    start = time.perf_counter()
    n = int(cells.lo.size)
    base = {"K": me.K.outer, "wr": me.omega_r.outer, "zeta": me.box["zeta"], **fixed}
    boxes = [base | {cell_name: cells[k]} for k in range(n)]
    encs = bound_many(
        shape,
        boxes,
        wrt=["K", "wr", "zeta", cell_name],
        ratio_goal=ratio_goal,
        max_iter=max_iter,
        local=False,
        samples=16,
        batch=8,
    )
    o_lo = np.array([float(e.outer.lo) for e in encs])
    o_hi = np.array([float(e.outer.hi) for e in encs])
    for a, g_enc in me.reductions if reads_gain else ():
        # a further reduction: (g = K wr^a, wr) instead of (K, wr), K = g/wr^a. Every real
        # point has (g(p), wr(p)) in [g] x [wr] too, so this is another valid outer bound
        # and the intersection of valid bounds is valid. (K, wr) is tight where the
        # response reads K (low frequency, late times), (K wr^2, wr) where it reads
        # K wr^2 (high frequency, the start of a step), K wr on the rising edge.
        def alt(q: Mapping[str, Any], a: int = a) -> Any:
            return shape({**q, "K": q["g"] / q["wr"] ** a})

        alt_boxes = [{**{k: v for k, v in b.items() if k != "K"}, "g": g_enc.outer} for b in boxes]
        encs2 = bound_many(
            alt,
            alt_boxes,
            wrt=["g", "wr", "zeta", cell_name],
            ratio_goal=ratio_goal,
            max_iter=max_iter,
            local=False,
            samples=16,
            batch=8,
        )
        o_lo = np.maximum(o_lo, np.array([float(e.outer.lo) for e in encs2]))
        o_hi = np.minimum(o_hi, np.array([float(e.outer.hi) for e in encs2]))
    # ---- step 3: extremal candidates by a zooming float grid of the reduced box, then
    # moved to real points (floats only choose points; values come from step 4) -------
    order = np.argsort(me.wr_points)
    wr_sorted = me.wr_points[order]
    best_lo = np.full(n, np.inf)  # attained min: the least upper end of point enclosures
    best_hi = np.full(n, -np.inf)
    consts = {k: float(v.mid()) for k, v in fixed.items()}
    z_lo, z_hi = _inside_bounds(me.box["zeta"])
    w_lo, w_hi = float(me.wr_points.min()), float(me.wr_points.max())
    x_lo, x_hi = cells.lo.astype(float), cells.hi.astype(float)
    for side in (+1, -1):
        wr_star, zeta, x = _grid_search(shape, side, me, consts, cell_name, (w_lo, w_hi), (z_lo, z_hi), (x_lo, x_hi))
        # the nearest neighbours in wr of the grid optimum, and the best of every sample
        # at the optimum's (zeta, x) (evaluated in chunks of cells)
        pos = np.searchsorted(wr_sorted, wr_star)
        idx = np.clip(pos[:, None] + np.arange(-neighbours // 2, neighbours // 2)[None, :], 0, wr_sorted.size - 1)
        cand = np.concatenate([order[idx], _best_samples(shape, side, me, consts, cell_name, zeta, x)[:, None]], 1)
        q = {"K": me.K_points[cand], "wr": me.wr_points[cand], "zeta": zeta[:, None], cell_name: x[:, None], **consts}
        with np.errstate(all="ignore"):
            vals = np.asarray(shape(q), dtype=float) * side
        pick = cand[np.arange(n), np.nanargmax(np.where(np.isfinite(vals), vals, -np.inf), axis=1)]
        # the real point's wr differs from wr*: re-optimise zeta and the cell coordinate,
        # then descend coordinate-wise in the real parameters (each on a grid of its range)
        zeta, x = _refine_at_points(
            shape, side, me.K_points[pick], me.wr_points[pick], consts, cell_name, (z_lo, z_hi), (x_lo, x_hi), zeta, x
        )
        pts = {name: xs[pick].copy() for name, xs in me.points.items()}
        pts, zeta, x = _descend(shape, side, me, pts, consts, cell_name, (z_lo, z_hi), (x_lo, x_hi), zeta, x)
        pts, zeta, x = _polish(shape, side, me, pts, consts, cell_name, (z_lo, z_hi), (x_lo, x_hi), zeta, x)
        # rigorous re-evaluation at the chosen real points, all cells in one call
        real: dict[str, Any] = dict(me.box)
        real.update({name: Interval(xs) for name, xs in pts.items()})
        modal = {k: v for k, v in real.items() if k not in _NOT_MODAL}
        q_iv = {
            "K": model.QUANTITIES["K"].func(modal),
            "wr": model.QUANTITIES["omega_r"].func(modal),
            "zeta": Interval(zeta),
            cell_name: Interval(x),
            **dict(fixed),
        }
        v = shape(q_iv)
        if side > 0:
            best_hi = np.maximum(best_hi, v.lo)
        else:
            best_lo = np.minimum(best_lo, v.hi)
    # a cell thinner than the rounding: report a point of the codomain as attained
    thin = best_lo > best_hi
    best_lo = np.where(thin, np.clip(best_hi, o_lo, o_hi), best_lo)
    best_hi = np.where(thin, best_lo, best_hi)
    if full is not None:
        o_lo, o_hi, best_lo, best_hi = _refine_full(
            full, me, cell_name, cells, fixed, (o_lo, o_hi, best_lo, best_hi), refine_above, refine_time
        )
    if np.any(best_lo < o_lo) or np.any(best_hi > o_hi):
        raise RuntimeError("internal soundness check failed: an attained value lies outside the tube; please report")
    return Tube(
        name,
        unit,
        cells,
        Interval(o_lo, o_hi),
        Interval(best_lo, best_hi),
        time.perf_counter() - start,
    )


def _refine_full(
    full: str,
    me: ModalEnclosure,
    cell_name: str,
    cells: Interval,
    fixed: Mapping[str, Any],
    bounds: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
    refine_above: float,
    refine_time: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Method step 4: the loose cells re-bounded by the bound engine over the *full* box
    (every real parameter, ``zeta``, the drive and the cell), where ``K`` and ``wr`` keep
    their shared dependence on ``L`` and the thicknesses that the reduced boxes lose.

    Sound: the engine's outer bound encloses the same quantity over the same set, so the
    intersection with the reduced bound is again an enclosure; its inner values are
    attained by real points (re-evaluated in interval arithmetic by the engine), and the
    quantity is continuous on the connected box x cell, so the hull of two attained
    ranges is attained too."""
    o_lo, o_hi, i_lo, i_hi = (np.array(a, dtype=float) for a in bounds)
    ratios = np.array([_ratio(*v) for v in zip(o_lo, o_hi, i_lo, i_hi, strict=True)])
    loose = np.flatnonzero(ratios > refine_above)
    if loose.size == 0:
        return o_lo, o_hi, i_lo, i_hi
    loose = loose[np.argsort(ratios[loose])[::-1]]
    func = model.QUANTITIES[full].func
    base = {**me.box, **dict(fixed)}
    start = time.perf_counter()
    for a in range(0, loose.size, 16):
        left = refine_time - (time.perf_counter() - start)
        if left <= 0:
            break
        group = loose[a : a + 16]
        encs = bound_many(
            func,
            [base | {cell_name: cells[int(k)]} for k in group],
            ratio_goal=1.01,
            max_iter=20,
            max_time=left,
            samples=32,
            batch=16,
            # the engine's local search costs 10x the time for the same ratios here
            # (measured: 218 loose step cells, 80 s against 7 s, worst 1.0552 / 1.0555)
            local=False,
        )
        for k, e in zip(group, encs, strict=True):
            o_lo[k] = max(o_lo[k], float(e.outer.lo))
            o_hi[k] = min(o_hi[k], float(e.outer.hi))
            i_lo[k] = min(i_lo[k], float(e.inner.lo))
            i_hi[k] = max(i_hi[k], float(e.inner.hi))
    return o_lo, o_hi, i_lo, i_hi


def _grid_search(
    shape: Callable[[Mapping[str, Any]], Any],
    side: int,
    me: ModalEnclosure,
    consts: Mapping[str, float],
    cell_name: str,
    wr_range: tuple[float, float],
    z_range: tuple[float, float],
    x_range: tuple[np.ndarray, np.ndarray],
    points: int = 9,
    rounds: int = 4,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(wr, zeta, x)`` per cell maximising ``side*shape`` on a float grid (``K`` at its
    largest real sample on the maximising side), zoomed ``rounds`` times around the best."""
    n = x_range[0].size
    K_ext = float(me.K_points.max()) if side > 0 else float(me.K_points.min())
    lo = [np.full(n, wr_range[0]), np.full(n, z_range[0]), x_range[0].copy()]
    hi = [np.full(n, wr_range[1]), np.full(n, z_range[1]), x_range[1].copy()]
    full = [(lo[d].copy(), hi[d].copy()) for d in range(3)]
    g = np.linspace(0.0, 1.0, points)
    best = [0.5 * (lo[d] + hi[d]) for d in range(3)]
    for _ in range(rounds):
        axes = [lo[d][:, None] + g[None, :] * (hi[d] - lo[d])[:, None] for d in range(3)]  # (n, points)
        W = axes[0][:, :, None, None]
        Z = axes[1][:, None, :, None]
        X = axes[2][:, None, None, :]
        for K_try in {K_ext, float(me.K_points.max()), float(me.K_points.min())}:
            q = {"K": K_try, "wr": W, "zeta": Z, cell_name: X, **consts}
            with np.errstate(all="ignore"):
                v = np.asarray(shape(q), dtype=float) * side
            v = np.broadcast_to(np.where(np.isfinite(v), v, -np.inf), (n, points, points, points)).reshape(n, -1)
            arg = np.argmax(v, axis=1)
            i, j, k = np.unravel_index(arg, (points, points, points))
            cand = [axes[0][np.arange(n), i], axes[1][np.arange(n), j], axes[2][np.arange(n), k]]
            if K_try == K_ext:
                best = cand
        for d in range(3):
            step = (hi[d] - lo[d]) / (points - 1)
            lo[d] = np.maximum(best[d] - 2 * step, full[d][0])
            hi[d] = np.minimum(best[d] + 2 * step, full[d][1])
    return best[0], best[1], best[2]


def _refine_at_points(
    shape: Callable[[Mapping[str, Any]], Any],
    side: int,
    K: np.ndarray,
    wr: np.ndarray,
    consts: Mapping[str, float],
    cell_name: str,
    z_range: tuple[float, float],
    x_range: tuple[np.ndarray, np.ndarray],
    zeta: np.ndarray,
    x: np.ndarray,
    points: int = 9,
    rounds: int = 4,
) -> tuple[np.ndarray, np.ndarray]:
    """``(zeta, x)`` per cell maximising ``side*shape`` at fixed real ``(K, wr)``, zoomed."""
    n = K.size
    lo = [np.full(n, z_range[0]), x_range[0].copy()]
    hi = [np.full(n, z_range[1]), x_range[1].copy()]
    full = [(lo[d].copy(), hi[d].copy()) for d in range(2)]
    g = np.linspace(0.0, 1.0, points)
    best = [zeta, x]
    for _ in range(rounds):
        axes = [lo[d][:, None] + g[None, :] * (hi[d] - lo[d])[:, None] for d in range(2)]
        axes = [np.concatenate([axes[d], best[d][:, None]], axis=1) for d in range(2)]  # keep the incumbent
        m = points + 1
        q = {
            "K": K[:, None, None],
            "wr": wr[:, None, None],
            "zeta": axes[0][:, :, None],
            cell_name: axes[1][:, None, :],
            **consts,
        }
        with np.errstate(all="ignore"):
            v = np.asarray(shape(q), dtype=float) * side
        v = np.broadcast_to(np.where(np.isfinite(v), v, -np.inf), (n, m, m)).reshape(n, -1)
        i, j = np.unravel_index(np.argmax(v, axis=1), (m, m))
        best = [axes[0][np.arange(n), i], axes[1][np.arange(n), j]]
        for d in range(2):
            step = (hi[d] - lo[d]) / (points - 1)
            lo[d] = np.maximum(best[d] - 2 * step, full[d][0])
            hi[d] = np.minimum(best[d] + 2 * step, full[d][1])
    return best[0], best[1]


def _best_samples(
    shape: Callable[[Mapping[str, Any]], Any],
    side: int,
    me: ModalEnclosure,
    consts: Mapping[str, float],
    cell_name: str,
    zeta: np.ndarray,
    x: np.ndarray,
    chunk: int = 64,
) -> np.ndarray:
    """Per cell, the index of the sample point maximising ``side*shape`` at ``(zeta, x)``."""
    out = np.empty(x.size, dtype=int)
    for a in range(0, x.size, chunk):
        sl = slice(a, a + chunk)
        q = {"K": me.K_points[None, :], "wr": me.wr_points[None, :], "zeta": zeta[sl, None], cell_name: x[sl, None]}
        with np.errstate(all="ignore"):
            v = np.asarray(shape({**q, **consts}), dtype=float) * side
        out[sl] = np.argmax(np.where(np.isfinite(v), v, -np.inf), axis=1)
    return out


def _modal_floats(me: ModalEnclosure, pts: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Float ``K`` (m/V) and ``wr`` (rad/s) at real points (floats: used to choose points only)."""
    n = next(iter(pts.values())).size
    p: dict[str, Any] = {k: float(v.mid()) for k, v in me.box.items() if k not in _NOT_MODAL}
    p.update(pts)
    with np.errstate(all="ignore"):
        K = np.asarray(model.QUANTITIES["K"].func(p), dtype=float) * np.ones(n)
        wr = np.asarray(model.QUANTITIES["omega_r"].func(p), dtype=float) * np.ones(n)
    return K, wr


def _descend(
    shape: Callable[[Mapping[str, Any]], Any],
    side: int,
    me: ModalEnclosure,
    pts: dict[str, np.ndarray],
    consts: Mapping[str, float],
    cell_name: str,
    z_range: tuple[float, float],
    x_range: tuple[np.ndarray, np.ndarray],
    zeta: np.ndarray,
    x: np.ndarray,
    sweeps: int = 3,
    grid: int = 9,
) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """Coordinate descent of ``side*shape`` over the real points ``pts`` (one per cell):
    each modal parameter in turn tried on ``grid`` values of its range (ends included),
    the best kept; then ``zeta`` and the cell coordinate re-optimised. Floats only choose
    points: every point stays inside the real box (its ends shrunk by one float)."""
    n = x.size
    rows = np.arange(n)

    def value(p: Mapping[str, np.ndarray], z: np.ndarray, xx: np.ndarray) -> np.ndarray:
        K, wr = _modal_floats(me, p)
        with np.errstate(all="ignore"):
            v = np.asarray(shape({"K": K, "wr": wr, "zeta": z, cell_name: xx, **consts}), dtype=float) * side
        return np.where(np.isfinite(v), v, -np.inf)

    best = value(pts, zeta, x)
    g = np.linspace(0.0, 1.0, grid)
    for _ in range(sweeps):
        for name in pts:
            lo, hi = _inside_bounds(me.box[name])
            trial_vals = []
            for gk in g:
                trial = dict(pts)
                trial[name] = np.full(n, lo + gk * (hi - lo) if gk < 1 else hi)
                trial_vals.append(value(trial, zeta, x))
            tv = np.stack(trial_vals, axis=1)
            j = np.argmax(tv, axis=1)
            better = tv[rows, j] > best
            new = np.where(j == grid - 1, hi, lo + g[j] * (hi - lo))
            pts[name] = np.where(better, np.clip(new, lo, hi), pts[name])
            best = np.maximum(best, tv[rows, j])
        K, wr = _modal_floats(me, pts)
        zeta, x = _refine_at_points(shape, side, K, wr, consts, cell_name, z_range, x_range, zeta, x)
        best = value(pts, zeta, x)
    return pts, zeta, x


def _polish(
    shape: Callable[[Mapping[str, Any]], Any],
    side: int,
    me: ModalEnclosure,
    pts: dict[str, np.ndarray],
    consts: Mapping[str, float],
    cell_name: str,
    z_range: tuple[float, float],
    x_range: tuple[np.ndarray, np.ndarray],
    zeta: np.ndarray,
    x: np.ndarray,
    iterations: int = 40,
) -> tuple[dict[str, np.ndarray], np.ndarray, np.ndarray]:
    """Projected gradient ascent of ``side*shape`` in every real parameter, ``zeta`` and
    the cell coordinate at once, all cells vectorised (the coordinate descent cannot
    follow a ridge where two parameters trade off, e.g. ``L`` against a thickness at
    fixed ``wr``). Coordinates scaled to ``[0, 1]``; forward differences; per-cell step
    grown on success, halved on failure, so a cell never gets worse. Floats only choose
    points: each coordinate is clipped into the real box (its ends shrunk by one float)."""
    names = list(pts)
    ranges = [_inside_bounds(me.box[nm]) for nm in names] + [z_range]
    lo = np.array([r[0] for r in ranges])[None, :] * np.ones((x.size, 1))
    hi = np.array([r[1] for r in ranges])[None, :] * np.ones((x.size, 1))
    lo = np.column_stack([lo, x_range[0]])
    hi = np.column_stack([hi, x_range[1]])
    span = np.where(hi > lo, hi - lo, 0.0)
    safe = np.where(span > 0, span, 1.0)
    u = np.column_stack([*(pts[nm] for nm in names), zeta, x])
    u = np.clip((u - lo) / safe, 0.0, 1.0)

    def value(uu: np.ndarray) -> np.ndarray:
        xx = np.clip(lo + uu * span, lo, hi)
        p = {nm: xx[:, j] for j, nm in enumerate(names)}
        K, wr = _modal_floats(me, p)
        with np.errstate(all="ignore"):
            v = shape({"K": K, "wr": wr, "zeta": xx[:, -2], cell_name: xx[:, -1], **consts})
            v = np.asarray(v, dtype=float) * side
        return np.where(np.isfinite(v), v, -np.inf)

    best = value(u)
    step = np.full(x.size, 0.05)
    h = 1e-6
    for _ in range(iterations):
        grad = np.empty_like(u)
        for j in range(u.shape[1]):
            e = u.copy()
            # step inward at the upper end, so the difference stays inside [0, 1]
            dj = np.where(u[:, j] + h <= 1.0, h, -h)
            e[:, j] += dj
            grad[:, j] = (value(e) - best) / dj
        grad = np.where(np.isfinite(grad) & (span > 0), grad, 0.0)
        # no push through an active bound
        grad = np.where(((u <= 0.0) & (grad < 0)) | ((u >= 1.0) & (grad > 0)), 0.0, grad)
        norm = np.linalg.norm(grad, axis=1)
        d = grad / np.where(norm > 0, norm, 1.0)[:, None]
        trial = np.clip(u + step[:, None] * d, 0.0, 1.0)
        tv = value(trial)
        ok = tv > best
        u = np.where(ok[:, None], trial, u)
        best = np.where(ok, tv, best)
        step = np.where(ok, np.minimum(step * 1.5, 0.5), step * 0.5)
    xx = np.clip(lo + u * span, lo, hi)
    return {nm: xx[:, j] for j, nm in enumerate(names)}, xx[:, -2], xx[:, -1]


def _real_points(me: ModalEnclosure, idx: np.ndarray) -> dict[str, Any]:
    """The sample points ``idx`` as one parameter mapping of Interval arrays."""
    p: dict[str, Any] = dict(me.box)
    for n, x in me.points.items():
        p[n] = Interval(x[idx])
    return p


def _step_shape(q: Mapping[str, Any]) -> Any:
    return dynamics.step_response(q["K"], q["wr"], q["zeta"], q["u"], q["t"])


def step_tube(
    box: Mapping[str, Any] | Any,
    duration: float,
    cells: int = 1000,
    amplitude: str | float = "100",
    ratio_goal: float = 1.005,
    max_iter: int = 12,
    modal: ModalEnclosure | None = None,
    refine_above: float = REFINE_ABOVE,
    refine_time: float = REFINE_TIME,
) -> Tube:
    """Tube of the tip deflection ``y(t)`` (m) after a step of ``amplitude`` V at ``t = 0``,
    over ``[0, duration]`` (s) in ``cells`` equal time cells and the whole ``box``; cells
    looser than ``refine_above`` re-bounded on the full box within ``refine_time`` s."""
    t = time_cells(duration, cells)
    me = modal if modal is not None else modal_enclosure(box)
    u = amplitude if isinstance(amplitude, Interval) else interval(amplitude)
    return _reduced_tube(
        "y_step",
        "m",
        _step_shape,
        me,
        "t",
        t,
        {"u": u},
        ratio_goal,
        max_iter,
        full="y_step",
        refine_above=refine_above,
        refine_time=refine_time,
    )


def _gain_db_shape(q: Mapping[str, Any]) -> Any:
    w = 2 * numeric.constant("pi", q["f"]) * q["f"]
    return dynamics.gain_db(q["K"], q["wr"], q["zeta"], w)


def _phase_shape(q: Mapping[str, Any]) -> Any:
    w = 2 * numeric.constant("pi", q["f"]) * q["f"]
    return dynamics.phase(q["wr"], q["zeta"], w)


def frequency_envelope(
    box: Mapping[str, Any] | Any,
    f_lo: float,
    f_hi: float,
    cells: int = 500,
    ratio_goal: float = 1.005,
    max_iter: int = 12,
    modal: ModalEnclosure | None = None,
    refine_above: float = REFINE_ABOVE,
    refine_time: float = REFINE_TIME,
) -> tuple[Tube, Tube]:
    """Envelopes of ``|G(j 2 pi f)|`` (dB re 1 um/V) and of its phase (rad) over
    ``[f_lo, f_hi]`` (Hz) in ``cells`` log-equal frequency cells and the whole ``box``;
    ``|G|`` cells looser than ``refine_above`` re-bounded on the full box within
    ``refine_time`` s (the phase reads no gain: no decoupling to undo)."""
    f = frequency_cells(f_lo, f_hi, cells)
    me = modal if modal is not None else modal_enclosure(box)
    gain = _reduced_tube(
        "G_db",
        "dB",
        _gain_db_shape,
        me,
        "f",
        f,
        {},
        ratio_goal,
        max_iter,
        full="G_db",
        refine_above=refine_above,
        refine_time=refine_time,
    )
    phase = _reduced_tube("G_phase", "rad", _phase_shape, me, "f", f, {}, ratio_goal, max_iter, reads_gain=False)
    return gain, phase


# --------------------------------------------------------------------------- full-box tubes
def quantity_tube(
    name: str,
    box: Mapping[str, Any] | Any,
    duration: float,
    cells: int = 100,
    ratio_goal: float = 1.005,
    max_iter: int = 20,
) -> Tube:
    """Tube of ``model.QUANTITIES[name]`` with ``t`` in each of ``cells`` cells of
    ``[0, duration]`` (s), over the whole ``box``: the bound engine on every parameter."""
    q = model.QUANTITIES[name]
    start = time.perf_counter()
    t = time_cells(duration, cells)
    b = as_box(box)
    if "zeta" in b:
        dynamics.regime(b["zeta"])
    boxes = [b | {"t": t[k]} for k in range(int(t.lo.size))]
    encs = bound_many(q.func, boxes, ratio_goal=ratio_goal, max_iter=max_iter, samples=64, batch=16)
    return Tube(
        name,
        q.unit,
        t,
        Interval(np.array([float(e.outer.lo) for e in encs]), np.array([float(e.outer.hi) for e in encs])),
        Interval(np.array([float(e.inner.lo) for e in encs]), np.array([float(e.inner.hi) for e in encs])),
        time.perf_counter() - start,
    )


# --------------------------------------------------------------------------- the command
#: Modal quantities printed by ``robustpiezo dynamics``: (name, display unit).
MODAL_TABLE: tuple[tuple[str, str], ...] = (
    ("K", "µm/V"),
    ("f_r", "Hz"),
    ("f_d", "Hz"),
    ("t_s", "ms"),
    ("f_peak", "Hz"),
    ("G_peak", "µm/V"),
    ("f_bw", "Hz"),
)


@dataclass(frozen=True)
class DynamicsSettings:
    """``[dynamics]`` table: step amplitude (V), periods of the first mode and time cells
    of the step tube, decades each side of the resonance and frequency cells of the Bode
    envelope."""

    amplitude: str = "100"
    periods: float = 20.0
    time_cells: int = 1000
    decades: float = 1.0
    frequency_cells: int = 500
    #: the Sec. 4.2 drive (amplitude V sine at 1 Hz): duration (s) and time cells of the
    #: uo and observer-error tubes (0 cells: not computed)
    sine_duration: float = 1.0
    sine_cells: int = 10

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> DynamicsSettings:
        known = {"amplitude", "periods", "time_cells", "decades", "frequency_cells", "sine_duration", "sine_cells"}
        extra = set(data) - known
        if extra:
            raise InputError("dynamics", sorted(extra), "", f"unknown key(s); known: {sorted(known)}")
        s = cls(**{k: data[k] for k in known if k in data})
        for name, unit in (("periods", "periods of the first mode"), ("decades", "decades"), ("sine_duration", "s")):
            v = getattr(s, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise InputError(f"dynamics.{name}", v, unit, "must be a finite number > 0")
        if isinstance(s.sine_cells, bool) or not isinstance(s.sine_cells, int) or s.sine_cells < 0:
            raise InputError("dynamics.sine_cells", s.sine_cells, "time cells", "must be a whole number >= 0")
        return cls(
            str(s.amplitude),
            float(s.periods),
            s.time_cells,
            float(s.decades),
            s.frequency_cells,
            float(s.sine_duration),
            s.sine_cells,
        )


@dataclass(frozen=True)
class DynamicsReport:
    """What ``robustpiezo dynamics`` computes: modal enclosures, the step tube, the Bode envelope."""

    modal: dict[str, Enclosure]
    step: Tube
    gain: Tube
    phase: Tube
    settings: DynamicsSettings
    #: ``uo_sine`` and ``yhat_error_sine`` tubes under the Sec. 4.2 drive (may be empty)
    sine: tuple[Tube, ...] = ()


def analyse(box: Mapping[str, Any], settings: DynamicsSettings) -> DynamicsReport:
    """Modal enclosures, step tube and Bode envelope over ``box``."""
    b = _modal_box(box)
    me = modal_enclosure(b)
    q = {
        name: bound(model.QUANTITIES[name].func, {k: v for k, v in b.items() if k in _reads(name)})
        for name, _ in MODAL_TABLE
    }
    wr = float(me.omega_r.outer.mid())
    step = step_tube(b, settings.periods * 2 * math.pi / wr, settings.time_cells, settings.amplitude, modal=me)
    f_r = wr / (2 * math.pi)
    span = 10.0**settings.decades
    gain, phase = frequency_envelope(b, f_r / span, f_r * span, settings.frequency_cells, modal=me)
    sine: tuple[Tube, ...] = ()
    if settings.sine_cells:
        drive = b | {"u": interval(settings.amplitude), "f": interval("1")}
        sine = tuple(
            quantity_tube(name, drive, settings.sine_duration, settings.sine_cells)
            for name in ("uo_sine", "yhat_error_sine")
        )
    return DynamicsReport(q, step, gain, phase, settings, sine)


def _reads(name: str) -> set[str]:
    """Parameters a modal quantity reads (zeta only when it enters)."""
    modal = {"L", "w", "hah", "hal", "hs", "d31a", "s11a", "rho_a", "d31s", "s11s", "rho_s"}
    return modal if name in ("K", "f_r") else modal | {"zeta"}


def summary_lines(report: DynamicsReport) -> list[str]:
    """The printed summary: every enclosure outward, every attained range inward
    (:mod:`robustpiezo.formatting`), ratios as plain numbers (no claim)."""
    from .formatting import format_enclosure, format_upper

    lines = [f"{'quantity':<8} {'unit':<5} {'attained (inner)':>26} {'guaranteed (outer)':>26}  ratio"]
    for name, unit in MODAL_TABLE:
        e = report.modal[name]
        lines.append(
            f"{name:<8} {unit:<5} {format_enclosure(e.inner, unit, kind='inner'):>26} "
            f"{format_enclosure(e.outer, unit, kind='outer'):>26}  {e.ratio:.5f}"
        )
    s = report.settings
    for tube, what, unit, cell_unit in (
        (report.step, f"step tube y(t), u = {s.amplitude} V step, {s.periods:g} periods", "µm", "ms"),
        (report.gain, f"|G| envelope, {s.decades:g} decade(s) each side of f_r", "dB", "Hz"),
        (report.phase, "phase envelope", "rad", "Hz"),
    ):
        r = tube.ratios
        k = tube.loosest()
        w = tube.widest()
        lines += [
            "",
            f"{what}: {len(tube)} cells in {tube.elapsed:.2f} s",
            f"  guaranteed {format_enclosure(tube.hull(), unit, kind='outer', with_unit=True)}; "
            f"attained {format_enclosure(tube.attained_hull(), unit, kind='inner', with_unit=True)}",
            f"  width ratio outer/inner per cell: worst {r.max():.4f}, median {np.median(r):.4f}; loosest cell "
            f"{format_enclosure(tube.domain[k], cell_unit, kind='outer', with_unit=True)}",
            f"  widest cell {format_enclosure(tube.domain[w], cell_unit, kind='outer', with_unit=True)}: "
            f"{format_enclosure(tube.codomain[w], unit, kind='outer', with_unit=True)}",
        ]
    worst = float(np.max(report.gain.codomain.hi))
    lines.append(f"  worst-case gain over the band <= {format_upper(worst, 'dB', digits=6)} dB re 1 µm/V")
    for tube, unit in zip(report.sine, ("V", "µm"), strict=False):
        r = tube.ratios
        lines += [
            "",
            f"{tube.quantity}(t) under u = {s.amplitude} V sin(2 pi 1 Hz t), t in [0, {s.sine_duration:g}] s: "
            f"{len(tube)} cells in {tube.elapsed:.2f} s (every parameter of the box)",
            f"  guaranteed {format_enclosure(tube.hull(), unit, kind='outer', with_unit=True)}; "
            f"attained {format_enclosure(tube.attained_hull(), unit, kind='inner', with_unit=True)}; "
            f"ratio worst {r.max():.4f}, median {np.median(r):.4f}",
        ]
    return lines


# --------------------------------------------------------------------------- the JSON result
#: The enclosures over the declared box that the first-mode tube claims are ``given``
#: (their reduced boxes, method step 2); each is a claim of its own.
GIVEN = ("K", "omega_r", "K_omega_r", "K_omega_r2")


def _tube_fixed(name: str, settings: DynamicsSettings) -> dict[str, Any]:
    """The drive values a tube's cells share (the claim's box besides the cell)."""
    if name == "y_step":
        return {"u": interval(settings.amplitude)}
    if name in ("uo_sine", "yhat_error_sine"):
        return {"u": interval(settings.amplitude), "f": interval("1")}
    return {}


def result(report: DynamicsReport, box: Mapping[str, Any], uncertain: Sequence[str]) -> dict:
    """The re-checkable JSON envelope (:mod:`robustpiezo.results`): the payload holds the
    modal enclosures, the enclosures of ``K``, ``omega_r``, ``K omega_r``, ``K omega_r^2``
    over the box (:data:`GIVEN`) and every cell of every tube; the claims are
    :func:`dynamics_claims` of that payload (every modal enclosure, every given
    enclosure, one claim per tube for the outer bound of every cell)."""
    from . import results

    b = as_box(box)
    modal_box = {k: v for k, v in b.items() if k not in _NOT_MODAL}
    given = {name: bound(model.QUANTITIES[name].func, modal_box).outer for name in GIVEN}
    tubes: dict[str, Any] = {}
    for tube in (report.step, report.gain, report.phase, *report.sine):
        tubes[tube.quantity] = {
            "unit": tube.unit,
            "coordinate": "f" if tube.quantity.startswith("G_") else "t",
            "cells": np.column_stack([tube.domain.lo, tube.domain.hi]),
            "outer": np.column_stack([tube.codomain.lo, tube.codomain.hi]),
            "inner": np.column_stack([tube.attained.lo, tube.attained.hi]),
            "elapsed_s": tube.elapsed,
        }
    payload = results.jsonable(
        {
            "settings": dict(report.settings.__dict__),
            "uncertain": sorted(set(uncertain)),
            "modal": {
                name: {"unit": model.QUANTITIES[name].unit, "outer": e.outer, "inner": e.inner}
                for name, e in report.modal.items()
            },
            "given": given,
            "tubes": tubes,
        },
        "payload",
    )
    return results.make_result(
        "dynamics",
        parameters={k: float(v.mid()) for k, v in b.items()},
        tolerances={k: v for k, v in b.items() if k in set(uncertain)},
        resolution={"time_cells": report.settings.time_cells, "frequency_cells": report.settings.frequency_cells},
        box=b,
        claims=dynamics_claims(payload),
        payload=payload,
    )


def dynamics_claims(payload: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The claims (stored form) a dynamics payload needs: each modal enclosure and each
    given enclosure over the declared box, and for each tube one claim whose rows are its
    cells and whose per-row targets are the cells' outer bounds (``rows.within``), given
    the enclosures of :data:`GIVEN` when the quantity is a first-mode form
    (``model.MODAL_FORMS``). Used by the writer and by :func:`dynamics_coverage`."""
    from . import results

    settings = DynamicsSettings.from_mapping(payload["settings"])
    claims: list[dict[str, Any]] = [
        {"label": f"{name} enclosure", "quantity": name, "within": e["outer"]} for name, e in payload["modal"].items()
    ]
    given = payload["given"]
    claims += [
        {"label": f"{name} over the box (given to the tube claims)", "quantity": name, "within": given[name]}
        for name in GIVEN
    ]
    for name, tube in payload["tubes"].items():
        outer = tube["outer"]
        claim: dict[str, Any] = {
            "label": f"{name} tube: the outer bound of each of its {len(outer)} cells",
            "quantity": name,
            "box": _tube_fixed(name, settings),
            "rows": {
                "payload": f"tubes.{name}.cells",
                "columns": [tube["coordinate"]],
                "within": f"tubes.{name}.outer",
            },
            "within": [min(float(a) for a, _ in outer), max(float(b) for _, b in outer)],
        }
        if name in model.MODAL_FORMS:
            claim["given"] = {k: given[k] for k in GIVEN}
        claims.append(claim)
    return [results.encode_claim(c, f"claims[{i}]") for i, c in enumerate(claims)]


def dynamics_coverage(env: Any) -> Any:
    """What a dynamics payload asserts, for ``verify`` (:class:`robustpiezo.results.Coverage`).

    Required: :func:`dynamics_claims` (every modal enclosure, every given enclosure, every
    cell's outer bound of every tube). Checked: the tubes are those the settings ask for,
    with the settings' numbers of cells, tiling their range without a gap (time tubes
    from 0); every attained range lies in its guaranteed one; the uncertain parameters
    listed are the declared tolerances. Informative: the attained (inner) ranges (values
    at points the analysis found, not re-proved), the run times.
    """
    from .results import Coverage, ResultError

    cov = Coverage()
    p, where = env.payload, f"{env.where}.payload"
    try:
        settings = DynamicsSettings.from_mapping(p["settings"])
        cov.required = dynamics_claims(p)
        tubes, modal = p["tubes"], p["modal"]
        arrays = {
            name: {
                key: np.asarray(tube[key], dtype=float).reshape(len(tube[key]), 2)
                for key in ("cells", "outer", "inner")
            }
            for name, tube in tubes.items()
        }
        inner_modal = {name: (float(e["inner"][0]), float(e["inner"][1])) for name, e in modal.items()}
        outer_modal = {name: (float(e["outer"][0]), float(e["outer"][1])) for name, e in modal.items()}
    except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
        if isinstance(exc, ResultError):
            raise
        raise ResultError(f"{where}: not a dynamics payload: {exc!r}") from None
    if sorted(modal) != sorted(n for n, _ in MODAL_TABLE):
        cov.problems.append(f"payload.modal names {sorted(modal)}, expected {[n for n, _ in MODAL_TABLE]}")
    want = {"y_step": settings.time_cells, "G_db": settings.frequency_cells, "G_phase": settings.frequency_cells}
    if settings.sine_cells:
        want.update({"uo_sine": settings.sine_cells, "yhat_error_sine": settings.sine_cells})
    if sorted(tubes) != sorted(want):
        cov.problems.append(f"payload.tubes names {sorted(tubes)}, the settings give {sorted(want)}")
    if p.get("uncertain") != sorted(env.tolerances):
        cov.problems.append(
            f"payload.uncertain = {p.get('uncertain')!r}, the declared tolerances {sorted(env.tolerances)}"
        )
    for name, (lo, hi) in inner_modal.items():
        if not outer_modal[name][0] <= lo <= hi <= outer_modal[name][1]:
            cov.problems.append(f"payload.modal.{name}: the attained range is not inside the guaranteed one")
    for name, a in arrays.items():
        cells, outer, inner = a["cells"], a["outer"], a["inner"]
        if name in want and cells.shape[0] != want[name]:
            cov.problems.append(f"payload.tubes.{name}: {cells.shape[0]} cells, the settings give {want[name]}")
        if not (cells.shape == outer.shape == inner.shape) or not cells.shape[0]:
            cov.problems.append(f"payload.tubes.{name}: cells, outer and inner differ in length")
            continue
        gap = (cells[:, 0] >= cells[:, 1]).any() or (cells[1:, 0] != cells[:-1, 1]).any()
        start = cells[0, 0] == 0.0 if tubes[name]["coordinate"] == "t" else cells[0, 0] > 0.0
        if gap or not start:
            cov.problems.append(f"payload.tubes.{name}: the cells do not tile a range (from 0 for time) without a gap")
        if name in ("uo_sine", "yhat_error_sine") and cells[-1, 1] != settings.sine_duration:
            cov.problems.append(f"payload.tubes.{name}: the cells end at {cells[-1, 1]!r} s, not the sine_duration")
        if ((inner[:, 0] < outer[:, 0]) | (inner[:, 1] > outer[:, 1]) | (inner[:, 0] > inner[:, 1])).any():
            cov.problems.append(f"payload.tubes.{name}: an attained range is not inside the cell's guaranteed one")
    tube_text = ", ".join(
        f"{name} over {len(a['cells'])} cells of [{float(a['cells'][0, 0])!r}, {float(a['cells'][-1, 1])!r}] "
        f"{'Hz' if tubes[name]['coordinate'] == 'f' else 's'}"
        for name, a in arrays.items()
    )
    cov.statement.append(f"modal enclosures {', '.join(sorted(modal))}; the outer bound of every cell: {tube_text}")
    cov.informative.append("attained (inner) ranges of the modal quantities and of every cell; run times")
    return cov


def plot(report: DynamicsReport, path: str) -> Any:
    """Step tube and Bode band (outer rounded outward, attained band inside, nominal
    curve), written atomically as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .files import save_figure
    from .formatting import to_unit_float

    def down(x: np.ndarray, unit: str) -> np.ndarray:
        return np.array([to_unit_float(v, unit, rounding="down") for v in x])

    def up(x: np.ndarray, unit: str) -> np.ndarray:
        return np.array([to_unit_float(v, unit, rounding="up") for v in x])

    fig, axes = plt.subplots(3, 1, figsize=(7.0, 9.0))
    for ax, tube, unit, xscale, xlabel, log in (
        (axes[0], report.step, "µm", 1e3, "t (ms)", False),
        (axes[1], report.gain, "dB", 1.0, "f (Hz)", True),
        (axes[2], report.phase, "rad", 1.0, "f (Hz)", True),
    ):
        x = np.column_stack([tube.domain.lo, tube.domain.hi]).ravel() * xscale
        olo = np.repeat(down(tube.codomain.lo, unit), 2)
        ohi = np.repeat(up(tube.codomain.hi, unit), 2)
        ilo = np.repeat(up(tube.attained.lo, unit), 2)
        ihi = np.repeat(down(tube.attained.hi, unit), 2)
        ax.fill_between(x, olo, ohi, color="tab:red", alpha=0.35, lw=0, label="guaranteed (outer)")
        ax.fill_between(x, ilo, ihi, color="tab:blue", alpha=0.45, lw=0, label="attained (inner)")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"{tube.quantity} ({unit})")
        if log:
            ax.set_xscale("log")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, loc="lower right")
    axes[0].set_title("first-mode step response and Bode band over the tolerance box", fontsize=9)
    fig.tight_layout()
    out = save_figure(fig, path, dpi=110)
    plt.close(fig)
    return out


def add_arguments(parser: Any) -> None:
    """Arguments of ``robustpiezo dynamics``."""
    parser.add_argument("--config", metavar="FILE", help="TOML file with [parameters] and [dynamics] tables")
    parser.add_argument(
        "--json", metavar="FILE", help="write the re-checkable JSON result to FILE (check it with robustpiezo verify)"
    )
    parser.add_argument("--plot", metavar="FILE", help="draw the step tube and the Bode band as a PNG")


def load_config(path: str | None) -> tuple[Any, DynamicsSettings]:
    """Tolerances (``[parameters]``) and settings (``[dynamics]``) from a TOML file, or the defaults."""
    from pathlib import Path

    from .uncertainty import ToleranceSet, load_toml

    if path is None:
        return ToleranceSet.defaults(), DynamicsSettings()
    data = load_toml(Path(path))
    extra = set(data) - {"parameters", "dynamics"}
    if extra:
        raise InputError("config", sorted(extra), "", "unknown table(s); known: [parameters], [dynamics]")
    params, dyn = data.get("parameters", {}), data.get("dynamics", {})
    if not isinstance(params, Mapping) or not isinstance(dyn, Mapping):
        raise InputError("config", str(path), "", "[parameters] and [dynamics] must be tables")
    return ToleranceSet.from_mapping(params), DynamicsSettings.from_mapping(dyn)


def run(args: Any) -> int:
    """``robustpiezo dynamics``: modal enclosures, step tube and Bode envelope summary."""
    from .files import check_figure_format, check_output, transaction

    ts, settings = load_config(args.config)
    # grids and output paths are checked before any work
    _check_grid("dynamics.time_cells", settings.time_cells, _BYTES_PER_CELL, "time cells")
    _check_grid("dynamics.frequency_cells", settings.frequency_cells, _BYTES_PER_CELL, "frequency cells")
    if args.plot:
        check_figure_format(args.plot)
        plot_path = check_output(args.plot, "--plot")
        if args.json and check_output(args.json, "--json") == plot_path:
            raise InputError("--json", args.json, "", "is also the --plot path")
    elif args.json:
        check_output(args.json, "--json")
    box = ts.to_box()
    report = analyse(box, settings)
    print("\n".join(summary_lines(report)))
    with transaction():  # the figure and the JSON together, or neither
        written = plot(report, args.plot) if args.plot else None
        if args.json:
            from .results import write_result

            write_result(args.json, result(report, box, ts.uncertain_names()))
    if written:
        print(f"\nfigure written to {written}")
    if args.json:
        print(f"result written to {args.json} (check it with: robustpiezo verify {args.json})")
    return 0
