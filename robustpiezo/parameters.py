"""The registry of model parameters: name, SI unit, nominal value, default tolerance.

Nominal values are decimal strings so that interval kinds can enclose them exactly
(``320e-12`` is not a binary float). Sources: the paper's Table 1 and Sec. 4.2
(``docs/REPRODUCTION.md``), and the suggested model defaults.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

__all__ = ["PARAMETERS", "PLAUSIBLE_RANGES", "PVDF_THICKNESSES", "Parameter", "check_names", "nominal"]


@dataclass(frozen=True)
class Parameter:
    """One named model input.

    ``nominal`` is an exact decimal string in SI units. ``tolerance`` is the default
    uncertainty: ``("rel", "0.10")`` for +-10 %, ``("abs", "2e-6")`` for +-2e-6 in the
    parameter's unit, or ``None`` when the parameter is known exactly by default.
    ``sign`` is +1 or -1 when the physics requires a strict sign, 0 otherwise.
    """

    name: str
    unit: str
    nominal: str
    description: str
    sign: int = 0
    tolerance: tuple[str, str] | None = None

    @property
    def nominal_float(self) -> float:
        return float(Fraction(self.nominal))


_P = Parameter
PARAMETERS: dict[str, Parameter] = {
    p.name: p
    for p in [
        # geometry (paper Sec. 4.2; tolerances: docs/MODEL.md section 8)
        _P("L", "m", "20e-3", "free length of the cantilever", +1, ("abs", "50e-6")),
        _P("w", "m", "2e-3", "width of the cantilever", +1, ("abs", "20e-6")),
        _P("hah", "m", "200e-6", "thickness of the upper PZT layer", +1, ("abs", "2e-6")),
        _P("hal", "m", "200e-6", "thickness of the lower PZT layer", +1, ("abs", "2e-6")),
        _P("hs", "m", "50e-6", "thickness of the PVDF sensing layer", +1, ("abs", "2e-6")),
        # materials (paper Table 1)
        _P("d31a", "m/V", "-320e-12", "transverse piezoelectric constant of PZT", -1, ("rel", "0.10")),
        _P("s11a", "m^2/N", "16e-12", "compliance of PZT", +1, ("rel", "0.05")),
        _P("rho_a", "kg/m^3", "7800", "density of PZT", +1),
        _P("d31s", "m/V", "20e-12", "transverse piezoelectric constant of PVDF", +1, ("rel", "0.10")),
        _P("s11s", "m^2/N", "3.65e-10", "compliance of PVDF", +1, ("rel", "0.10")),
        _P("rho_s", "kg/m^3", "1780", "density of PVDF", +1),
        # circuit (paper Sec. 4.2, from its ref. 30)
        _P("C", "F", "4.7e-12", "feedback capacitor of the charge amplifier", +1, ("rel", "0.05")),
        _P("Cp", "F", "8.2e-9", "equivalent capacitance of the PVDF layer", +1, ("rel", "0.10")),
        _P("Rp", "ohm", "437e9", "internal leakage resistance of the PVDF layer", +1, ("rel", "0.20")),
        _P("ibias", "A", "-1.7e-12", "bias current of the op-amp", 0, ("rel", "0.30")),
        _P("rail", "V", "15", "op-amp output rail (output must stay in [-rail, rail])", +1),
        _P("Rc", "ohm", "0", "series resistance of the sensor cable (paper Fig. 2-a)"),
        _P("Cc", "F", "0", "shunt capacitance of the sensor cable (paper Fig. 2-a)"),
        # dynamics (not given by the paper; a typical lightly damped PZT cantilever)
        _P("zeta", "1", "0.02", "damping ratio of the first bending mode", +1, ("rel", "0.50")),
        # inputs (drive, time, load, true displacement)
        _P("u", "V", "100", "drive voltage on both outer electrodes"),
        _P("t", "s", "1", "time since the integrator reset"),
        _P("F", "N", "0", "external tip force"),
        _P("y", "m", "0", "true tip displacement (observer analysis)"),
        _P("f", "Hz", "1", "drive frequency (sine drive of Sec. 4.2; frequency response)", +1),
        # calibration of the observer (robustpiezo.calibration; exact 0 errors unless a
        # Calibration declares their bounds): the procedure and its measurement errors
        _P("cal_stroke", "m", "100e-6", "true tip stroke of the calibration step", +1),
        _P("cal_stroke_time", "s", "0.01", "time after the reset at which the calibration stroke is read", +1),
        _P("cal_ref_error", "m", "0", "error of the reference sensor's reading of the calibration stroke"),
        _P("cal_stroke_noise", "V", "0", "error of the amplifier-output reading of the calibration stroke"),
        _P("cal_rest_time", "s", "10", "duration of the at-rest drift measurement", +1),
        _P("cal_rest_noise", "V", "0", "error of the output difference read over the at-rest measurement"),
        _P("cal_tau_time", "s", "0", "hold after the stroke reading for the tau_p step (0: tau_p not calibrated)"),
        _P("cal_tau_noise", "V", "0", "error of the amplifier-output reading at the end of the tau_p step"),
        _P("shift_d31s", "1", "0", "relative change of d31s since the calibration (temperature, ageing)"),
        _P("shift_s11s", "1", "0", "relative change of s11s since the calibration (temperature, ageing)"),
        _P("shift_ibias", "A", "0", "change of the op-amp bias current ibias since the calibration (temperature)"),
        _P("obs_tau", "s", "3583.4", "leakage time constant Rp0 Cp0 the observer assumes (437e9 ohm * 8.2e-9 F)", +1),
    ]
}

#: Plausible ranges (SI units) of values a user types: anything outside is almost surely
#: a unit mistake (150 for 150 um, 4.7 for 4.7 pF) and is refused where configurations
#: are read, and by every model quantity (``physics._checks.check_parameter_values``:
#: beyond them the formulas overflow to inf or NaN). Orders of magnitude beyond any
#: cantilever actuator, not design limits.
PLAUSIBLE_RANGES: dict[str, tuple[str, str]] = {
    "L": ("1e-5", "10"),
    "w": ("1e-6", "1"),
    "hah": ("1e-8", "1e-2"),
    "hal": ("1e-8", "1e-2"),
    "hs": ("1e-12", "1e-2"),  # down to the thin-sensor limit (hs -> 0: the parallel bimorph)
    "d31a": ("-1e-8", "-1e-13"),
    "s11a": ("1e-13", "1e-7"),
    "rho_a": ("100", "30000"),
    "d31s": ("1e-13", "1e-8"),
    "s11s": ("1e-13", "1e-7"),
    "rho_s": ("100", "30000"),
    "C": ("1e-15", "1e-3"),
    "Cp": ("1e-15", "1e-3"),
    "Rp": ("1e3", "1e18"),
    "ibias": ("-1e-6", "1e-6"),
    "rail": ("0.1", "1e4"),
    "Rc": ("0", "1e12"),
    "Cc": ("0", "1e-3"),
    "zeta": ("0", "1"),
    "u": ("-1e5", "1e5"),
    "t": ("0", "1e7"),
    "F": ("-1e3", "1e3"),
    "y": ("-1", "1"),
    "f": ("1e-6", "1e9"),
    "cal_stroke": ("1e-9", "1"),
    "cal_stroke_time": ("1e-6", "1e4"),
    "cal_ref_error": ("-1", "1"),
    "cal_stroke_noise": ("-1e3", "1e3"),
    "cal_rest_time": ("1e-6", "1e6"),
    "cal_rest_noise": ("-1e3", "1e3"),
    "cal_tau_time": ("0", "1e6"),
    "cal_tau_noise": ("-1e3", "1e3"),
    "shift_d31s": ("-0.9", "0.9"),
    "shift_s11s": ("-0.9", "0.9"),
    "shift_ibias": ("-1e-6", "1e-6"),
    "obs_tau": ("1e-6", "1e12"),
}

#: Commercial PVDF film thicknesses, a natural discrete design choice (m).
PVDF_THICKNESSES: tuple[str, ...] = ("9e-6", "28e-6", "52e-6", "110e-6")


def nominal(**overrides: Any) -> dict[str, Any]:
    """Nominal parameter set as floats (SI units), with optional overrides by name."""
    unknown = set(overrides) - set(PARAMETERS)
    if unknown:
        raise KeyError(f"unknown parameter(s) {sorted(unknown)}; known: {sorted(PARAMETERS)}")
    values: dict[str, Any] = {name: spec.nominal_float for name, spec in PARAMETERS.items()}
    values.update(overrides)
    return values


def check_names(p: Mapping[str, Any]) -> None:
    """Raise ``KeyError`` naming any key of ``p`` that is not a registered parameter."""
    unknown = set(p) - set(PARAMETERS)
    if unknown:
        raise KeyError(f"unknown parameter(s) {sorted(unknown)}; known: {sorted(PARAMETERS)}")
