"""sin, cos and atan of the interval kernel against mpmath: enclosure, extrema, tightness.

The reference is mpmath with pi to 2400 bits (enough to reduce any double exactly:
|x| < 2**1024 and the reduced argument of a double is never below 2**-62 |x|... far
above 2**-2400) or at 60 digits for values. Checked here:

* the constants of the reduction (pi/2 to 1200 bits from Machin's formula in integers,
  its Cody-Waite split, the float just above pi/2);
* both reductions (vectorised up to 2**20, exact integer beyond) enclose ``x - k pi/2``
  on random and on the hardest points (doubles next to multiples of pi/2, up to the
  double closest to one, 6381956970095103 * 2**797);
* hypothesis: a random double in a random interval (magnitudes 1e-300 .. 1e300) has its
  sin/cos/atan (mpmath, 60 digits) inside the enclosure;
* extrema: every interval containing an odd multiple of pi/2 gets sin's bound +-1
  (and cos at multiples of pi), however close the multiple is to an end;
* tightness: every bound within ``ULPS`` floats of the tightest binary64 bound of the
  exact range (computed with mpmath); the measured maximum is printed.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from fractions import Fraction

import mpmath
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robustpiezo.intervals import Interval
from robustpiezo.intervals import elementary as el

PREC = 2400  # bits of the mpmath reference for reductions and exact ranges
ULPS = 14  # the tightness stated in intervals.elementary.sin's docstring and README (13 measured)
N = 16  # intervals per hypothesis example (one vectorised call each)


def _ordinal(x: float) -> int:
    """Floats in order as integers (consecutive floats differ by 1; -0 == +0 == 0)."""
    i = struct.unpack("<q", struct.pack("<d", float(x)))[0]
    return i if i >= 0 else -(i & 0x7FFFFFFFFFFFFFFF)


def _floor_float(v: mpmath.mpf) -> float:
    """The largest double <= v."""
    d = float(v)
    return float(np.nextafter(d, -math.inf)) if mpmath.mpf(d) > v else d


def _ceil_float(v: mpmath.mpf) -> float:
    d = float(v)
    return float(np.nextafter(d, math.inf)) if mpmath.mpf(d) < v else d


# ---------------------------------------------------------------------------------
# constants and reductions
# ---------------------------------------------------------------------------------


def test_pi_constants() -> None:
    with mpmath.workprec(PREC):
        half_pi = mpmath.pi / 2
        assert abs(half_pi * mpmath.mpf(2) ** el._Q - el._PI_HALF_Q) < 2
        parts = (el._C1, el._C2, el._C3, el._C4)
        # the doubled tail bound still covers |pi/2 - sum| when halved
        assert abs(half_pi - sum(mpmath.mpf(c) for c in parts)) <= mpmath.mpf(el._C_TAIL) / 2
        # k * c_i exact for |k| < 2**20: at most 33 significant bits in c1, c2, c3
        for c, bits in zip(parts, (33, 33, 33, 53), strict=True):
            assert Fraction(c).numerator.bit_length() <= bits
        assert mpmath.mpf(el._PI_HALF_UP) > half_pi > mpmath.mpf(float(np.nextafter(el._PI_HALF_UP, 0)))
        assert mpmath.mpf(el._TWO_OVER_PI) == mpmath.mpf(float(1 / half_pi))


def _hard_points(kmax: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """Doubles nearest to k pi/2 and their neighbours (the reduced argument cancels)."""
    ks = np.unique(np.concatenate([np.arange(-40, 41), rng.integers(-kmax, kmax, count)]))
    out = []
    with mpmath.workprec(PREC):
        for k in ks:
            x = float(int(k) * mpmath.pi / 2)
            out += [x, float(np.nextafter(x, math.inf)), float(np.nextafter(x, -math.inf))]
    return np.array(out)


def _check_reduction(x: float, k: float | int, lo: float, hi: float) -> float:
    """Assert ``x - k pi/2`` lies in ``[lo, hi]`` and ``|.| < pi/2``; return the width in ulps."""
    with mpmath.workprec(PREC):
        exact = mpmath.mpf(x) - int(k) * mpmath.pi / 2
        assert mpmath.mpf(lo) <= exact <= mpmath.mpf(hi), (x, k, lo, hi, exact)
        assert abs(exact) < 0.8, (x, k)
    return _ordinal(hi) - _ordinal(lo)


def test_fast_reduction_encloses() -> None:
    rng = np.random.default_rng(2)
    x = np.concatenate(
        [rng.uniform(-(2.0**20), 2.0**20, 3000), rng.uniform(-10, 10, 1000), _hard_points(667000, 600, rng)]
    )
    x = x[np.abs(x) <= el._FAST_MAX]
    k, r, d = el._reduce_fast(x)
    with mpmath.workprec(PREC):
        for xi, ki, ri, di in zip(x, k, r, d, strict=True):
            exact = mpmath.mpf(float(xi)) - int(ki) * mpmath.pi / 2
            assert abs(exact - mpmath.mpf(float(ri))) <= mpmath.mpf(float(di)), (xi, ki, ri, di)
            assert abs(exact) < 0.8
            # the error bound is within a few ulps of r (d = 0 when k = 0: exact)
            assert di <= 4 * np.spacing(abs(ri)) and (ki != 0 or (di == 0 and ri == xi))


def test_exact_reduction_encloses_large_and_hardest_arguments() -> None:
    rng = np.random.default_rng(3)
    x = list(10.0 ** rng.uniform(6, 308, 400) * rng.choice([-1.0, 1.0], 400))
    x += [6381956970095103 * 2.0**797, 2.0**1023, -1e300, 1e22, 5e-324, 0.5, -3.0]
    x += list(_hard_points(2**45, 100, rng))
    for v in x:
        k, lo, hi = el._reduce_exact(float(v))
        assert _check_reduction(float(v), k, lo, hi) <= 1


def test_fast_and_exact_reductions_agree() -> None:
    x = np.random.default_rng(4).uniform(-(2.0**20), 2.0**20, 300)
    k, r, d = el._reduce_fast(x)
    for v, kf, rf, df in zip(x, k, r, d, strict=True):
        ke, lo, hi = el._reduce_exact(float(v))
        assert ke == int(kf) and max(rf - df, lo) <= min(rf + df, hi)


# ---------------------------------------------------------------------------------
# enclosure (hypothesis)
# ---------------------------------------------------------------------------------

SCALES = [0.0, 1e-300, 1e-8, 1.0, 3.0, 100.0, 1e5, 2.0**20, 3e6, 1e10, 1e15, 1e20, 1e100, 1e300]
WIDTHS = [0.0, 1e-16, 1e-9, 1e-3, 0.5, 1.6, 3.2, 6.0, 6.3, 8.0, 1e3]


@st.composite
def interval_batches(draw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """N intervals (lo, hi) and one double inside each, over many magnitudes."""
    u = st.floats(-1.0, 1.0)
    los, his, pts = [], [], []
    for _ in range(N):
        lo = draw(u) * draw(st.sampled_from(SCALES))
        # widths absolute, or a few ulps of lo for large magnitudes
        stretch = max(1.0, abs(lo) * 1e-15 * draw(st.integers(0, 3)))
        w = draw(st.sampled_from(WIDTHS)) * draw(st.floats(0.0, 1.0)) * stretch
        hi = lo + w
        t = draw(st.sampled_from([0.0, 1.0, draw(st.floats(0.0, 1.0))]))
        p = min(max(lo + t * (hi - lo), lo), hi)
        los.append(lo)
        his.append(hi)
        pts.append(p)
    return np.array(los), np.array(his), np.array(pts)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(interval_batches())
def test_point_values_inside_enclosures(batch: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
    lo, hi, p = batch
    x = Interval(lo, hi)
    results = {"sin": (np.sin(x), mpmath.sin), "cos": (np.cos(x), mpmath.cos), "atan": (np.arctan(x), mpmath.atan)}
    with mpmath.workdps(60):
        for name, (r, mfn) in results.items():
            for i in range(N):
                v = mfn(mpmath.mpf(float(p[i])))
                assert mpmath.mpf(float(r.lo[i])) <= v <= mpmath.mpf(float(r.hi[i])), (name, lo[i], hi[i], p[i])


def test_mpmath_reference_reduces_large_arguments() -> None:
    """The 60-digit reference used above is right for huge arguments too (against 2400 bits)."""
    for v in (1e300, 6381956970095103 * 2.0**797, 1e22, 2.0**1023):
        with mpmath.workdps(60):
            a = mpmath.sin(mpmath.mpf(v))
        with mpmath.workprec(PREC):
            b = mpmath.sin(mpmath.mpf(v))
        assert abs(a - b) < mpmath.mpf(10) ** -50


# ---------------------------------------------------------------------------------
# extrema near the ends
# ---------------------------------------------------------------------------------


def test_extremum_next_to_an_end_is_included() -> None:
    """[pred(x), succ(x)] around the double x nearest k pi/2 contains k pi/2: the enclosure
    must reach +-1 (sin for odd k, cos for even k), for every k."""
    rng = np.random.default_rng(5)
    ks = sorted({*range(-30, 31), *(int(v) for v in rng.integers(-(2**50), 2**50, 300)), 2**52 + 1, 2**60 + 3})
    lo_list, hi_list, kk = [], [], []
    with mpmath.workprec(PREC):
        for k in ks:
            target = k * mpmath.pi / 2
            x = float(target)
            a, b = float(np.nextafter(x, -math.inf)), float(np.nextafter(x, math.inf))
            assert mpmath.mpf(a) < target < mpmath.mpf(b)
            lo_list.append(a)
            hi_list.append(b)
            kk.append(k)
    # also the half-open versions [pred(x), x] and [x, succ(x)]: whichever contains k pi/2
    iv = Interval(np.array(lo_list), np.array(hi_list))
    s, c = np.sin(iv), np.cos(iv)
    for i, k in enumerate(kk):
        r, j = (s, k) if k % 2 else (c, k + 1)  # cos(x) = sin(x + pi/2)
        if j % 4 == 1:
            assert r.hi[i] == 1.0, (k, r[i])
        else:
            assert r.lo[i] == -1.0, (k, r[i])
    with mpmath.workprec(PREC):
        for a, b, k in zip(lo_list, hi_list, kk, strict=True):
            x = float(k * mpmath.pi / 2)
            half = (a, x) if mpmath.mpf(x) >= k * mpmath.pi / 2 else (x, b)
            r = np.sin(Interval(*half)) if k % 2 else np.cos(Interval(*half))
            j = k if k % 2 else k + 1
            assert (r.hi == 1.0) if j % 4 == 1 else (r.lo == -1.0), (k, half, r)


def test_full_range_and_special_values() -> None:
    wide = Interval([0.0, -1e300, -math.inf, 1e10], [7.0, 1e300, 0.0, 1e10 + 6.3])
    for r in (np.sin(wide), np.cos(wide)):
        assert (r.lo == -1).all() and (r.hi == 1).all()
    assert np.sin(Interval(0.0)) == Interval(0.0) and np.cos(Interval(0.0)) == Interval(1.0)
    assert np.arctan(Interval(0.0)) == Interval(0.0)
    a = np.arctan(Interval(-math.inf, math.inf))
    assert a.lo == -el._PI_HALF_UP and a.hi == el._PI_HALF_UP
    e = np.sin(Interval.empty(3))
    assert e.is_empty().all() and np.cos(Interval.empty()).is_empty()
    # shapes broadcast like the other functions; 0-d stays 0-d
    assert np.sin(Interval(np.zeros((2, 3)), np.ones((2, 3)))).shape == (2, 3)
    assert np.cos(Interval(1.0, 2.0)).shape == ()


# ---------------------------------------------------------------------------------
# tightness
# ---------------------------------------------------------------------------------


def _exact_range(name: str, a: float, b: float) -> tuple[mpmath.mpf, mpmath.mpf]:
    """The exact range of sin/cos/atan over [a, b] (mpmath at PREC bits)."""
    with mpmath.workprec(PREC):
        fn = {"sin": mpmath.sin, "cos": mpmath.cos, "atan": mpmath.atan}[name]
        vals = [fn(mpmath.mpf(a)), fn(mpmath.mpf(b))]
        if name != "atan":
            half_pi = mpmath.pi / 2
            k_first = int(mpmath.ceil(mpmath.mpf(a) / half_pi))
            k_last = int(mpmath.floor(mpmath.mpf(b) / half_pi))
            shift = 0 if name == "sin" else 1
            for k in range(k_first, min(k_last, k_first + 4) + 1):
                if (k + shift) % 4 == 1:
                    vals.append(mpmath.mpf(1))
                elif (k + shift) % 4 == 3:
                    vals.append(mpmath.mpf(-1))
        return min(vals), max(vals)


def test_bounds_within_stated_ulps_of_tightest(report: Callable[[str], None]) -> None:
    rng = np.random.default_rng(6)
    n = 300  # 600 before: the same worst distances (sin 13, cos 13, atan 9 ulp) in half the points
    centre = np.concatenate(
        [
            rng.uniform(-4, 4, n),
            rng.uniform(-1e5, 1e5, n),
            10.0 ** rng.uniform(6, 300, n // 3),
            _hard_points(10**5, 60, rng),
        ]
    )
    width = np.where(rng.random(centre.size) < 0.4, 0.0, 10.0 ** rng.uniform(-12, 0.5, centre.size))
    lo, hi = centre, centre + width
    x = Interval(lo, hi)
    worst = {}
    for name, r in (("sin", np.sin(x)), ("cos", np.cos(x)), ("atan", np.arctan(x))):
        worst[name] = 0
        for i in range(lo.size):
            e_lo, e_hi = _exact_range(name, float(lo[i]), float(hi[i]))
            t_lo, t_hi = _floor_float(e_lo), _ceil_float(e_hi)
            d_lo = _ordinal(t_lo) - _ordinal(float(r.lo[i]))
            d_hi = _ordinal(float(r.hi[i])) - _ordinal(t_hi)
            assert d_lo >= 0 and d_hi >= 0, (name, lo[i], hi[i], r[i])  # enclosure
            worst[name] = max(worst[name], d_lo, d_hi)
    report(f"trig bounds, max distance to the tightest binary64 bound (ulp): {worst}")
    assert max(worst.values()) <= ULPS


# ---------------------------------------------------------------------------------
# atan2
# ---------------------------------------------------------------------------------


def test_pi_bracket_constants() -> None:
    with mpmath.workprec(PREC):
        assert mpmath.mpf(el._PI_DOWN) < mpmath.pi < mpmath.mpf(el._PI_UP)
        assert float(np.nextafter(el._PI_DOWN, 4)) == el._PI_UP
        assert mpmath.mpf(el._PI_HALF_DOWN) < mpmath.pi / 2 < mpmath.mpf(el._PI_HALF_UP)


EDGES = [0.0, -0.0, 1.0, -1.0, 0.5, -2.0, 1e-300, -1e-300, 3.0, 1e300, -1e300]


@st.composite
def boxes_and_points(draw) -> tuple[np.ndarray, ...]:
    """N boxes (y, x) touching, containing or avoiding the origin and the negative x-axis,
    and one point of each box other than the origin."""
    cols: list[list[float]] = [[], [], [], [], [], []]
    for _ in range(N):
        y_lo, y_hi = sorted([draw(st.sampled_from(EDGES)) * draw(st.floats(0.1, 1.0)) for _ in range(2)])
        x_lo, x_hi = sorted([draw(st.sampled_from(EDGES)) * draw(st.floats(0.1, 1.0)) for _ in range(2)])
        ty, tx = draw(st.floats(0.0, 1.0)), draw(st.floats(0.0, 1.0))
        py = min(max(y_lo + ty * (y_hi - y_lo), y_lo), y_hi)
        px = min(max(x_lo + tx * (x_hi - x_lo), x_lo), x_hi)
        if py == 0 and px == 0:  # the origin has no angle: take a corner instead
            py, px = (y_hi, x_hi) if (y_hi, x_hi) != (0, 0) else (y_lo, x_lo)
        for c, v in zip(cols, (y_lo, y_hi, x_lo, x_hi, py, px), strict=True):
            c.append(v)
    return tuple(np.array(c) for c in cols)


@settings(max_examples=80, deadline=None)
@given(boxes_and_points())
def test_atan2_encloses_every_point_of_the_box(data: tuple[np.ndarray, ...]) -> None:
    y_lo, y_hi, x_lo, x_hi, py, px = data
    r = np.arctan2(Interval(y_lo, y_hi), Interval(x_lo, x_hi))
    with mpmath.workdps(60):
        for i in range(N):
            if py[i] == 0 and px[i] == 0:  # the box is the origin: empty
                assert bool(r[i].is_empty())
                continue
            v = mpmath.atan2(mpmath.mpf(float(py[i])), mpmath.mpf(float(px[i])))  # (-pi, pi]
            assert mpmath.mpf(float(r.lo[i])) <= v <= mpmath.mpf(float(r.hi[i])), (data, i, r[i])


def test_atan2_tightness_on_boxes_away_from_origin_and_cut(report: Callable[[str], None]) -> None:
    """Where the angle is continuous its range is the hull of the corner angles (exact with
    mpmath); both bounds within ULPS floats of the tightest."""
    rng = np.random.default_rng(7)
    y = rng.uniform(-5, 5, (400, 2))
    x = rng.uniform(0.1, 5, (400, 2)) * rng.choice([-1.0, 1.0], (400, 1))
    y.sort(axis=1)
    x.sort(axis=1)
    keep = ~((x[:, 0] < 0) & (y[:, 0] < 0) & (y[:, 1] >= 0))  # not crossing the cut
    y, x = y[keep], x[keep]
    r = np.arctan2(Interval(y[:, 0], y[:, 1]), Interval(x[:, 0], x[:, 1]))
    worst = 0
    with mpmath.workprec(200):
        for i in range(len(y)):
            angles = [mpmath.atan2(mpmath.mpf(float(a)), mpmath.mpf(float(b))) for a in y[i] for b in x[i]]
            t_lo, t_hi = _floor_float(min(angles)), _ceil_float(max(angles))
            d_lo, d_hi = _ordinal(t_lo) - _ordinal(r.lo[i]), _ordinal(r.hi[i]) - _ordinal(t_hi)
            assert d_lo >= 0 and d_hi >= 0
            worst = max(worst, d_lo, d_hi)
    report(f"atan2 bounds, max distance to the tightest binary64 bound: {worst} ulp")
    assert worst <= ULPS


def test_atan2_special_boxes() -> None:
    pi_box = np.arctan2(Interval(0.0), Interval(-2.0, -0.1))
    assert pi_box.lo <= math.pi <= pi_box.hi and pi_box.hi == el._PI_UP
    assert np.arctan2(Interval(0.0), Interval(0.0)).is_empty()
    full = np.arctan2(Interval(-1.0, 1.0), Interval(-2.0, -1.0))  # crosses the cut
    assert full.lo == -el._PI_UP and full.hi == el._PI_UP
    half = np.arctan2(Interval(0.0, 1.0), Interval(-1.0, 1.0))  # upper half-plane at the origin
    assert half.lo == 0.0 and half.hi == el._PI_UP
    assert np.arctan2(Interval(0.0), Interval(1.0, 2.0)) == Interval(0.0)  # exact
