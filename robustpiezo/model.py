"""The named model quantities: each a function of ONE parameter mapping.

``QUANTITIES[name].func(p)`` computes the quantity from a mapping ``p`` whose keys are
the names of :data:`robustpiezo.parameters.PARAMETERS` (geometry, materials, circuit
and the inputs ``u`` (V), ``t`` (s), ``F`` (N), ``y`` (m)) and whose values are all of
one kind: floats, numpy arrays (broadcast together), kernel ``Interval``s, pyinterval
``interval``s or AD numbers. The result has the kind of the inputs. This registry is
what the bound engine, the set-inversion engine and the CLI consume.

Every quantity uses the consistent model of ``docs/MODEL.md`` (paper equation numbers
in each description); sign conventions are those of :mod:`robustpiezo.physics.stack`
(``y > 0`` towards the upper PZT for ``u > 0``) and :mod:`robustpiezo.physics.sensing`.

The observer error
------------------
``"yhat_error"`` is ``yhat - y`` where the *real* system takes every value from ``p``
and the *observer* (Eq. 15) was designed once on fixed nominal floats
(``Rp0, Cp0, ibias0, C0, dp0``): by default :data:`OBSERVER_DESIGN`, the nominal
parameters with the asymmetric ``hal = 150 um`` (docs/MODEL.md; the symmetric paper
stack has ``dp = 0``, and no observer exists for it). Evaluate it on boxes around the
same design (``parameters.nominal(**OBSERVER_DESIGN)`` as the centre), or build the
quantity for another observer with :func:`make_yhat_error`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from robustpiezo import numeric, parameters
from robustpiezo.physics import actuation, calibration, circuit, dynamics, observer, sensing
from robustpiezo.physics._checks import check_parameter_values, require_nonnegative, require_positive
from robustpiezo.physics.stack import cantilever_from_parameters

__all__ = [
    "AFFINE_IN_DEFLECTION",
    "MODAL_FORMS",
    "OBSERVER_DESIGN",
    "QUANTITIES",
    "ModalForm",
    "Quantity",
    "default_observer",
    "evaluate",
    "make_force_bias",
    "make_leakage_gap",
    "make_yhat_error",
    "normalised_sine_response",
    "sine_form",
]


@dataclass(frozen=True)
class Quantity:
    """A named model output: ``func(p) -> X`` in ``unit`` (SI)."""

    name: str
    unit: str
    description: str
    func: Callable[[Mapping[str, Any]], Any]

    def __post_init__(self) -> None:
        object.__setattr__(self, "func", _checked(self.func))

    def __call__(self, p: Mapping[str, Any]) -> Any:
        return self.func(p)

    @property
    def unchecked(self) -> Callable[[Mapping[str, Any]], Any]:
        """``func`` without :func:`~robustpiezo.physics._checks.check_parameter_values`
        (a missing parameter is still named): for a caller that has checked a mapping
        whose values enclose every mapping it will pass (the checks hold on subsets: see
        :func:`robustpiezo.paving.problem.ModelQuantity.prechecked`)."""
        return self.func.unchecked  # type: ignore[attr-defined]


def _naming_missing(func: Callable[[Mapping[str, Any]], Any]) -> Callable[[Mapping[str, Any]], Any]:
    """``func`` with a ``KeyError`` for a missing parameter naming its unit and meaning."""

    def call(p: Mapping[str, Any]) -> Any:
        try:
            return func(p)
        except KeyError as exc:
            name = exc.args[0] if exc.args else None
            if isinstance(name, str) and name in parameters.PARAMETERS and name not in p:
                spec = parameters.PARAMETERS[name]
                raise KeyError(f"missing parameter {name!r} ({spec.unit}: {spec.description})") from None
            raise

    call.__doc__ = func.__doc__
    return call


def _checked(func: Callable[[Mapping[str, Any]], Any]) -> Callable[[Mapping[str, Any]], Any]:
    """``func`` preceded by the checks every quantity needs (types, finiteness, shapes,
    missing parameters named with their unit); ``.unchecked``: the same without the
    value checks."""
    if getattr(func, "_checked", False):
        return func
    unchecked = _naming_missing(func)

    def checked(p: Mapping[str, Any]) -> Any:
        check_parameter_values(p)
        return unchecked(p)

    checked._checked = True  # type: ignore[attr-defined]
    checked.unchecked = unchecked  # type: ignore[attr-defined]
    checked.__doc__ = func.__doc__
    return checked


#: The observer design point of ``"yhat_error"``: the nominal parameters with these overrides.
OBSERVER_DESIGN: dict[str, float] = {"hal": 150e-6}


def _beam(p: Mapping[str, Any]) -> Any:
    return cantilever_from_parameters(p)


def _y(p: Mapping[str, Any]) -> Any:
    return actuation.tip_deflection(_beam(p), p["u"])


def _qp(p: Mapping[str, Any]) -> Any:
    return sensing.charge(_beam(p), p["u"], p["F"])


def _leaked(p: Mapping[str, Any]) -> Any:
    return circuit.leaked_charge_first_order(_qp(p), p["t"], p["Rp"], p["Cp"])


def _uo(p: Mapping[str, Any]) -> Any:
    return circuit.amplifier_output(_leaked(p), p["t"], p["C"], p["ibias"])


def _observer_gain(p: Mapping[str, Any]) -> Any:
    beam = _beam(p)
    dp = sensing.dp_voltage(beam)
    sensing.require_sensitive(dp, beam, p)
    return 1 / dp


def make_yhat_error(obs: observer.Observer, leakage: str = "first_order") -> Quantity:
    """The quantity ``yhat - y`` (m) for the observer ``obs`` (fixed nominal values).

    ``leakage`` is the real circuit's leakage law: ``"first_order"`` (Eq. 12, the
    observer's own model) or ``"exact"`` (single pole: the model error of Eq. 12 shows).
    """
    return Quantity(
        "yhat_error",
        "m",
        f"observer error yhat - y at y = p['y'], t = p['t'], F = p['F'] (Eq. 15; observer "
        f"dp0 = {obs.dp!r} C/m, real leakage {leakage})",
        lambda p: observer.observer_error(p, obs, leakage),
    )


def make_force_bias(obs: observer.Observer) -> Quantity:
    """The quantity ``e(F) - e(0)`` (m): the misreading of the tip force ``p['F']`` by the
    observer ``obs`` at ``t = p['t']`` (:func:`robustpiezo.physics.observer.force_bias`)."""
    return Quantity(
        "force_bias",
        "m",
        f"observer error due to the tip force F = p['F'] at t = p['t'] (Eqs. 12-15; observer dp0 = {obs.dp!r} C/m)",
        lambda p: observer.force_bias(p, obs),
    )


def make_leakage_gap(obs: observer.Observer) -> Quantity:
    """The quantity ``e_exact - e_first_order`` (m) of the observer ``obs`` at ``y = p['y']``,
    ``t = p['t']`` (:func:`robustpiezo.physics.observer.leakage_gap`)."""
    return Quantity(
        "leakage_gap",
        "m",
        f"observer error of the first-order leakage model (Eq. 12 vs the exact pole; observer dp0 = {obs.dp!r} C/m)",
        lambda p: observer.leakage_gap(p, obs),
    )


def default_observer() -> observer.Observer:
    """The observer designed on ``parameters.nominal(**OBSERVER_DESIGN)``."""
    return observer.Observer.from_parameters(parameters.nominal(**OBSERVER_DESIGN))


_DEFAULT_OBSERVER = default_observer()

_Q = Quantity
QUANTITIES: dict[str, Quantity] = {
    q.name: q
    for q in [
        _Q("zb", "m", "neutral axis height above the bottom face (Eq. 5)", lambda p: _beam(p).stack.neutral_axis()),
        _Q("D", "N m^2", "flexural rigidity (Eqs. 3-4)", lambda p: _beam(p).rigidity()),
        _Q(
            "m",
            "N m/V",
            "bending moment per volt (consistent form of Eq. 2)",
            lambda p: actuation.moment_per_volt(_beam(p)),
        ),
        _Q("K", "m/V", "static gain y/u = m L^2/(2D) (Eq. 1 as corrected)", lambda p: actuation.static_gain(_beam(p))),
        _Q("y", "m", "free tip deflection at u = p['u'] (Eq. 1 as corrected)", _y),
        _Q(
            "slope",
            "rad",
            "free tip slope m L u/D at u = p['u'] (the printed Eq. 1)",
            lambda p: actuation.tip_slope(_beam(p), p["u"]),
        ),
        _Q("F_b", "N", "blocking force 3 D y/L^3 at u = p['u']", lambda p: actuation.blocking_force(_beam(p), p["u"])),
        _Q(
            "mu",
            "kg/m",
            "mass per length w (rho_a hah + rho_s hs + rho_a hal)",
            lambda p: actuation.mass_per_length(_beam(p)),
        ),
        _Q(
            "f_r",
            "Hz",
            "first resonance lambda1^2/(2 pi L^2) sqrt(D/mu) (Eq. 6, lambda1 enclosed)",
            lambda p: actuation.first_resonance(_beam(p)),
        ),
        _Q(
            "E_h",
            "V/m",
            "field along the poling in the upper PZT, u/hah (< 0 opposes the poling)",
            lambda p: p["u"] / p["hah"],
        ),
        _Q(
            "E_l",
            "V/m",
            "field along the poling in the lower PZT, -u/hal (compare with ~-1e6 V/m coercive)",
            lambda p: -p["u"] / p["hal"],
        ),
        _Q(
            "e_s",
            "m",
            "signed lever arm zs - zb of the PVDF mid-plane about the neutral axis",
            lambda p: _beam(p).stack.offset_from_neutral_axis(1),
        ),
        _Q(
            "dp",
            "C/m",
            "displacement-to-charge coefficient, voltage-driven (uniform curvature)",
            lambda p: sensing.dp_voltage(_beam(p)),
        ),
        _Q(
            "dp_F",
            "C/m",
            "displacement-to-charge coefficient under a tip force",
            lambda p: sensing.dp_tip_force(_beam(p)),
        ),
        _Q(
            "dp_q",
            "C/m",
            "displacement-to-charge coefficient under a uniform pressure (Eqs. 7-11 assumption)",
            lambda p: sensing.dp_pressure(_beam(p)),
        ),
        _Q("observer_gain", "m/C", "1/dp (voltage-driven); SensorInsensitive if dp contains 0", _observer_gain),
        _Q("Qp", "C", "PVDF charge dp_u y_u + dp_F y_F at u = p['u'], F = p['F']", _qp),
        _Q("tau_p", "s", "leakage time constant Rp Cp", lambda p: circuit.leakage_time_constant(p["Rp"], p["Cp"])),
        _Q("Q", "C", "charge reaching the amplifier at t = p['t'], first-order leakage (Eq. 12)", _leaked),
        _Q("uo", "V", "charge amplifier output at u = p['u'], t = p['t'] (Eqs. 12-14)", _uo),
        _Q(
            "rail_margin",
            "V",
            "rail - |uo|: > 0 while the output stays inside the rails",
            lambda p: circuit.rail_margin(_uo(p), p["rail"]),
        ),
        _Q(
            "drift",
            "V/s",
            "output drift ibias/C from the bias current",
            lambda p: circuit.drift_rate(p["C"], p["ibias"]),
        ),
        _Q(
            "tau_c",
            "s",
            "cable charge-transfer time constant Rc (Cp + Cc)",
            lambda p: circuit.cable_time_constant(p["Rc"], p["Cp"], p["Cc"]),
        ),
        make_yhat_error(_DEFAULT_OBSERVER),
        make_force_bias(_DEFAULT_OBSERVER),
        make_leakage_gap(_DEFAULT_OBSERVER),
        _Q(
            "yhat_error_exact",
            "m",
            "observer error yhat - y when the real leakage is the exact single pole (observer assumes Eq. 12)",
            lambda p: observer.observer_error(p, _DEFAULT_OBSERVER, "exact"),
        ),
        _Q(
            "yhat_error_calibrated",
            "m",
            "observer error yhat - y of the observer calibrated on the part itself (drift at rest, a "
            "reference stroke; Eqs. 12-15), with calibration errors cal_* and material shifts shift_*",
            calibration.calibrated_error,
        ),
        _Q(
            "cal_s0",
            "V/s",
            "drift slope s0 the calibration measures at rest (Eq. 14 with Q = 0, plus the reading error)",
            calibration.rest_slope,
        ),
        _Q(
            "cal_g0",
            "V/m",
            "charge gain g0 = dp0/C0 the calibration stroke gives (Eq. 15 solved for the gain)",
            calibration.calibrated_gain,
        ),
        _Q(
            "cal_tau0",
            "s",
            "leakage time constant tau0 the calibrated observer uses: obs_tau, or measured by the tau_p step (Eq. 12)",
            calibration.calibrated_tau0,
        ),
    ]
}


# ---- dynamics (physics/dynamics.py): the first mode K wr^2/(s^2 + 2 zeta wr s + wr^2) ----
def _modal(p: Mapping[str, Any]) -> tuple[Any, Any, Any]:
    """``(K, wr, zeta)``: static gain (m/V, Eq. 1), ``wr = 2 pi f_r`` (rad/s, Eq. 6), damping."""
    beam = _beam(p)
    return actuation.static_gain(beam), dynamics.natural_angular_frequency(beam), p["zeta"]


def _omega_r(p: Mapping[str, Any]) -> Any:
    return dynamics.natural_angular_frequency(_beam(p))


def _y_sine(p: Mapping[str, Any]) -> Any:
    return dynamics.sine_response(*_modal(p), p["u"], p["f"], p["t"])


# ---- the sine drive's circuit quantities, affine in the tip deflection ----
# The charge Qp = dp_u (y - y_F) + dp_F y_F (Eqs. 7-11) is affine in y, Eq. 12 scales it
# by 1 - t/tau_p, Eqs. 13-14 make uo affine in the charge and Eq. 15 makes yhat affine in
# uo: q(p) = y dq/dy + q|_{y=0} for q = uo and e = yhat - y, the slope and the value at
# rest functions of the parameters and t only. Under the sine drive y = K u eta with eta
# the normalised response (physics.dynamics.normalised_sine_response). The quantities are written in
# that form, q = u eta (K dq/dy) + q|_{y=0}: the same value (tests/test_model.py checks
# it against the composition yhat(uo(y_sine)) - y_sine at 50 digits), each parameter
# entering through one gain, so that interval evaluations lose little to dependency
# (the tubes of robustpiezo.dynamics and their re-proof by robustpiezo verify).
#: The normalised sine response ``y_sine/(K U)``: a formula of the oscillator, so it lives in
#: :mod:`robustpiezo.physics.dynamics`; the name stays public here (``sine_form``'s ``eta``).
normalised_sine_response = dynamics.normalised_sine_response


def _charge_slope(p: Mapping[str, Any], beam: Any) -> Any:
    """``dQ/dy`` (C/m): charge reaching the amplifier per metre of voltage-driven tip
    deflection, ``dp_u`` (Eqs. 7-11) leaked by Eq. 12 (first order) at ``t = p["t"]`` (s)."""
    return circuit.leaked_charge_first_order(sensing.dp_voltage(beam), p["t"], p["Rp"], p["Cp"])


def _uo_slope(p: Mapping[str, Any], beam: Any) -> Any:
    """``duo/dy`` (V/m): Eqs. 13-14 give ``uo = (ibias t - Q)/C``, so ``duo/dQ = -1/C``."""
    return -_charge_slope(p, beam) / p["C"]


def _yhat_error_slope(p: Mapping[str, Any], beam: Any) -> Any:
    """``de/dy`` (dimensionless): the observer's response to the charge (Eq. 15) minus 1."""
    return observer.observer_response(p, _DEFAULT_OBSERVER, _charge_slope(p, beam)) - 1


def _uo_at_rest(p: Mapping[str, Any]) -> Any:
    """``uo`` (V) at ``y = 0``: the bias drift and the tip force's charge (Eqs. 12-14)."""
    return observer.true_output(p, 0, p["t"], p.get("F", 0))


def _yhat_error_at_rest(p: Mapping[str, Any]) -> Any:
    """``e`` (m) at ``y = 0``: what the default observer reads from the drift and the tip force."""
    return observer.observer_error({**p, "y": 0}, _DEFAULT_OBSERVER)


#: The sine drive's quantities affine in the tip deflection: ``name -> (dq/dy (p, beam), q|_{y=0} (p))``.
AFFINE_IN_DEFLECTION: dict[str, tuple[Callable[[Mapping[str, Any], Any], Any], Callable[[Mapping[str, Any]], Any]]] = {
    "uo_sine": (_uo_slope, _uo_at_rest),
    "yhat_error_sine": (_yhat_error_slope, _yhat_error_at_rest),
}


def sine_form(name: str, p: Mapping[str, Any], eta: Any) -> Any:
    """``u eta (K dq/dy) + q|_{y=0}`` (the unit of ``name``, a key of
    :data:`AFFINE_IN_DEFLECTION`): the quantity ``name`` at ``p`` when ``eta`` is the
    normalised sine response ``y_sine/(K u)`` of ``p`` (any value of ``eta``: the form
    is affine in it)."""
    slope, at_rest = AFFINE_IN_DEFLECTION[name]
    beam = _beam(p)
    return p["u"] * eta * (actuation.static_gain(beam) * slope(p, beam)) + at_rest(p)


def _sine_quantity(name: str) -> Callable[[Mapping[str, Any]], Any]:
    def quantity(p: Mapping[str, Any]) -> Any:
        # the refusals of sine_response, in its order (f first, then t)
        require_positive("f", p["f"], "Hz")
        require_nonnegative("t", p["t"], "s")
        wr = _omega_r(p)
        w = 2 * numeric.constant("pi", p["f"], wr) * p["f"]
        return sine_form(name, p, dynamics.normalised_sine_response(w * p["t"], w / wr, p["zeta"], wr * p["t"]))

    return quantity


_uo_sine = _sine_quantity("uo_sine")
_yhat_error_sine = _sine_quantity("yhat_error_sine")


def _omega(p: Mapping[str, Any]) -> Any:
    return 2 * numeric.constant("pi", p["f"]) * p["f"]


def _hz(omega: Any) -> Any:
    return omega / (2 * numeric.constant("pi", omega))


@dataclass(frozen=True)
class ModalForm:
    """A first-mode quantity as a function of its modal values: ``func(k, wr, p)`` with
    ``k`` the static gain ``K`` (m/V, Eq. 1), ``wr`` the natural angular frequency (rad/s, Eq.
    6) and ``p`` supplying only the parameters in ``reads``. The quantity of the same name
    is ``func(K(p), wr(p), p)``, so that an enclosure of ``func`` over enclosures of
    ``K`` and ``wr`` (the dynamics tubes' reduced boxes) encloses the quantity."""

    reads: tuple[str, ...]
    func: Callable[[Any, Any, Mapping[str, Any]], Any]


#: The dynamic quantities that depend on the material and geometry only through ``(K, wr)``.
MODAL_FORMS: dict[str, ModalForm] = {
    "y_step": ModalForm(("zeta", "u", "t"), lambda k, wr, p: dynamics.step_response(k, wr, p["zeta"], p["u"], p["t"])),
    "G_mag": ModalForm(("zeta", "f"), lambda k, wr, p: dynamics.magnitude(k, wr, p["zeta"], _omega(p))),
    "G_db": ModalForm(("zeta", "f"), lambda k, wr, p: dynamics.gain_db(k, wr, p["zeta"], _omega(p))),
    "G_phase": ModalForm(("zeta", "f"), lambda k, wr, p: dynamics.phase(wr, p["zeta"], _omega(p))),
}


def _modal_form(name: str) -> Callable[[Mapping[str, Any]], Any]:
    form = MODAL_FORMS[name].func

    def quantity(p: Mapping[str, Any]) -> Any:
        beam = _beam(p)
        return form(actuation.static_gain(beam), dynamics.natural_angular_frequency(beam), p)

    return quantity


def _gain_times_wr(power: int) -> Callable[[Mapping[str, Any]], Any]:
    def quantity(p: Mapping[str, Any]) -> Any:
        beam = _beam(p)
        # one expression: the engine sees the shared L and thicknesses of K and wr
        return actuation.static_gain(beam) * dynamics.natural_angular_frequency(beam) ** power

    return quantity


DYNAMIC_QUANTITIES: list[Quantity] = [
    _Q("omega_r", "rad/s", "first-mode natural angular frequency 2 pi f_r (Eq. 6)", lambda p: _omega_r(p)),
    _Q("K_omega_r", "m/(V s)", "K omega_r: static gain times the natural angular frequency", _gain_times_wr(1)),
    _Q("K_omega_r2", "m/(V s^2)", "K omega_r^2: the high-frequency gain of the first mode", _gain_times_wr(2)),
    _Q(
        "f_d",
        "Hz",
        "damped frequency f_r sqrt(1 - zeta^2) (zeta < 1)",
        lambda p: _hz(dynamics.damped_angular_frequency(_modal(p)[1], p["zeta"])),
    ),
    _Q(
        "t_s",
        "s",
        "2 % settling time ln(50)/(zeta wr) of the free-response envelope",
        lambda p: dynamics.settling_time(_modal(p)[1], p["zeta"]),
    ),
    _Q(
        "y_step",
        "m",
        "tip deflection at t = p['t'] after a step of p['u'] V at t = 0 from rest (first mode)",
        _modal_form("y_step"),
    ),
    _Q(
        "y_sine",
        "m",
        "tip deflection at t = p['t'] under u = p['u'] sin(2 pi p['f'] t) from rest (Sec. 4.2: 100 V, 1 Hz)",
        _y_sine,
    ),
    _Q(
        "uo_sine",
        "V",
        "amplifier output at t = p['t'] under the sine drive (Qp of y_sine, Eq. 12 first-order leakage, Eqs. 13-14)",
        _uo_sine,
    ),
    _Q(
        "yhat_error_sine",
        "m",
        "observer error yhat - y at t = p['t'] under the sine drive (default observer, Eq. 15)",
        _yhat_error_sine,
    ),
    _Q(
        "G_mag",
        "m/V",
        "|G(j 2 pi f)| at f = p['f'] (first mode)",
        _modal_form("G_mag"),
    ),
    _Q(
        "G_db",
        "dB",
        "20 log10(|G(j 2 pi f)| / (1 um/V)) at f = p['f']",
        _modal_form("G_db"),
    ),
    _Q(
        "G_phase",
        "rad",
        "phase of G(j 2 pi f) at f = p['f'], in (-pi, 0)",
        _modal_form("G_phase"),
    ),
    _Q(
        "f_peak",
        "Hz",
        "frequency of the resonance peak f_r sqrt(1 - 2 zeta^2)",
        lambda p: _hz(dynamics.peak_angular_frequency(_modal(p)[1], p["zeta"])),
    ),
    _Q(
        "G_peak",
        "m/V",
        "resonance peak max |G| = K/(2 zeta sqrt(1 - zeta^2))",
        lambda p: actuation.static_gain(_beam(p)) * dynamics.peak_magnification(p["zeta"]),
    ),
    _Q(
        "f_bw",
        "Hz",
        "-3 dB bandwidth (|G| = K/sqrt 2)",
        lambda p: _hz(dynamics.bandwidth_angular_frequency(_modal(p)[1], p["zeta"])),
    ),
]
QUANTITIES.update({q.name: q for q in DYNAMIC_QUANTITIES})


def evaluate(name: str, p: Mapping[str, Any]) -> Any:
    """``QUANTITIES[name].func(p)``, with a ``KeyError`` listing the known names."""
    try:
        q = QUANTITIES[name]
    except KeyError:
        raise KeyError(f"unknown quantity {name!r}; known: {sorted(QUANTITIES)}") from None
    return q.func(p)
