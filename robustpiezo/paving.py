"""Robust set inversion: a vectorised, level-synchronous paving engine (SIVIA with quantifiers).

Problem
-------
Design variables ``x`` in a box ``X`` (continuous ranges, or finite sets of choices such
as the commercial PVDF thicknesses), constraints ``g_k(x, p) in [lo_k, hi_k]`` and
uncertain parameters ``p`` in a box ``P``. The engine paves the *robust* feasible set

    S = {x in X : g_k(x, p) in [lo_k, hi_k] for every k and every p in P}

into boxes that are

* ``inside``: every constraint holds for the whole box and the whole ``P`` (guaranteed);
* ``outside``: for some constraint there is a point ``p*`` of ``P`` at which the
  constraint fails *everywhere* in the box, so no design of the box is robust;
* ``boundary``: undecided at the resolution ``eps`` (per variable, in its own unit), or
  not yet processed when the run stopped early.

Quantifiers (why robustpiezo decides the parameter band that plain SIVIA cannot)
------------------------------------------------------------------------------
Plain SIVIA with ``P`` as interval constants calls a box outside only when the constraint
fails for *every* ``p``; the designs that fail for *some* ``p`` are never decided and get
bisected down to ``eps``. Here the outside test evaluates the constraint at one point
``p*`` of ``P`` (the worst corner where ``g`` is monotone in ``p_j``, the midpoint
otherwise). Monotonicity comes from enclosures of the partial derivatives over the
box times ``P`` (``robustpiezo.autodiff.value_and_gradient``, or a constraint's own
``gradient`` hook). When
``dg/dp_j`` has one sign on ``X x P``, ``min_P g(x, p)`` is attained at the ``p_j`` end
for every ``x`` of the box, so evaluating there removes the dependency problem of ``P``
entirely; when ``dg/dx_i`` has one sign the range over the box is attained on a face,
which is evaluated instead of the box (monotonicity test of the bound engine).

For every constraint and every box this gives four enclosures (two for one-sided
constraints), evaluated for the whole level in ONE call of the constraint:

* ``E_min``: ``g`` on (x-face minimising g) x (P-face minimising g): its lower bound is a
  lower bound of ``g`` on box x ``P``  -> inside test against ``lo_k``;
* ``E_fail_lo``: ``g`` on (x-face maximising g) x ``{p*_min}``: if its upper bound is
  ``< lo_k``, the point ``p*_min`` violates the constraint on the whole box -> outside;
* ``E_max`` and ``E_fail_hi`` symmetrically for ``hi_k``.

Points ``p*`` are taken inside ``inner`` bounds of ``P`` (floats proved to lie in the true
tolerance box) so that "some p violates" is a statement about a real parameter value.
Non-monotone parameters whose interval blocks the inside test are bisected (``P``
sub-boxes, ``param_splits``): a box is inside when it is inside for every sub-box.

Engine
------
Boxes are float64 arrays ``lo, hi`` of shape ``(n, d)``; each level is classified in
chunks of at most ``chunk`` boxes (one kernel call each, ``Interval`` arrays of shape
``(n,)`` per variable), decided boxes are streamed to compact arrays and only the
frontier is kept, and the undecided boxes are bisected (level-synchronous) along the
variable with the largest smear ``|dg/dx_i| * width_i`` among those wider than their
``eps``; a variable that no undecided constraint depends on (derivative exactly 0) is
never bisected. While the frontier is small it is bisected again before the next
classification (a level costs about as much for ten boxes as for a thousand). The
boundary boxes left at ``eps`` are finally cut across the boundary by a few directional
bisections (``refine_slices``), so the boundary ends thinner than ``eps``. Long runs
show a progress line on stderr and stop early on ``max_seconds``/``max_boxes``/Ctrl-C:
the unfinished frontier is reported as boundary, never dropped (``Paving.complete`` is
then False). With ``workers > 1`` the frontier, once large enough, is dealt out to
worker processes (fork) that keep their share to the end: the same boxes as one
process gives, in another order.
"""

from __future__ import annotations

import contextlib
import io
import itertools
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .files import save_figure, write_bytes
from .intervals import Interval

__all__ = [
    "BOUNDARY",
    "INSIDE",
    "OUTSIDE",
    "Constraint",
    "Paving",
    "Problem",
    "Uncertain",
    "Variable",
    "available_memory",
    "estimate_boxes",
    "pave",
]

INSIDE, OUTSIDE, BOUNDARY = 1, -1, 0


# ----------------------------------------------------------------------------- data
@dataclass(frozen=True)
class Variable:
    """One design variable.

    ``lo, hi``: the range in SI ``unit``; ``eps``: the resolution in the same unit (a box
    narrower than ``eps`` in every variable is not bisected further). ``choices``: a finite
    set of values instead of a range (then ``lo, hi, eps`` are ignored and derived).
    ``display_unit``/``display_scale``: how plots and tables show the variable
    (value_in_display = value / display_scale, e.g. ``"mm", 1e-3``).
    """

    name: str
    lo: float
    hi: float
    eps: float
    unit: str = ""
    display_unit: str | None = None
    display_scale: float = 1.0
    choices: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.choices is not None:
            if len(self.choices) == 0:
                raise ValueError(f"variable {self.name}: empty set of choices")
            vals = [float(c) for c in self.choices]
            if any(not math.isfinite(v) for v in vals):
                raise ValueError(f"variable {self.name}: non-finite choice in {self.choices!r} {self.unit}")
            object.__setattr__(self, "choices", tuple(sorted(set(vals))))
            object.__setattr__(self, "lo", min(vals))
            object.__setattr__(self, "hi", max(vals))
            object.__setattr__(self, "eps", math.inf)
            return
        lo, hi, eps = float(self.lo), float(self.hi), float(self.eps)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError(f"variable {self.name}: range [{lo!r}, {hi!r}] {self.unit} is not finite")
        if not lo < hi:
            raise ValueError(f"variable {self.name}: empty or inverted range [{lo!r}, {hi!r}] {self.unit}")
        if not (eps > 0 and math.isfinite(eps)):
            raise ValueError(f"variable {self.name}: eps = {eps!r} {self.unit} must be > 0 and finite")
        if eps > hi - lo:
            raise ValueError(
                f"variable {self.name}: eps = {eps!r} {self.unit} is larger than the range width {hi - lo!r}"
            )
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "eps", eps)

    @property
    def discrete(self) -> bool:
        return self.choices is not None

    @property
    def label(self) -> str:
        unit = self.display_unit if self.display_unit is not None else self.unit
        return f"{self.name} [{unit}]" if unit else self.name


@dataclass(frozen=True)
class Uncertain:
    """An uncertain parameter ``p`` in ``[lo, hi]`` (SI unit), quantified "for every p".

    ``lo, hi`` enclose the true range (outer, used by the inside test). ``inner_lo,
    inner_hi`` are floats proved to lie in the true range (used to pick the points ``p*``
    of the outside test); they default to ``lo, hi`` when those are the exact range.
    ``nominal``: the nominal value (an enclosure), used by the nominal paving.
    """

    name: str
    lo: float
    hi: float
    inner_lo: float | None = None
    inner_hi: float | None = None
    nominal: Any = None
    unit: str = ""

    def __post_init__(self) -> None:
        lo, hi = float(self.lo), float(self.hi)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(f"uncertain parameter {self.name}: bad range [{lo!r}, {hi!r}] {self.unit}")
        ilo = lo if self.inner_lo is None else float(self.inner_lo)
        ihi = hi if self.inner_hi is None else float(self.inner_hi)
        if ilo > ihi:  # a 1-ulp range whose inner rounding crosses: use the midpoint
            ilo = ihi = 0.5 * lo + 0.5 * hi
        if not (lo <= ilo <= ihi <= hi):
            raise ValueError(f"uncertain parameter {self.name}: inner [{ilo!r}, {ihi!r}] not inside [{lo!r}, {hi!r}]")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "inner_lo", ilo)
        object.__setattr__(self, "inner_hi", ihi)
        if self.nominal is None:
            object.__setattr__(self, "nominal", Interval(lo + 0.5 * (hi - lo)))


GradientFn = Callable[[Mapping[str, Any], Sequence[str]], tuple[Any, dict[str, Any]]]


@dataclass(frozen=True)
class Constraint:
    """``lo <= func(p) <= hi`` for every uncertain parameter and every ``forall`` input.

    ``func`` takes ONE mapping (design variables, uncertain parameters, fixed values and
    this constraint's ``given``/``forall`` inputs, all by name) and is written once for
    every number kind (it is called with ``Interval`` arrays of shape ``(n,)``).
    ``given``: fixed inputs of this constraint (e.g. ``{"u": 100}``), floats or
    ``Interval`` enclosures. ``forall``: extra universally quantified inputs, e.g. the
    stroke ``{"y": (-ymax, ymax)}`` or the horizon ``{"t": (0, T)}``, as ``Uncertain``
    or ``(lo, hi)`` pairs. ``gradient``: optional ``(mapping, wrt) -> (value, partials)``
    hook with the contract of ``robustpiezo.autodiff.value_and_gradient`` for this
    function; ``use_gradient=False`` disables monotonicity for this constraint. ``unit``
    and ``scale`` describe the quantity (``scale`` normalises margins).
    """

    name: str
    func: Callable[[Mapping[str, Any]], Any]
    lo: float = -math.inf
    hi: float = math.inf
    unit: str = ""
    given: Mapping[str, Any] = field(default_factory=dict)
    forall: Mapping[str, Any] = field(default_factory=dict)
    gradient: GradientFn | None = None
    use_gradient: bool = True
    scale: float | None = None
    description: str = ""

    def __post_init__(self) -> None:
        lo, hi = float(self.lo), float(self.hi)
        if math.isnan(lo) or math.isnan(hi) or lo > hi or (lo == -math.inf and hi == math.inf):
            raise ValueError(f"constraint {self.name}: target [{lo!r}, {hi!r}] {self.unit} is empty or void")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        fa = {}
        for k, v in self.forall.items():
            fa[k] = v if isinstance(v, Uncertain) else Uncertain(k, *(float(b) for b in v))
        object.__setattr__(self, "forall", fa)
        if self.scale is None:
            finite = [abs(b) for b in (lo, hi) if math.isfinite(b) and b != 0]
            object.__setattr__(self, "scale", max(finite) if finite else 1.0)

    @property
    def text(self) -> str:
        if self.hi == math.inf:
            return f"{self.name} >= {self.lo:g} {self.unit}".rstrip()
        if self.lo == -math.inf:
            return f"{self.name} <= {self.hi:g} {self.unit}".rstrip()
        return f"{self.name} in [{self.lo:g}, {self.hi:g}] {self.unit}".rstrip()


@dataclass(frozen=True)
class Problem:
    """A robust design query: variables, constraints, uncertain box, fixed values.

    ``fixed`` maps the remaining parameters to floats or ``Interval`` enclosures (not
    quantified: an enclosure of one known value). ``param_splits`` cuts the listed
    uncertain parameters, and the listed ``forall`` inputs of the constraints (e.g. the
    stroke ``y`` or the horizon ``t``), into that many pieces: a box is inside when it is
    inside on every piece, outside when a point of one piece violates on the whole box.
    """

    variables: tuple[Variable, ...]
    constraints: tuple[Constraint, ...]
    uncertain: tuple[Uncertain, ...] = ()
    fixed: Mapping[str, Any] = field(default_factory=dict)
    param_splits: Mapping[str, int] = field(default_factory=dict)
    name: str = "design query"

    def __post_init__(self) -> None:
        object.__setattr__(self, "variables", tuple(self.variables))
        object.__setattr__(self, "constraints", tuple(self.constraints))
        object.__setattr__(self, "uncertain", tuple(self.uncertain))
        if not self.variables:
            raise ValueError("problem: no design variable")
        if not self.constraints:
            raise ValueError("problem: no constraint")
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            raise ValueError(f"problem: duplicate variable names {names}")
        clash = set(names) & ({u.name for u in self.uncertain} | set(self.fixed))
        if clash:
            raise ValueError(f"problem: {sorted(clash)} are both design variables and parameters")
        quantified = {u.name for u in self.uncertain} | {k for c in self.constraints for k in c.forall}
        for k, n in self.param_splits.items():
            if k not in quantified:
                raise ValueError(f"param_splits: {k!r} is not an uncertain parameter nor a forall input")
            if int(n) < 1:
                raise ValueError(f"param_splits[{k}] = {n!r} must be >= 1")

    def nominal(self) -> Problem:
        """The same query with every uncertain parameter fixed at its nominal value.

        The splits of the ``forall`` inputs are kept (they stay quantified)."""
        fixed = dict(self.fixed)
        fixed.update({u.name: u.nominal for u in self.uncertain})
        inputs = {k for c in self.constraints for k in c.forall}
        splits = {k: n for k, n in self.param_splits.items() if k in inputs and k not in fixed}
        return Problem(self.variables, self.constraints, (), fixed, splits, self.name + " (nominal)")


# ------------------------------------------------------------------ gradient provider
def _gradient_provider() -> GradientFn:
    """Value and partial-derivative enclosures: ``robustpiezo.autodiff.value_and_gradient``."""
    from .autodiff import value_and_gradient

    return value_and_gradient


# ---------------------------------------------------------------------- classification
def _as_bounds(x: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(x, Interval):
        return np.broadcast_to(x.lo, (n,)), np.broadcast_to(x.hi, (n,))
    a = np.broadcast_to(np.asarray(x, dtype=np.float64), (n,))
    return a, a


def _signs(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """+1 where ``[lo, hi] >= 0``, -1 where ``<= 0``, 0 where it straddles 0 or is unknown (NaN)."""
    with np.errstate(invalid="ignore"):
        s = np.where(lo >= 0, 1, np.where(hi <= 0, -1, 0)).astype(np.int8)
    s[np.isnan(lo) | np.isnan(hi)] = 0
    return s


@dataclass
class _Prepared:
    """A constraint ready for batch classification (flattened quantifier structure)."""

    c: Constraint
    var_names: list[str]
    cont: list[int]  # indices of continuous variables
    unc: list[Uncertain]  # problem's uncertain parameters plus the constraint's forall inputs
    pieces: list[tuple[np.ndarray, np.ndarray]]  # sub-boxes of the uncertain box (lo, hi arrays)
    inner: tuple[np.ndarray, np.ndarray]
    fixed: dict[str, Any]
    grad: GradientFn | None
    face_grad: bool = True  # derivative enclosures recomputed on the wide faces


def _prepare(problem: Problem, use_gradient: bool) -> list[_Prepared]:
    provider = _gradient_provider() if use_gradient else None
    out = []
    for c in problem.constraints:
        unc = list(problem.uncertain) + [u for u in c.forall.values()]
        lo = np.array([u.lo for u in unc])
        hi = np.array([u.hi for u in unc])
        # P sub-boxes: cartesian product of the requested splits (sound: they cover P),
        # uncertain parameters and this constraint's forall inputs alike (both are "for
        # every value"; a constraint without the named input is not split)
        pieces = [(lo, hi)]
        for j, u in enumerate(unc):
            m = int(problem.param_splits.get(u.name, 1))
            if m <= 1 or u.lo == u.hi:
                continue
            cuts = np.linspace(u.lo, u.hi, m + 1)
            cuts[0], cuts[-1] = u.lo, u.hi
            new = []
            for plo, phi in pieces:
                for a, b in itertools.pairwise(cuts):
                    nlo, nhi = plo.copy(), phi.copy()
                    nlo[j], nhi[j] = a, b
                    new.append((nlo, nhi))
            pieces = new
        inner = (np.array([u.inner_lo for u in unc]), np.array([u.inner_hi for u in unc]))
        fixed = dict(problem.fixed)
        fixed.update(c.given)
        g = None
        if use_gradient and c.use_gradient:
            g = c.gradient if c.gradient is not None else provider
        cont = [i for i, v in enumerate(problem.variables) if not v.discrete]
        out.append(_Prepared(c, [v.name for v in problem.variables], cont, unc, pieces, inner, fixed, g))
    return out


def _centre(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """A float inside each ``[lo, hi]`` (the rounded midpoint, clipped into the interval)."""
    return np.clip(0.5 * lo + 0.5 * hi, lo, hi)


def _centred(gc: Interval, flo: np.ndarray, fhi: np.ndarray, c: np.ndarray, grads: list[Any]) -> Interval:
    """Mean-value form ``g(c) + sum_i G_i ([flo_i, fhi_i] - c_i)`` (kernel arithmetic, outward).

    Sound when ``G_i`` encloses ``dg/dz_i`` on a convex set containing the face and
    ``c``: then ``g(z) - g(c) = sum_i dg/dz_i(xi) (z_i - c_i)`` with ``xi`` on the segment.
    """
    acc = gc
    for i, g in enumerate(grads):
        if g is None:
            continue
        nz = flo[:, i] < fhi[:, i]
        if not nz.any():
            continue
        dz = Interval._make(flo[:, i], fhi[:, i]) - c[:, i]
        acc = acc + g * dz
    return acc


#: rows (box x P-piece) per model call at most; larger batches are classified in halves
_MAX_ROWS = 65536

#: rows from which the outside faces are evaluated in a second call, for the rows
#: whose inside test failed only (below: one call for all faces)
_TWO_PHASE_ROWS = 4096

#: levels after which inherited derivative enclosures are recomputed on the smaller box
#: when some sign is still unknown (every level while an x-sign is unknown)
_REFRESH = 3


def _classify_constraint(
    pc: _Prepared, lo: np.ndarray, hi: np.ndarray, cache: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """Per box: (inside, outside, margin, evaluations, derivative cache) for one constraint.

    ``cache[q] = (glo, ghi, age)``: enclosures of the partial derivatives (columns: the
    variables, then the uncertain parameters) on a box CONTAINING the current one (the
    parent's box, inherited on bisection; NaN = unknown) times P-piece ``q``. They stay
    valid on every sub-box, so the signs established on a parent are reused and the AD
    is recomputed only where a sign is still unknown. Every enclosure below is of ``g``
    on a subset of ``box x piece`` where those derivative enclosures hold, so the inside
    test (lower bound over the minimising face >= lo) and the outside test (upper bound
    over the box at one real point p* < lo) are sound.
    """
    n0, d = lo.shape
    nq = len(pc.pieces)
    if n0 > 1 and n0 * nq > _MAX_ROWS:  # bound the transient memory: two halves
        h = n0 // 2
        r1 = _classify_constraint(pc, lo[:h], hi[:h], [tuple(a[:h] for a in ck) for ck in cache])
        r2 = _classify_constraint(pc, lo[h:], hi[h:], [tuple(a[h:] for a in ck) for ck in cache])
        merged = [
            tuple(np.concatenate([x, y]) for x, y in zip(c1, c2, strict=True))
            for c1, c2 in zip(r1[4], r2[4], strict=True)
        ]
        return (*(np.concatenate([r1[t], r2[t]]) for t in range(3)), r1[3] + r2[3], merged)  # type: ignore[return-value]
    c = pc.c
    mu = len(pc.unc)
    evals = 0
    ilo, ihi = pc.inner
    # All P-pieces in ONE batch: row r = q * n0 + i is box i times piece q (piece-major),
    # so each level costs three model calls per constraint whatever the number of pieces.
    n = n0 * nq
    lo = np.tile(lo, (nq, 1))
    hi = np.tile(hi, (nq, 1))
    plo = np.repeat(np.stack([p[0] for p in pc.pieces]), n0, axis=0).reshape(n, mu)
    phi = np.repeat(np.stack([p[1] for p in pc.pieces]), n0, axis=0).reshape(n, mu)
    wide = [j for j in range(mu) if any(p[0][j] < p[1][j] for p in pc.pieces)]
    cols = list(pc.cont) + [d + j for j in wide]  # derivative columns that matter
    glo = np.concatenate([ck[0] for ck in cache])
    ghi = np.concatenate([ck[1] for ck in cache])
    age = np.concatenate([ck[2] for ck in cache]) + 1
    # 1. (re)compute derivative enclosures where a sign is unknown
    nat_lo = np.full(n, -np.inf)
    nat_hi = np.full(n, np.inf)
    if pc.grad is not None and cols:
        # a parameter that is thin in a row's piece needs no sign there
        thin = np.zeros((n, len(cols)), dtype=bool)
        thin[:, len(pc.cont) :] = plo[:, wide] == phi[:, wide]
        known = (glo[:, cols] >= 0) | (ghi[:, cols] <= 0) | thin
        xknown = known[:, : len(pc.cont)].all(axis=1)
        need = ~known.all(axis=1) & ((age >= _REFRESH) | ~xknown)
        idx = np.flatnonzero(need)
        if idx.size:
            box = dict(pc.fixed)
            for i, name in enumerate(pc.var_names):
                box[name] = Interval._make(lo[idx, i], hi[idx, i])
            for j, u in enumerate(pc.unc):
                box[u.name] = Interval._make(plo[idx, j], phi[idx, j])
            # only the columns whose sign is still unknown on some of these rows: a known
            # sign stays known on sub-boxes, and a known column's face is thin in that
            # coordinate, so its enclosure enters neither a test nor a mean-value form
            # (the AD cost grows with the number of partials)
            names = [pc.var_names[i] for i in pc.cont] + [pc.unc[j].name for j in wide]
            todo = [t for t in range(len(cols)) if not known[idx, t].all()]
            ucols = [cols[t] for t in todo]
            wrt = [names[t] for t in todo]
            try:
                val, grads = pc.grad(c.func, box, wrt)
            except (ArithmeticError, ValueError):
                val, grads = None, {}
            evals += idx.size
            if val is not None:
                vl, vh = _as_bounds(val, idx.size)
                ok = ~(np.isnan(vl) | np.isnan(vh))
                nat_lo[idx[ok]] = vl[ok]
                nat_hi[idx[ok]] = vh[ok]
            for col, name in zip(ucols, wrt, strict=True):
                if name not in grads:
                    continue
                gl, gh = _as_bounds(grads[name], idx.size)
                ok = ~(np.isnan(gl) | np.isnan(gh))
                # intersect with the inherited enclosure (both hold on this box)
                old_l, old_h = glo[idx, col], ghi[idx, col]
                nl = np.where(ok, np.fmax(gl, old_l), old_l)
                nh = np.where(ok, np.fmin(gh, old_h), old_h)
                glo[idx, col], ghi[idx, col] = nl, nh
            age[idx] = 0
    new_cache = [tuple(a[q * n0 : (q + 1) * n0] for a in (glo, ghi, age)) for q in range(nq)]
    have = ~(np.isnan(glo) | np.isnan(ghi))
    with np.errstate(invalid="ignore"):
        sign_all = _signs(glo, ghi)
        mid_sign = np.where(have, np.sign(0.5 * np.nan_to_num(glo) + 0.5 * np.nan_to_num(ghi)), 0.0)
    sx = np.zeros((n, d), dtype=np.int8)
    sx[:, pc.cont] = sign_all[:, pc.cont]
    sp = np.zeros((n, mu), dtype=np.int8)
    hint = np.zeros((n, mu))
    for j in wide:
        sp[:, j] = sign_all[:, d + j]
        hint[:, j] = mid_sign[:, d + j]
    gall = [
        Interval._make(np.where(have[:, k], glo[:, k], -np.inf), np.where(have[:, k], ghi[:, k], np.inf))
        for k in range(d + mu)
    ]
    # 2. the faces, the points p* and the centres of wide faces, in one call.
    # p* for the outside tests: the worst corner of (piece meet inner box) where g is
    # monotone in p_j (the sign of the derivative's midpoint steers the choice where
    # it is not guaranteed: any p* of P is sound). The inner bounds lie in the true
    # box, so p* is a real parameter value; it also lies in the piece, where the
    # x-derivative signs (hence the x-faces) hold. `meets` disables the outside tests
    # for a piece that misses the inner box.
    lo_ok, hi_ok = np.maximum(ilo, plo), np.minimum(ihi, phi)
    meets = np.all(lo_ok <= hi_ok, axis=1)  # per row (its piece)
    pmid = np.where(meets[:, None], _centre(lo_ok, hi_ok), _centre(plo, phi))
    p_lo_face = (
        np.where(sp > 0, plo, np.where(sp < 0, phi, plo)),
        np.where(sp > 0, plo, np.where(sp < 0, phi, phi)),
    )
    p_hi_face = (
        np.where(sp > 0, phi, np.where(sp < 0, plo, plo)),
        np.where(sp > 0, phi, np.where(sp < 0, plo, phi)),
    )
    sgn = np.where(sp != 0, sp, hint)
    star_min = np.where(sgn > 0, lo_ok, np.where(sgn < 0, hi_ok, pmid))
    star_max = np.where(sgn > 0, hi_ok, np.where(sgn < 0, lo_ok, pmid))
    x_min_face = (np.where(sx < 0, hi, lo), np.where(sx > 0, lo, hi))
    x_max_face = (np.where(sx > 0, hi, lo), np.where(sx < 0, lo, hi))
    faces = []  # [bound face, p* face] per finite side
    if math.isfinite(c.lo):
        faces += [(x_min_face, p_lo_face), (x_max_face, (star_min, star_min))]
    if math.isfinite(c.hi):
        faces += [(x_max_face, p_hi_face), (x_min_face, (star_max, star_max))]
    # Pieces a box does not need for its inside test: where the derivative in every
    # wide p_j has one known sign, the same on every piece, g is monotone in p on the
    # whole of box x P (every point of P lies in a piece where the signs hold, and P is
    # convex), so min (max) of g over box x P is attained at the corner of P that the
    # signs select; the piece holding that corner proves the bound for all of P. Such a
    # box is inside when that piece passes (all pieces passing, the rule otherwise,
    # implies it: this decides at least the same boxes), and the other pieces' inside
    # faces need not be evaluated in large batches.
    rowbox = np.tile(np.arange(n0), nq)
    need_lo = np.ones(n, dtype=bool)
    need_hi = np.ones(n, dtype=bool)
    mono_box = np.zeros(n0, dtype=bool)
    if nq > 1 and wide:
        sw = sp[:, wide].reshape(nq, n0, len(wide))
        mono_box = _monotone_in_p(sw)
        s_row = np.broadcast_to(sw[0], (nq, n0, len(wide))).reshape(n, len(wide))
        holds_min, holds_max = _holds_corners(pc.pieces, wide, plo[:, wide], phi[:, wide], s_row)
        mrow = mono_box[rowbox]
        need_lo = ~mrow | holds_min
        need_hi = ~mrow | holds_max
    sides = []  # (bound face, p* face, rows needed for the inside test)
    if math.isfinite(c.lo):
        sides.append((0, 1, need_lo))
    if math.isfinite(c.hi):
        sides.append((len(sides) * 2, len(sides) * 2 + 1, need_hi))
    # Large batches: inside faces first, then the p* faces of the outside tests only
    # for the rows of boxes not inside whose own inside test failed (a row that passes
    # it has g >= lo on box x piece, so g(x, p*) >= lo for its p*, and a box proved
    # inside has no violating p at all: those outside tests cannot fire). Small
    # batches evaluate every face of every row in one call (fewer calls, same decisions:
    # the outside tests are restricted to the same rows `cand` in both paths).
    two_phase = n >= _TWO_PHASE_ROWS
    enc = [[np.full(n, -np.inf), np.full(n, np.inf)] for _ in faces]
    # rows whose inside faces enter the decision (the same in both paths, so that the
    # decisions do not depend on the batch size: chunk, workers, time-limited steps)
    evaluated = np.zeros(n, dtype=bool)
    for _b, _s, need in sides:
        evaluated |= need
    if two_phase:
        sel = np.flatnonzero(evaluated)
        enc1, ev = _face_enclosures(
            pc, _restrict([faces[b] for b, _s, _n in sides], sel, n, mu), [g[sel] for g in gall], sel.size
        )
        evals += ev
        for t, (b, _s, _n) in enumerate(sides):
            enc[b][0][sel], enc[b][1][sel] = enc1[t]
    else:
        enc, ev = _face_enclosures(pc, faces, gall, n)
        evals += ev
    low = np.full(n, -np.inf)
    up = np.full(n, np.inf)
    if math.isfinite(c.lo):
        low = np.maximum(enc[0][0], nat_lo)
    if math.isfinite(c.hi):
        up = np.minimum(enc[sides[-1][0]][1], nat_hi)
    lo_pass, hi_pass = low >= c.lo, up <= c.hi  # True on a side without a bound
    row_ok = lo_pass & hi_pass
    inside = ((lo_pass | ~need_lo) & (hi_pass | ~need_hi)).reshape(nq, n0).all(axis=0)
    # outside tests: rows of boxes not inside whose inside test failed; with P in
    # pieces one per box (below), in BOTH paths (same decisions whatever the batch)
    cand = meets & ~inside[rowbox] & ~(evaluated & row_ok)
    if nq > 1:
        # one outside test per box: on the piece whose inside face came closest to
        # violating (its p* is the likeliest to violate on the whole box). Fewer
        # tests can only decide fewer boxes, never wrongly: each is sound alone.
        with np.errstate(invalid="ignore"):
            slack = np.where(evaluated, np.minimum(low - c.lo, c.hi - up), np.inf)
        slack = np.where(cand, np.nan_to_num(slack, nan=-np.inf), np.inf).reshape(nq, n0)
        pick = np.zeros((nq, n0), dtype=bool)
        pick[np.argmin(slack, axis=0), np.arange(n0)] = True
        cand &= pick.ravel()
    if two_phase:
        sel = np.flatnonzero(cand)
        if sel.size:
            enc2, ev = _face_enclosures(
                pc, _restrict([faces[st] for _b, st, _n in sides], sel, n, mu), [g[sel] for g in gall], sel.size
            )
            evals += ev
            for t, (_b, st, _n) in enumerate(sides):
                enc[st][0][sel], enc[st][1][sel] = enc2[t]
    out_piece = np.zeros(n, dtype=bool)
    if math.isfinite(c.lo):
        out_piece |= cand & (enc[1][1] < c.lo)
    if math.isfinite(c.hi):
        out_piece |= cand & (enc[sides[-1][1]][0] > c.hi)
    # natural enclosure over box x P-piece entirely outside the target: fails for
    # every p of the piece, hence for some p of P when the piece meets the true box
    out_piece |= meets & ((nat_hi < c.lo) | (nat_lo > c.hi))
    # margins from the rows that prove the bounds (every row for a non-monotone box)
    slack_lo = np.where(need_lo, low - c.lo, np.inf) if math.isfinite(c.lo) else np.full(n, np.inf)
    slack_hi = np.where(need_hi, c.hi - up, np.inf) if math.isfinite(c.hi) else np.full(n, np.inf)
    mg = np.minimum(slack_lo, slack_hi) / c.scale
    # outside when outside for one piece
    outside = out_piece.reshape(nq, n0).any(axis=0)
    margin = mg.reshape(nq, n0).min(axis=0)
    return inside & ~outside, outside, margin, evals, new_cache


def _monotone_in_p(signs: np.ndarray) -> np.ndarray:
    """Per box: every wide ``dg/dp_j`` has one known sign, the same on every P-piece
    (``signs``: ``(nq, n, wide)``, from :func:`_signs`)."""
    return np.all(signs != 0, axis=(0, 2)) & np.all(signs == signs[:1], axis=(0, 2))


def _holds_corners(
    pieces: list[tuple[np.ndarray, np.ndarray]], wide: list[int], plo: np.ndarray, phi: np.ndarray, s: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Whether a piece ``[plo, phi]`` (its wide coordinates) holds the corner of ``P``
    (the hull of ``pieces``) that minimises, and the one that maximises, a ``g`` with
    the signs ``s`` of ``dg/dp_j`` (broadcast against the pieces; last axis: ``wide``)."""
    p_lo = np.min(np.stack([p[0] for p in pieces]), axis=0)[wide]
    p_hi = np.max(np.stack([p[1] for p in pieces]), axis=0)[wide]
    at_lo, at_hi = plo == p_lo, phi == p_hi
    pos = s > 0
    return np.all(np.where(pos, at_lo, at_hi), axis=-1), np.all(np.where(pos, at_hi, at_lo), axis=-1)


def _corner_pieces(pc: _Prepared, cache: list[tuple[np.ndarray, np.ndarray, np.ndarray]], d: int) -> np.ndarray:
    """Per box, the P-pieces its classification needs: a ``(n, nq)`` mask.

    Where every wide ``dg/dp_j`` has one known sign, the same on every piece (the
    derivative enclosures of the cache, valid on a box containing this one), ``g`` is
    monotone in ``p`` on the whole of box x ``P``, so its minimum (maximum) over ``P``
    sits at the corner the signs select and only the piece holding that corner can
    decide the bound (see :func:`_classify_constraint`: with all pieces, the other rows
    enter neither the inside test nor the outside test). Such a box needs the piece of
    its minimising corner for a lower bound and that of its maximising corner for an
    upper bound; every other box needs every piece. Signs known on a box stay known on
    its sub-boxes, so a box once reduced stays reduced.
    """
    nq = len(pc.pieces)
    n = cache[0][0].shape[0]
    mu = len(pc.unc)
    wide = [j for j in range(mu) if any(p[0][j] < p[1][j] for p in pc.pieces)]
    need = np.ones((n, nq), dtype=bool)
    if not wide:
        return need
    cols = d + np.array(wide)
    sg = np.stack([_signs(ck[0][:, cols], ck[1][:, cols]) for ck in cache])  # (nq, n, wide)
    mono = _monotone_in_p(sg)
    if not mono.any():
        return need
    # pieces (nq, 1, wide) against the common signs of each box (1, n, wide)
    plo = np.stack([p[0][wide] for p in pc.pieces])[:, None]
    phi = np.stack([p[1][wide] for p in pc.pieces])[:, None]
    holds_min, holds_max = (h.T for h in _holds_corners(pc.pieces, wide, plo, phi, sg[0][None]))  # (n, nq)
    want = np.zeros((n, nq), dtype=bool)
    if math.isfinite(pc.c.lo):
        want |= holds_min
    if math.isfinite(pc.c.hi):
        want |= holds_max
    need[mono] = want[mono]
    return need


def _classify_pieces(
    pc: _Prepared, lo: np.ndarray, hi: np.ndarray, cache: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, list[tuple[np.ndarray, np.ndarray, np.ndarray]]]:
    """:func:`_classify_constraint` on the P-pieces each box needs (:func:`_corner_pieces`):
    the boxes are grouped by the pieces they need and each group is classified with
    those pieces only (the derivative cache of the other pieces is left as it was)."""
    nq = len(pc.pieces)
    if nq == 1:
        return _classify_constraint(pc, lo, hi, cache)
    need = _corner_pieces(pc, cache, lo.shape[1])
    if need.all():
        return _classify_constraint(pc, lo, hi, cache)
    n = lo.shape[0]
    ins, out = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
    margin = np.full(n, np.inf)
    evals = 0
    keys, group = np.unique(np.packbits(need, axis=1), axis=0, return_inverse=True)
    for gi in range(keys.shape[0]):
        rows = np.flatnonzero(group.ravel() == gi)
        qs = np.flatnonzero(need[rows[0]])
        sub = replace(pc, pieces=[pc.pieces[q] for q in qs])
        r = _classify_constraint(sub, lo[rows], hi[rows], [tuple(a[rows] for a in cache[q]) for q in qs])
        ins[rows], out[rows], margin[rows] = r[0], r[1], r[2]
        evals += r[3]
        for q, ck in zip(qs, r[4], strict=True):  # in place, like _classify (disjoint rows)
            for old, part in zip(cache[q], ck, strict=True):
                old[rows] = part
    return ins, out, margin, evals, cache


def _restrict(faces: list[Any], sel: np.ndarray, n: int, mu: int) -> list[Any]:
    """The ``(x-face, p-face)`` pairs of ``faces`` on the rows ``sel`` only."""
    return [
        ((xf[0][sel], xf[1][sel]), (np.broadcast_to(pf[0], (n, mu))[sel], np.broadcast_to(pf[1], (n, mu))[sel]))
        for xf, pf in faces
    ]


def _face_enclosures(
    pc: _Prepared, faces: list[Any], gall: list[Interval], n: int
) -> tuple[list[list[np.ndarray]], int]:
    """Enclosures of ``g`` on each ``(x-face, p-face)`` of ``faces`` (rows of length ``n``).

    One natural evaluation for all faces and their centres, one AD call for the
    derivative enclosures on the wide faces (intersected with ``gall``, the enclosures
    on box x piece), then the mean-value form on the wide faces. Returns
    ``(enc, evaluations)`` with ``enc[k] = [lower, upper]`` bounds of face ``k``.
    """
    c = pc.c
    d = len(pc.var_names)
    mu = len(pc.unc)
    evals = 0
    rows = []  # (face index, row indices, xlo, xhi, plo, phi, is_centre)
    for k, (xf, pf) in enumerate(faces):
        pfl, pfh = np.broadcast_to(pf[0], (n, mu)), np.broadcast_to(pf[1], (n, mu))
        rows.append((k, None, xf[0], xf[1], pfl, pfh, False))
        # a face with a wide coordinate also gets its centre, for the mean-value form
        wide_row = (xf[0] < xf[1]).any(axis=1) | (pfl < pfh).any(axis=1)
        ridx = np.flatnonzero(wide_row)
        if ridx.size:
            cx, cp = _centre(xf[0][ridx], xf[1][ridx]), _centre(pfl[ridx], pfh[ridx])
            rows.append((k, ridx, cx, cx, cp, cp, True))
    xl = np.concatenate([r[2] for r in rows])
    xh = np.concatenate([r[3] for r in rows])
    pl = np.concatenate([r[4] for r in rows])
    ph = np.concatenate([r[5] for r in rows])
    m = xl.shape[0]
    args = dict(pc.fixed)
    for i, name in enumerate(pc.var_names):
        args[name] = Interval._make(xl[:, i], xh[:, i])
    for j, u in enumerate(pc.unc):
        args[u.name] = Interval._make(pl[:, j], ph[:, j])
    try:
        r_lo, r_hi = _as_bounds(c.func(args), m)
        r_lo, r_hi = r_lo.copy(), r_hi.copy()
    except (ArithmeticError, ValueError):
        # an undefined quantity on part of the batch: nothing decided for this piece
        r_lo, r_hi = np.full(m, -np.inf), np.full(m, np.inf)
    evals += m
    # empty enclosure (NaN): the quantity is undefined somewhere -> undecided
    bad = np.isnan(r_lo) | np.isnan(r_hi)
    r_lo[bad], r_hi[bad] = -np.inf, np.inf
    # derivative enclosures ON the wide faces (thin in the monotone coordinates): much
    # tighter than those on box x piece, which the mean-value form then exploits.
    # One AD call for all wide faces; intersected with the box-level enclosures.
    face_g: dict[int, list[Any]] = {}
    if pc.grad is not None and pc.face_grad:
        reqs = [(k, ridx) for (k, ridx, *_rest, is_c) in rows if is_c]
        if reqs:
            zl = np.concatenate(
                [
                    np.concatenate([faces[k][0][0][ridx], np.broadcast_to(faces[k][1][0], (n, mu))[ridx]], axis=1)
                    for k, ridx in reqs
                ]
            )
            zh = np.concatenate(
                [
                    np.concatenate([faces[k][0][1][ridx], np.broadcast_to(faces[k][1][1], (n, mu))[ridx]], axis=1)
                    for k, ridx in reqs
                ]
            )
            wcols = [col for col in range(d + mu) if (zl[:, col] < zh[:, col]).any()]
            names = pc.var_names + [u.name for u in pc.unc]
            fbox = dict(pc.fixed)
            for col, name in enumerate(names):
                fbox[name] = Interval._make(zl[:, col], zh[:, col])
            try:
                _v, fgr = pc.grad(c.func, fbox, [names[col] for col in wcols])
            except (ArithmeticError, ValueError):
                fgr = {}
            evals += zl.shape[0]
            off2 = 0
            for k, ridx in reqs:
                gl_list: list[Any] = []
                for col, name in enumerate(names):
                    base = gall[col][ridx]
                    if col in wcols and name in fgr:
                        gl, gh = _as_bounds(fgr[name], zl.shape[0])
                        gl, gh = gl[off2 : off2 + ridx.size], gh[off2 : off2 + ridx.size]
                        okg = ~(np.isnan(gl) | np.isnan(gh))
                        base = Interval._make(
                            np.where(okg, np.fmax(gl, base.lo), base.lo),
                            np.where(okg, np.fmin(gh, base.hi), base.hi),
                        )
                    gl_list.append(base)
                face_g[k] = gl_list
                off2 += ridx.size
    enc = [[np.full(n, -np.inf), np.full(n, np.inf)] for _ in faces]
    off = 0
    for k, ridx, cxl, _cxh, cpl, _cph, is_centre in rows:
        size = n if ridx is None else ridx.size
        blo, bhi = r_lo[off : off + size], r_hi[off : off + size]
        off += size
        if not is_centre:
            enc[k][0] = np.maximum(enc[k][0], blo)
            enc[k][1] = np.minimum(enc[k][1], bhi)
            continue
        (xf, pf) = faces[k]
        zlo = np.concatenate([xf[0][ridx], np.broadcast_to(pf[0], (n, mu))[ridx]], axis=1)
        zhi = np.concatenate([xf[1][ridx], np.broadcast_to(pf[1], (n, mu))[ridx]], axis=1)
        zc = np.concatenate([cxl, cpl], axis=1)
        grads_k = face_g.get(k) or [g[ridx] for g in gall]
        cf = _centred(Interval._make(blo, bhi), zlo, zhi, zc, grads_k)
        with np.errstate(invalid="ignore"):
            enc[k][0][ridx] = np.fmax(enc[k][0][ridx], cf.lo)
            enc[k][1][ridx] = np.fmin(enc[k][1][ridx], cf.hi)
    return enc, evals


@dataclass
class _State:
    """Per-box state carried with the frontier and inherited on bisection.

    ``done[:, k]``: constraint ``k`` already holds on a box containing this one (so on
    this one: it is not evaluated again); ``margin``: the smallest margin of the done
    constraints; ``cache[k][q]``: derivative enclosures (see :func:`_classify_constraint`).
    """

    done: np.ndarray
    margin: np.ndarray
    cache: list[list[tuple[np.ndarray, np.ndarray, np.ndarray]]]

    @staticmethod
    def fresh(prepared: list[_Prepared], n: int, d: int) -> _State:
        cache = []
        for pc in prepared:
            w = d + len(pc.unc)
            cache.append([(np.full((n, w), np.nan), np.full((n, w), np.nan), np.full(n, 10**6)) for _ in pc.pieces])
        return _State(np.zeros((n, len(prepared)), dtype=bool), np.full(n, np.inf), cache)

    def take(self, idx: np.ndarray) -> _State:
        return _State(
            self.done[idx], self.margin[idx], [[(a[idx], b[idx], c[idx]) for (a, b, c) in ck] for ck in self.cache]
        )

    @staticmethod
    def concat(parts: list[_State]) -> _State:
        return _State(
            np.concatenate([p.done for p in parts]),
            np.concatenate([p.margin for p in parts]),
            [
                [
                    tuple(np.concatenate([p.cache[k][q][t] for p in parts]) for t in range(3))  # type: ignore[misc]
                    for q in range(len(parts[0].cache[k]))
                ]
                for k in range(len(parts[0].cache))
            ],
        )


def _classify(
    prepared: list[_Prepared], lo: np.ndarray, hi: np.ndarray, state: _State
) -> tuple[np.ndarray, np.ndarray, int, _State]:
    """Status (INSIDE/OUTSIDE/BOUNDARY), margin and updated state of each box of a batch.

    The derivative cache of ``state`` is updated in place: its entries are enclosures
    valid on each box (recomputed ones are intersected with the inherited ones), so a
    caller that keeps using ``state`` - even after an interrupt halfway - still holds
    valid enclosures, only tighter ones.
    """
    n = lo.shape[0]
    outside = np.zeros(n, dtype=bool)
    done = state.done.copy()
    margin = state.margin.copy()
    cache = [list(ck) for ck in state.cache]
    evals = 0
    for k, pc in enumerate(prepared):
        idx = np.flatnonzero(~outside & ~done[:, k])
        if idx.size == 0:
            continue
        every = idx.size == n  # no gather / scatter of the cache
        sub = cache[k] if every else [(a[idx], b[idx], c[idx]) for (a, b, c) in cache[k]]
        ins, out, mg, ev, sub = _classify_pieces(pc, lo[idx], hi[idx], sub)
        evals += ev
        for q, new in enumerate(sub):
            if every:
                cache[k][q] = new
            else:
                for old, part in zip(cache[k][q], new, strict=True):
                    old[idx] = part
        done[idx, k] = ins
        outside[idx] |= out
        margin[idx[ins]] = np.minimum(margin[idx[ins]], mg[ins])
    inside = done.all(axis=1) & ~outside
    status = np.where(outside, OUTSIDE, np.where(inside, INSIDE, BOUNDARY)).astype(np.int8)
    return status, margin, evals, _State(done, margin, cache)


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


def _check_memory(problem: Problem, chunk: int, max_memory: int | None) -> float:
    est = estimate_boxes(problem.variables, len(problem.constraints))
    d = len(problem.variables)
    # frontier (lo, hi) + its children + streamed decided boxes: ~ 6 * 16 d bytes per box
    per_box = 6 * 16 * d + 16
    budget = max_memory if max_memory is not None else available_memory() // 2
    need = est * per_box
    if need > budget:
        worst = max((v for v in problem.variables if not v.discrete), key=lambda v: (v.hi - v.lo) / v.eps)
        raise MemoryError(
            f"{problem.name}: about {est:.3g} boundary boxes at this eps need ~{need / 2**30:.2f} GB, "
            f"more than the {budget / 2**30:.2f} GB allowed; raise eps (finest: variable {worst.name}, "
            f"eps = {worst.eps!r} {worst.unit})"
        )
    return est


# ----------------------------------------------------------------------- the result
_EMPTY = np.zeros((0, 0, 2))


@dataclass
class Paving:
    """The result of :func:`pave`: boxes by status, volumes, nominal set, provenance.

    Box arrays have shape ``(n, d, 2)``: ``boxes[i, j] = [lo, hi]`` of variable ``j`` in
    SI units. Volumes are products of the continuous variables' widths (SI units, e.g.
    m^2 for two lengths), summed over the discrete choices. ``nominal_inside`` and
    ``nominal_boundary`` pave the same query with every uncertain parameter at its
    nominal value (designs in ``nominal_inside`` but not in ``inside`` work only for
    lucky parts). ``complete`` is False after an early stop (the unfinished boxes are
    in ``boundary``); ``stop_reason`` says why.
    """

    variables: tuple[Variable, ...]
    constraints: tuple[str, ...]
    inside: np.ndarray
    boundary: np.ndarray
    outside: np.ndarray
    inside_margin: np.ndarray
    nominal_inside: np.ndarray | None = None
    nominal_boundary: np.ndarray | None = None
    complete: bool = True
    stop_reason: str = "resolution eps reached"
    levels: int = 0
    evaluations: int = 0
    elapsed: float = 0.0
    uncertain: tuple[str, ...] = ()
    name: str = "design query"

    # -- volumes --------------------------------------------------------------
    def _cont(self) -> list[int]:
        return [i for i, v in enumerate(self.variables) if not v.discrete]

    def volume(self, boxes: np.ndarray | None) -> float:
        if boxes is None or boxes.shape[0] == 0:
            return 0.0
        w = boxes[:, self._cont(), 1] - boxes[:, self._cont(), 0]
        # fsum: correctly rounded, so the volume does not depend on the order of the
        # boxes (which depends on the number of worker processes)
        return math.fsum(np.prod(w, axis=1))

    @property
    def inside_volume(self) -> float:
        return self.volume(self.inside)

    @property
    def boundary_volume(self) -> float:
        return self.volume(self.boundary)

    @property
    def outside_volume(self) -> float:
        return self.volume(self.outside)

    @property
    def nominal_inside_volume(self) -> float:
        return self.volume(self.nominal_inside)

    @property
    def nominal_boundary_volume(self) -> float:
        return self.volume(self.nominal_boundary)

    @property
    def total_volume(self) -> float:
        return self.inside_volume + self.boundary_volume + self.outside_volume

    @property
    def counts(self) -> dict[str, int]:
        return {"inside": len(self.inside), "boundary": len(self.boundary), "outside": len(self.outside)}

    # -- queries --------------------------------------------------------------
    def best_inside_box(self) -> dict[str, tuple[float, float]] | None:
        """The inside box with the largest guaranteed margin (ties: the largest box, then
        the lowest corner, so the pick does not depend on the order of the boxes).

        The margin of a box is the smallest, over the constraints, of the guaranteed
        slack ``(g_min - lo)/scale`` or ``(hi - g_max)/scale`` (``scale`` = the size of the
        constraint's threshold), so 0.1 means every constraint holds with 10 % to spare
        over the whole box and the whole uncertain box. None when no box is inside.
        """
        if len(self.inside) == 0:
            return None
        vol = np.prod(self.inside[:, self._cont(), 1] - self.inside[:, self._cont(), 0], axis=1)
        corner = self.inside[:, ::-1, 0].T  # lexsort: the last key is the primary one
        order = np.lexsort((*corner, -vol, -self.inside_margin))
        b = self.inside[order[0]]
        return {v.name: (float(b[i, 0]), float(b[i, 1])) for i, v in enumerate(self.variables)}

    def contains_status(self, x: Mapping[str, float]) -> int:
        """INSIDE / OUTSIDE / BOUNDARY of a point (first box found; boundary wins ties)."""
        pt = np.array([float(x[v.name]) for v in self.variables])
        for arr, st in ((self.boundary, BOUNDARY), (self.inside, INSIDE), (self.outside, OUTSIDE)):
            if len(arr) and np.any(np.all((arr[:, :, 0] <= pt) & (pt <= arr[:, :, 1]), axis=1)):
                return st
        raise ValueError(f"point {dict(x)} lies outside the design box")

    def summary(self) -> dict[str, Any]:
        """Plain-data summary (volumes in SI, counts, provenance)."""
        s = {
            "name": self.name,
            "variables": [
                {
                    "name": v.name,
                    "unit": v.unit,
                    "lo": v.lo,
                    "hi": v.hi,
                    "eps": v.eps if not v.discrete else None,
                    "choices": list(v.choices) if v.choices else None,
                }
                for v in self.variables
            ],
            "constraints": list(self.constraints),
            "uncertain": list(self.uncertain),
            "counts": self.counts,
            "inside_volume": self.inside_volume,
            "boundary_volume": self.boundary_volume,
            "outside_volume": self.outside_volume,
            "nominal_inside_volume": self.nominal_inside_volume if self.nominal_inside is not None else None,
            "complete": self.complete,
            "stop_reason": self.stop_reason,
            "levels": self.levels,
            "evaluations": self.evaluations,
            "elapsed_s": self.elapsed,
            "best_inside_box": self.best_inside_box(),
        }
        return s

    # -- export ---------------------------------------------------------------
    def to_json(self, path: str | os.PathLike[str] | None = None, boxes: bool = True) -> str:
        """JSON text of the summary (and the boxes, SI units); written atomically to ``path``."""
        data = self.summary()
        data["variables"] = [
            {k: (None if isinstance(x, float) and not math.isfinite(x) else x) for k, x in v.items()}
            for v in data["variables"]
        ]
        if boxes:
            for key in ("inside", "boundary", "outside", "nominal_inside", "nominal_boundary"):
                arr = getattr(self, key)
                data[key] = None if arr is None else arr.tolist()
            data["inside_margin"] = [m if math.isfinite(m) else None for m in self.inside_margin.tolist()]
        text = json.dumps(data, indent=1 if not boxes else None, allow_nan=False)
        if path is not None:
            write_bytes(path, text.encode())
        return text

    def save_npz(self, path: str | os.PathLike[str]) -> None:
        """All box arrays and the summary (as JSON text) in one ``.npz``, written atomically."""
        arrays = {k: getattr(self, k) for k in ("inside", "boundary", "outside", "inside_margin")}
        for k in ("nominal_inside", "nominal_boundary"):
            if getattr(self, k) is not None:
                arrays[k] = getattr(self, k)
        arrays["summary_json"] = np.array(self.to_json(boxes=False))
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        write_bytes(path, buf.getvalue())

    # -- plot -----------------------------------------------------------------
    def plot(
        self,
        path: str | os.PathLike[str] | None = None,
        x: str | None = None,
        y: str | None = None,
        ax: Any = None,
        title: str | None = None,
        show_nominal: bool = True,
    ) -> Any:
        """Project the paving onto variables ``x``, ``y`` (default: the first two continuous).

        Colours: inside green, boundary yellow, outside light grey; the nominal feasible
        set, when known, is light blue beneath them (visible where only nominal parts
        pass). Axes are in the variables' display units. For ``d > 2`` boxes of
        different statuses overlap in projection;
        they are drawn outside, boundary, inside (inside on top: "some design above this
        point is guaranteed"). Saved atomically to ``path`` (PNG/PDF/SVG) when given.
        """
        import matplotlib

        if ax is None:
            matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt
        from matplotlib.collections import PolyCollection

        names = [v.name for v in self.variables]
        cont = [v.name for v in self.variables if not v.discrete] + [v.name for v in self.variables if v.discrete]
        x = x or cont[0]
        y = y or (cont[1] if len(cont) > 1 else cont[0])
        for nm in (x, y):
            if nm not in names:
                raise ValueError(f"plot: unknown variable {nm!r}; known: {names}")
        ix, iy = names.index(x), names.index(y)
        vx, vy = self.variables[ix], self.variables[iy]
        own = ax is None
        if own:
            fig, ax = plt.subplots(figsize=(7, 5))
        else:
            fig = ax.figure

        def polys(arr: np.ndarray) -> np.ndarray:
            a0, a1 = arr[:, ix, 0] / vx.display_scale, arr[:, ix, 1] / vx.display_scale
            b0, b1 = arr[:, iy, 0] / vy.display_scale, arr[:, iy, 1] / vy.display_scale
            if vx.discrete:  # give a discrete value a visible width
                a0, a1 = a0 - 0.4 * _gap(vx), a1 + 0.4 * _gap(vx)
            if vy.discrete:
                b0, b1 = b0 - 0.4 * _gap(vy), b1 + 0.4 * _gap(vy)
            return np.stack(
                [np.stack([a0, b0], -1), np.stack([a1, b0], -1), np.stack([a1, b1], -1), np.stack([a0, b1], -1)], 1
            )

        styles = [("outside", "#d9d9d9", "outside")]
        if show_nominal and self.nominal_inside is not None:
            # under the robust boxes: what stays visible is where only nominal parts pass
            styles.append(("nominal_inside", "#9cc3ee", "inside for nominal parts only"))
        styles += [("boundary", "#f2c14e", "boundary"), ("inside", "#3a9d5d", "inside (every part)")]
        for key, colour, label in styles:
            arr = getattr(self, key)
            if len(arr):
                ax.add_collection(PolyCollection(polys(arr), facecolors=colour, edgecolors="none", label=label))
        ax.set_xlim(vx.lo / vx.display_scale, vx.hi / vx.display_scale)
        ax.set_ylim(vy.lo / vy.display_scale, vy.hi / vy.display_scale)
        if vx.discrete:
            ax.set_xlim(vx.lo / vx.display_scale - _gap(vx), vx.hi / vx.display_scale + _gap(vx))
        if vy.discrete:
            ax.set_ylim(vy.lo / vy.display_scale - _gap(vy), vy.hi / vy.display_scale + _gap(vy))
        ax.set_xlabel(vx.label)
        ax.set_ylabel(vy.label)
        ax.set_title(title or self.name)
        # outside the axes: never hides a box, and loc="best" would search the position
        # against every polygon (minutes for 10^5 boxes)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0.0)
        if path is not None:
            save_figure(fig, path, dpi=130, bbox_inches="tight")
            if own:
                plt.close(fig)
        return ax


def _gap(v: Variable) -> float:
    if not v.choices or len(v.choices) < 2:
        return max(abs(v.lo), 1e-300) * 0.1 / v.display_scale
    return float(np.min(np.diff(v.choices))) / v.display_scale


# ------------------------------------------------------------------------ the engine
def _initial_boxes(variables: Sequence[Variable]) -> tuple[np.ndarray, np.ndarray]:
    axes_lo, axes_hi = [], []
    for v in variables:
        if v.discrete:
            axes_lo.append(np.array(v.choices))
            axes_hi.append(np.array(v.choices))
        else:
            axes_lo.append(np.array([v.lo]))
            axes_hi.append(np.array([v.hi]))
    grids_lo = np.meshgrid(*axes_lo, indexing="ij")
    grids_hi = np.meshgrid(*axes_hi, indexing="ij")
    lo = np.stack([g.ravel() for g in grids_lo], axis=1)
    hi = np.stack([g.ravel() for g in grids_hi], axis=1)
    return lo, hi


def _bisect(lo: np.ndarray, hi: np.ndarray, state: _State, j: np.ndarray) -> tuple[np.ndarray, np.ndarray, _State]:
    """Both halves of every box, cut at the midpoint of variable ``j[i]``.

    The midpoint is any float of ``[a, b]`` (rounded, then clipped): the two halves share
    it, so they cover the box whatever the rounding. Both inherit the parent's state
    (derivative enclosures on a containing box stay valid).
    """
    rows = np.arange(lo.shape[0])
    a, b = lo[rows, j], hi[rows, j]
    mid = np.clip(0.5 * a + 0.5 * b, a, b)
    hi1 = hi.copy()
    hi1[rows, j] = mid
    lo2 = lo.copy()
    lo2[rows, j] = mid
    return np.concatenate([lo, lo2]), np.concatenate([hi1, hi]), _State.concat([state, state])


def _bisection_plan(
    prepared: list[_Prepared], lo: np.ndarray, hi: np.ndarray, state: _State, eps: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per box: the variable to bisect and whether the box is final (not bisected again).

    The variable is the one with the largest *smear* ``mag(dg_k/dx_i) * width_i /
    scale_k`` (the largest over the constraints still undecided on the box and over the
    P-pieces), among the variables wider than their ``eps``: the classic choice of
    interval branch and bound (Kearfott), which bisects what the constraints actually
    vary with instead of the widest variable. The derivative enclosures are the
    inherited ones of the state (valid on the box). Where an enclosure is unknown or
    unbounded the widest variable relative to its ``eps`` is bisected instead.

    A box is final when every variable is narrower than its ``eps`` or has a derivative
    enclosure exactly ``[0, 0]`` for every undecided constraint: then no constraint
    varies with it on the box, its faces are thin in it (sign known), and its halves
    would be classified exactly like the box, so bisecting it cannot decide anything.
    """
    n, d = lo.shape
    w = hi - lo
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(np.isfinite(eps), w / eps, 0.0)
    smear = np.zeros((n, d))
    unknown = np.zeros((n, d), dtype=bool)
    depends = np.zeros((n, d), dtype=bool)
    for k, pc in enumerate(prepared):
        act = ~state.done[:, k, None]
        for glo, ghi, _age in state.cache[k]:
            gl, gh = glo[:, :d], ghi[:, :d]
            mag = np.fmax(np.abs(gl), np.abs(gh))
            unk = ~np.isfinite(mag)  # NaN: not computed; inf: no information either
            with np.errstate(invalid="ignore", over="ignore"):
                smear = np.where(act & ~unk, np.fmax(smear, mag * w / pc.c.scale), smear)
            unknown |= act & unk
            depends |= act & (unk | (mag > 0))
    candidate = (rel > 1.0) & depends
    final = ~candidate.any(axis=1)
    blind = (unknown & candidate).any(axis=1)
    score = np.where(candidate, np.where(blind[:, None], rel, smear), -1.0)
    return np.argmax(score, axis=1), final


def _refine(
    prepared: list[_Prepared], lo: np.ndarray, hi: np.ndarray, state: _State, eps: np.ndarray, k: int
) -> tuple[int, dict[str, np.ndarray]]:
    """Thin the boundary across itself by up to ``r = ceil(log2 k)`` directional bisections.

    The direction of box ``i`` maximises ``|mid dg/dx_j| * width_j`` over its undecided
    constraints (from the inherited derivative enclosures; the widest relative to eps
    when unknown) and stays the same for all rounds, so the pieces get thin along the
    boundary's normal. Each round bisects the undecided piece of every box and
    classifies both halves (soundly, as any box). A decided half is output and the
    search goes on in the other one; when both halves stay undecided the boundary
    crosses the piece along the cut, and the piece is output as boundary (another cut
    would rarely decide more). So a box costs at most ``2 r`` classifications and
    leaves one boundary piece, ``1/2**r`` of its width where the boundary is steep.
    Returns (evaluations, {"inside"|"boundary"|"outside": boxes, "margin": margins of
    the inside boxes}).
    """
    d = lo.shape[1]
    w = hi - lo
    score = np.where(np.isfinite(eps), w / eps, 0.0) * 1e-300  # tie-breaker only
    for kk in range(len(prepared)):
        glo, ghi, _age = state.cache[kk][0]
        with np.errstate(invalid="ignore"):  # inf - inf: an unknown enclosure, NaN -> 0 below
            g = np.nan_to_num(np.abs(0.5 * glo[:, :d] + 0.5 * ghi[:, :d]), nan=0.0, posinf=1e300)
        act = ~state.done[:, kk]
        score = score + np.where(act[:, None], g * w, 0.0)
    score[:, ~np.isfinite(eps)] = -1.0
    j = np.argmax(score, axis=1)
    parts: dict[str, list[np.ndarray]] = {"inside": [], "boundary": [], "outside": [], "margin": []}
    evals = 0
    for _round in range(max(1, math.ceil(math.log2(k)))):
        m = lo.shape[0]
        plo, phi = lo, hi
        lo, hi, state = _bisect(lo, hi, state, j)
        j = np.concatenate([j, j])
        st, mg, ev, state = _classify(prepared, lo, hi, state)
        evals += ev
        # halves i and i + m of parent i. Both undecided: the boundary crosses the
        # parent along the cut, another cut would rarely decide more; keep the parent
        # (as boundary) and stop there. One undecided: go on with it. None: done.
        both = (st[:m] == BOUNDARY) & (st[m:] == BOUNDARY)
        if both.any():
            parts["boundary"].append(np.stack([plo[both], phi[both]], -1))
        keep = np.concatenate([~both, ~both])
        for key, status in (("inside", INSIDE), ("outside", OUTSIDE)):
            sel = (st == status) & keep
            if sel.any():
                parts[key].append(np.stack([lo[sel], hi[sel]], -1))
                if status == INSIDE:
                    parts["margin"].append(mg[sel])
        und = np.flatnonzero((st == BOUNDARY) & keep)
        lo, hi, state, j = lo[und], hi[und], state.take(und), j[und]
        if not und.size:
            break
    parts["boundary"].append(np.stack([lo, hi], -1))
    return evals, _joined(parts, d)


def _joined(out: Mapping[str, list[np.ndarray]], d: int) -> dict[str, np.ndarray]:
    """Each output list as one array: boxes ``(n, d, 2)``, margins ``(n,)`` (empty ones too)."""
    return {
        key: np.concatenate(v) if v else (np.zeros(0) if key == "margin" else np.zeros((0, d, 2)))
        for key, v in out.items()
    }


def _chunk_size(chunk_seconds: float, per_box: float, least: int, most: int) -> int:
    """Boxes for about ``chunk_seconds`` of work at ``per_box`` seconds each, in [least, most]."""
    return int(min(most, max(least, chunk_seconds / max(per_box, 1e-9))))


@contextlib.contextmanager
def _deferred_interrupt() -> Iterator[None]:
    """Hold Ctrl-C back while a part's boxes move from one list to another.

    A temporary SIGINT handler only records the signal (Python runs handlers between
    bytecodes, so without it KeyboardInterrupt could strike between two lists: a box
    output twice); the previous handler is called after the block (the default one
    raises KeyboardInterrupt). Only the main thread can install handlers, and only it
    receives KeyboardInterrupt, so elsewhere this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    hit: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: hit.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if hit and callable(old):
        old(signal.SIGINT, None)
    elif hit and old == signal.SIG_DFL:
        raise KeyboardInterrupt


class _Part:
    """A share of the frontier and every box that came out of it: the engine's unit of work.

    The serial engine runs one part in the process; with ``workers > 1`` the frontier,
    once large enough, is dealt out to parts that live in worker processes (fork) and
    stay there: a box and its descendants never move, so a level costs no transfer of
    boxes or derivative caches, only a few counts. Every decision is per box (the
    classification of a box does not depend on the batch it is in), and the choices
    that depend on the whole frontier (bisect again before classifying while it is
    small) are taken by the caller from the parts' counts, so the parts together give
    the same boxes as one part would (in another order).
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
        self.step = chunk  # boxes per classification call (smaller under a time limit)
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

    def level(self, deadline: float | None, chunk_seconds: float | None) -> tuple[bool, dict[str, int], int]:
        """Classify the frontier, stream out the decided boxes, bisect the others.

        Chunks of at most ``self.step`` boxes; past ``deadline`` (perf_counter seconds)
        the level stops between chunks: the decided boxes of the classified chunks are
        kept and every other box of the part (finals included) becomes boundary. Under a
        time limit the chunks hold about ``chunk_seconds`` of work (at least 256 boxes),
        so that a costly constraint cannot overrun the limit by a whole chunk; decisions
        do not depend on the chunking. The part changes only at the end, with Ctrl-C
        deferred (:func:`_deferred_interrupt`): an interrupt leaves it as it was before
        the level or as it is after, never with a box both output and in the frontier.
        Returns (cut short, counts so far, frontier size after the level).
        """
        n = self.size()
        res = []
        i = 0
        cut = None
        while i < n:
            if i and deadline is not None and time.perf_counter() > deadline:
                cut = i
                break
            e = min(n, i + self.step)
            tc = time.perf_counter()
            st = self.state if (i, e) == (0, n) else self.state.take(np.arange(i, e))
            res.append(_classify(self.for_levels, self.lo[i:e], self.hi[i:e], st))
            if chunk_seconds is not None:
                self.step = _chunk_size(chunk_seconds, (time.perf_counter() - tc) / (e - i), 256, self.chunk)
            i = e
        if not res:
            return False, dict(self.counts), 0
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
            nxt = _bisect(lo[split], hi[split], state.take(split), j_all[split])
        with _deferred_interrupt():
            self.evals += sum(r[2] for r in res)
            self._emit("inside", lo[ins], hi[ins], margin[ins])
            self._emit("outside", lo[outs], hi[outs])
            if cut is not None:
                self._emit("boundary", lo[und], hi[und])
                self._emit("boundary", self.lo[cut:], self.hi[cut:])
                self._take(np.zeros(0, dtype=np.intp))
                self.drop_finals()
                return True, dict(self.counts), 0
            if fin.size:
                if self.refine_slices > 1:
                    self.finals.append((lo[fin], hi[fin], state.take(fin)))
                else:
                    self._emit("boundary", lo[fin], hi[fin])
            self.lo, self.hi, self.state = nxt
        return False, dict(self.counts), self.size()

    def all_final(self) -> bool:
        """Whether no box of the frontier can be bisected (the plan is kept for grow)."""
        self._plan = _bisection_plan(self.prepared, self.lo, self.hi, self.state, self.eps)
        return bool(self._plan[1].all())

    def grow(self) -> int:
        """Bisect every box that can be, without classifying (after :meth:`all_final`)."""
        assert self._plan is not None
        j_all, small = self._plan
        self._plan = None
        keep, go = np.flatnonzero(small), np.flatnonzero(~small)
        blo, bhi, bst = _bisect(self.lo[go], self.hi[go], self.state.take(go), j_all[go])
        self.lo = np.concatenate([self.lo[keep], blo])
        self.hi = np.concatenate([self.hi[keep], bhi])
        self.state = _State.concat([self.state.take(keep), bst])
        return self.size()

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

    def refine(self, deadline: float | None, chunk_seconds: float | None) -> bool:
        """The final refinement of the finals (:func:`_refine`), in chunks; past
        ``deadline`` the rest stay boundary boxes at eps. Returns whether it was cut.

        Under a time limit the chunks start at 64 boxes and then hold about
        ``chunk_seconds`` of work (a refinement chunk of a costly constraint could
        otherwise overrun the limit by minutes). A chunk leaves the finals only when its
        pieces are output (Ctrl-C deferred), so an interrupt (:meth:`stop`) reports every
        box not refined yet as boundary.
        """
        if not self.finals:
            return False
        flo = np.concatenate([f[0] for f in self.finals])
        fhi = np.concatenate([f[1] for f in self.finals])
        fst = self.finals[0][2] if len(self.finals) == 1 else _State.concat([f[2] for f in self.finals])
        self.finals, self._refined = [(flo, fhi, fst)], 0
        most = max(1, self.chunk // 2)  # a round classifies both halves: 2 * most boxes
        step = most if chunk_seconds is None else min(most, 64)
        n = flo.shape[0]
        while self._refined < n:
            i = self._refined
            if i and deadline is not None and time.perf_counter() > deadline:
                self.drop_finals()
                return True
            e = min(n, i + step)
            tc = time.perf_counter()
            ev, parts = _refine(
                self.prepared, flo[i:e], fhi[i:e], fst.take(np.arange(i, e)), self.eps, self.refine_slices
            )
            if chunk_seconds is not None:
                step = _chunk_size(chunk_seconds, (time.perf_counter() - tc) / (e - i), 64, most)
            with _deferred_interrupt():
                self.evals += ev
                self._add("inside", parts["inside"], parts["margin"])
                self._add("boundary", parts["boundary"])
                self._add("outside", parts["outside"])
                self._refined = e
        self.finals, self._refined = [], 0
        return False

    def collect(self) -> tuple[dict[str, np.ndarray], int]:
        """The output boxes (concatenated) and the evaluation count."""
        return _joined(self.out, self.lo.shape[1]), self.evals


def _serve(conn: Any, part: _Part) -> None:
    """A worker process: run the commands of the parent on its part until "exit"."""
    import traceback

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is handled by the parent
    while True:
        try:
            name, args = conn.recv()
        except EOFError:  # the parent is gone
            return
        if name == "exit":
            return
        try:
            conn.send(("ok", getattr(part, name)(*args)))
        except BaseException as exc:  # reported to the parent, which raises it
            text = traceback.format_exc()
            try:
                conn.send(("error", (exc, text)))
            except Exception:  # an exception that does not pickle
                conn.send(("error", (RuntimeError(repr(exc)), text)))


class _Remote:
    """A :class:`_Part` in a worker process (fork: the child inherits the part and the
    constraints, nothing is pickled on the way in), driven through a pipe."""

    def __init__(self, part: _Part) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("fork")
        self.conn, child = ctx.Pipe()
        # the boxes dealt to the worker, kept to be reported as boundary should the
        # worker be lost (interrupt): they cover every box that came out of it
        self.share = np.stack([part.lo, part.hi], -1)
        self.proc = ctx.Process(target=_serve, args=(child, part), daemon=True)
        self.proc.start()
        child.close()

    def send(self, name: str, *args: Any) -> None:
        self.conn.send((name, args))

    def recv(self) -> Any:
        try:
            tag, val = self.conn.recv()
        except EOFError:
            raise RuntimeError(f"a paving worker process died (exit code {self.proc.exitcode})") from None
        if tag == "error":
            exc, text = val
            exc.add_note("in a paving worker process:\n" + text)
            raise exc
        return val

    def close(self) -> None:
        try:
            self.conn.send(("exit", ()))
        except (BrokenPipeError, OSError):
            pass
        self.proc.join(timeout=1.0)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join()
        self.conn.close()


def _call_all(parts: list[Any], name: str, *args: Any) -> list[Any]:
    """``getattr(p, name)(*args)`` for every part, the remote ones concurrently."""
    remote = [p for p in parts if isinstance(p, _Remote)]
    for p in remote:
        p.send(name, *args)
    local = {id(p): getattr(p, name)(*args) for p in parts if not isinstance(p, _Remote)}
    return [p.recv() if isinstance(p, _Remote) else local[id(p)] for p in parts]


def _run(
    problem: Problem,
    *,
    use_gradient: bool,
    chunk: int,
    workers: int,
    parallel_threshold: int,
    max_seconds: float | None,
    max_boxes: int | None,
    progress: bool,
    should_stop: Callable[[], bool] | None,
    label: str,
    refine_slices: int,
    min_level: int,
) -> dict[str, Any]:
    t0 = time.perf_counter()
    prepared = _prepare(problem, use_gradient)
    eps = np.array([v.eps for v in problem.variables])
    d = len(problem.variables)
    lo, hi = _initial_boxes(problem.variables)
    front = _Part(prepared, eps, lo, hi, _State.fresh(prepared, lo.shape[0], d), chunk, refine_slices)
    parts: list[Any] = [front]
    deadline = None if max_seconds is None else t0 + max_seconds
    chunk_seconds = None if max_seconds is None else max(1.0, max_seconds / 20)
    level = processed = 0
    reason, complete = "resolution eps reached", True
    total = front.size()
    remotes: list[_Remote] = []
    lost: list[np.ndarray] = []  # shares of workers lost to an interrupt (boundary)
    try:
        try:
            while total:
                stop = None
                if deadline is not None and time.perf_counter() > deadline:
                    stop = f"time limit {max_seconds} s"
                elif max_boxes is not None and processed + total > max_boxes:
                    stop = f"box limit {max_boxes}"
                elif should_stop is not None and should_stop():
                    stop = "stopped by caller"
                if stop:
                    reason, complete = stop, False
                    _call_all(parts, "stop")
                    break
                if workers > 1 and not remotes and total >= parallel_threshold:
                    # deal the frontier out (interleaved, so that every worker gets a
                    # share of each region); the parent keeps what came out so far
                    for w in range(workers):
                        idx = np.arange(w, total, workers)
                        share = (front.lo[idx], front.hi[idx], front.state.take(idx))
                        remotes.append(_Remote(_Part(prepared, eps, *share, chunk, refine_slices)))
                        parts.append(remotes[-1])
                    front._take(np.zeros(0, dtype=np.intp))
                replies = _call_all(parts, "level", deadline, chunk_seconds)
                processed += total
                if any(r[0] for r in replies):
                    reason, complete = f"time limit {max_seconds} s", False
                    _call_all(parts, "stop")
                    break
                total = sum(r[2] for r in replies)
                # a small frontier costs a level about as much as a large one (per-call
                # overhead of the kernel): bisect it again, without classifying in
                # between, until it has min_level boxes (final boxes stay as they are)
                while 0 < total < min_level and not all(_call_all(parts, "all_final")):
                    total = sum(_call_all(parts, "grow"))
                level += 1
                if progress:
                    c = {k: sum(r[1][k] for r in replies) for k in ("inside", "boundary", "outside")}
                    print(
                        f"\r{label}: level {level:3d}  frontier {total:8d}  inside {c['inside']:8d}  "
                        f"boundary {c['boundary']:8d}  outside {c['outside']:8d}  {time.perf_counter() - t0:6.1f} s",
                        end="",
                        file=sys.stderr,
                        flush=True,
                    )
            # final refinement: cut the finest boundary boxes across the boundary (see
            # _refine; every piece is decided soundly, so the boundary becomes thinner
            # than eps). Skipped after a stop (whose "stop" made the finals boundary).
            if complete and any(_call_all(parts, "refine", deadline, chunk_seconds)):
                # the rest stay boundary boxes at eps: complete, only less refined
                reason = f"resolution eps reached (final refinement cut short at {max_seconds} s)"
        except KeyboardInterrupt:
            reason, complete = "interrupted (Ctrl-C)", False
            # a worker may be in the middle of a command: give up on every worker and
            # report the boxes it was dealt as boundary (they cover all its output)
            for p in remotes:
                lost.append(p.share)
                p.proc.terminate()
            parts = [front]
            front.stop()
        collected = _call_all(parts, "collect")
    finally:
        for p in remotes:
            p.close()
        if progress:
            print(file=sys.stderr)
    out = _joined({k: [c[0][k] for c in collected if len(c[0][k])] for k in collected[0][0]}, d)
    if lost:
        out["boundary"] = np.concatenate([out["boundary"], *lost])
    return {
        **out,
        "complete": complete,
        "reason": reason,
        "levels": level,
        "evals": sum(c[1] for c in collected),
    }


def pave(
    problem: Problem,
    *,
    nominal: bool = True,
    use_gradient: bool = True,
    chunk: int = 65536,
    workers: int | None = None,
    parallel_threshold: int = 2048,
    max_seconds: float | None = None,
    max_boxes: int | None = None,
    progress: bool = False,
    should_stop: Callable[[], bool] | None = None,
    max_memory: int | None = None,
    refine_slices: int = 8,
    min_level: int = 1024,
) -> Paving:
    """Pave the robust feasible set of ``problem`` (see the module docstring).

    ``nominal``: also pave with the uncertain parameters at their nominal values.
    ``use_gradient``: derivative enclosures for monotonicity (faces and worst corners).
    ``chunk``: boxes per kernel call (bounds the transient memory). ``workers``: worker
    processes (fork; ``None``: every core, 1: none). Once the frontier holds
    ``parallel_threshold`` boxes it is dealt out to the workers, which keep their share
    and its descendants to the end (final refinement included), so a level moves no
    boxes between processes. The paving holds the same boxes whatever ``workers`` is;
    the order of the box arrays depends on it.
    ``max_seconds``/``max_boxes``/``should_stop``: early stop (shared by both pavings;
    unfinished boxes become boundary). ``max_memory`` (bytes): refuse, before any work,
    a query whose estimated box count (:func:`estimate_boxes`) would not fit (default:
    half the available memory). ``refine_slices``: slabs per final boundary box, cut by
    bisection across the boundary (0 or 1: no final refinement). ``min_level``: while the
    frontier holds fewer boxes, it is bisected again before being classified (1: classify
    after every bisection).
    """
    if min_level < 1:
        raise ValueError(f"min_level = {min_level!r} must be >= 1")
    if refine_slices < 0:
        raise ValueError(f"refine_slices = {refine_slices!r} must be >= 0")
    if chunk < 1:
        raise ValueError(f"chunk = {chunk!r} must be >= 1")
    if workers is None:  # the cores this process may run on (containers may allow fewer)
        workers = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    elif isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"workers = {workers!r} must be an integer >= 1 (None: every core)")
    workers = int(workers)
    if parallel_threshold < 1:
        raise ValueError(f"parallel_threshold = {parallel_threshold!r} boxes must be >= 1")
    _check_memory(problem, chunk, max_memory)
    t0 = time.perf_counter()
    kw = dict(
        use_gradient=use_gradient,
        chunk=chunk,
        workers=workers,
        parallel_threshold=parallel_threshold,
        max_boxes=max_boxes,
        progress=progress,
        should_stop=should_stop,
        refine_slices=int(refine_slices),
        min_level=int(min_level),
    )
    r = _run(problem, max_seconds=max_seconds, label="robust", **kw)
    nom = None
    if nominal and problem.uncertain:
        left = None if max_seconds is None else max(0.0, max_seconds - (time.perf_counter() - t0))
        nom = _run(problem.nominal(), max_seconds=left, label="nominal", **kw)
    elif nominal:
        nom = r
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
    )
