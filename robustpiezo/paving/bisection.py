"""Bisection and refinement: the initial boxes, the cut of a box, the choice of the variable
to cut (the smear), and the final refinement that thins the boundary across itself."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from .classify import _classify, _Prepared, _State, _take
from .problem import BOUNDARY, INSIDE, OUTSIDE, Variable

__all__: list[str] = []  # internal steps of the engine (initial boxes, bisection, final refinement)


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


def _bisect(
    lo: np.ndarray, hi: np.ndarray, state: _State, j: np.ndarray, rows: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, _State]:
    """Both halves of every box, cut at the midpoint of variable ``j[i]``.

    The midpoint is any float of ``[a, b]`` (rounded, then clipped): the two halves share
    it, so they cover the box whatever the rounding. Both inherit the parent's state
    (derivative enclosures on a containing box stay valid). ``rows``: bisect the boxes
    ``rows`` of ``lo, hi, state`` only (their states gathered once for both halves).
    """
    if rows is None:
        both = _State.concat([state, state])
    else:
        lo, hi = _take(lo, rows), _take(hi, rows)
        both = state.take(np.concatenate([rows, rows]))
    m, d = lo.shape
    r = np.arange(m)
    hi1 = np.array(hi, order="C")  # copies: the flat views below index them element-wise
    lo2 = np.array(lo, order="C")
    at = r * d + j  # flat index of (row, j[row]): 1-D indexing, cheaper than [rows, j]
    a, b = lo2.reshape(-1)[at], hi1.reshape(-1)[at]
    mid = np.clip(0.5 * a + 0.5 * b, a, b)
    hi1.reshape(-1)[at] = mid
    lo2.reshape(-1)[at] = mid
    # the faces known on the parent (classify._known_faces) that each half shares: the
    # lower half keeps the faces at lo_j (bound face where the record's sign is > 0, the
    # p* face where it is < 0), the upper half those at hi_j; a face spanning the cut
    # variable (sign 0) is no half's
    for k in range(len(both.faces)):
        f = both.faces[k][:m]  # the parents' records (both halves start as copies)
        fj, bits = f[r, j], f[:, d]
        low = (bits & np.where(fj > 0, 1, 0)) | (bits & np.where(fj < 0, 2, 0))
        up = (bits & np.where(fj < 0, 1, 0)) | (bits & np.where(fj > 0, 2, 0))
        both.faces[k][:, d] = np.concatenate([low, up]).astype(np.int8)
    return np.concatenate([lo, lo2]), np.concatenate([hi1, hi]), both


def _argmax_cols(a: np.ndarray) -> np.ndarray:
    """``np.argmax(a, axis=1)`` of a 2-D float array, column by column: the first index
    of the row's largest value, or of its first NaN (as numpy's: NaN counts as the
    maximum); the same indices, without numpy's slow reduction along a short axis."""
    best = a[:, 0].copy()
    idx = np.zeros(a.shape[0], dtype=np.intp)
    for j in range(1, a.shape[1]):
        c = a[:, j]
        upd = (c > best) | (np.isnan(c) & ~np.isnan(best))
        idx[upd] = j
        best[upd] = c[upd]
    return idx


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
    # Column by column (variable i): every value is the elementwise one of the whole-array
    # formulas (the same operations on the same floats, the constraints and pieces in the
    # same order), without numpy's slow broadcasting of an (n, d) array against d values
    n, d = lo.shape
    acts = [~state.done[:, k] for k in range(len(prepared))]
    rels, smears, unknowns, cands = [], [], [], []
    for i in range(d):
        wi = hi[:, i] - lo[:, i]
        if np.isfinite(eps[i]):
            with np.errstate(invalid="ignore", divide="ignore"):
                rel = wi / eps[i]
        else:
            rel = np.zeros(n)
        smear = np.zeros(n)
        unknown = np.zeros(n, dtype=bool)
        depends = np.zeros(n, dtype=bool)
        for k, pc in enumerate(prepared):
            act = acts[k]
            for glo, ghi, _age in state.cache[k]:
                mag = np.fmax(np.abs(glo[:, i]), np.abs(ghi[:, i]))
                unk = ~np.isfinite(mag)  # NaN: not computed; inf: no information either
                with np.errstate(invalid="ignore", over="ignore"):
                    smear = np.where(act & ~unk, np.fmax(smear, mag * wi / pc.c.scale), smear)
                unknown |= act & unk
                depends |= act & (unk | (mag > 0))
        rels.append(rel)
        smears.append(smear)
        unknowns.append(unknown)
        cands.append((rel > 1.0) & depends)
    final = np.ones(n, dtype=bool)
    blind = np.zeros(n, dtype=bool)
    for i in range(d):
        final &= ~cands[i]
        blind |= unknowns[i] & cands[i]
    score = np.empty((n, d))
    for i in range(d):
        score[:, i] = np.where(cands[i], np.where(blind, rels[i], smears[i]), -1.0)
    return _argmax_cols(score), final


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
    j = _argmax_cols(score)
    parts: dict[str, list[np.ndarray]] = {"inside": [], "boundary": [], "outside": [], "margin": []}
    evals = 0
    state = state.forget_faces()  # the levels classified without face derivatives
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
                parts[key].append(np.stack([_take(lo, sel), _take(hi, sel)], -1))
                if status == INSIDE:
                    parts["margin"].append(mg[sel])
        und = np.flatnonzero((st == BOUNDARY) & keep)
        lo, hi, state, j = _take(lo, und), _take(hi, und), state.take(und), j[und]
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
