"""The interval plant for control: exported plants and guaranteed robust stability.

The actuator's first bending mode from drive voltage ``u`` (V) to tip deflection ``y``
(m) is the single-mode plant (docs/MODEL.md, the second-order model)::

    G(s) = K wr^2 / (s^2 + 2 zeta wr s + wr^2),     s in rad/s,

with the static gain ``K = y/u`` (``QUANTITIES["K"]``, m/V, Eq. 1 as corrected), the
natural angular frequency ``wr = 2 pi f_r`` (``QUANTITIES["omega_r"]``, Eq. 6) and the
damping ratio ``zeta`` (registry parameter, dimensionless). :class:`IntervalPlant`
holds a :class:`~robustpiezo.uncertainty.ToleranceSet` and exports the nominal plant,
corner plants and sampled plants as ``control.TransferFunction`` (python-control, the
optional extra ``pip install 'robustpiezo[control]'``).

Robust stability (:meth:`IntervalPlant.robust_stability`). The unity negative-feedback
loop of a controller ``C = Nc/Dc`` (V per m of error) has the characteristic polynomial
``p(s) = Dc(s) (s^2 + 2 zeta wr s + wr^2) + k K wr^2 Nc(s)`` (``k = 1``; a gain factor
for the margin). It depends on the parameters only through ``theta = (K, wr, zeta)``.

1. The hull: guaranteed enclosures of ``K`` and ``wr`` over the tolerance box
   (:func:`robustpiezo.bounds.bound`, outer bounds) and the box of ``zeta``. Every part
   of the box has its ``theta`` in this hull, so a proof over the hull covers every
   part (K and wr are correlated over the box; the hull ignores that, which may leave a
   verdict undecided, never a wrong "stable").
2. On each piece of the hull the coefficients of ``p`` are enclosed in interval
   arithmetic (:mod:`robustpiezo.intervals`, outward rounding); Kharitonov's theorem
   (the leading coefficient is an exact non-zero constant, so the degree is fixed)
   says every real polynomial with coefficients in those intervals is Hurwitz iff four
   vertex polynomials are; their Routh first columns are evaluated in interval
   arithmetic, and a piece is *proved stable* when every entry has a lower bound > 0.
3. Pieces not proved are bisected (the dimension widest relative to the hull) until
   all are proved, or the budget runs out.
4. Counterexamples are parts of the real tolerance box (nominal, corners, random
   points, the extremes of K and f_r), each confirmed in interval arithmetic at that
   point (a thin box containing the exact part): the Routh first column of its
   polynomial has every sign proved and at least one proved negative, so the loop has a
   pole in the open right half-plane. Without proof of either the verdict is
   ``UNDECIDED``.

Gain margins (:meth:`IntervalPlant.gain_margin`, :meth:`IntervalPlant.downward_gain_margin`):
the factor ``k`` joins ``theta`` as an interval dimension (the proof runs on the hull of
the product ``k K``, which is all the loop reads). Upward, ``lower`` is guaranteed: every
part stays stable for every gain factor in ``[1, lower]`` (proved over the whole range,
not only at its end); ``upper`` is attained: a confirmed part whose loop is unstable at
gain factor ``upper``. Downward (conditionally stable loops, which go unstable when the
gain is *reduced*), ``upper`` is guaranteed (stable for every factor in ``[upper, 1]``)
and ``lower`` attained.

Phase margin (:meth:`IntervalPlant.phase_margin`): on boxes (a frequency cell times a
piece of the hull of ``(K, wr, zeta)``) the sign of ``|L(jw)| - 1`` and the phase
``180 + arg L(jw)`` are enclosed in interval arithmetic (the kernel's ``atan2``, angles
kept modulo 2 pi and wrapped into [-180, 180) only when the enclosure proves it lies
inside); boxes where ``|L| != 1`` is proved hold no crossover and are dropped, the others
are bisected (steered by float estimates, on which no claim rests). The whole axis
``0 <= w < inf`` is covered (the last cell in ``v = 1/w``). The result bounds the margin
of *every* gain crossover of every part, and a confirmed real part brackets the worst
one from above. ``UNDECIDED`` when a possible crossover's phase is not resolved.
:meth:`IntervalPlant.sampled_margins` remains as the sampled (unguaranteed) estimate.
"""

from __future__ import annotations

import enum
import itertools
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import Any

import numpy as np

from .errors import InputError, RobustPiezoError
from .intervals import Interval, atan2, interval
from .uncertainty import ToleranceSet

__all__ = [
    "MAX_GAIN_FACTOR",
    "MAX_PARTS",
    "ControlExtraMissing",
    "Controller",
    "DownwardGainMargin",
    "GainMargin",
    "IntervalPlant",
    "PhaseMargin",
    "RobustStability",
    "Verdict",
    "controller_from",
    "pid",
]

_EXTRA_HINT = "pip install 'robustpiezo[control]'"


class ControlExtraMissing(RobustPiezoError, ImportError):  # noqa: N818 - named by what it means
    """A feature needs python-control (the ``control`` package), which is not installed."""


def _control() -> Any:
    """The ``control`` module, or :class:`ControlExtraMissing` naming the extra."""
    try:
        import control
    except ImportError:
        raise ControlExtraMissing(
            f"this feature needs python-control (the 'control' package), which is not installed: {_EXTRA_HINT}"
        ) from None
    return control


# -- the controller ------------------------------------------------------------------------


@dataclass(frozen=True)
class Controller:
    """A proper SISO continuous-time controller ``C(s) = num(s)/den(s)`` (V per m of error).

    ``num``, ``den``: float coefficients, highest power of ``s`` first (s in rad/s),
    each taken as the exact binary number it is. Build with :func:`pid` or
    :func:`controller_from`.
    """

    num: tuple[float, ...]
    den: tuple[float, ...]
    description: str = ""
    #: guaranteed enclosures of the exact numerator coefficients when ``num`` holds
    #: rounded values (``pid`` forms products of gains); ``None``: ``num`` is exact
    num_enclosure: tuple[Interval, ...] | None = None

    def __post_init__(self) -> None:
        num = _trimmed(self.num, "controller numerator")
        den = _trimmed(self.den, "controller denominator")
        if not den:
            raise InputError("controller denominator", list(self.den), "", "is zero: no transfer function")
        if len(num) > len(den):
            raise InputError(
                "controller",
                f"num {list(self.num)}, den {list(self.den)}",
                "V/m",
                f"is improper (numerator degree {len(num) - 1} > denominator degree {len(den) - 1}): "
                "its gain grows without bound with frequency; add a filter pole",
            )
        if self.num_enclosure is not None:
            # keep every coefficient whose exact value may be non-zero (its enclosure is
            # not [0, 0]), even where the rounded float is 0
            enc = list(self.num_enclosure)
            while len(enc) > 1 and enc[0].lo == 0 and enc[0].hi == 0:
                enc.pop(0)
            num = tuple(float(v) for v in self.num[len(self.num) - len(enc) :])
            object.__setattr__(self, "num_enclosure", tuple(enc))
        object.__setattr__(self, "num", num or (0.0,))
        object.__setattr__(self, "den", den)

    def numerator_enclosure(self) -> list[Interval]:
        """The numerator coefficients as intervals containing the exact ones (highest first)."""
        if self.num_enclosure is not None:
            return list(self.num_enclosure)
        return [Interval(c) for c in self.num]

    def transfer_function(self) -> Any:
        """As a ``control.TransferFunction`` (needs the extra)."""
        return _control().TransferFunction(list(self.num), list(self.den))

    def __str__(self) -> str:
        return self.description or f"C(s) = {list(self.num)} / {list(self.den)}"


def _trimmed(coefs: Sequence[Any], name: str) -> tuple[float, ...]:
    """Finite float coefficients without leading zeros (refuses NaN, inf, non-numbers)."""
    out = []
    for c in coefs:
        if isinstance(c, bool) or not isinstance(c, (int, float, np.integer, np.floating)):
            raise InputError(name, list(coefs), "", f"coefficient {c!r} is not a real number")
        if not math.isfinite(float(c)):
            raise InputError(name, list(coefs), "", "coefficients must be finite (no NaN or inf)")
        out.append(float(c))
    while out and out[0] == 0.0:
        out.pop(0)
    return tuple(out)


def _gain(value: Any, name: str, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InputError(name, value, unit, "must be a real number")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(name, value, unit, "must be finite")
    return v


#: Most parts drawn (``samples``, ``corner_limit``, ``n``): each is a parameter mapping
#: screened in floats; 65536 take about 8 s to build here, more only delays the verdict.
MAX_PARTS = 65536
#: Largest gain factor ``k_max`` searched (180 dB): the doubling takes at most 30 proofs.
MAX_GAIN_FACTOR = 1e9


def _whole(value: Any, name: str, lo: int, hi: int, unit: str) -> int:
    """``value`` if it is a whole number (not a boolean) in ``[lo, hi]``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not lo <= value <= hi:
        raise InputError(name, value, unit, f"must be a whole number in [{lo}, {hi}]")
    return int(value)


def _check_budget(max_pieces: Any, max_seconds: Any, corner_limit: Any, samples: Any, seed: Any) -> None:
    """Refuse a proof budget or a sampling argument that is not a finite count or time."""
    _whole(max_pieces, "max_pieces", 1, 10**9, "pieces")
    seconds = _gain(max_seconds, "max_seconds", "s")
    if not seconds > 0:
        raise InputError("max_seconds", max_seconds, "s", "must be > 0")
    _whole(corner_limit, "corner_limit", 0, MAX_PARTS, "corners")
    _whole(samples, "samples", 0, MAX_PARTS, "parts")
    _whole(seed, "seed", 0, 2**63 - 1, "")


def pid(kp: float, ki: float = 0.0, kd: float = 0.0, tau: float | None = None) -> Controller:
    """``C(s) = kp + ki/s + kd s/(tau s + 1)`` (V per m of error).

    ``kp`` in V/m, ``ki`` in V/(m s), ``kd`` in V s/m, ``tau`` (s) the derivative filter
    time constant: required (> 0) when ``kd != 0``, since the ideal PID is improper.
    """
    kp, ki, kd = _gain(kp, "kp", "V/m"), _gain(ki, "ki", "V/(m s)"), _gain(kd, "kd", "V s/m")
    if kd != 0.0:
        if tau is None:
            raise InputError(
                "tau",
                None,
                "s",
                "a derivative term kd != 0 needs a filter time constant tau > 0 (the ideal PID kd s is improper)",
            )
        tau = _gain(tau, "tau", "s")
        if tau <= 0:
            raise InputError("tau", tau, "s", "the derivative filter time constant must be > 0")
    label = f"PID kp = {kp!r} V/m, ki = {ki!r} V/(m s)" + (f", kd = {kd!r} V s/m, tau = {tau!r} s" if kd else "")
    if kd == 0.0:
        # kp + ki/s = (kp s + ki)/s, or kp alone
        return Controller((kp, ki), (1.0, 0.0), label) if ki else Controller((kp,), (1.0,), label)
    # ((kp s + ki)(tau s + 1) + kd s^2) / (s (tau s + 1)). The float products round, so
    # the interval enclosures of the exact coefficients go along (the proofs use them;
    # the exported TransferFunction uses the nearest floats)
    num = (kp * tau + kd, kp + ki * tau, ki)
    kp_i, ki_i, kd_i, tau_i = (Interval(v) for v in (kp, ki, kd, tau))
    enclosure = (kp_i * tau_i + kd_i, kp_i + ki_i * tau_i, ki_i)
    den = (tau, 1.0, 0.0)
    return Controller(num, den, label, enclosure)


def controller_from(system: Any) -> Controller:
    """A :class:`Controller` from a python-control SISO continuous-time LTI system
    (``TransferFunction`` or ``StateSpace``) or a ``Controller``."""
    if isinstance(system, Controller):
        return system
    control = _control()
    if not isinstance(system, control.LTI):
        raise InputError("controller", repr(system)[:80], "", "must be a python-control LTI system or pid(...)")
    if system.ninputs != 1 or system.noutputs != 1:
        raise InputError(
            "controller", f"{system.ninputs} inputs, {system.noutputs} outputs", "", "must be SISO (1 input, 1 output)"
        )
    if system.dt not in (0, None):
        raise InputError("controller", f"dt = {system.dt!r}", "s", "must be continuous-time (dt = 0)")
    tf = system if isinstance(system, control.TransferFunction) else control.tf(system)
    num = np.atleast_1d(np.asarray(tf.num[0][0], dtype=float))
    den = np.atleast_1d(np.asarray(tf.den[0][0], dtype=float))
    return Controller(tuple(num.tolist()), tuple(den.tolist()), f"C(s) = {num.tolist()} / {den.tolist()}")


# -- polynomials over interval pieces ---------------------------------------------------------


def _polymul(a: Sequence[Any], b: Sequence[Any]) -> list[Any]:
    """Product of two coefficient lists (highest power first), any number kind."""
    out: list[Any] = [0.0] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] = out[i + j] + x * y
    return out


def _polyadd(a: Sequence[Any], b: Sequence[Any]) -> list[Any]:
    n = max(len(a), len(b))
    a = [0.0] * (n - len(a)) + list(a)
    b = [0.0] * (n - len(b)) + list(b)
    return [x + y for x, y in zip(a, b, strict=True)]


def characteristic(num: Sequence[Any], den: Sequence[Any], gain: Any, wr: Any, zeta: Any, k: Any = 1.0) -> list[Any]:
    """Coefficients (highest power first) of ``Dc(s) (s^2 + 2 zeta wr s + wr^2) + k K wr^2 Nc(s)``,
    ``Nc = num`` and ``Dc = den`` (highest power first).

    ``gain`` is ``K`` (m/V), ``wr`` in rad/s, ``zeta`` and ``k`` dimensionless; any one
    number kind (floats, arrays, :class:`Interval`): written once, so on intervals every
    coefficient encloses its value for every point of the inputs.
    """
    plant_den = [1.0, 2 * zeta * wr, wr * wr]
    loop = [c * (k * gain * wr * wr) for c in num]
    return _polyadd(_polymul(list(den), plant_den), loop)


def _routh_first_column(coefs: Sequence[Any]) -> list[Any]:
    """The first column of the Routh array of a polynomial (highest power first), on
    any number kind (written once). A division by an interval containing 0 gives the
    whole line, so the entries are enclosures whatever happens; callers decide signs."""
    n = len(coefs) - 1
    rows = [list(coefs[0::2]), list(coefs[1::2])]
    if len(rows[1]) < len(rows[0]):
        rows[1].append(coefs[0] * 0.0)
    first = [rows[0][0], rows[1][0]]
    for _ in range(n - 1):
        up, lo = rows[-2], rows[-1]
        new = []
        for j in range(len(up) - 1):
            nxt = lo[j + 1] if j + 1 < len(lo) else lo[0] * 0.0
            new.append((lo[0] * up[j + 1] - up[0] * nxt) / lo[0])
        if not new:
            break
        new.append(new[0] * 0.0)
        rows.append(new)
        first.append(new[0])
    return first[: n + 1]


def _kharitonov(coefs: Sequence[Interval]) -> list[list[Interval]]:
    """The four Kharitonov vertex polynomials (as thin intervals, highest power first) of
    the interval polynomial ``coefs``. Pattern on ascending powers 0, 1, 2, 3, ...:
    (lo lo hi hi), (hi hi lo lo), (lo hi hi lo), (hi lo lo hi), repeated."""
    asc = list(reversed(coefs))
    patterns = ("llhh", "hhll", "lhhl", "hllh")
    out = []
    for pat in patterns:
        poly = []
        for i, c in enumerate(asc):
            end = c._lo if pat[i % 4] == "l" else c._hi
            poly.append(Interval._make(end, end.copy()))
        out.append(list(reversed(poly)))
    return out


def _proved_hurwitz(coefs: Sequence[Interval]) -> np.ndarray:
    """Per piece: True where every real polynomial with coefficients in ``coefs`` is proved
    Hurwitz (leading coefficient an exact positive constant)."""
    ok = np.ones(np.shape(coefs[-1]._lo), dtype=bool)
    for poly in _kharitonov(coefs):
        for entry in _routh_first_column(poly):
            ok &= np.asarray(entry._lo) > 0
    return ok


def _proved_unstable(coefs: Sequence[Interval]) -> np.ndarray:
    """Per piece: True where the Routh first column of every polynomial in ``coefs`` has
    all signs proved and one proved negative (a right-half-plane root). Meant for thin
    coefficient enclosures (one part, one gain)."""
    first = _routh_first_column(coefs)
    lo = np.array([np.asarray(e._lo) for e in first])
    hi = np.array([np.asarray(e._hi) for e in first])
    signed = np.all((lo > 0) | (hi < 0), axis=0)
    return signed & np.any(hi < 0, axis=0)


# -- results ------------------------------------------------------------------------------------


class Verdict(enum.Enum):
    """The outcome of a robust-stability question."""

    STABLE = "stable"  # proved for every part of the tolerance box
    UNSTABLE = "unstable"  # a part of the box with a confirmed unstable loop
    UNDECIDED = "undecided"  # neither proved within the budget


@dataclass(frozen=True)
class RobustStability:
    """The verdict on the unity-feedback loop over the tolerance box.

    ``witness``: for ``UNSTABLE``, the part (parameter name -> SI value, floats inside
    the real box) and ``poles`` its closed-loop poles (rad/s, float estimate; the
    instability itself is proved by the interval Routh test). ``hull``: the enclosures
    of ``K`` (m/V), ``wr`` (rad/s), ``zeta`` (and ``k``) the proof covered. ``pieces``:
    the pieces proved stable; ``undecided``: pieces left when the budget ran out.
    """

    verdict: Verdict
    controller: str
    witness: dict[str, float] | None
    poles: tuple[complex, ...]
    hull: dict[str, Interval]
    pieces: int
    undecided: int
    elapsed: float
    reason: str = ""
    #: the witness's K (m/V), wr (rad/s), zeta (and k), floats (display only)
    witness_modal: dict[str, float] = field(default_factory=dict)

    @property
    def stable(self) -> bool:
        return self.verdict is Verdict.STABLE

    def __str__(self) -> str:
        from .formatting import format_enclosure

        hull = ", ".join(
            f"{name} in {format_enclosure(iv, unit, kind='outer', digits=5, with_unit=True)}"
            for name, iv, unit in _hull_rows(self.hull)
        )
        head = f"{self.verdict.value.upper()}: {self.controller}"
        if self.verdict is Verdict.STABLE:
            body = f"proved stable for every part ({self.pieces} piece(s) of the hull {hull})"
        elif self.verdict is Verdict.UNSTABLE:
            shown = ", ".join(f"{n} = {v:.6g}" for n, v in self.witness_modal.items())
            poles = ", ".join(f"{p:.4g}" for p in self.poles if p.real >= 0)
            body = (
                f"a part of the box with an unstable loop (confirmed; its parameters in .witness): {shown}; "
                f"right-half-plane poles {poles} rad/s"
            )
        else:
            body = f"not decided ({self.pieces} pieces proved, {self.undecided} left; {self.reason}; hull {hull})"
        return f"{head}: {body} ({self.elapsed:.2g} s)"


def _hull_rows(hull: Mapping[str, Interval]) -> list[tuple[str, Interval, str]]:
    units = {"K": "m/V", "wr": "", "zeta": "", "k": ""}
    rows = []
    for name, iv in hull.items():
        unit = units.get(name, "")
        rows.append((name + (" (rad/s)" if name == "wr" else ""), iv, unit))
    return rows


@dataclass(frozen=True)
class GainMargin:
    """Bounds of the worst-case (smallest over the box) upward gain margin, as a factor.

    ``lower`` (guaranteed): every part's loop is proved stable for every gain factor in
    ``[1, lower]``. ``upper`` (attained): a part whose loop is confirmed unstable at gain
    factor ``upper`` (``None`` if none was found up to ``k_max``: the margin may be
    infinite). ``lower_db``, ``upper_db``: the same in dB (20 log10).
    """

    lower: float
    upper: float | None
    k_max: float
    witness: dict[str, float] | None
    elapsed: float
    verdict: RobustStability = field(repr=False)

    def __str__(self) -> str:
        from .formatting import format_lower, format_upper

        lo_db = _db(self.lower, "down")
        text = (
            f"gain margin (worst part) >= {format_lower(self.lower, digits=5)} "
            f"(= {format_lower(lo_db, digits=4)} dB, guaranteed)"
        )
        if self.upper is None:
            return text + f"; no unstable part found up to k = {format_upper(self.k_max, digits=5)}"
        up_db = _db(self.upper, "up")
        return (
            text + f", <= {format_upper(self.upper, digits=5)} (= {format_upper(up_db, digits=4)} dB, "
            "attained by a confirmed unstable part)"
        )


def _db(k: float, side: str) -> Fraction:
    """``20 log10(k)`` enclosed by the kernel's log, the side asked (for printing)."""
    iv = 20 * np.log(interval(k)) / np.log(interval(10))
    return Fraction(float(iv.lo if side == "down" else iv.hi))


@dataclass(frozen=True)
class PhaseMargin:
    """Guaranteed bounds of the phase margins (deg) of the unity-feedback loop over the box.

    ``lower``, ``upper`` (guaranteed): every gain crossover (``|L(jw)| = 1``) of every
    part has its phase margin ``180 + arg L(jw)`` (in [-180, 180), python-control's
    convention) in ``[lower, upper]``, whichever crossover one calls *the* margin
    (python-control reports the one smallest in absolute value). ``inf`` for both when
    no part has a gain crossover (the margin is infinite). ``attained``: a confirmed real
    part (``witness``, with its crossover ``w`` in rad/s) has a crossover whose margin is
    ``<= attained``, so the worst part's margin lies in ``[lower, attained]``.
    ``crossovers``: rad/s, an enclosure of every crossover frequency (``hi = inf`` if the
    tail above the last cell still holds one). ``UNDECIDED`` (``lower`` None) when a
    possible crossover's phase is not resolved (``reason``).
    """

    controller: str
    lower: float | None
    upper: float | None
    attained: float | None
    witness: dict[str, float] | None
    crossovers: tuple[float, float] | None
    boxes: int
    elapsed: float
    stability: RobustStability = field(repr=False)
    reason: str = ""

    @property
    def decided(self) -> bool:
        return self.lower is not None

    def __str__(self) -> str:
        from .formatting import format_lower, format_upper

        head = f"phase margin of {self.controller}"
        if self.lower is None:
            return f"{head}: UNDECIDED ({self.reason}; {self.boxes} boxes) ({self.elapsed:.2g} s)"
        if math.isinf(self.lower):
            return f"{head}: no gain crossover for any part (|L(jw)| != 1 proved): infinite ({self.elapsed:.2g} s)"
        lo, hi = self.crossovers or (math.nan, math.nan)
        text = (
            f"{head}: every gain crossover of every part in [{format_lower(self.lower, digits=5)}, "
            f"{format_upper(self.upper, digits=5)}] deg (guaranteed; crossovers in "
            f"[{format_lower(lo, digits=5)}, {format_upper(hi, digits=5)}] rad/s)"
        )
        if self.attained is not None and self.witness is not None:
            text += (
                f"; worst part <= {format_upper(self.attained, digits=5)} deg (attained by a confirmed part "
                f"at w = {self.witness['w']:.5g} rad/s)"
            )
        if self.reason:
            text += f"; {self.reason}"
        return text + f"; {self.boxes} boxes ({self.elapsed:.2g} s)"


@dataclass(frozen=True)
class DownwardGainMargin:
    """Bounds of the worst-case (over the box) downward gain margin, as a factor < 1: the
    gain reduction at which a conditionally stable loop goes unstable.

    ``upper`` (guaranteed): every part's loop is proved stable for every gain factor in
    ``[upper, 1]``. ``lower`` (attained): a part whose loop is confirmed unstable at gain
    factor ``lower`` (``None`` if none was found down to ``k_min``: the loop may stay
    stable for every smaller gain too).
    """

    upper: float
    lower: float | None
    k_min: float
    witness: dict[str, float] | None
    elapsed: float
    verdict: RobustStability = field(repr=False)

    def __str__(self) -> str:
        from .formatting import format_lower, format_upper

        up_db = _db(self.upper, "up")
        text = (
            f"downward gain margin (worst part) <= {format_upper(self.upper, digits=5)} "
            f"(= {format_upper(up_db, digits=4)} dB, guaranteed: stable for every gain factor in "
            f"[{format_upper(self.upper, digits=5)}, 1])"
        )
        if self.lower is None:
            return text + f"; no unstable part found down to k = {format_lower(self.k_min, digits=5)}"
        lo_db = _db(self.lower, "down")
        return (
            text + f", >= {format_lower(self.lower, digits=5)} (= {format_lower(lo_db, digits=4)} dB, "
            "attained by a confirmed unstable part)"
        )


# -- phase margin ------------------------------------------------------------------------------
#
# The loop L(jw) = C(jw) G(jw), G(jw) = K / (1 - r^2 + 2j zeta r), r = w/wr. A gain
# crossover is a root of F = |Nc(jw)|^2 K^2 - |Dc(jw)|^2 |1 - r^2 + 2j zeta r|^2 (the sign
# of |L| - 1, no division); its phase margin (python-control's convention) is the
# representative in [-180, 180) deg of 180 + arg L = 180 + arg Nc - arg Dc - arg(1 - r^2 +
# 2j zeta r) (+ 180 if K < 0). The frequency axis [0, inf) is covered by cells of w in
# [0, w_b] and one cell of v = 1/w in [0, 1/w_b] (the tail: there
# v^m Nc(j/v), v^m Dc(j/v) with m = deg Dc, and G = K u^2/(u^2 - 1 + 2j zeta u), u = wr v,
# the same values times positive factors, so the same signs and angles).

#: pi enclosed by the floats on either side of it (pi is not a float)
_PI_DOWN = float.fromhex("0x1.921fb54442d18p+1")
_PI_UP = float.fromhex("0x1.921fb54442d19p+1")
_PI = Interval(_PI_DOWN, _PI_UP)
#: 2 pi: doubling a float is exact, so the doubled ends still enclose 2 pi
_TWO_PI = Interval(2 * _PI_DOWN, 2 * _PI_UP)

#: Peak bytes per live box of the phase-margin search: about 150 interval temporaries
#: (2 float64 ends, 16 B) while a box is evaluated, 12 float steering evaluations of ~10
#: complex temporaries (16 B) and the box itself (8 float64 ends): 150*16 + 12*10*16 + 64.
_BYTES_PER_BOX = 150 * 16 + 12 * 10 * 16 + 64
#: bytes per stored live box: 8 float64 ends, 2 margin ends, spread, dimension, 2 flags,
#: doubled for the copy made when the store is rebuilt: 2 * (8*8 + 2*8 + 8 + 8 + 2)
_STORED_BYTES = 2 * (8 * 8 + 2 * 8 + 8 + 8 + 2)
#: weight of the change of log|L| against that of the phase when choosing where to cut
LM_WEIGHT = 1e-3
#: boxes bisected per round at most (the most extreme first); bounds the live memory
_ROUND = 8192


def _jw_coefficients(p_asc: Sequence[Any], m: int | None) -> tuple[list[Any], list[Any]]:
    """Real and imaginary coefficient lists (ascending powers of ``t``) of ``P(j t)``
    (``m`` None) or of ``t^m P(j/t)`` (``m >= deg P``), ``p_asc`` ascending in ``s``.
    ``j^k`` cycles through 1, j, -1, -j; negation is exact in every number kind."""
    if m is not None and len(p_asc) > m + 1:
        raise ValueError(f"t^{m} P(j/t) needs deg P <= {m}, got {len(p_asc) - 1}")  # a proper controller has it
    n = len(p_asc) if m is None else m + 1
    re: list[Any] = [0.0] * n
    im: list[Any] = [0.0] * n
    for k, c in enumerate(p_asc):
        i = k if m is None else m - k
        q = k % 4
        target = re if q in (0, 2) else im
        target[i] = c if q in (0, 1) else -c
    return re, im


def _horner(c: Sequence[Any], x: Any) -> Any:
    acc: Any = c[-1]
    for a in reversed(c[:-1]):
        acc = acc * x + a
    return acc


def _real_poly(c_asc: Sequence[Any], t: Any, x: Any) -> Any:
    """``sum c_i t^i`` as ``E(t^2) + t O(t^2)`` (``x = t^2`` given): any number kind; on
    intervals an enclosure for every ``t`` of ``t`` (``x`` must enclose ``t^2``)."""
    even, odd = list(c_asc[0::2]), list(c_asc[1::2])
    out = _horner(even, x) + (t * _horner(odd, x) if odd else 0.0)
    return out + 0.0 * t  # a constant becomes an array of the shape of t ([0, 0] * t is exact)


def _angle(re: Interval, im: Interval) -> tuple[Interval, np.ndarray]:
    """Enclosure of the angle (rad, modulo 2 pi: the true angle is in it up to a multiple of
    2 pi) of every point of the box ``re + j im``, and where it is defined (the box does
    not contain 0). A box across the negative real axis is measured as ``-z`` (angle of
    ``z`` = angle of ``-z`` + pi), where the kernel's atan2 is continuous."""
    rl, rh, il, ih = re._lo, re._hi, im._lo, im._hi
    origin = (rl <= 0) & (rh >= 0) & (il <= 0) & (ih >= 0)
    cut = (rl < 0) & (il < 0) & (ih >= 0)
    direct = atan2(im, re)
    turned = atan2(-im, -re) + _PI
    lo = np.where(cut, turned._lo, direct._lo)
    hi = np.where(cut, turned._hi, direct._hi)
    lo, hi = np.where(origin, 0.0, lo), np.where(origin, 0.0, hi)
    return Interval._make(lo, hi), ~origin


def _wrap_degrees(pm: Interval, defined: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Ends (deg) enclosing the representative in [-180, 180) of the angle ``pm`` (rad,
    modulo 2 pi). ``pm - 2 pi n`` (any integer ``n``, from floats) encloses a congruent
    value; if that enclosure lies strictly inside (-pi, pi) (checked against pi's lower
    float, below pi) it holds the representative itself. Else, or where the angle is not
    defined, the whole range [-180, 180]."""
    with np.errstate(invalid="ignore"):
        n = np.floor((0.5 * (pm._lo + pm._hi) + math.pi) / (2 * math.pi))
    n = np.where(np.isfinite(n), n, 0.0)
    shifted = pm - n * _TWO_PI  # n is an exact integer float; the product rounds outward
    inside = defined & (shifted._lo > -_PI_DOWN) & (shifted._hi < _PI_DOWN)
    deg = shifted * 180.0 / _PI  # outward: 180 exact, division by pi's enclosure
    return np.where(inside, deg._lo, -180.0), np.where(inside, deg._hi, 180.0)


def _loop_enclosure(
    ctrl: Controller, tail: bool, t: Interval, gain: Interval, wr: Interval, zeta: Interval
) -> tuple[Interval, np.ndarray, np.ndarray]:
    """On boxes ``t`` (w in rad/s, or ``tail``: v = 1/w in s/rad) x ``gain`` (K, m/V) x
    ``wr`` (rad/s) x ``zeta``: the enclosure of ``F`` (its sign is that of ``|L| - 1``),
    and ends (deg) enclosing the phase margin ``180 + arg L`` in [-180, 180) at every
    point of the box (see the section comment)."""
    m = len(ctrl.den) - 1 if tail else None
    x = _sqr(t)
    n_re, n_im = _jw_coefficients(list(reversed(ctrl.numerator_enclosure())), m)
    d_re, d_im = _jw_coefficients(list(reversed(ctrl.den)), m)
    nre, nim = _real_poly(n_re, t, x), _real_poly(n_im, t, x)
    dre, dim = _real_poly(d_re, t, x), _real_poly(d_im, t, x)
    if tail:
        u = wr * t
        xu = _sqr(u)
        g_re, g_im = xu - 1.0, 2.0 * zeta * u
        ng2 = _sqr(gain) * _sqr(xu)
    else:
        r = t / wr
        g_re, g_im = 1.0 - _sqr(r), 2.0 * zeta * r
        ng2 = _sqr(gain)
    f = (_sqr(nre) + _sqr(nim)) * ng2 - (_sqr(dre) + _sqr(dim)) * (_sqr(g_re) + _sqr(g_im))
    a_n, ok_n = _angle(nre, nim)
    a_d, ok_d = _angle(dre, dim)
    a_g, ok_g = _angle(g_re, g_im)
    pm = _PI + a_n - a_d - a_g
    if float(np.max(gain._hi)) < 0:  # a negative static gain turns the loop by pi
        pm = pm + _PI
    lo, hi = _wrap_degrees(pm, ok_n & ok_d & ok_g)
    return f, lo, hi


def _sqr(x: Any) -> Any:
    return np.square(x)


def _loop_float(
    ctrl: Controller, tail: np.ndarray, t: np.ndarray, gain: np.ndarray, wr: np.ndarray, zeta: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Floats (steering and estimates only, no claim): ``log |L|`` (nepers) and the phase
    margin (deg, [-180, 180)) at the points, ``tail`` marking ``t = v = 1/w``."""
    m = len(ctrl.den) - 1
    num = np.asarray(ctrl.num, dtype=float)[::-1]
    den = np.asarray(ctrl.den, dtype=float)[::-1]
    powers = 1j ** np.arange(m + 1)
    with np.errstate(all="ignore"):
        # w cells: P(jw) = sum p_k j^k w^k; tail: v^m P(j/v) = sum p_k j^k v^(m-k)
        c_w = np.polynomial.polynomial.polyval(t, num * powers[: len(num)]) / np.polynomial.polynomial.polyval(
            t, den * powers[: len(den)]
        )
        rev_n = np.zeros(m + 1, dtype=complex)
        rev_n[m - np.arange(len(num))] = num * powers[: len(num)]
        rev_d = (den * powers)[::-1]
        c_v = np.polynomial.polynomial.polyval(t, rev_n) / np.polynomial.polynomial.polyval(t, rev_d)
        r, u = t / wr, wr * t
        g_w = gain / (1 - r * r + 2j * zeta * r)
        g_v = gain * u * u / (u * u - 1 + 2j * zeta * u)
        loop = np.where(tail, c_v * g_v, c_w * g_w)
        return np.log(np.abs(loop)), np.remainder(np.angle(loop, deg=True), 360.0) - 180.0


# -- the interval plant -----------------------------------------------------------------------


class IntervalPlant:
    """The single-mode plant ``G(s) = K wr^2/(s^2 + 2 zeta wr s + wr^2)`` (V -> m) over a
    tolerance box (default: :meth:`ToleranceSet.defaults`, ``zeta`` in [0.01, 0.03])."""

    def __init__(self, tolerances: ToleranceSet | None = None) -> None:
        self.tolerances = ToleranceSet.defaults() if tolerances is None else tolerances
        if not isinstance(self.tolerances, ToleranceSet):
            raise InputError("tolerances", repr(tolerances)[:80], "", "must be a ToleranceSet")
        self._box = self.tolerances.to_box() | {"u": interval(1)}
        self._hull: dict[str, Interval] | None = None
        self._monotone: tuple[dict[str, int], dict[str, int]] = ({}, {})

    # -- point plants --------------------------------------------------------------------
    @staticmethod
    def modal(p: Mapping[str, Any]) -> tuple[Any, Any, Any]:
        """``(K, wr, zeta)`` of a parameter set (any kind): m/V, rad/s, dimensionless."""
        from .model import QUANTITIES

        return QUANTITIES["K"](p), QUANTITIES["omega_r"](p), p["zeta"]

    def _tf(self, p: Mapping[str, float]) -> Any:
        gain, wr, zeta = self.modal(p)
        return _control().TransferFunction([float(gain * wr * wr)], [1.0, float(2 * zeta * wr), float(wr * wr)])

    def nominal(self) -> Any:
        """The nominal plant as a ``control.TransferFunction`` (input V, output m, s in rad/s)."""
        return self._tf(self.tolerances.nominal())

    def corner_points(self, limit: int | None = 256) -> list[dict[str, float]]:
        """Parameter sets at corners of the tolerance box (uncertain parameters at an end,
        one float inside the real box): all ``2^n`` if ``limit`` is None or larger, else
        ``limit`` of them drawn at random (seeded, deterministic)."""
        names = self.tolerances.uncertain_names()
        if limit is None:
            if 2 ** len(names) > MAX_PARTS:
                raise InputError(
                    "limit",
                    None,
                    "corners",
                    f"all 2^{len(names)} corners of {len(names)} uncertain parameters are more than "
                    f"{MAX_PARTS}: give a limit",
                )
        else:
            limit = _whole(limit, "limit", 0, MAX_PARTS, "corners")
        if limit is None or 2 ** len(names) <= limit:
            choices: Any = itertools.product((0, 1), repeat=len(names))
        else:
            choices = np.random.default_rng(12345).integers(0, 2, size=(int(limit), len(names)))
        return [self._corner(dict(zip(names, choice, strict=True))) for choice in choices]

    def _corner(self, ends: Mapping[str, int]) -> dict[str, float]:
        """The part with each named uncertain parameter at its lower (0) or upper (1) end."""
        return self.tolerances.nominal() | {n: _inside_ends(self._box[n])[int(c)] for n, c in ends.items()}

    def _extreme_corners(self) -> list[dict[str, float]]:
        """Corners aimed at the hull's vertices: every parameter at the end that drives K
        (or wr) up or down, where the bound engine proved K (or f_r) monotone in it; the
        others (zeta among them) at both ends in turn. Candidates only (each is confirmed)."""
        self.hull()
        mono_k, mono_f = self._monotone
        names = self.tolerances.uncertain_names()
        out = []
        for sk, sw, k_first, rest in itertools.product((1, -1), (1, -1), (True, False), (0, 1)):
            ends = {}
            for n in names:
                first, second = (sk * mono_k.get(n, 0), sw * mono_f.get(n, 0))
                if not k_first:
                    first, second = second, first
                s = first or second
                ends[n] = rest if s == 0 else int(s > 0)
            out.append(self._corner(ends))
        return out

    def corners(self, limit: int | None = 256) -> list[Any]:
        """Corner plants (``control.TransferFunction``), see :meth:`corner_points`."""
        return [self._tf(p) for p in self.corner_points(limit)]

    def sample_points(self, n: int, seed: int = 0) -> list[dict[str, float]]:
        """``n`` parameter sets drawn uniformly in the tolerance box (seeded)."""
        n = _whole(n, "n", 0, MAX_PARTS, "plants")
        _whole(seed, "seed", 0, 2**63 - 1, "")
        rng = np.random.default_rng(seed)
        names = self.tolerances.uncertain_names()
        base = self.tolerances.nominal()
        out = []
        for _ in range(int(n)):
            p = dict(base)
            for name in names:
                a, b = _inside_ends(self._box[name])
                p[name] = float(min(max(rng.uniform(a, b), a), b))
            out.append(p)
        return out

    def samples(self, n: int, seed: int = 0) -> list[Any]:
        """``n`` sampled plants (``control.TransferFunction``), see :meth:`sample_points`."""
        return [self._tf(p) for p in self.sample_points(n, seed)]

    # -- the hull ------------------------------------------------------------------------
    def hull(self) -> dict[str, Interval]:
        """Guaranteed enclosures of ``K`` (m/V), ``wr`` (rad/s) and ``zeta`` over the box."""
        if self._hull is None:
            from .bounds import bound
            from .model import QUANTITIES

            k_bound = bound(QUANTITIES["K"], self._box, local=False)
            f_bound = bound(QUANTITIES["omega_r"], self._box, local=False)
            self._monotone = (dict(k_bound.monotone), dict(f_bound.monotone))
            k_enc, wr = k_bound.outer, f_bound.outer
            zeta = self._box["zeta"]
            if not zeta.lo > 0:
                raise InputError("zeta", float(zeta.lo), "", "the damping ratio's box must stay > 0")
            self._hull = {"K": k_enc, "wr": wr, "zeta": zeta}
        return dict(self._hull)

    # -- robust stability ----------------------------------------------------------------
    def robust_stability(
        self,
        controller: Any,
        *,
        max_pieces: int = 20000,
        max_seconds: float = 20.0,
        corner_limit: int = 256,
        samples: int = 256,
        seed: int = 0,
    ) -> RobustStability:
        """Guaranteed verdict on the unity negative-feedback loop of ``controller`` (a
        python-control SISO system, a :class:`Controller` or ``pid(...)``) with this plant
        over the whole box. ``max_pieces`` (pieces examined) and ``max_seconds`` bound the
        proof; when they run out the verdict is ``UNDECIDED``. ``corner_limit`` corners and
        ``samples`` random parts (each at most :data:`MAX_PARTS`) are tried as counterexamples."""
        _check_budget(max_pieces, max_seconds, corner_limit, samples, seed)
        return self._decide(
            controller_from(controller), (1.0, 1.0), max_pieces, max_seconds, corner_limit, samples, seed
        )

    def _decide(
        self,
        ctrl: Controller,
        k_range: tuple[float, float],
        max_pieces: int,
        max_seconds: float,
        corner_limit: int,
        samples: int,
        seed: int,
    ) -> RobustStability:
        start = time.perf_counter()
        hull = self.hull()
        if k_range != (1.0, 1.0):
            hull["k"] = Interval(k_range[0], k_range[1])
        # 1. counterexamples among real parts of the box (at the gain factors' ends)
        found = self._counterexample(ctrl, k_range, corner_limit, samples, seed)
        if found is not None:
            part, k, poles = found
            witness = dict(part) | ({"k": k} if "k" in hull else {})
            gain, wr, zeta = self.modal(self.tolerances.nominal() | part | {"u": 1.0})
            modal = {"K": float(gain), "wr": float(wr), "zeta": float(zeta)} | ({"k": k} if "k" in hull else {})
            return RobustStability(
                Verdict.UNSTABLE, str(ctrl), witness, poles, hull, 0, 0, time.perf_counter() - start, "", modal
            )
        # 2. bisection of the hull until every piece is proved Hurwitz. The loop reads k
        # and K only through their product k K (``characteristic``), so the proof runs on
        # the hull of k K (the product of the two enclosures, outward: it holds every
        # k K of the box): one dimension fewer to bisect, the same set of polynomials
        space = dict(hull)
        if "k" in space:
            space["K"] = space.pop("k") * space["K"]
        names = list(space)
        lo = np.array([[float(space[n].lo) for n in names]])
        hi = np.array([[float(space[n].hi) for n in names]])
        # a dimension is cut relative to its width in the hull; one that is thin there (an
        # exact parameter's enclosure, a few floats wide) is never cut
        width = hi[0] - lo[0]
        thin = width <= 1e-9 * np.maximum(np.abs(lo[0]), np.abs(hi[0]))
        scale = np.where(thin, np.inf, np.where(width > 0, width, 1.0))
        proved, examined = 0, 0

        def undecided(reason: str) -> RobustStability:
            # the pieces still open (lo) and those proved so far, at the time of the call
            return RobustStability(
                Verdict.UNDECIDED, str(ctrl), None, (), hull, proved, len(lo), time.perf_counter() - start, reason
            )

        while len(lo):
            if examined >= max_pieces or time.perf_counter() - start > max_seconds:
                return undecided("budget exhausted")
            examined += len(lo)
            iv = {n: Interval._make(lo[:, j], hi[:, j]) for j, n in enumerate(names)}
            coefs = characteristic(ctrl.numerator_enclosure(), ctrl.den, iv["K"], iv["wr"], iv["zeta"])
            coefs = _as_intervals(_positive_leading(coefs), (len(lo),))
            ok = _proved_hurwitz(coefs)
            proved += int(ok.sum())
            lo, hi = lo[~ok], hi[~ok]
            if not len(lo):
                break
            # bisect each remaining piece along its widest dimension relative to the hull
            rel = (hi - lo) / scale
            if not np.any(rel > 0):
                return undecided("the hull is thin: nothing left to bisect")
            dim = np.argmax(rel, axis=1)
            rows = np.arange(len(lo))
            mid = 0.5 * (lo[rows, dim] + hi[rows, dim])
            if np.any((mid <= lo[rows, dim]) | (mid >= hi[rows, dim])):
                return undecided("pieces reached float resolution")
            lo2, hi1 = lo.copy(), hi.copy()
            hi1[rows, dim] = mid
            lo2[rows, dim] = mid
            lo, hi = np.vstack([lo, lo2]), np.vstack([hi1, hi])
        return RobustStability(Verdict.STABLE, str(ctrl), None, (), hull, proved, 0, time.perf_counter() - start)

    def _counterexample(
        self, ctrl: Controller, k_range: tuple[float, float], corner_limit: int, samples: int, seed: int
    ) -> tuple[dict[str, float], float, tuple[complex, ...]] | None:
        """A real part (and gain factor) with a confirmed unstable loop, or None."""
        parts = [
            self.tolerances.nominal(),
            *self._extreme_corners(),
            *self.corner_points(corner_limit),
            *self.sample_points(samples, seed),
        ]
        names = self.tolerances.uncertain_names()
        for k in sorted(set(k_range)):
            # screen in floats (vectorised), confirm the suspects in interval arithmetic
            cols = {n: np.array([p[n] for p in parts]) for n in names}
            batch = self.tolerances.nominal() | cols | {"u": 1.0}
            shape = (len(parts),)
            gain, wr, zeta = (np.broadcast_to(np.asarray(v, dtype=float), shape) for v in self.modal(batch))
            coefs = characteristic(ctrl.num, ctrl.den, gain, wr, zeta, k)
            first = _routh_first_column([np.broadcast_to(np.asarray(c, dtype=float), shape) for c in coefs])
            with np.errstate(all="ignore"):
                suspect = np.any(np.array(first) <= 0, axis=0) | ~np.all(np.isfinite(np.array(first)), axis=0)
            for i in np.flatnonzero(suspect):
                part = {n: float(cols[n][i]) for n in names}
                poles = self._confirm(ctrl, part, k)
                if poles is not None:
                    return part, k, poles
        return None

    def _confirm(self, ctrl: Controller, part: Mapping[str, float], k: float) -> tuple[complex, ...] | None:
        """Closed-loop poles of ``part`` at gain factor ``k`` if its instability is proved in
        interval arithmetic (a thin box: the part's floats, exact parameters enclosed)."""
        thin = self._box | {n: Interval(v) for n, v in part.items()}
        gain, wr, zeta = self.modal(thin)
        coefs = characteristic(ctrl.numerator_enclosure(), ctrl.den, gain, wr, zeta, k)
        coefs = _as_intervals(_positive_leading(coefs), ())
        if not bool(_proved_unstable(coefs)):
            return None
        mid = [0.5 * (float(c.lo) + float(c.hi)) for c in coefs]
        return tuple(complex(r) for r in np.roots(mid))

    # -- margins -------------------------------------------------------------------------
    def gain_margin(
        self,
        controller: Any,
        *,
        k_max: float = 1e4,
        rel_tol: float = 1e-3,
        max_pieces: int = 20000,
        max_seconds: float = 20.0,
        samples: int = 256,
        seed: int = 0,
    ) -> GainMargin:
        """Guaranteed lower bound (and attained upper bound) of the smallest upward gain
        margin over the box, by bisection on the factor ``k`` in ``(1, k_max]`` (``k_max``
        dimensionless > 1; ``rel_tol`` the relative gap at which the bisection stops).
        Each step proves robust stability over the box times ``[1, k]``; each proof gets
        ``max_pieces`` and ``max_seconds``."""
        ctrl = controller_from(controller)
        _check_budget(max_pieces, max_seconds, 0, samples, seed)
        k_max = _gain(k_max, "k_max", "")
        if not 1 < k_max <= MAX_GAIN_FACTOR:
            raise InputError("k_max", k_max, "", f"must be > 1 and <= {MAX_GAIN_FACTOR:g} (a gain factor)")
        rel_tol = _gain(rel_tol, "rel_tol", "")
        if not 0 < rel_tol < 1:
            raise InputError("rel_tol", rel_tol, "", "must be in (0, 1) (a relative gap)")
        start = time.perf_counter()
        proved, failed, witness, base = self._margin_search(
            ctrl, k_max, _positive(rel_tol, "rel_tol", ""), max_pieces, max_seconds, samples, seed
        )
        return GainMargin(proved, failed, k_max, witness, time.perf_counter() - start, base)

    def downward_gain_margin(
        self,
        controller: Any,
        *,
        k_min: float = 1e-4,
        rel_tol: float = 1e-3,
        max_pieces: int = 20000,
        max_seconds: float = 20.0,
        samples: int = 256,
        seed: int = 0,
    ) -> DownwardGainMargin:
        """Guaranteed upper bound (and attained lower bound) of the largest downward gain
        margin over the box: the gain reduction factor below which a conditionally stable
        loop goes unstable, by bisection on ``k`` in ``[k_min, 1)`` (``k_min``
        dimensionless in (0, 1); ``rel_tol`` the relative gap at which the bisection
        stops). Each step proves robust stability over the box times ``[k, 1]`` (the
        factor an interval dimension); each proof gets ``max_pieces`` and ``max_seconds``."""
        ctrl = controller_from(controller)
        k_min = _gain(k_min, "k_min", "")
        if not 0 < k_min < 1:
            raise InputError("k_min", k_min, "", "must be in (0, 1) (a gain reduction factor)")
        start = time.perf_counter()
        proved, failed, witness, base = self._margin_search(
            ctrl, k_min, _positive(rel_tol, "rel_tol", ""), max_pieces, max_seconds, samples, seed
        )
        return DownwardGainMargin(proved, failed, k_min, witness, time.perf_counter() - start, base)

    def _margin_search(
        self,
        ctrl: Controller,
        end: float,
        rel_tol: float,
        max_pieces: int,
        max_seconds: float,
        samples: int,
        seed: int,
    ) -> tuple[float, float | None, dict[str, float] | None, RobustStability]:
        """The gain factor search from 1 towards ``end`` (> 1 upward, < 1 downward):
        ``proved``, the farthest factor such that every part is proved stable for every
        factor between 1 and it (one proof over the box times that range); ``failed``, the
        nearest factor with a confirmed unstable part (and its ``witness``), or None.
        Doubling (halving) until a proof fails, bisection (geometric) of the proof's
        frontier, then of the gap between the frontier and ``failed`` by counterexamples
        alone (each confirmed), until the gaps are below ``rel_tol`` (relative)."""
        base = self._decide(ctrl, (1.0, 1.0), max_pieces, max_seconds, 256, samples, seed)
        if base.verdict is not Verdict.STABLE:
            raise InputError(
                "controller",
                str(ctrl),
                "",
                f"the loop is not proved stable at k = 1 ({base.verdict.value}): no gain margin",
            )
        up = end > 1
        proved, failed, witness = 1.0, None, None

        def prove(k: float) -> bool:
            nonlocal failed, witness
            res = self._decide(ctrl, (1.0, k) if up else (k, 1.0), max_pieces, max_seconds, 64, samples, seed)
            if res.verdict is Verdict.STABLE:
                return True
            found = None
            if res.verdict is Verdict.UNSTABLE and res.witness is not None:
                found = (res.witness.get("k", k), res.witness)
            else:  # undecided: a part of the box unstable at the gain factor k itself?
                point = self._counterexample(ctrl, (k, k), 256, samples, seed)
                if point is not None:
                    found = (k, dict(point[0]) | {"k": k})
            if found is not None and (failed is None or abs(math.log(found[0])) < abs(math.log(failed))):
                failed, witness = found
            return False

        def far(a: float, b: float) -> bool:  # a and b more than rel_tol apart (relative)
            return max(a, b) / min(a, b) - 1 > rel_tol

        k, frontier = (2.0 if up else 0.5), None
        while frontier is None:
            trial = min(k, end) if up else max(k, end)
            if not prove(trial):
                frontier = trial
            else:
                proved = trial
                if trial == end:
                    break
                k = k * 2 if up else k / 2
        if frontier is not None:
            while far(proved, frontier):
                mid = math.sqrt(proved * frontier)
                if prove(mid):
                    proved = mid
                else:
                    frontier = mid
            # the attained side: the nearest confirmed unstable factor, by counterexamples
            # between the frontier and the nearest one found so far
            if failed is not None:
                near = frontier
                while far(near, failed):
                    mid = math.sqrt(near * failed)
                    point = self._counterexample(ctrl, (mid, mid), 256, samples, seed)
                    if point is not None:
                        failed, witness = mid, dict(point[0]) | {"k": mid}
                    else:
                        near = mid
        return proved, failed, witness, base

    def phase_margin(
        self,
        controller: Any,
        *,
        tol_deg: float = 0.01,
        band: tuple[float, float] | None = None,
        cells: int = 64,
        max_boxes: int = 200_000,
        max_seconds: float = 20.0,
        samples: int = 256,
        seed: int = 0,
    ) -> PhaseMargin:
        """Guaranteed bounds (deg) of the phase margin at every gain crossover of every part
        of the box (see :class:`PhaseMargin`), by interval enclosures of ``|L(jw)|`` and
        ``arg L(jw)`` on boxes (frequency cell x piece of the hull of ``K``, ``wr``,
        ``zeta``) bisected while a box may hold a margin more than ``tol_deg`` (deg) beyond
        those found at real parts' crossovers (a float search, which only steers) and its
        enclosure is wider than ``tol_deg / 4``, or until ``max_boxes`` boxes or
        ``max_seconds`` (s) are spent (the bounds then still hold, only looser). The whole
        axis ``0 <= w < inf`` is covered whatever ``band``: ``band = (w_lo, w_hi)``
        (rad/s; default: the controller's corner frequencies and ``wr``, three decades
        beyond) only places the ``cells`` initial log-spaced cells; below ``w_lo`` one
        cell, above ``w_hi`` one cell of ``1/w``."""
        ctrl = controller_from(controller)
        tol_deg = _positive(tol_deg, "tol_deg", "deg")
        max_seconds = _positive(max_seconds, "max_seconds", "s")
        cells = _count(cells, "cells", "frequency cells")
        max_boxes = _count(max_boxes, "max_boxes", "boxes")
        _check_memory(cells, max_boxes)
        if band is not None:
            band = _band(band)
        start = time.perf_counter()
        stability = self.robust_stability(ctrl, max_seconds=max_seconds)
        hull = self.hull()
        gain, wr, zeta = hull["K"], hull["wr"], hull["zeta"]

        def outcome(
            lo: float | None, hi: float | None, cross: tuple[float, float] | None, n: int, why: str
        ) -> PhaseMargin:
            attained, witness = (None, None)
            if lo is not None and not math.isinf(lo):
                attained, witness = self._attained_margin(ctrl, found)
            return PhaseMargin(
                str(ctrl), lo, hi, attained, witness, cross, n, time.perf_counter() - start, stability, why
            )

        if not (gain.lo > 0 or gain.hi < 0):
            return outcome(None, None, None, 0, "the static gain K's enclosure contains 0")
        w_a, w_b = band if band is not None else self._default_band(ctrl)
        # the margins of real parts' crossovers (floats) steer the refinement: a box is cut
        # only while it may hold a margin beyond them by more than tol_deg (no claim rests
        # on these floats; they decide only where to spend the budget)
        found = self._real_crossovers(ctrl, w_a, w_b, samples, seed)
        est_lo = float(found["pm"].min()) if len(found["pm"]) else math.inf
        est_hi = float(found["pm"].max()) if len(found["pm"]) else -math.inf
        cuts = np.geomspace(w_a, w_b, cells + 1)
        cuts[0], cuts[-1] = w_a, w_b
        t_lo = np.concatenate([[0.0], cuts[:-1], [0.0]])
        t_hi = np.concatenate([[w_a], cuts[1:], [math.nextafter(1.0 / w_b, math.inf)]])  # >= 1/w_b
        tail = np.zeros(len(t_lo), dtype=bool)
        tail[-1] = True
        ends = [(float(iv.lo), float(iv.hi)) for iv in (gain, wr, zeta)]
        lo = np.column_stack([t_lo, *(np.full(len(t_lo), a) for a, _ in ends)])
        hi = np.column_stack([t_hi, *(np.full(len(t_lo), b) for _, b in ends)])
        store = self._margin_boxes(ctrl, tail, lo, hi)
        examined, exhausted = len(t_lo), False
        while len(store["lo"]):
            pml, pmh = store["pml"], store["pmh"]
            low, high = float(pml.min()), float(pmh.max())
            # cut a box only while it may hold a margin beyond the real parts' by more than
            # tol_deg and it is among those setting the bound, and its enclosure is wider
            # than tol_deg / 4
            need = (
                (
                    ((pml < est_lo - tol_deg) & (pml < low + tol_deg))
                    | ((pmh > est_hi + tol_deg) & (pmh > high - tol_deg))
                )
                & (pmh - pml > tol_deg / 4)
                & store["open"]
            )
            if not need.any():
                break
            if examined >= max_boxes or time.perf_counter() - start > max_seconds:
                exhausted = True
                break
            idx = np.flatnonzero(need)
            if len(idx) > _ROUND:  # the most extreme first
                idx = idx[np.argsort(np.minimum(pml[idx] - low, high - pmh[idx]))[:_ROUND]]
            b_lo, b_hi, dim = store["lo"][idx], store["hi"][idx], store["dim"][idx]
            rows = np.arange(len(idx))
            mid = 0.5 * (b_lo[rows, dim] + b_hi[rows, dim])
            can = (mid > b_lo[rows, dim]) & (mid < b_hi[rows, dim])
            store["open"][idx[~can]] = False  # at float resolution in its best dimension
            idx, b_lo, b_hi, dim, mid = idx[can], b_lo[can], b_hi[can], dim[can], mid[can]
            rows = np.arange(len(idx))
            left_hi, right_lo = b_hi.copy(), b_lo.copy()
            left_hi[rows, dim], right_lo[rows, dim] = mid, mid
            children = self._margin_boxes(
                ctrl,
                np.concatenate([store["tail"][idx]] * 2),
                np.vstack([b_lo, right_lo]),
                np.vstack([left_hi, b_hi]),
            )
            examined += 2 * len(idx)
            keep = np.ones(len(store["lo"]), dtype=bool)
            keep[idx] = False
            store = {k: np.concatenate([v[keep], children[k]]) for k, v in store.items()}
        if not len(store["lo"]):
            return outcome(math.inf, math.inf, None, examined, "")
        lower, upper = float(store["pml"].min()), float(store["pmh"].max())
        cross = _crossover_range(store["tail"], store["lo"][:, 0], store["hi"][:, 0])
        if lower <= -180.0:
            return outcome(
                None,
                None,
                cross,
                examined,
                "the phase at a possible crossover is not resolved (the loop's value may be 0 there, "
                "or its phase spans the -180/180 deg wrap)" + ("; budget exhausted" if exhausted else ""),
            )
        why = "budget exhausted: the bounds hold, the refinement stopped early" if exhausted else ""
        return outcome(lower, upper, cross, examined, why)

    def _default_band(self, ctrl: Controller) -> tuple[float, float]:
        """rad/s: three decades below and above the controller's non-zero corner
        frequencies and the hull of ``wr`` (only where the initial cells go)."""
        hull = self.hull()
        corners = [float(hull["wr"].lo), float(hull["wr"].hi)]
        for poly in (ctrl.num, ctrl.den):
            if len(poly) > 1:
                corners += [abs(r) for r in np.roots(poly) if abs(r) > 0 and math.isfinite(abs(r))]
        return min(corners) * 1e-3, max(corners) * 1e3

    def _margin_boxes(
        self, ctrl: Controller, tail: np.ndarray, lo: np.ndarray, hi: np.ndarray
    ) -> dict[str, np.ndarray]:
        """Evaluate boxes (columns t, K, wr, zeta) and keep those where a crossover may lie
        (``F`` contains 0), with their phase-margin ends (deg), the bisection dimension
        and the float spread (deg) steering the refinement."""
        keep = np.zeros(len(lo), dtype=bool)
        pml, pmh = np.empty(len(lo)), np.empty(len(lo))
        for kind in (False, True):
            sel = np.flatnonzero(tail == kind)
            if not len(sel):
                continue
            iv = [Interval._make(lo[sel, j].copy(), hi[sel, j].copy()) for j in range(4)]
            f, a, b = _loop_enclosure(ctrl, kind, *iv)
            keep[sel] = (f._lo <= 0) & (f._hi >= 0)
            pml[sel], pmh[sel] = a, b
        lo, hi, tail, pml, pmh = lo[keep], hi[keep], tail[keep], pml[keep], pmh[keep]
        # steering (floats, no claim): the change of the phase (deg) and of log|L| (as deg,
        # 1 neper ~ 57.3 deg) across the box in each dimension; bisect the largest
        centre = 0.5 * (lo + hi)
        spread = np.zeros((len(lo), 4))
        for j in range(4):
            vals = []
            for end in (lo, hi):
                p = centre.copy()
                p[:, j] = end[:, j]
                vals.append(_loop_float(ctrl, tail, *p.T))
            d_pm = np.abs(np.remainder(vals[1][1] - vals[0][1] + 180.0, 360.0) - 180.0)
            d_lm = np.abs(vals[1][0] - vals[0][0]) * (180.0 / math.pi)
            with np.errstate(invalid="ignore"):
                s = d_pm + LM_WEIGHT * d_lm
            spread[:, j] = np.where(np.isfinite(s), s, np.inf)
        # a dimension at float resolution cannot be cut
        spread[np.nextafter(lo, np.inf) >= hi] = 0.0
        return {
            "lo": lo,
            "hi": hi,
            "tail": tail,
            "pml": pml,
            "pmh": pmh,
            "dim": np.argmax(spread, axis=1) if len(lo) else np.zeros(0, dtype=int),
            "var": spread.sum(axis=1) if len(lo) else np.zeros(0),
            "open": np.ones(len(lo), dtype=bool),
        }

    def _real_crossovers(self, ctrl: Controller, w_lo: float, w_hi: float, samples: int, seed: int) -> dict[str, Any]:
        """Floats (estimates, no claim): the gain crossovers in ``[w_lo/10, 10 w_hi]`` (rad/s)
        of real parts (nominal, extreme corners, corners, samples) and their phase margins
        (deg), from sign changes of ``log |L|`` on a log grid refined by bisection."""
        parts = [
            self.tolerances.nominal(),
            *self._extreme_corners(),
            *self.corner_points(256),
            *self.sample_points(samples, seed),
        ]
        names = self.tolerances.uncertain_names()
        cols = {n: np.array([p[n] for p in parts]) for n in names}
        shape = (len(parts),)
        batch = self.tolerances.nominal() | cols | {"u": 1.0}
        gain, wr, zeta = (np.broadcast_to(np.asarray(v, dtype=float), shape) for v in self.modal(batch))
        grid = np.geomspace(w_lo * 0.1, w_hi * 10.0, 2000)
        flat = np.zeros(1, dtype=bool)
        args = [np.broadcast_to(v[:, None], (len(parts), len(grid))) for v in (gain, wr, zeta)]
        lm, _ = _loop_float(ctrl, flat, np.broadcast_to(grid, args[0].shape), *args)
        with np.errstate(invalid="ignore"):
            flips = np.flatnonzero((np.sign(lm[:, :-1]) * np.sign(lm[:, 1:]) < 0).ravel())
        i, j = np.divmod(flips, len(grid) - 1)
        a, b = np.log(grid[j]), np.log(grid[j + 1])
        sa = np.sign(lm[i, j])
        for _ in range(60):  # bisection of each bracket in log w
            m = 0.5 * (a + b)
            sm = np.sign(_loop_float(ctrl, flat, np.exp(m), gain[i], wr[i], zeta[i])[0])
            a, b = np.where(sm == sa, m, a), np.where(sm == sa, b, m)
        w0 = np.exp(0.5 * (a + b))
        _, pm = _loop_float(ctrl, flat, w0, gain[i], wr[i], zeta[i])
        return {"w": w0, "pm": pm, "parts": [{n: float(cols[n][k]) for n in names} for k in i]}

    def _attained_margin(
        self, ctrl: Controller, found: Mapping[str, Any]
    ) -> tuple[float | None, dict[str, float] | None]:
        """The smallest phase margin (deg) at a crossover of a real part among ``found``
        (:meth:`_real_crossovers`), confirmed in interval arithmetic: that part's margin
        is ``<=`` the returned value (the upper end of a proved enclosure); with the part
        and ``w`` (rad/s). ``(None, None)`` if none is confirmed."""
        for k in np.argsort(found["pm"])[:8]:
            hi = self._confirm_crossover(ctrl, found["parts"][k], float(found["w"][k]))
            if hi is not None:
                return hi, found["parts"][k] | {"w": float(found["w"][k])}
        return None, None

    def _confirm_crossover(self, ctrl: Controller, part: Mapping[str, float], w0: float) -> float | None:
        """For the real part ``part`` and a float estimate ``w0`` (rad/s) of a crossover: the
        upper end (deg) of a proved enclosure of the phase margin there, or None. Proof: a
        thin box holding the exact part; ``F`` has proved opposite signs at the ends of
        ``[w0 (1 - e), w0 (1 + e)]`` (so, ``F`` being continuous, a crossover lies inside),
        and the margin is enclosed over that interval."""
        thin = self._box | {n: Interval(v) for n, v in part.items()}
        gain, wr, zeta = self.modal(thin)
        for e in (1e-10, 1e-8, 1e-6, 1e-4):
            a, b = w0 * (1 - e), w0 * (1 + e)
            f, _, _ = _loop_enclosure(ctrl, False, Interval(np.array([a, b])), *(_row(v, 2) for v in (gain, wr, zeta)))
            if (f._lo[0] > 0 and f._hi[1] < 0) or (f._hi[0] < 0 and f._lo[1] > 0):
                _, _, pm_hi = _loop_enclosure(
                    ctrl, False, Interval(np.array([a]), np.array([b])), *(_row(v, 1) for v in (gain, wr, zeta))
                )
                if pm_hi[0] < 180.0:
                    return float(pm_hi[0])
        return None

    def sampled_margins(self, controller: Any, n: int = 64, seed: int = 0) -> dict[str, float]:
        """ESTIMATE (not guaranteed): the smallest gain margin (factor) and phase margin
        (degrees) of python-control's ``stability_margins`` over the nominal, the corner
        (at most 64) and ``n`` sampled plants; a sampled minimum may miss the worst part."""
        control = _control()
        c_tf = controller_from(controller).transfer_function()
        plants = [self.nominal(), *self.corners(64), *self.samples(n, seed)]
        gms, pms = [], []
        for g in plants:
            gm, pm, *_ = control.stability_margins(c_tf * g)
            gms.append(float(gm))
            pms.append(float(pm))
        return {"gain_margin_min": min(gms), "phase_margin_min_deg": min(pms), "plants": len(plants)}


def _inside_ends(iv: Interval) -> tuple[float, float]:
    """Floats inside the real interval that ``iv`` encloses: its ends moved one float
    inward (the enclosure's ends may lie one float outside an exact-decimal end, the next
    float inward does not: it is the nearest float on the inner side of that end); a
    thin enclosure (an exact parameter) gives its midpoint."""
    a, b = float(iv.lo), float(iv.hi)
    a_in, b_in = math.nextafter(a, math.inf), math.nextafter(b, -math.inf)
    if a_in > b_in:
        return (0.5 * (a + b),) * 2
    return a_in, b_in


def _positive_leading(coefs: list[Any]) -> list[Any]:
    """The polynomial scaled by -1 if its (exact, constant) leading coefficient is < 0."""
    lead = coefs[0]
    lead_f = float(np.asarray(lead.lo if isinstance(lead, Interval) else lead).ravel()[0])
    return [-c for c in coefs] if lead_f < 0 else coefs


def _as_intervals(coefs: list[Any], shape: tuple[int, ...]) -> list[Interval]:
    """Every coefficient as an :class:`Interval` array of ``shape`` (a float coefficient,
    exact, becomes a thin interval; an interval is broadcast, bounds unchanged)."""
    out = []
    for c in coefs:
        lo, hi = (c._lo, c._hi) if isinstance(c, Interval) else (np.float64(c), np.float64(c))
        out.append(Interval._make(np.broadcast_to(lo, shape).copy(), np.broadcast_to(hi, shape).copy()))
    return out


def _row(v: Any, n: int) -> Interval:
    """A scalar enclosure (Interval or exact float) as an Interval array of ``n`` copies."""
    lo, hi = (v._lo, v._hi) if isinstance(v, Interval) else (np.float64(v), np.float64(v))
    return Interval._make(np.full(n, lo, dtype=float), np.full(n, hi, dtype=float))


def _positive(value: Any, name: str, unit: str) -> float:
    v = _gain(value, name, unit)
    if not v > 0:
        raise InputError(name, value, unit, "must be > 0")
    return v


def _count(value: Any, name: str, unit: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(name, value, unit, "must be a whole number >= 1")
    return int(value)


def _check_memory(cells: int, max_boxes: int) -> None:
    """Refuse, before any work, a search whose boxes would not fit in memory: the initial
    cells are evaluated at once (``_BYTES_PER_BOX`` each); every live box is stored
    (``_STORED_BYTES``, at most ``max_boxes`` of them) while a round evaluates up to
    2 x ``_ROUND`` boxes."""
    from .dynamics import MEMORY_LIMIT_BYTES

    for name, n, unit, need in (
        ("cells", cells, "frequency cells", cells * _BYTES_PER_BOX),
        ("max_boxes", max_boxes, "boxes", max_boxes * _STORED_BYTES + 2 * _ROUND * _BYTES_PER_BOX),
    ):
        if need > MEMORY_LIMIT_BYTES:
            raise InputError(
                name,
                n,
                unit,
                f"the search would need about {need / 1024**3:.3g} GiB, over the "
                f"{MEMORY_LIMIT_BYTES / 1024**3:.3g} GiB limit: use fewer",
            )


def _band(band: Any) -> tuple[float, float]:
    """``(w_lo, w_hi)`` in rad/s, finite, ``0 < w_lo < w_hi``."""
    if not isinstance(band, (tuple, list)) or len(band) != 2:
        raise InputError("band", band, "rad/s", "must be a pair (w_lo, w_hi)")
    w_lo, w_hi = (_gain(w, "band", "rad/s") for w in band)
    if not w_lo > 0:
        raise InputError("band", list(band), "rad/s", f"w_lo = {w_lo!r} rad/s must be > 0 (a frequency)")
    if not w_hi > w_lo:
        raise InputError("band", list(band), "rad/s", f"w_hi = {w_hi!r} rad/s must be > w_lo = {w_lo!r} rad/s")
    return w_lo, w_hi


def _crossover_range(tail: np.ndarray, t_lo: np.ndarray, t_hi: np.ndarray) -> tuple[float, float]:
    """rad/s enclosing the frequencies of the boxes: w cells as they are; a tail box
    ``v in [v_lo, v_hi]`` is ``w in [1/v_hi, 1/v_lo]``, each quotient stepped one float
    outward (a correctly rounded quotient is within half a float of the exact one)."""
    lows, highs = list(t_lo[~tail]), list(t_hi[~tail])
    for v_lo, v_hi in zip(t_lo[tail], t_hi[tail], strict=True):
        lows.append(math.nextafter(1.0 / v_hi, 0.0))
        highs.append(math.inf if v_lo == 0 else math.nextafter(1.0 / v_lo, math.inf))
    return min(lows), max(highs)
