# ruff: noqa: N803, N806 - physics symbols (K, U) keep their usual names
"""The single-mode dynamics of the actuator in closed form, written once for every kind.

The first bending mode seen from the drive (physics/actuation.py's ``SecondOrder``):

    y(s)/u(s) = K wr^2 / (s^2 + 2 zeta wr s + wr^2)

with ``K`` the static gain (m/V, Eq. 1 as corrected: ``y/u``), ``wr = 2 pi f_r``
(rad/s, Eq. 6) and ``zeta`` the modal damping ratio (dimensionless). The paper gives no
damping; the registry's default ``zeta = 0.02`` with +-50 % ([0.01, 0.03]) is an
*assumption*, the light damping of a bonded multilayer cantilever in air, taken wide
because its sources (material losses, adhesive, clamp, air) are not in the paper's data.
No checkable source gives it for this stack (docs/MODEL.md, "The damping box is an
assumption", which also says how to measure it).

Every response is a closed-form function of the parameters and of the time ``t`` (s),
so that it runs on floats, arrays, intervals (enclosures), mpmath reference intervals
and AD numbers alike. All of them are built from the *free response pair*

    eC(t) = exp(-a t) C(t),   eS(t) = exp(-a t) S(t),   a = zeta wr,

where ``(C, S)`` solve ``x'' = (a^2 - wr^2) x`` with ``C(0) = 1, C'(0) = 0`` and
``S(0) = 0, S'(0) = 1``: the response from rest of ``y(0) = y0, y'(0) = v0`` is
``y0 eC + (v0 + a y0) eS``. Per damping regime (``wd = wr sqrt(|1 - zeta^2|)``):

- underdamped ``zeta < 1``: ``C = cos(wd t)``, ``S = sin(wd t)/wd``;
- critically damped ``zeta = 1``: ``C = 1``, ``S = t``;
- overdamped ``zeta > 1``: ``eC = (e+ + e-)/2``, ``eS = (e+ - e-)/(2 wd)`` with
  ``e+- = exp((-a +- wd) t)`` (both exponents <= 0: no overflow, no cancellation of
  huge terms).

Why the regimes are separate (and why a box reaching ``zeta = 1`` is refused unless it
is the point 1): ``sin(wd t)/wd`` is analytic across ``wd = 0``, but every closed form
of it divides by ``wd``, and an interval ``wd`` containing 0 turns ``0/0`` into the
whole real line. The regime is chosen from the bounds of ``zeta`` (an input check, not a
type test); an interval ``zeta`` box must lie in one regime (split it at 1 otherwise:
the boxes ``zeta < 1`` and ``zeta > 1`` each work; the critical point itself is the
exact form ``C = 1, S = t``).

Responses (``K U`` times a dimensionless shape), all from rest at ``t = 0``:

- step of ``U`` V: ``y = K U (1 - eC - a eS)``;
- ramp of slope ``r`` V/s: ``y = K r (t - 2 zeta/wr + (2 zeta/wr) eC + (2 zeta^2 - 1) eS)``;
- sine ``u = U sin(W t)`` (the Sec. 4.2 drive, ``W = 2 pi f``):
  ``y = K U (A sin Wt + B cos Wt + eC y0 + (v0 + a y0) eS)`` with the steady-state
  coefficients ``A = wr^2 (wr^2 - W^2)/Den``, ``B = -2 a W wr^2/Den``,
  ``Den = (wr^2 - W^2)^2 + (2 a W)^2``, and ``y0 = -B``, ``v0 = -A W`` (rest at 0);
  the same divided by ``K U`` in normalised time (``W t``, ``W/wr``, ``wr t``) is
  :func:`normalised_sine_response`, the ``eta`` of the sine tubes, with the bound
  ``|eta| <= (W/wr) (wr t)^3/6`` and ``eta >= 0`` early on (:func:`normalised_sine_envelope`);
- piecewise-linear drives: a step of ``u(0)`` plus the ramps of every change of slope
  (superposition; :class:`PiecewiseLinearDrive`).

Frequency response ``G(jw)``: ``|G| = K wr^2 / sqrt((wr^2 - w^2)^2 + (2 zeta wr w)^2)``
and the phase ``-pi/2 + atan((wr^2 - w^2)/(2 zeta wr w))`` in ``(-pi, 0)`` (``atan2``
of a positive imaginary part needs no quadrant test). Peak (``zeta < 1/sqrt 2``):
``w_p = wr sqrt(1 - 2 zeta^2)``, ``|G|max/K = 1/(2 zeta sqrt(1 - zeta^2))``; -3 dB
bandwidth ``w_b = wr sqrt(1 - 2 zeta^2 + sqrt(4 zeta^4 - 4 zeta^2 + 2))``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np

from robustpiezo import numeric
from robustpiezo.errors import InputError
from robustpiezo.physics import actuation
from robustpiezo.physics._checks import _show, bounds, require_nonnegative, require_positive
from robustpiezo.physics.stack import Cantilever

__all__ = [
    "PiecewiseLinearDrive",
    "bandwidth_angular_frequency",
    "damped_angular_frequency",
    "free_response_pair",
    "gain_db",
    "magnitude",
    "natural_angular_frequency",
    "normalised_sine_envelope",
    "normalised_sine_response",
    "peak_angular_frequency",
    "peak_magnification",
    "phase",
    "piecewise_linear_response",
    "ramp_response",
    "regime",
    "settling_time",
    "sine_is_nonnegative",
    "sine_response",
    "step_response",
]

_ZETA_UNIT = "(dimensionless damping ratio)"

#: The settling band of :func:`settling_time`: 2 % of the final value.
SETTLING_BAND = "0.02"


# --------------------------------------------------------------------------- modal data
def natural_angular_frequency(beam: Cantilever) -> Any:
    """``wr = 2 pi f_r`` (rad/s) of the first bending mode (Eq. 6, lambda1 enclosed)."""
    f_r = actuation.first_resonance(beam)
    return 2 * numeric.constant("pi", f_r) * f_r


def regime(zeta: Any) -> str:
    """``"under"``, ``"critical"`` or ``"over"``: the damping regime every value of ``zeta``
    lies in. Refuses ``zeta <= 0`` (any value of the box) and a box (or array) that
    reaches ``zeta = 1`` without being the point 1 (see the module docstring)."""
    lo, hi = bounds(zeta)
    if not np.all(lo > 0):
        raise InputError("zeta", _show(zeta), _ZETA_UNIT, "must be > 0 (every value of the box)")
    if np.all(hi < 1):
        return "under"
    if np.all(lo > 1):
        return "over"
    if np.all((lo == 1) & (hi == 1)):
        return "critical"
    raise InputError(
        "zeta",
        _show(zeta),
        _ZETA_UNIT,
        "reaches critical damping 1 without being the point 1: split the box at 1 "
        "(zeta < 1 and zeta > 1 are enclosed separately; sin(wd t)/wd has no interval form at wd = 0)",
    )


def damped_angular_frequency(wr: Any, zeta: Any) -> Any:
    """``wd = wr sqrt(1 - zeta^2)`` (rad/s) of an underdamped mode (``0 < zeta < 1``)."""
    if regime(zeta) != "under":
        raise InputError("zeta", _show(zeta), _ZETA_UNIT, "must be < 1 for a damped frequency")
    return wr * numeric.sqrt(1 - zeta**2)


def settling_time(wr: Any, zeta: Any) -> Any:
    """2 % settling time ``t_s = ln(1/0.02)/(zeta wr)`` (s): when the decay envelope
    ``exp(-zeta wr t)`` of the free response reaches 2 % (the textbook ``~4/(zeta wr)``)."""
    regime(zeta)
    return numeric.log(numeric.constant(1 / Fraction(SETTLING_BAND), zeta, wr)) / (zeta * wr)


# --------------------------------------------------------------------------- time responses
def _require_time(t: Any) -> None:
    require_nonnegative("t", t, "s")


def free_response_pair(wr: Any, zeta: Any, t: Any) -> tuple[Any, Any]:
    """``(eC, eS)`` at ``t`` (s): ``exp(-zeta wr t)`` times the unit free solutions ``C``
    (dimensionless) and ``S`` (s) of the module docstring, in the regime of ``zeta``."""
    _require_time(t)
    require_positive("wr", wr, "rad/s")
    kind = regime(zeta)
    a = zeta * wr
    decay = numeric.exp(-(a * t))
    if kind == "under":
        wd = wr * numeric.sqrt(1 - zeta**2)
        return decay * numeric.cos(wd * t), decay * numeric.sin(wd * t) / wd
    if kind == "critical":
        return decay, decay * t
    wd = wr * numeric.sqrt(zeta**2 - 1)
    e_plus = numeric.exp((wd - a) * t)
    e_minus = numeric.exp(-((a + wd) * t))
    return (e_plus + e_minus) / 2, (e_plus - e_minus) / (2 * wd)


def step_response(K: Any, wr: Any, zeta: Any, U: Any, t: Any) -> Any:
    """``y(t)`` (m) for a step of ``U`` V at ``t = 0`` from rest; ``K`` in m/V, ``wr`` in rad/s."""
    e_c, e_s = free_response_pair(wr, zeta, t)
    return K * U * (1 - e_c - zeta * wr * e_s)


def ramp_response(K: Any, wr: Any, zeta: Any, rate: Any, t: Any) -> Any:
    """``y(t)`` (m) for the ramp ``u = rate*t`` (``rate`` in V/s) from rest at ``t = 0``."""
    e_c, e_s = free_response_pair(wr, zeta, t)
    lag = 2 * zeta / wr
    return K * rate * (t - lag + lag * e_c + (2 * zeta**2 - 1) * e_s)


def sine_response(K: Any, wr: Any, zeta: Any, U: Any, f: Any, t: Any) -> Any:
    """``y(t)`` (m) for ``u = U sin(2 pi f t)`` (V, Hz) from rest at ``t = 0``: steady
    state plus transient (the Sec. 4.2 drive is ``U = 100 V``, ``f = 1 Hz``)."""
    require_positive("f", f, "Hz")
    e_c, e_s = free_response_pair(wr, zeta, t)
    w = 2 * numeric.constant("pi", f, wr) * f
    a = zeta * wr
    w2 = wr**2
    detune = w2 - w**2
    den = detune**2 + (2 * a * w) ** 2
    A = w2 * detune / den
    B = -2 * a * w * w2 / den
    phase_t = w * t
    return K * U * (A * numeric.sin(phase_t) + B * numeric.cos(phase_t) - B * e_c - (A * w + a * B) * e_s)


def normalised_sine_response(wt: Any, x: Any, zeta: Any, theta: Any) -> Any:
    """``y/(K U)`` (dimensionless) under ``u = U sin(W t)`` from rest, at ``W t = wt`` (rad),
    ``W/wr = x`` and ``wr t = theta`` (rad): :func:`sine_response` in
    normalised time. The steady state is ``M sin(W t + phi)`` with ``M = |G|/K`` and
    ``phi`` the phase at ``w/wr = x`` (``A = M cos phi``, ``B = M sin phi`` there), the
    transient the free response from ``y0 = -B``, ``v0 = -A W``: ``y0 eC + (v0 + a y0) eS``
    with the free pair of ``wr = 1`` at ``theta`` (``eS`` scales as ``1/wr``, ``v0 + a y0``
    as ``wr``). ``W t`` is an argument of its own: an enclosure of it is not widened by
    one of ``wr`` (``x theta`` would be)."""
    m = magnitude(1.0, 1.0, zeta, x)
    phi = phase(1.0, zeta, x)
    e_c, e_s = free_response_pair(1.0, zeta, theta)
    sin_phi = numeric.sin(phi)
    return m * numeric.sin(wt + phi) - m * sin_phi * e_c - m * (x * numeric.cos(phi) + zeta * sin_phi) * e_s


#: :func:`normalised_sine_response` is proved >= 0 where ``wr t`` and ``W t`` are at most this
#: (rad): a float below pi (3.14159...) by a margin no rounding of the bounds can cross.
SINE_NONNEGATIVE_UP_TO = 3.0


def normalised_sine_envelope(x: Any, theta: Any) -> Any:
    """``x theta^3/6`` (dimensionless), with ``x = W/wr >= 0`` and ``theta = wr t >= 0`` (rad):
    a bound of ``|eta|`` for the :func:`normalised_sine_response` ``eta`` at ``theta``, for
    every damping ``zeta > 0``, free of the cancellation an interval evaluation of ``eta``
    suffers near ``t = 0`` (``eta`` is ``W t`` minus its transient there, ~``x theta^3/6``:
    the bound is the first term of its Taylor series, so it is tight as ``theta -> 0``).

    Why: in normalised time ``eta'' + 2 zeta eta' + eta = sin(x theta)`` from rest, so
    ``eta(theta) = integral_0^theta g(theta - s) sin(x s) ds`` with ``g`` the free response
    from ``g(0) = 0``, ``g'(0) = 1`` (``eS`` of ``wr = 1``). ``|g(r)| <= r`` for ``r >= 0`` in
    every regime (``e^(-zeta r) |sin(d r)|/d <= r``; ``e^(-zeta r) r``; and, overdamped,
    ``e^(-zeta r) sinh(d r)/d <= r e^((d - zeta) r) <= r`` with ``d < zeta``) and
    ``|sin(x s)| <= x s``, so ``|eta| <= integral_0^theta (theta - s) x s ds = x theta^3/6``.
    Also ``eta >= 0`` while ``theta <= pi`` and ``x theta <= pi`` (:func:`sine_is_nonnegative`):
    ``g >= 0`` on ``[0, pi/sqrt(1 - zeta^2)]`` (underdamped; always otherwise) and
    ``sin(x s) >= 0`` on ``[0, theta]``."""
    return x * theta**3 / 6


def sine_is_nonnegative(x: Any, theta: Any) -> Any:
    """Where :func:`normalised_sine_response` is proved ``>= 0`` (a boolean, or boolean array):
    every value of ``theta = wr t`` (rad) and of ``x theta = W t`` at most
    :data:`SINE_NONNEGATIVE_UP_TO` (< pi; :func:`normalised_sine_envelope` says why), read
    from the upper bounds of ``x >= 0`` and ``theta >= 0`` (the float product of the two
    upper bounds is within an ulp of the exact one, far inside the margin to pi)."""
    x_hi, theta_hi = bounds(x)[1], bounds(theta)[1]
    return (theta_hi <= SINE_NONNEGATIVE_UP_TO) & (x_hi * theta_hi <= SINE_NONNEGATIVE_UP_TO)


@dataclass(frozen=True)
class PiecewiseLinearDrive:
    """``u(t)`` (V): linear between the breakpoints ``(times[i], volts[i])``, held at
    ``volts[-1]`` after the last one. ``times`` (s) start at 0 and strictly increase
    (floats taken as the binary numbers they are); ``volts[0] != 0`` is a step at 0."""

    times: tuple[float, ...]
    volts: tuple[float, ...]

    def __post_init__(self) -> None:
        times = tuple(float(x) for x in self.times)
        volts = tuple(float(x) for x in self.volts)
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "volts", volts)
        if len(times) != len(volts) or not times:
            raise ValueError(f"drive: {len(times)} times (s) and {len(volts)} volts (V): need as many, at least one")
        if not all(np.isfinite(times)) or not all(np.isfinite(volts)):
            raise ValueError(f"drive: times (s) {times} and volts (V) {volts} must be finite")
        if times[0] != 0:
            raise InputError("drive.times[0]", times[0], "s", "must be 0 (the drive starts from rest at t = 0)")
        for i in range(1, len(times)):
            if not times[i] > times[i - 1]:
                raise InputError(f"drive.times[{i}]", times[i], "s", f"must be > times[{i - 1}] = {times[i - 1]!r} s")

    def slope_changes(self) -> list[tuple[float, Fraction]]:
        """``(t_i, change of slope at t_i)`` (s, V/s), exact rationals of the float data."""
        ts = [Fraction(x) for x in self.times]
        vs = [Fraction(x) for x in self.volts]
        slopes = [(vs[i + 1] - vs[i]) / (ts[i + 1] - ts[i]) for i in range(len(ts) - 1)] + [Fraction(0)]
        out, prev = [], Fraction(0)
        for ti, s in zip(self.times, slopes, strict=True):
            if s != prev:
                out.append((ti, s - prev))
            prev = s
        return out

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """The drive at float times ``t`` (V), for plots and simulations."""
        return np.interp(np.asarray(t, dtype=float), self.times, self.volts)


def piecewise_linear_response(K: Any, wr: Any, zeta: Any, drive: PiecewiseLinearDrive, t: Any) -> Any:
    """``y(t)`` (m) for a :class:`PiecewiseLinearDrive` from rest: superposition of the
    step ``u(0)`` and one ramp per change of slope, each from its breakpoint on.

    A ramp starting at ``t_i`` contributes ``ramp_response(t - t_i)`` for ``t >= t_i`` and
    0 before. An interval ``t`` may not straddle a breakpoint (refused: split the time
    cell there); for values before ``t_i`` the ramp is evaluated at ``t - t_i`` times 0,
    i.e. at 0, where the response from rest is exactly 0 (its enclosure contains 0).
    """
    _require_time(t)
    t_lo, t_hi = bounds(t)
    total: Any = step_response(K, wr, zeta, drive.volts[0], t)
    for ti, change in drive.slope_changes():
        after = t_lo >= ti
        if np.any(~after & (t_hi > ti)):
            raise InputError("t", _show(t), "s", f"straddles the drive breakpoint {ti!r} s: split the time cell there")
        # 1 where the ramp has started, 0 before it (a float for a scalar t)
        active: Any = np.where(after, 1.0, 0.0) if np.ndim(after) else float(after)
        rate = numeric.constant(change, K, wr, zeta, t)
        total = total + ramp_response(K, wr, zeta, rate, (t - ti) * active) * active
    return total


# --------------------------------------------------------------------------- frequency response
def _check_frequency(w: Any) -> None:
    require_positive("omega", w, "rad/s")


def magnitude(K: Any, wr: Any, zeta: Any, w: Any) -> Any:
    """``|G(jw)|`` (m/V) at the angular frequency ``w`` (rad/s)."""
    _check_frequency(w)
    regime(zeta)
    w2 = wr**2
    return K * w2 / numeric.sqrt((w2 - w**2) ** 2 + (2 * zeta * wr * w) ** 2)


def gain_db(K: Any, wr: Any, zeta: Any, w: Any) -> Any:
    """``20 log10(|G(jw)| / (1 um/V))`` (dB re 1 um/V) at ``w`` (rad/s)."""
    g = magnitude(K, wr, zeta, w)
    return 20 * numeric.log(g / numeric.constant("1e-6", g)) / numeric.log(numeric.constant(10, g))


def phase(wr: Any, zeta: Any, w: Any) -> Any:
    """Phase of ``G(jw)`` (rad, in ``(-pi, 0)``) at ``w`` (rad/s): ``-pi/2 + atan((wr^2 - w^2)/(2 zeta wr w))``."""
    _check_frequency(w)
    regime(zeta)
    return numeric.atan((wr**2 - w**2) / (2 * zeta * wr * w)) - numeric.constant("pi", wr, zeta, w) / 2


def _require_peak(zeta: Any) -> None:
    regime(zeta)
    _, hi = bounds(zeta)
    # zeta^2 < 1/2 exactly when zeta < 1/sqrt(2); hi**2 < 0.5 is checked on floats with a
    # margin (0.7071 < 1/sqrt(2)) so that no rounding can let a peakless zeta through.
    if not np.all(hi < 0.7071):
        raise InputError("zeta", _show(zeta), _ZETA_UNIT, "must be < 1/sqrt(2) (0.7071) for a resonance peak")


def peak_angular_frequency(wr: Any, zeta: Any) -> Any:
    """Angular frequency (rad/s) of the peak of ``|G|``: ``wr sqrt(1 - 2 zeta^2)`` (``zeta < 1/sqrt 2``)."""
    _require_peak(zeta)
    return wr * numeric.sqrt(1 - 2 * zeta**2)


def peak_magnification(zeta: Any) -> Any:
    """``max_w |G(jw)| / K = 1/(2 zeta sqrt(1 - zeta^2))`` (dimensionless, ``zeta < 1/sqrt 2``)."""
    _require_peak(zeta)
    return 1 / (2 * zeta * numeric.sqrt(1 - zeta**2))


def bandwidth_angular_frequency(wr: Any, zeta: Any) -> Any:
    """-3 dB bandwidth (rad/s): where ``|G|/K = 1/sqrt 2``,
    ``wr sqrt(1 - 2 zeta^2 + sqrt(4 zeta^4 - 4 zeta^2 + 2))`` (unique for every ``zeta > 0``)."""
    regime(zeta)
    z2 = zeta**2
    return wr * numeric.sqrt(1 - 2 * z2 + numeric.sqrt(4 * z2**2 - 4 * z2 + 2))


def drive_breakpoints(drives: Sequence[PiecewiseLinearDrive]) -> list[float]:
    """Every breakpoint (s) of the drives, sorted: where time cells must be cut."""
    return sorted({t for d in drives for t in d.times})
