"""The calibrated observer: Eq. 15 with parameters measured on the real part.

The nominal observer (:mod:`robustpiezo.physics.observer`) divides by the nominal
``dp0`` and subtracts the nominal drift ``ibias0 t``; the default tolerances make its gain
up to ~30 % wrong. In self-sensing practice both are *measured* on each part at the end
of the line. Here that procedure is modelled, generic over number kinds, with every value
taken from one parameter mapping ``p`` (names of :data:`robustpiezo.parameters.PARAMETERS`;
``p`` is the real part at calibration time):

1. **drift at rest** (Eq. 14 with ``Q = 0``: ``uo(t) = ibias t / C``): the integrator is
   reset and the output read after ``cal_rest_time`` (s) at rest; the measured slope is
   ``s0 = ibias/C + cal_rest_noise / cal_rest_time`` (V/s), ``cal_rest_noise`` (V) the
   error of the difference of the two readings.
2. **stroke** (Eqs. 12-14): right after a reset the tip is stepped to ``cal_stroke`` (m)
   and the output read at ``cal_stroke_time`` (s), with reading error
   ``cal_stroke_noise`` (V); a reference displacement sensor reads the stroke as
   ``cal_stroke + cal_ref_error`` (m). The charge gain is then chosen so that the observer
   returns the reference reading at that instant (Eq. 15 solved for its gain):
   ``g0 = k0(ts) (s0 ts - uo_meas) / y_ref``, ``k0(t) = tau0 / (tau0 - t)``.
3. **tau_p from the step** (optional, ``cal_tau_time > 0``): the stroke is held and the
   output read again ``cal_tau_time`` (s) after the first reading, with reading error
   ``cal_tau_noise`` (V). By Eq. 12 the held part ``h(t) = s0 t - uo(t)`` decays as
   ``1 - t/tau``, so two readings give ``tau0 = ts + D h1/(h1 - h2)``
   (:func:`calibrated_tau`; ``D = cal_tau_time``, ``t2 = ts + D``). With
   ``cal_tau_time = 0`` (the default) the observer assumes ``obs_tau``.
4. **operation**: the observer ``yhat(t) = k0(t) (s0 t - uo(t)) / g0`` (Eq. 15 divided
   through by ``C0``: ``ibias0 = C0 s0``, ``dp0 = C0 g0``, so ``C0`` cancels and need not
   be known), on the part whose PVDF has drifted since: ``d31s (1 + shift_d31s)``,
   ``s11s (1 + shift_s11s)`` (temperature, ageing), and whose op-amp bias current has
   changed by ``shift_ibias`` (A): the drift subtracted is the one measured in step 1.

``tau0`` (s) is the leakage time constant the observer assumes: ``obs_tau`` (the nominal
``Rp0 Cp0``) unless it is calibrated from the step (3.). The real circuit leaks by Eq. 12 (first order), the
observer's own model. The quantity the engines bound is :func:`calibrated_error`,
``yhat - y`` (m), a function of the part, the calibration errors, ``y``, ``t`` and the
tip force ``F``; :func:`calibrated_error_direct` is the same value computed step by step.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from robustpiezo.errors import SensorInsensitive
from robustpiezo.physics import actuation, circuit, observer, sensing
from robustpiezo.physics._checks import bounds, require_below, require_nonnegative, require_positive
from robustpiezo.physics.stack import Cantilever, Role, cantilever_from_parameters

__all__ = [
    "CalibratedObserver",
    "calibrate",
    "calibrated_error",
    "calibrated_error_direct",
    "calibrated_gain",
    "calibrated_tau",
    "calibrated_tau0",
    "observer_gain_factor",
    "operating_part",
    "rest_slope",
    "shift_gain",
    "stroke_reading",
    "tau_step_done",
    "tau_step_reading",
]


def rest_slope(p: Mapping[str, Any]) -> Any:
    """Measured at-rest output slope ``s0 = ibias/C + cal_rest_noise/cal_rest_time`` (V/s), Eq. 14 with ``Q = 0``."""
    require_positive("cal_rest_time", p["cal_rest_time"], "s")
    return circuit.drift_rate(p["C"], p["ibias"]) + p["cal_rest_noise"] / p["cal_rest_time"]


def stroke_reading(p: Mapping[str, Any]) -> Any:
    """Measured output (V) ``cal_stroke_time`` after a reset with the tip stepped to ``cal_stroke``.

    The real output of Eqs. 12-14 (:func:`observer.true_output`, no tip force) plus the
    reading error ``cal_stroke_noise`` (V).
    """
    require_positive("cal_stroke", p["cal_stroke"], "m")
    require_positive("cal_stroke_time", p["cal_stroke_time"], "s")
    return observer.true_output(p, p["cal_stroke"], p["cal_stroke_time"]) + p["cal_stroke_noise"]


def tau_step_done(p: Mapping[str, Any]) -> bool:
    """Whether the procedure calibrates ``tau_p`` from the step: ``cal_tau_time`` (s) > 0;
    exactly 0: not done (the observer assumes ``obs_tau``). A procedure switch, not a
    formula: refused unless every value of ``cal_tau_time`` is 0, or every one is > 0."""
    d = p.get("cal_tau_time", 0)
    require_nonnegative("cal_tau_time", d, "s")
    _, hi = bounds(d)
    if bool((hi == 0).all()):
        return False
    require_positive("cal_tau_time (either 0: no tau_p step, or > 0 for every value)", d, "s")
    return True


def tau_step_reading(p: Mapping[str, Any]) -> Any:
    """Measured output (V) ``cal_tau_time`` after the stroke reading, the stroke held: the
    real output of Eqs. 12-14 at ``t2 = cal_stroke_time + cal_tau_time`` plus ``cal_tau_noise`` (V)."""
    t2 = p["cal_stroke_time"] + p["cal_tau_time"]
    return observer.true_output(p, p["cal_stroke"], t2) + p["cal_tau_noise"]


def calibrated_tau(p: Mapping[str, Any], s0: Any, h1: Any) -> Any:
    """``tau0 = ts + D h1 / (h1 - h2)`` (s): Eq. 12 (``h(t) = A (1 - t/tau) + ...``) solved
    for ``tau`` from the held output ``h_i = s0 t_i - uo_meas(t_i)`` (V) at ``t1 = ts`` and
    ``t2 = ts + D``, ``D = cal_tau_time``; ``h1`` is the stroke reading's (:func:`calibrate`).
    Refuses a measured decay that does not give ``tau0 > ts`` (lost in the reading errors)."""
    ts, d = p["cal_stroke_time"], p["cal_tau_time"]
    h2 = s0 * (ts + d) - tau_step_reading(p)
    decay = d * h1 / (h1 - h2)
    require_positive("tau0 - cal_stroke_time (the decay measured over cal_tau_time)", decay, "s")
    return ts + decay


def observer_gain_factor(tau0: Any, t: Any) -> Any:
    """``k0(t) = tau0 / (tau0 - t)`` (dimensionless): the observer's first-order leakage correction (Eq. 15)."""
    require_positive("obs_tau", tau0, "s")
    require_nonnegative("t", t, "s")
    require_below("t", t, "obs_tau", tau0, "s")
    return tau0 / (tau0 - t)


@dataclass(frozen=True)
class CalibratedObserver:
    """Eq. 15 divided through by ``C0``: ``tau0`` (s), drift slope ``s0`` (V/s), charge gain ``g0`` (V/m).

    ``ibias0 = C0 s0`` (A) and ``dp0 = C0 g0`` (C/m) for any feedback capacitance ``C0``.
    Values may be of any number kind (intervals when the calibration errors are boxes).
    """

    tau0: Any
    s0: Any
    g0: Any

    def __post_init__(self) -> None:
        lo, hi = bounds(self.g0)
        if bool(((lo <= 0) & (hi >= 0)).any()) or bool((lo != lo).any()):
            raise SensorInsensitive(
                self.g0,
                detail="the calibrated charge gain g0 = dp0/C0 (V/m) contains 0: the calibration stroke "
                "does not move the output measurably above the reading errors",
            )

    def estimate(self, uo: Any, t: Any) -> Any:
        """``yhat(t) = k0(t) (s0 t - uo) / g0`` (m) from the output ``uo`` (V) at ``t`` (s) after the reset."""
        return observer_gain_factor(self.tau0, t) * (self.s0 * t - uo) / self.g0


def calibrate(p: Mapping[str, Any]) -> CalibratedObserver:
    """The observer that the calibration procedure (module docstring, steps 1-2) builds on the part ``p``.

    ``g0 = k0(ts) (s0 ts - uo_meas) / (cal_stroke + cal_ref_error)`` (V/m): Eq. 15 with
    ``yhat(ts) = y_ref`` solved for the gain. Refuses a reference reading that may be <= 0.
    """
    s0 = rest_slope(p)
    ts = p["cal_stroke_time"]
    y_ref = p["cal_stroke"] + p["cal_ref_error"]
    require_positive("cal_stroke + cal_ref_error (reference reading of the stroke)", y_ref, "m")
    h1 = s0 * ts - stroke_reading(p)
    tau0 = calibrated_tau(p, s0, h1) if tau_step_done(p) else p["obs_tau"]
    g0 = observer_gain_factor(tau0, ts) * h1 / y_ref
    return CalibratedObserver(tau0, s0, g0)


def operating_part(p: Mapping[str, Any]) -> dict[str, Any]:
    """The part in operation: ``p`` with ``d31s (1 + shift_d31s)``, ``s11s (1 + shift_s11s)``
    and the bias current ``ibias + shift_ibias`` (A; it was measured at rest, step 1)."""
    q = dict(p)
    q["d31s"] = p["d31s"] * (1 + p["shift_d31s"])
    q["s11s"] = p["s11s"] * (1 + p["shift_s11s"])
    q["ibias"] = p["ibias"] + p["shift_ibias"]
    return q


def calibrated_error_direct(p: Mapping[str, Any]) -> Any:
    """Calibrated observer error ``yhat - y`` (m) at ``y = p["y"]``, ``t = p["t"]``, ``F = p.get("F", 0)``,
    evaluated as the procedure runs: :func:`calibrate` of ``p``, then the observer reading
    the real output (Eqs. 12-14) of :func:`operating_part` of ``p``.

    The reference form: interval evaluation of it is wide (``C``, ``dp`` and ``y`` cancel
    only algebraically); :func:`calibrated_error` is the same value, rearranged.
    """
    obs = calibrate(p)
    uo = observer.true_output(operating_part(p), p["y"], p["t"], p.get("F", 0))
    return obs.estimate(uo, p["t"]) - p["y"]


def shift_gain(beam: Cantilever, shift_d31s: Any, shift_s11s: Any) -> Any:
    """``dp_op / dp_cal - 1`` (dimensionless) when the PVDF's ``d31s``, ``s11s`` change by
    the relative amounts ``shift_d31s``, ``shift_s11s`` (beam at calibration time).

    ``dp = 2 w (d31s/s11s) e_s / L`` (Eqs. 7-11) with the lever arm
    ``e_s = -sum_{k != s} E_k t_k (z_k - z_s) / sum_k E_k t_k`` (Eq. 5): the sensor's own
    modulus enters only the denominator, as the fraction ``phi = E_s t_s / sum_k E_k t_k``.
    So ``dp_op/dp_cal = (1 + shift_d31s)/(1 + shift_s11s (1 - phi))``, written here as
    ``(shift_d31s - a)/(1 + a)``, ``a = shift_s11s (1 - phi)``: no cancellation. One sensor layer.
    """
    stack = beam.stack
    (i,) = stack.index(Role.SENSOR)
    rel = stack.relative_moduli
    total = sum(r * layer.thickness for r, layer in zip(rel, stack.layers, strict=True))
    phi = rel[i] * stack.layers[i].thickness / total
    a = shift_s11s * (1 - phi)
    return (shift_d31s - a) / (1 + a)


def calibrated_error(p: Mapping[str, Any]) -> Any:
    """Calibrated observer error ``yhat - y`` (m) at ``y = p["y"]``, ``t = p["t"]``, ``F = p.get("F", 0)``.

    The value of :func:`calibrated_error_direct`, rearranged so that each uncertain input
    appears (nearly) once. With ``tau = Rp Cp``, ``tau0 = obs_tau``, ``ts = cal_stroke_time``,
    ``S = cal_stroke``, ``Dc = dp_cal/C`` (V/m), ``sigma = cal_rest_noise/cal_rest_time`` (V/s):

    - ``s0 t - uo(t) = sigma t + (dp_op/C)(1 - t/tau) (y - y_F/4)`` (Eqs. 12-14; the drift
      ``ibias t/C`` cancels; a tip force's deflection ``y_F`` is sensed with
      ``dp_F = 3/4 dp_u``, :data:`sensing.LOADINGS`);
    - ``g0 = k0(ts) Dc S (1 - ts/tau)(1 + eps)/(S + cal_ref_error)``,
      ``eps = (sigma ts - cal_stroke_noise)/(Dc S (1 - ts/tau))``;
    - ``yhat = G (y - y_F/4) + k0(t) sigma t / g0`` with the gain
      ``G = (1 + lam)(1 + r)(1 + cal_ref_error/S)/(1 + eps)``:
      ``1 + lam = k0(t)(1 - t/tau)/(k0(ts)(1 - ts/tau))``, i.e.
      ``lam = (tau - tau0)(t - ts)/((tau0 - t)(tau - ts))``, and ``r`` = :func:`shift_gain`.

    So ``e = y (G - 1) - G y_F/4 + k0(t) (sigma - shift_ibias/C) t / g0`` (a bias current
    that changed by ``shift_ibias`` since step 1 drifts at ``shift_ibias/C`` uncorrected).
    With zero calibration errors, no shift, ``F = 0`` and ``tau0 = tau`` it is exactly 0.

    With the ``tau_p`` step (``D = cal_tau_time > 0``), ``tau0`` is measured:
    ``h1 - h2 = (Dc S D/tau)(1 + eta)``, ``eta = (cal_tau_noise - cal_stroke_noise - sigma D) tau/(Dc S D)``,
    so ``tau0 - ts = (tau - ts)(1 + eps)/(1 + eta)`` and
    ``lam = (eta - eps)(t - ts)/((tau - t) + (tau - ts) eps - (t - ts) eta)``: zero with zero
    reading errors, whatever ``obs_tau`` is.
    """
    beam = cantilever_from_parameters(p)
    t, ts = p["t"], p["cal_stroke_time"]
    tau, tau0 = circuit.leakage_time_constant(p["Rp"], p["Cp"]), p["obs_tau"]
    require_positive("cal_stroke", p["cal_stroke"], "m")
    require_positive("cal_stroke_time", ts, "s")
    require_positive("cal_rest_time", p["cal_rest_time"], "s")
    require_positive("C", p["C"], "F")
    for name, x in (("t", t), ("cal_stroke_time", ts)):  # the first-order leakage and Eq. 15 hold below tau, tau0
        require_below(name, x, "Rp*Cp", tau, "s")
    stroke, ref_error = p["cal_stroke"], p["cal_ref_error"]
    require_positive("cal_stroke + cal_ref_error (reference reading of the stroke)", stroke + ref_error, "m")
    sigma = p["cal_rest_noise"] / p["cal_rest_time"]
    dc = sensing.dp_voltage(beam) / p["C"]
    held = dc * stroke * (1 - ts / tau)  # s0 ts - uo_meas without the reading errors (V)
    eps = (sigma * ts - p["cal_stroke_noise"]) / held
    bad_tau = None
    if tau_step_done(p):
        d = p["cal_tau_time"]
        require_below("cal_stroke_time + cal_tau_time", ts + d, "Rp*Cp", tau, "s")  # Eq. 12 holds below tau
        eta = (p["cal_tau_noise"] - p["cal_stroke_noise"] - sigma * d) * tau / (dc * stroke * d)
        # the measured decay must keep its sign: 1 + eta > 0 (else tau0 is undefined)
        bad_tau = _nonpositive_rows(1 + eta, "1 + eta (the decay over cal_tau_time relative to its reading errors)")
        tau0 = ts + (tau - ts) * (1 + eps) / (1 + eta)
        lam = (eta - eps) * (t - ts) / ((tau - t) + (tau - ts) * eps - (t - ts) * eta)
    else:
        lam = (tau - tau0) * (t - ts) / ((tau0 - t) * (tau - ts))
    k0 = observer_gain_factor(tau0, t)
    k0s = observer_gain_factor(tau0, ts)
    g0 = k0s * held * (1 + eps) / (stroke + ref_error)
    bad = _zero_gain_rows(g0)  # refuses a gain that may be 0 unless only some rows of a batch may be
    if bad_tau is not None:
        bad = bad_tau if bad is None else bad | bad_tau
    gain = (1 + lam) * (1 + shift_gain(beam, p["shift_d31s"], p["shift_s11s"])) * (1 + ref_error / stroke) / (1 + eps)
    force = p.get("F", 0)
    c = sensing.LOADINGS["tip_force"] / sensing.LOADINGS["voltage"] - 1  # dp_F/dp_u - 1 = -1/4 (exact)
    y_f = actuation.tip_force_deflection(cantilever_from_parameters(operating_part(p)), force)
    e = (
        p["y"] * (gain - 1)
        + c.numerator * gain * y_f / c.denominator
        + k0 * _uncorrected_drift(sigma, p) * t / g0
    )
    return e if bad is None else _whole_line_rows(e, bad)


def _step_terms(p: Mapping[str, Any]) -> tuple[Any, Any, Any, Any, Any]:
    """``(tau, ts, A, sigma, eps)`` of :func:`calibrated_error`: ``tau = Rp Cp`` (s), ``ts`` (s),
    ``A = Dc S = dp S / C`` (V), ``sigma`` (V/s), ``eps`` the stroke reading's relative error."""
    tau, ts = circuit.leakage_time_constant(p["Rp"], p["Cp"]), p["cal_stroke_time"]
    require_positive("cal_stroke", p["cal_stroke"], "m")
    require_positive("cal_stroke_time", ts, "s")
    require_positive("cal_rest_time", p["cal_rest_time"], "s")
    require_positive("C", p["C"], "F")
    require_below("cal_stroke_time", ts, "Rp*Cp", tau, "s")
    sigma = p["cal_rest_noise"] / p["cal_rest_time"]
    a = sensing.dp_voltage(cantilever_from_parameters(p)) / p["C"] * p["cal_stroke"]
    return tau, ts, a, sigma, (sigma * ts - p["cal_stroke_noise"]) / (a * (1 - ts / tau))


def _decay_error(p: Mapping[str, Any], tau: Any, a: Any, sigma: Any) -> Any:
    """``eta`` (dimensionless): the relative error of the decay the ``tau_p`` step measures,
    ``h1 - h2 = (A D/tau)(1 + eta)`` (:func:`calibrated_error`); refuses ``1 + eta <= 0``."""
    d = p["cal_tau_time"]
    require_below("cal_stroke_time + cal_tau_time", p["cal_stroke_time"] + d, "Rp*Cp", tau, "s")
    eta = (p["cal_tau_noise"] - p["cal_stroke_noise"] - sigma * d) * tau / (a * d)
    require_positive("1 + eta (the decay over cal_tau_time relative to its reading errors)", 1 + eta, "(dimensionless)")
    return eta


def calibrated_tau0(p: Mapping[str, Any]) -> Any:
    """The leakage time constant ``tau0`` (s) the calibrated observer uses: ``obs_tau``
    without the ``tau_p`` step; with it (``cal_tau_time > 0``) the measured one, rearranged
    as in :func:`calibrated_error`: ``ts + (tau - ts)(1 + eps)/(1 + eta)``, each reading
    error once (the step-by-step form is :func:`calibrated_tau`)."""
    if not tau_step_done(p):
        require_positive("obs_tau", p["obs_tau"], "s")
        return p["obs_tau"]
    tau, ts, a, sigma, eps = _step_terms(p)
    return ts + (tau - ts) * (1 + eps) / (1 + _decay_error(p, tau, a, sigma))


def calibrated_gain(p: Mapping[str, Any]) -> Any:
    """The calibrated charge gain ``g0 = k0(ts) A (1 - ts/tau)(1 + eps)/(S + cal_ref_error)``
    (V/m) of :func:`calibrate`, rearranged: ``k0(ts) = tau0/(tau0 - ts)`` is
    ``1 + ts (1 + eta)/((tau - ts)(1 + eps))`` with the ``tau_p`` step (``tau0`` measured),
    ``obs_tau/(obs_tau - ts)`` without. Refuses a gain that may be 0 (``SensorInsensitive``)."""
    tau, ts, a, sigma, eps = _step_terms(p)
    y_ref = p["cal_stroke"] + p["cal_ref_error"]
    require_positive("cal_stroke + cal_ref_error (reference reading of the stroke)", y_ref, "m")
    if tau_step_done(p):
        k0s = 1 + ts * (1 + _decay_error(p, tau, a, sigma)) / ((tau - ts) * (1 + eps))
    else:
        k0s = observer_gain_factor(p["obs_tau"], ts)
    g0 = k0s * a * (1 - ts / tau) * (1 + eps) / y_ref
    CalibratedObserver(p["obs_tau"], 0, g0)  # refuses a gain that may be 0
    return g0


def _zero_gain_rows(g0: Any) -> Any:
    """Rows of a batch whose calibrated gain ``g0`` may be 0, when some but not all may be.

    A scalar (or a whole batch) whose ``g0`` may be 0 is refused (:class:`CalibratedObserver`:
    ``SensorInsensitive``). In a batch of boxes (the paving engine evaluates thousands at
    once) one such box must not make every box undecidable: its rows are returned, and
    their enclosures are set to the whole line (:func:`_whole_line_rows`): undecided, never
    a claimed value where the observer is undefined.
    """
    lo, hi = bounds(g0)
    bad = (lo <= 0) & (hi >= 0) | np.isnan(lo) | np.isnan(hi)
    if bad.ndim != 1 or bad.size < 2 or not bad.any() or bad.all():
        CalibratedObserver(0, 0, g0)  # raises if any (here: every) value may be 0
        return None
    return bad


def _uncorrected_drift(sigma: Any, p: Mapping[str, Any]) -> Any:
    """``sigma - shift_ibias/C`` (V/s): the drift the observer does not subtract. An exact
    0 shift (the default) is skipped: ``sigma - 0/C`` is ``sigma`` exactly, and the
    engines evaluate this quantity on thousands of boxes."""
    shift = p["shift_ibias"]
    lo, hi = bounds(shift)
    if bool((lo == 0).all() and (hi == 0).all()):
        return sigma
    return sigma - shift / p["C"]


def _nonpositive_rows(v: Any, what: str) -> Any:
    """Rows of a batch where ``v`` may be <= 0, when some but not all may be (their
    enclosures then become the whole line, as for :func:`_zero_gain_rows`); a scalar or
    a whole batch where it may be is refused (``InputError`` naming ``what``)."""
    lo, hi = bounds(v)
    bad = (lo <= 0) | np.isnan(lo) | np.isnan(hi)
    if bad.ndim != 1 or bad.size < 2 or not bad.any() or bad.all():
        require_positive(what, v, "(dimensionless)")
        return None
    return bad


def _whole_line_rows(v: Any, bad: Any) -> Any:
    """``v`` with the rows ``bad`` (leading batch axis) replaced by ``[-inf, inf]`` (value and partials)."""
    from robustpiezo.autodiff import Dual
    from robustpiezo.intervals import Interval

    def put(x: Any) -> Any:
        lo, hi = (x.lo, x.hi) if isinstance(x, Interval) else (np.asarray(x, float), np.asarray(x, float))
        if lo.ndim == 0 or lo.shape[0] != bad.size:
            lo = np.broadcast_to(lo, (bad.size, *lo.shape[1:]) if lo.ndim else (bad.size,))
            hi = np.broadcast_to(hi, lo.shape)
        m = bad.reshape(bad.shape + (1,) * (lo.ndim - 1))
        return Interval._make(np.where(m, -np.inf, lo), np.where(m, np.inf, hi))

    return v.map_rows(put) if isinstance(v, Dual) else put(v)
