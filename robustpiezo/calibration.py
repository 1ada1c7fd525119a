"""Calibrated observers, the error budget and the reset schedule (SI units throughout).

- :class:`Calibration` - the calibration procedure of each part as data (the
  ``[calibration]`` TOML table): stroke, read times and the bounds of the measurement
  errors, plus the material shift allowed since the calibration. The physics is
  :mod:`robustpiezo.physics.calibration` (the quantity ``yhat_error_calibrated`` of
  :data:`robustpiezo.model.QUANTITIES`).
- :class:`CalibratedAnalysis` - :class:`~robustpiezo.observer_error.ObserverAnalysis`
  for the calibrated observer: the box is the part's tolerance box plus the calibration
  errors; ``error``, ``envelope`` and ``horizon`` bound ``yhat_error_calibrated``.
- :func:`error_budget` - for either observer, the guaranteed error bound and the share of
  its width due to each uncertain input (the bound engine's ``drivers``).
- :func:`reset_schedule` - the integrator's reset period as a design variable: the
  longest period for which ``|yhat - y| <= spec`` is guaranteed (the lower bound of the
  horizon ``T*``), per observer and spec.
- :func:`run_calibrated` - ``robustpiezo observer --calibration FILE|default``.

Embedded defaults (:class:`Calibration`; *illustrative*, to be replaced by the numbers of
your bench; each is a bound on an error, not its standard deviation):

- ``stroke = 100 um``, read ``stroke_time = 10 ms`` after the reset: about a third of the
  observer's full scale (``ymax = 300 um``), a step the PZT makes at ~37 V.
- ``ref_error = 0.1 um``: capacitive displacement sensors are specified by their
  non-linearity, typically +-0.1 % of the measuring range (a 100 um range here); a laser
  interferometer would be 100x better.
- ``stroke_noise = 1 mV``, ``rest_noise = 1 mV``: a bound on the charge amplifier's
  output error on one reading (noise, offset steps, ADC quantisation of a 16-bit
  converter on +-15 V is 0.46 mV); the stroke gives ~6.6 V, so 1 mV is 1.5e-4 of it.
- ``rest_time = 10 s``: the at-rest drift (ibias/C ~ -0.36 V/s nominal) read over 10 s.
- ``shift_d31s = shift_s11s = 2 %``: the PVDF's properties change reversibly with
  temperature (piezo film manufacturers publish the temperature curves of ``d33`` and
  ``g31``) and with ageing; 2 % stands for a few kelvin between the calibration and use.
- ``tau_time = 0``: the optional ``tau_p`` step is not done (the observer assumes the
  nominal ``Rp0 Cp0``). Holding the stroke ``tau_time = 100 s`` with ``tau_noise = 1 mV``
  (the default reading error, used only then) measures ``Rp Cp`` of each part to a few
  per cent and about doubles the guaranteed reset period (README); it costs 100 s of
  line time per part, which is why it is off by default.
- ``shift_ibias = 0``: the bias current at use equals the one measured at rest. It is
  not: an FET-input op-amp's bias current roughly doubles every 10 K, so a few kelvin
  between calibration and use change the nominal -1.7 pA by a few tenths of a pA, an
  uncorrected drift of ``shift_ibias/C`` (V/s) that the observer integrates. The default
  leaves it out so the other defaults stand alone; declare your bound (A) to include it.
"""

from __future__ import annotations

import argparse
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from . import inputs
from .bounds import Enclosure, bound
from .errors import InputError
from .formatting import format_enclosure, format_lower, format_number, format_upper
from .inputs import read_toml_file
from .intervals import Interval, interval
from .observer_error import Horizon, ObserverAnalysis, ObserverSettings, print_outputs
from .parameters import PARAMETERS
from .uncertainty import ToleranceSet, Uncertain, exact_number

__all__ = [
    "BudgetRow",
    "CalibratedAnalysis",
    "CalibratedEnvelope",
    "Calibration",
    "ErrorBudget",
    "ResetPeriod",
    "calibrated_claims",
    "calibrated_coverage",
    "error_budget",
    "reset_schedule",
    "run_calibrated",
    "schedule_table",
]

#: Calibration field -> (parameter of the model, SI unit, role). ``"value"``: the
#: parameter is exactly this (> 0); ``"bound"``: the parameter is in ``[-b, b]`` (b >= 0);
#: ``"switch"``: exactly this, >= 0, where 0 means that step is not done (``tau_time``).
FIELDS: dict[str, tuple[str, str, str]] = {
    "stroke": ("cal_stroke", "m", "value"),
    "stroke_time": ("cal_stroke_time", "s", "value"),
    "ref_error": ("cal_ref_error", "m", "bound"),
    "stroke_noise": ("cal_stroke_noise", "V", "bound"),
    "rest_time": ("cal_rest_time", "s", "value"),
    "rest_noise": ("cal_rest_noise", "V", "bound"),
    "tau_time": ("cal_tau_time", "s", "switch"),
    "tau_noise": ("cal_tau_noise", "V", "bound"),
    "shift_d31s": ("shift_d31s", "1", "bound"),
    "shift_s11s": ("shift_s11s", "1", "bound"),
    "shift_ibias": ("shift_ibias", "A", "bound"),
}


@dataclass(frozen=True)
class Calibration:
    """How each part is calibrated, and how well (exact rationals, SI units).

    ``stroke`` (m, > 0): the calibration step of the tip; ``stroke_time`` (s, > 0): when
    after the reset the output is read; ``ref_error`` (m, >= 0, < ``stroke``): bound on the
    reference sensor's error on the stroke; ``stroke_noise`` (V, >= 0): bound on the output
    reading error; ``rest_time`` (s, > 0): duration of the at-rest drift measurement;
    ``rest_noise`` (V, >= 0): bound on the error of the output difference over it;
    ``shift_d31s``, ``shift_s11s`` (dimensionless, >= 0): bounds on the relative change of
    the PVDF's ``d31s`` and ``s11s`` since the calibration; ``tau_time`` (s, >= 0): how long
    the stroke is held after its reading to calibrate ``tau_p = Rp Cp`` from the decay
    (0, the default: not done, the observer assumes the nominal ``Rp0 Cp0``);
    ``tau_noise`` (V, >= 0): bound on the error of the reading at its end (used only when
    ``tau_time > 0``); ``shift_ibias`` (A, >= 0): bound on the change of the op-amp's bias
    current since the at-rest measurement (temperature; default 0). Defaults: module docstring.
    """

    stroke: Fraction = Fraction(100, 10**6)
    stroke_time: Fraction = Fraction(1, 100)
    ref_error: Fraction = Fraction(1, 10**7)
    stroke_noise: Fraction = Fraction(1, 1000)
    rest_time: Fraction = Fraction(10)
    rest_noise: Fraction = Fraction(1, 1000)
    shift_d31s: Fraction = Fraction(2, 100)
    shift_s11s: Fraction = Fraction(2, 100)
    tau_time: Fraction = Fraction(0)
    tau_noise: Fraction | None = None  # 1 mV with the tau_p step, 0 without (no reading is taken)
    shift_ibias: Fraction = Fraction(0)

    def __post_init__(self) -> None:
        step = exact_number(self.tau_time, "calibration.tau_time", unit="s") > 0
        if self.tau_noise is None:
            object.__setattr__(self, "tau_noise", Fraction(1, 1000) if step else Fraction(0))
        elif not step and exact_number(self.tau_noise, "calibration.tau_noise", unit="V") != 0:
            raise InputError(  # nothing silently ignored
                "calibration.tau_noise", self.tau_noise, "V", "is the reading error of the tau_p step: set tau_time > 0"
            )
        for key, (_, unit, role) in FIELDS.items():
            v = exact_number(getattr(self, key), f"calibration.{key}", unit=_unit_text(unit))
            object.__setattr__(self, key, v)
            if role == "value" and v <= 0:
                raise InputError(f"calibration.{key}", float(v), _unit_text(unit), "must be > 0")
            if role == "bound" and v < 0:
                raise InputError(f"calibration.{key}", float(v), _unit_text(unit), "an error bound must be >= 0")
            if role == "switch" and v < 0:
                raise InputError(f"calibration.{key}", float(v), _unit_text(unit), "must be >= 0 (0: step not done)")
            # the field's own plausible range, named by the field (not by the model parameter)
            param = FIELDS[key][0]
            inputs.plausible(param, -v if role == "bound" else v, v, f"calibration.{key}", float(v))
        if self.ref_error >= self.stroke:
            raise InputError(
                "calibration.ref_error",
                float(self.ref_error),
                "m",
                f"must be < stroke = {float(self.stroke)!r} m (the reference reading must stay > 0)",
            )

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> Calibration:
        """Read the ``[calibration]`` table (numbers or decimal strings, SI units)."""
        if not isinstance(data, Mapping):
            raise InputError("calibration", data, "", "must be a TOML table of name = value")
        extra = sorted(set(data) - set(FIELDS))
        if extra:
            raise InputError(f"calibration.{extra[0]}", data[extra[0]], "", f"unknown field; known: {sorted(FIELDS)}")
        return cls(**{k: data[k] for k in FIELDS if k in data})

    @classmethod
    def load(cls, source: str | Path) -> Calibration:
        """``"default"``: the embedded defaults; otherwise a TOML file with one ``[calibration]`` table."""
        if str(source) == "default":
            return cls()
        # read_toml_file refuses an empty path, a missing, special or oversized file by name
        data = read_toml_file(source, "--calibration")
        extra = sorted(set(data) - {"calibration"})
        if extra:
            raise InputError(f"{source}", extra, "", "unknown table(s); a calibration file has one [calibration] table")
        if "calibration" not in data:
            raise InputError(f"{source}", "no [calibration] table", "", "a calibration file needs one")
        try:
            return cls.from_mapping(data["calibration"])
        except InputError as exc:
            raise InputError(f"{source}: [{exc.name}]", exc.value, exc.unit, exc.reason) from None

    def tolerances(self, part: ToleranceSet) -> ToleranceSet:
        """``part`` plus the calibration parameters: exact procedure values, errors in ``[-b, b]``.

        ``obs_tau`` (the observer's leakage time constant) is the nominal ``Rp0 Cp0`` of
        ``part``, exactly (the product of two exact rationals); with the ``tau_p`` step it
        is unused (the observer measures ``tau0``). Without the step, ``cal_tau_noise`` is
        an exact 0 (no reading is taken).
        """
        out = part
        for key, (name, _, role) in FIELDS.items():
            v = getattr(self, key)  # (tau_noise is 0 without the tau_p step)
            out = out.with_(Uncertain.exact(name, v) if role != "bound" else Uncertain.absolute(name, 0, v))
        return out.with_(Uncertain.exact("obs_tau", part["Rp"].nominal * part["Cp"].nominal))

    def as_dict(self) -> dict[str, float]:
        """``{field: float}`` (SI units)."""
        return {f.name: float(getattr(self, f.name)) for f in fields(self)}

    def describe(self) -> list[str]:
        """One line per field, with its unit; exact for decimal input."""
        out = []
        for key, (_, unit, role) in FIELDS.items():
            if key == "tau_noise" and self.tau_time == 0:
                continue
            if key == "tau_time" and self.tau_time == 0:
                out.append("tau_time = 0 (tau_p not calibrated: the observer assumes Rp0 Cp0)")
                continue
            shown = _display_unit(unit)
            v = format_number(getattr(self, key), shown, rounding="nearest", digits=15, trim=True, with_unit=True)
            out.append(f"{key} = {'+- ' if role == 'bound' else ''}{v}")
        return out


def _unit_text(unit: str) -> str:
    return "(dimensionless)" if unit == "1" else unit


# display unit of each SI unit in tables
_DISPLAY = {"m": "µm", "s": "s", "V": "mV", "1": "%", "F": "pF", "ohm": "Gohm", "A": "pA", "m/V": "pm/V"}


def _display_unit(si: str) -> str:
    return _DISPLAY.get(si, si)


class CalibratedAnalysis(ObserverAnalysis):
    """The observer-error analysis of the calibrated observer (see the module docstring).

    ``tolerances`` is the part's tolerance set (default: the embedded defaults); the
    analysis box adds the calibration errors of ``calibration``. The methods ``error``,
    ``envelope``, ``horizon`` and ``box`` are those of
    :class:`~robustpiezo.observer_error.ObserverAnalysis`, on ``yhat_error_calibrated``.
    """

    quantity = "yhat_error_calibrated"

    def __init__(
        self,
        tolerances: ToleranceSet | None = None,
        settings: ObserverSettings | None = None,
        calibration: Calibration | None = None,
    ) -> None:
        super().__init__(tolerances, settings)
        self.calibration = Calibration() if calibration is None else calibration
        self.part_tolerances = self.tolerances
        self.tolerances = self.calibration.tolerances(self.part_tolerances)
        self.nominal = self.tolerances.nominal()
        self._error_first = self._model.QUANTITIES[self.quantity].func
        self._error_exact = None  # (the calibrated quantity models the observer's own first-order leakage)

    def with_settings(self, settings: ObserverSettings) -> CalibratedAnalysis:
        """The same part and calibration with other ``settings``."""
        return CalibratedAnalysis(self.part_tolerances, settings, self.calibration)

    def _nominal_only(self, *args: Any, **kwargs: Any) -> Any:
        raise TypeError(
            "defined for the nominal observer only (ObserverAnalysis); for the calibrated observer use "
            "error(), envelope(), horizon(), error_budget() and reset_schedule()"
        )

    # these analyses are written for the nominal observer's fixed values
    headline = force_bias = leakage_gap = report = result = _nominal_only

    def calibrated_values(self, max_time: float | None = None) -> dict[str, Enclosure]:
        """Enclosures over the box of what the calibration measures: the drift slope
        ``s0`` (V/s), the charge gain ``g0 = dp0/C0`` (V/m) (Eq. 15 divided by ``C0``) and,
        with the ``tau_p`` step, the leakage time constant ``tau0`` (s) the observer uses
        (model quantities ``cal_s0``, ``cal_g0``, ``cal_tau0``)."""
        self.check_sensitive()
        box = self.box()
        box["y"], box["t"] = interval(0), interval(0)
        out = {
            "s0": bound(self._model.QUANTITIES["cal_s0"].func, box, max_time=max_time),
            "g0": bound(self._model.QUANTITIES["cal_g0"].func, box, max_time=max_time),
        }
        if self.calibration.tau_time > 0:
            out["tau0"] = bound(self._model.QUANTITIES["cal_tau0"].func, box, max_time=max_time)
        return out


def _with_settings(analysis: ObserverAnalysis, settings: ObserverSettings) -> ObserverAnalysis:
    if isinstance(analysis, CalibratedAnalysis):
        return analysis.with_settings(settings)
    return ObserverAnalysis(analysis.tolerances, settings)


def _observer_name(analysis: ObserverAnalysis) -> str:
    if isinstance(analysis, CalibratedAnalysis):
        return "calibrated+tau" if analysis.calibration.tau_time > 0 else "calibrated"
    return "nominal"


# ---------------------------------------------------------------------------------
# the error budget
# ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class BudgetRow:
    """One uncertain input: its name, SI unit, box (guaranteed enclosure of its range)
    and the first-order share of the error bound's width due to it (0..1)."""

    name: str
    unit: str
    box: Interval
    share: float


@dataclass(frozen=True)
class ErrorBudget:
    """The guaranteed error ``e = yhat - y`` (m) of one observer and its budget by input."""

    observer: str
    settings: ObserverSettings
    error: Enclosure
    rows: tuple[BudgetRow, ...]

    def as_dict(self) -> dict[str, Any]:
        return {
            "observer": self.observer,
            "yhat_error_m": self.error.as_dict(),
            "budget": [
                {"input": r.name, "unit": r.unit, "box": [float(r.box.lo), float(r.box.hi)], "share": r.share}
                for r in self.rows
            ],
        }

    def table(self, top: int | None = None) -> str:
        """The budget as text: the guaranteed bound (outward), then one row per input.

        Shares are the bound engine's first-order estimates (``|df/dx| wid(x)`` over the
        box, normalised): no claims, rounded to nearest. The boxes are printed outward.
        """
        s = self.settings
        e = self.error
        head = (
            f"{self.observer} observer: e = yhat - y over the box, |y| <= {_setting(s.ymax, 'µm')},"
            f" t in [0, {_setting(s.T, 's')}]:\n"
            f"  guaranteed {format_enclosure(e.outer, 'µm', kind='outer')} µm;"
            f" attained {format_enclosure(e.inner, 'µm', kind='inner')} µm (ratio {e.ratio:.4f})"
        )
        lines = [head, f"  {'input':<17} {'unit':<6} {'range (outward)':>32} {'share of width':>15}"]
        rows = self.rows if top is None else self.rows[:top]
        for r in rows:
            unit = _display_unit(r.unit)
            lines.append(
                f"  {r.name:<17} {unit:<6} {format_enclosure(r.box, unit, kind='outer', digits=5):>32}"
                f" {100 * r.share:14.1f}%"
            )
        rest = len(self.rows) - len(rows)
        if rest > 0:
            lines.append(f"  ({rest} more inputs, {100 * sum(r.share for r in self.rows[len(rows) :]):.1f}% together)")
        return "\n".join(lines)


def _setting(value: Fraction, unit: str) -> str:
    return format_number(value, unit, rounding="nearest", digits=15, trim=True, with_unit=True)


def error_budget(analysis: ObserverAnalysis, max_time: float | None = None) -> ErrorBudget:
    """The guaranteed error bound of ``analysis``'s observer (nominal or calibrated) and,
    for every uncertain input of its box (parameters, calibration errors, ``y``, ``t``),
    the share of the bound's width due to it, largest first (the engine's ``drivers``)."""
    enc = analysis.error(max_time=max_time)
    box = analysis.box()
    shares = dict(enc.drivers)
    uncertain = [k for k, v in box.items() if float(v.hi) > float(v.lo)]
    rows = [BudgetRow(k, PARAMETERS[k].unit, box[k], float(shares.get(k, 0.0))) for k in uncertain]
    rows.sort(key=lambda r: (-r.share, r.name))
    return ErrorBudget(_observer_name(analysis), analysis.settings, enc, tuple(rows))


# ---------------------------------------------------------------------------------
# the reset schedule
# ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class ResetPeriod:
    """For one observer and spec (m): reset the integrator at least every
    ``horizon.lo`` seconds and ``|yhat - y| <= spec`` holds for every part of the box
    (proved); a violation is proved at ``horizon.hi`` (``inf``: none found)."""

    observer: str
    spec: Fraction
    horizon: Horizon

    def as_dict(self) -> dict[str, Any]:
        return {"observer": self.observer, "spec_m": float(self.spec), **self.horizon.as_dict()}


def reset_schedule(analyses: Sequence[ObserverAnalysis], specs: Sequence[Any] | None = None) -> list[ResetPeriod]:
    """The longest guaranteed reset period of each observer for each spec (m; default: its settings' spec).

    The error grows with the time ``t`` since the reset; ``T*`` (by
    :meth:`~robustpiezo.observer_error.ObserverAnalysis.horizon`) is proved on ``[0, T*_lo]``
    for every part and every ``|y| <= ymax``, so any reset period ``<= T*_lo`` meets the
    spec. Printed periods are rounded down (:meth:`ResetPeriod` / :func:`schedule_table`).
    """
    out = []
    for a in analyses:
        for spec in [a.settings.spec] if specs is None else specs:
            s = exact_number(spec, "spec", unit="m")
            b = a if s == a.settings.spec else _with_settings(a, replace(a.settings, spec=s))
            out.append(ResetPeriod(_observer_name(a), s, b.horizon()))
    return out


def schedule_table(periods: Sequence[ResetPeriod], ymax: Fraction) -> str:
    """The reset schedule as text: lower bounds rounded down, upper bounds up."""
    lines = [
        f"reset schedule (|y| <= {_setting(ymax, 'µm')}): the longest reset period with |yhat - y| <= spec guaranteed",
        f"  {'observer':<14} {'spec':>9} {'period (guaranteed)':>22} {'violation proved at':>22}",
    ]
    for r in periods:
        h = r.horizon
        upper = f"<= {format_upper(h.hi, 's', digits=4)} s" if math.isfinite(h.hi) else f"none up to {h.searched:g} s"
        # T* >= lo is the claim: rounded down; lo = 0 means no reset period meets the spec
        period = f">= {format_lower(h.lo, 's', digits=4)} s" if h.lo > 0 else "none"
        lines.append(f"  {r.observer:<14} {_setting(r.spec, 'µm'):>9} {period:>22} {upper:>22}")
    return "\n".join(lines)


# ---------------------------------------------------------------------------------
# result envelope and command line
# ---------------------------------------------------------------------------------


def calibrated_result(
    analysis: CalibratedAnalysis, budget: ErrorBudget, period: ResetPeriod, values: Mapping[str, Enclosure]
) -> dict[str, Any]:
    """A re-checkable result (:mod:`robustpiezo.results`): the analysis box as the shared
    box, and the claims :func:`calibrated_claims` derives from the payload (the error
    enclosure, ``|e| <= spec`` on every t-slab proving the reset period, the proved
    violation at its witness, the calibrated ``s0`` and ``g0``), each on a model quantity
    (``yhat_error_calibrated``, ``cal_s0``, ``cal_g0``: functions of the box's parameters)."""
    from . import results

    box = analysis.box()
    uncertain = set(analysis.tolerances.uncertain_names())
    period_record = period.as_dict()
    period_record["proof_slabs_s"] = [[a, b] for a, b in period.horizon.proof]
    payload = results.jsonable(
        {
            **budget.as_dict(),
            "reset_period": period_record,
            "calibrated": {k: e.as_dict() for k, e in values.items()},
        },
        "payload",
    )
    from .observer_error import _settings_record

    # the settings as exact decimals (the spec of the slab claims is the exact one)
    from .results import encode_exact

    calibration = {f.name: encode_exact(getattr(analysis.calibration, f.name)) for f in fields(analysis.calibration)}
    resolution = {**_settings_record(analysis.settings), "calibration": calibration}
    return results.make_result(
        "observer_error_calibrated",
        parameters=analysis.nominal,
        tolerances={k: v for k, v in box.items() if k in uncertain},
        resolution=resolution,
        box=box,
        claims=calibrated_claims(resolution, payload),
        payload=payload,
    )


def calibrated_claims(resolution: Mapping[str, Any], payload: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The claims (stored form) a calibrated-observer payload needs, over the shared box
    (the analysis box): used by the writer and by :func:`calibrated_coverage`.

    Raises ``KeyError``/``TypeError``/``ValueError`` for a malformed payload."""
    from .numeric import exact_bounds
    from .results import encode_claim, exact_value

    quantity = "yhat_error_calibrated"
    # inside: |e| <= spec_lo <= spec; violated: |e| > spec_hi >= spec (the tightest floats)
    spec_lo, spec_hi = exact_bounds(exact_value(resolution["spec"], "resolution.spec"))
    zero = {"y": (0.0, 0.0), "t": (0.0, 0.0)}  # what the calibration measures: at rest, at the reset
    claims: list[dict[str, Any]] = [
        {"label": "yhat_error_calibrated enclosure", "quantity": quantity, "within": payload["yhat_error_m"]["outer"]},
        {
            "label": "s0 enclosure (drift slope, V/s)",
            "quantity": "cal_s0",
            "box": zero,
            "within": payload["calibrated"]["s0"]["outer"],
        },
        {
            "label": "g0 enclosure (charge gain, V/m)",
            "quantity": "cal_g0",
            "box": zero,
            "within": payload["calibrated"]["g0"]["outer"],
        },
    ]
    if "tau0" in payload["calibrated"]:  # the tau_p step (calibration.tau_time > 0)
        claims.append(
            {
                "label": "tau0 enclosure (leakage time constant the tau_p step measures, s)",
                "quantity": "cal_tau0",
                "box": zero,
                "within": payload["calibrated"]["tau0"]["outer"],
            }
        )
    period = payload["reset_period"]
    for a, b in period["proof_slabs_s"]:
        claims.append(
            {
                "label": f"|e| <= spec on t in [{a!r}, {b!r}] s (reset period proof)",
                "quantity": quantity,
                "box": {"t": (a, b)},
                "within": (-spec_lo, spec_lo),
            }
        )
    if period["T_star_upper_s"] is not None:
        point = {k: (v, v) for k, v in period["witness"].items()}
        claims.append(
            {
                "label": "|e| > spec at the witness point (reset period upper bound)",
                "quantity": quantity,
                "box": point,
                "outside": (-spec_hi, spec_hi),
            }
        )
    # the attained (inner) ends, each at its witness point (the engine's argmin / argmax):
    # the point's enclosure lies at or beyond the end, so a part of the declared box (at a
    # y and t of the analysis box) attains a value that far out (results: parts = "witness")
    ymax = exact_value(resolution["ymax"], "resolution.ymax")
    t_end = exact_value(resolution["T"], "resolution.T")
    limits = {"y": (-ymax, ymax), "t": (Fraction(0), t_end)}
    entries = [(quantity, "payload.yhat_error_m", payload["yhat_error_m"], limits)]
    entries += [
        (f"cal_{k}", f"payload.calibrated.{k}", payload["calibrated"][k], {"y": (0, 0), "t": (0, 0)})
        for k in ("s0", "g0", "tau0")
        if k in payload["calibrated"]
    ]
    for name, path, entry, allowed in entries:
        inner_lo, inner_hi = (float(x) for x in entry["inner"])
        for key, target in (("argmin", (-math.inf, inner_lo)), ("argmax", (inner_hi, math.inf))):
            point = entry.get(key)
            if not isinstance(point, dict) or not point:
                continue  # no witness: the coverage rejects the payload (calibrated_coverage)
            at = {k: (float(v), float(v)) for k, v in point.items()}
            for k, (lo, hi) in allowed.items():
                if k in point and not lo <= Fraction(float(point[k])) <= hi:
                    raise ValueError(f"{path}.{key}.{k} = {point[k]!r}: outside the analysis box")
            if name != quantity:
                at = {**zero, **at}  # the calibrated values are at rest, at the reset
            claims.append(
                {
                    "label": f"{name} attains its {key[3:]} end {target} at {path}.{key}",
                    "quantity": name,
                    "box": at,
                    "parts": "witness",
                    "within": target,
                }
            )
    return [encode_claim(c, f"claims[{i}]") for i, c in enumerate(claims)]


def calibrated_coverage(env: Any) -> Any:
    """What a calibrated-observer payload asserts, for ``verify`` (:class:`robustpiezo.results.Coverage`).

    Required: :func:`calibrated_claims`. Checked: the shared box holds ``y in [-ymax,
    ymax]``, ``t in [0, T]``, ``F = 0`` and, for every parameter that is not a declared
    tolerance, its stored value (``F`` included); the calibration's error bounds are the declared
    tolerances of ``cal_*`` and its procedure values their stored values; the budget's
    input boxes are the shared box's; the proof slabs run from 0 to ``T*`` without a gap;
    the witness lies in the box at ``t <= T*`` upper bound; every attained (inner) end
    (the error, ``s0``, ``g0``, ``tau0``) has its witness point, setting only declared
    tolerances and ``y``, ``t`` inside the analysis box. Informative: the budget shares
    (first-order estimates, no claim), searched_up_to_s.
    """
    from .results import Coverage, ResultError, decode_interval, exact_value, witness_problems

    cov = Coverage()
    p, where, res = env.payload, f"{env.where}.payload", env.data["resolution"]
    try:
        cov.required = calibrated_claims(res, p)
        ymax, t_end, spec = (exact_value(res[k], f"resolution.{k}") for k in ("ymax", "T", "spec"))
        cal = {k: exact_value(v, f"resolution.calibration.{k}") for k, v in res["calibration"].items()}
        period = p["reset_period"]
        slabs = [(float(a), float(b)) for a, b in period["proof_slabs_s"]]
        t_lo, t_hi, witness = period["T_star_guaranteed_s"], period["T_star_upper_s"], period["witness"]
        budget = {r["input"]: r["box"] for r in p["budget"]}
        units = {r["input"]: r["unit"] for r in p["budget"]}
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        if isinstance(exc, ResultError):
            raise
        raise ResultError(f"{where}: not a calibrated-observer payload: {exc!r}") from None
    box = {k: decode_interval(v, f"{env.where}.box.{k}") for k, v in env.data.get("box", {}).items()}
    tols = env.tolerances
    cov.statement.append(
        f"calibrated observer error over |y| <= {res['ymax']} m, t in [0, {res['T']}] s; "
        f"reset period for |e| <= {res['spec']} m"
    )

    def holds(k: str, lo: Fraction, hi: Fraction) -> bool:
        return k in box and Fraction(float(box[k].lo)) <= lo and hi <= Fraction(float(box[k].hi))

    for k, (lo, hi) in (("y", (-ymax, ymax)), ("t", (Fraction(0), t_end)), ("F", (Fraction(0), Fraction(0)))):
        if not holds(k, lo, hi) or (k == "F" and box[k].hi != box[k].lo):
            cov.problems.append(f"box.{k} does not hold {k} in [{lo}, {hi}] (the settings)")
    for k, v in box.items():
        if k in tols or k in ("y", "t"):  # (F: 0 in the box, above, and its stored value)
            continue
        x = env.parameters.get(k)
        wide = float(v.hi) - float(v.lo) > 4 * float(np.spacing(max(abs(float(v.lo)), abs(float(v.hi)))))
        if x is None or wide or not holds(k, x, x):
            cov.problems.append(
                f"box.{k} is not the stored value of {k} (a parameter that is not a declared tolerance)"
            )
    for key, (name, _, role) in FIELDS.items():
        v = cal.get(key)
        if v is None:
            cov.problems.append(f"resolution.calibration has no {key}")
        elif role == "bound" and v == 0:  # a zero bound: the parameter is exactly 0, not a tolerance
            if name in tols or not holds(name, v, v):
                cov.problems.append(f"parameter {name} is not exactly 0 (the calibration's +-{key} = 0)")
        elif role == "bound" and (name not in tols or not tols[name][0] <= -v <= v <= tols[name][1]):
            cov.problems.append(f"the tolerance of {name} does not hold the calibration's +-{key} = +-{v}")
        elif role in ("value", "switch") and (name in tols or not holds(name, v, v)):
            cov.problems.append(f"parameter {name} is not the calibration's {key} = {v}")
    unknown = sorted(set(cal) - set(FIELDS))
    if unknown:
        # a calibration value no claim or tolerance reflects: not silently carried along
        cov.problems.append(f"resolution.calibration: unknown field(s) {unknown}; known {sorted(FIELDS)}")
    for path, name in (("observer", p.get("observer")), ("reset_period.observer", period.get("observer"))):
        if name != "calibrated":
            # the claims are about yhat_error_calibrated: the payload may not name another observer
            cov.problems.append(f"payload.{path} = {name!r}: the claims are about the calibrated observer")
    for k, pair in budget.items():
        if k not in box or [float(box[k].lo), float(box[k].hi)] != [float(x) for x in pair]:
            cov.problems.append(f"payload.budget: the box of {k} is not the shared box's")
        if k not in PARAMETERS or units[k] != PARAMETERS[k].unit:
            # the budget's boxes are SI: another unit would misread them (by 1e6 for µm)
            cov.problems.append(f"payload.budget: the unit of {k} is {units[k]!r}, not its SI unit")
    uncertain = sorted(k for k, v in box.items() if float(v.hi) > float(v.lo))
    if sorted(budget) != uncertain:
        cov.problems.append(f"payload.budget lists {sorted(budget)}, the box's uncertain inputs are {uncertain}")
    if period.get("spec_m") != float(spec):
        cov.problems.append(f"payload.reset_period.spec_m = {period.get('spec_m')!r}, the settings say {float(spec)!r}")
    if not slabs:
        if t_lo != 0.0:
            cov.problems.append(f"payload.reset_period.T_star_guaranteed_s = {t_lo!r} with no proof slab")
    elif slabs[0][0] != 0.0 or any(a != b for (_, a), (b, _) in itertools.pairwise(slabs)) or slabs[-1][1] != t_lo:
        cov.problems.append(f"payload.reset_period: the proof slabs do not cover [0, T* = {t_lo!r}] s without a gap")
    if t_hi is not None:
        if not (isinstance(witness, dict) and "t" in witness and witness["t"] <= t_hi and t_lo <= t_hi):
            cov.problems.append("payload.reset_period: a witness with t <= T*_upper (and T* <= T*_upper) is needed")
        else:
            horizon_max = exact_value(res["horizon_max"], "resolution.horizon_max")
            for k, v in witness.items():
                x = exact_value(v, f"{where}.reset_period.witness.{k}")
                ok = (
                    (0 <= x <= horizon_max)
                    if k == "t"
                    else holds(k, x, x) or (k in tols and tols[k][0] <= x <= tols[k][1])
                )
                inside = k in box and Fraction(float(box[k].lo)) <= x <= Fraction(float(box[k].hi))
                if not (ok and (k == "t" or inside)):
                    cov.problems.append(f"payload.reset_period.witness.{k} = {v!r} lies outside the declared box")
    elif witness is not None:
        cov.problems.append("payload.reset_period.witness given without T*_upper")
    entries = [("payload.yhat_error_m", p.get("yhat_error_m"))]
    entries += [(f"payload.calibrated.{k}", e) for k, e in p.get("calibrated", {}).items()]
    # (y, t: calibrated_claims refuses a value outside the analysis box)
    cov.problems += witness_problems(entries, tols, ("y", "t"))
    cov.statement.append(
        "the attained (inner) ends of the error and of the calibrated values: each at its witness point"
        " (argmin, argmax), a part of the declared box"
    )
    cov.informative.append("the budget's shares (first-order estimates); searched_up_to_s")
    return cov


def calibrated_text(
    analysis: CalibratedAnalysis, budget: ErrorBudget, period: ResetPeriod, values: Mapping[str, Enclosure]
) -> str:
    """The printed report of ``robustpiezo observer --calibration``."""
    lines = ["calibration (bounds of the measurement errors, SI values shown in display units):"]
    lines += [f"  {line}" for line in analysis.calibration.describe()]
    s0, g0 = values["s0"], values["g0"]
    lines += [
        "calibrated observer over the box (Eq. 15 / C0: ibias0 = C0 s0, dp0 = C0 g0):",
        f"  s0 (drift slope) in {format_enclosure(s0.outer, 'mV/s', kind='outer')} mV/s",
        f"  g0 (charge gain) in {format_enclosure(g0.outer, 'V/m', kind='outer')} V/m",
        *(
            [
                f"  tau0 (leakage time constant, from the step) in "
                f"{format_enclosure(values['tau0'].outer, 's', kind='outer')} s"
            ]
            if "tau0" in values
            else []
        ),
        "",
        budget.table(top=12),
        "",
        schedule_table([period], analysis.settings.ymax),
    ]
    return "\n".join(lines)


@dataclass(frozen=True)
class CalibratedEnvelope:
    """What :func:`robustpiezo.observer_error.plot_envelope` draws, for the calibrated
    observer: ``envelope`` (``(t_lo, t_hi, enclosure of e)`` per slab, s and m) and the
    reset-period ``horizon``; the plot rounds every band outward, the attained lines inward."""

    settings: ObserverSettings
    envelope: list[tuple[float, float, Enclosure]]
    horizon: Horizon


def run_calibrated(args: argparse.Namespace, tolerances: ToleranceSet, settings: ObserverSettings) -> int:
    """``robustpiezo observer --calibration FILE|default``: the calibrated error budget, the
    reset period and (unless ``--no-plot``) the envelope figure of the calibrated observer.

    The calibration, the output paths and the figure format are checked before any work;
    the figure and the JSON are written together at the end (:func:`robustpiezo.files.transaction`)."""
    from .files import transaction
    from .observer_error import _check_outputs, plot_envelope

    calibration = Calibration.load(args.calibration)
    _check_outputs(args)  # refused before any work
    analysis = CalibratedAnalysis(tolerances, settings, calibration)
    values = analysis.calibrated_values()
    budget = error_budget(analysis)
    (period,) = reset_schedule([analysis])
    drawn = None if args.no_plot else CalibratedEnvelope(settings, analysis.envelope(), period.horizon)
    with transaction():  # the figure and the JSON together, or neither
        written = None if drawn is None else plot_envelope(drawn, args.plot, observer="calibrated")  # type: ignore[arg-type]
        if args.json:
            from .results import write_result

            result = calibrated_result(analysis, budget, period, values)
            if args.json != "-":
                write_result(args.json, result)
    text = calibrated_text(analysis, budget, period, values)
    print_outputs(text, args.json, result if args.json else None, written, "envelope e(t) of the calibrated observer")
    return 0
