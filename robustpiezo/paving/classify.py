"""The classification of boxes: derivative signs (monotonicity), faces and worst corners of
the parameter box (the quantifier), mean-value (centred) forms; the per-box state they carry.

Every decision is per box: it does not depend on the batch a box is classified in.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ..autodiff import mean_value_form
from ..intervals import Interval
from .problem import BOUNDARY, INSIDE, OUTSIDE, Constraint, GradientFn, ModelQuantity, Problem, Uncertain, Variable

__all__: list[str] = []  # internal steps of the engine (the classification of a level)


# ------------------------------------------------------------------ gradient provider
def _gradient_provider() -> GradientFn:
    """Value and partial-derivative enclosures: ``robustpiezo.autodiff.value_and_gradient``."""
    from ..autodiff import value_and_gradient

    return value_and_gradient


# ---------------------------------------------------------------------- classification
def _as_bounds(x: Any, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The bounds of ``x`` as arrays of shape ``(n,)``, not to be written (broadcast views
    or the value's own arrays: callers read them or copy)."""
    if isinstance(x, Interval):
        if x.lo.shape == (n,):  # the batch's shape already (no broadcast view needed)
            return x.lo, x.hi
        return np.broadcast_to(x.lo, (n,)), np.broadcast_to(x.hi, (n,))
    a = np.broadcast_to(np.asarray(x, dtype=np.float64), (n,))
    return a, a


def _full(a: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """``np.broadcast_to(a, shape)`` (read only), or ``a`` itself when it has that shape."""
    return a if a.shape == shape else np.broadcast_to(a, shape)


def _take(a: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``a[rows]`` (row indices, or a boolean mask of every row), the same new array:
    ``np.take``/``np.compress`` copy whole rows, several times cheaper than indexing a 2-D
    array (which copies row by row)."""
    if rows.dtype == np.bool_:
        if rows.shape != a.shape[:1]:  # a[mask] refuses this; compress would not
            raise IndexError(f"row mask of shape {rows.shape} for an array of shape {a.shape}")
        return np.compress(rows, a, axis=0)
    return np.take(a, rows, axis=0)


def _all_cols(a: np.ndarray) -> np.ndarray:
    """``a.all(axis=1)`` of a 2-D boolean array, as a fresh array: the columns combined
    one by one (the same truth values; numpy's reduction along a short last axis costs
    an order of magnitude more than a few whole-column operations)."""
    if a.shape[1] == 0:
        return np.ones(a.shape[0], dtype=bool)
    out = a[:, 0].copy()
    for j in range(1, a.shape[1]):
        out &= a[:, j]
    return out


def _any_cols(a: np.ndarray) -> np.ndarray:
    """``a.any(axis=1)`` of a 2-D boolean array, as a fresh array (see :func:`_all_cols`)."""
    if a.shape[1] == 0:
        return np.zeros(a.shape[0], dtype=bool)
    out = a[:, 0].copy()
    for j in range(1, a.shape[1]):
        out |= a[:, j]
    return out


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
    func: Callable[[Mapping[str, Any]], Any]  # c.func, or it without per-call checks (_evaluator)
    face_grad: bool = True  # derivative enclosures recomputed on the wide faces
    #: +1 (only ``lo`` finite) or -1 (only ``hi``) when the faces a box shares with its
    #: parent need no evaluation (one side, P in one piece: :func:`_known_faces`); else 0
    reuse_dir: int = 0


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
        func = _evaluator(c, problem.variables, unc, fixed)
        one_side = math.isfinite(c.lo) != math.isfinite(c.hi)
        reuse = (1 if math.isfinite(c.lo) else -1) if one_side and len(pieces) == 1 else 0
        out.append(
            _Prepared(c, [v.name for v in problem.variables], cont, unc, pieces, inner, fixed, g, func, reuse_dir=reuse)
        )
    return out


def _evaluator(
    c: Constraint, variables: Sequence[Variable], unc: Sequence[Uncertain], fixed: Mapping[str, Any]
) -> Callable[[Mapping[str, Any]], Any]:
    """The function the paving calls for ``c``: a model quantity's parameter checks run
    once, on the whole query (the design box times the uncertain box, with the fixed
    values), instead of on every batch. Every mapping the paving evaluates lies inside
    that one (sub-boxes, faces, centres and corners of it), so the checks, predicates
    inherited by subsets, would pass on each and change nothing
    (:meth:`ModelQuantity.prechecked`). A query the checks refuse as a whole keeps the
    checks per call (its parts inside the model's range are still paved)."""
    if not isinstance(c.func, ModelQuantity):
        return c.func
    hull = dict(fixed)
    for v in variables:
        hull[v.name] = Interval(v.lo, v.hi)
    for u in unc:
        hull[u.name] = Interval(u.lo, u.hi)
    return c.func.prechecked(hull) or c.func


def _centre(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """A float inside each ``[lo, hi]`` (the rounded midpoint, clipped into the interval)."""
    return np.clip(0.5 * lo + 0.5 * hi, lo, hi)


#: rows (box x P-piece) per model call at most; larger batches are classified in halves
_MAX_ROWS = 65536

#: rows from which the outside faces are evaluated in a second call, for the rows
#: whose inside test failed only (below: one call for all faces)
_TWO_PHASE_ROWS = 4096

#: levels after which inherited derivative enclosures are recomputed on the smaller box
#: when some sign is still unknown (every level while an x-sign is unknown)
_REFRESH = 3


_Cache = list[tuple[np.ndarray, np.ndarray, np.ndarray]]


@dataclass
class _Rows:
    """One batch of a constraint's classification: row ``r = q * n0 + i`` is box ``i``
    times P-piece ``q`` (piece-major), so a level costs three model calls per constraint
    whatever the number of pieces. ``glo, ghi, age``: the derivative cache of every row
    (columns: the variables, then the parameters; NaN = unknown)."""

    n0: int
    nq: int
    lo: np.ndarray
    hi: np.ndarray
    plo: np.ndarray
    phi: np.ndarray
    wide: list[int]  # parameters wide in some piece
    cols: list[int]  # derivative columns that matter: continuous variables, wide parameters
    glo: np.ndarray
    ghi: np.ndarray
    age: np.ndarray

    @property
    def n(self) -> int:
        return self.n0 * self.nq


def _rows(pc: _Prepared, lo: np.ndarray, hi: np.ndarray, cache: _Cache) -> _Rows:
    """Step 1: the boxes times the P-pieces as one batch of rows (see :class:`_Rows`)."""
    n0, d = lo.shape
    nq = len(pc.pieces)
    mu = len(pc.unc)
    n = n0 * nq
    wide = [j for j in range(mu) if any(p[0][j] < p[1][j] for p in pc.pieces)]
    return _Rows(
        n0,
        nq,
        np.tile(lo, (nq, 1)),
        np.tile(hi, (nq, 1)),
        np.repeat(np.stack([p[0] for p in pc.pieces]), n0, axis=0).reshape(n, mu),
        np.repeat(np.stack([p[1] for p in pc.pieces]), n0, axis=0).reshape(n, mu),
        wide,
        list(pc.cont) + [d + j for j in wide],
        np.concatenate([ck[0] for ck in cache]),
        np.concatenate([ck[1] for ck in cache]),
        np.concatenate([ck[2] for ck in cache]) + 1,
    )


def _refresh_derivatives(pc: _Prepared, rw: _Rows) -> tuple[np.ndarray, np.ndarray, int]:
    """Step 2: recompute the derivative enclosures of the rows where a sign is unknown.

    Only on the rows whose x-sign is unknown, or whose cache is ``_REFRESH`` levels old
    with some sign unknown, and only for the columns still unknown on some of them (a
    known sign stays known on sub-boxes, and a known column's face is thin in that
    coordinate, so its enclosure enters neither a test nor a mean-value form; the AD cost
    grows with the number of partials). New enclosures are intersected with the
    inherited ones (both hold on the row). Updates ``rw.glo/ghi/age`` in place; returns
    the natural enclosure of ``g`` the AD call gives on box x piece (``-inf, inf``
    elsewhere) and the evaluation count.
    """
    n = rw.n
    nat_lo, nat_hi = np.full(n, -np.inf), np.full(n, np.inf)
    if pc.grad is None or not rw.cols:
        return nat_lo, nat_hi, 0
    ncont = len(pc.cont)
    # per derivative column (rw.cols: the continuous variables, then the wide
    # parameters): its sign known on the row; a parameter that is thin in a row's piece
    # needs no sign there. Column by column (no 2-D gathers nor short-axis reductions)
    known = []
    for t, col in enumerate(rw.cols):
        kt = (rw.glo[:, col] >= 0) | (rw.ghi[:, col] <= 0)
        if t >= ncont:
            j = rw.wide[t - ncont]
            kt |= rw.plo[:, j] == rw.phi[:, j]
        known.append(kt)
    xknown = np.ones(n, dtype=bool)
    for kt in known[:ncont]:
        xknown &= kt
    allknown = xknown.copy()
    for kt in known[ncont:]:
        allknown &= kt
    need = ~allknown & ((rw.age >= _REFRESH) | ~xknown)
    idx = np.flatnonzero(need)
    if not idx.size:
        return nat_lo, nat_hi, 0
    box = dict(pc.fixed)
    for i, name in enumerate(pc.var_names):
        box[name] = Interval._make(np.take(rw.lo[:, i], idx), np.take(rw.hi[:, i], idx))
    for j, u in enumerate(pc.unc):
        box[u.name] = Interval._make(np.take(rw.plo[:, j], idx), np.take(rw.phi[:, j], idx))
    names = [pc.var_names[i] for i in pc.cont] + [pc.unc[j].name for j in rw.wide]
    todo = [t for t in range(len(rw.cols)) if not known[t][idx].all()]
    ucols = [rw.cols[t] for t in todo]
    wrt = [names[t] for t in todo]
    try:
        val, grads = pc.grad(pc.func, box, wrt)
    except (ArithmeticError, ValueError):
        val, grads = None, {}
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
        glo_c, ghi_c = rw.glo[:, col], rw.ghi[:, col]  # views: written through below
        old_l, old_h = np.take(glo_c, idx), np.take(ghi_c, idx)
        glo_c[idx] = np.where(ok, np.fmax(gl, old_l), old_l)
        ghi_c[idx] = np.where(ok, np.fmin(gh, old_h), old_h)
    rw.age[idx] = 0
    return nat_lo, nat_hi, idx.size


def _derivative_signs(pc: _Prepared, rw: _Rows, d: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[Interval]]:
    """Step 3: per row, the guaranteed signs of ``dg/dx_i`` (``sx``) and ``dg/dp_j``
    (``sp``; 0: unknown), the sign of the midpoint of ``dg/dp_j`` (``hint``: steers the
    choice of ``p*`` where the sign is not guaranteed) and every derivative enclosure as
    an ``Interval`` (``gall``; the whole line where unknown)."""
    n, mu = rw.n, len(pc.unc)
    have = ~(np.isnan(rw.glo) | np.isnan(rw.ghi))
    with np.errstate(invalid="ignore"):
        sign_all = _signs(rw.glo, rw.ghi)
    if len(pc.cont) == d:  # every variable continuous: the first d columns, as a copy
        sx = sign_all[:, :d].copy()
    else:
        sx = np.zeros((n, d), dtype=np.int8)
        sx[:, pc.cont] = sign_all[:, pc.cont]
    sp = np.zeros((n, mu), dtype=np.int8)
    hint = np.zeros((n, mu))
    if rw.wide:  # the midpoint signs of the wide parameters' columns only (elementwise)
        cols = [d + j for j in rw.wide]
        gl, gh = rw.glo[:, cols], rw.ghi[:, cols]
        with np.errstate(invalid="ignore"):
            mid_sign = np.where(have[:, cols], np.sign(0.5 * np.nan_to_num(gl) + 0.5 * np.nan_to_num(gh)), 0.0)
        for t, j in enumerate(rw.wide):
            sp[:, j] = sign_all[:, d + j]
            hint[:, j] = mid_sign[:, t]
    gall = [
        Interval._make(np.where(have[:, k], rw.glo[:, k], -np.inf), np.where(have[:, k], rw.ghi[:, k], np.inf))
        for k in range(d + mu)
    ]
    return sx, sp, hint, gall


def _test_faces(
    pc: _Prepared, rw: _Rows, sx: np.ndarray, sp: np.ndarray, hint: np.ndarray
) -> tuple[list[Any], np.ndarray]:
    """Step 4: the ``(x-face, p-face)`` pairs of the tests, and per row whether its piece
    meets the inner box (the outside tests need a real parameter value).

    Per finite side of the target: the bound face (the x-face and p-face minimising g
    for ``lo``, maximising for ``hi``; the box where a sign is unknown) for the inside
    test, and the x-face maximising (minimising) g at the point ``p*`` for the outside
    test. ``p*`` is the worst corner of (piece meet inner box) where g is monotone in
    ``p_j`` (any ``p*`` of P is sound); the inner bounds lie in the true box, so ``p*`` is
    a real parameter value, and it lies in the piece, where the x-signs hold.
    """
    c = pc.c
    ilo, ihi = pc.inner
    plo, phi, lo, hi = rw.plo, rw.phi, rw.lo, rw.hi
    # column by column: the values of the broadcast formulas, without numpy's slow
    # broadcasting against a short last axis
    lo_ok, hi_ok = np.empty_like(plo), np.empty_like(phi)
    for j in range(plo.shape[1]):
        np.maximum(ilo[j], plo[:, j], out=lo_ok[:, j])
        np.minimum(ihi[j], phi[:, j], out=hi_ok[:, j])
    meets = _all_cols(lo_ok <= hi_ok)  # per row (its piece)
    if meets.all():  # np.where below would pick the first operand everywhere
        pmid = _centre(lo_ok, hi_ok)
    else:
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
    return faces, meets


def _inside_rows(pc: _Prepared, rw: _Rows, sp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Step 5: the rows whose inside faces a box needs, per side (``need_lo, need_hi``),
    and the boxes monotone in every wide ``p_j`` (``mono_box``).

    Where the derivative in every wide ``p_j`` has one known sign, the same on every
    piece, g is monotone in p on the whole of box x P (every point of P lies in a piece
    where the signs hold, and P is convex), so min (max) of g over box x P is attained at
    the corner of P that the signs select; the piece holding that corner proves the bound
    for all of P. Such a box is inside when that piece passes (all pieces passing, the
    rule otherwise, implies it: this decides at least the same boxes).
    """
    n, n0, nq = rw.n, rw.n0, rw.nq
    need_lo = np.ones(n, dtype=bool)
    need_hi = np.ones(n, dtype=bool)
    mono_box = np.zeros(n0, dtype=bool)
    if nq > 1 and rw.wide:
        sw = sp[:, rw.wide].reshape(nq, n0, len(rw.wide))
        mono_box = _monotone_in_p(sw)
        s_row = np.broadcast_to(sw[0], (nq, n0, len(rw.wide))).reshape(n, len(rw.wide))
        holds_min, holds_max = _holds_corners(pc.pieces, rw.wide, rw.plo[:, rw.wide], rw.phi[:, rw.wide], s_row)
        mrow = mono_box[np.tile(np.arange(n0), nq)]
        need_lo = ~mrow | holds_min
        need_hi = ~mrow | holds_max
    return need_lo, need_hi, mono_box


def _known_faces(
    pc: _Prepared, rw: _Rows, sx: np.ndarray, known: np.ndarray | None
) -> tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """The rows whose bound face and whose ``p*`` face need no evaluation, and the record
    of this classification for the children (:class:`_State` ``faces``).

    For a one-sided constraint with P in one piece, a box left undecided failed its
    inside test on its bound face and its outside test on its ``p*`` face (an undecided
    row of one piece is a candidate of the outside test, or meets no inner point, which
    its children do not either). Its child that shares a face (the same end of the cut
    variable: :func:`robustpiezo.paving.bisection._bisect` keeps the record) has the same
    face where its derivative cache was not refreshed and its signs are the parent's:
    then the face, its centre, its derivative enclosures and so its enclosure are the
    parent's, computed anew to the same floats, and its test fails again. Skipping the
    evaluation and taking the whole line for it gives the same decisions: the inside
    test takes the max with the natural enclosure of the box, which the face's failing
    bound cannot raise, and the outside test cannot fire. ``known``: the inherited
    record (``(n, d + 1)`` int8: the parent's ``sign(dg/dx) * dir`` per variable, then
    bits 1 = bound face failed, 2 = ``p*`` face did not fire).
    """
    if not pc.reuse_dir or rw.nq != 1:
        return None, None, None
    d = sx.shape[1]
    f = (sx * np.int8(pc.reuse_dir)).astype(np.int8)
    record = np.empty((rw.n, d + 1), dtype=np.int8)
    record[:, :d] = f
    record[:, d] = 3
    if known is None:
        return None, None, record
    same = (rw.age != 0) & _all_cols(known[:, :d] == f)  # not refreshed, the same signs
    bits = known[:, d]
    return same & (bits & 1 != 0), same & (bits & 2 != 0), record


def _classify_constraint(
    pc: _Prepared, lo: np.ndarray, hi: np.ndarray, cache: _Cache, known: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, _Cache, np.ndarray | None]:
    """Per box: (inside, outside, margin, evaluations, derivative cache) for one constraint.

    ``cache[q] = (glo, ghi, age)``: enclosures of the partial derivatives (columns: the
    variables, then the uncertain parameters) on a box CONTAINING the current one (the
    parent's box, inherited on bisection; NaN = unknown) times P-piece ``q``. They stay
    valid on every sub-box, so the signs established on a parent are reused and the AD
    is recomputed only where a sign is still unknown. Every enclosure below is of ``g``
    on a subset of ``box x piece`` where those derivative enclosures hold, so the inside
    test (lower bound over the minimising face >= lo) and the outside test (upper bound
    over the box at one real point p* < lo) are sound.

    Steps: the rows (:func:`_rows`), the derivative enclosures (:func:`_refresh_derivatives`),
    their signs (:func:`_derivative_signs`), the faces and points of the tests
    (:func:`_test_faces`), the rows the inside test needs (:func:`_inside_rows`), the
    enclosures on the faces (:func:`_face_enclosures`), the decision (:func:`_decide`).
    """
    n0, d = lo.shape
    nq = len(pc.pieces)
    if n0 > 1 and n0 * nq > _MAX_ROWS:  # bound the transient memory: two halves
        h = n0 // 2
        k1, k2 = (None, None) if known is None else (known[:h], known[h:])
        r1 = _classify_constraint(pc, lo[:h], hi[:h], [tuple(a[:h] for a in ck) for ck in cache], k1)
        r2 = _classify_constraint(pc, lo[h:], hi[h:], [tuple(a[h:] for a in ck) for ck in cache], k2)
        merged = [
            tuple(np.concatenate([x, y]) for x, y in zip(c1, c2, strict=True))
            for c1, c2 in zip(r1[4], r2[4], strict=True)
        ]
        record = None if r1[5] is None or r2[5] is None else np.concatenate([r1[5], r2[5]])
        return (*(np.concatenate([r1[t], r2[t]]) for t in range(3)), r1[3] + r2[3], merged, record)  # type: ignore[return-value]
    rw = _rows(pc, lo, hi, cache)
    nat_lo, nat_hi, evals = _refresh_derivatives(pc, rw)
    new_cache = [tuple(a[q * n0 : (q + 1) * n0] for a in (rw.glo, rw.ghi, rw.age)) for q in range(nq)]
    sx, sp, hint, gall = _derivative_signs(pc, rw, d)
    faces, meets = _test_faces(pc, rw, sx, sp, hint)
    need_lo, need_hi, _mono = _inside_rows(pc, rw, sp)
    skip_bound, skip_star, record = _known_faces(pc, rw, sx, known)
    inside, outside, margin, ev = _decide(
        pc, rw, faces, meets, gall, need_lo, need_hi, nat_lo, nat_hi, skip_bound, skip_star
    )
    return inside, outside, margin, evals + ev, new_cache, record


def _decide(
    pc: _Prepared,
    rw: _Rows,
    faces: list[Any],
    meets: np.ndarray,
    gall: list[Interval],
    need_lo: np.ndarray,
    need_hi: np.ndarray,
    nat_lo: np.ndarray,
    nat_hi: np.ndarray,
    skip_bound: np.ndarray | None = None,
    skip_star: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Step 6: the inside test, the outside tests and the margins, per box.

    ``skip_bound``/``skip_star``: rows whose bound face / ``p*`` face is known to fail
    its test (:func:`_known_faces`): not evaluated, their enclosure the whole line.

    Large batches evaluate the inside faces first, then the p* faces of the outside tests
    only for the rows of boxes not inside whose own inside test failed (a row that passes
    it has g >= lo on box x piece, so g(x, p*) >= lo for its p*, and a box proved inside
    has no violating p at all: those outside tests cannot fire). Small batches evaluate
    every face of every row in one call (fewer calls, same decisions: the outside tests
    are restricted to the same rows in both paths, so that the decisions do not depend
    on the batch size: chunk, workers, time-limited steps).
    """
    c = pc.c
    n, n0, nq = rw.n, rw.n0, rw.nq
    mu = len(pc.unc)
    evals = 0
    rowbox = np.tile(np.arange(n0), nq)
    sides = []  # (bound face, p* face, rows needed for the inside test)
    if math.isfinite(c.lo):
        sides.append((0, 1, need_lo))
    if math.isfinite(c.hi):
        sides.append((len(sides) * 2, len(sides) * 2 + 1, need_hi))
    skipping = skip_bound is not None and (skip_bound.any() or skip_star.any())  # type: ignore[union-attr]
    two_phase = n >= _TWO_PHASE_ROWS
    enc = [[np.full(n, -np.inf), np.full(n, np.inf)] for _ in faces]
    # rows whose inside faces enter the decision (the same in both paths)
    evaluated = np.zeros(n, dtype=bool)
    for _b, _s, need in sides:
        evaluated |= need
    if two_phase:
        sel = np.flatnonzero(evaluated & ~skip_bound) if skipping else np.flatnonzero(evaluated)  # type: ignore[operator]
        enc1, ev = _face_enclosures(
            pc, _restrict([faces[b] for b, _s, _n in sides], sel, n, mu), [g[sel] for g in gall], sel.size
        )
        evals += ev
        for t, (b, _s, _n) in enumerate(sides):
            enc[b][0][sel], enc[b][1][sel] = enc1[t]
    elif skipping:  # every face on its rows still needed, in one call
        keep = {}
        for b, st, _n in sides:
            keep[b], keep[st] = ~skip_bound, ~skip_star  # type: ignore[operator]
        enc, ev = _faces_on_rows(pc, faces, [np.flatnonzero(keep[t]) for t in range(len(faces))], gall, n)
        evals += ev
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
        sel = np.flatnonzero(cand & ~skip_star) if skipping else np.flatnonzero(cand)  # type: ignore[operator]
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
    return inside & ~outside, outside, margin, evals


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
    pc: _Prepared,
    lo: np.ndarray,
    hi: np.ndarray,
    cache: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
    known: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, list[tuple[np.ndarray, np.ndarray, np.ndarray]], Any]:
    """:func:`_classify_constraint` on the P-pieces each box needs (:func:`_corner_pieces`):
    the boxes are grouped by the pieces they need and each group is classified with
    those pieces only (the derivative cache of the other pieces is left as it was).
    ``known``: the faces' record (:func:`_known_faces`; P in one piece only)."""
    nq = len(pc.pieces)
    if nq == 1:
        return _classify_constraint(pc, lo, hi, cache, known)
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
        r = _classify_constraint(
            sub, _take(lo, rows), _take(hi, rows), [tuple(_take(a, rows) for a in cache[q]) for q in qs]
        )
        ins[rows], out[rows], margin[rows] = r[0], r[1], r[2]
        evals += r[3]
        for q, ck in zip(qs, r[4], strict=True):  # in place, like _classify (disjoint rows)
            for old, part in zip(cache[q], ck, strict=True):
                old[rows] = part
    return ins, out, margin, evals, cache, None


def _faces_on_rows(
    pc: _Prepared, faces: list[Any], sels: list[np.ndarray], gall: list[Interval], n: int
) -> tuple[list[list[np.ndarray]], int]:
    """Enclosures of each face of ``faces`` on its rows ``sels[k]`` only (the whole line
    on the others), in one :func:`_face_enclosures` call: the rows of all faces as the
    rows of one face (the evaluation is row by row, so the floats are the same)."""
    mu = len(pc.unc)
    parts = [_restrict([f], sel, n, mu)[0] for f, sel in zip(faces, sels, strict=True)]
    joined = (
        (np.concatenate([xf[0] for xf, _pf in parts]), np.concatenate([xf[1] for xf, _pf in parts])),
        (np.concatenate([pf[0] for _xf, pf in parts]), np.concatenate([pf[1] for _xf, pf in parts])),
    )
    rows = np.concatenate(sels)
    g_rows = [Interval._make(g.lo[rows], g.hi[rows]) for g in gall]
    got, ev = _face_enclosures(pc, [joined], g_rows, rows.size)
    enc = [[np.full(n, -np.inf), np.full(n, np.inf)] for _ in faces]
    off = 0
    for k, sel in enumerate(sels):
        enc[k][0][sel], enc[k][1][sel] = got[0][0][off : off + sel.size], got[0][1][off : off + sel.size]
        off += sel.size
    return enc, ev


def _restrict(faces: list[Any], sel: np.ndarray, n: int, mu: int) -> list[Any]:
    """The ``(x-face, p-face)`` pairs of ``faces`` on the rows ``sel`` only."""
    return [
        (
            (_take(xf[0], sel), _take(xf[1], sel)),
            (_take(_full(pf[0], (n, mu)), sel), _take(_full(pf[1], (n, mu)), sel)),
        )
        for xf, pf in faces
    ]


#: one batch of rows of :func:`_face_enclosures`: (face index, row indices (None: all n),
#: xlo, xhi, plo, phi, is_centre)
_FaceRow = tuple[int, np.ndarray | None, np.ndarray, np.ndarray, np.ndarray, np.ndarray, bool]


def _face_rows(faces: list[Any], n: int, mu: int) -> list[_FaceRow]:
    """Step 1: the rows to evaluate: every face, and the centre of every face that is
    wide in some coordinate (for the mean-value form)."""
    rows: list[_FaceRow] = []
    for k, (xf, pf) in enumerate(faces):
        pfl, pfh = _full(pf[0], (n, mu)), _full(pf[1], (n, mu))
        rows.append((k, None, xf[0], xf[1], pfl, pfh, False))
        wide_row = _any_cols(xf[0] < xf[1]) | _any_cols(pfl < pfh)
        ridx = np.flatnonzero(wide_row)
        if ridx.size:
            cx = _centre(_take(xf[0], ridx), _take(xf[1], ridx))
            cp = _centre(_take(pfl, ridx), _take(pfh, ridx))
            rows.append((k, ridx, cx, cx, cp, cp, True))
    return rows


def _natural_enclosures(pc: _Prepared, rows: list[_FaceRow]) -> tuple[np.ndarray, np.ndarray]:
    """Step 2: ``g`` on every row in ONE natural interval evaluation (lower, upper bounds).

    An undefined quantity on part of the batch (an exception) or an empty enclosure (NaN)
    leaves the rows undecided: the whole line, never a guess.
    """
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
        r_lo, r_hi = _as_bounds(pc.func(args), m)
        r_lo, r_hi = r_lo.copy(), r_hi.copy()
    except (ArithmeticError, ValueError):
        r_lo, r_hi = np.full(m, -np.inf), np.full(m, np.inf)
    bad = np.isnan(r_lo) | np.isnan(r_hi)
    r_lo[bad], r_hi[bad] = -np.inf, np.inf
    return r_lo, r_hi


def _face_derivatives(
    pc: _Prepared, faces: list[Any], rows: list[_FaceRow], gall: list[Interval], n: int
) -> tuple[dict[int, list[Any]], int]:
    """Step 3: derivative enclosures ON the wide faces (thin in the monotone coordinates).

    Much tighter than those on box x piece, which the mean-value form then exploits. One
    AD call for all wide faces; each enclosure is intersected with the box-level one of
    ``gall`` (both hold on the face). Returns ``{face index: enclosures per column}`` for
    the wide rows of each face, and the evaluation count.
    """
    face_g: dict[int, list[Any]] = {}
    reqs = [(k, ridx) for (k, ridx, *_rest, is_c) in rows if is_c]
    if pc.grad is None or not pc.face_grad or not reqs:
        return face_g, 0
    d, mu = len(pc.var_names), len(pc.unc)

    def stacked(side: int) -> np.ndarray:
        return np.concatenate(
            [
                np.concatenate(
                    [_take(faces[k][0][side], ridx), _take(_full(faces[k][1][side], (n, mu)), ridx)], axis=1
                )
                for k, ridx in reqs
            ]
        )

    zl, zh = stacked(0), stacked(1)
    wcols = [col for col in range(d + mu) if (zl[:, col] < zh[:, col]).any()]
    names = pc.var_names + [u.name for u in pc.unc]
    fbox = dict(pc.fixed)
    for col, name in enumerate(names):
        fbox[name] = Interval._make(zl[:, col], zh[:, col])
    try:
        _v, fgr = pc.grad(pc.func, fbox, [names[col] for col in wcols])
    except (ArithmeticError, ValueError):
        fgr = {}
    off = 0
    for k, ridx in reqs:
        per_col: list[Any] = []
        for col, name in enumerate(names):
            base = gall[col][ridx]
            if col in wcols and name in fgr:
                gl, gh = _as_bounds(fgr[name], zl.shape[0])
                gl, gh = gl[off : off + ridx.size], gh[off : off + ridx.size]
                okg = ~(np.isnan(gl) | np.isnan(gh))
                base = Interval._make(
                    np.where(okg, np.fmax(gl, base.lo), base.lo),
                    np.where(okg, np.fmin(gh, base.hi), base.hi),
                )
            per_col.append(base)
        face_g[k] = per_col
        off += ridx.size
    return face_g, zl.shape[0]


def _face_enclosures(
    pc: _Prepared, faces: list[Any], gall: list[Interval], n: int
) -> tuple[list[list[np.ndarray]], int]:
    """Enclosures of ``g`` on each ``(x-face, p-face)`` of ``faces`` (rows of length ``n``).

    The rows (:func:`_face_rows`), one natural evaluation for all faces and their centres
    (:func:`_natural_enclosures`), one AD call for the derivative enclosures on the wide
    faces (:func:`_face_derivatives`), then the natural enclosure of each face meets its
    mean-value form (:func:`robustpiezo.autodiff.mean_value_form`). Returns ``(enc, evaluations)`` with
    ``enc[k] = [lower, upper]`` bounds of face ``k``.
    """
    mu = len(pc.unc)
    rows = _face_rows(faces, n, mu)
    r_lo, r_hi = _natural_enclosures(pc, rows)
    evals = r_lo.shape[0]
    face_g, ev = _face_derivatives(pc, faces, rows, gall, n)
    evals += ev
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
        assert ridx is not None
        (xf, pf) = faces[k]
        zlo = np.concatenate([_take(xf[0], ridx), _take(_full(pf[0], (n, mu)), ridx)], axis=1)
        zhi = np.concatenate([_take(xf[1], ridx), _take(_full(pf[1], (n, mu)), ridx)], axis=1)
        zc = np.concatenate([cxl, cpl], axis=1)
        grads_k = face_g.get(k) or [g[ridx] for g in gall]
        g_lo = np.stack([g.lo for g in grads_k], axis=1)
        g_hi = np.stack([g.hi for g in grads_k], axis=1)
        # the derivative enclosures hold on the face (face_g) or on box x piece (gall):
        # convex sets holding the face and its centre
        cf = mean_value_form(Interval._make(blo, bhi), g_lo, g_hi, zlo, zhi, zc)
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
    #: ``faces[k]``: the record of constraint ``k``'s last classification of a box
    #: containing this one, for the faces this box shares with it (:func:`_known_faces`;
    #: ``(n, d + 1)`` int8, all 0: nothing known)
    faces: list[np.ndarray]

    @staticmethod
    def fresh(prepared: list[_Prepared], n: int, d: int) -> _State:
        cache = []
        for pc in prepared:
            w = d + len(pc.unc)
            cache.append([(np.full((n, w), np.nan), np.full((n, w), np.nan), np.full(n, 10**6)) for _ in pc.pieces])
        faces = [np.zeros((n, d + 1), dtype=np.int8) for _ in prepared]
        return _State(np.zeros((n, len(prepared)), dtype=bool), np.full(n, np.inf), cache, faces)

    def take(self, idx: np.ndarray) -> _State:
        return _State(
            _take(self.done, idx),
            self.margin[idx],
            [[(_take(a, idx), _take(b, idx), c[idx]) for (a, b, c) in ck] for ck in self.cache],
            [_take(f, idx) for f in self.faces],
        )

    def forget_faces(self) -> _State:
        """The same state with nothing known of the faces (for classifications with other
        settings than the parents': the final refinement's face derivatives)."""
        return _State(self.done, self.margin, self.cache, [np.zeros_like(f) for f in self.faces])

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
            [np.concatenate([p.faces[k] for p in parts]) for k in range(len(parts[0].faces))],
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
    faces = [f.copy() for f in state.faces]
    evals = 0
    for k, pc in enumerate(prepared):
        idx = np.flatnonzero(~outside & ~done[:, k])
        if idx.size == 0:
            continue
        every = idx.size == n  # no gather / scatter of the cache
        sub = cache[k] if every else [(_take(a, idx), _take(b, idx), c[idx]) for (a, b, c) in cache[k]]
        ins, out, mg, ev, sub, record = _classify_pieces(pc, _take(lo, idx), _take(hi, idx), sub, _take(faces[k], idx))
        if record is not None:
            if every:  # a fresh array of every row
                faces[k] = record
            else:
                faces[k][idx] = record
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
    inside = _all_cols(done) & ~outside
    status = np.where(outside, OUTSIDE, np.where(inside, INSIDE, BOUNDARY)).astype(np.int8)
    return status, margin, evals, _State(done, margin, cache, faces)
