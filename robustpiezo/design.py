"""Design specifications as data, and the ``robustpiezo design`` command.

A :class:`DesignSpec` names the design variables (ranges in SI units, resolution
``eps``, or discrete choices such as the commercial PVDF thicknesses), the
requirements on model quantities (by name, from :data:`robustpiezo.model.QUANTITIES`
plus ``observer_error``, the observer error of an observer designed for each design),
and the uncertain parameter box (a :class:`robustpiezo.uncertainty.ToleranceSet`). It is
built in Python or read from TOML; :func:`solve` turns it into a
:class:`robustpiezo.paving.Problem` and paves the robust feasible set.

TOML layout (numbers in SI units, decimal strings read exactly)::

    name = "actuator"
    [variables]
    L = { range = ["5e-3", "30e-3"], eps = "0.1e-3", display = "mm" }
    h = { range = ["50e-6", "300e-6"], eps = "0.1e-6", display = "um", sets = ["hah", "hal"] }
    hs = { choices = ["9e-6", "28e-6", "52e-6", "110e-6"], display = "um" }
    [[constraints]]
    quantity = "y"               # a name of model.QUANTITIES, or "observer_error"
    abs = true                   # constrain |q|
    at_least = "100e-6"          # and/or at_most, or within = [lo, hi]
    inputs = { u = "100" }       # fixed inputs of this requirement
    over = { t = ["0", "1"] }    # inputs it must hold for (every value)
    [parameters]                 # the uncertain box: robustpiezo.uncertainty TOML layout
    defaults = true              # start from the default tolerances (else: nominal, exact)
    d31a = { rel = "0.10" }

A variable's ``sets`` lets one variable drive several parameters (a symmetric stack:
``h`` sets ``hah`` and ``hal``). A design variable is exact (its default manufacturing
tolerance is not applied). Bad input raises ``ValueError`` naming the file and key.

Two more tables: ``[calibration]`` (a table of :class:`robustpiezo.calibration.Calibration`
fields, or ``calibration = "default"``) adds the calibration of each part to the box, for
requirements on ``yhat_error_calibrated``; a ``[synthesis]`` table instead of
``[variables]`` makes the design variables *tolerances* (``Rp = { rel = ["0", "0.5"],
eps = "0.02" }``): :func:`load` then returns a :class:`robustpiezo.tolerances.ToleranceSpec`
and ``robustpiezo design`` prints its Pareto front (:func:`robustpiezo.tolerances.run_spec`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import sys
from collections.abc import Collection, Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any

import numpy as np

from . import inputs, numeric, paving
from .errors import InputError
from .formatting import Rounding, display_unit, format_interval, format_number, unit_exponent
from .intervals import Interval, interval
from .parameters import PARAMETERS, PVDF_THICKNESSES
from .parameters import nominal as parameters_nominal

if TYPE_CHECKING:
    from .tolerances import ToleranceSpec

__all__ = [
    "DEFAULT_SPEC",
    "DISPLAY_BASE",
    "DISPLAY_UNITS",
    "MAX_ITEMS",
    "MAX_PARAMETER_PIECES",
    "DesignSpec",
    "Requirement",
    "VariableSpec",
    "add_arguments",
    "drive_field_warning",
    "exact_volume",
    "load",
    "max_workers",
    "paving_claims",
    "paving_coverage",
    "paving_result",
    "paving_result_compact",
    "paving_result_inline_parts",
    "quantities",
    "requirement_text",
    "run",
    "solve",
    "summary_lines",
    "write_paving_json",
    "write_paving_result",
]

#: Display units: name -> factor to SI.
DISPLAY_UNITS: dict[str, float] = {
    "m": 1.0,
    "mm": 1e-3,
    "um": 1e-6,
    "F": 1.0,
    "nF": 1e-9,
    "pF": 1e-12,
    "V": 1.0,
    "Hz": 1.0,
    "s": 1.0,
}

#: The SI unit each display unit shows.
DISPLAY_BASE: dict[str, str] = {
    "m": "m",
    "mm": "m",
    "um": "m",
    "F": "F",
    "nF": "F",
    "pF": "F",
    "V": "V",
    "Hz": "Hz",
    "s": "s",
}

DEFAULT_SPEC = Path(__file__).with_name("data") / "default_design.toml"


class SpecError(ValueError):
    """A bad design specification; the message names the source, the key and the value."""


# -------------------------------------------------------------------- quantities
def observer_error_quantity(designed: Collection[str], nominal: Mapping[str, Any]) -> Any:
    """``p -> yhat - y`` (m): the observer designed on THIS design, with nominal parts.

    The observer (Eq. 15) knows the design variables as built (``designed``: their values
    come from ``p``) and every other parameter at its nominal value (``nominal``, SI): it
    cannot know the real part's tolerances. The real system takes every value from
    ``p``. Raises ``SensorInsensitive`` where the observer's ``dp0`` contains 0.
    """
    from .physics import observer, sensing
    from .physics.stack import cantilever_from_parameters

    designed = frozenset(designed)

    def observer_error(p: Mapping[str, Any]) -> Any:
        like = p[next(iter(designed))] if designed else p["L"]
        nom = {k: p[k] if k in designed else numeric.constant(float(v), like) for k, v in nominal.items()}
        beam = cantilever_from_parameters(nom)
        dp0 = sensing.dp_voltage(beam)
        bad = _insensitive_rows(dp0)
        if bad is not None:
            # a batch (paving) where the observer of SOME boxes has dp0 containing 0 (a
            # box meeting hah = hal): those rows get the whole line as their enclosure
            # (undecided), the others are evaluated; one such box must not make the
            # whole batch undefined (the paving would then decide none of its boxes)
            good = np.flatnonzero(~bad)
            n = bad.size
            return _scatter(observer_error({k: _take(v, good, n) for k, v in p.items()}), good, n)
        obs = observer.Observer(nom["Rp"], nom["Cp"], nom["ibias"], nom["C"], dp0, beam)
        return observer.observer_error(p, obs)

    return observer_error


def _insensitive_rows(dp0: Any) -> np.ndarray | None:
    """Rows of a batch (shape ``(n,)``, n > 1) whose ``dp0`` may be 0, when some but not all are."""
    from .autodiff import Dual

    v = dp0.value if isinstance(dp0, Dual) else dp0
    if not isinstance(v, Interval) or v.ndim != 1 or v.shape[0] < 2:
        return None
    bad = ~((v.lo > 0) | (v.hi < 0))  # contains 0, or NaN
    return bad if bad.any() and not bad.all() else None


def _take(v: Any, rows: np.ndarray, n: int) -> Any:
    """``v`` restricted to the batch ``rows`` (values of batch shape ``(n,)``; others shared)."""
    from .autodiff import Dual

    if isinstance(v, Dual):
        return v.map_rows(lambda x: x[rows]) if tuple(v.shape) == (n,) else v
    shape = v.shape if isinstance(v, Interval) else np.shape(v)
    return v[rows] if tuple(shape) == (n,) else v


def _scatter(v: Any, rows: np.ndarray, n: int) -> Any:
    """``v`` (a batch over ``rows``) put back into ``n`` rows; the other rows are ``[-inf, inf]``."""
    from .autodiff import Dual

    def put(x: Any) -> Interval:
        lo, hi = (x.lo, x.hi) if isinstance(x, Interval) else (np.asarray(x, float), np.asarray(x, float))
        lo = np.broadcast_to(lo, (rows.size, *np.shape(lo)[1:]))
        hi = np.broadcast_to(hi, (rows.size, *np.shape(hi)[1:]))
        olo = np.full((n, *lo.shape[1:]), -np.inf)
        ohi = np.full((n, *hi.shape[1:]), np.inf)
        olo[rows], ohi[rows] = lo, hi
        return Interval._make(olo, ohi)

    if isinstance(v, Dual):
        return v.map_rows(put)
    return put(v)


def quantities() -> dict[str, tuple[str, Any]]:
    """Name -> (unit, func) of every quantity a requirement may name."""
    from . import model

    out = {name: (q.unit, q.func) for name, q in model.QUANTITIES.items()}
    # the observer designed for each candidate; DesignSpec.problem builds it per spec
    out["observer_error"] = ("m", observer_error_quantity((), parameters_nominal(**model.OBSERVER_DESIGN)))
    return out


# -------------------------------------------------------------------- spec data
@dataclass(frozen=True)
class VariableSpec:
    """A design variable: ``range = (lo, hi)`` and ``eps`` in SI, or ``choices``."""

    name: str
    range: tuple[float, float] | None = None
    eps: float | None = None
    choices: tuple[float, ...] | None = None
    display: str | None = None
    sets: tuple[str, ...] = ()

    def targets(self) -> tuple[str, ...]:
        return self.sets or (self.name,)


@dataclass(frozen=True)
class Requirement:
    """``quantity`` (or ``|quantity|`` when ``abs``) in ``[at_least, at_most]`` for every
    input in ``over`` and every uncertain parameter, with the fixed ``inputs``."""

    quantity: str
    at_least: float | Fraction | None = None  # exact (Fraction) when read from TOML
    at_most: float | Fraction | None = None
    abs: bool = False
    inputs: Mapping[str, float] = field(default_factory=dict)
    over: Mapping[str, tuple[float, float]] = field(default_factory=dict)

    def record(self) -> dict[str, Any]:
        """The requirement as JSON data (exact decimal strings, SI; null for a threshold
        not given), as the design and tolerance-front results store it."""
        from .results import encode_optional as ex

        return {
            "quantity": self.quantity,
            "abs": bool(self.abs),
            "at_least": ex(self.at_least),
            "at_most": ex(self.at_most),
            "inputs": {k: ex(x) for k, x in self.inputs.items()},
            "over": {k: [ex(a), ex(b)] for k, (a, b) in sorted(self.over.items())},
        }


@dataclass(frozen=True)
class DesignSpec:
    """A complete design query (see the module docstring)."""

    name: str
    variables: tuple[VariableSpec, ...]
    requirements: tuple[Requirement, ...]
    tolerances: Any = None  # uncertainty.ToleranceSet; None: the defaults
    source: str = "<python>"
    param_splits: Mapping[str, int] = field(default_factory=dict)

    def __str__(self) -> str:
        """The spec as the TOML text :func:`to_toml` writes (``robustpiezo design`` reads it back)."""
        return to_toml(self)

    def validate(self) -> None:
        """Raise :class:`SpecError` (naming source and key) for any bad field, before work."""
        try:
            self._validate()
        except InputError as exc:
            raise SpecError(str(exc)) from None

    def _values_plausible(self) -> None:
        """Ranges, choices, thresholds, inputs: finite numbers in their parameters' plausible ranges."""
        src = self.source
        for v in self.variables:
            where = f"{src}: variables.{v.name}"
            for t in v.targets():
                if t not in PARAMETERS:
                    continue  # named by _validate
                if v.range is not None:
                    lo, hi = (
                        inputs.exact_number(x, f"{where}.range", "range end", PARAMETERS[t].unit) for x in v.range
                    )
                    inputs.plausible(t, lo, hi, f"{where}.range", list(v.range))
                for c in v.choices or ():
                    x = inputs.exact_number(c, f"{where}.choices", "choice", PARAMETERS[t].unit)
                    inputs.plausible(t, x, x, f"{where}.choices", c)
        for i, r in enumerate(self.requirements):
            key = f"{src}: constraints[{i}]"
            for name, th in (("at_least", r.at_least), ("at_most", r.at_most)):
                if th is not None:
                    inputs.exact_number(th, f"{key}.{name}", "threshold", "")
            for k, x in r.inputs.items():
                if k in PARAMETERS:
                    val = inputs.exact_number(x, f"{key}.inputs.{k}", "input", PARAMETERS[k].unit)
                    inputs.plausible(k, val, val, f"{key}.inputs.{k}", x)
            for k, (a, b) in r.over.items():
                if k in PARAMETERS:
                    lo, hi = (
                        inputs.exact_number(x, f"{key}.over.{k}", "range end", PARAMETERS[k].unit) for x in (a, b)
                    )
                    inputs.plausible(k, lo, hi, f"{key}.over.{k}", [a, b])

    def _validate(self) -> None:
        src = self.source
        if not self.variables:
            raise SpecError(f"{src}: [variables] is empty")
        if not self.requirements:
            raise SpecError(f"{src}: no [[constraints]]")
        known_q = quantities()
        seen: set[str] = set()
        for v in self.variables:
            for t in v.targets():
                if t not in PARAMETERS:
                    raise SpecError(
                        f"{src}: variables.{v.name}: {t!r} is not a model parameter; known: {sorted(PARAMETERS)}"
                    )
                if t in seen:
                    raise SpecError(f"{src}: variables.{v.name}: parameter {t!r} set twice")
                seen.add(t)
            if v.display is not None and v.display not in DISPLAY_UNITS:
                raise SpecError(f"{src}: variables.{v.name}.display = {v.display!r}: known {sorted(DISPLAY_UNITS)}")
            try:
                self._variable(v)
            except InputError:
                raise
            except ValueError as exc:
                raise SpecError(f"{src}: variables.{v.name}: {exc}") from None
        for i, r in enumerate(self.requirements):
            key = f"constraints[{i}]"
            if r.quantity not in known_q:
                raise SpecError(f"{src}: {key}.quantity = {r.quantity!r}: unknown quantity; known: {sorted(known_q)}")
            if r.at_least is None and r.at_most is None:
                raise SpecError(f"{src}: {key}: give at_least, at_most or within")
            if r.at_least is not None and r.at_most is not None and r.at_least > r.at_most:
                raise SpecError(
                    f"{src}: {key}: at_least = {r.at_least!r} > at_most = {r.at_most!r} ({known_q[r.quantity][0]})"
                )
            for k, (a, b) in r.over.items():
                if k not in PARAMETERS or not a <= b:
                    raise SpecError(f"{src}: {key}.over.{k} = [{a!r}, {b!r}]: unknown input or inverted range")
            for k in r.inputs:
                if k not in PARAMETERS:
                    raise SpecError(f"{src}: {key}.inputs.{k}: unknown parameter")
            for k in (*r.inputs, *r.over):
                if k in seen:
                    raise SpecError(
                        f"{src}: {key}: {k!r} is both a design variable and an input of this constraint; "
                        "a design variable takes its values from the paving"
                    )
        over = {k for r in self.requirements for k in r.over}
        tol = self.tolerances
        uncertain = set(tol.uncertain_names()) if tol is not None else set()
        if tol is None:
            from .uncertainty import ToleranceSet

            uncertain = set(ToleranceSet.defaults(observer=False).uncertain_names())
        for k, n in self.param_splits.items():
            if k not in (uncertain - seen) | over:
                raise SpecError(
                    f"{src}: paving.param_splits.{k}: not an uncertain parameter nor an 'over' input; "
                    f"splittable: {sorted((uncertain - seen) | over)}"
                )
            if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_PARAMETER_PIECES:
                raise SpecError(
                    f"{src}: paving.param_splits.{k} = {n!r}: must be an integer in [1, {MAX_PARAMETER_PIECES}]"
                )
        self._check_split_memory(uncertain - seen)
        self._values_plausible()

    def _check_split_memory(self, uncertain: set[str]) -> None:
        """Refuse ``param_splits`` whose estimated memory (:func:`robustpiezo.paving.execution.split_memory`:
        sub-boxes x derivative columns, for each constraint) exceeds :func:`robustpiezo.inputs.memory_budget`."""
        from .paving.execution import SPLIT_BYTES_PER_COLUMN, split_memory

        if not self.param_splits:
            return
        for i, r in enumerate(self.requirements):
            names = uncertain | set(r.over)
            pieces = math.prod(n for k, n in self.param_splits.items() if k in names)
            columns = 1 + len(self.variables) + len(names)
            inputs.check_memory(
                f"{self.source}: paving.param_splits",
                dict(self.param_splits),
                "sub-boxes",
                split_memory(pieces, len(self.variables), len(names)),
                f"constraints[{i}] ({r.quantity}) is evaluated on {pieces} sub-boxes x {columns} derivative "
                f"columns x ~{SPLIT_BYTES_PER_COLUMN // 1024} KiB; split fewer parameters or into fewer pieces",
            )

    def _variable(self, v: VariableSpec) -> paving.Variable:
        unit = PARAMETERS[v.targets()[0]].unit
        scale = DISPLAY_UNITS.get(v.display or unit, 1.0)
        if v.choices is not None:
            return paving.Variable(v.name, 0.0, 0.0, 0.0, unit, v.display, scale, tuple(v.choices))
        if v.range is None or v.eps is None:
            raise ValueError("needs range and eps (or choices)")
        return paving.Variable(v.name, v.range[0], v.range[1], v.eps, unit, v.display, scale)

    def problem(self) -> paving.Problem:
        """The paving problem: variables, constraints, uncertain box and fixed values."""
        from .uncertainty import ToleranceSet

        self.validate()
        tol = self.tolerances if self.tolerances is not None else ToleranceSet.defaults(observer=False)
        variables = tuple(self._variable(v) for v in self.variables)
        designed = {t: v.name for v in self.variables for t in v.targets()}
        inputs_all = {k for r in self.requirements for k in list(r.inputs) + list(r.over)}
        uncertain, fixed = [], {}
        for name, u in tol.items():
            if name in designed:
                continue
            if u.is_exact or (name in inputs_all and name not in tol.uncertain_names()):
                fixed[name] = interval(u.nominal)
                continue
            lo_d, lo_u = numeric.exact_bounds(u.lo)
            hi_d, hi_u = numeric.exact_bounds(u.hi)
            # outer: rounded outward; inner: rounded inward (floats inside the true range)
            uncertain.append(paving.Uncertain(name, lo_d, hi_u, lo_u, hi_d, interval(u.nominal), u.unit))
        q = quantities()
        constraints = []
        for r in self.requirements:
            unit, func = q[r.quantity]
            if r.quantity == "observer_error":
                func = observer_error_quantity(designed, tol.nominal())
            given = {k: interval(Fraction(x)) for k, x in r.inputs.items()}
            # each exact threshold and range rounded on its safe side
            lo = -math.inf if r.at_least is None else numeric.exact_bounds(Fraction(r.at_least))[1]
            hi = math.inf if r.at_most is None else numeric.exact_bounds(Fraction(r.at_most))[0]
            # |q| <= hi (with at_least <= 0 or absent) is exactly -hi <= q <= hi: pave the
            # signed q. The derivative of |q| has no sign where q takes both signs on
            # box x P (always, for a q that vanishes somewhere in P, e.g. the observer
            # error at y = 0), so the outside test of |q| would pick the centre of P for
            # its point p*, where no part violates; the two sides of q each get their own
            # worst corner instead.
            # (not for hi < 0: |q| <= hi is then infeasible, -hi <= q <= hi an empty target)
            signed = r.abs and r.at_most is not None and lo <= 0 <= hi
            if signed:
                lo = -hi
            constraints.append(
                paving.Constraint(
                    name=("|" + r.quantity + "|") if r.abs else r.quantity,
                    # a model quantity as plain data (it pickles: worker processes, clusters);
                    # the observer error is a closure (cloudpickle, as dask uses, takes it)
                    func=_wrap(func, designed, r.abs and not signed, given)
                    if r.quantity == "observer_error"
                    else paving.ModelQuantity(r.quantity, designed, given, r.abs and not signed),
                    lo=lo,
                    hi=hi,
                    unit=unit,
                    given=given,
                    forall={
                        k: (numeric.exact_bounds(Fraction(a))[0], numeric.exact_bounds(Fraction(b))[1])
                        for k, (a, b) in r.over.items()
                    },
                )
            )
        over = {k for r in self.requirements for k in r.over}
        splits = {k: n for k, n in self.param_splits.items() if k in {u.name for u in uncertain} | over}
        return paving.Problem(variables, tuple(constraints), tuple(uncertain), fixed, splits, self.name)


def _wrap(func: Any, designed: Mapping[str, str], absolute: bool, given: Mapping[str, Any] | None = None) -> Any:
    """The quantity as a function of the paving's mapping (variables renamed to parameters).

    ``given`` (this requirement's fixed inputs) overrides the mapping, so a parameter
    that is uncertain for the other requirements keeps its fixed value here only.
    """
    given = dict(given or {})

    def g(p: Mapping[str, Any]) -> Any:
        # the paving's variable names (e.g. h, which sets hah and hal) are no parameters
        full = {**{k: v for k, v in p.items() if k in PARAMETERS}, **given}
        for target, var in designed.items():
            full[target] = p[var]
        out = func(full)
        return numeric.abs(out) if absolute else out

    return g


# -------------------------------------------------------------------- TOML
_TOP_KEYS = ("name", "variables", "constraints", "parameters", "paving", "calibration", "synthesis")
_VARIABLE_KEYS = ("range", "eps", "choices", "display", "sets")
_CONSTRAINT_KEYS = ("quantity", "at_least", "at_most", "within", "abs", "inputs", "over")
_PAVING_KEYS = ("param_splits",)
#: Most pieces of one parameter in ``param_splits`` (a sanity bound on the integer). The
#: product over the parameters (the sub-boxes of the uncertain box, each evaluated for
#: every box of every batch) is refused by its memory estimate, not by a fixed cap
#: (``DesignSpec._check_split_memory``).
MAX_PARAMETER_PIECES = 2**20
#: Most choices of a discrete variable, and most variables, constraints and inputs.
MAX_ITEMS = 64


def _items(value: Any, where: str) -> Mapping[str, Any]:
    """A TOML table of at most :data:`MAX_ITEMS` entries."""
    tbl = inputs.table(value, where)
    if len(tbl) > MAX_ITEMS:
        raise InputError(where, f"{len(tbl)} entries", "", f"at most {MAX_ITEMS} entries")
    return tbl


def _parameter_name(key: Any, where: str) -> str:
    if not isinstance(key, str) or key not in PARAMETERS:
        raise InputError(where, inputs.shown(key), "", f"unknown parameter; known: {sorted(PARAMETERS)}")
    return key


def _variable_from(name: Any, v: Any, source: str) -> VariableSpec:
    where = f"{source}: variables.{inputs.shown(str(name), 40)}"
    inputs.text(name, where, 40)
    tbl = inputs.table(v, where)
    inputs.no_unknown_keys(tbl, _VARIABLE_KEYS, where)
    sets = tbl.get("sets", [name])
    if not isinstance(sets, list) or not sets or len(sets) > MAX_ITEMS:
        raise InputError(f"{where}.sets", inputs.shown(sets), "", "must be a non-empty list of parameter names")
    for i, t in enumerate(sets):
        _parameter_name(t, f"{where}.sets[{i}]")
    if len(set(sets)) != len(sets):
        raise InputError(f"{where}.sets", sets, "", "names a parameter twice")
    if name in PARAMETERS and name not in sets:
        raise InputError(where, name, "", f"is a model parameter that the variable does not set (sets = {sets})")
    unit = PARAMETERS[sets[0]].unit
    for t in sets[1:]:
        if PARAMETERS[t].unit != unit:
            raise InputError(f"{where}.sets", sets, "", f"parameters of different units ({unit}, {PARAMETERS[t].unit})")
    given_sets = tuple(sets) if "sets" in tbl else ()  # (no sets: the variable sets its own name)
    display = tbl.get("display")
    if display is not None:
        inputs.text(display, f"{where}.display", 10)
        if display not in DISPLAY_UNITS or DISPLAY_BASE[display] != unit:
            same = sorted(k for k, b in DISPLAY_BASE.items() if b == unit)
            raise InputError(f"{where}.display", display, "", f"not a display unit of {unit}; allowed: {same}")
    choices = tbl.get("choices")
    if choices is not None:
        if "range" in tbl or "eps" in tbl:
            raise InputError(where, dict(tbl), unit, "give either choices or range and eps, not both")
        if choices == "pvdf":
            choices = list(PVDF_THICKNESSES)
        if not isinstance(choices, list) or not choices or len(choices) > MAX_ITEMS:
            raise InputError(
                f"{where}.choices",
                inputs.shown(choices),
                unit,
                f'must be a list of 1 to {MAX_ITEMS} numbers (or "pvdf")',
            )
        exact = [inputs.exact_number(c, f"{where}.choices[{i}]", "choice", unit) for i, c in enumerate(choices)]
        for t in sets:
            for i, c in enumerate(exact):
                inputs.plausible(t, c, c, f"{where}.choices[{i}]", choices[i])
        if len(set(exact)) != len(exact):
            raise InputError(f"{where}.choices", choices, unit, "lists a value twice")
        return VariableSpec(str(name), None, None, tuple(float(c) for c in exact), display, given_sets)
    if "range" not in tbl or "eps" not in tbl:
        raise InputError(where, dict(tbl), unit, "needs range = [lo, hi] and eps (or choices)")
    lo, hi = inputs.exact_range(tbl["range"], f"{where}.range", unit)
    for t in sets:
        inputs.plausible(t, lo, hi, f"{where}.range", tbl["range"])
    eps = inputs.exact_number(tbl["eps"], f"{where}.eps", "resolution", unit)
    if not 0 < eps <= hi - lo:
        raise InputError(f"{where}.eps", tbl["eps"], unit, f"must be > 0 and <= the range width {float(hi - lo):g}")
    # the design space is explored on the nearest floats of its ends (claims are made
    # about float boxes, so no guarantee depends on this rounding)
    return VariableSpec(str(name), (float(lo), float(hi)), float(eps), None, display, given_sets)


def _requirement_from(i: int, c: Any, source: str) -> Requirement:
    where = f"{source}: constraints[{i}]"
    tbl = inputs.table(c, where)
    inputs.no_unknown_keys(tbl, _CONSTRAINT_KEYS, where)
    if "quantity" not in tbl:
        raise InputError(where, "(no quantity)", "", "missing 'quantity'")
    quantity = inputs.text(tbl["quantity"], f"{where}.quantity", 40)
    if "within" in tbl and ("at_least" in tbl or "at_most" in tbl):
        raise InputError(where, dict(tbl), "", "give within = [lo, hi] or at_least/at_most, not both")
    lo = inputs.exact_number(tbl["at_least"], f"{where}.at_least", "threshold", "") if "at_least" in tbl else None
    hi = inputs.exact_number(tbl["at_most"], f"{where}.at_most", "threshold", "") if "at_most" in tbl else None
    if "within" in tbl:
        lo, hi = inputs.exact_range(tbl["within"], f"{where}.within", "", allow_point=True)
    absolute = inputs.boolean(tbl.get("abs", False), f"{where}.abs")
    given = {}
    for k, x in _items(tbl.get("inputs", {}), f"{where}.inputs").items():
        name = _parameter_name(k, f"{where}.inputs")
        v = inputs.exact_number(x, f"{where}.inputs.{name}", "input", PARAMETERS[name].unit)
        inputs.plausible(name, v, v, f"{where}.inputs.{name}", x)
        given[name] = v
    over = {}
    for k, x in _items(tbl.get("over", {}), f"{where}.over").items():
        name = _parameter_name(k, f"{where}.over")
        if name in given:
            raise InputError(f"{where}.over.{name}", x, "", "is also a fixed input of this constraint")
        a, b = inputs.exact_range(x, f"{where}.over.{name}", PARAMETERS[name].unit)
        inputs.plausible(name, a, b, f"{where}.over.{name}", x)
        over[name] = (a, b)
    return Requirement(quantity, lo, hi, absolute, given, over)


def from_mapping(data: Mapping[str, Any], source: str = "<mapping>") -> DesignSpec | ToleranceSpec:
    """A :class:`DesignSpec` from the TOML structure (see the module docstring).

    Every field is checked (type, unit plausibility, sign, unknown keys) before any
    work; an error is a :class:`SpecError` naming ``source``, the key, the value and what
    is allowed. A spec with a ``[synthesis]`` table (the design variables are tolerances)
    is a :class:`robustpiezo.tolerances.ToleranceSpec`
    (:func:`robustpiezo.tolerances.spec_from_mapping`).
    """
    try:
        return _from_mapping(data, source)
    except InputError as exc:
        raise SpecError(str(exc)) from None


def _from_mapping(data: Mapping[str, Any], source: str) -> DesignSpec | ToleranceSpec:
    from .uncertainty import ToleranceSet

    data = inputs.table(data, source)
    unknown = sorted(set(data) - set(_TOP_KEYS), key=str)
    if unknown:
        raise SpecError(f"{source}: unknown top-level key(s) {inputs.shown(unknown)}; allowed: {list(_TOP_KEYS)}")
    if "synthesis" in data:  # tolerance variables: robustpiezo.tolerances reads the spec
        from .tolerances import spec_from_mapping

        return spec_from_mapping(data, source)
    name = inputs.text(data.get("name", Path(source).stem), f"{source}: name")
    variables = [
        _variable_from(k, v, source) for k, v in _items(data.get("variables", {}), f"{source}: variables").items()
    ]
    cons = data.get("constraints", [])
    if not isinstance(cons, list) or len(cons) > MAX_ITEMS:
        raise InputError(f"{source}: constraints", inputs.shown(cons), "", "must be [[constraints]] tables")
    reqs = [_requirement_from(i, c, source) for i, c in enumerate(cons)]
    params = dict(inputs.table(data.get("parameters", {}), f"{source}: parameters"))
    use_defaults = inputs.boolean(params.pop("defaults", True), f"{source}: parameters.defaults")
    for v in variables:
        for t in v.targets():
            if t in params:
                # a design variable is exact (its value comes from the paving): a tolerance
                # given for it would not be applied, so it is refused, not silently dropped
                unit = PARAMETERS[t].unit if t in PARAMETERS else ""
                raise InputError(
                    f"{source}: parameters.{t}",
                    inputs.shown(params[t]),
                    unit,
                    f"{t} is set by the design variable {v.name} (exact, from the paving): a tolerance on it is not"
                    " applied; remove it",
                )
    base = ToleranceSet.defaults(observer=False) if use_defaults else ToleranceSet.exact_nominal()
    try:
        tol = ToleranceSet.from_mapping(params, base) if params else base
    except InputError as exc:
        raise InputError(f"{source}: parameters.{exc.name}", exc.value, exc.unit, exc.reason) from None
    if "calibration" in data:  # the observer calibrated on each part: yhat_error_calibrated
        from .calibration import Calibration

        cal = data["calibration"]
        try:
            tol = (Calibration() if cal == "default" else Calibration.from_mapping(cal)).tolerances(tol)
        except InputError as exc:
            raise InputError(f"{source}: {exc.name}", exc.value, exc.unit, exc.reason) from None
    pv = inputs.table(data.get("paving", {}), f"{source}: paving")
    inputs.no_unknown_keys(pv, _PAVING_KEYS, f"{source}: paving")
    splits = {}
    for k, n in _items(pv.get("param_splits", {}), f"{source}: paving.param_splits").items():
        key = _parameter_name(k, f"{source}: paving.param_splits")
        splits[key] = inputs.integer(n, f"{source}: paving.param_splits.{key}", 1, MAX_PARAMETER_PIECES, "pieces")
    spec = DesignSpec(name, tuple(variables), tuple(reqs), tol, source, splits)
    spec.validate()
    return spec


def load(path: str | os.PathLike[str] | None = None) -> DesignSpec | ToleranceSpec:
    """Read a TOML design spec (the embedded default when ``path`` is None); with a
    ``[synthesis]`` table, a tolerance-synthesis spec (:func:`from_mapping`).

    The file must be a regular UTF-8 file of bounded size (:mod:`robustpiezo.inputs`);
    TOML floats are kept as their text, so every number is read exactly.
    """
    p = os.fspath(path) if path is not None else str(DEFAULT_SPEC)
    try:
        data = inputs.read_toml_file(p, "spec", parse_float=str)
    except InputError as exc:
        raise SpecError(str(exc)) from None
    return from_mapping(data, p)


def _dec(x: Fraction) -> str:
    """An exact decimal string of a rational with a terminating expansion (else 40 digits)."""
    import decimal

    with decimal.localcontext() as ctx:
        ctx.prec = 800  # enough for the exact expansion of any binary64 value
        d = decimal.Decimal(x.numerator) / decimal.Decimal(x.denominator)
    return format(d.normalize(), "E") if d else "0"


def to_toml(spec: DesignSpec) -> str:
    """TOML text of ``spec`` (variables, constraints, uncertain parameters as intervals)."""

    def q(x: float | Fraction) -> str:
        return f'"{_dec(Fraction(x))}"' if isinstance(x, Fraction) else f'"{x!r}"'

    lines = [f'name = "{spec.name}"', "", "[variables]"]
    for v in spec.variables:
        parts = []
        if v.choices is not None:
            parts.append("choices = [" + ", ".join(q(c) for c in v.choices) + "]")
        else:
            parts.append(f"range = [{q(v.range[0])}, {q(v.range[1])}]")
            parts.append(f"eps = {q(v.eps)}")
        if v.display:
            parts.append(f'display = "{v.display}"')
        if v.sets:
            parts.append("sets = [" + ", ".join(f'"{s}"' for s in v.sets) + "]")
        lines.append(f"{v.name} = {{ " + ", ".join(parts) + " }")
    for r in spec.requirements:
        lines += ["", "[[constraints]]", f'quantity = "{r.quantity}"']
        if r.abs:
            lines.append("abs = true")
        if r.at_least is not None:
            lines.append(f"at_least = {q(r.at_least)}")
        if r.at_most is not None:
            lines.append(f"at_most = {q(r.at_most)}")
        if r.inputs:
            lines.append("inputs = { " + ", ".join(f"{k} = {q(x)}" for k, x in r.inputs.items()) + " }")
        if r.over:
            lines.append("over = { " + ", ".join(f"{k} = [{q(a)}, {q(b)}]" for k, (a, b) in r.over.items()) + " }")
    if spec.tolerances is not None:
        lines += ["", "[parameters]", "defaults = false"]
        designed = {t for v in spec.variables for t in v.targets()}  # exact: their tolerances are not applied
        for name, u in spec.tolerances.items():
            if not u.is_exact and name not in designed:
                lines.append(
                    f'{name} = {{ interval = ["{_dec(u.lo)}", "{_dec(u.hi)}"], nominal = "{_dec(u.nominal)}" }}'
                )
    if spec.param_splits:
        lines += [
            "",
            "[paving]",
            "param_splits = { " + ", ".join(f"{k} = {n}" for k, n in spec.param_splits.items()) + " }",
        ]
    return "\n".join(lines) + "\n"


def solve(spec: DesignSpec, **kw: Any) -> paving.Paving:
    """Pave ``spec``'s robust feasible set (keywords go to :func:`robustpiezo.paving.pave`)."""
    import warnings

    from .errors import DepolarizationWarning

    problem = spec.problem()
    try:
        with warnings.catch_warnings():
            # a design box may reach fields beyond the coercive field; the warning would
            # fire once per batch. It is a property of the design space, not of the answer.
            warnings.simplefilter("ignore", DepolarizationWarning)
            return paving.pave(problem, **kw)
    except MemoryError as exc:
        raise SpecError(f"{spec.source}: {exc}") from None


def drive_field_warning(spec: DesignSpec, pv: paving.Paving) -> str | None:
    """One line when inside designs may drive a PZT layer beyond its coercive field, else None.

    :func:`solve` silences the physics' per-evaluation :class:`DepolarizationWarning`
    (the design box may reach such fields; that says nothing about the answer). This
    checks the answer: for each requirement that sets the drive ``u`` (a fixed input, an
    ``over`` range, or the fixed ``u`` for the drive-dependent quantities), the largest
    field ``|u| / h`` (V/m) over the inside boxes and both PZT thicknesses ``hah``,
    ``hal`` (design variables, or their uncertain or fixed values) is compared with
    :data:`robustpiezo.physics.actuation.PZT_COERCIVE_FIELD`. A warning, not a claim.
    """
    from .physics.actuation import PZT_COERCIVE_FIELD

    if pv.inside.shape[0] == 0:
        return None
    prob = spec.problem()
    thinnest: dict[str, float] = {}
    for h in ("hah", "hal"):
        cols = [j for j, v in enumerate(spec.variables) if h in v.targets()]
        if cols:
            thinnest[h] = float(np.min(pv.inside[:, cols[0], 0]))
        elif any(u.name == h for u in prob.uncertain):
            thinnest[h] = next(u.lo for u in prob.uncertain if u.name == h)
        elif h in prob.fixed:
            thinnest[h] = float(numeric.bounds(prob.fixed[h])[0])
    driven = {"y", "slope", "F_b", "Qp", "Q", "uo", "rail_margin", "E_h", "E_l"}
    worst, where = 0.0, ""
    for r, c in zip(spec.requirements, prob.constraints, strict=True):
        if "u" in c.forall:
            u = max(abs(c.forall["u"].lo), abs(c.forall["u"].hi))
        elif "u" in c.given or (r.quantity in driven and "u" in prob.fixed):
            lo, hi = numeric.bounds(c.given.get("u", prob.fixed.get("u")))
            u = max(abs(float(lo)), abs(float(hi)))
        else:
            continue
        for h, t in thinnest.items():
            if t > 0 and u / t > worst:
                worst, where = u / t, f"{h} (requirement on {r.quantity}, |u| = {u:g} V)"
    if worst <= PZT_COERCIVE_FIELD:
        return None
    return (
        f"warning: inside designs drive {where} at up to {worst / 1e6:.3g} kV/mm, beyond a typical PZT coercive "
        f"field of {PZT_COERCIVE_FIELD / 1e6:g} kV/mm (the layer may depolarise); constrain E_h / E_l to exclude them"
    )


# -------------------------------------------------------------------- CLI
def paving_result(spec: DesignSpec, pv: paving.Paving) -> dict[str, Any]:
    """The paving as a re-checkable result envelope (:mod:`robustpiezo.results`).

    The payload is the whole paving (``Paving.to_json``: every box, the nominal set, the
    volumes) plus ``spec``, the query as data (:func:`_spec_record`). The claims are
    those :func:`paving_claims` derives from them, which ``robustpiezo verify`` derives
    again and re-proves: per requirement, one claim over every inside box (the quantity,
    ``|quantity|`` for an ``abs`` requirement, in ``[at_least, at_most]`` rounded on the
    safe side, over the box, the whole uncertain box and the requirement's ``over``
    ranges, a variable that sets several parameters expressed as a ``tie``), and one
    over every nominal-inside box with the uncertain parameters at their nominal values,
    and one "outside" claim over the outside boxes it proves violated at a point of the
    uncertain box (``payload["outside_proof_i"]``, :func:`_outside_proofs`).
    ``tolerances`` and ``parameters`` are stored exactly (decimal strings).
    The box arrays are JSON lists here; :func:`paving_result_compact` keeps them apart.
    """
    from .results import make_result

    head, payload, arrays = _paving_parts(spec, pv)
    for key, arr in arrays.items():
        if key == "inside_margin":
            payload[key] = [m if math.isfinite(m) else None for m in arr.tolist()]
        else:
            payload[key] = arr.tolist()
    return make_result("paving", payload=payload, **head)


def paving_result_compact(
    spec: DesignSpec, pv: paving.Paving, side_name: str, progress: Any = None
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The envelope of :func:`paving_result` with every box array replaced by a reference
    into the side file ``side_name`` (:mod:`robustpiezo.paving.storage`), and the arrays.

    The same claims, spec, counts and volumes; the references carry each array's shape
    and SHA-256, so the envelope's hash covers the side file's content. ``progress(f)``:
    the fraction of the outside proofs done (the slow part: the claims are proved here)."""
    from .paving.storage import side_references
    from .results import make_result

    head, payload, arrays = _paving_parts(spec, pv, progress)
    payload.update(side_references(arrays, side_name))
    return make_result("paving", payload=payload, **head), arrays


def paving_result_inline_parts(
    spec: DesignSpec, pv: paving.Paving, progress: Any = None
) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """The envelope of :func:`paving_result` without its box arrays, and the arrays, for
    :func:`robustpiezo.paving.storage.write_inline`, which writes the same text as
    :func:`paving_result` would give (the arrays as lists, the same hash) in pieces. The
    envelope's own ``sha256`` is not the result's: the writer computes that one.
    ``progress(f)``: the fraction of the outside proofs done."""
    from .results import make_result

    head, payload, arrays = _paving_parts(spec, pv, progress)
    return make_result("paving", payload=payload, **head), arrays


def write_paving_json(
    write: Any,
    envelope: Mapping[str, Any],
    arrays: Mapping[str, np.ndarray],
    *,
    indent: int | None = None,
    label: str = "",
) -> str:
    """Write a paving result with its boxes inline through ``write(text)``, streamed
    (:func:`robustpiezo.paving.storage.write_inline`), then a newline; the content hash.
    ``label``: a progress line on stderr (rows written, time left) under that name."""
    from .paving.storage import write_inline
    from .progress import Progress

    line = Progress(label) if label else None

    def report(done: int, total: int) -> None:
        if line is not None:
            line.count(done, total, "rows", force=done == total)

    digest = write_inline(write, envelope, arrays, indent=indent, progress=report)
    write("\n")
    if line is not None:
        line.close()
    return digest


def _paving_parts(
    spec: DesignSpec, pv: paving.Paving, progress: Any = None
) -> tuple[dict[str, Any], dict[str, Any], dict[str, np.ndarray]]:
    """What both result forms share: the envelope's fields but the payload, the payload
    without its box arrays (summary, spec, ``None`` for an absent nominal set) and the
    box arrays by payload field (the outside proofs included)."""
    from .results import encode_exact
    from .uncertainty import ToleranceSet

    prob = spec.problem()
    tol = spec.tolerances if spec.tolerances is not None else ToleranceSet.defaults(observer=False)
    uncertain = [u.name for u in prob.uncertain]
    record = _spec_record(spec, tol, uncertain)
    parameters = {k: encode_exact(tol[k].nominal) for k in prob.fixed}
    tolerances = {k: (tol[k].lo, tol[k].hi) for k in uncertain}
    payload = json.loads(pv.to_json(boxes=False))
    payload["spec"] = record
    claims = paving_claims(record)
    arrays: dict[str, np.ndarray] = {"inside": pv.inside, "boundary": pv.boundary, "outside": pv.outside}
    for key in ("nominal_inside", "nominal_boundary"):
        arr = getattr(pv, key)
        if arr is None:
            payload[key] = None
        else:
            arrays[key] = arr
    arrays["inside_margin"] = pv.inside_margin
    arrays.update(
        _outside_proofs(
            record,
            claims,
            {k: (tol[k].lo, tol[k].hi) for k in uncertain},
            {k: Fraction(tol[k].nominal) for k in prob.fixed},
            pv.outside,
            progress,
        )
    )
    head = {
        "parameters": parameters,
        "tolerances": tolerances,
        "resolution": {v.name: v.eps for v in prob.variables},
        "claims": claims,
    }
    return head, payload, arrays


def max_workers() -> int:
    """The most worker processes ``--workers`` accepts: 4 per core (more only thrash)."""
    return 4 * (os.cpu_count() or 1)


def _int_argument(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{inputs.shown(text)!r} is not an integer") from None


def _spec_record(spec: DesignSpec, tol: Any, uncertain: list[str]) -> dict[str, Any]:
    """The design query as JSON data: variables, requirements (exact decimals), the
    nominal values of the uncertain parameters and the nominal set an ``observer_error``
    requirement designs its observer on (floats, as :meth:`DesignSpec.problem` does)."""
    from .results import encode_exact

    return {
        "name": spec.name,
        "variables": [
            {
                "name": v.name,
                "targets": list(v.targets()),
                "range": None if v.range is None else [float(v.range[0]), float(v.range[1])],
                "eps": None if v.eps is None else float(v.eps),
                "choices": None if v.choices is None else [float(c) for c in v.choices],
            }
            for v in spec.variables
        ],
        "requirements": [r.record() for r in spec.requirements],
        # in sorted key order, as the JSON stores every object: the outside proofs' point
        # columns follow this order (_point_columns), so the writer and verify agree on it
        "nominal": {k: encode_exact(tol[k].nominal) for k in sorted(uncertain)},
        "observer_nominal": tol.nominal() if any(r.quantity == "observer_error" for r in spec.requirements) else None,
    }


def paving_claims(record: Mapping[str, Any]) -> list[dict[str, Any]]:
    """The claims (stored form) a paving payload needs, from its ``spec`` record.

    Used by :func:`paving_result` to write them and by ``verify`` to check that the
    stored claims are these: each threshold rounded on its safe side exactly as
    :meth:`DesignSpec.problem` does (``at_least`` up, ``at_most`` down), each fixed input
    enclosed, each ``over`` range rounded outward. Raises ``ResultError`` for a
    malformed record."""
    from .results import ResultError, encode_claim, exact_value

    where = "payload.spec"
    variables = record["variables"]
    columns = [v["targets"][0] for v in variables]
    tie = {t: v["targets"][0] for v in variables for t in v["targets"][1:]}
    claims = []
    for i, r in enumerate(record["requirements"]):
        w = f"{where}.requirements[{i}]"

        def exact(x: Any, key: str, w: str = w) -> Fraction:
            return exact_value(x, f"{w}.{key}")

        lo = -math.inf if r["at_least"] is None else numeric.exact_bounds(exact(r["at_least"], "at_least"))[1]
        hi = math.inf if r["at_most"] is None else numeric.exact_bounds(exact(r["at_most"], "at_most"))[0]
        # a violation must leave the EXACT target: its claim uses the outward enclosure
        out_lo = -math.inf if r["at_least"] is None else numeric.exact_bounds(exact(r["at_least"], "at_least"))[0]
        out_hi = math.inf if r["at_most"] is None else numeric.exact_bounds(exact(r["at_most"], "at_most"))[1]
        signed = r["abs"] and r["at_most"] is not None and lo <= 0 <= hi  # as in DesignSpec.problem
        if signed:
            lo, out_lo = -hi, -out_hi
        if not lo <= hi:
            raise ResultError(f"{w}: empty target [{lo!r}, {hi!r}]")
        given = {k: numeric.exact_bounds(exact(x, f"inputs.{k}")) for k, x in r["inputs"].items()}
        over = {
            k: (numeric.exact_bounds(exact(a, f"over.{k}[0]"))[0], numeric.exact_bounds(exact(b, f"over.{k}[1]"))[1])
            for k, (a, b) in r["over"].items()
        }
        name = ("|" + r["quantity"] + "|") if r["abs"] else r["quantity"]
        claim: dict[str, Any] = {
            "quantity": r["quantity"],
            "abs": bool(r["abs"] and not signed),
            "tie": tie,
            "within": (lo, hi),
        }
        if r["quantity"] == "observer_error":
            designed = sorted(t for v in variables for t in v["targets"])
            claim["args"] = {"designed": designed, "nominal": record["observer_nominal"]}
        nominal = {
            k: numeric.exact_bounds(exact_value(x, f"{where}.nominal.{k}")) for k, x in record["nominal"].items()
        }
        for rows, parts, extra in (("inside", None, {}), ("nominal_inside", "nominal", nominal)):
            c = dict(claim)
            c["label"] = f"requirement {i} ({name}) on every box of payload.{rows}"
            c["box"] = {**extra, **given, **over}
            c["rows"] = {"payload": rows, "columns": columns}
            if parts:
                c["parts"] = parts
            claims.append(encode_claim(c, f"{w} claim"))
        # outside boxes: at the row's point (uncertain parameters and over inputs, thin),
        # the requirement is violated on the whole box
        c = {k: v for k, v in claim.items() if k != "within"}
        c["label"] = f"requirement {i} ({name}) violated on every box of payload.outside_proof_{i}"
        c["box"] = given
        c["rows"] = {"payload": f"outside_proof_{i}", "columns": columns + _point_columns(record, r)}
        c["outside"] = (out_lo, out_hi)  # q outside the exact [at_least, at_most] (|q| when abs)
        claims.append(encode_claim(c, f"{w} claim"))
    return claims


def _point_columns(record: Mapping[str, Any], r: Mapping[str, Any]) -> list[str]:
    """The parameters an outside proof of requirement ``r`` fixes at a point: the uncertain
    ones it does not fix itself, then its ``over`` inputs."""
    return [k for k in record["nominal"] if k not in r["inputs"] and k not in r["over"]] + list(r["over"])


def _point_ranges(record: Mapping[str, Any], r: Mapping[str, Any], tolerances: Mapping[str, Any]) -> list[Any]:
    """Exact ``(lo, hi)`` of each point column of requirement ``r`` (tolerance or over range)."""
    from .results import exact_value

    return [
        tolerances[k] if k not in r["over"] else tuple(exact_value(x, f"over.{k}") for x in r["over"][k])
        for k in _point_columns(record, r)
    ]


def _outside_proofs(
    record: Mapping[str, Any],
    claims: list[dict[str, Any]],
    tolerances: Any,
    parameters: Any,
    outside: np.ndarray,
    progress: Any = None,
) -> dict[str, np.ndarray]:
    """For each requirement, the outside boxes it proves violated at one point of the
    uncertain box: ``payload["outside_proof_i"]`` rows ``design box + [p, p] per point
    column`` (:func:`paving_claims`' outside claims re-prove them).

    The point is a corner of the point columns' ranges, rounded inward (a float inside
    the exact range): per column the end that moves the quantity away from the target,
    judged by float evaluations at the box centre (a heuristic: only the interval
    evaluation of the whole box at that point decides, and only the rows it proves are
    kept; the others stay unproved outside boxes, reported as such by ``verify``).
    ``progress(f)``: after each chunk, ``f`` the fraction of the rows to try done (a
    lower bound: a later requirement tries at most the rows still unproved)."""
    import warnings

    from .results import OUTSIDE_CHUNK, OUTSIDE_ROUNDS, base_box, claim_function, parse_claim, prove_rows

    out: dict[str, np.ndarray] = {}
    todo = np.arange(outside.shape[0])
    base = base_box(parameters, tolerances)
    d = len(record["variables"])
    proofs = [c for c in claims if "outside" in c]
    rows_done = 0
    for n_done, c in enumerate(proofs):
        if not todo.size:
            continue
        claim = parse_claim(c)
        i = int(claim.rows[0].rsplit("_", 1)[1])
        r = record["requirements"][i]
        cols = claim.rows[1]
        ranges = _point_ranges(record, r, tolerances)
        inner = np.array([[numeric.exact_bounds(a)[1], numeric.exact_bounds(b)[0]] for a, b in ranges]).reshape(-1, 2)
        inner = np.where(
            inner[:, :1] <= inner[:, 1:], inner, np.array([numeric.exact_bounds(a)[0] for a, _ in ranges])[:, None]
        )
        func = claim_function(claim.quantity, claim.abs, claim.tie, claim.args)
        box = {**base, **claim.box}
        for t in claim.tie:
            box.pop(t, None)
        lo_t, hi_t = float(claim.target.lo), float(claim.target.hi)
        rows = outside[todo]
        centre = 0.5 * rows[:, :, 0] + 0.5 * rows[:, :, 1]
        mid_point = 0.5 * inner[:, 0] + 0.5 * inner[:, 1]

        def floats(
            point: np.ndarray, box: dict = box, cols: tuple = cols, centre: np.ndarray = centre, func: Any = func
        ) -> Any:
            p = {k: float(v.lo) for k, v in box.items()}
            p.update({k: centre[:, j] for j, k in enumerate(cols[:d])})
            p.update({k: point[..., j] for j, k in enumerate(cols[d:])})
            return np.broadcast_to(np.asarray(func(p), dtype=float), (centre.shape[0],))

        try:
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore")
                q0 = floats(np.broadcast_to(mid_point, (centre.shape[0], mid_point.size)))
                below = (q0 - lo_t) < (hi_t - q0)  # nearer the lower end: make it smaller
                pick = np.empty((centre.shape[0], mid_point.size))
                for j in range(mid_point.size):
                    pts = np.broadcast_to(mid_point, (centre.shape[0], mid_point.size)).copy()
                    pts[:, j] = inner[j, 0]
                    qa = floats(pts)
                    pts[:, j] = inner[j, 1]
                    qb = floats(pts)
                    take_lo = np.where(below, qa <= qb, qa >= qb)
                    pick[:, j] = np.where(take_lo, inner[j, 0], inner[j, 1])
        except (ArithmeticError, ValueError, TypeError, KeyError):
            continue
        pts = np.stack([pick, pick], axis=-1)
        candidate = np.concatenate([rows, pts], axis=1)
        # the verifier's own batched bisection decides which rows are kept
        proved_parts = []
        for a in range(0, candidate.shape[0], OUTSIDE_CHUNK):
            part = candidate[a : a + OUTSIDE_CHUNK]
            proved_parts.append(prove_rows(func, box, cols, part, "outside", claim.target, OUTSIDE_ROUNDS)[0])
            rows_done += part.shape[0]
            if progress is not None:
                # work = rows tried; the later claims get at most the rows not proved yet
                left = candidate.shape[0] - a - part.shape[0]
                later = (todo.size - sum(int(x.sum()) for x in proved_parts)) * (len(proofs) - n_done - 1)
                progress(rows_done / (rows_done + left + later))
        proved = np.concatenate(proved_parts)
        if proved.any():
            out[claim.rows[0]] = candidate[proved]
            todo = todo[~proved]
    if progress is not None:
        progress(1.0)
    return out


def paving_coverage(env: Any) -> Any:
    """What a paving payload asserts, for ``verify`` (:class:`robustpiezo.results.Coverage`).

    Required claims: :func:`paving_claims` of the stored spec. Checked against the boxes:
    the uncertain parameters the payload lists are the declared tolerances; the nominal
    values lie in them; counts and volumes are those of the boxes (computed as
    ``Paving.volume`` does: correctly rounded sums); every box lies in the design box and
    together they do not exceed it; the best inside box is an inside box. Informative:
    the boundary and outside boxes (an outside box is an existential statement whose
    parameter point the paving does not record), margins, run statistics.
    """
    from .results import Coverage, ResultError, exact_value

    cov = Coverage()
    p = env.payload
    where = f"{env.where}.payload"
    rec = p.get("spec")
    try:
        _check_record(rec)
        cov.required = paving_claims(rec)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        if isinstance(exc, ResultError):
            raise
        raise ResultError(f"{where}.spec: not a design spec record: {exc!r}") from None
    tols = env.tolerances
    for i, r in enumerate(rec["requirements"]):
        q = f"|{r['quantity']}|" if r["abs"] else r["quantity"]
        fixed = ", ".join(f"{k} = {x}" for k, x in r["inputs"].items())
        over = ", ".join(f"{k} in [{a}, {b}]" for k, (a, b) in r["over"].items())
        cov.statement.append(
            f"requirement {i}: {q} in [{r['at_least'] or '-inf'}, {r['at_most'] or 'inf'}] (SI)"
            + (f", {fixed}" if fixed else "")
            + (f", for every {over}" if over else "")
        )
    listed = p.get("uncertain")
    if not isinstance(listed, list) or sorted(map(str, listed)) != sorted(tols):
        cov.problems.append(f"payload.uncertain = {listed!r} but the declared tolerances are {sorted(tols)}")
    if sorted(rec["nominal"]) != sorted(tols):
        cov.problems.append(f"payload.spec.nominal names {sorted(rec['nominal'])}, the tolerances {sorted(tols)}")
    for k, x in rec["nominal"].items():
        if k in tols and not tols[k][0] <= exact_value(x, f"{where}.spec.nominal.{k}") <= tols[k][1]:
            cov.problems.append(f"payload.spec.nominal.{k} = {x} lies outside the declared tolerance of {k}")
    if rec["observer_nominal"] is not None:
        fixed = {
            **{k: float(x) for k, x in env.parameters.items()},
            **{k: float(Fraction(x)) for k, x in rec["nominal"].items()},
        }
        bad = sorted(k for k, x in fixed.items() if rec["observer_nominal"].get(k) != x)
        if bad:
            cov.problems.append(f"payload.spec.observer_nominal differs from the stored nominal values for {bad}")
    variables = rec["variables"]
    d = len(variables)
    if [v.get("name") for v in p.get("variables", [])] != [v["name"] for v in variables]:
        cov.problems.append("payload.variables do not name the spec's variables")
    else:
        # the payload's own copy of the variables (range, resolution, unit) is what a reader
        # of the boxes takes: it must be the spec's, in the SI unit of what it sets
        for j, (pv_, sv) in enumerate(zip(p["variables"], variables, strict=True)):
            target = (sv.get("targets") or [sv["name"]])[0]
            want = {
                "lo": sv["range"][0] if sv["range"] else None,
                "hi": sv["range"][1] if sv["range"] else None,
                "eps": sv["eps"],
                "unit": PARAMETERS[target].unit if target in PARAMETERS else None,
            }
            bad = sorted(k for k, x in want.items() if x is not None and pv_.get(k) != x)
            if bad:
                cov.problems.append(f"payload.variables[{j}] ({sv['name']}): {bad} are not the spec's")
    cont = [j for j, v in enumerate(variables) if v["choices"] is None]
    arrays = {}
    for key in ("inside", "boundary", "outside", "nominal_inside", "nominal_boundary"):
        arr = env.boxes(key)
        if arr.shape[0] and arr.shape[1] != d:
            raise ResultError(f"{where}.{key}: boxes of {arr.shape[1]} variables, the spec has {d}")
        arrays[key] = arr

    def volume(arr: np.ndarray) -> float:
        if arr.shape[0] == 0:
            return 0.0
        return math.fsum(np.prod(arr[:, cont, 1] - arr[:, cont, 0], axis=1))

    counts = {k: int(arrays[k].shape[0]) for k in ("inside", "boundary", "outside")}
    if p.get("counts") != counts:
        cov.problems.append(f"payload.counts = {p.get('counts')!r}, the boxes give {counts}")
    for key in ("inside", "boundary", "outside", "nominal_inside"):
        stated = p.get(f"{key}_volume")
        if key == "nominal_inside" and stated is None and p.get("nominal_inside") is None:
            continue
        if stated != volume(arrays[key]):
            cov.problems.append(f"payload.{key}_volume = {stated!r}, the boxes give {volume(arrays[key])!r}")
    lo = np.array([v["range"][0] if v["range"] else min(v["choices"]) for v in variables], dtype=float)
    hi = np.array([v["range"][1] if v["range"] else max(v["choices"]) for v in variables], dtype=float)
    for key, arr in arrays.items():
        if arr.shape[0] and ((arr[:, :, 0] < lo).any() or (arr[:, :, 1] > hi).any()):
            cov.problems.append(f"payload.{key}: a box leaves the design box")
    design = math.prod(float(hi[j] - lo[j]) for j in cont) * math.prod(
        len(v["choices"]) for v in variables if v["choices"] is not None
    )
    total = volume(arrays["inside"]) + volume(arrays["boundary"]) + volume(arrays["outside"])
    if total > design * (1 + 1e-9):
        cov.problems.append(f"the boxes' volumes add up to {total!r}, more than the design box's {design!r} (overlaps)")
    if p.get("complete") is True and total < design * (1 - 1e-9):
        # a complete paving classifies every design: boxes dropped from it (e.g. the inside
        # ones, which leaves a true but hollow paving) would leave part of the box unsaid
        cov.problems.append(
            f"payload.complete is true but the boxes' volumes add up to {total!r}, less than the design box's"
            f" {design!r} (a gap)"
        )
    best = p.get("best_inside_box")
    if (best is None) != (counts["inside"] == 0):
        cov.problems.append("payload.best_inside_box is missing or names a box while there is none inside")
    elif best is not None:
        try:
            row = np.array([best[v["name"]] for v in variables], dtype=float)
        except (KeyError, TypeError, ValueError):
            raise ResultError(f"{where}.best_inside_box: not a box of the spec's variables") from None
        if not np.all(arrays["inside"] == row, axis=(1, 2)).any():
            cov.problems.append("payload.best_inside_box is not one of the inside boxes")
    # outside boxes: each proof row is an outside box at a point of the declared ranges
    keys = {arrays["outside"][r].tobytes() for r in range(arrays["outside"].shape[0])}
    covered: set[bytes] = set()
    for i, r in enumerate(rec["requirements"]):
        key = f"outside_proof_{i}"
        arr = env.boxes(key)
        if not arr.shape[0] or sorted(rec["nominal"]) != sorted(tols):
            continue  # (a mismatch of the uncertain parameters is reported above)
        ranges = _point_ranges(rec, r, tols)
        if arr.shape[1] != d + len(ranges):
            raise ResultError(f"{where}.{key}: rows of {arr.shape[1]} columns, expected {d + len(ranges)}")
        pts = arr[:, d:, :]
        # v >= lo exactly iff v >= the smallest float >= lo (and <= hi likewise), for float v
        plo = np.array([numeric.exact_bounds(a)[1] for a, _ in ranges])
        phi = np.array([numeric.exact_bounds(b)[0] for _, b in ranges])
        if (pts[:, :, 0] != pts[:, :, 1]).any() or (pts[:, :, 0] < plo).any() or (pts[:, :, 0] > phi).any():
            cov.problems.append(f"payload.{key}: a point is not a single value inside the declared ranges")
        design_part = np.ascontiguousarray(arr[:, :d, :])
        rows = {design_part[j].tobytes() for j in range(design_part.shape[0])}
        if not rows <= keys:
            cov.problems.append(f"payload.{key}: a proof row is not an outside box")
        covered |= rows & keys
    cov.informative.append(
        f"boundary boxes; {len(keys) - len(covered)} of {len(keys)} outside boxes have no point proof "
        "(decided by the paving engine only; the others are re-proved by the outside_proof claims)"
    )
    cov.informative.append(
        "inside_margin, best_inside_box's choice, complete/stop_reason, levels, evaluations, elapsed_s, constraints"
    )
    return cov


def _check_record(rec: Any) -> None:
    """Raise ``ResultError`` unless ``rec`` has the shape :func:`_spec_record` writes."""
    from .results import ResultError

    w = "payload.spec"
    if not isinstance(rec, dict) or not {"variables", "requirements", "nominal", "observer_nominal"} <= set(rec):
        raise ResultError(f"{w}: missing or not an object with variables, requirements, nominal, observer_nominal")
    if not isinstance(rec["variables"], list) or not rec["variables"]:
        raise ResultError(f"{w}.variables: must be a non-empty list")
    for i, v in enumerate(rec["variables"]):
        ok = (
            isinstance(v, dict)
            and isinstance(v.get("name"), str)
            and isinstance(v.get("targets"), list)
            and v["targets"]
            and all(isinstance(t, str) and t in PARAMETERS for t in v["targets"])
        )
        rng, ch = v.get("range") if isinstance(v, dict) else None, v.get("choices") if isinstance(v, dict) else None
        ok = ok and (
            (
                isinstance(rng, list)
                and len(rng) == 2
                and all(_finite(x) for x in rng)
                and rng[0] <= rng[1]
                and ch is None
            )
            or (rng is None and isinstance(ch, list) and ch and all(_finite(x) for x in ch))
        )
        if not ok:
            raise ResultError(f"{w}.variables[{i}]: not a variable record (name, targets, range or choices)")
    if not isinstance(rec["requirements"], list) or not rec["requirements"]:
        raise ResultError(f"{w}.requirements: must be a non-empty list")
    for i, r in enumerate(rec["requirements"]):
        ok = (
            isinstance(r, dict)
            and isinstance(r.get("quantity"), str)
            and isinstance(r.get("abs"), bool)
            and isinstance(r.get("inputs"), dict)
            and isinstance(r.get("over"), dict)
            and all(isinstance(x, list) and len(x) == 2 for x in r["over"].values())
            and "at_least" in r
            and "at_most" in r
            and (r["at_least"] is not None or r["at_most"] is not None)
        )
        if not ok:
            raise ResultError(f"{w}.requirements[{i}]: not a requirement record")
    if not isinstance(rec["nominal"], dict):
        raise ResultError(f"{w}.nominal: must be an object")
    on = rec["observer_nominal"]
    if on is not None and not (isinstance(on, dict) and all(_finite(x) for x in on.values())):
        raise ResultError(f"{w}.observer_nominal: must be null or an object of numbers")


def _finite(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``robustpiezo design``."""
    parser.add_argument(
        "spec",
        nargs="?",
        help="design spec (TOML); default: the embedded actuator query. A spec with a [synthesis] table "
        "chooses tolerances: it prints their Pareto front (--plot: two of them, --json: re-checkable)",
    )
    parser.add_argument(
        "--eps",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a variable's resolution (SI units), e.g. --eps L=0.2e-3",
    )
    parser.add_argument("--json", metavar="PATH", nargs="?", const="-", help="write the paving as JSON (- = stdout)")
    parser.add_argument(
        "--json-boxes",
        choices=("auto", "inline", "side"),
        default=None,
        help="where --json FILE puts the box arrays: in the JSON (inline), in the side file FILE.boxes.npz next "
        "to it (side: a compact result, written and read fast; verify finds it), or auto (default: side above "
        "500000 numbers); --json - (stdout) is always inline, streamed",
    )
    parser.add_argument("--npz", metavar="PATH", help="write the box arrays as .npz")
    parser.add_argument("--plot", metavar="PNG", nargs="?", const="design.png", help="draw the paving")
    parser.add_argument("--axes", metavar="X,Y", help="variables of the plot (default: the first two)")
    parser.add_argument(
        "--max-seconds", default=None, metavar="S", help="stop early after S > 0 seconds (a partial paving)"
    )
    parser.add_argument(
        "--allow-partial",
        action="store_true",
        help="let a partial paving (time limit, Ctrl-C) replace existing output files (default: refused)",
    )
    parser.add_argument(
        "--progress",
        action="store_true",
        help="progress lines on stderr (fraction done, time left) for the paving, the refinement and the writing "
        "(default: when stderr is a terminal)",
    )
    parser.add_argument(
        "--workers",
        type=_int_argument,
        default=0,
        help="local worker processes for the sub-pavings of a large query (default 0: every core; "
        f"1: this process only; at most {max_workers()}; more than the cores available are capped at that number)",
    )
    parser.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the sub-pavings on the dask.distributed cluster of this scheduler, e.g. tcp://HOST:8786 "
        "(needs robustpiezo[distributed]); the same paving as on local processes",
    )


def _check_arguments(args: argparse.Namespace, spec: DesignSpec) -> float | None:
    """Refuse bad options and unwritable outputs before any work; the time limit (s) or None."""
    from .files import check_figure_format, check_output

    max_seconds = None
    if args.max_seconds is not None:
        max_seconds = inputs.finite_float(args.max_seconds, "--max-seconds", "s", positive=True)
    if not 0 <= args.workers <= max_workers():
        raise InputError("--workers", args.workers, "", f"must be in [0, {max_workers()}] (0: every core)")
    if getattr(args, "scheduler", None) is not None:
        from .paving.executors import check_address

        check_address(args.scheduler)  # the syntax now; whether it answers, when the paving starts
    if args.axes is not None:
        if args.plot is None:
            raise InputError("--axes", args.axes, "", "needs --plot (the axes of the plot)")
        axes = args.axes.split(",")
        names = [v.name for v in spec.variables]
        if len(axes) != 2 or len(set(axes)) != 2 or not set(axes) <= set(names):
            raise InputError("--axes", inputs.shown(args.axes), "", f"must be X,Y: two different variables of {names}")
    outputs = {}
    boxes = getattr(args, "json_boxes", None)
    if boxes is not None and args.json is None:
        raise InputError("--json-boxes", boxes, "", "needs --json FILE (where the result goes)")
    if boxes == "side" and args.json == "-":
        raise InputError("--json-boxes", boxes, "", "needs --json FILE: a side file cannot go to stdout")
    if args.json == "-" and _stdout_closed():
        raise InputError("--json", "-", "", "stdout is closed: nowhere to write the JSON")
    for option, path in (("--json", args.json), ("--json side file", None), ("--npz", args.npz), ("--plot", args.plot)):
        if option == "--json side file":
            path = _side_path(args)  # once --json is known to be a file name
        if path is not None and not (option == "--json" and path == "-"):
            target = check_output(path, option)
            if target in outputs.values():
                raise InputError(option, path, "", "is also the path of another output")
            outputs[option] = target
    if args.plot is not None:
        check_figure_format(args.plot)
    return max_seconds


def _stdout_closed() -> bool:
    """Whether stdout is closed (``>&-``: Python then sets ``sys.stdout`` to None)."""
    try:
        return sys.stdout is None or sys.stdout.closed
    except (AttributeError, ValueError):
        return True


def _side_path(args: argparse.Namespace) -> str | None:
    """The side file ``--json FILE`` may write (``FILE.boxes.npz``), unless ``--json-boxes inline``
    or stdout; checked before the paving, whether or not ``auto`` then writes it."""
    from .paving.storage import side_file_path

    if args.json is None or args.json == "-" or getattr(args, "json_boxes", None) == "inline":
        return None
    return str(side_file_path(args.json))


def _use_side_file(boxes: str, pv: paving.Paving) -> bool:
    """Whether the box arrays go to the side file: ``boxes`` ``"side"``, or ``"auto"`` and
    more numbers than :data:`robustpiezo.paving.storage.SIDE_THRESHOLD`."""
    from .paving.storage import SIDE_THRESHOLD

    if boxes not in ("auto", "inline", "side"):
        raise ValueError(f"boxes = {boxes!r}: must be 'auto', 'inline' or 'side'")
    if boxes != "auto":
        return boxes == "side"
    arrays = (pv.inside, pv.boundary, pv.outside, pv.nominal_inside, pv.nominal_boundary)
    return sum(a.size for a in arrays if a is not None) > SIDE_THRESHOLD


def write_paving_result(
    spec: DesignSpec,
    pv: paving.Paving,
    path: str | os.PathLike[str],
    *,
    boxes: str = "auto",
    progress: bool = False,
) -> tuple[Path, ...]:
    """Write the paving's result to ``path`` (JSON), atomically; the files written.

    ``boxes``: ``"inline"``: one JSON holding every box (:func:`paving_result`);
    ``"side"``: the compact form, the envelope in ``path`` and the box arrays in the side
    file ``path``'s ``.boxes.npz`` (:func:`paving_result_compact`,
    :mod:`robustpiezo.paving.storage`), both files or neither; ``"auto"``: the side file
    above :data:`~robustpiezo.paving.storage.SIDE_THRESHOLD` numbers. ``progress``: lines
    on stderr for the outside proofs and the side file (fraction, time left)."""
    from .files import transaction, write_stream
    from .paving.storage import side_file_path, write_side_file
    from .progress import Progress
    from .results import write_result

    if not _use_side_file(boxes, pv):
        with transaction():
            proofs = Progress("writing: outside proofs") if progress else None
            envelope, arrays = paving_result_inline_parts(spec, pv, None if proofs is None else proofs.update)
            if proofs is not None:
                proofs.close()

            def write(fh: IO[bytes]) -> None:  # write_result's text (indent=1), streamed
                label = f"writing: {path}" if progress else ""
                write_paving_json(lambda text: fh.write(text.encode()), envelope, arrays, indent=1, label=label)

            write_stream(path, write)
        return (Path(path),)
    side = side_file_path(path)
    with transaction():  # the side file first: renamed before the JSON that names it
        proofs = Progress("writing: outside proofs") if progress else None
        result, arrays = paving_result_compact(spec, pv, side.name, None if proofs is None else proofs.update)
        if proofs is not None:
            proofs.close()
        line = Progress(f"writing: {side}") if progress else None

        def report(done: int, total: int) -> None:
            if line is not None:
                line.update(total and done / total, f"{done / 1e6:.1f}/{total / 1e6:.1f} MB", force=done == total)
                if done == total:
                    line.close()

        write_side_file(side, arrays, report)
        write_result(path, result)
    return Path(path), side


def _existing_outputs(args: argparse.Namespace) -> list[str]:
    paths = (args.json, _side_path(args), args.npz, args.plot)
    return [p for p in paths if p and p != "-" and os.path.exists(p)]


def run(args: argparse.Namespace) -> int:
    """``robustpiezo design``: pave the spec, print a summary, export and plot on request.

    Every option and output path is checked before the paving starts; the outputs are
    written together at the end (all or none, :func:`robustpiezo.files.transaction`). A
    partial paving (``--max-seconds``, Ctrl-C) does not replace existing files unless
    ``--allow-partial``; after Ctrl-C the exit status is 130.
    """
    from .files import transaction
    from .progress import Progress, wanted

    spec = load(args.spec)
    if not isinstance(spec, DesignSpec):  # a [synthesis] spec: the tolerance front
        from .tolerances import run_spec

        return run_spec(args, spec)
    if args.eps:
        overrides = {}
        units = {v.name: PARAMETERS[v.targets()[0]].unit for v in spec.variables if v.targets()[0] in PARAMETERS}
        for item in args.eps:
            name, _, value = item.partition("=")
            name = name.strip()
            unit = units.get(name, "SI unit")
            if name in overrides:  # which one was meant: refused, not the last taken
                raise InputError(f"--eps {name}", inputs.shown(value), unit, "given twice")
            overrides[name] = inputs.finite_float(value, f"--eps {name}", unit, positive=True)
        names = {v.name for v in spec.variables}
        bad = set(overrides) - names
        if bad:
            raise SpecError(f"--eps: unknown variable(s) {sorted(bad)}; known: {sorted(names)}")
        discrete = sorted(v.name for v in spec.variables if v.choices is not None and v.name in overrides)
        if discrete:
            raise SpecError(f"--eps {discrete[0]}: a discrete variable (choices) has no resolution")
        spec = DesignSpec(
            spec.name,
            tuple(
                VariableSpec(v.name, v.range, overrides.get(v.name, v.eps), v.choices, v.display, v.sets)
                for v in spec.variables
            ),
            spec.requirements,
            spec.tolerances,
            spec.source,
            spec.param_splits,
        )
    max_seconds = _check_arguments(args, spec)
    show_progress = wanted(args.progress)
    pv = solve(
        spec,
        max_seconds=max_seconds,
        progress=show_progress,
        workers=args.workers or None,
        scheduler=getattr(args, "scheduler", None),
    )
    out = sys.stdout if args.json != "-" else sys.stderr
    print(
        f"{pv.name}: {len(pv.variables)} variables, {len(pv.constraints)} constraints, "
        f"uncertain: {', '.join(pv.uncertain) or '(none)'}",
        file=out,
    )
    for c in spec.problem().constraints:  # (the paving keeps only their float text)
        print(f"  require {requirement_text(c)}", file=out)
    for line in summary_lines(pv):
        print(line, file=out)
    print(f"  {'complete' if pv.complete else 'PARTIAL'}: {pv.stop_reason}; {pv.elapsed:.2f} s", file=out)
    field_warning = drive_field_warning(spec, pv)
    if field_warning:
        print(f"  {field_warning}", file=sys.stderr)
    interrupted = pv.stop_reason.startswith("interrupted")
    existing = _existing_outputs(args)
    if not pv.complete and existing and not args.allow_partial:
        print(
            f"robustpiezo design: the paving is partial ({pv.stop_reason}); not replacing {', '.join(existing)} "
            "(--allow-partial to replace them)",
            file=sys.stderr,
        )
        return 130 if interrupted else 1
    if interrupted and not args.allow_partial and (args.json or args.npz or args.plot):
        print(
            "robustpiezo design: interrupted (Ctrl-C); no output written (--allow-partial to keep it)", file=sys.stderr
        )
        return 130
    notes: list[tuple[str, Any]] = []
    to_stdout = None
    with transaction():  # every file or none; nothing before the paving is done
        if args.json == "-":  # the claims proved now; the text streamed once the files are in place
            proofs = Progress("writing: outside proofs") if show_progress else None
            to_stdout = paving_result_inline_parts(spec, pv, None if proofs is None else proofs.update)
            if proofs is not None:
                proofs.close()
        elif args.json:
            from .results import verify_hint

            boxes = "inline" if _side_path(args) is None else (getattr(args, "json_boxes", None) or "auto")
            written = write_paving_result(spec, pv, args.json, boxes=boxes, progress=show_progress)
            if len(written) > 1:
                notes.append((f"  result: {args.json} with its box arrays in {written[1]}", out))
                notes.append((f"  {verify_hint(args.json)}", out))
            else:
                notes.append((f"  result: {args.json} {verify_hint(args.json)}", out))
        if args.npz:
            pv.save_npz(args.npz)
        if args.plot:
            axes = args.axes.split(",") if args.axes else [None, None]
            pv.plot(args.plot, x=axes[0], y=axes[1] if len(axes) > 1 else None)
            notes.append((f"  plot: {args.plot}", out))
    if to_stdout is not None and not _stream_to_stdout(*to_stdout, label="writing: stdout" if show_progress else ""):
        return 130
    for note, stream in notes:
        print(note, file=stream)
    return 130 if interrupted else 0


def _stream_to_stdout(envelope: Mapping[str, Any], arrays: Mapping[str, np.ndarray], label: str) -> bool:
    """``--json -``: the inline result streamed to stdout (:func:`write_paving_json`: the
    text of ``json.dumps(paving_result(...), sort_keys=True)`` and a newline). Once the
    first piece is out, an error cannot take it back: Ctrl-C or a reader that goes away
    (broken pipe) ends with a message saying that stdout holds an incomplete JSON.
    Returns False after Ctrl-C (exit status 130)."""
    from .files import OutputError

    try:
        write_paving_json(sys.stdout.write, envelope, arrays, label=label)
        sys.stdout.flush()
        return True
    except BrokenPipeError:
        with contextlib.suppress(OSError, ValueError, AttributeError):
            # Python's advice (signal module, "Note on SIGPIPE"): point stdout at
            # /dev/null, so that the flush at exit does not fail a second time
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        raise OutputError(
            "--json -: stdout was closed by its reader (broken pipe); the JSON it got is incomplete"
        ) from None
    except KeyboardInterrupt:
        print(
            "robustpiezo design: interrupted while writing the JSON to stdout; what it holds is incomplete",
            file=sys.stderr,
        )
        return False


# ---------------------------------------------------------------------------------
# the printed summary: every number on the side of its claim
# ---------------------------------------------------------------------------------


def _display(v: paving.Variable) -> tuple[str, int]:
    """A variable's display unit and its exact power of ten (an SI unit the formatter
    does not list is shown unscaled)."""
    unit = display_unit(v.display_unit or v.unit)
    try:
        return unit, unit_exponent(unit)
    except ValueError:
        if v.display_scale != 1.0:
            raise
        return unit, 0


def exact_volume(pv: paving.Paving, boxes: np.ndarray | None) -> Fraction:
    """The exact sum of the volumes of ``boxes`` (SI units, over the continuous variables).

    ``Paving.volume`` sums rounded float products (right to the last bit or so, but not
    a bound); a printed volume that claims a bound needs the exact value. Each float is
    ``M * 2**(e - 53)`` with an integer ``M`` (``np.frexp``, exact), so per column the
    end points are integers times one power of two, their differences and the products
    over the columns are exact integers, and so is the sum.
    """
    if boxes is None or boxes.shape[0] == 0:
        return Fraction(0)
    cols = [j for j, v in enumerate(pv.variables) if not v.discrete]
    widths, scale = [], Fraction(1)
    for j in cols:
        mant, expo = np.frexp(boxes[:, j, :])
        m = (mant * 2.0**53).astype(np.int64)  # exact: a double's mantissa has 53 bits
        base = int(expo.min()) - 53
        shift = expo.astype(np.int64) - 53 - base
        if int(shift.max()) <= 9:  # 2**53 * 2**9 < 2**63: int64 holds every value exactly
            ints = m << shift
            widths.append((ints[:, 1] - ints[:, 0]).tolist())
        else:  # a range over many binades: Python integers
            lo = [int(a) << int(b) for a, b in zip(m[:, 0].tolist(), shift[:, 0].tolist(), strict=True)]
            hi = [int(a) << int(b) for a, b in zip(m[:, 1].tolist(), shift[:, 1].tolist(), strict=True)]
            widths.append([h - lo_ for h, lo_ in zip(hi, lo, strict=True)])
        scale *= Fraction(2) ** base
    return sum((math.prod(row) for row in zip(*widths, strict=True)), 0) * scale


def requirement_text(c: paving.Constraint) -> str:
    """What an inside box is proved to meet (``Constraint.text``: ``lo`` rounded down,
    ``hi`` rounded up, SI units)."""
    return c.text


def summary_lines(pv: paving.Paving) -> list[str]:
    """The volumes and the best inside box of a paving as text, each rounded on the side
    of the claim it makes (:mod:`robustpiezo.formatting`): the inside volume is a lower
    bound of the robust feasible set's volume (rounded down), inside + boundary an upper
    bound (rounded up), the outside volume a lower bound of the infeasible volume (down),
    the boundary an upper bound of the undecided volume (up); the best inside box is
    printed inward (every point of the printed box lies in the proved box)."""
    cont = [v for v in pv.variables if not v.discrete]
    units = [_display(v) for v in cont]
    powers: dict[str, int] = {}  # "µm*µm" is shown as "µm^2"
    for u, _ in units:
        powers[u] = powers.get(u, 0) + 1
    unit = "*".join(u if n == 1 else f"{u}^{n}" for u, n in powers.items())
    exponent = sum(k for _, k in units)

    def scaled(v: Fraction) -> Fraction:  # SI volume -> display units, exactly
        return v / Fraction(10) ** exponent

    def vol(boxes: np.ndarray | None, rounding: Rounding) -> str:
        return format_number(scaled(exact_volume(pv, boxes)), rounding=rounding, digits=6)

    inside, boundary = exact_volume(pv, pv.inside), exact_volume(pv, pv.boundary)
    robust = format_interval(scaled(inside), scaled(inside + boundary), kind="outer", digits=6)
    lines = [
        f"  inside   {vol(pv.inside, 'down'):>12} {unit}  ({len(pv.inside)} boxes; robust volume >= this)",
        f"  boundary {vol(pv.boundary, 'up'):>12} {unit}  ({len(pv.boundary)} boxes; undecided volume <= this)",
        f"  outside  {vol(pv.outside, 'down'):>12} {unit}  ({len(pv.outside)} boxes; proved-infeasible volume >= this)",
        f"  robust volume in {robust} {unit} (inside rounded down, inside + boundary rounded up)",
    ]
    if pv.nominal_inside is not None:
        nominal = vol(pv.nominal_inside, "down")
        lines.append(f"  nominal inside {nominal} {unit} (nominal volume >= this: designs that work for nominal parts)")
    best = pv.best_inside_box()
    if best:
        parts = []
        for v in pv.variables:
            u, k = _display(v)
            lo, hi = best[v.name]
            scale = Fraction(10) ** k
            if v.discrete or lo == hi:  # a choice: the float of the value the spec wrote
                parts.append(f"{v.name} = {format_number(Fraction(lo) / scale, rounding='nearest', trim=True)} {u}")
                continue
            text = format_interval(Fraction(lo) / scale, Fraction(hi) / scale, kind="inner", digits=6)
            parts.append(f"{v.name} in {text} {u}")
        lines.append(f"  best inside box (largest margin; printed inward): {', '.join(parts)}")
    return lines
