"""Guaranteed range tables of a normalised response ``psi(theta, zeta)`` over bins of ``theta``.

The first-mode responses are products of a gain and a *normalised* response of two
variables (physics/dynamics.py): the step response ``y = K U sigma(wr t, zeta)``,
``|G(jw)| = K M(w/wr, zeta)``, the phase ``P(w/wr, zeta)``. A :class:`ProfileTable`
holds, for every bin ``[e_i, e_i+1]`` of ``theta`` (``theta = wr t`` or ``w/wr``), a
guaranteed enclosure of ``psi`` over the bin times the whole damping box ``Z``; the
enclosure of ``psi`` over any ``theta`` interval is then the hull of the bins it meets,
found in O(1) per query with sparse tables (:meth:`ProfileTable.over`). Thousands of
cells times tens of parameter sub-boxes are then a few array look-ups instead of as
many bound problems.

Each bin is enclosed by the steps of the bound engine (:mod:`robustpiezo.bounds`):
monotonicity in ``zeta`` (the box collapses to the face where ``psi`` is least, or
greatest), then the mean-value form in ``(theta, zeta)`` intersected with the natural
evaluation; bins where ``psi`` is not monotone in ``zeta`` are split in ``zeta`` and
enclosed piece by piece (the hull of the pieces' enclosures encloses the bin).
Soundness: every step encloses the range of ``psi`` over its box (the kernel rounds
outward), the union of the pieces is the bin, and the query takes every bin that meets
the interval, so the true range over the interval lies in the returned hull.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .autodiff import value_and_gradient
from .bounds import centred_lower, monotone_faces
from .intervals import Interval

__all__ = ["ProfileTable", "build_profile", "geometric_edges", "uniform_edges"]

Profile = Callable[[Any, Any], Any]


def uniform_edges(start: float, stop: float, width: float, fine_from_zero: float = 0.0) -> np.ndarray:
    """Bin edges (floats, increasing) covering ``[start, stop]`` with bins at most ``width``
    wide; when ``fine_from_zero > 0`` and ``start == 0``, the bins near 0 are geometric
    (relative width ``fine_from_zero``) from ``width * fine_from_zero`` up to ``width``."""
    if start == 0 and fine_from_zero > 0:
        first = width * fine_from_zero
        n_geo = int(np.ceil(np.log(1 / fine_from_zero) / np.log1p(fine_from_zero)))
        geo = first * (1 + fine_from_zero) ** np.arange(n_geo)
        geo = geo[geo < width]
        n = int(np.ceil((stop - width) / width)) + 1
        lin = width + width * np.arange(n)
        return np.unique(np.concatenate([[0.0], geo, lin[lin < stop], [stop]]))
    n = max(1, int(np.ceil((stop - start) / width)))
    return np.linspace(start, stop, n + 1)


def geometric_edges(start: float, stop: float, relative_width: float) -> np.ndarray:
    """Bin edges (floats, increasing) of ``[start, stop]`` (``0 < start``), each bin at
    most ``relative_width`` wide relative to its lower edge."""
    n = max(1, int(np.ceil(np.log(stop / start) / np.log1p(relative_width))))
    e = np.geomspace(start, stop, n + 1)
    e[0], e[-1] = start, stop
    return e


class _SparseTable:
    """Range-maximum queries over a fixed array in O(1) (doubling table)."""

    def __init__(self, values: np.ndarray) -> None:
        levels = [np.asarray(values, dtype=np.float64)]
        span = 1
        while 2 * span <= levels[0].size:
            prev = levels[-1]
            levels.append(np.maximum(prev[:-span], prev[span:]))
            span *= 2
        self.levels = levels

    def max(self, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """``max(values[i..j])`` (inclusive, ``i <= j``), elementwise."""
        length = j - i + 1
        k = np.floor(np.log2(np.maximum(length, 1))).astype(int)
        out = np.empty(i.shape)
        for level in np.unique(k):
            sel = k == level
            a = self.levels[level]
            out[sel] = np.maximum(a[i[sel]], a[j[sel] - (1 << level) + 1])
        return out


@dataclass(frozen=True)
class ProfileTable:
    """Enclosures ``[lo_i, hi_i]`` of ``psi`` over ``[edges_i, edges_i+1] x zeta``."""

    edges: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "_max_hi", _SparseTable(self.hi))
        object.__setattr__(self, "_max_neg_lo", _SparseTable(-self.lo))

    def over(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Enclosure ``(lo, hi)`` of ``psi`` over ``[a, b] x zeta`` for each pair (``a <= b``,
        floats): the hull of every bin meeting ``[a, b]``; ``(-inf, inf)`` where ``[a, b]``
        leaves the table (no information is encoded soundly as the whole line)."""
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        inside = (a >= self.edges[0]) & (b <= self.edges[-1]) & (a <= b)
        n = self.lo.size
        # bins i with edges[i] <= b and edges[i+1] >= a (closed bins: a shared edge counts twice)
        i = np.clip(np.searchsorted(self.edges, a, side="left") - 1, 0, n - 1)
        j = np.clip(np.searchsorted(self.edges, b, side="right") - 1, 0, n - 1)
        i, j = np.where(inside, i, 0), np.where(inside, np.maximum(i, j), 0)
        hi = np.where(inside, self._max_hi.max(i, j), np.inf)  # type: ignore[attr-defined]
        lo = np.where(inside, -self._max_neg_lo.max(i, j), -np.inf)  # type: ignore[attr-defined]
        return lo, hi


def _ad(psi: Profile, lo: np.ndarray, hi: np.ndarray) -> tuple[Interval, np.ndarray, np.ndarray]:
    """``psi`` and its gradient in ``(theta, zeta)`` enclosed over the boxes ``[lo, hi]`` (rows)."""
    box = {"theta": Interval._make(lo[:, 0], hi[:, 0]), "zeta": Interval._make(lo[:, 1], hi[:, 1])}
    v, g = value_and_gradient(lambda p: psi(p["theta"], p["zeta"]), box, ["theta", "zeta"])
    m = lo.shape[0]
    g_lo = np.column_stack([np.broadcast_to(g[n].lo, (m,)) for n in ("theta", "zeta")])
    g_hi = np.column_stack([np.broadcast_to(g[n].hi, (m,)) for n in ("theta", "zeta")])
    return Interval._make(np.broadcast_to(v.lo, (m,)), np.broadcast_to(v.hi, (m,))), g_lo, g_hi


def _enclose_boxes(
    psi: Profile, t_lo: np.ndarray, t_hi: np.ndarray, z_lo: np.ndarray, z_hi: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Enclosure ``(lo, hi)`` of ``psi`` over each box ``[t] x [z]`` and whether ``psi`` is
    monotone in ``zeta`` there: the bound engine's steps on two variables, both ends in
    shared calls. (a) the box collapses to the face where ``psi`` is least (greatest),
    found from the gradient enclosure over the box; a face that is a point is evaluated
    there (its interval encloses the exact extreme); (b) on the other faces the
    mean-value form with the face's own gradient, intersected with the natural enclosure."""
    lo0 = np.column_stack([t_lo, z_lo])
    hi0 = np.column_stack([t_hi, z_hi])
    m = lo0.shape[0]
    v, g_lo, g_hi = _ad(psi, lo0, hi0)
    monotone = (g_lo[:, 1] >= 0) | (g_hi[:, 1] <= 0)
    # faces of the minimum of psi (rows 0..m-1) and of the minimum of -psi (rows m..2m-1)
    f_lo_min, f_hi_min = monotone_faces(lo0, hi0, g_lo, g_hi)
    f_lo_max, f_hi_max = monotone_faces(lo0, hi0, -g_hi, -g_lo)
    f_lo = np.concatenate([f_lo_min, f_lo_max])
    f_hi = np.concatenate([f_hi_min, f_hi_max])
    sign = np.concatenate([np.ones(m), -np.ones(m)])
    point = np.all(f_lo == f_hi, axis=1)
    low = np.full(2 * m, -np.inf)  # lower bound of sign*psi on each face
    if point.any():
        pv = psi(Interval(f_lo[point, 0]), Interval(f_lo[point, 1]))
        pv = Interval._make(np.broadcast_to(pv.lo, (int(point.sum()),)), np.broadcast_to(pv.hi, (int(point.sum()),)))
        low[point] = np.where(sign[point] > 0, pv.lo, -pv.hi)
    rest = np.flatnonzero(~point)
    if rest.size:
        w, wg_lo, wg_hi = _ad(psi, f_lo[rest], f_hi[rest])
        c = 0.5 * f_lo[rest] + 0.5 * f_hi[rest]
        fc = psi(Interval(c[:, 0]), Interval(c[:, 1]))
        fc = Interval._make(np.broadcast_to(fc.lo, (rest.size,)), np.broadcast_to(fc.hi, (rest.size,)))
        s = sign[rest]
        sc = s[:, None]
        # sign*psi, its value at the centre and its gradient: negation is exact
        s_fc = Interval._make(np.where(s > 0, fc.lo, -fc.hi), np.where(s > 0, fc.hi, -fc.lo))
        s_glo = np.where(sc > 0, wg_lo, -wg_hi)
        s_ghi = np.where(sc > 0, wg_hi, -wg_lo)
        nat = np.where(s > 0, w.lo, -w.hi)
        low[rest] = np.fmax(nat, centred_lower(s_fc, s_glo, s_ghi, f_lo[rest], f_hi[rest], c))
    # the natural enclosure over the whole box is valid too: intersect
    lo_b = np.fmax(low[:m], v.lo)
    hi_b = np.fmin(-low[m:], v.hi)
    bad = np.isnan(lo_b) | np.isnan(hi_b)
    return np.where(bad, -np.inf, lo_b), np.where(bad, np.inf, hi_b), monotone


def build_profile(psi: Profile, edges: np.ndarray, zeta: Interval, zeta_pieces: int = 16) -> ProfileTable:
    """The :class:`ProfileTable` of ``psi(theta, zeta)`` (any number kind in, same kind
    out) on the bins of ``edges`` over the damping box ``zeta`` (a scalar Interval)."""
    edges = np.asarray(edges, dtype=np.float64)
    t_lo, t_hi = edges[:-1], edges[1:]
    n = t_lo.size
    z_lo, z_hi = float(zeta.lo), float(zeta.hi)
    with np.errstate(all="ignore"):
        lo, hi, mono = _enclose_boxes(psi, t_lo, t_hi, np.full(n, z_lo), np.full(n, z_hi))
        rest = np.flatnonzero(~mono)
        if rest.size and zeta_pieces > 1:
            # not monotone in zeta over the bin: enclose zeta_pieces slices, take the hull
            # (their union is the bin; each enclosure holds its slice's range)
            cuts = np.linspace(z_lo, z_hi, zeta_pieces + 1)
            cuts[0], cuts[-1] = z_lo, z_hi
            rep = np.repeat(rest, zeta_pieces)
            zl = np.tile(cuts[:-1], rest.size)
            zh = np.tile(cuts[1:], rest.size)
            plo, phi, _ = _enclose_boxes(psi, t_lo[rep], t_hi[rep], zl, zh)
            plo = plo.reshape(rest.size, zeta_pieces).min(axis=1)
            phi = phi.reshape(rest.size, zeta_pieces).max(axis=1)
            lo[rest] = np.fmax(lo[rest], plo)
            hi[rest] = np.fmin(hi[rest], phi)
    return ProfileTable(edges, lo, hi)
