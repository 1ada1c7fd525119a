"""The problem description: design variables, uncertain parameters, constraints, the query.

Plain data (frozen dataclasses, SI units) that every other part of the engine reads; the
statuses a box can get are defined here too."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from ..formatting import format_number
from ..intervals import Interval
from ..plan import _constant_key, cached_plan

# ``plan`` and ``formatting`` are imported here, with the engine, not on first use: a
# first use is inside the first ``pave`` of a process (the plan of a model quantity;
# the hull's drive-field warning formats an interval), which would otherwise pay the
# modules' import (their compilation, where no bytecode is cached) on every fresh run

__all__ = ["BOUNDARY", "INSIDE", "OUTSIDE", "Constraint", "ModelQuantity", "Problem", "Uncertain", "Variable"]

#: status of a box: every design of it meets every constraint for every part (INSIDE),
#: none does for some part (OUTSIDE), undecided or unfinished (BOUNDARY)
INSIDE, OUTSIDE, BOUNDARY = 1, -1, 0


@dataclass(frozen=True)
class Variable:
    """One design variable.

    ``lo, hi``: the range in SI ``unit``; ``eps``: the resolution in the same unit (a box
    narrower than ``eps`` in every variable is not bisected further). ``choices``: a finite
    set of values instead of a range (then ``lo, hi, eps`` are ignored and derived).
    ``display_unit``/``display_scale``: how plots and tables show the variable
    (value_in_display = value / display_scale, e.g. ``"mm", 1e-3``).
    """

    name: str
    lo: float
    hi: float
    eps: float
    unit: str = ""
    display_unit: str | None = None
    display_scale: float = 1.0
    choices: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if self.choices is not None:
            if len(self.choices) == 0:
                raise ValueError(f"variable {self.name}: empty set of choices")
            vals = [float(c) for c in self.choices]
            if any(not math.isfinite(v) for v in vals):
                raise ValueError(f"variable {self.name}: non-finite choice in {self.choices!r} {self.unit}")
            object.__setattr__(self, "choices", tuple(sorted(set(vals))))
            object.__setattr__(self, "lo", min(vals))
            object.__setattr__(self, "hi", max(vals))
            object.__setattr__(self, "eps", math.inf)
            return
        lo, hi, eps = float(self.lo), float(self.hi), float(self.eps)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError(f"variable {self.name}: range [{lo!r}, {hi!r}] {self.unit} is not finite")
        if not lo < hi:
            raise ValueError(f"variable {self.name}: empty or inverted range [{lo!r}, {hi!r}] {self.unit}")
        if not (eps > 0 and math.isfinite(eps)):
            raise ValueError(f"variable {self.name}: eps = {eps!r} {self.unit} must be > 0 and finite")
        if eps > hi - lo:
            raise ValueError(
                f"variable {self.name}: eps = {eps!r} {self.unit} is larger than the range width {hi - lo!r}"
            )
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "eps", eps)

    @property
    def discrete(self) -> bool:
        return self.choices is not None

    @property
    def label(self) -> str:
        unit = self.display_unit if self.display_unit is not None else self.unit
        return f"{self.name} [{unit}]" if unit else self.name


@dataclass(frozen=True)
class Uncertain:
    """An uncertain parameter ``p`` in ``[lo, hi]`` (SI unit), quantified "for every p".

    ``lo, hi`` enclose the true range (outer, used by the inside test). ``inner_lo,
    inner_hi`` are floats proved to lie in the true range (used to pick the points ``p*``
    of the outside test); they default to ``lo, hi`` when those are the exact range.
    ``nominal``: the nominal value (an enclosure), used by the nominal paving.
    """

    name: str
    lo: float
    hi: float
    inner_lo: float | None = None
    inner_hi: float | None = None
    nominal: Any = None
    unit: str = ""

    def __post_init__(self) -> None:
        lo, hi = float(self.lo), float(self.hi)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
            raise ValueError(f"uncertain parameter {self.name}: bad range [{lo!r}, {hi!r}] {self.unit}")
        ilo = lo if self.inner_lo is None else float(self.inner_lo)
        ihi = hi if self.inner_hi is None else float(self.inner_hi)
        if ilo > ihi:  # a 1-ulp range whose inner rounding crosses: use the midpoint
            ilo = ihi = 0.5 * lo + 0.5 * hi
        if not (lo <= ilo <= ihi <= hi):
            raise ValueError(f"uncertain parameter {self.name}: inner [{ilo!r}, {ihi!r}] not inside [{lo!r}, {hi!r}]")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        object.__setattr__(self, "inner_lo", ilo)
        object.__setattr__(self, "inner_hi", ihi)
        if self.nominal is None:
            object.__setattr__(self, "nominal", Interval(lo + 0.5 * (hi - lo)))


GradientFn = Callable[[Mapping[str, Any], Sequence[str]], tuple[Any, dict[str, Any]]]


@dataclass(frozen=True)
class Constraint:
    """``lo <= func(p) <= hi`` for every uncertain parameter and every ``forall`` input.

    ``func`` takes ONE mapping (design variables, uncertain parameters, fixed values and
    this constraint's ``given``/``forall`` inputs, all by name) and is written once for
    every number kind (it is called with ``Interval`` arrays of shape ``(n,)``).
    ``given``: fixed inputs of this constraint (e.g. ``{"u": 100}``), floats or
    ``Interval`` enclosures. ``forall``: extra universally quantified inputs, e.g. the
    stroke ``{"y": (-ymax, ymax)}`` or the horizon ``{"t": (0, T)}``, as ``Uncertain``
    or ``(lo, hi)`` pairs. ``gradient``: optional ``(mapping, wrt) -> (value, partials)``
    hook with the contract of ``robustpiezo.autodiff.value_and_gradient`` for this
    function; ``use_gradient=False`` disables monotonicity for this constraint. ``unit``
    and ``scale`` describe the quantity (``scale`` normalises margins).
    """

    name: str
    func: Callable[[Mapping[str, Any]], Any]
    lo: float = -math.inf
    hi: float = math.inf
    unit: str = ""
    given: Mapping[str, Any] = field(default_factory=dict)
    forall: Mapping[str, Any] = field(default_factory=dict)
    gradient: GradientFn | None = None
    use_gradient: bool = True
    scale: float | None = None
    description: str = ""

    def __post_init__(self) -> None:
        lo, hi = float(self.lo), float(self.hi)
        if math.isnan(lo) or math.isnan(hi) or lo > hi or (lo == -math.inf and hi == math.inf):
            raise ValueError(f"constraint {self.name}: target [{lo!r}, {hi!r}] {self.unit} is empty or void")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)
        fa = {}
        for k, v in self.forall.items():
            fa[k] = v if isinstance(v, Uncertain) else Uncertain(k, *(float(b) for b in v))
        object.__setattr__(self, "forall", fa)
        if self.scale is None:
            finite = [abs(b) for b in (lo, hi) if math.isfinite(b) and b != 0]
            object.__setattr__(self, "scale", max(finite) if finite else 1.0)

    @property
    def text(self) -> str:
        """What an inside box is proved to meet (SI units): ``g >= lo`` printed with ``lo``
        rounded down, ``g <= hi`` with ``hi`` rounded up (6 digits), so the text never
        claims a stricter requirement than the one proved."""
        def lower(x: float) -> str:
            return format_number(x, rounding="down", digits=6, trim=True)

        def upper(x: float) -> str:
            return format_number(x, rounding="up", digits=6, trim=True)

        if self.hi == math.inf:
            text = f"{self.name} >= {lower(self.lo)}"
        elif self.lo == -math.inf:
            text = f"{self.name} <= {upper(self.hi)}"
        else:
            text = f"{self.name} in [{lower(self.lo)}, {upper(self.hi)}]"
        return f"{text} {self.unit}".rstrip()


@dataclass(frozen=True)
class Problem:
    """A robust design query: variables, constraints, uncertain box, fixed values.

    ``fixed`` maps the remaining parameters to floats or ``Interval`` enclosures (not
    quantified: an enclosure of one known value). ``param_splits`` cuts the listed
    uncertain parameters, and the listed ``forall`` inputs of the constraints (e.g. the
    stroke ``y`` or the horizon ``t``), into that many pieces: a box is inside when it is
    inside on every piece, outside when a point of one piece violates on the whole box.
    """

    variables: tuple[Variable, ...]
    constraints: tuple[Constraint, ...]
    uncertain: tuple[Uncertain, ...] = ()
    fixed: Mapping[str, Any] = field(default_factory=dict)
    param_splits: Mapping[str, int] = field(default_factory=dict)
    name: str = "design query"

    def __post_init__(self) -> None:
        object.__setattr__(self, "variables", tuple(self.variables))
        object.__setattr__(self, "constraints", tuple(self.constraints))
        object.__setattr__(self, "uncertain", tuple(self.uncertain))
        if not self.variables:
            raise ValueError("problem: no design variable")
        if not self.constraints:
            raise ValueError("problem: no constraint")
        names = [v.name for v in self.variables]
        if len(set(names)) != len(names):
            raise ValueError(f"problem: duplicate variable names {names}")
        clash = set(names) & ({u.name for u in self.uncertain} | set(self.fixed))
        if clash:
            raise ValueError(f"problem: {sorted(clash)} are both design variables and parameters")
        quantified = {u.name for u in self.uncertain} | {k for c in self.constraints for k in c.forall}
        for k, n in self.param_splits.items():
            if k not in quantified:
                raise ValueError(f"param_splits: {k!r} is not an uncertain parameter nor a forall input")
            if int(n) < 1:
                raise ValueError(f"param_splits[{k}] = {n!r} must be >= 1")

    def nominal(self) -> Problem:
        """The same query with every uncertain parameter fixed at its nominal value.

        The splits of the ``forall`` inputs are kept (they stay quantified)."""
        fixed = dict(self.fixed)
        fixed.update({u.name: u.nominal for u in self.uncertain})
        inputs = {k for c in self.constraints for k in c.forall}
        splits = {k: n for k, n in self.param_splits.items() if k in inputs and k not in fixed}
        return Problem(self.variables, self.constraints, (), fixed, splits, self.name + " (nominal)")


@dataclass(frozen=True)
class ModelQuantity:
    """A constraint function named by data: the model quantity ``quantity`` (a name of
    :data:`robustpiezo.model.QUANTITIES`) of the paving's mapping.

    ``sets`` maps a model parameter to the design variable that gives its value (e.g.
    ``{"hah": "h", "hal": "h"}`` for a symmetric stack); ``given`` fixes inputs of this
    constraint only (floats or ``Interval`` enclosures, SI units; they override the
    mapping); ``absolute`` constrains ``|quantity|``. Plain data, so it pickles by value:
    the form a constraint takes to run on worker processes or a dask cluster (the model
    functions themselves are closures, which the standard pickle refuses). The unit of
    the result is the quantity's (``QUANTITIES[quantity].unit``).
    """

    quantity: str
    sets: Mapping[str, str] = field(default_factory=dict)
    given: Mapping[str, Any] = field(default_factory=dict)
    absolute: bool = False

    def __post_init__(self) -> None:
        from ..model import QUANTITIES

        if self.quantity not in QUANTITIES:
            raise ValueError(f"ModelQuantity: unknown quantity {self.quantity!r}; known: {sorted(QUANTITIES)}")
        object.__setattr__(self, "sets", dict(self.sets))
        object.__setattr__(self, "given", dict(self.given))

    def _model_mapping(self, p: Mapping[str, Any]) -> dict[str, Any]:
        """The model's parameter mapping from the paving's mapping ``p``."""
        from ..parameters import PARAMETERS

        # the paving's variable names (e.g. h, which sets hah and hal) are no parameters
        full = {**{k: v for k, v in p.items() if k in PARAMETERS}, **self.given}
        for target, var in self.sets.items():
            full[target] = p[var]
        return full

    def _evaluate(self, func: Callable[[Mapping[str, Any]], Any], p: Mapping[str, Any]) -> Any:
        from .. import numeric

        out = func(self._model_mapping(p))
        return numeric.abs(out) if self.absolute else out

    def __call__(self, p: Mapping[str, Any]) -> Any:
        from ..model import QUANTITIES

        return self._evaluate(QUANTITIES[self.quantity].func, p)

    def prechecked(self, hull: Mapping[str, Any]) -> Callable[[Mapping[str, Any]], Any] | None:
        """This quantity without the per-call parameter checks, once the mapping ``hull``
        has passed them, specialised to the query (:class:`robustpiezo.plan.Plan`);
        ``None`` when the checks refuse ``hull`` (then every call checks, as before).

        Sound for a caller whose every mapping holds, per name, values that ``hull``'s
        value encloses, of the same kinds, in arrays of one shape: the checks
        (:func:`~robustpiezo.physics._checks.check_parameter_values`: known names, a
        number kind, every value finite, of its sign and inside its plausible range,
        shapes that broadcast) are predicates on the set of values a parameter may take,
        so a value set inside a set that passes passes too; and they compute nothing,
        so the results are the same, bit for bit. The paving is such a caller: every
        mapping it evaluates holds sub-boxes, faces, centres and corners of the design
        box times the uncertain box (``hull``), the same fixed values, and kernel
        intervals or AD numbers over them, all of the batch's shape ``(n,)``.

        The plan (:mod:`robustpiezo.plan`) folds what depends on the fixed values only
        and checks the physics' derived values once, on ``hull``; it gives the unchecked
        evaluation's results bit for bit, and is that evaluation for a mapping of another
        query. The names it traces are those whose ``hull`` value is an interval wider
        than a rounded decimal (:func:`_traced_names`); a misjudged name costs speed
        only (a fixed name traced is not folded; a traced name taken for fixed makes the
        plan fall back to the direct evaluation). Without a plan (the physics reads a
        recorded value for more than a check) the unchecked evaluation runs.
        """
        from ..model import QUANTITIES
        from ..physics._checks import check_parameter_values

        try:
            check_parameter_values(self._model_mapping(hull))
        except (KeyError, TypeError, ValueError):  # refused or incomplete: check per call
            return None
        unchecked = QUANTITIES[self.quantity].unchecked

        def direct(p: Mapping[str, Any]) -> Any:
            return self._evaluate(unchecked, p)

        key = self._plan_key()
        if key is None:
            return direct
        plan = cached_plan(key, direct, hull, _traced_names(hull), direct, (_rebuilt_evaluator, (self, dict(hull))))
        return plan if plan is not None else direct

    def _plan_key(self) -> Any:
        """A hashable description of this quantity (None: a given value without one)."""
        given = []
        for k in sorted(self.given):
            ck = _constant_key(self.given[k], [])
            if ck[0] == "o":
                return None
            given.append((k, ck))
        return (self.quantity, tuple(sorted(self.sets.items())), tuple(given), self.absolute)


def _traced_names(hull: Mapping[str, Any]) -> list[str]:
    """The names of ``hull`` that vary within the query: intervals wider than the
    enclosure of a decimal (a few ulps: a fixed value ``interval("0.1")`` is one)."""
    out = []
    for k, v in hull.items():
        if isinstance(v, Interval) and v.shape == ():
            lo, hi = float(v.lo), float(v.hi)
            if lo < hi and hi - lo > 1e-12 * max(abs(lo), abs(hi)):
                out.append(k)
    return out


def _rebuilt_evaluator(quantity: ModelQuantity, hull: Mapping[str, Any]) -> Callable[[Mapping[str, Any]], Any] | None:
    """:meth:`ModelQuantity.prechecked` again (how a plan unpickles: rebuilt from its data)."""
    return quantity.prechecked(hull)
