# ruff: noqa: N803 - physics symbols (Rp, Cp, C, Qp, F, D) keep their paper names
"""The displacement observer ``yhat(t)`` (Eq. 15), time explicit.

Inverting Eqs. 12-14 (first-order leakage) with the observer's own parameter values:

    yhat(t) = tau_p / (dp (tau_p - t)) * (ibias t - C uo(t)),   tau_p = Rp Cp      (m)

At ``t = 1 s`` this is the printed Eq. 15, ``Rp Cp / (dp (Rp Cp - 1)) (ibias - C uo)``.

The observer is built from *nominal* values (``Rp0, Cp0, ibias0, C0, dp0``), fixed
when it is designed; the real circuit and beam have other values (anywhere in their
tolerances). :func:`observer_error` evaluates ``yhat - y`` with the real parameters in
a mapping and the observer's nominal ones fixed: the quantity the robust analysis bounds.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from robustpiezo.physics import actuation, circuit, sensing
from robustpiezo.physics._checks import require_below, require_nonnegative, require_positive
from robustpiezo.physics.stack import Cantilever, cantilever_from_parameters

__all__ = ["Observer", "force_bias", "leak_excess", "leakage_gap", "observer_error", "observer_response", "true_output"]


@dataclass(frozen=True)
class Observer:
    """Eq. 15 with fixed nominal values: ``Rp`` (ohm), ``Cp`` (F), ``ibias`` (A), ``C`` (F), ``dp`` (C/m).

    Refuses ``dp = 0`` (or an enclosure containing 0) with
    :class:`~robustpiezo.errors.SensorInsensitive`: the gain ``1/dp`` would be unbounded.
    """

    Rp: Any
    Cp: Any
    ibias: Any
    C: Any
    dp: Any
    beam: Cantilever | None = None

    def __post_init__(self) -> None:
        require_positive("Rp0", self.Rp, "ohm")
        require_positive("Cp0", self.Cp, "F")
        require_positive("C0", self.C, "F")
        sensing.require_sensitive(self.dp, self.beam)

    @classmethod
    def from_parameters(cls, p: Mapping[str, Any], loading: str = "voltage") -> Observer:
        """The observer designed on the parameter set ``p`` (usually ``parameters.nominal()``).

        ``dp0`` is the model's ``dp`` for ``loading`` (``"voltage"``: free motion).
        """
        beam = cantilever_from_parameters(p)
        return cls(p["Rp"], p["Cp"], p["ibias"], p["C"], sensing.dp(beam, loading), beam)

    @property
    def tau(self) -> Any:
        """``tau_p0 = Rp0 Cp0`` (s)."""
        return self.Rp * self.Cp

    def estimate(self, uo: Any, t: Any) -> Any:
        """``yhat(t)`` (m) from the output voltage ``uo`` (V) at time ``t`` (s, ``0 <= t < tau_p0``), Eq. 15."""
        require_nonnegative("t", t, "s")
        require_below("t", t, "Rp0*Cp0", self.tau, "s")
        return self.tau / (self.dp * (self.tau - t)) * (self.ibias * t - self.C * uo)


def true_output(p: Mapping[str, Any], y: Any, t: Any, F: Any = 0, leakage: str = "first_order") -> Any:
    """The real ``uo(t)`` (V) when the tip is at ``y`` (m) at time ``t`` (s) with a tip force ``F`` (N).

    Parameters from ``p``. The force part of the deflection ``y_F = F L^3/(3D)`` is sensed
    with ``dp_F``, the rest (``y - y_F``, voltage-driven) with ``dp_u``:
    ``Qp = dp_u (y - y_F) + dp_F y_F``; then Eqs. 12-14 (``leakage`` as in
    :func:`circuit.output_voltage`).
    """
    beam = cantilever_from_parameters(p)
    y_f = actuation.tip_force_deflection(beam, F)
    qp = sensing.dp_voltage(beam) * (y - y_f) + sensing.dp_tip_force(beam) * y_f
    return circuit.output_voltage(qp, t, p["Rp"], p["Cp"], p["C"], p["ibias"], leakage)


def observer_error(p: Mapping[str, Any], observer: Observer, leakage: str = "first_order") -> Any:
    """Observer error ``e = yhat - y`` (m) at ``y = p["y"]``, ``t = p["t"]``, ``F = p["F"]``.

    The real system uses every value of ``p``; the observer uses its own fixed nominal
    values. With ``p`` equal to the observer's design point, ``F = 0`` and the first-order
    leakage the error is 0 (up to rounding); a tip force is misread by ``dp_F/dp_u - 1 = -25 %``.
    """
    uo = true_output(p, p["y"], p["t"], p.get("F", 0), leakage)
    return observer.estimate(uo, p["t"]) - p["y"]


def observer_response(p: Mapping[str, Any], observer: Observer, dq: Any) -> Any:
    """Change of ``yhat`` (m) at ``t = p["t"]`` for a change ``dq`` (C) of the charge reaching the amplifier.

    Eqs. 13-15: ``uo`` changes by ``-dq/C`` (real ``C``), and ``yhat`` by
    ``-k0 C0 duo = k0 (C0/C) dq`` with ``k0 = tau_p0/(dp0 (tau_p0 - t))`` (observer's values).
    """
    t = p["t"]
    return observer.tau / (observer.dp * (observer.tau - t)) * observer.C * dq / p["C"]


def force_bias(p: Mapping[str, Any], observer: Observer) -> Any:
    """``e(F) - e(0)`` (m): the misreading of the tip force ``F = p["F"]`` (N) at ``t = p["t"]``.

    ``e`` is affine in the sensed charge, so ``e(F) - e(0)`` is the observer's response to
    the charge ``(dp_F - dp_u) y_F (1 - t/tau_p)`` (Eq. 12), ``y_F = F L^3/(3D)``; it does
    not depend on ``y``. ``dp_F - dp_u = (c_F - c_u) (charge per curvature integral)/L``
    with the loading coefficients of :data:`sensing.LOADINGS`: one term, no cancellation.
    """
    beam = cantilever_from_parameters(p)
    dc = sensing.LOADINGS["tip_force"] - sensing.LOADINGS["voltage"]
    y_f = actuation.tip_force_deflection(beam, p["F"])
    ddp = dc.numerator * sensing.charge_per_curvature_integral(beam) / (dc.denominator * beam.length)
    return observer_response(p, observer, ddp * y_f * (1 - p["t"] / (p["Rp"] * p["Cp"])))


def leakage_gap(p: Mapping[str, Any], observer: Observer) -> Any:
    """``e_exact - e_first_order`` (m) at ``y = p["y"]``, ``t = p["t"]``: the first-order leakage model's error.

    For a charge ``Qp = dp_u y`` held since the reset the exact single pole leaves
    ``Qp exp(-x)``, Eq. 12 ``Qp (1 - x)``, ``x = t/(Rp Cp)``; the observer turns the
    difference ``Qp (exp(-x) - 1 + x)`` (``0 <= . <= Qp x^2/2``) into the gap.
    """
    beam = cantilever_from_parameters(p)
    x = p["t"] / (p["Rp"] * p["Cp"])
    qp = sensing.dp_voltage(beam) * p["y"]
    return observer_response(p, observer, qp * leak_excess(x))


def leak_excess(x: Any) -> Any:
    """``phi(x) = exp(-x) - (1 - x)`` (dimensionless), for ``x = t/tau_p >= 0``: a primitive
    enclosed per number kind (like ``numeric.exp``), not a formula.

    The naive interval evaluation of ``exp(-x) - 1 + x`` loses everything to the
    dependency on ``x`` (``[0, 4e-3]`` gives ``[-4e-3, 4e-3]`` around a true
    ``[0, 8e-6]``). On ``x >= 0``, ``phi`` and ``phi' = 1 - exp(-x)`` are both
    non-decreasing, so the exact ranges are their values at the end points; each end
    point is evaluated in interval arithmetic on a degenerate interval (only rounding
    widens it; ``exp(0) = 1`` is exact so ``phi(0) = 0``), and ``phi >= 0`` holds for
    every real ``x`` (convexity of ``exp``). Interval duals get the gradient rule
    ``phi'(x) x'`` with ``phi'`` enclosed the same way. Floats use ``expm1`` (accurate).
    Outside ``x >= 0``, and for the other kinds (pyinterval, the 50-digit reference of
    the test kit), the naive formula (sound, wide on wide intervals) is used.
    """
    import numpy as np

    from robustpiezo import numeric
    from robustpiezo.autodiff import Dual
    from robustpiezo.intervals import Interval

    if isinstance(x, Dual):
        return x.chain(leak_excess(x.value), _leak_slope(x.value))
    if isinstance(x, Interval):
        if not bool(np.all(x.lo >= 0)):
            return numeric.exp(-x) - 1 + x
        ends = [Interval._make(x.lo, x.lo), Interval._make(x.hi, x.hi)]
        lo, hi = (np.exp(-e) - 1 + e for e in ends)
        return Interval._make(np.maximum(lo.lo, 0.0), np.maximum(hi.hi, 0.0))
    if isinstance(x, (int, float, np.ndarray, np.floating)):
        return np.asarray(x) + np.expm1(-np.asarray(x)) if np.ndim(x) else float(x + np.expm1(-x))
    return numeric.exp(-x) - 1 + x  # other kinds (pyinterval, the 50-digit reference): sound, naive


def _leak_slope(x: Any) -> Any:
    """``phi'(x) = 1 - exp(-x)`` enclosed (non-decreasing: end points), or as floats."""
    import numpy as np

    from robustpiezo.intervals import Interval

    if isinstance(x, Interval):
        if not bool(np.all(x.lo >= 0)):
            return 1 - np.exp(-x)
        lo = 1 - np.exp(-Interval._make(x.lo, x.lo))
        hi = 1 - np.exp(-Interval._make(x.hi, x.hi))
        return Interval._make(np.maximum(lo.lo, 0.0), hi.hi)
    return -np.expm1(-np.asarray(x, dtype=float))
