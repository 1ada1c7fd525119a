# ruff: noqa: N803, N806 - K (static gain) keeps its usual name
"""Guaranteed response tubes and frequency-response envelopes over a tolerance box.

A *tube* (the name of codac's objects) is a sequence of *slices*: for each time cell
``[t_k, t_k+1]`` (its *tdomain*) the *codomain* encloses ``y(t)`` for every ``t`` of the
cell and every parameter of the box (outer, guaranteed), and the *attained* interval
holds values the model provably takes in the cell and the box (inner). An *envelope*
is the same over frequency cells (``|G|`` in dB re 1 um/V and the phase).

Method (the first mode depends on the material and geometry only through the static
gain ``K`` and ``wr = 2 pi f_r``, and its responses are gains times *normalised*
responses of two variables: ``y = K U sigma(wr t, zeta)`` after a step,
``|G| = K M(w/wr, zeta)``, the phase ``P(w/wr, zeta)``):

1. *Pieces*: the box is cut into pieces along the parameters both ``K`` and ``wr``
   read (:data:`SPLITS` per parameter: 64 pieces on the defaults); on each piece the
   bound engine encloses ``wr`` and ``K wr^a`` for ``a = 0, 1, 2`` (:data:`GAIN_POWERS`).
   A piece keeps the correlation of ``K`` and ``wr`` that one box for the whole tolerance
   set forgets (``K ~ L^2``, ``wr ~ 1/L^2``, and both read the thicknesses).
2. *Profile tables* (:mod:`robustpiezo.profiles`): guaranteed enclosures of the
   normalised response over bins of ``theta`` (``wr t`` or ``w/wr``) times the damping
   box, built once per tube with the engine's monotonicity and centred-form steps, and
   of ``psi theta^-b`` for the powers used. Per piece, cell and ``a``, the response
   ``(K wr^a) x^b psi_b(theta)`` (``x`` = ``t`` or ``w``, ``b = +-a``) over the piece's
   ``wr`` and the cell is then bounded by two table look-ups, with no dependency lost
   between ``x`` and ``theta = x wr^+-1`` (:func:`_form_range`). Sound: every real
   parameter point lies in some piece, where its ``K wr^a`` and ``wr`` lie in the
   piece's enclosures; the bounds for the three ``a`` are all valid and intersected,
   and the hull over the pieces encloses the tube.
3. *Attained values from real points*: real points of the box (corner-biased samples,
   every vertex of the varying modal parameters and points along every edge from each
   vertex) are reduced to the ``(K, wr)`` frontier (the largest and least ``K`` per
   ``wr`` bin); per cell the best of them on a coarse ``(zeta, x)`` grid are zoomed in
   ``(zeta, x)``, and the chosen points re-evaluated in interval arithmetic at the
   real parameter point (a maximum keeps the lower end of that point enclosure, a
   minimum its upper end). The response is continuous on the connected box x cell, so
   every value between the two is attained. Floats only choose points.
4. *Adaptive pieces*: cells looser than :data:`REFINE_ABOVE` have the pieces that hold
   their guaranteed ends beyond the attained ones cut in two (:data:`REFINE_ROUNDS`
   rounds of at most :data:`SPLITS_PER_ROUND`); the new bounds, over subsets, are
   intersected with the old ones on those cells.
5. *Full-box refinement* (step tube): the loosest cells still above
   :data:`FULL_BOX_ABOVE` (at most :data:`FULL_BOX_CELLS`, :data:`FULL_BOX_ITERATIONS` batches) are
   re-bounded by :func:`bound_many` on the full box (every real parameter, ``zeta``, the
   drive and the cell); outer bounds intersected, attained ranges joined.

Quantities that depend on more than ``(K, wr)``: the amplifier output ``uo`` and the
observer error under the Sec. 4.2 drive are affine in the tip deflection, ``q = u eta
(K dq/dy) + q|_{y=0}`` with ``eta`` the normalised sine response; :func:`sine_tube`
encloses ``eta`` per sub-cell and runs the bound engine on that form with ``eta`` one
more variable. :func:`quantity_tube` is the bound engine on the full box with ``t`` one
more parameter, for any quantity.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np

from robustpiezo import model, numeric, profiles
from robustpiezo.bounds import Enclosure, as_box, bound, bound_many
from robustpiezo.errors import InputError, RobustPiezoError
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
    "sine_tube",
    "step_tube",
    "time_cells",
]

#: Refuse a grid whose evaluation would need more than this (bytes), before any work
#: (:data:`robustpiezo.inputs.MEMORY_BUDGET_BYTES`; less on a machine with less memory free).
MEMORY_LIMIT_BYTES = 2 * 1024**3

#: Parameters the first mode does not read (circuit, inputs): not sampled for K, wr.
_NOT_MODAL = ("zeta", "u", "t", "f", "F", "y", "C", "Cp", "Rp", "ibias", "rail", "Rc", "Cc")


# --------------------------------------------------------------------------- cells
def _check_grid(name: str, n: int, per_cell_bytes: int, unit: str) -> None:
    """Refuse ``n`` cells unless whole, >= 1 and within the memory estimate
    (``n * per_cell_bytes`` against :func:`robustpiezo.inputs.memory_budget`)."""
    from robustpiezo import inputs

    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(name, n, unit, "must be a whole number >= 1")
    inputs.check_memory(
        name,
        int(n),
        unit,
        int(n) * per_cell_bytes,
        f"{int(n)} cells x ~{per_cell_bytes // 1024} KiB each (the bisection of each cell); use fewer cells",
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
    #: a wider enclosure per cell that ``robustpiezo verify`` re-proves (what the JSON
    #: result claims; None: the codomain itself): for the first-mode tubes from the
    #: whole-box enclosures of ``K``, ``omega_r``, ``K omega_r``, ``K omega_r^2``, for the
    #: sine tubes the codomain plus :data:`SINE_PROVABLE_MARGIN`, on the quantity itself
    provable: Interval | None = None
    #: per cell, a real point (every varied parameter of the box and the cell's ``t``)
    #: where the attained lower end is reached, and one for the upper end (the sine
    #: tubes: the JSON claims them, ``robustpiezo verify`` re-evaluates them); None: the
    #: attained ranges come from points not kept (the first-mode tubes)
    witnesses: tuple[tuple[dict[str, float], ...], tuple[dict[str, float], ...]] | None = None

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
    the box itself, real sample points with their float ``K``, ``wr``, and the *pieces*:
    sub-boxes of the parameters ``K`` and ``wr`` share, each with joint enclosures of
    ``K wr^a`` (m/V (rad/s)^a) for ``a`` in :data:`GAIN_POWERS` and of ``wr``."""

    K: Enclosure
    omega_r: Enclosure
    box: dict[str, Interval]
    points: dict[str, np.ndarray]
    K_points: np.ndarray
    wr_points: np.ndarray
    #: ``a -> Interval array`` (one entry per piece): ``K wr^a`` over the piece
    piece_gains: dict[int, Interval] = field(default_factory=dict)
    #: ``wr`` (rad/s) over each piece
    piece_wr: Interval | None = None
    #: the parameters bisected into pieces (both K and wr read them), with their weights
    #: (first-order share of the width of K plus that of wr over the whole box)
    coupled: tuple[str, ...] = ()
    weights: tuple[float, ...] = ()
    #: the pieces themselves (sub-boxes of the modal box)
    piece_boxes: tuple[dict[str, Interval], ...] = ()
    #: ``a -> enclosure of K wr^a`` over the whole box (the JSON result's given enclosures)
    whole_gains: dict[int, Interval] = field(default_factory=dict)


#: The forms ``y = (K wr^a) * (response / wr^a)`` bounded per piece, intersected: ``a = 0``
#: is tight where the response reads ``K`` (late times, low frequencies), ``a = 2`` where
#: it reads ``K wr^2`` (the start of a step, high frequencies), ``a = 1`` between them.
GAIN_POWERS = (0, 1, 2)

#: Bisection rounds of the bound engine per piece enclosure.
PIECE_ITERATIONS = 3

#: Pieces per coupled parameter (method step 1): 2 gives 2^6 = 64 pieces on the defaults.
SPLITS = 2


def _modal_box(box: Mapping[str, Any]) -> dict[str, Interval]:
    """The box with ``zeta`` checked (> 0) and the entries the first mode reads."""
    b = as_box(box)
    if "zeta" not in b:
        raise KeyError("the box has no 'zeta' (damping ratio of the first mode)")
    dynamics.regime(b["zeta"])
    return b


def _gain_times_wr_power(a: int) -> Callable[[Mapping[str, Any]], Any]:
    def g(p: Mapping[str, Any]) -> Any:
        """``K wr^a`` (m/V (rad/s)^a), one expression so that the engine sees the cancellations."""
        return model.QUANTITIES["K"].func(p) * model.QUANTITIES["omega_r"].func(p) ** a

    return g


def _pieces(modal: dict[str, Interval], coupled: Sequence[str], splits: int) -> list[dict[str, Interval]]:
    """The box cut into ``splits`` equal parts along each coupled parameter (float cuts:
    the pieces' union is the float box, which encloses the real one)."""
    cuts = {}
    for n in coupled:
        lo, hi = float(modal[n].lo), float(modal[n].hi)
        c = np.linspace(lo, hi, splits + 1)
        c[0], c[-1] = lo, hi
        cuts[n] = c
    out = []
    for idx in itertools.product(range(splits), repeat=len(coupled)):
        p = dict(modal)
        for n, i in zip(coupled, idx, strict=True):
            p[n] = Interval(float(cuts[n][i]), float(cuts[n][i + 1]))
        out.append(p)
    return out


def modal_enclosure(
    box: Mapping[str, Any] | Any, samples: int = 4096, seed: int = 0, splits: int = SPLITS
) -> ModalEnclosure:
    """Bound ``K`` and ``omega_r`` over ``box``, cut the box into pieces along the
    parameters both read (``splits`` per parameter) and bound ``wr`` and ``K wr^a`` on each
    (the bound engine), and draw the real points used for the attained values:
    corner-biased samples, every vertex of the varying modal parameters and points along
    the edges from each vertex (the extremes of ``K`` at given ``wr`` lie on such edges
    when ``K`` and ``wr`` are monotone in each parameter)."""
    if isinstance(splits, bool) or not isinstance(splits, int) or not 1 <= splits <= 8:
        raise InputError("splits", splits, "pieces per parameter", "must be a whole number in [1, 8]")
    b = _modal_box(box)
    modal = {k: v for k, v in b.items() if k not in _NOT_MODAL}
    K_enc = bound(model.QUANTITIES["K"].func, modal, local=False)
    wr_enc = bound(model.QUANTITIES["omega_r"].func, modal, local=False)
    k_share, w_share = dict(K_enc.drivers), dict(wr_enc.drivers)
    # the parameters K or wr vary with (first-order share of their width > 0)
    names = [n for n in modal if k_share.get(n, 0) > 0 or w_share.get(n, 0) > 0]
    coupled = tuple(n for n in names if k_share.get(n, 0) > 0 and w_share.get(n, 0) > 0)
    weights = tuple(k_share[n] + w_share[n] for n in coupled)
    pieces = _pieces(modal, coupled, splits)
    wr_iv, gains = _piece_enclosures(pieces)
    # each piece is a subset of the box: the whole-box enclosures hold on it too
    wr_iv = Interval(np.fmax(wr_iv.lo, float(wr_enc.outer.lo)), np.fmin(wr_iv.hi, float(wr_enc.outer.hi)))
    gains[0] = Interval(np.fmax(gains[0].lo, float(K_enc.outer.lo)), np.fmin(gains[0].hi, float(K_enc.outer.hi)))
    # ---- real points (floats inside the real box; they only choose points) ----------
    rng = np.random.default_rng(seed)
    ends = {n: _inside_bounds(modal[n]) for n in names}
    cols: dict[str, list[np.ndarray]] = {n: [] for n in names}
    u = rng.random((samples, len(names)))
    pick = rng.random((samples, len(names)))
    for j, n in enumerate(names):
        lo, hi = ends[n]
        cols[n].append(np.where(pick[:, j] < 0.4, lo, np.where(pick[:, j] < 0.8, hi, lo + u[:, j] * (hi - lo))))
    if len(names) <= 10:
        bits = (np.arange(2 ** len(names))[:, None] >> np.arange(len(names))) & 1
        verts = {n: np.where(bits[:, j] == 1, ends[n][1], ends[n][0]) for j, n in enumerate(names)}
        grid = np.linspace(0.0, 1.0, 8)[1:-1]
        for n in names:
            cols[n].append(verts[n])
        for m in names:  # from every vertex along the edge of m (interior points)
            mlo, mhi = ends[m]
            for n in names:
                nv = verts[n].size
                cols[n].append(np.tile(mlo + grid * (mhi - mlo), nv) if n == m else np.repeat(verts[n], grid.size))
    pts = {n: np.clip(np.concatenate(cols[n]), *ends[n]) for n in names}
    for e in (K_enc, wr_enc):
        for arg in (e.argmin, e.argmax):
            for n in names:
                pts[n] = np.append(pts[n], np.clip(arg.get(n, pts[n][0]), *ends[n]))
    whole = {
        a: bound(model.QUANTITIES[q].func, modal).outer for a, q in ((0, "K"), (1, "K_omega_r"), (2, "K_omega_r2"))
    }
    me = ModalEnclosure(
        K_enc, wr_enc, b, pts, np.zeros(0), np.zeros(0), gains, wr_iv, coupled, weights, tuple(pieces), whole
    )
    K_pts, wr_pts = _modal_floats(me, pts)
    return dataclasses.replace(me, K_points=K_pts, wr_points=wr_pts)


def _enclosures(f: Callable[[Mapping[str, Any]], Any], boxes: Sequence[Mapping[str, Interval]]) -> Interval:
    encs = bound_many(f, list(boxes), ratio_goal=1.001, max_iter=PIECE_ITERATIONS, local=False, samples=4, batch=4)
    return Interval(np.array([float(e.outer.lo) for e in encs]), np.array([float(e.outer.hi) for e in encs]))


def _piece_enclosures(boxes: Sequence[Mapping[str, Interval]]) -> tuple[Interval, dict[int, Interval]]:
    """``wr`` and ``K wr^a`` (``a`` in :data:`GAIN_POWERS`) enclosed over each piece by the
    bound engine (a short run: monotonicity, centred forms, a few bisections)."""
    wr = _enclosures(model.QUANTITIES["omega_r"].func, boxes)
    gains = {
        a: _enclosures(model.QUANTITIES["K"].func if a == 0 else _gain_times_wr_power(a), boxes) for a in GAIN_POWERS
    }
    return wr, gains


def _split_pieces(me: ModalEnclosure, which: np.ndarray) -> ModalEnclosure:
    """``me`` with the pieces ``which`` each cut in two along the coupled parameter of the
    largest weighted relative width. The halves' union is the piece, and their
    enclosures are intersected with the piece's (both are valid), so the new pieces
    cover the box and no enclosure widens."""
    assert me.piece_wr is not None
    new_boxes: list[dict[str, Interval]] = []
    parent = []
    for j in which:
        box = me.piece_boxes[int(j)]
        score = [
            w * float(box[n].hi - box[n].lo) / float(me.box[n].hi - me.box[n].lo)
            for n, w in zip(me.coupled, me.weights, strict=True)
        ]
        n = me.coupled[int(np.argmax(score))]
        lo, hi = float(box[n].lo), float(box[n].hi)
        cut = 0.5 * lo + 0.5 * hi
        new_boxes += [box | {n: Interval(lo, cut)}, box | {n: Interval(cut, hi)}]
        parent += [int(j), int(j)]
    wr, gains = _piece_enclosures(new_boxes)
    par = np.array(parent)
    keep = np.setdiff1d(np.arange(len(me.piece_boxes)), which)

    def merged(old: Interval, new: Interval) -> Interval:
        lo = np.maximum(new.lo, old.lo[par])
        hi = np.minimum(new.hi, old.hi[par])
        return Interval(np.concatenate([old.lo[keep], lo]), np.concatenate([old.hi[keep], hi]))

    return dataclasses.replace(
        me,
        piece_wr=merged(me.piece_wr, wr),
        piece_gains={a: merged(me.piece_gains[a], gains[a]) for a in GAIN_POWERS},
        piece_boxes=tuple(me.piece_boxes[int(j)] for j in keep) + tuple(new_boxes),
    )


def _inside_bounds(iv: Interval) -> tuple[float, float]:
    """Float ends of the box shrunk by one float: inside the exact (decimal) box."""
    lo, hi = float(iv.lo), float(iv.hi)
    if hi > lo:
        a, b = math.nextafter(lo, math.inf), math.nextafter(hi, -math.inf)
        return (a, b) if a <= b else (0.5 * lo + 0.5 * hi,) * 2
    return lo, hi


# --------------------------------------------------------------------------- normalised responses
# The first-mode responses divided by their gain, as functions of theta (wr t for the
# step, w/wr for the frequency response) and zeta: physics/dynamics.py at wr = 1.
def _sigma(theta: Any, zeta: Any) -> Any:
    """``y/(K U)`` of the step response at ``wr t = theta`` (dimensionless)."""
    return dynamics.step_response(1.0, 1.0, zeta, 1.0, theta)


def _sigma_over_theta_power(b: int) -> Callable[[Any, Any], Any]:
    def psi(theta: Any, zeta: Any) -> Any:
        return _sigma(theta, zeta) / theta**b

    return psi


def _impulse(theta: Any, zeta: Any) -> Any:
    """``d sigma/d theta``: the normalised impulse response ``exp(-zeta theta) S(theta)``."""
    return dynamics.free_response_pair(1.0, zeta, theta)[1]


def _half_impulse_slope(theta: Any, zeta: Any) -> Any:
    """``(d^2 sigma/d theta^2)/2 = (eC - zeta eS)/2`` (module docstring of physics/dynamics.py)."""
    e_c, e_s = dynamics.free_response_pair(1.0, zeta, theta)
    return (e_c - zeta * e_s) / 2


def _magnitude(theta: Any, zeta: Any) -> Any:
    """``|G|/K`` at ``w/wr = theta`` (dimensionless)."""
    return dynamics.magnitude(1.0, 1.0, zeta, theta)


def _phase_profile(theta: Any, zeta: Any) -> Any:
    """The phase (rad) at ``w/wr = theta``."""
    return dynamics.phase(1.0, zeta, theta)


@dataclass(frozen=True)
class _Forms:
    """Tables of ``psi(theta) theta^-b`` for the powers ``b`` used, ``theta = x wr^e``."""

    e: int
    tables: dict[int, profiles.ProfileTable]


#: Bin width of the step-response table in ``theta = wr t`` (rad) and of the frequency
#: tables relative to ``theta = w/wr``: small enough that one bin adds at most ~1e-3 of
#: the normalised response at the steepest slope.
STEP_BIN = 2e-3
FREQUENCY_BIN = 1e-4


def _step_forms(theta_max: float, zeta: Interval) -> _Forms:
    edges = profiles.uniform_edges(0.0, theta_max, STEP_BIN, fine_from_zero=1e-2)
    t0 = profiles.build_profile(_sigma, edges, zeta)
    tables = {0: t0}
    # sigma/theta^b: from the sigma table where a bin is thin relative to theta (the
    # quotient of two enclosures encloses the quotient), enclosed directly below
    direct = edges[1:] <= 1.0
    e_dir = edges[: int(direct.sum()) + 1]
    for b in (1, 2):
        lo = np.empty(t0.lo.size)
        hi = np.empty(t0.lo.size)
        n_dir = e_dir.size - 1
        d = profiles.build_profile(_sigma_over_theta_power(b), e_dir[1:], zeta)
        # the first bin [0, e1] holds theta = 0, where sigma/theta^b is 0/0: Taylor with
        # the Lagrange remainder, sigma(0) = sigma'(0) = 0, gives sigma(theta)/theta =
        # sigma'(xi) and sigma(theta)/theta^2 = sigma''(xi)/2 for some xi in [0, theta]
        first = profiles.build_profile(_impulse if b == 1 else _half_impulse_slope, e_dir[:2], zeta)
        lo[0], hi[0] = first.lo[0], first.hi[0]
        lo[1:n_dir], hi[1:n_dir] = d.lo, d.hi
        th = Interval(edges[n_dir:-1], edges[n_dir + 1 :])
        q = Interval(t0.lo[n_dir:], t0.hi[n_dir:]) / th**b
        lo[n_dir:], hi[n_dir:] = q.lo, q.hi
        tables[b] = profiles.ProfileTable(edges, lo, hi)
    return _Forms(1, tables)


def _frequency_forms(
    psi: Callable[[Any, Any], Any], theta_lo: float, theta_hi: float, zeta: Interval, powers: Sequence[int]
) -> _Forms:
    edges = profiles.geometric_edges(theta_lo, theta_hi, FREQUENCY_BIN)
    t0 = profiles.build_profile(psi, edges, zeta)
    tables = {0: t0}
    th = Interval(edges[:-1], edges[1:])
    for b in powers:
        if b:
            # psi theta^-b: the product of two enclosures encloses the product
            q = Interval(t0.lo, t0.hi) * (th ** (-b) if b < 0 else 1 / th**b)
            tables[b] = profiles.ProfileTable(edges, q.lo, q.hi)
    return _Forms(-1, tables)


def _lo(x: Interval) -> np.ndarray:
    return np.asarray(x.lo, dtype=float)


def _hi(x: Interval) -> np.ndarray:
    return np.asarray(x.hi, dtype=float)


def _times(a: np.ndarray, b: np.ndarray) -> Interval:
    """The product of two float arrays, enclosed (rounded outward by the kernel)."""
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    return Interval(a) * Interval(b)


def _power(x: np.ndarray, b: int) -> Interval:
    """``x^b`` enclosed (``x > 0`` floats, ``b`` an integer)."""
    p = Interval(np.asarray(x, dtype=float)) ** abs(b)
    return p if b >= 0 else 1 / p


def _form_range(
    forms: _Forms, b: int, x0: np.ndarray, x1: np.ndarray, v_lo: np.ndarray, v_hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Enclosure of ``x^b psi_b(theta)`` over ``{x in [x0, x1], theta = x v, v in [v_lo, v_hi]}``
    (``psi_b = psi theta^-b``, ``x, v > 0``; arrays broadcast).

    At fixed ``theta`` the set of ``x`` is ``[max(x0, theta/v_hi), min(x1, theta/v_lo)]``
    and, where ``psi_b >= 0``, ``x^b psi_b`` is extreme at one end of it: its maximum is
    ``psi(theta) v_lo^-b`` for ``theta <= x1 v_lo`` and ``x1^b psi_b(theta)`` above (``b > 0``;
    mirrored for ``b < 0`` and for the minimum), so each extreme is the larger (smaller)
    of two table look-ups over a theta range: no dependency between ``x`` and ``theta``
    is lost. Ranges are widened to their rounded ends (a wider range only loosens). Where
    the table does not prove ``psi_b >= 0`` the plain product ``[x0, x1]^b psi_b(theta range)``
    is used (sound for any sign); both are valid, so they are intersected."""
    tab0, tabb = forms.tables[0], forms.tables[b]
    th_a, th_b = _lo(_times(x0, v_lo)), _hi(_times(x1, v_hi))
    w_lo, w_hi = tabb.over(th_a, th_b)
    if b == 0:
        return w_lo, w_hi
    xb = Interval(*np.broadcast_arrays(np.asarray(x0, dtype=float), np.asarray(x1, dtype=float)))
    xb = xb ** abs(b) if b > 0 else 1 / xb ** abs(b)
    with np.errstate(invalid="ignore"):
        plain = xb * Interval._make(*np.broadcast_arrays(w_lo, w_hi))
    f_lo = np.where(np.isnan(plain.lo), -np.inf, plain.lo)
    f_hi = np.where(np.isnan(plain.hi), np.inf, plain.hi)
    x0_lo_v = _times(x0, v_lo)
    x1_lo_v = _times(x1, v_lo)
    x0_hi_v = _times(x0, v_hi)
    x1_hi_v = _times(x1, v_hi)

    def part(tab: profiles.ProfileTable, a: Interval, c: Interval, factor: Interval, upper: bool) -> np.ndarray:
        lo, hi = tab.over(_lo(a), _hi(c))
        end = hi if upper else lo
        with np.errstate(invalid="ignore"):
            v = Interval._make(*np.broadcast_arrays(end, end)) * factor
        out = _hi(v) if upper else _lo(v)
        return np.where(np.isnan(out), np.inf if upper else -np.inf, out)

    if b > 0:
        top = np.maximum(
            part(tab0, x0_lo_v, x1_lo_v, _power(v_lo, -b), True), part(tabb, x1_lo_v, x1_hi_v, _power(x1, b), True)
        )
        bottom = np.minimum(
            part(tabb, x0_lo_v, x0_hi_v, _power(x0, b), False), part(tab0, x0_hi_v, x1_hi_v, _power(v_hi, -b), False)
        )
    else:
        top = np.maximum(
            part(tabb, x0_lo_v, x0_hi_v, _power(x0, b), True), part(tab0, x0_hi_v, x1_hi_v, _power(v_hi, -b), True)
        )
        bottom = np.minimum(
            part(tab0, x0_lo_v, x1_lo_v, _power(v_lo, -b), False), part(tabb, x1_lo_v, x1_hi_v, _power(x1, b), False)
        )
    nonneg = (w_lo >= 0) & (tab0.over(th_a, th_b)[0] >= 0)
    f_hi = np.where(nonneg, np.minimum(f_hi, top), f_hi)
    f_lo = np.where(nonneg, np.maximum(f_lo, bottom), f_lo)
    return f_lo, f_hi


def _piece_bounds(
    me: ModalEnclosure, forms: _Forms, cells: Interval, scale: Interval | None, powers: Sequence[int]
) -> tuple[np.ndarray, np.ndarray]:
    """Guaranteed ``(lo, hi)`` per piece and cell (arrays ``(pieces, cells)``) of
    ``scale * (K wr^a) * x^b psi_b(theta)`` with ``b = e a`` (``scale`` None: no gain,
    ``psi`` alone, one piece: the whole ``wr`` box).

    Sound (method step 2): every real parameter point lies in some piece ``j``, where
    ``(K wr^a)(p)`` is in the piece's enclosure and ``wr(p)`` in its ``wr`` enclosure, so
    the response is in the product of that gain enclosure and :func:`_form_range` for
    every ``a``: in their intersection, hence in the hull over the pieces (taken by
    :func:`_outer_tube`)."""
    x0 = np.asarray(cells.lo, dtype=float)[None, :]
    x1 = np.asarray(cells.hi, dtype=float)[None, :]
    wr = (
        me.piece_wr
        if scale is not None
        else Interval(np.array([float(me.omega_r.outer.lo)]), np.array([float(me.omega_r.outer.hi)]))
    )
    assert wr is not None
    if forms.e > 0:
        v_lo, v_hi = _lo(wr)[:, None], _hi(wr)[:, None]
    else:
        inv = 1 / wr
        v_lo, v_hi = _lo(inv)[:, None], _hi(inv)[:, None]
    lo = np.full((v_lo.shape[0], x0.shape[1]), -np.inf)
    hi = np.full_like(lo, np.inf)
    for a in powers:
        f_lo, f_hi = _form_range(forms, forms.e * a, x0, x1, v_lo, v_hi)
        if scale is None:
            y_lo, y_hi = f_lo, f_hi
        else:
            g = me.piece_gains[a] * scale
            gi = Interval._make(*np.broadcast_arrays(_lo(g)[:, None], _hi(g)[:, None]))
            with np.errstate(invalid="ignore"):
                y = gi * Interval._make(*np.broadcast_arrays(f_lo, f_hi))
            y_lo = np.where(np.isnan(y.lo), -np.inf, y.lo)
            y_hi = np.where(np.isnan(y.hi), np.inf, y.hi)
        lo, hi = np.maximum(lo, y_lo), np.minimum(hi, y_hi)
    return lo, hi


#: Adaptive pieces (method step 4): cells looser than :data:`REFINE_ABOVE` have the
#: pieces that hold their guaranteed ends beyond the attained ones (by more than the
#: goal allows) cut in two, at most :data:`REFINE_ROUNDS` times and up to
#: :data:`MAX_PIECES` pieces per tube.
REFINE_ABOVE = 1.01
REFINE_ROUNDS = 2
MAX_PIECES = 1024
SPLITS_PER_ROUND = 32


def _outer_tube(
    me: ModalEnclosure,
    forms: _Forms,
    cells: Interval,
    scale: Interval | None,
    powers: Sequence[int],
    inner: tuple[np.ndarray, np.ndarray],
    transform: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None,
    rounds: int = REFINE_ROUNDS,
) -> tuple[tuple[np.ndarray, np.ndarray], int]:
    """Guaranteed ``(lo, hi)`` per cell: the hull over the pieces of
    :func:`_piece_bounds` (then ``transform``, increasing, e.g. to dB), with the pieces
    refined where cells are loose; also the number of pieces used."""
    i_lo, i_hi = inner
    cols = np.arange(int(cells.lo.size))
    lo = np.full(cols.size, -np.inf)
    hi = np.full(cols.size, np.inf)
    for r in range(rounds + 1):
        # the new pieces are subsets of the old: the hull over them, intersected with the
        # one kept from before (both enclose the tube), is needed on the loose cells only
        p_lo, p_hi = _piece_bounds(me, forms, cells[cols], scale, powers)
        if transform is not None:
            p_lo, p_hi = transform(p_lo, p_hi)
        lo[cols] = np.maximum(lo[cols], p_lo.min(axis=0))
        hi[cols] = np.minimum(hi[cols], p_hi.max(axis=0))
        n = len(me.piece_boxes)
        if r == rounds or scale is None or n >= MAX_PIECES:
            break
        w_in = i_hi[cols] - i_lo[cols]
        loose = (hi[cols] - lo[cols]) > REFINE_ABOVE * w_in
        if not loose.any():
            break
        tol = (REFINE_ABOVE - 1) * w_in / 2
        crit = ((p_hi > (i_hi[cols] + tol)[None, :]) | (p_lo < (i_lo[cols] - tol)[None, :])) & loose[None, :]
        # the pieces beyond the attained ends by the most (relative to the cell's width) first
        excess = np.where(crit, np.maximum(p_hi - i_hi[cols][None, :], i_lo[cols][None, :] - p_lo), 0.0)
        score = np.max(excess / np.where(w_in > 0, w_in, np.inf)[None, :], axis=1)
        which = np.flatnonzero(crit.any(axis=1))
        which = which[np.argsort(score[which])[::-1]][: min(SPLITS_PER_ROUND, MAX_PIECES - n)]
        if which.size == 0:
            break
        cols = cols[loose]
        me = _split_pieces(me, which)
    return (lo, hi), len(me.piece_boxes)


# --------------------------------------------------------------------------- attained values
def _frontier(K: np.ndarray, wr: np.ndarray, bins: int = 256) -> np.ndarray:
    """Indices of the real points with the largest and the least ``K`` in each ``wr`` bin:
    for a response ``K * r(wr, ...)`` the extremes over the points lie among them."""
    b = np.clip(((wr - wr.min()) / max(float(np.ptp(wr)), 1e-300) * bins).astype(int), 0, bins - 1)
    order = np.lexsort((K, b))
    sb = b[order]
    first = np.r_[0, np.flatnonzero(sb[1:] != sb[:-1]) + 1]
    last = np.r_[first[1:] - 1, sb.size - 1]
    return np.unique(np.concatenate([order[first], order[last]]))


def _attained(
    shape: Callable[[Mapping[str, Any]], Any],
    me: ModalEnclosure,
    cell_name: str,
    cells: Interval,
    fixed: Mapping[str, Any],
    keep: int = 3,
) -> tuple[np.ndarray, np.ndarray]:
    """Values the model attains in each cell (method step 3): per cell and side, the best
    real points of the ``(K, wr)`` frontier on a coarse ``(zeta, x)`` grid, each then
    zoomed in ``(zeta, x)``; the chosen points are re-evaluated in interval arithmetic at
    the real parameter point (a maximum keeps the lower end of that point enclosure, a
    minimum the upper end). Floats only choose points."""
    n = int(cells.lo.size)
    cand = _frontier(me.K_points, me.wr_points)
    Kc, wc = me.K_points[cand], me.wr_points[cand]
    consts = {k: float(v.mid()) for k, v in fixed.items()}
    z_lo, z_hi = _inside_bounds(me.box["zeta"])
    x_lo, x_hi = cells.lo.astype(float), cells.hi.astype(float)
    zs = np.array([z_lo, 0.5 * (z_lo + z_hi), z_hi])
    out_lo, out_hi = np.full(n, np.inf), np.full(n, -np.inf)
    # the coarse grid once for both sides: per cell and candidate, the largest and the
    # least value over the grid; the best `keep` candidates of each side
    best_picks = {1: np.empty((n, keep), dtype=int), -1: np.empty((n, keep), dtype=int)}
    for a in range(0, n, 128):
        sl = slice(a, min(n, a + 128))
        m = sl.stop - sl.start
        xs = np.stack([x_lo[sl], 0.5 * (x_lo[sl] + x_hi[sl]), x_hi[sl]], axis=1)  # (m, 3)
        q = {
            "K": Kc[None, :, None, None],
            "wr": wc[None, :, None, None],
            "zeta": zs[None, None, :, None],
            cell_name: xs[:, None, None, :],
            **consts,
        }
        with np.errstate(all="ignore"):
            v = np.asarray(shape(q), dtype=float)
        v = np.broadcast_to(v, (m, Kc.size, zs.size, 3)).reshape(m, Kc.size, -1)
        top = np.where(np.isfinite(v), v, -np.inf).max(axis=2)
        bottom = np.where(np.isfinite(v), v, np.inf).min(axis=2)
        best_picks[1][sl] = np.argsort(-top, axis=1)[:, :keep]
        best_picks[-1][sl] = np.argsort(bottom, axis=1)[:, :keep]
    for side in (+1, -1):
        picks = best_picks[side]
        rows = np.repeat(np.arange(n), keep)
        ci = cand[picks.ravel()]
        zeta0 = np.full(rows.size, zs[1])
        x0 = 0.5 * (x_lo[rows] + x_hi[rows])
        zeta, x = _refine_at_points(
            shape,
            side,
            me.K_points[ci],
            me.wr_points[ci],
            consts,
            cell_name,
            (z_lo, z_hi),
            (x_lo[rows], x_hi[rows]),
            zeta0,
            x0,
        )
        with np.errstate(all="ignore"):
            val = (
                np.asarray(
                    shape({"K": me.K_points[ci], "wr": me.wr_points[ci], "zeta": zeta, cell_name: x, **consts}),
                    dtype=float,
                )
                * side
            )
        val = np.where(np.isfinite(val), val, -np.inf).reshape(n, keep)
        best = np.argmax(val, axis=1)
        sel = np.arange(n) * keep + best
        pi, zeta, x = ci[sel], zeta[sel], x[sel]
        # rigorous re-evaluation at the chosen real points, all cells in one call
        real: dict[str, Any] = {k: v for k, v in me.box.items() if k not in _NOT_MODAL}
        real.update({name: Interval(xs[pi]) for name, xs in me.points.items()})
        q_iv = {
            "K": model.QUANTITIES["K"].func(real),
            "wr": model.QUANTITIES["omega_r"].func(real),
            "zeta": Interval(zeta),
            cell_name: Interval(x),
            **dict(fixed),
        }
        v = shape(q_iv)
        if side > 0:
            out_hi = np.maximum(out_hi, np.broadcast_to(v.lo, (n,)))
        else:
            out_lo = np.minimum(out_lo, np.broadcast_to(v.hi, (n,)))
    return out_lo, out_hi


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
    """``(zeta, x)`` per row maximising ``side*shape`` at fixed real ``(K, wr)``, on a grid
    zoomed ``rounds`` times around the best (the incumbent kept)."""
    n = K.size
    lo = [np.full(n, z_range[0]), x_range[0].copy()]
    hi = [np.full(n, z_range[1]), x_range[1].copy()]
    full = [(lo[d].copy(), hi[d].copy()) for d in range(2)]
    g = np.linspace(0.0, 1.0, points)
    best = [zeta, x]
    for _ in range(rounds):
        axes = [lo[d][:, None] + g[None, :] * (hi[d] - lo[d])[:, None] for d in range(2)]
        axes = [np.concatenate([axes[d], best[d][:, None]], axis=1) for d in range(2)]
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


def _modal_floats(me: ModalEnclosure, pts: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Float ``K`` (m/V) and ``wr`` (rad/s) at real points (floats: used to choose points only)."""
    n = next(iter(pts.values())).size
    p: dict[str, Any] = {k: float(v.mid()) for k, v in me.box.items() if k not in _NOT_MODAL}
    p.update(pts)
    with np.errstate(all="ignore"):
        K = np.asarray(model.QUANTITIES["K"].func(p), dtype=float) * np.ones(n)
        wr = np.asarray(model.QUANTITIES["omega_r"].func(p), dtype=float) * np.ones(n)
    return K, wr


def _assemble(
    name: str,
    unit: str,
    cells: Interval,
    outer: tuple[np.ndarray, np.ndarray],
    inner: tuple[np.ndarray, np.ndarray],
    start: float,
) -> Tube:
    o_lo, o_hi = outer
    i_lo, i_hi = inner
    # a cell thinner than the rounding: report a point of the codomain as attained
    thin = i_lo > i_hi
    i_lo = np.where(thin, np.clip(i_hi, o_lo, o_hi), i_lo)
    i_hi = np.where(thin, i_lo, i_hi)
    if np.any(i_lo < o_lo) or np.any(i_hi > o_hi) or not (np.all(np.isfinite(o_lo)) and np.all(np.isfinite(o_hi))):
        raise RuntimeError("internal soundness check failed: an attained value lies outside the tube; please report")
    return Tube(name, unit, cells, Interval(o_lo, o_hi), Interval(i_lo, i_hi), time.perf_counter() - start)


#: Cells still looser than this after the pieces are re-bounded by the bound engine on
#: the full box (every real parameter, ``zeta``, the drive and the cell), loosest first,
#: at most :data:`FULL_BOX_CELLS` cells in :data:`FULL_BOX_ITERATIONS` engine batches
#: (an iteration budget, no clock: the tube does not depend on the machine's speed).
FULL_BOX_ABOVE = 1.015
FULL_BOX_CELLS = 32
FULL_BOX_ITERATIONS = 20


def _refine_full(
    full: str,
    me: ModalEnclosure,
    cell_name: str,
    cells: Interval,
    fixed: Mapping[str, Any],
    tube: Tube,
    above: float = FULL_BOX_ABOVE,
) -> Tube:
    """Method step 5: the loosest cells re-bounded by :func:`bound_many` over the full
    box, where ``K`` and ``wr`` keep their shared dependence on ``L`` and the thicknesses
    (tight at the first rise of a step, where the pieces' decoupling is largest).

    Sound: the engine's outer bound encloses the same quantity over the same set, so its
    intersection with the tube's is an enclosure; its inner values are attained by real
    points (re-evaluated in interval arithmetic by the engine) and the quantity is
    continuous on the connected box x cell, so the hull of two attained ranges is attained."""
    r = tube.ratios
    loose = np.flatnonzero(r > above)
    if loose.size == 0:
        return tube
    loose = loose[np.argsort(r[loose])[::-1]][:FULL_BOX_CELLS]
    start = time.perf_counter()
    encs = bound_many(
        model.QUANTITIES[full].func,
        [{**me.box, **dict(fixed), cell_name: cells[int(k)]} for k in loose],
        ratio_goal=1.01,
        max_iter=FULL_BOX_ITERATIONS,
        samples=32,
        batch=16,
        local=False,
    )
    o_lo, o_hi = tube.codomain.lo.copy(), tube.codomain.hi.copy()
    i_lo, i_hi = tube.attained.lo.copy(), tube.attained.hi.copy()
    for k, e in zip(loose, encs, strict=True):
        o_lo[k], o_hi[k] = max(o_lo[k], float(e.outer.lo)), min(o_hi[k], float(e.outer.hi))
        i_lo[k], i_hi[k] = min(i_lo[k], float(e.inner.lo)), max(i_hi[k], float(e.inner.hi))
    return Tube(
        tube.quantity,
        tube.unit,
        tube.domain,
        Interval(o_lo, o_hi),
        Interval(i_lo, i_hi),
        tube.elapsed + time.perf_counter() - start,
    )


#: Margin of the JSON's re-provable enclosure beyond the whole-box reduced bound, as a
#: share of the cell's attained width (``robustpiezo verify`` bisects towards that bound
#: and needs room to finish).
PROVABLE_MARGIN = 0.02


def _provable(
    me: ModalEnclosure,
    forms: _Forms,
    cells: Interval,
    scale: Interval | None,
    powers: Sequence[int],
    tube: Tube,
    transform: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None,
) -> Tube:
    """``tube`` with :attr:`Tube.provable`: the bound of :func:`_piece_bounds` with one
    piece, the whole box, and its whole-box enclosures (the reduced boxes that ``verify``
    is given), widened by :data:`PROVABLE_MARGIN` of the attained width and joined to the
    codomain (a wider enclosure of the same set is an enclosure)."""
    whole = dataclasses.replace(
        me,
        piece_wr=Interval(np.array([float(me.omega_r.outer.lo)]), np.array([float(me.omega_r.outer.hi)])),
        piece_gains={a: Interval(np.array([float(g.lo)]), np.array([float(g.hi)])) for a, g in me.whole_gains.items()},
    )
    lo, hi = _piece_bounds(whole, forms, cells, scale, powers)
    if transform is not None:
        lo, hi = transform(lo, hi)
    w = PROVABLE_MARGIN * (tube.attained.hi - tube.attained.lo)
    lo = np.minimum(tube.codomain.lo, lo[0] - w)
    hi = np.maximum(tube.codomain.hi, hi[0] + w)
    return dataclasses.replace(tube, provable=Interval(lo, hi))


def _step_shape(q: Mapping[str, Any]) -> Any:
    return dynamics.step_response(q["K"], q["wr"], q["zeta"], q["u"], q["t"])


def step_tube(
    box: Mapping[str, Any] | Any,
    duration: float,
    cells: int = 1000,
    amplitude: str | float = "100",
    modal: ModalEnclosure | None = None,
    refine_rounds: int = REFINE_ROUNDS,
    refine_above: float = FULL_BOX_ABOVE,
) -> Tube:
    """Tube of the tip deflection ``y(t)`` (m) after a step of ``amplitude`` V at ``t = 0``,
    over ``[0, duration]`` (s) in ``cells`` equal time cells and the whole ``box``
    (``refine_rounds``: rounds of adaptive pieces, method step 4, 0 keeps the first
    pieces; cells looser than ``refine_above`` are re-bounded on the full box, step 5,
    ``math.inf``: none)."""
    start = time.perf_counter()
    t = time_cells(duration, cells)
    me = modal if modal is not None else modal_enclosure(box)
    u = amplitude if isinstance(amplitude, Interval) else interval(amplitude)
    assert me.piece_wr is not None
    # every piece's wr enclosure lies in the whole box's (they are intersected with it)
    theta_max = float(_hi(_times(np.array(float(t.hi[-1])), np.array(float(me.omega_r.outer.hi))))) * (1 + 1e-6)
    forms = _step_forms(theta_max, me.box["zeta"])
    inner = _attained(_step_shape, me, "t", t, {"u": u})
    outer, _ = _outer_tube(me, forms, t, u, GAIN_POWERS, inner, rounds=refine_rounds)
    tube = _assemble("y_step", "m", t, outer, inner, start)
    tube = _refine_full("y_step", me, "t", t, {"u": u}, tube, refine_above)
    return _provable(me, forms, t, u, GAIN_POWERS, tube)


def _gain_db_shape(q: Mapping[str, Any]) -> Any:
    w = 2 * numeric.constant("pi", q["f"]) * q["f"]
    return dynamics.gain_db(q["K"], q["wr"], q["zeta"], w)


def _phase_shape(q: Mapping[str, Any]) -> Any:
    w = 2 * numeric.constant("pi", q["f"]) * q["f"]
    return dynamics.phase(q["wr"], q["zeta"], w)


def _to_db(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``20 log10(|G| / 1 um/V)`` of an enclosure of ``|G|`` (m/V): increasing, so the
    image of the enclosure's ends (each rounded outward by the kernel) encloses it."""
    g = Interval(lo, hi)
    d = 20 * numeric.log(g / numeric.constant("1e-6", g)) / numeric.log(numeric.constant(10, g))
    return _lo(d), _hi(d)


def frequency_envelope(
    box: Mapping[str, Any] | Any,
    f_lo: float,
    f_hi: float,
    cells: int = 500,
    modal: ModalEnclosure | None = None,
    refine_rounds: int = REFINE_ROUNDS,
    refine_above: float = math.inf,
) -> tuple[Tube, Tube]:
    """Envelopes of ``|G(j 2 pi f)|`` (dB re 1 um/V) and of its phase (rad) over
    ``[f_lo, f_hi]`` (Hz) in ``cells`` log-equal frequency cells and the whole ``box``.
    ``refine_rounds`` as in :func:`step_tube`; ``|G|`` cells looser than ``refine_above``
    are re-bounded on the full box (default ``math.inf``: none; the pieces meet the goal)."""
    start = time.perf_counter()
    f = frequency_cells(f_lo, f_hi, cells)
    me = modal if modal is not None else modal_enclosure(box)
    assert me.piece_wr is not None
    w = 2 * numeric.constant("pi", f) * f  # rad/s, enclosed
    wr_all = me.omega_r.outer  # holds every piece's wr enclosure (they are intersected with it)
    th_lo = float(np.min(_lo(w / wr_all))) * (1 - 1e-6)
    th_hi = float(np.max(_hi(w / wr_all))) * (1 + 1e-6)
    w_cells = Interval(_lo(w), _hi(w))
    gain_forms = _frequency_forms(_magnitude, th_lo, th_hi, me.box["zeta"], [-a for a in GAIN_POWERS])
    inner = _attained(_gain_db_shape, me, "f", f, {})
    outer, _ = _outer_tube(me, gain_forms, w_cells, interval("1"), GAIN_POWERS, inner, _to_db, refine_rounds)
    gain = _assemble("G_db", "dB", f, outer, inner, start)
    gain = _refine_full("G_db", me, "f", f, {}, gain, refine_above)
    gain = _provable(me, gain_forms, w_cells, interval("1"), GAIN_POWERS, gain, _to_db)

    start = time.perf_counter()
    phase_forms = _frequency_forms(_phase_profile, th_lo, th_hi, me.box["zeta"], [0])
    inner = _attained(_phase_shape, me, "f", f, {})
    outer, _ = _outer_tube(me, phase_forms, w_cells, None, (0,), inner, rounds=0)
    phase = _assemble("G_phase", "rad", f, outer, inner, start)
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


# --------------------------------------------------------------------------- sine tubes
#: The box entry that stands for the normalised sine response in :func:`_sine_form`.
SHAPE = "sine_shape"


def _sine_form(name: str) -> Callable[[Mapping[str, Any]], Any]:
    """``F(p) = u p[SHAPE] (K dq/dy) + q|_{y=0}`` (:func:`robustpiezo.model.sine_form`, the
    unit of ``name``): the quantity itself when ``p[SHAPE]`` is the normalised sine
    response ``y_sine/(K u)`` of ``p``."""

    def form(p: Mapping[str, Any]) -> Any:
        return model.sine_form(name, p, p[SHAPE])

    return form


#: Sub-cells per time cell of a sine tube (the normalised response enclosed on each).
SINE_SUBCELLS = 4
#: The first sub-cell of a sine tube, where the response starts from rest (``eta`` is
#: ``W t`` minus its transient, which an interval evaluation does not cancel), is cut
#: into this many more, halving towards ``t = 0``.
SINE_FIRST_HALVINGS = 12
#: The bound engine's batches per sub-cell of a sine tube (an iteration budget, no clock).
SINE_ITERATIONS = 20
#: Margin of the sine tubes' JSON claim beyond the printed tube, as a share of the cell's
#: attained width (``robustpiezo verify`` bisects towards the bound and needs room).
SINE_PROVABLE_MARGIN = 0.005


def _sine_subcells(t: Interval, subcells: int) -> tuple[Interval, np.ndarray]:
    """Sub-cells of the cells ``t`` and the cell of each: ``subcells`` equal parts per
    cell, the first part of a cell starting at 0 halved :data:`SINE_FIRST_HALVINGS` times
    towards 0. Neighbours share their float edge, so the sub-cells cover each cell
    (edges clipped into the cell and made non-decreasing against float rounding)."""
    lo_k, hi_k = t.lo.astype(float), t.hi.astype(float)
    edges = lo_k[:, None] + np.linspace(0.0, 1.0, subcells + 1)[None, :] * (hi_k - lo_k)[:, None]
    edges[:, 0], edges[:, -1] = lo_k, hi_k
    edges = np.maximum.accumulate(np.clip(edges, lo_k[:, None], hi_k[:, None]), axis=1)
    s_lo, s_hi, owner = [], [], []
    for k in range(lo_k.size):
        e = edges[k]
        if lo_k[k] == 0.0 and SINE_FIRST_HALVINGS:
            e = np.concatenate([[0.0], e[1] * 0.5 ** np.arange(SINE_FIRST_HALVINGS, 0, -1), e[1:]])
        s_lo.append(e[:-1])
        s_hi.append(e[1:])
        owner.append(np.full(e.size - 1, k))
    return Interval(np.concatenate(s_lo), np.concatenate(s_hi)), np.concatenate(owner)


def _sine_shape(x: Interval, zeta: Interval, wt: Interval, theta: Interval) -> Interval:
    """An enclosure of the normalised sine response ``eta`` over the sub-cells (``x = W/wr``,
    ``W t`` and ``theta = wr t`` enclosed per sub-cell, ``zeta`` the damping box): its interval
    evaluation intersected with the a-priori bounds ``|eta| <= x theta^3/6`` and, early on,
    ``eta >= 0`` (:func:`robustpiezo.physics.dynamics.normalised_sine_envelope`). Near
    ``t = 0`` the evaluation loses ``eta ~ x theta^3/6`` in the cancellation of the steady
    state and the transient (each ~``2 zeta x`` over the damping box: the first cell of the
    ``uo`` tube was ~0.026 V below its attained ~0 before), where the bounds are tight.
    Sound: each of the three is an enclosure of ``eta`` at every real point of the
    sub-cell and the box (the envelope's upper end rounded up by the interval kernel), so
    their intersection is one too."""
    eta = dynamics.normalised_sine_response(wt, x, zeta, theta)
    env = dynamics.normalised_sine_envelope(x, theta).hi
    floor = np.where(dynamics.sine_is_nonnegative(x, theta), 0.0, -env)
    return Interval(np.maximum(eta.lo, floor), np.minimum(eta.hi, env))


def sine_tube(
    name: str, box: Mapping[str, Any] | Any, duration: float, cells: int = 10, subcells: int = SINE_SUBCELLS
) -> Tube:
    """Tube of ``uo_sine`` (V) or ``yhat_error_sine`` (m) under ``u = p["u"] sin(2 pi p["f"] t)``
    over ``cells`` equal cells of ``[0, duration]`` (s) and the whole ``box``.

    Why a direct bound is loose: the observer error is ``yhat(uo(y)) - y``, the tip
    deflection ``y`` ~300 um read twice (through the charge and subtracted) to leave
    ~120 um, ``K`` and ``dp`` reading the same thicknesses, ``L`` and compliances, and
    the time entering through ``sin(W t)`` over 0.63 rad per cell: the bound engine on
    all 16 variables stops at 1.15 x the attained width at a point ``t`` and 1.44 x over
    a cell (README "Dynamics"). Method: the quantity is affine in the deflection,
    ``q = y_sine dq/dy + q|_{y=0}`` with ``y_sine = K u eta`` (:func:`robustpiezo.model.sine_form`,
    ``eta`` the :func:`~robustpiezo.physics.dynamics.normalised_sine_response` of
    ``(W t, W/wr, zeta, wr t)``); ``eta`` is the one part that depends on the time at the
    scale of a cell, and it depends on the parameters only through ``wr`` (weakly: ``W/wr``
    ~2e-3, a transient that decays as ``exp(-zeta wr t)``). So ``q(p, t) = F(p, t, eta)``,
    ``F = u eta (K dq/dy) + q|_{y=0}`` affine in ``eta``. Each cell is cut into sub-cells
    ``T_j`` (:func:`_sine_subcells`); ``eta`` is enclosed over ``T_j`` in interval
    arithmetic with ``wr`` in its enclosure over the box (bound engine), ``[eta_j]``; the
    bound engine then encloses ``F`` over ``box x T_j x [eta_j]``, ``eta`` one more
    variable (it finds ``F`` monotone in most parameters: ``K dq/dy`` is, the value at rest is).

    Sound: for a real point ``p`` and ``t`` in ``T_j``, ``wr(p)`` lies in the enclosure
    of ``wr``, so ``eta(W t, W/wr(p), zeta, wr(p) t)`` lies in ``[eta_j]`` (every operation
    rounded outward), and ``q(p, t) = F(p, t, eta)`` with ``(p, t, eta)`` in the engine's
    box, so in its outer bound. The sub-cells cover the cell: the hull of their bounds
    encloses the cell. Only the coupling of ``eta`` to the other parameters through
    ``wr`` and the time is given up. Attained values: real points (the engine's extreme
    points of ``F`` without ``eta``, ``zeta`` also at its ends), ``t`` searched in the cell on
    the quantity in floats, the chosen points re-evaluated in interval arithmetic (a
    maximum keeps the lower end of the point enclosure, a minimum the upper end); ``q``
    is continuous on the connected box x cell, so every value between them is attained.
    The JSON claims the tube widened by :data:`SINE_PROVABLE_MARGIN` (``Tube.provable``),
    which ``robustpiezo verify`` re-proves on the quantity itself."""
    if name not in model.AFFINE_IN_DEFLECTION:
        raise ValueError(f"sine_tube: {name!r} is not one of {sorted(model.AFFINE_IN_DEFLECTION)}")
    if isinstance(subcells, bool) or not isinstance(subcells, int) or not 1 <= subcells <= 64:
        raise InputError("subcells", subcells, "sub-cells per cell", "must be a whole number in [1, 64]")
    q = model.QUANTITIES[name]
    start = time.perf_counter()
    t = time_cells(duration, cells)
    b = as_box(box)
    for key in ("u", "f", "zeta"):
        if key not in b:
            raise KeyError(f"the box has no {key!r} (the sine drive's amplitude V, frequency Hz, the damping ratio)")
    # the quantity's own checks and refusals (values, t < Rp0 Cp0, zeta), once on the whole box
    q.func(b | {"t": Interval(0.0, float(duration))})
    n = int(t.lo.size)
    sub, owner = _sine_subcells(t, subcells)
    modal = {k: v for k, v in b.items() if k not in _NOT_MODAL}
    wr = bound(model.QUANTITIES["omega_r"].func, modal, local=False).outer
    w = 2 * numeric.constant("pi", b["f"]) * b["f"]  # rad/s, enclosed
    with np.errstate(all="ignore"):
        eta = _sine_shape(w / wr, b["zeta"], w * sub, wr * sub)
    boxes = [b | {"t": sub[j], SHAPE: Interval(float(eta.lo[j]), float(eta.hi[j]))} for j in range(owner.size)]
    encs = bound_many(
        _sine_form(name), boxes, ratio_goal=1.0005, max_iter=SINE_ITERATIONS, samples=16, batch=16, local=False
    )
    o_lo, o_hi = np.full(n, np.inf), np.full(n, -np.inf)
    np.minimum.at(o_lo, owner, np.array([float(e.outer.lo) for e in encs]))
    np.maximum.at(o_hi, owner, np.array([float(e.outer.hi) for e in encs]))
    i_lo, i_hi, argmin, argmax = _sine_attained(q.func, b, t, encs, owner)
    tube = _assemble(name, q.unit, t, (o_lo, o_hi), (i_lo, i_hi), start)
    margin = SINE_PROVABLE_MARGIN * (tube.attained.hi - tube.attained.lo)
    # the witness points reach the attained ends as reported unless _assemble made a cell
    # whose attained range is thinner than the rounding of its points a point (none on the
    # default box): then no point can witness both ends, none are kept, and verify rejects
    # the JSON result (no witness point per cell) rather than trust an unproved range
    kept = np.array_equal(tube.attained.lo, i_lo) and np.array_equal(tube.attained.hi, i_hi)
    return dataclasses.replace(
        tube,
        provable=Interval(tube.codomain.lo - margin, tube.codomain.hi + margin),
        witnesses=(argmin, argmax) if kept else None,
    )


def _sine_attained(
    f: Callable[[Mapping[str, Any]], Any],
    b: Mapping[str, Interval],
    t: Interval,
    encs: Sequence[Enclosure],
    owner: np.ndarray,
    grid: int = 33,
    rounds: int = 4,
) -> tuple[np.ndarray, np.ndarray, tuple[dict[str, float], ...], tuple[dict[str, float], ...]]:
    """Values ``f`` attains in each cell of ``t`` over the box ``b`` (:func:`sine_tube`):
    per cell and side, the engine's extreme points of its sub-cells (``owner``: the cell
    of each enclosure of ``encs``), ``zeta`` also at its ends, ``t`` on a grid of the cell
    zoomed ``rounds`` times (floats choose points), then the best point re-evaluated in
    interval arithmetic at the real point. Returns the attained lower and upper ends per
    cell and the points (varied parameters and ``t``) where they are reached: ``f`` at
    the point encloses values at or below the lower end (at or above the upper one)."""
    n = int(t.lo.size)
    lo_k, hi_k = t.lo.astype(float), t.hi.astype(float)
    names = [k for k in encs[0].argmax if k not in ("t", SHAPE)]
    consts = {k: float(v.mid()) for k, v in b.items() if k not in names}
    z_ends = _inside_bounds(b["zeta"])
    out: dict[int, np.ndarray] = {}
    points: dict[int, tuple[dict[str, float], ...]] = {}
    for side in (+1, -1):
        # candidate rows: (cell, sub-cell's extreme point, zeta choice)
        rows, pts = [], {k: [] for k in names}
        zetas = []
        for j, k in enumerate(owner):
            arg = encs[j].argmax if side > 0 else encs[j].argmin
            for z in {arg.get("zeta", z_ends[0]), *z_ends}:
                rows.append(int(k))
                zetas.append(z)
                for name in names:
                    pts[name].append(arg[name])
        rows_a = np.array(rows)
        cols = {k: np.array(v)[:, None] for k, v in pts.items()}
        if "zeta" in cols:
            cols["zeta"] = np.array(zetas)[:, None]
        a, c = lo_k[rows_a], hi_k[rows_a]
        best = 0.5 * a + 0.5 * c
        g = np.linspace(0.0, 1.0, grid)
        for _ in range(rounds):
            ts = np.concatenate([a[:, None] + g[None, :] * (c - a)[:, None], best[:, None]], axis=1)
            ts = np.clip(ts, lo_k[rows_a][:, None], hi_k[rows_a][:, None])  # in the cell despite rounding
            with np.errstate(all="ignore"):
                v = np.asarray(f({**consts, **cols, "t": ts}), dtype=float) * side
            v = np.where(np.isfinite(v), v, -np.inf)
            best = ts[np.arange(rows_a.size), np.argmax(v, axis=1)]
            step = (c - a) / (grid - 1)
            a, c = np.maximum(best - 2 * step, lo_k[rows_a]), np.minimum(best + 2 * step, hi_k[rows_a])
        with np.errstate(all="ignore"):
            v = np.asarray(f({**consts, **{k: x[:, 0] for k, x in cols.items()}, "t": best}), dtype=float) * side
        v = np.where(np.isfinite(v), v, -np.inf)
        # the best row of each cell
        order = np.lexsort((-v, rows_a))
        first = order[np.r_[0, np.flatnonzero(np.diff(rows_a[order])) + 1]]
        real: dict[str, Any] = dict(b)
        real.update({k: Interval(x[first, 0]) for k, x in cols.items()})
        real["t"] = Interval(best[first])
        val = f(real)
        out[side] = np.broadcast_to(val.lo if side > 0 else val.hi, (n,)).astype(float)
        points[side] = tuple(
            {**{k: float(x[first[c], 0]) for k, x in cols.items()}, "t": float(best[first[c]])} for c in range(n)
        )
    return out[-1], out[+1], points[-1], points[+1]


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
        """Read the ``[dynamics]`` table (numbers or decimal strings; V, s, counts), every
        field checked before any work: the amplitude in the drive's plausible range, the
        spans finite and > 0 within :data:`SETTING_LIMITS`, every grid whole, >= 1 (0 for
        ``sine_cells``: not computed) and within the memory estimate (:func:`_check_grid`)."""
        from robustpiezo import inputs

        known = {"amplitude", "periods", "time_cells", "decades", "frequency_cells", "sine_duration", "sine_cells"}
        extra = set(data) - known
        if extra:
            raise InputError("dynamics", sorted(extra), "", f"unknown key(s); known: {sorted(known)}")
        d = cls()
        amplitude = data.get("amplitude", d.amplitude)
        a = inputs.exact_number(amplitude, "dynamics.amplitude", "step amplitude", "V")
        inputs.plausible("u", a, a, "dynamics.amplitude", inputs.shown(amplitude))
        if a == 0:
            raise InputError("dynamics.amplitude", inputs.shown(amplitude), "V", "a 0 V step has no response to bound")
        spans = {}
        for name, unit in SETTING_UNITS.items():
            x = inputs.exact_number(data.get(name, getattr(d, name)), f"dynamics.{name}", unit=unit)
            top = SETTING_LIMITS[name]
            if not 0 < x <= top:
                raise InputError(f"dynamics.{name}", float(x), unit, f"must be > 0 and <= {top:g}")
            spans[name] = float(x)
        # the sine drive's times are model inputs (time since the integrator reset)
        inputs.plausible("t", Fraction(0), Fraction(spans["sine_duration"]), "dynamics.sine_duration")
        cells = {}
        for name, least, unit in (
            ("time_cells", 1, "time cells"),
            ("frequency_cells", 1, "frequency cells"),
            ("sine_cells", 0, "time cells"),
        ):
            n = inputs.integer(data.get(name, getattr(d, name)), f"dynamics.{name}", least, 10**9, unit)
            if n:
                _check_grid(f"dynamics.{name}", n, _BYTES_PER_CELL, unit)
            cells[name] = n
        text_ = amplitude.strip() if isinstance(amplitude, str) else str(amplitude)
        return cls(
            text_,
            spans["periods"],
            cells["time_cells"],
            spans["decades"],
            cells["frequency_cells"],
            spans["sine_duration"],
            cells["sine_cells"],
        )


#: Units of the ``[dynamics]`` spans.
SETTING_UNITS = {"periods": "periods of the first mode", "decades": "decades", "sine_duration": "s"}
#: Largest accepted ``[dynamics]`` spans: a step tube over a million periods, an envelope
#: six decades each side of the resonance (the single-mode model says nothing that far
#: away; further, the frequencies leave the range the kernel evaluates sensibly), a sine
#: drive up to the plausible range of ``t`` (1e7 s).
SETTING_LIMITS = {"periods": 1e6, "decades": 6.0, "sine_duration": 1e7}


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
        names = ("uo_sine", "yhat_error_sine")
        sine = tuple(sine_tube(name, drive, settings.sine_duration, settings.sine_cells) for name in names)
    return DynamicsReport(q, step, gain, phase, settings, sine)


def _reads(name: str) -> set[str]:
    """Parameters a modal quantity reads (zeta only when it enters)."""
    modal = {"L", "w", "hah", "hal", "hs", "d31a", "s11a", "rho_a", "d31s", "s11s", "rho_s"}
    return modal if name in ("K", "f_r") else modal | {"zeta"}


def _provable_line(tube: Tube, unit: str, what: str) -> str:
    """The summary line for the tube the JSON claims (``tube.provable``, in ``unit``): its
    hull rounded outward and its cell ratios (claimed width / attained width)."""
    from .formatting import format_enclosure

    p = tube.provable
    pr = (p.hi - p.lo) / (tube.attained.hi - tube.attained.lo)
    hull = Interval(float(np.min(p.lo)), float(np.max(p.hi)))
    return (
        f"  the JSON claims {what}: guaranteed "
        f"{format_enclosure(hull, unit, kind='outer', with_unit=True)}; "
        f"ratio worst {pr.max():.4f}, median {np.median(pr):.4f}"
    )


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
        if tube.provable is not None:
            # the JSON claims the looser tube verify can re-prove: say how much looser
            lines.append(_provable_line(tube, unit, "the tube verify re-proves"))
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
        if tube.provable is not None:
            lines.append(_provable_line(tube, unit, "(verify re-proves it)"))
    return lines


# --------------------------------------------------------------------------- the JSON result
#: The tubes whose cells' attained ranges the JSON claims at witness points (stored per
#: cell). The first-mode tubes' attained values come from real points of the ``(K, wr)``
#: frontier (evaluated through the modal shapes, in dB for the gain) and from the
#: full-box refinement; those points are not kept, so their attained ranges stay
#: informative (the coverage says so). Claiming them needs the points kept per cell
#: and the attained ends re-evaluated on the quantity itself at them (not done).
WITNESSED_TUBES = ("uo_sine", "yhat_error_sine")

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


def _claimed(tube: Tube) -> Interval:
    """What the JSON result claims for each cell: :attr:`Tube.provable` when the tube has
    one (an enclosure ``verify`` re-proves), else the codomain."""
    return tube.provable if tube.provable is not None else tube.codomain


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
            "outer": np.column_stack([_claimed(tube).lo, _claimed(tube).hi]),
            "inner": np.column_stack([tube.attained.lo, tube.attained.hi]),
            "elapsed_s": tube.elapsed,
        }
        if tube.witnesses is not None:
            # per cell, the real points where the attained ends are reached (claimed)
            tubes[tube.quantity]["argmin"], tubes[tube.quantity]["argmax"] = (list(w) for w in tube.witnesses)
    payload = results.jsonable(
        {
            "settings": dict(report.settings.__dict__),
            "uncertain": sorted(set(uncertain)),
            "modal": {
                name: {
                    "unit": model.QUANTITIES[name].unit,
                    "outer": e.outer,
                    "inner": e.inner,
                    "argmin": dict(e.argmin),
                    "argmax": dict(e.argmax),
                }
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
    # each modal quantity's attained (inner) ends at its witness points (the engine's
    # argmin / argmax, parts of the declared box): the point's enclosure lies at or
    # beyond the end (results: a claim with parts = "witness")
    for name, e in payload["modal"].items():
        inner_lo, inner_hi = (float(x) for x in e["inner"])
        for key, target in (("argmin", (-math.inf, inner_lo)), ("argmax", (inner_hi, math.inf))):
            point = e.get(key)
            if not isinstance(point, dict) or not point:
                continue  # no witness: the coverage rejects the payload (dynamics_coverage)
            claims.append(
                {
                    "label": f"{name} attains its {key[3:]} end at payload.modal.{name}.{key}",
                    "quantity": name,
                    "box": {k: (float(v), float(v)) for k, v in point.items()},
                    "parts": "witness",
                    "within": target,
                }
            )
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
    # each sine tube cell's attained ends at their witness points (a part of the declared
    # box and a t of the cell: dynamics_coverage checks both), as the modal ones above
    for name, tube in payload["tubes"].items():
        if name not in WITNESSED_TUBES:
            continue
        for key, col in (("argmin", 0), ("argmax", 1)):
            points = tube.get(key)
            if not isinstance(points, list):
                continue  # no witnesses: the coverage rejects the payload (dynamics_coverage)
            for k, (point, inner) in enumerate(zip(points, tube["inner"], strict=False)):
                end = float(inner[col])
                claims.append(
                    {
                        "label": f"{name} cell {k} attains its {key[3:]} end at payload.tubes.{name}.{key}[{k}]",
                        "quantity": name,
                        "box": _tube_fixed(name, settings) | {n: (float(v), float(v)) for n, v in point.items()},
                        "parts": "witness",
                        "within": (-math.inf, end) if col == 0 else (end, math.inf),
                    }
                )
    return [results.encode_claim(c, f"claims[{i}]") for i, c in enumerate(claims)]


def dynamics_coverage(env: Any) -> Any:
    """What a dynamics payload asserts, for ``verify`` (:class:`robustpiezo.results.Coverage`).

    Required: :func:`dynamics_claims` (every modal enclosure and its attained ends, every
    given enclosure, every cell's outer bound of every tube, the sine tube cells' attained
    ends). Checked: the tubes are those the settings ask for, with the settings' numbers
    of cells, tiling their range without a gap (time tubes from 0); every attained range
    lies in its guaranteed one; the uncertain parameters listed are the declared
    tolerances; the sine tubes' witness points (one per cell and end, its ``t`` in the
    cell, setting only declared tolerances and ``t``). Informative: the first-mode tubes'
    attained (inner) ranges (values at points the analysis found and does not store),
    the run times.
    """
    from .results import Coverage, ResultError, witness_problems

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
        cov.problems += witness_problems([(f"payload.modal.{name}", modal[name])], env.tolerances)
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
        if name in WITNESSED_TUBES:
            _check_cell_witnesses(name, tubes[name], cells, env.tolerances, cov.problems)
    _check_described(env, settings, modal, tubes, arrays, cov.problems)
    tube_text = ", ".join(
        f"{name} over {len(a['cells'])} cells of [{float(a['cells'][0, 0])!r}, {float(a['cells'][-1, 1])!r}] "
        f"{'Hz' if tubes[name]['coordinate'] == 'f' else 's'}"
        for name, a in arrays.items()
    )
    cov.statement.append(f"modal enclosures {', '.join(sorted(modal))}; the outer bound of every cell: {tube_text}")
    cov.statement.append("the modal quantities' attained (inner) ends: each at its witness point (argmin, argmax)")
    witnessed = sorted(set(WITNESSED_TUBES) & set(tubes))
    if witnessed:
        cov.statement.append(
            f"the attained (inner) ends of every cell of {', '.join(witnessed)}: each at its witness point"
            " (argmin, argmax: a part of the declared box and a t of the cell)"
        )
    first_mode = sorted(set(tubes) - set(WITNESSED_TUBES))
    cov.informative.append(
        f"attained (inner) ranges of the cells of {', '.join(first_mode)} (found at points of the (K, omega_r)"
        " frontier and by the full-box refinement, which the result does not store); run times"
    )
    return cov


def _check_cell_witnesses(
    name: str, tube: Mapping[str, Any], cells: np.ndarray, tolerances: Mapping[str, Any], problems: list[str]
) -> None:
    """A witnessed tube's ``argmin``/``argmax``: one point per cell, each setting only declared
    tolerances and ``t``, its ``t`` inside the cell (exact float comparison): the claim
    :func:`dynamics_claims` makes at it is then about a part of the declared box in the cell."""
    for key in ("argmin", "argmax"):
        points = tube.get(key)
        if not isinstance(points, list) or len(points) != cells.shape[0]:
            problems.append(
                f"payload.tubes.{name}.{key}: no witness point per cell for the attained ranges (a result written"
                " before attained ends were claimed: write it again)"
            )
            continue
        for k, point in enumerate(points):
            if not isinstance(point, dict) or "t" not in point:
                problems.append(f"payload.tubes.{name}.{key}[{k}]: a witness point with its time t is needed")
                continue
            stray = sorted(set(point) - set(tolerances) - {"t"})
            if stray:
                problems.append(f"payload.tubes.{name}.{key}[{k}] sets {stray}: not declared tolerances nor t")
            t = point["t"]
            if not (isinstance(t, (int, float)) and not isinstance(t, bool) and cells[k, 0] <= t <= cells[k, 1]):
                problems.append(f"payload.tubes.{name}.{key}[{k}].t = {t!r} is not in the cell {cells[k].tolist()}")


#: Relative slack of the settings' range check: the writer's range comes from the mid of
#: another enclosure of omega_r than the payload's (both hold its true range), in floats.
_RANGE_SLACK = 1e-6


def _check_described(
    env: Any,
    settings: DynamicsSettings,
    modal: Mapping[str, Any],
    tubes: Mapping[str, Any],
    arrays: Mapping[str, Mapping[str, np.ndarray]],
    problems: list[str],
) -> None:
    """What a dynamics payload says about its numbers besides the claims, checked for
    :func:`dynamics_coverage`: the shared box holds, for every parameter that is not a
    declared tolerance, its stored value (the claims are proved on the box, the reader
    reads ``parameters``); each unit is the quantity's (the numbers are SI); each tube's
    coordinate is the one its quantity reads; the step tube spans ``periods`` periods of
    the first mode and the Bode cells ``decades`` each side of ``f_r`` (the settings
    describe the tubes: ``2 pi / omega_r`` and ``f_r`` taken over :func:`verifier_omega_r`,
    an enclosure ``verify`` derives from the declared box itself: never the payload's
    ``given.omega_r``, which a forger may widen, a true but looser claim, to let the
    settings say more than the tubes cover)."""
    from fractions import Fraction

    from .results import decode_interval

    for k, v in env.data.get("box", {}).items():
        if k in env.tolerances:
            continue
        iv = decode_interval(v, f"{env.where}.box.{k}")
        lo, hi = float(iv.lo), float(iv.hi)
        x = env.parameters.get(k)
        thin = hi - lo <= 4 * float(np.spacing(max(abs(lo), abs(hi))))
        if x is None or not thin or not Fraction(lo) <= x <= Fraction(hi):
            problems.append(f"box.{k} is not the stored value of {k} (a parameter that is not a declared tolerance)")
    for part, entries in (("modal", modal), ("tubes", tubes)):
        for name, e in entries.items():
            unit = model.QUANTITIES[name].unit if name in model.QUANTITIES else None
            if unit is not None and e.get("unit") != unit:
                problems.append(f"payload.{part}.{name}.unit = {e.get('unit')!r}: {name} is in {unit}")
    for name, tube in tubes.items():
        coordinate = "f" if name.startswith("G_") else "t"
        if tube.get("coordinate") != coordinate:
            problems.append(f"payload.tubes.{name}.coordinate = {tube.get('coordinate')!r}: {name} reads {coordinate}")
    try:
        wr = verifier_omega_r(env.base_box)
    except (RobustPiezoError, ValueError, ArithmeticError) as exc:
        problems.append(f"the settings cannot be checked: no enclosure of omega_r over the declared box ({exc})")
        return
    wr_lo, wr_hi = float(wr.lo) * (1 - _RANGE_SLACK), float(wr.hi) * (1 + _RANGE_SLACK)
    wr_text = f"[{float(wr.lo)!r}, {float(wr.hi)!r}] (verify's own enclosure over the declared box)"
    if "y_step" in arrays and arrays["y_step"]["cells"].shape[0]:
        end = float(arrays["y_step"]["cells"][-1, 1])
        longest = settings.periods * 2 * math.pi / wr_lo if wr_lo > 0 else math.inf
        if not settings.periods * 2 * math.pi / wr_hi <= end <= longest:
            problems.append(
                f"payload.tubes.y_step: the cells end at {end!r} s, not after settings.periods = "
                f"{settings.periods!r} periods of the first mode (2 pi / omega_r, omega_r in {wr_text} rad/s)"
            )
    span2 = 10.0 ** min(2 * settings.decades, 300.0)  # (no float band spans 300 decades)
    for name in ("G_db", "G_phase"):
        if name not in arrays or not arrays[name]["cells"].shape[0]:
            continue
        f_lo, f_hi = float(arrays[name]["cells"][0, 0]), float(arrays[name]["cells"][-1, 1])
        if not 0 < f_lo < f_hi:
            continue  # not a band: reported as cells that do not tile a range
        centre = 2 * math.pi * math.sqrt(f_lo) * math.sqrt(f_hi)
        if not (abs(f_hi / f_lo / span2 - 1) <= _RANGE_SLACK and wr_lo <= centre <= wr_hi):
            problems.append(
                f"payload.tubes.{name}: the cells span [{f_lo!r}, {f_hi!r}] Hz, not settings.decades = "
                f"{settings.decades!r} decade(s) each side of f_r (omega_r in {wr_text} rad/s)"
            )


def verifier_omega_r(box: Mapping[str, Interval]) -> Interval:
    """``verify``'s own enclosure of ``omega_r`` (rad/s, Eq. 6) over ``box`` (the declared
    box: stored parameters and declared tolerances), by the enclosure engine with a fixed
    budget (4096 evaluations; the outer bound is guaranteed whenever the engine stops).
    The dynamics settings are checked against it, never against an enclosure the file
    states: a looser one, true, would widen the check."""
    sub = {k: v for k, v in box.items() if k in _reads("omega_r")}
    func = model.QUANTITIES["omega_r"].func
    return bound_many(func, [sub], ratio_goal=1.001, samples=16, local=False, max_evaluations=4096)[0].outer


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
        from .results import verify_hint

        print(f"result written to {args.json} {verify_hint(args.json)}")
    return 0
