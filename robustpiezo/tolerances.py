"""Tolerance synthesis: the largest tolerances for which a spec holds for every part (SI units).

The design variables are *tolerances*: half-widths ``r_i`` of chosen parameters. A part
within tolerance ``r`` has ``p = p0 * (1 + r * delta)`` (relative, ``r`` dimensionless) or
``p = p0 + r * delta`` (absolute, ``r`` in the parameter's SI unit), ``delta in [-1, 1]``
(:func:`toleranced`, written once for every number kind). A tolerance vector ``r`` is
*feasible* when every requirement holds for every part with ``|delta_i| <= 1`` and every
value of the other uncertain inputs of the base box.

Monotonicity (why corner checks suffice). If ``r <= r'`` componentwise, the set of parts
within ``r`` is contained in the set within ``r'`` (``p0 (1 + r delta)`` with
``|delta| <= 1`` is ``p0 (1 + r' delta')`` with ``delta' = r delta / r'``, ``|delta'| <= 1``),
so ``r'`` feasible implies ``r`` feasible, and ``r`` infeasible implies ``r'`` infeasible.
Hence for a box ``[r_lo, r_hi]`` of tolerance vectors:

- every point is feasible iff its upper corner ``r_hi`` is (*inside*): one robust check,
  the bound engine's guaranteed outer enclosure (:func:`robustpiezo.bounds.bound_many`)
  of each requirement over ``delta in [-1, 1]^n`` with ``r = r_hi`` lies in the spec;
- every point is infeasible if its lower corner ``r_lo`` is proved infeasible
  (*outside*): the bound engine's inner enclosure is attained by parts of that box
  (see ``bounds``), so an inner end beyond the spec is a real counterexample part,
  which lies within every ``r >= r_lo``.

So the feasible set is a down-set (a staircase) and :func:`synthesize` paves it by
bisection with only corner checks (cached, and a corner dominated by a proved one is
decided without a check); the Pareto front, the largest tolerances that work, is the
set of maximal feasible corners found. A box neither proved is bisected along its
widest side (relative to ``eps``) until every side is below ``eps``: then it is
*boundary*. If the spec fails even for exactly known parts (``r = 0``, checked first),
the result is :class:`InfeasibleAtZero`, naming the binding requirement.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

from . import inputs, numeric
from .bounds import Enclosure, bound_many
from .errors import InputError
from .formatting import display_unit, format_lower, format_upper, to_unit_float, unit_exponent
from .inputs import exact_number, exact_range, plausible
from .intervals import Interval, interval

__all__ = [
    "SYNTHESIS_ENTRY_KEYS",
    "SYNTHESIS_TOP_KEYS",
    "Corner",
    "Front",
    "InfeasibleAtZero",
    "Requirement",
    "ToleranceBox",
    "ToleranceSpec",
    "ToleranceVariable",
    "constraint_text",
    "counterexample_claims",
    "front_claims",
    "front_coverage",
    "front_result",
    "run_spec",
    "spec_from_mapping",
    "synthesize",
    "toleranced",
]

Function = Callable[[Mapping[str, Any]], Any]


def toleranced(p0: Any, r: Any, delta: Any, kind: str) -> Any:
    """A part's parameter within tolerance ``r``: ``p0 (1 + r delta)`` (``kind="rel"``) or
    ``p0 + r delta`` (``"abs"``), ``delta in [-1, 1]`` (any number kind; SI units of ``p0``)."""
    if kind == "rel":
        return p0 * (1 + r * delta)
    return p0 + r * delta


@dataclass(frozen=True)
class ToleranceVariable:
    """A tolerance to choose: the half-width of parameter ``name`` (relative: dimensionless;
    absolute: the parameter's SI unit) searched over ``range = (lo, hi)``, ``0 <= lo < hi``,
    down to resolution ``eps > 0`` (same unit); ``nominal`` ``p0`` (SI, exact)."""

    name: str
    nominal: Fraction
    range: tuple[Fraction, Fraction]
    eps: Fraction
    kind: str = "rel"
    display: str | None = None  # unit the tolerance is printed in (default "%" or the SI unit)

    def __post_init__(self) -> None:
        from .parameters import PARAMETERS

        field_ = f"tolerance {self.name}"
        if self.name not in PARAMETERS:
            raise InputError(f"{field_}.name", self.name, "", f"unknown parameter; known: {sorted(PARAMETERS)}")
        spec = PARAMETERS[self.name]
        if self.kind not in ("rel", "abs"):
            raise InputError(f"{field_}.kind", self.kind, "", "must be 'rel' (relative) or 'abs' (absolute)")
        unit = "(dimensionless)" if self.kind == "rel" else spec.unit
        p0 = exact_number(self.nominal, f"{field_}.nominal", unit=spec.unit)
        lo, hi = exact_range(list(self.range), f"{field_}.range", unit, what="tolerance range")
        if lo < 0:
            raise InputError(f"{field_}.range", [float(lo), float(hi)], unit, "a tolerance (half-width) must be >= 0")
        eps = exact_number(self.eps, f"{field_}.eps", unit=unit)
        if eps <= 0:
            raise InputError(f"{field_}.eps", float(eps), unit, "resolution must be > 0")
        if self.kind == "rel" and p0 == 0:
            raise InputError(
                f"{field_}.kind",
                "rel",
                "",
                f"a relative tolerance of a zero nominal ({self.name} = 0) is no tolerance; use abs",
            )
        # the widest part: p0 -+ d, d the largest half-width (exact rationals)
        d = abs(p0) * hi if self.kind == "rel" else hi
        if spec.sign != 0 and (p0 - d) * (p0 + d) <= 0:
            raise InputError(
                f"{field_}.range",
                [float(lo), float(hi)],
                unit,
                f"at the upper end {self.name} would reach 0 (nominal {float(p0)!r} {spec.unit}); "
                f"{spec.description} must be {'> 0' if spec.sign > 0 else '< 0'}",
            )
        plausible(self.name, p0 - d, p0 + d, f"{field_}.range", [float(lo), float(hi)])
        object.__setattr__(self, "nominal", p0)
        object.__setattr__(self, "range", (lo, hi))
        object.__setattr__(self, "eps", eps)
        shown_in = self.display or ("%" if self.kind == "rel" else spec.unit)
        try:
            unit_exponent(shown_in)
        except ValueError:
            raise InputError(f"{field_}.display", self.display, "", "unknown display unit") from None
        dimensionless = self.kind == "rel" or spec.unit == "1"  # (an absolute tolerance of a ratio: % too)
        fits = shown_in in ("%", "", "1") if dimensionless else display_unit(shown_in).endswith(spec.unit)
        if not fits:
            raise InputError(
                f"{field_}.display", self.display, "", f"not a unit of this {self.kind} tolerance ({unit})"
            )
        object.__setattr__(self, "display", shown_in)

    @property
    def unit(self) -> str:
        """The tolerance's unit: ``""`` (relative) or the parameter's SI unit."""
        from .parameters import PARAMETERS

        return "" if self.kind == "rel" else PARAMETERS[self.name].unit


@dataclass(frozen=True)
class Requirement:
    """``at_least <= f <= at_most`` (``|f| <= at_most`` with ``abs``), ``f`` in ``unit`` (SI).

    ``func`` is a function of one parameter mapping written with the math layer (e.g.
    ``QUANTITIES[name].func``); :meth:`of` builds one from a model quantity. ``box``
    (``name -> Interval``, SI) overrides the base box for this requirement only: its
    fixed inputs and the inputs it must hold for (a spec's ``inputs`` and ``over``)."""

    name: str
    func: Function
    unit: str
    at_most: Fraction | None = None
    at_least: Fraction | None = None
    abs: bool = False
    box: Mapping[str, Interval] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for key in ("at_most", "at_least"):
            v = getattr(self, key)
            if v is not None:
                object.__setattr__(self, key, exact_number(v, f"requirement {self.name}.{key}", unit=self.unit))
        if self.at_most is None and self.at_least is None:
            raise InputError(f"requirement {self.name}", None, self.unit, "needs at_most and/or at_least")
        if self.abs and (self.at_least is not None or self.at_most is None or self.at_most < 0):
            raise InputError(
                f"requirement {self.name}.at_most", self.at_most, self.unit, "|f| <= at_most needs at_most >= 0 only"
            )
        if self.at_most is not None and self.at_least is not None and self.at_least > self.at_most:
            raise InputError(f"requirement {self.name}.at_least", float(self.at_least), self.unit, "must be <= at_most")

    @classmethod
    def of(cls, quantity: str, **kw: Any) -> Requirement:
        """A requirement on the model quantity ``QUANTITIES[quantity]``."""
        from .model import QUANTITIES

        if quantity not in QUANTITIES:
            raise InputError("requirement", quantity, "", f"unknown quantity; known: {sorted(QUANTITIES)}")
        q = QUANTITIES[quantity]
        return cls(quantity, q.func, q.unit, **kw)

    def limits(self) -> tuple[Fraction | None, Fraction | None]:
        """``(a, b)``: the spec is ``a <= f <= b`` (``None``: unbounded side), exact."""
        if self.abs:
            return -self.at_most, self.at_most  # type: ignore[operator]
        return self.at_least, self.at_most

    def holds(self, enc: Enclosure) -> bool:
        """The guaranteed enclosure lies in the spec (exact comparison of its float ends)."""
        a, b = self.limits()
        lo, hi = float(enc.outer.lo), float(enc.outer.hi)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            return False
        return (a is None or Fraction(lo) >= a) and (b is None or Fraction(hi) <= b)

    def violated(self, enc: Enclosure) -> bool:
        """An attained value (inner enclosure) leaves the spec: a real counterexample part."""
        a, b = self.limits()
        lo, hi = float(enc.inner.lo), float(enc.inner.hi)
        return (a is not None and math.isfinite(lo) and Fraction(lo) < a) or (
            b is not None and math.isfinite(hi) and Fraction(hi) > b
        )

    def decide(self) -> tuple[float, float]:
        """Floats for the bound engine's early stop (a hint only; the verdict is exact)."""
        a, b = self.limits()
        return (-math.inf if a is None else float(a), math.inf if b is None else float(b))


@dataclass(frozen=True)
class Corner:
    """One checked tolerance vector: ``verdict`` ``"feasible"`` (proved for every part),
    ``"infeasible"`` (a counterexample part exists) or ``"unknown"``; ``binding``: the
    requirement that failed or was undecided (``index``: its position), with its enclosure."""

    r: tuple[Fraction, ...]
    verdict: str
    binding: str | None = None
    enclosure: Enclosure | None = None
    index: int | None = None


@dataclass(frozen=True)
class ToleranceBox:
    """A box ``[lo, hi]`` of tolerance vectors (exact rationals) and its status."""

    lo: tuple[Fraction, ...]
    hi: tuple[Fraction, ...]
    status: str  # "inside" | "outside" | "boundary"


@dataclass(frozen=True)
class InfeasibleAtZero:
    """The spec fails even for exactly known parts (``r = 0``): ``binding`` is the violated
    requirement, ``enclosure`` its attained range at ``r = 0`` (unit ``unit``)."""

    binding: str
    unit: str
    enclosure: Enclosure
    limits: tuple[Fraction | None, Fraction | None]

    def __str__(self) -> str:
        a, b = self.limits
        spec = " and ".join(
            s
            for s in (
                a is not None and f">= {format_upper(a, self.unit, digits=15, trim=True)}",
                b is not None and f"<= {format_lower(b, self.unit, digits=15, trim=True)}",
            )
            if s
        )
        lo, hi = float(self.enclosure.inner.lo), float(self.enclosure.inner.hi)
        # the attained value beyond the spec, rounded towards the spec (still beyond it)
        if b is not None and math.isfinite(hi) and Fraction(hi) > b:
            attained = f"values up to {format_lower(hi, self.unit, digits=6)} or more"
        else:
            attained = f"values down to {format_upper(lo, self.unit, digits=6)} or less"
        return (
            f"infeasible even at zero tolerance: {self.binding} attains {attained} ({self.unit}) for exactly "
            f"known parts, beyond the spec {spec} ({self.unit})"
        )


@dataclass
class Front:
    """The result of :func:`synthesize`: the paving of the tolerance box and its front.

    ``front``: the maximal proved-feasible corners (every tolerance vector below one of
    them is guaranteed, by monotonicity); ``boxes``: the paving (inside, outside,
    boundary); ``checks``: the number of robust corner checks; ``elapsed`` (s)."""

    variables: tuple[ToleranceVariable, ...]
    boxes: list[ToleranceBox]
    front: list[tuple[Fraction, ...]]
    checks: int
    elapsed: float
    complete: bool = True
    corners: dict[tuple[Fraction, ...], Corner] = field(default_factory=dict)

    @property
    def counts(self) -> dict[str, int]:
        """Boxes by status."""
        out = {"inside": 0, "boundary": 0, "outside": 0}
        for b in self.boxes:
            out[b.status] += 1
        return out

    def _unit(self, v: ToleranceVariable) -> str:
        return v.display or v.unit

    def __str__(self) -> str:
        names = ", ".join(f"{v.name} ({v.kind}, {display_unit(self._unit(v))})" for v in self.variables)
        lines = [
            f"tolerance front over {names}: {len(self.front)} maximal guaranteed corners "
            f"(every tolerance vector below one of them holds the spec for every part; printed rounded down)"
        ]
        for c in sorted(self.front):
            lines.append(
                "  "
                + ", ".join(
                    f"{v.name} <= {format_lower(x, self._unit(v), digits=4)}"
                    for v, x in zip(self.variables, c, strict=True)
                )
            )
        status = "complete" if self.complete else "PARTIAL (time limit)"
        lines.append(f"  boxes {self.counts}; {self.checks} corner checks; {status}; {self.elapsed:.1f} s")
        return "\n".join(lines)

    def plot(self, path: str, x: str, y: str) -> None:
        """Draw the front on tolerances ``x``, ``y`` (PNG at ``path``, display units).

        With two variables the paving's boxes are drawn too. With more, the plot shows the
        projection of the guaranteed set: the union over the front corners of the
        rectangles ``[lo, c_x] x [lo, c_y]`` (each holds for the other tolerances at that
        corner's values), its staircase edge being the front. Front corners are claims, so
        they are drawn rounded down (``to_unit_float``): the staircase lies in the
        guaranteed set."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        from matplotlib.patches import Rectangle

        from .files import save_figure

        names = [v.name for v in self.variables]
        for n in (x, y):
            if n not in names:
                raise InputError("plot variable", n, "", f"not a tolerance variable; variables: {names}")
        i, j = names.index(x), names.index(y)
        vi, vj = self.variables[i], self.variables[j]
        ui, uj = self._unit(vi), self._unit(vj)

        def sx(v: Fraction, rounding: str = "nearest") -> float:
            return to_unit_float(v, ui, rounding=rounding)  # type: ignore[arg-type]

        def sy(v: Fraction, rounding: str = "nearest") -> float:
            return to_unit_float(v, uj, rounding=rounding)  # type: ignore[arg-type]

        fig, ax = plt.subplots(figsize=(6, 5))
        colours = {"inside": "#a5d6a7", "boundary": "#fff59d", "outside": "#ef9a9a"}
        if len(self.variables) == 2:
            for b in self.boxes:
                x0, y0 = sx(b.lo[i]), sy(b.lo[j])
                ax.add_patch(
                    Rectangle(
                        (x0, y0),
                        sx(b.hi[i]) - x0,
                        sy(b.hi[j]) - y0,
                        facecolor=colours[b.status],
                        edgecolor="grey",
                        linewidth=0.2,
                    )
                )
        pts = {(c[i], c[j]) for c in self.front}
        maximal = sorted(p for p in pts if not any(q != p and q[0] >= p[0] and q[1] >= p[1] for q in pts))
        if maximal:
            # staircase: from the y axis at the first corner's height, right to each corner,
            # down to the next corner's height (the edge of the union of rectangles)
            xs, ys = [sx(vi.range[0])], [sy(maximal[0][1], "down")]
            for k, (px, py) in enumerate(maximal):
                nxt = sy(maximal[k + 1][1], "down") if k + 1 < len(maximal) else sy(vj.range[0])
                xs += [sx(px, "down"), sx(px, "down")]
                ys += [sy(py, "down"), nxt]
            if len(self.variables) > 2:
                ax.fill_between(xs, ys, sy(vj.range[0]), step=None, color=colours["inside"], label="guaranteed")
            ax.plot(xs, ys, "b-", linewidth=1.5, label="Pareto front (rounded down)")
            ax.plot([sx(p[0], "down") for p in maximal], [sy(p[1], "down") for p in maximal], "bo", markersize=3)
        ax.set_xlim(sx(vi.range[0]), sx(vi.range[1]))
        ax.set_ylim(sy(vj.range[0]), sy(vj.range[1]))
        ax.set_xlabel(f"tolerance on {x} ({vi.kind}, {display_unit(ui)})")
        ax.set_ylabel(f"tolerance on {y} ({vj.kind}, {display_unit(uj)})")
        others = [v.name for v in self.variables if v.name not in (x, y)]
        title = "tolerance front: largest guaranteed tolerances"
        if others:
            title += f"\n(projection: {', '.join(others)} at each corner's value)"
        ax.set_title(title, fontsize=9)
        ax.legend(loc="lower left", fontsize=8)
        fig.tight_layout()
        try:
            save_figure(fig, path, dpi=120)  # atomic; inside a files.transaction, written with the others
        finally:
            plt.close(fig)


def _reparametrised(f: Function, variables: Sequence[ToleranceVariable]) -> Function:
    """``f`` with each toleranced parameter replaced by ``toleranced(p0, r, delta)``.

    The box carries ``w = r * delta`` (``dev_NAME``, the interval ``[-r, r]``, rounded
    outward) rather than ``r`` and ``delta`` apart, so that the corners of one level share
    one function and one ``bound_many`` call; ``toleranced(p0, 1, w)`` is then the
    part's parameter. ``p0`` is an exact rational turned into a constant of ``w``'s kind
    (``numeric.constant``: a guaranteed enclosure for interval kinds), so the evaluation
    encloses ``f`` at every real part. The bound engine samples its inner estimate in
    the float box shrunk by one float, which lies in the exact ``[-r, r]``: a
    counterexample it reports is a part within tolerance ``r``."""
    spec = [(v.name, v.nominal, v.kind, "dev_" + v.name) for v in variables]

    def g(p: Mapping[str, Any]) -> Any:
        q = dict(p)
        for name, p0, kind, dname in spec:
            w = q.pop(dname)
            q[name] = toleranced(numeric.constant(p0, w), 1, w, kind)
        return f(q)

    return g


def _check(
    corners: Sequence[tuple[Fraction, ...]],
    requirements: Sequence[Requirement],
    variables: Sequence[ToleranceVariable],
    base: Mapping[str, Interval],
    max_iter: int,
) -> list[Corner]:
    """Robust checks of several corners at once (one ``bound_many`` per requirement)."""
    common = {k: v for k, v in base.items() if k not in {v_.name for v_ in variables}}
    devs = [
        {"dev_" + v.name: interval(-r).hull(interval(r)) for v, r in zip(variables, c, strict=True)}  # r * [-1, 1]
        for c in corners
    ]
    verdict: list[Corner | None] = [None] * len(corners)
    pending = list(range(len(corners)))
    for index, req in enumerate(requirements):
        if not pending:
            break
        g = _reparametrised(req.func, variables)
        encs = bound_many(
            g,
            [{**common, **req.box, **devs[k]} for k in pending],
            max_iter=max_iter,
            local=False,
            samples=32,
            decide=req.decide(),
        )
        still = []
        for k, enc in zip(pending, encs, strict=True):
            if req.violated(enc):
                verdict[k] = Corner(corners[k], "infeasible", req.name, enc, index)
            elif req.holds(enc):
                still.append(k)
            else:
                verdict[k] = Corner(corners[k], "unknown", req.name, enc, index)
        pending = still
    for k in pending:
        verdict[k] = Corner(corners[k], "feasible")
    return [c for c in verdict if c is not None]


def _leq(a: Sequence[Fraction], b: Sequence[Fraction]) -> bool:
    return all(x <= y for x, y in zip(a, b, strict=True))


def synthesize(
    requirements: Sequence[Requirement],
    variables: Sequence[ToleranceVariable],
    base: Mapping[str, Interval],
    *,
    max_seconds: float | None = None,
    max_iter: int = 60,
) -> Front | InfeasibleAtZero:
    """The staircase paving of the tolerance box of ``variables`` and its Pareto front.

    ``base``: the other inputs' box (``name -> Interval``, SI; the toleranced parameters,
    if present, are replaced); ``requirements`` must hold for every part. Checks ``r = 0``
    first: :class:`InfeasibleAtZero` when a requirement is violated by exactly known parts.
    ``max_seconds`` (wall clock): stop bisecting, the undecided boxes become boundary
    (``complete = False``). ``max_iter``: the bound engine's batches per check."""
    start = time.perf_counter()
    variables = tuple(variables)
    if not variables:
        raise InputError("variables", [], "", "at least one tolerance variable is needed")
    names = [v.name for v in variables]
    if len(set(names)) != len(names):
        raise InputError("variables", names, "", "each parameter may be toleranced once")
    if not requirements:
        raise InputError("requirements", [], "", "at least one requirement is needed")
    if max_seconds is not None:
        limit = exact_number(max_seconds, "max_seconds", unit="s")
        if limit < 0:
            raise InputError("max_seconds", max_seconds, "s", "must be >= 0")
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        raise InputError("max_iter", max_iter, "", "must be an integer >= 1 (bound engine batches per check)")
    zero = tuple(Fraction(0) for _ in variables)
    (at_zero,) = _check([zero], requirements, variables, base, max_iter)
    if at_zero.verdict == "infeasible":
        req = next(r for r in requirements if r.name == at_zero.binding)
        return InfeasibleAtZero(req.name, req.unit, at_zero.enclosure, req.limits())  # type: ignore[arg-type]
    corners: dict[tuple[Fraction, ...], Corner] = {zero: at_zero}
    feasible: list[tuple[Fraction, ...]] = [zero] if at_zero.verdict == "feasible" else []
    infeasible: list[tuple[Fraction, ...]] = []
    checks = 1

    def known(c: tuple[Fraction, ...]) -> str | None:
        # monotonicity: below a feasible corner is feasible, above an infeasible one is not
        if any(_leq(c, f) for f in feasible):
            return "feasible"
        if any(_leq(i, c) for i in infeasible):
            return "infeasible"
        return None

    frontier = [(tuple(v.range[0] for v in variables), tuple(v.range[1] for v in variables))]
    boxes: list[ToleranceBox] = []
    complete = True
    while frontier:
        if max_seconds is not None and time.perf_counter() - start > max_seconds:
            boxes += [ToleranceBox(lo, hi, "boundary") for lo, hi in frontier]
            complete = False
            break
        # one batch: the upper corners of the level not yet known, then lower corners
        for pick in (1, 0):
            todo = sorted(
                {
                    b[pick]
                    for b in frontier
                    if b[pick] not in corners and known(b[pick]) is None and (pick == 1 or known(b[1]) != "feasible")
                }
            )
            for c in _check(todo, requirements, variables, base, max_iter):
                corners[c.r] = c
                checks += 1
                if c.verdict == "feasible":
                    feasible.append(c.r)
                elif c.verdict == "infeasible":
                    infeasible.append(c.r)
        nxt = []
        for lo, hi in frontier:
            if known(hi) == "feasible":
                boxes.append(ToleranceBox(lo, hi, "inside"))
            elif known(lo) == "infeasible":
                boxes.append(ToleranceBox(lo, hi, "outside"))
            else:
                widths = [(hi[k] - lo[k]) / variables[k].eps for k in range(len(variables))]
                k = max(range(len(widths)), key=lambda m: widths[m])
                if widths[k] <= 1:
                    boxes.append(ToleranceBox(lo, hi, "boundary"))
                    continue
                mid = (lo[k] + hi[k]) / 2
                nxt.append((lo, (*hi[:k], mid, *hi[k + 1 :])))
                nxt.append(((*lo[:k], mid, *lo[k + 1 :]), hi))
        frontier = nxt
    front = [c for c in set(feasible) if not any(d != c and _leq(c, d) for d in feasible)]
    return Front(variables, boxes, sorted(front), checks, time.perf_counter() - start, complete, corners)


# ---------------------------------------------------------------------------------
# tolerance variables in a design spec: the [synthesis] table of `robustpiezo design`
# ---------------------------------------------------------------------------------

#: Top-level keys of a tolerance-synthesis spec (a design spec with a ``[synthesis]`` table).
SYNTHESIS_TOP_KEYS = ("name", "synthesis", "constraints", "parameters", "calibration")
#: Keys of one ``[synthesis]`` entry: exactly one of ``rel``/``abs`` (the searched range of
#: the half-width), ``eps`` (its resolution), optional ``nominal`` (SI) and ``display``.
SYNTHESIS_ENTRY_KEYS = ("rel", "abs", "eps", "nominal", "display")


def _limits(is_abs: bool, at_least: Fraction | None, at_most: Fraction | None) -> tuple[bool, Any, Any]:
    """``(signed, lo, hi)`` of a spec requirement, exact: ``|q| <= b`` (with no lower bound
    above 0) is the signed ``-b <= q <= b`` (``signed``), so each side of ``q`` gets its own
    counterexample; any other ``abs`` requirement bounds ``|q|`` itself. The one rule for
    the synthesis (:meth:`ToleranceSpec.requirements`) and its claims (:func:`front_claims`)."""
    signed = is_abs and at_most is not None and at_most >= 0 and (at_least is None or at_least <= 0)
    if signed:
        return True, -at_most, at_most  # type: ignore[operator]
    return False, at_least, at_most


def _absolute(func: Function) -> Function:
    def g(p: Mapping[str, Any]) -> Any:
        return numeric.abs(func(p))

    return g


@dataclass(frozen=True)
class ToleranceSpec:
    """A tolerance-synthesis query (``robustpiezo design`` with a ``[synthesis]`` table).

    ``variables``: the tolerances to choose; ``constraints``: the requirements
    (:class:`robustpiezo.design.Requirement`: quantity, thresholds in its SI unit, fixed
    ``inputs``, ``over`` ranges); ``tolerances``: the box of every other uncertain input
    (:class:`~robustpiezo.uncertainty.ToleranceSet`, each toleranced parameter exact at its
    nominal ``p0``). TOML layout::

        [synthesis]                  # the tolerances to choose (half-widths), SI units
        Rp = { rel = ["0", "0.95"], eps = "0.05" }                   # Rp0 (1 +- r), r in [0, 0.95]
        hs = { abs = ["0", "40e-6"], eps = "5e-6", display = "um" }  # hs0 +- r (m)
        [[constraints]]              # as in a design spec
        quantity = "yhat_error_calibrated"
        abs = true
        at_most = "5e-6"
        over = { t = ["0", "1"], y = ["-100e-6", "100e-6"] }
        [parameters]                 # the other uncertain inputs (defaults = true: the default box)
        hal = { nominal = "150e-6" }
        [calibration]                # optional: the calibration of each part (robustpiezo.calibration)
    """

    name: str
    variables: tuple[ToleranceVariable, ...]
    constraints: tuple[Any, ...]
    tolerances: Any
    source: str = "<python>"

    def requirements(self) -> list[Requirement]:
        """The constraints as :class:`Requirement` objects (each threshold exact)."""
        from .design import observer_error_quantity, quantities

        known = quantities()
        out = []
        for r in self.constraints:
            unit, func = known[r.quantity]
            if r.quantity == "observer_error":  # the observer designed on the nominal parts
                func = observer_error_quantity((), self.tolerances.nominal())
            box = {k: interval(Fraction(x)) for k, x in r.inputs.items()}
            box.update({k: interval(Fraction(a)).hull(interval(Fraction(b))) for k, (a, b) in r.over.items()})
            lo = None if r.at_least is None else Fraction(r.at_least)
            hi = None if r.at_most is None else Fraction(r.at_most)
            signed, lo, hi = _limits(r.abs, lo, hi)
            name = f"|{r.quantity}|" if r.abs else r.quantity
            if signed:
                out.append(Requirement(name, func, unit, at_most=hi, abs=True, box=box))
            else:
                out.append(Requirement(name, _absolute(func) if r.abs else func, unit, hi, lo, box=box))
        return out

    def base(self) -> dict[str, Interval]:
        """The box of the other inputs (``name -> Interval``, SI, outward)."""
        return self.tolerances.to_box()

    def solve(self, max_seconds: float | None = None) -> Front | InfeasibleAtZero:
        """:func:`synthesize` of this query."""
        return synthesize(self.requirements(), self.variables, self.base(), max_seconds=max_seconds)

    def record(self) -> dict[str, Any]:
        """The query as JSON data (exact decimal strings): what :func:`front_claims` derives the claims from."""
        from .results import encode_optional as ex

        return {
            "name": self.name,
            "variables": [
                {
                    "name": v.name,
                    "kind": v.kind,
                    "nominal": ex(v.nominal),
                    "range": [ex(v.range[0]), ex(v.range[1])],
                    "eps": ex(v.eps),
                    "display": v.display,
                }
                for v in self.variables
            ],
            # the JSON stores every object in sorted key order: "over" sorted (as the
            # design record has it) changes no byte written
            "requirements": [r.record() for r in self.constraints],
            "observer_nominal": self.tolerances.nominal()
            if any(r.quantity == "observer_error" for r in self.constraints)
            else None,
        }


def _entry(name: Any, entry: Any, source: str) -> tuple[str, Mapping[str, Any]]:
    """One ``[synthesis]`` entry, its keys checked (no values read yet)."""
    from .parameters import PARAMETERS

    where = f"{source}: synthesis.{inputs.shown(str(name), 40)}"
    if not isinstance(name, str) or name not in PARAMETERS:
        raise InputError(where, inputs.shown(name), "", f"unknown parameter; known: {sorted(PARAMETERS)}")
    tbl = inputs.table(entry, where)
    inputs.no_unknown_keys(tbl, SYNTHESIS_ENTRY_KEYS, where)
    if ("rel" in tbl) == ("abs" in tbl):
        raise InputError(
            where, dict(tbl), "", "give exactly one of rel = [lo, hi] (relative half-width) or abs = [lo, hi] (SI)"
        )
    if "eps" not in tbl:
        raise InputError(f"{where}.eps", "(missing)", "", "the resolution of the tolerance is required")
    return name, tbl


def _variable_from(name: str, tbl: Mapping[str, Any], nominal: Fraction, source: str) -> ToleranceVariable:
    from .parameters import PARAMETERS

    where = f"{source}: synthesis.{name}"
    kind = "rel" if "rel" in tbl else "abs"
    unit = "(dimensionless)" if kind == "rel" else PARAMETERS[name].unit
    lo, hi = exact_range(tbl[kind], f"{where}.{kind}", unit, what="tolerance range")
    if lo < 0:
        raise InputError(f"{where}.{kind}", [float(lo), float(hi)], unit, "a tolerance (half-width) must be >= 0")
    eps = exact_number(tbl["eps"], f"{where}.eps", "resolution", unit)
    display = tbl.get("display")
    if display is not None:
        inputs.text(display, f"{where}.display", 10)
    try:
        return ToleranceVariable(name, nominal, (lo, hi), eps, kind, display)
    except InputError as exc:  # named by the TOML key the value came from
        key = exc.name.rsplit(".", 1)[-1]
        key = kind + key[len("range") :] if key.startswith("range") else key
        raise InputError(f"{where}.{key}", exc.value, exc.unit, exc.reason) from None


def spec_from_mapping(data: Mapping[str, Any], source: str = "<mapping>") -> ToleranceSpec:
    """A :class:`ToleranceSpec` from a design spec's TOML structure with a ``[synthesis]``
    table; every field is checked before any work (``InputError`` naming source and key).

    The nominal ``p0`` of a toleranced parameter is ``synthesis.NAME.nominal`` if given,
    else its value in the box (``[parameters]``, then ``[calibration]``); outside the
    synthesis it is exact at ``p0`` (its default tolerance is what is chosen)."""
    from .calibration import FIELDS, Calibration
    from .design import MAX_ITEMS, _requirement_from, quantities
    from .parameters import PARAMETERS
    from .uncertainty import ToleranceSet, Uncertain

    data = inputs.table(data, source)
    for key in ("variables", "paving"):
        if key in data:
            raise InputError(
                f"{source}: {key}",
                inputs.shown(data[key]),
                "",
                "a spec is either a design paving ([variables]) or a tolerance synthesis ([synthesis]), not both",
            )
    unknown = sorted(set(data) - set(SYNTHESIS_TOP_KEYS), key=str)
    if unknown:
        raise InputError(
            f"{source}: {inputs.shown(str(unknown[0]), 40)}",
            inputs.shown(data[unknown[0]]),
            "",
            f"unknown top-level key; allowed: {list(SYNTHESIS_TOP_KEYS)}",
        )
    name = inputs.text(data.get("name", Path(source).stem), f"{source}: name")
    table = inputs.table(data["synthesis"], f"{source}: synthesis")
    if not table or len(table) > MAX_ITEMS:
        raise InputError(
            f"{source}: synthesis", f"{len(table)} entries", "", f"name 1 to {MAX_ITEMS} tolerances to choose"
        )
    entries = dict(_entry(k, v, source) for k, v in table.items())
    params = dict(inputs.table(data.get("parameters", {}), f"{source}: parameters"))
    use_defaults = inputs.boolean(params.pop("defaults", True), f"{source}: parameters.defaults")
    for k in entries:
        if k in params:
            raise InputError(
                f"{source}: parameters.{k}",
                inputs.shown(params[k]),
                "",
                f"{k} is a tolerance variable of [synthesis] (its tolerance is what is chosen); "
                f"give its nominal as synthesis.{k}.nominal",
            )
    base = ToleranceSet.defaults(observer=False) if use_defaults else ToleranceSet.exact_nominal()
    try:
        tol = ToleranceSet.from_mapping(params, base) if params else base
    except InputError as exc:
        raise InputError(f"{source}: parameters.{exc.name}", exc.value, exc.unit, exc.reason) from None
    for k, tbl in entries.items():
        if "nominal" in tbl:
            p0 = exact_number(tbl["nominal"], f"{source}: synthesis.{k}.nominal", "nominal", PARAMETERS[k].unit)
            plausible(k, p0, p0, f"{source}: synthesis.{k}.nominal", tbl["nominal"])
            tol = tol.with_(Uncertain.exact(k, p0))
    if "calibration" in data:
        cal_data = data["calibration"]
        try:
            cal = Calibration() if cal_data == "default" else Calibration.from_mapping(cal_data)
        except InputError as exc:
            raise InputError(f"{source}: {exc.name}", exc.value, exc.unit, exc.reason) from None
        given = set(cal_data) if isinstance(cal_data, Mapping) else set()
        for key, (param, _, _) in FIELDS.items():
            if param in entries and key in given:
                raise InputError(
                    f"{source}: synthesis.{param}",
                    inputs.shown(cal_data[key]),
                    "",
                    f"is also set by calibration.{key}: leave it out of [calibration] to choose its tolerance",
                )
        if "obs_tau" in entries:
            raise InputError(f"{source}: synthesis.obs_tau", "", "s", "is set by [calibration] (the nominal Rp0 Cp0)")
        tol = cal.tolerances(tol)  # obs_tau = Rp0 Cp0 of the nominals above
    variables = tuple(_variable_from(k, tbl, tol[k].nominal, source) for k, tbl in entries.items())
    for v in variables:  # exact at its nominal outside the synthesis
        tol = tol.with_(Uncertain.exact(v.name, v.nominal))
    cons = data.get("constraints", [])
    if not isinstance(cons, list) or not cons or len(cons) > MAX_ITEMS:
        raise InputError(
            f"{source}: constraints", inputs.shown(cons), "", f"give 1 to {MAX_ITEMS} [[constraints]] tables"
        )
    constraints = tuple(_requirement_from(i, c, source) for i, c in enumerate(cons))
    known = quantities()
    for i, r in enumerate(constraints):
        key = f"{source}: constraints[{i}]"
        if r.quantity not in known:
            raise InputError(f"{key}.quantity", r.quantity, "", f"unknown quantity; known: {sorted(known)}")
        unit = known[r.quantity][0]
        if r.at_least is None and r.at_most is None:
            raise InputError(key, "(no threshold)", unit, "give at_least, at_most or within")
        if r.at_least is not None and r.at_most is not None and r.at_least > r.at_most:
            raise InputError(f"{key}.at_least", float(r.at_least), unit, "must be <= at_most")
        for k in (*r.inputs, *r.over):
            if k in entries:
                raise InputError(
                    f"{key}.{'inputs' if k in r.inputs else 'over'}.{k}",
                    "",
                    PARAMETERS[k].unit,
                    "is a tolerance variable of [synthesis]: its values come from the tolerance",
                )
        for k in (*r.inputs, *r.over):
            narrowed = _narrows(k, r.inputs.get(k), r.over.get(k), tol)
            if narrowed:
                part = "inputs" if k in r.inputs else "over"
                value = float(r.inputs[k]) if k in r.inputs else [float(x) for x in r.over[k]]
                raise InputError(f"{key}.{part}.{k}", value, PARAMETERS[k].unit, narrowed)
    return ToleranceSpec(name, variables, constraints, tol, source)


def _narrows(name: str, fixed: Any, over: Any, tolerances: Any) -> str:
    """Why a requirement's fixed input (``fixed``) or ``over`` range of ``name`` narrows
    the declared tolerance of ``name`` (``""`` when it does not): a front states that every
    requirement holds for every part and every value of the declared tolerances, so a
    requirement checked over less would make it state more than its claims prove.
    ``tolerances``: the declared box (a ToleranceSet, or ``name -> (lo, hi)`` exact)."""
    if hasattr(tolerances, "uncertain_names"):  # a ToleranceSet (itself a mapping of Uncertain)
        if name not in tolerances.uncertain_names():
            return ""
        lo, hi = tolerances[name].lo, tolerances[name].hi
    else:
        if name not in tolerances:
            return ""
        lo, hi = tolerances[name]
    a, b = (Fraction(fixed), Fraction(fixed)) if over is None else (Fraction(over[0]), Fraction(over[1]))
    if a <= lo and hi <= b:
        return ""
    return (
        f"narrows the declared tolerance of {name}, [{float(lo)!r}, {float(hi)!r}]: a tolerance front holds for every"
        " value of the declared tolerances (widen the range to cover it, or change the tolerance in [parameters])"
    )


# ---------------------------------------------------------------------------------
# the re-checkable result (kind "tolerance_front") and what verify derives from it
# ---------------------------------------------------------------------------------


def _corner_box(record: Mapping[str, Any], corner: Sequence[Any], where: str) -> dict[str, tuple[Fraction, Fraction]]:
    """The parts within the tolerances of ``corner``: ``name -> (p0 - d, p0 + d)`` exactly,
    ``d = |p0| r`` (relative) or ``r`` (absolute). This interval is exactly the set of
    ``toleranced(p0, r, delta)``, ``|delta| <= 1``, of one parameter."""
    from .results import ResultError, exact_value

    variables = record["variables"]
    if not isinstance(corner, list) or len(corner) != len(variables):
        raise ResultError(f"{where}: a corner must list one tolerance per variable ({len(variables)})")
    out = {}
    for j, (v, x) in enumerate(zip(variables, corner, strict=True)):
        p0 = exact_value(v["nominal"], f"{where}: variables[{j}].nominal")
        r = exact_value(x, f"{where}[{j}]")
        if r < 0:
            raise ResultError(f"{where}[{j}] = {x!r}: a tolerance must be >= 0")
        if v["kind"] not in ("rel", "abs"):
            raise ResultError(f"{where}: variables[{j}].kind = {v['kind']!r}: must be 'rel' or 'abs'")
        d = abs(p0) * r if v["kind"] == "rel" else r
        out[v["name"]] = (p0 - d, p0 + d)
    return out


def front_claims(record: Mapping[str, Any], front: Sequence[Any], where: str = "payload") -> list[dict[str, Any]]:
    """The claims (stored form) of a tolerance front: for each front corner and each
    requirement, the requirement over every part within the corner's tolerances
    (:func:`_corner_box`, stored exactly, decoded outward), the requirement's fixed inputs
    and ``over`` ranges (exact, decoded outward), with its thresholds rounded on the safe
    side (``at_least`` up, ``at_most`` down: a float target inside the exact spec).
    Used by :func:`front_result` to write them and by ``verify`` to derive them again."""
    from .results import encode_claim, exact_value

    claims = []
    for k, corner in enumerate(front):
        parts = _corner_box(record, corner, f"{where}.front[{k}]")
        shown = ", ".join(
            f"{v['name']} +- {_shown_tolerance(v, x)}" for v, x in zip(record["variables"], corner, strict=True)
        )
        for i, r in enumerate(record["requirements"]):
            w = f"{where}.spec.requirements[{i}]"

            def exact(x: Any, key: str, w: str = w) -> Fraction | None:
                return None if x is None else exact_value(x, f"{w}.{key}")

            signed, lo, hi = _limits(bool(r["abs"]), exact(r["at_least"], "at_least"), exact(r["at_most"], "at_most"))
            lo_f = -math.inf if lo is None else numeric.exact_bounds(lo)[1]  # rounded up: inside the spec
            hi_f = math.inf if hi is None else numeric.exact_bounds(hi)[0]  # rounded down
            box: dict[str, Any] = dict(parts)
            box.update({n: (exact(x, f"inputs.{n}"),) * 2 for n, x in r["inputs"].items()})
            box.update({n: (exact(a, f"over.{n}[0]"), exact(b, f"over.{n}[1]")) for n, (a, b) in r["over"].items()})
            name = f"|{r['quantity']}|" if r["abs"] else r["quantity"]
            claim: dict[str, Any] = {
                "label": f"front corner {k} ({shown}): requirement {i} ({name}) for every part",
                "quantity": r["quantity"],
                "abs": bool(r["abs"]) and not signed,
                "box": box,
                "within": (lo_f, hi_f),
            }
            if r["quantity"] == "observer_error":
                claim["args"] = {"designed": [], "nominal": record["observer_nominal"]}
            claims.append(encode_claim(claim, f"{w} claim"))
    return claims


def counterexample_claims(
    record: Mapping[str, Any], counterexamples: Sequence[Any], where: str = "payload"
) -> list[dict[str, Any]]:
    """The claims (stored form) of the counterexamples of a tolerance front: for each, the
    requirement is violated at its ``point`` (exact values, each decoded to the tightest
    floats around it; the other parameters at their declared values): ``outside`` the
    exact spec enclosed outward, so a proved claim is a real part beyond the spec. Used by
    :func:`front_result` and by ``verify`` (:func:`front_coverage`)."""
    from .results import ResultError, encode_claim, exact_value

    claims = []
    for k, cx in enumerate(counterexamples):
        w = f"{where}.counterexamples[{k}]"
        if not isinstance(cx, Mapping) or set(cx) != {"corner", "requirement", "point"}:
            raise ResultError(f"{w}: must be {{'corner', 'requirement', 'point'}}")
        i = cx["requirement"]
        if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < len(record["requirements"]):
            raise ResultError(f"{w}.requirement = {i!r}: not a requirement index")
        r = record["requirements"][i]

        def exact(x: Any, key: str, w: str = w) -> Fraction | None:
            return None if x is None else exact_value(x, f"{w}.{key}")

        signed, lo, hi = _limits(bool(r["abs"]), exact(r["at_least"], "at_least"), exact(r["at_most"], "at_most"))
        out_lo = -math.inf if lo is None else numeric.exact_bounds(lo)[0]  # the exact spec, enclosed outward
        out_hi = math.inf if hi is None else numeric.exact_bounds(hi)[1]
        box: dict[str, Any] = {n: (exact(x, f"point.{n}"),) * 2 for n, x in cx["point"].items()}
        box.update({n: (exact(x, f"inputs.{n}"),) * 2 for n, x in r["inputs"].items()})
        shown = ", ".join(
            f"{v['name']} +- {_shown_tolerance(v, x)}" for v, x in zip(record["variables"], cx["corner"], strict=True)
        )
        name = f"|{r['quantity']}|" if r["abs"] else r["quantity"]
        claim: dict[str, Any] = {
            "label": f"counterexample {k}: a part within {shown} violates requirement {i} ({name})",
            "quantity": r["quantity"],
            "abs": bool(r["abs"]) and not signed,
            "box": box,
            "outside": (out_lo, out_hi),
        }
        if r["quantity"] == "observer_error":
            claim["args"] = {"designed": [], "nominal": record["observer_nominal"]}
        claims.append(encode_claim(claim, f"{w} claim"))
    return claims


def _counterexamples(spec: ToleranceSpec, front: Front) -> list[dict[str, Any]]:
    """The minimal infeasible corners of ``front`` with the violating part the bound engine
    found (its ``argmax``/``argmin``, ``dev_NAME`` turned back into the parameter
    ``toleranced(p0, 1, w)`` exactly), as payload entries (exact decimal strings)."""
    from .results import encode_exact

    names = {v.name: v for v in spec.variables}
    out = []
    bad = [c for c in front.corners.values() if c.verdict == "infeasible" and c.enclosure is not None]
    minimal = [c for c in bad if not any(d.r != c.r and _leq(d.r, c.r) for d in bad)]
    reqs = spec.requirements()
    for c in sorted(minimal, key=lambda c: c.r):
        req, enc = reqs[c.index], c.enclosure  # type: ignore[index]
        assert enc is not None
        b = req.limits()[1]
        above = b is not None and math.isfinite(float(enc.inner.hi)) and Fraction(float(enc.inner.hi)) > b
        arg = enc.argmax if above else enc.argmin  # the attained end beyond the spec
        point = {}
        for k, x in arg.items():
            if k.startswith("dev_") and k[4:] in names:
                v = names[k[4:]]
                point[v.name] = encode_exact(toleranced(v.nominal, 1, Fraction(x), v.kind))  # exact rationals
            else:
                point[k] = encode_exact(Fraction(x))
        out.append({"corner": [encode_exact(x) for x in c.r], "requirement": c.index, "point": point})
    return out


def _proved_counterexamples(
    record: Mapping[str, Any], candidates: list[dict[str, Any]], parameters: Any, tolerances: Any
) -> list[dict[str, Any]]:
    """The candidates whose claim ``verify`` proves (a violation within rounding is dropped,
    never stored as a claim it could not re-prove)."""
    from .results import base_box, claim_function, exact_value, parse_claim, verify_claim

    base = base_box(
        {k: exact_value(x, k) for k, x in parameters.items()},
        {k: (Fraction(lo), Fraction(hi)) for k, (lo, hi) in tolerances.items()},
    )
    kept = []
    for cx, c in zip(candidates, counterexample_claims(record, candidates), strict=True):
        claim = parse_claim(c)
        func = claim_function(claim.quantity, claim.abs, claim.tie, claim.args)
        try:
            status, _, _ = verify_claim(func, {**base, **claim.box}, claim.target, 512, mode="outside")
        except (ArithmeticError, ValueError, TypeError, KeyError):
            continue
        if status == "holds":
            kept.append(cx)
    return kept


def _shown_tolerance(v: Mapping[str, Any], x: Any) -> str:
    """A corner's tolerance as label text (rounded down: a claimed tolerance)."""
    from .results import exact_value

    unit = v.get("display") or ""
    return format_lower(exact_value(x, "tolerance"), unit, digits=4) + (f" {display_unit(unit)}" if unit else "")


def front_result(spec: ToleranceSpec, front: Front) -> dict[str, Any]:
    """The front as a re-checkable result envelope (kind ``"tolerance_front"``).

    ``parameters``: the exact values of the box (each toleranced parameter at its
    nominal); ``tolerances``: the other uncertain inputs (exact); the claims are
    :func:`front_claims` of the payload's ``spec`` and ``front`` (exact decimal strings),
    which ``verify`` derives again (:func:`front_coverage`) and re-proves, and one
    ``outside`` claim per minimal infeasible corner at its counterexample part
    (:func:`counterexample_claims`; kept only when proved here). The paving's box counts,
    check count and completeness are informative."""
    from .results import encode_exact, make_result

    tol = spec.tolerances
    uncertain = tol.uncertain_names()
    record = spec.record()
    corners = [[encode_exact(x) for x in c] for c in front.front]
    parameters = {k: encode_exact(u.nominal) for k, u in tol.items() if k not in uncertain}
    tolerances = {k: (tol[k].lo, tol[k].hi) for k in uncertain}
    counter = _proved_counterexamples(record, _counterexamples(spec, front), parameters, tolerances)
    return make_result(
        "tolerance_front",
        parameters=parameters,
        tolerances=tolerances,
        resolution={v.name: v.eps for v in spec.variables},
        claims=front_claims(record, corners) + counterexample_claims(record, counter),
        payload={
            "spec": record,
            "front": corners,
            "counterexamples": counter,
            "counts": front.counts,
            "checks": front.checks,
            "complete": front.complete,
            "elapsed_s": front.elapsed,
        },
    )


def _check_requirements(record: Mapping[str, Any], env: Any, cov: Any) -> None:
    """The requirements of a front's spec record, as the spec loader admits them: at least
    one; ``abs`` true or false; no fixed input or ``over`` range on a tolerance variable
    (a corner's claim would then not vary that parameter over its tolerance: the front
    would state tolerances no claim exercises); the observer's design values, when an
    ``observer_error`` requirement needs them, the declared ones. Each requirement is added to the statement
    (its thresholds, fixed inputs and ``over`` ranges, exact: what every corner holds)."""
    from .results import encode_exact, exact_value

    names = {v["name"] for v in record["variables"]}
    designed_on = record["observer_nominal"]
    if designed_on is not None:
        # the observer_error claims design the observer on these values: the stored exact
        # parameters' nearest floats, and a point of each declared tolerance
        bad = sorted(k for k, x in env.parameters.items() if designed_on.get(k) != float(x))
        bad += sorted(
            k
            for k, (lo, hi) in env.tolerances.items()
            if not isinstance(designed_on.get(k), float) or not lo <= Fraction(designed_on[k]) <= hi
        )
        if bad:
            cov.problems.append(f"payload.spec.observer_nominal differs from the declared values for {bad}")
    requirements = record["requirements"]
    if not isinstance(requirements, list) or not requirements:
        cov.problems.append("payload.spec.requirements: a front needs at least one requirement (it holds vacuously)")
        return
    for i, r in enumerate(requirements):
        w = f"payload.spec.requirements[{i}]"
        if not isinstance(r["abs"], bool):
            cov.problems.append(f"{w}.abs = {r['abs']!r}: must be true or false")
        for part in ("inputs", "over"):
            for n in sorted(set(r[part]) & names):
                cov.problems.append(
                    f"{w}.{part}.{n}: {n} is a tolerance variable (its values come from each corner's tolerance)"
                )
        for part in ("inputs", "over"):
            for n in sorted(r[part]):
                value = r[part][n]
                try:
                    if part == "inputs":
                        exact = exact_value(value, f"{w}.inputs.{n}")
                        narrowed = _narrows(n, exact, None, env.tolerances)
                    else:
                        pair = [exact_value(x, f"{w}.over.{n}") for x in value]
                        narrowed = _narrows(n, None, pair, env.tolerances)
                except (TypeError, ValueError, IndexError) as exc:
                    narrowed = f"not a value or [lo, hi] range ({exc})"
                if narrowed:
                    cov.problems.append(f"{w}.{part}.{n} = {value!r}: {narrowed}")
        q = f"|{r['quantity']}|" if r["abs"] else r["quantity"]
        lo, hi = (
            None if r[k] is None else encode_exact(exact_value(r[k], f"{w}.{k}")) for k in ("at_least", "at_most")
        )
        fixed = ", ".join(f"{k} = {encode_exact(exact_value(x, f'{w}.inputs.{k}'))}" for k, x in r["inputs"].items())
        over = ", ".join(
            f"{k} in [{encode_exact(exact_value(a, f'{w}.over.{k}'))}, {encode_exact(exact_value(b, f'{w}.over.{k}'))}]"
            for k, (a, b) in r["over"].items()
        )
        cov.statement.append(
            f"requirement {i}: {q} in [{lo or '-inf'}, {hi or 'inf'}] (SI)"
            + (f", {fixed}" if fixed else "")
            + (f", for every {over}" if over else "")
        )


def front_coverage(env: Any) -> Any:
    """What a ``tolerance_front`` payload asserts, for ``verify``: the claims of
    :func:`front_claims` (one per front corner and requirement) and of
    :func:`counterexample_claims` (one per counterexample) must all be stored; each
    toleranced parameter must be a declared exact value (its nominal, not a tolerance);
    no front corner may lie below another (a front lists maximal corners only); each
    counterexample's point must be a part within its corner's tolerances (exactly), the
    declared tolerances and its requirement's ``over`` ranges. That the front is maximal
    between its corners and the counterexamples (the boundary) is not re-proved."""
    from .results import Coverage, ResultError, exact_value

    cov = Coverage()
    payload = env.payload
    for key in ("spec", "front"):
        if key not in payload:
            raise ResultError(f"{env.where}.payload: no '{key}'")
    record, front = payload["spec"], payload["front"]
    counter = payload.get("counterexamples", [])
    if not isinstance(front, list) or not isinstance(counter, list):
        raise ResultError(f"{env.where}.payload: front and counterexamples must be lists")
    nominal = {}
    for j, v in enumerate(record["variables"]):
        n = v["name"]
        if n in nominal:
            # each corner's parts map a name to one range: a second entry would replace
            # the first's tolerance in every claim (L +- 3 % stated, L exact proved)
            cov.problems.append(f"payload.spec.variables[{j}] ({n}): {n} is already a tolerance variable")
        nominal[n] = exact_value(v["nominal"], f"variables[{j}].nominal")
        if n in env.tolerances:
            cov.problems.append(f"payload.spec.variables[{j}] ({n}) is also a declared tolerance")
        elif n not in env.parameters or env.parameters[n] != nominal[n]:
            cov.problems.append(
                f"payload.spec.variables[{j}].nominal ({n} = {v['nominal']}) is not the declared parameter value"
            )
    _check_requirements(record, env, cov)
    if not front:
        # the writer refuses a spec infeasible at zero tolerance (InfeasibleAtZero), so a
        # front has at least one corner; an empty one states nothing and is not a result
        cov.problems.append(
            "payload.front = []: a tolerance front has at least one corner (a spec that fails at zero tolerance"
            " is refused, not written), so an empty front is not a complete result"
        )
    corners = [[exact_value(x, f"front[{k}]") for x in c] for k, c in enumerate(front)]
    for a, ca in enumerate(corners):
        for b, cb in enumerate(corners):
            if a != b and len(ca) == len(cb) and _leq(ca, cb):
                cov.problems.append(f"payload.front[{a}] lies below payload.front[{b}]: not a front of maximal corners")
    cov.required = front_claims(record, front, f"{env.where}.payload")
    cov.required += counterexample_claims(record, counter, f"{env.where}.payload")
    for k, cx in enumerate(counter):  # (its shape was checked by counterexample_claims)
        w = f"payload.counterexamples[{k}]"
        parts = _corner_box(record, cx["corner"], w)
        over = record["requirements"][cx["requirement"]]["over"]
        for n, x in cx["point"].items():
            value = exact_value(x, f"{w}.point.{n}")
            if n in parts:
                lo, hi = parts[n]
            elif n in over:
                lo, hi = (exact_value(e, f"{w}: over.{n}") for e in over[n])
            elif n in env.tolerances:
                lo, hi = env.tolerances[n]
            else:
                cov.problems.append(
                    f"{w}.point.{n}: neither a tolerance variable, a declared tolerance nor an over input"
                )
                continue
            if not lo <= value <= hi:
                cov.problems.append(f"{w}.point.{n} = {x}: outside its range [{lo}, {hi}] (not a part within it)")
    names = ", ".join(f"{v['name']} ({v['kind']})" for v in record["variables"])
    cov.statement.insert(
        0,
        f"tolerance front over {names}: {len(front)} corners; for each, every requirement holds for every part "
        "within those tolerances",
    )
    if counter:
        cov.statement.append(
            f"{len(counter)} counterexamples: at each, a part within those tolerances violates a requirement, so "
            "every tolerance vector at or above that corner fails"
        )
    cov.informative.append(
        "payload.counts, checks, complete, elapsed_s (the paving's bookkeeping) and the maximality of the front "
        "between its corners and the counterexamples (the boundary) are not re-proved"
    )
    return cov


# ---------------------------------------------------------------------------------
# command line: robustpiezo design SPEC (a spec with a [synthesis] table)
# ---------------------------------------------------------------------------------


def constraint_text(r: Any, unit: str) -> str:
    """A spec requirement as text: thresholds rounded outward (a weaker, still true
    statement than the exact spec), ``over`` ranges inward (every printed value is
    covered), fixed inputs exact to 15 digits."""
    from .formatting import format_number
    from .parameters import PARAMETERS

    q = f"|{r.quantity}|" if r.abs else r.quantity
    sides = []
    if r.at_least is not None:
        sides.append(f"{q} >= {format_lower(r.at_least, digits=15, trim=True)} {unit}".rstrip())
    if r.at_most is not None:
        sides.append(f"{q} <= {format_upper(r.at_most, digits=15, trim=True)} {unit}".rstrip())
    text = " and ".join(sides)
    over = [  # inward: lower end rounded up, upper end down
        f"{k} in [{format_upper(a, digits=15, trim=True)}, {format_lower(b, digits=15, trim=True)}]"
        f" {PARAMETERS[k].unit}".rstrip()
        for k, (a, b) in r.over.items()
    ]
    given = [
        f"{k} = {format_number(x, rounding='nearest', digits=15, trim=True)} {PARAMETERS[k].unit}".rstrip()
        for k, x in r.inputs.items()
    ]
    if over:
        text += " for every " + ", ".join(over)
    if given:
        text += " with " + ", ".join(given)
    return text


def run_spec(args: Any, spec: ToleranceSpec) -> int:
    """``robustpiezo design SPEC`` for a tolerance-synthesis spec: the front, printed
    (rounded down), ``--plot`` of two tolerances, ``--json`` (kind ``tolerance_front``).

    Options are checked before any work; the outputs are written together at the end
    (:func:`robustpiezo.files.transaction`). A spec infeasible at zero tolerance is
    refused (exit 2) naming the binding requirement; a partial front (``--max-seconds``)
    does not replace existing files unless ``--allow-partial``."""
    import json
    import os
    import sys
    from dataclasses import replace

    from .design import quantities
    from .files import check_figure_format, check_output, transaction

    refused = {
        "--npz": (args.npz, "a tolerance synthesis has no box arrays to write (use --json)"),
        "--workers": (args.workers or None, "a tolerance synthesis runs in this process"),
        "--scheduler": (getattr(args, "scheduler", None), "a tolerance synthesis runs in this process"),
        "--progress": (getattr(args, "progress", None) or None, "a tolerance synthesis has no progress line"),
        "--json-boxes": (getattr(args, "json_boxes", None), "a tolerance front has no box arrays (all in the JSON)"),
    }
    for option, (value, why) in refused.items():
        if value is not None:
            raise InputError(option, value, "", f"does not apply to a [synthesis] spec: {why}")
    if args.eps:
        by_name = {v.name: v for v in spec.variables}
        variables = dict(by_name)
        for item in args.eps:
            name, _, value = item.partition("=")
            name = name.strip()
            if name not in by_name:
                raise InputError(
                    "--eps", inputs.shown(item), "", f"unknown tolerance variable; known: {sorted(by_name)}"
                )
            v = by_name[name]
            unit = "(dimensionless)" if v.kind == "rel" else v.unit
            eps = exact_number(value, f"--eps {name}", "resolution", unit)
            variables[name] = replace(v, eps=eps)  # checked again (eps > 0)
        spec = replace(spec, variables=tuple(variables[v.name] for v in spec.variables))
    max_seconds = None
    if args.max_seconds is not None:
        max_seconds = inputs.finite_float(args.max_seconds, "--max-seconds", "s", positive=True)
    names = [v.name for v in spec.variables]
    axes = names[:2]
    if args.axes is not None:
        if args.plot is None:
            raise InputError("--axes", args.axes, "", "needs --plot (the axes of the plot)")
        axes = args.axes.split(",")
        if len(axes) != 2 or len(set(axes)) != 2 or not set(axes) <= set(names):
            raise InputError("--axes", inputs.shown(args.axes), "", f"must be X,Y: two different tolerances of {names}")
    if args.plot is not None and len(names) < 2:
        raise InputError(
            "--plot", args.plot, "", f"draws the front of two tolerances; the spec chooses one ({names[0]})"
        )
    targets = {}
    for option, path in (("--json", args.json), ("--plot", args.plot)):
        if path is not None and not (option == "--json" and path == "-"):
            target = check_output(path, option)
            if target in targets.values():
                raise InputError(option, path, "", "is also the path of another output")
            targets[option] = target
    if args.plot is not None:
        check_figure_format(args.plot)
    outcome = spec.solve(max_seconds=max_seconds)
    if isinstance(outcome, InfeasibleAtZero):
        print(f"robustpiezo design: {spec.source}: {outcome}", file=sys.stderr)
        return 2
    out = sys.stdout if args.json != "-" else sys.stderr
    uncertain = [k for k in spec.tolerances.uncertain_names() if k not in names]
    print(
        f"{spec.name}: tolerance synthesis over {len(names)} tolerance{'s' * (len(names) != 1)}, "
        f"{len(spec.constraints)} constraint{'s' * (len(spec.constraints) != 1)}, "
        f"uncertain: {', '.join(uncertain) or '(none)'}",
        file=out,
    )
    known = quantities()
    for r in spec.constraints:
        print(f"  require {constraint_text(r, known[r.quantity][0])}", file=out)
    for v in spec.variables:
        unit = display_unit(v.display or v.unit)
        nominal = _exact_text(v.nominal, v.name)
        print(
            f"  choose the {v.kind} tolerance of {v.name} (nominal {nominal}) in "
            f"[{format_lower(v.range[0], v.display, digits=6, trim=True)}, "
            f"{format_upper(v.range[1], v.display, digits=6, trim=True)}] {unit}, "
            f"resolution {format_upper(v.eps, v.display, digits=6, trim=True)} {unit}",
            file=out,
        )
    print(outcome, file=out)
    infeasible = [c.r for c in outcome.corners.values() if c.verdict == "infeasible"]
    minimal = [c for c in infeasible if not any(d != c and _leq(d, c) for d in infeasible)]
    if minimal:
        print(
            f"  {len(minimal)} minimal corners proved infeasible (a part violating the spec each: every tolerance "
            "vector at or above one fails; --json stores those verify re-proves)",
            file=out,
        )
    existing = [p for p in (args.json, args.plot) if p and p != "-" and os.path.exists(p)]
    if not outcome.complete and existing and not args.allow_partial:
        print(
            f"robustpiezo design: the front is partial (time limit); not replacing {', '.join(existing)} "
            "(--allow-partial to replace them)",
            file=sys.stderr,
        )
        return 1
    notes: list[tuple[str, Any]] = []
    with transaction():  # every file or none
        if args.json:
            from .results import verify_hint, write_result

            result = front_result(spec, outcome)
            if args.json == "-":
                notes.append((json.dumps(result, sort_keys=True, allow_nan=False), sys.stdout))
            else:
                write_result(args.json, result)
                notes.append((f"  result: {args.json} {verify_hint(args.json)}", out))
        if args.plot:
            outcome.plot(args.plot, axes[0], axes[1])
            notes.append((f"  plot: {args.plot} (front of {axes[0]} and {axes[1]})", out))
    for note, stream in notes:
        print(note, file=stream)
    return 0


def _exact_text(x: Fraction, name: str) -> str:
    """A parameter's exact value as text (15 significant digits, nearest) with its SI unit."""
    from .formatting import format_number
    from .parameters import PARAMETERS

    unit = PARAMETERS[name].unit
    shown = "" if unit == "1" else unit  # (dimensionless)
    return f"{format_number(x, rounding='nearest', digits=15, trim=True)} {shown}".rstrip()
