"""Observer error under tolerances: how wrong ``yhat`` can be, guaranteed, and for how long.

The observer (Eq. 15, :class:`robustpiezo.physics.observer.Observer`) is built once
from the *nominal* values of a :class:`~robustpiezo.uncertainty.ToleranceSet`
(``Rp0, Cp0, ibias0, C0`` and ``dp0`` from the nominal beam); the real system has its
parameters anywhere in the tolerance box. With ``y`` (m) the true tip displacement in
``[-ymax, ymax]`` and ``t`` (s) the time since the integrator reset in ``[0, T]``:

- :meth:`ObserverAnalysis.error` - guaranteed enclosure (and inner estimate) of
  ``e = yhat - y`` (m) over the whole box, parameters, ``y`` and ``t`` together;
  relative to full scale, ``e / ymax``;
- :meth:`ObserverAnalysis.envelope` - the same over consecutive slabs of ``t``;
- :meth:`ObserverAnalysis.horizon` - the guaranteed horizon ``T*``: the largest ``T``
  with ``|e| <= spec`` for every parameter of the box and every ``t in [0, T]``, by
  interval set inversion in ``t`` (slabs proved inside the spec, a slab holding a point
  proved outside it, bisection in between);
- :meth:`ObserverAnalysis.force_bias` - the extra error when a tip force ``F`` acts
  (the observer is calibrated on free motion, ``dp_u``, but a force bends the beam with
  ``dp_F = 3/4 dp_u``: ``-25 %`` of the force-induced deflection at nominal);
- :meth:`ObserverAnalysis.leakage_gap` - the error of the first-order leakage model
  (Eq. 12, used by the observer) against the exact single-pole leakage
  (``Qp exp(-t/tau_p)`` for a charge held since the reset).

When the guaranteed enclosure of ``dp`` over the box contains 0 the observer gain is
unbounded: :class:`~robustpiezo.errors.SensorInsensitive` is raised, naming ``dp``
and the stack (for the nominal design, by the physics' ``Observer``).

Defaults (docs/MODEL.md section 8): the default tolerances with ``hal = 150 um``,
``ymax = 300 um``, ``T = 10 s``, ``spec = 150 um``, ``F = 5 mN``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

from . import inputs
from .bounds import Enclosure, bound, bound_many
from .errors import InputError, SensorInsensitive
from .files import save_figure
from .formatting import format_enclosure, format_interval, format_lower, format_number, format_upper, to_unit_float
from .intervals import Interval, interval
from .physics.observer import leak_excess
from .uncertainty import ToleranceSet, exact_number, load_toml

__all__ = [
    "HEADLINE",
    "WINDOW_INPUTS",
    "Horizon",
    "ObserverAnalysis",
    "ObserverReport",
    "ObserverSettings",
    "add_arguments",
    "check_window",
    "leak_excess",
    "load_config",
    "observer_claims",
    "observer_coverage",
    "run",
]

#: Headline quantities of the table: (name in model.QUANTITIES, display unit; the
#: power of ten of each unit is :func:`robustpiezo.formatting.unit_exponent`'s).
HEADLINE: tuple[tuple[str, str], ...] = (
    ("y", "µm"),
    ("f_r", "Hz"),
    ("F_b", "mN"),
    ("dp", "nC/m"),
    ("uo", "V"),
    ("yhat_error", "µm"),
)


_SETTING_UNITS = {"ymax": "m", "T": "s", "spec": "m", "F": "N", "horizon_max": "s", "t_tol": "s"}
#: The model input each setting gives values to (its plausible range applies).
_SETTING_PARAMETER = {"ymax": "y", "T": "t", "spec": "y", "F": "F", "horizon_max": "t"}
#: Model inputs the observer window sets: a config may not give them in [parameters].
WINDOW_INPUTS = ("y", "t", "F")

#: The result states each envelope slab's guaranteed enclosure widened by this fraction
#: of the slab's attained width (a wider enclosure of the same set is still one; 1e-6 of
#: the width cannot be seen on the plot). ``verify`` re-proves every slab with its own
#: engine run, whose roundings need not follow the analysis' ``bound_many`` run: on the
#: default box one slab's lower end came out 1-2 ulps below the analysis' at a monotone
#: corner, however large the budget, and the default result was NOT VERIFIED.
ENVELOPE_PROVABLE_MARGIN = 1e-6


def _provable_outer(e: Enclosure) -> list[float]:
    """``e.outer`` widened by :data:`ENVELOPE_PROVABLE_MARGIN` of ``e``'s attained width (m).

    Sound without directed rounding: ``lo - m`` with ``m >= 0`` is at most ``lo`` exactly,
    and rounding to nearest is monotone, so the float result is at most the float ``lo``
    (likewise ``hi + m >= hi``)."""
    lo, hi = float(e.outer.lo), float(e.outer.hi)
    width = float(e.inner.hi) - float(e.inner.lo)
    m = ENVELOPE_PROVABLE_MARGIN * width if math.isfinite(width) and width > 0 else 0.0
    return [lo - m, hi + m]


@dataclass(frozen=True)
class ObserverSettings:
    """The analysis window: ``ymax`` (m), ``T`` (s), ``spec`` (m), tip force ``F`` (N),
    ``horizon_max`` (s, the search limit of ``T*``), ``slabs`` (envelope resolution),
    ``t_tol`` (s, resolution of ``T*``). Values are exact rationals (decimal input)."""

    ymax: Fraction = Fraction(300, 10**6)
    T: Fraction = Fraction(10)
    spec: Fraction = Fraction(150, 10**6)
    F: Fraction = Fraction(5, 1000)
    horizon_max: Fraction = Fraction(600)
    slabs: int = 24
    t_tol: Fraction = Fraction(1, 10)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> ObserverSettings:
        """Read the ``[observer]`` table (numbers or decimal strings, SI units)."""
        known = set(_SETTING_UNITS) | {"slabs"}
        extra = set(data) - known
        if extra:
            raise InputError(
                f"observer.{sorted(extra)[0]}", data[sorted(extra)[0]], "", f"unknown setting; known: {sorted(known)}"
            )
        values: dict[str, Any] = {}
        for key, unit in _SETTING_UNITS.items():
            if key in data:
                values[key] = exact_number(data[key], f"observer.{key}", unit=unit)
        if "slabs" in data:
            values["slabs"] = inputs.integer(data["slabs"], "observer.slabs", 1, 400)
        return cls(**values)

    def __post_init__(self) -> None:
        for key, unit in _SETTING_UNITS.items():
            v = getattr(self, key)
            v = exact_number(v, f"observer.{key}", unit=unit)
            object.__setattr__(self, key, v)
            if key != "F" and v <= 0:
                raise InputError(f"observer.{key}", float(v), unit, "must be > 0")
            # the window's values are model inputs: y in [-ymax, ymax], t up to horizon_max, F
            param = _SETTING_PARAMETER.get(key)
            if param is not None:
                inputs.plausible(param, v, v, f"observer.{key}", float(v))
        inputs.integer(self.slabs, "observer.slabs", 1, 400)
        if self.horizon_max < self.T:
            raise InputError("observer.horizon_max", float(self.horizon_max), "s", f"must be >= T = {float(self.T)} s")
        if self.t_tol >= self.horizon_max:
            raise InputError(
                "observer.t_tol", float(self.t_tol), "s", f"must be < horizon_max = {float(self.horizon_max)} s"
            )

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {k: float(getattr(self, k)) for k in _SETTING_UNITS}
        out["slabs"] = self.slabs
        return out


@dataclass(frozen=True)
class Horizon:
    """Guaranteed horizon: ``|e| <= spec`` is proved for all ``t in [0, lo]`` (s); a
    violation is proved at ``witness_t <= hi`` (s) (``hi = inf``: none found up to
    ``searched``). ``T*`` lies in ``[lo, hi]``."""

    lo: float
    hi: float
    searched: float
    spec: float
    witness: dict[str, float] | None = None
    proof: tuple[tuple[float, float], ...] = ()  # the t-slabs (s) proved inside, covering [0, lo]

    def __str__(self) -> str:
        """``T*`` for ``|e| <= spec``: the proved lower end rounded down, the upper end up."""
        lower = f"T* >= {format_lower(self.lo, 's', digits=4)} s"
        upper = f"T* <= {format_upper(self.hi, 's', digits=4)} s (violation proved)"
        if not math.isfinite(self.hi):
            upper = f"no violation found up to {format_number(self.searched, 's', rounding='nearest', trim=True)} s"
        spec = format_number(self.spec, "µm", rounding="nearest", trim=True)
        return f"guaranteed horizon for |e| <= {spec} µm: {lower}, {upper}"

    def as_dict(self) -> dict[str, Any]:
        return {
            "T_star_guaranteed_s": self.lo,
            "T_star_upper_s": self.hi if math.isfinite(self.hi) else None,
            "searched_up_to_s": self.searched,
            "spec_m": self.spec,
            "witness": self.witness,
        }


def check_window(ts: ToleranceSet, settings: ObserverSettings, where: str = "observer") -> None:
    """Refuse ``T`` or ``horizon_max`` (s) not below every leakage time constant ``Rp*Cp`` of the box.

    Eq. 12 (first-order leakage) and the observer hold for ``t < Rp*Cp`` only. The
    bound used is the lower end of the interval product ``Rp*Cp``, rounded down: a
    setting below it is below the true smallest time constant.
    """
    box = ts.to_box()
    tau_lo = float((box["Rp"] * box["Cp"]).lo)
    for key in ("T", "horizon_max"):
        v = getattr(settings, key)
        if not v < Fraction(tau_lo):
            raise InputError(
                f"{where}.{key}",
                float(v),
                "s",
                f"must be < {tau_lo:.6g} s, the smallest leakage time constant Rp*Cp of the tolerance box "
                "(Eq. 12 and the observer hold for t < Rp*Cp)",
            )


def _tolerances(ts: ToleranceSet | None) -> ToleranceSet:
    return ToleranceSet.defaults() if ts is None else ts


class ObserverAnalysis:
    """The observer-error analysis of one tolerance set (see the module docstring)."""

    def __init__(self, tolerances: ToleranceSet | None = None, settings: ObserverSettings | None = None) -> None:
        from . import model
        from .physics import observer as obs_mod

        self.tolerances = _tolerances(tolerances)
        self.settings = ObserverSettings() if settings is None else settings
        check_window(self.tolerances, self.settings)
        # The observer is designed on the nominal floats (what the implementation holds);
        # Observer refuses dp0 = 0 with SensorInsensitive (e.g. hah = hal).
        self.nominal = self.tolerances.nominal()
        self.observer = obs_mod.Observer.from_parameters(self.nominal)
        self._model = model
        self._error_first = model.make_yhat_error(self.observer, "first_order").func
        self._error_exact = model.make_yhat_error(self.observer, "exact").func
        self._dp: Enclosure | None = None

    # -- boxes -----------------------------------------------------------------------
    def box(self, t: tuple[Any, Any] | None = None, F: Any = 0) -> dict[str, Interval]:  # noqa: N803
        """The tolerance box plus ``y in [-ymax, ymax]`` (m), ``t`` (s, default ``[0, T]``), ``F`` (N)."""
        s = self.settings
        b = self.tolerances.to_box()
        b["y"] = interval(-s.ymax).hull(interval(s.ymax))
        lo, hi = (Fraction(0), s.T) if t is None else t
        b["t"] = interval(lo).hull(interval(hi))
        b["F"] = interval(F)
        return b

    def check_sensitive(self) -> Enclosure:
        """Guaranteed enclosure of ``dp`` (C/m) over the box; :class:`SensorInsensitive` if it contains 0."""
        from .physics.stack import cantilever_from_parameters

        if self._dp is not None:
            return self._dp
        f = self._model.QUANTITIES["dp"].func
        # (max_iter: a box whose dp cannot be tightened away from 0 is decided by its lever arm below)
        enc = bound(f, self.box(), max_iter=60)
        proved = False
        if bool(enc.outer.straddles_zero()):
            enc, proved = self._sign_proved(enc)
        if bool(enc.outer.straddles_zero()) and not proved:
            raise SensorInsensitive(
                enc.outer,
                stack=cantilever_from_parameters(self.box()).stack,
                params=self.tolerances.describe(),
                detail="the observer gain 1/dp is unbounded somewhere in the tolerance box",
            )
        self._dp = enc
        return enc

    def _sign_proved(self, enc: Enclosure) -> tuple[Enclosure, bool]:
        """``(enc cut to one side of 0, True)`` when the sign of ``dp`` is proved, else ``(enc, False)``.

        ``dp = 2 w (d31s/s11s) e_s / L`` with ``w, d31s, s11s, L > 0`` (their signs are
        checked on entry), so ``dp`` has the sign of the PVDF's lever arm ``e_s``, which
        depends on the thicknesses and moduli only: the bound engine proves its sign where
        the enclosure of ``dp`` (every parameter at once) still straddles 0, e.g. for
        ``hal`` just below ``hah``. A proved ``e_s < 0`` means ``dp < 0`` on the whole box,
        so ``[dp.lo, 0]`` still encloses it (and symmetrically for ``e_s > 0``).
        """
        from dataclasses import replace

        lever = bound(self._model.QUANTITIES["e_s"].func, self.box(), ratio_goal=1.01)
        if float(lever.outer.hi) < 0:
            return replace(enc, outer=Interval(float(enc.outer.lo), min(float(enc.outer.hi), 0.0))), True
        if float(lever.outer.lo) > 0:
            return replace(enc, outer=Interval(max(float(enc.outer.lo), 0.0), float(enc.outer.hi))), True
        return enc, False

    # -- analyses --------------------------------------------------------------------
    def headline(self, max_time: float | None = None) -> dict[str, Enclosure]:
        """Enclosures of the headline quantities (``HEADLINE``) over the box (``t in [0, T]``)."""
        box = self.box()
        out = {}
        for name, _ in HEADLINE:
            if name == "yhat_error":
                out[name] = self.error(max_time=max_time)
                continue
            f = self._model.QUANTITIES[name].func
            out[name] = bound(f, _only(box, name, self), max_time=max_time)
        return out

    def error(self, max_time: float | None = None, ratio_goal: float = 1.005, max_iter: int = 400) -> Enclosure:
        """Enclosure of ``e = yhat - y`` (m) over parameters, ``y`` and ``t in [0, T]``
        (``max_time`` in s, wall clock; ``max_iter`` bisection batches: see ``bound``)."""
        self.check_sensitive()
        return bound(self._error_first, self.box(), max_time=max_time, ratio_goal=ratio_goal, max_iter=max_iter)

    def envelope(self, slabs: int | None = None, max_time: float | None = None) -> list[tuple[float, float, Enclosure]]:
        """``(t_lo, t_hi, enclosure of e)`` on ``slabs`` consecutive slabs of ``[0, T]`` (s, m)."""
        self.check_sensitive()
        n = self.settings.slabs if slabs is None else slabs
        cuts = [self.settings.T * i / n for i in range(n + 1)]
        boxes = [self.box((cuts[i], cuts[i + 1])) for i in range(n)]
        encs = bound_many(self._error_first, boxes, max_time=max_time, ratio_goal=1.01, local=False, samples=32)
        # (each slab's enclosure is guaranteed whether or not its ratio goal was reached)
        return [(float(cuts[i]), float(cuts[i + 1]), encs[i]) for i in range(n)]

    def horizon(self, max_rounds: int = 12, split: int = 8) -> Horizon:
        """The guaranteed horizon ``T*`` (s) for ``|e| <= spec``, by set inversion in ``t``.

        ``[0, horizon_max]`` is cut into slabs; a slab is *inside* when the guaranteed
        enclosure of ``e`` over the box and the slab lies in ``[-spec, spec]`` (spec's
        lower float enclosure), *violating* when a point of the box and slab is proved
        to have ``|e| > spec`` (upper float enclosure). The leftmost slab that is not
        inside is cut into ``split`` sub-slabs and decided again, until it is narrower
        than ``t_tol`` (or after ``max_rounds`` rounds: deterministic). Then ``|e| <= spec`` holds on ``[0, lo]``
        for every parameter of the box (every slab up to ``lo`` was proved inside) and
        fails at the witness time ``hi`` (``inf`` if no violation was found).
        """
        s = self.settings
        self.check_sensitive()
        spec = interval(s.spec)
        spec_lo, spec_hi = float(spec.lo), float(spec.hi)
        rounds = 0
        t_ok = Fraction(0)  # proved on [0, t_ok]
        t_bad, witness = math.inf, None
        proof: list[tuple[float, float]] = []
        a, b = Fraction(0), s.horizon_max  # the undecided region starts at a = t_ok
        while b - a > s.t_tol and rounds < max_rounds:
            rounds += 1
            cuts = [a + (b - a) * i / split for i in range(split + 1)]
            encs = bound_many(
                self._error_first,
                [self.box((cuts[i], cuts[i + 1])) for i in range(split)],
                max_iter=60,
                ratio_goal=1.002,
                local=False,
                samples=32,
                decide=(-spec_lo, spec_lo),
            )
            nxt = None
            for i, enc in enumerate(encs):
                inside = float(enc.outer.lo) >= -spec_lo and float(enc.outer.hi) <= spec_lo
                if inside and nxt is None:
                    t_ok = cuts[i + 1]
                    proof.append((float(cuts[i]), float(cuts[i + 1])))
                    continue
                if nxt is None:
                    nxt = (cuts[i], cuts[i + 1])
                if float(enc.inner.hi) > spec_hi or float(enc.inner.lo) < -spec_hi:
                    arg = enc.argmax if float(enc.inner.hi) > spec_hi else enc.argmin
                    tv = arg.get("t", float(cuts[i + 1]))
                    if tv < t_bad:
                        t_bad, witness = tv, arg
                    break
            if nxt is None:  # everything up to b proved inside
                break
            a = nxt[0]
            b = min(nxt[1], Fraction(t_bad)) if math.isfinite(t_bad) else nxt[1]
        return Horizon(float(t_ok), t_bad, float(s.horizon_max), float(s.spec), witness, tuple(proof))

    def force_bias(self, F: Any = None, max_time: float | None = None) -> Enclosure:  # noqa: N803
        """Enclosure of ``e(F) - e(0)`` (m): the misreading of a tip force ``F`` (N, default
        the settings') by the observer calibrated on free motion, over the box, ``t in [0, T]``
        and ``y = 0`` (it does not depend on ``y``): the model quantity ``force_bias``
        (:func:`robustpiezo.physics.observer.force_bias`) for this observer."""
        self.check_sensitive()
        F = self.settings.F if F is None else F  # noqa: N806
        box = self.box(F=F)
        box["y"] = interval(0)  # no effect (see above); fixing it keeps the search small
        return bound(self._model.make_force_bias(self.observer).func, box, max_time=max_time)

    def leakage_gap(self, max_time: float | None = None) -> Enclosure:
        """Enclosure of ``e_exact - e_first_order`` (m) over the box: the first-order leakage
        model's error, the model quantity ``leakage_gap``
        (:func:`robustpiezo.physics.observer.leakage_gap`) for this observer."""
        self.check_sensitive()
        return bound(self._model.make_leakage_gap(self.observer).func, self.box(), max_time=max_time)

    def result(self, report: ObserverReport) -> dict[str, Any]:
        """``report`` as a re-checkable result envelope (:mod:`robustpiezo.results`).

        ``parameters`` holds the exact nominal value of every parameter (the observer is
        designed on their nearest floats), ``tolerances`` the exact uncertain intervals,
        ``resolution`` the settings (exact decimals). The payload is ``report.as_dict()``
        plus the t-slabs that prove ``T*`` (``horizon.proof_slabs_s``). The claims are
        those :func:`observer_claims` derives from them (and ``robustpiezo verify``
        derives again): the outer enclosure of every headline quantity, ``|e| <= spec``
        on every proof slab, the proved violation at the horizon's witness point, and
        the envelope's outer enclosure on every slab. The observer-error claims name
        ``yhat_error`` with the observer's design values, so any tolerance set is checkable.
        """
        from . import results

        uncertain = self.tolerances.uncertain_names()
        parameters = {k: u.nominal for k, u in self.tolerances.items()}
        settings = _settings_record(self.settings)
        payload = report.as_dict()
        payload["horizon"]["proof_slabs_s"] = [[a, b] for a, b in report.horizon.proof]
        payload = json.loads(json.dumps(results._jsonable(payload, "payload")))
        return results.make_result(
            "observer_error",
            parameters=parameters,
            tolerances={k: (self.tolerances[k].lo, self.tolerances[k].hi) for k in uncertain},
            resolution=settings,
            claims=observer_claims(parameters, settings, payload),
            payload=payload,
        )

    def report(self, envelope: bool = True) -> ObserverReport:
        """Every analysis above, collected."""
        dp = self.check_sensitive()
        head = self.headline()
        err = head["yhat_error"]
        return ObserverReport(
            settings=self.settings,
            tolerances=self.tolerances.describe(),
            observer={
                "Rp0_ohm": float(self.observer.Rp),
                "Cp0_F": float(self.observer.Cp),
                "ibias0_A": float(self.observer.ibias),
                "C0_F": float(self.observer.C),
                "dp0_C_per_m": float(self.observer.dp),
            },
            dp=dp,
            headline=head,
            error=err,
            horizon=self.horizon(),
            force_bias=self.force_bias(),
            leakage_gap=self.leakage_gap(),
            envelope=self.envelope() if envelope else [],
        )


def _only(box: Mapping[str, Interval], name: str, analysis: ObserverAnalysis) -> dict[str, Interval]:
    # y and t are observer inputs; the static quantities are evaluated at the drive u.
    b = dict(box)
    if name in ("y", "f_r", "F_b", "dp"):
        b["t"] = interval(1)
        b["y"] = interval(0)
    if name == "uo":
        b["y"] = interval(0)
    return b


def _settings_record(s: ObserverSettings) -> dict[str, Any]:
    """The settings as stored in a result: exact decimals (``slabs`` an integer)."""
    from .results import encode_exact

    out: dict[str, Any] = {k: encode_exact(getattr(s, k)) for k in _SETTING_UNITS}
    out["slabs"] = s.slabs
    return out


def observer_claims(
    parameters: Mapping[str, Any], settings: Mapping[str, Any], payload: Mapping[str, Any]
) -> list[dict[str, Any]]:
    """The claims (stored form) an observer-error payload needs (see :meth:`ObserverAnalysis.result`).

    ``parameters``: exact nominal values (the observer's design: their nearest floats);
    ``settings``: exact ``ymax``, ``T``, ``spec``; ``payload``: ``report.as_dict()`` with
    ``horizon.proof_slabs_s``. Boxes are built as :meth:`ObserverAnalysis.box` builds them.
    Raises ``KeyError``/``TypeError``/``ValueError`` for a malformed payload."""
    from .numeric import exact_bounds
    from .results import encode_claim, exact_value

    design = {k: float(exact_value(v, f"parameters.{k}")) for k, v in parameters.items()}
    args = {"observer_design": design}
    ymax = exact_value(settings["ymax"], "resolution.ymax")
    spec = exact_value(settings["spec"], "resolution.spec")
    base = {
        "y": (exact_bounds(-ymax)[0], exact_bounds(ymax)[1]),
        "t": (0.0, exact_bounds(exact_value(settings["T"], "resolution.T"))[1]),
        "F": (0.0, 0.0),
    }
    spec_lo, spec_hi = exact_bounds(spec)  # inside: |e| <= spec_lo <= spec; violated: |e| > spec_hi >= spec
    claims = []

    def add(label: str, quantity: str, box: Mapping[str, Any], mode: str, target: Any, parts: str = "") -> None:
        c = {"label": label, "quantity": quantity, "box": dict(box), mode: target}
        if quantity in ("yhat_error", "force_bias", "leakage_gap"):
            c["args"] = args
        if parts:
            c["parts"] = parts
        claims.append(encode_claim(c, f"claim {label!r}"))

    def attained(quantity: str, box: Mapping[str, Any], entry: Mapping[str, Any], path: str) -> None:
        # the attained (inner) ends, each at its witness point (the engine's argmin /
        # argmax): the point's enclosure lies at or below inner_lo (at or above
        # inner_hi), so a part of the declared box, at a y and t of the claim's box,
        # attains a value that far out
        inner_lo, inner_hi = (float(x) for x in entry["inner"])
        for key, target in (("argmin", (-math.inf, inner_lo)), ("argmax", (inner_hi, math.inf))):
            point = entry.get(key)
            if not isinstance(point, dict) or not point:
                continue  # no witness: the coverage rejects the payload (observer_coverage)
            at = dict(box)
            for k, v in point.items():
                x = float(v)
                if k in box and not float(box[k][0]) <= x <= float(box[k][1]):
                    raise ValueError(f"{path}.{key}.{k} = {v!r}: outside the analysis box")
                at[k] = (x, x)
            label = f"{quantity} attains its {key[3:]} end {target} at {path}.{key}"
            add(label, quantity, at, "within", target, parts="witness")

    for name, _ in HEADLINE:
        box = dict(base)
        if name in ("y", "f_r", "F_b", "dp"):
            box.update(t=(1.0, 1.0), y=(0.0, 0.0))
        if name == "uo":
            box.update(y=(0.0, 0.0))
        entry = payload["headline"][name]
        add(f"{name} enclosure", name, box, "within", tuple(entry["outer"]))
        attained(name, box, entry, f"payload.headline.{name}")
    for a, b in payload["horizon"]["proof_slabs_s"]:
        add(
            f"|e| <= spec on t in [{a!r}, {b!r}] s (horizon proof)",
            "yhat_error",
            {**base, "t": (a, b)},
            "within",
            (-spec_lo, spec_lo),
        )
    force = exact_value(settings["F"], "resolution.F")
    force_box = {**base, "y": (0.0, 0.0), "F": exact_bounds(force)}
    add(
        "force_bias enclosure (tip force misread)",
        "force_bias",
        force_box,
        "within",
        tuple(payload["force_bias_m"]["outer"]),
    )
    attained("force_bias", force_box, payload["force_bias_m"], "payload.force_bias_m")
    add(
        "leakage_gap enclosure (first-order leakage model)",
        "leakage_gap",
        base,
        "within",
        tuple(payload["leakage_gap_m"]["outer"]),
    )
    attained("leakage_gap", base, payload["leakage_gap_m"], "payload.leakage_gap_m")
    witness = payload["horizon"]["witness"]
    if payload["horizon"]["T_star_upper_s"] is not None:
        point = {k: (v, v) for k, v in witness.items()}
        add(
            "|e| > spec at the witness point (horizon upper bound)",
            "yhat_error",
            {**base, **point},
            "outside",
            (-spec_hi, spec_hi),
        )
    for i, slab in enumerate(payload["envelope"]):
        a, b = slab["t"]
        add(f"envelope on t in [{a!r}, {b!r}] s", "yhat_error", {**base, "t": (a, b)}, "within", tuple(slab["outer"]))
        # each slab's attained ends at its witness points, a t inside the slab
        attained("yhat_error", {**base, "t": (a, b)}, slab, f"payload.envelope[{i}]")
    return claims


def observer_coverage(env: Any) -> Any:
    """What an observer-error payload asserts, for ``verify`` (:class:`robustpiezo.results.Coverage`).

    Required: :func:`observer_claims`. Checked: the settings and the observer's values
    are those the stored parameters give; ``yhat_error_m`` is the headline enclosure and
    its relative form is recomputed; the proof slabs run from 0 to ``T*`` without a gap;
    the witness lies in the declared box, at ``t <= T*`` upper bound; the envelope's
    slabs tile ``[0, T]``; every attained (inner) end (headline, force bias, leakage gap,
    envelope slabs) has its witness point, which sets only declared tolerances and
    ``t``, ``y``, ``F`` inside the claim's box. Informative: ratios, drivers, natural
    enclosures, run statistics.
    """
    from .physics.observer import Observer
    from .results import Coverage, ResultError, exact_value, witness_problems

    cov = Coverage()
    p, where = env.payload, f"{env.where}.payload"
    res = env.data["resolution"]
    try:
        settings = {k: exact_value(res[k], f"resolution.{k}") for k in _SETTING_UNITS}
        cov.required = observer_claims(env.data["parameters"], res, p)
        horizon, headline = p["horizon"], p["headline"]
        stated = p["settings"]
        slabs = [(float(a), float(b)) for a, b in horizon["proof_slabs_s"]]
        t_lo, t_hi = horizon["T_star_guaranteed_s"], horizon["T_star_upper_s"]
        witness = horizon["witness"]
        envelope = [(float(e["t"][0]), float(e["t"][1])) for e in p["envelope"]]
        err = p["yhat_error_m"]["outer"]
        rel = p["yhat_error_relative_to_ymax"]
        observer = p["observer"]
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        if isinstance(exc, ResultError):
            raise
        raise ResultError(f"{where}: not an observer-error payload: {exc!r}") from None
    cov.statement.append(
        f"observer error over |y| <= {res['ymax']} m, t in [0, {res['T']}] s; horizon for |e| <= {res['spec']} m"
    )
    listed = sorted(str(t).split(" ", 1)[0] for t in p.get("tolerances", []))
    if listed != sorted(env.tolerances):
        cov.problems.append(f"payload.tolerances lists {listed}, the declared tolerances are {sorted(env.tolerances)}")
    if sorted(headline) != sorted(n for n, _ in HEADLINE):
        cov.problems.append(f"payload.headline names {sorted(headline)}, expected {[n for n, _ in HEADLINE]}")
    want = {k: float(v) for k, v in settings.items()}
    if {k: stated.get(k) for k in want} != want or stated.get("slabs") != res.get("slabs"):
        cov.problems.append(f"payload.settings = {stated!r} differ from the stored resolution {want!r}")
    if horizon.get("spec_m") != float(settings["spec"]):
        cov.problems.append(
            f"payload.horizon.spec_m = {horizon.get('spec_m')!r}, the settings say {float(settings['spec'])!r}"
        )
    design = {k: float(x) for k, x in env.parameters.items()}
    from .parameters import nominal as registry_nominal

    obs = Observer.from_parameters({**registry_nominal(), **design})
    rebuilt = {
        "Rp0_ohm": float(obs.Rp),
        "Cp0_F": float(obs.Cp),
        "ibias0_A": float(obs.ibias),
        "C0_F": float(obs.C),
        "dp0_C_per_m": float(obs.dp),
    }
    if observer != rebuilt:
        cov.problems.append(f"payload.observer = {observer!r}, the stored nominal values give {rebuilt!r}")
    if err != headline.get("yhat_error", {}).get("outer"):
        cov.problems.append("payload.yhat_error_m.outer is not the headline yhat_error enclosure")
    ymax = float(settings["ymax"])
    if isinstance(err, list) and len(err) == 2 and rel != [float(err[0]) / ymax, float(err[1]) / ymax]:
        cov.problems.append(f"payload.yhat_error_relative_to_ymax = {rel!r} is not yhat_error_m / ymax")
    if not slabs:
        if t_lo != 0.0:
            cov.problems.append(f"payload.horizon.T_star_guaranteed_s = {t_lo!r} with no proof slab")
    elif slabs[0][0] != 0.0 or any(a != b for (_, a), (b, _) in itertools.pairwise(slabs)) or slabs[-1][1] != t_lo:
        cov.problems.append(
            f"payload.horizon: the proof slabs do not cover [0, T*_guaranteed = {t_lo!r}] s without a gap"
        )
    if t_hi is not None:
        if not isinstance(witness, dict) or "t" not in witness:
            cov.problems.append("payload.horizon.witness: a violation point with its time t is needed for T*_upper")
        else:
            if not (isinstance(t_hi, (int, float)) and witness["t"] <= t_hi):
                cov.problems.append(f"payload.horizon: witness t = {witness['t']!r} is not <= T*_upper = {t_hi!r}")
            if not (isinstance(t_hi, (int, float)) and isinstance(t_lo, (int, float)) and t_lo <= t_hi):
                cov.problems.append(f"payload.horizon: T*_guaranteed = {t_lo!r} > T*_upper = {t_hi!r}")
            box = {"y": (-settings["ymax"], settings["ymax"]), "t": (Fraction(0), settings["horizon_max"])}
            box.update(env.tolerances)
            for k, v in witness.items():
                x = exact_value(v, f"{where}.horizon.witness.{k}")
                if k not in box or not box[k][0] <= x <= box[k][1]:
                    cov.problems.append(f"payload.horizon.witness.{k} = {v!r} lies outside the declared box")
    elif witness is not None:
        cov.problems.append("payload.horizon.witness given without T*_upper")
    if envelope and (
        envelope[0][0] != 0.0
        or any(a != b for (_, a), (b, _) in itertools.pairwise(envelope))
        or envelope[-1][1] != float(settings["T"])
    ):
        cov.problems.append("payload.envelope: the slabs do not tile [0, T] s")
    n = res.get("slabs")
    if envelope and not isinstance(n, bool) and isinstance(n, int) and n > 0:
        # the envelope is the settings' n equal slabs of [0, T] (ObserverAnalysis.envelope)
        cuts = [float(settings["T"] * i / n) for i in range(n + 1)]
        if envelope != [(cuts[i], cuts[i + 1]) for i in range(n)]:
            cov.problems.append(f"payload.envelope: {len(envelope)} slabs, not the settings' {n} equal slabs of [0, T]")
    entries = [(f"payload.headline.{name}", headline[name]) for name in headline]
    entries += [(f"payload.{k}", p.get(k)) for k in ("force_bias_m", "leakage_gap_m")]
    entries += [(f"payload.envelope[{i}]", slab) for i, slab in enumerate(p["envelope"])]
    # (t, y, F: observer_claims refuses a value outside the claim's box)
    cov.problems += witness_problems(entries, env.tolerances, ("t", "y", "F"))
    cov.statement.append(
        "the attained (inner) ends of the headline, the force bias, the leakage gap and every envelope slab:"
        " each at its witness point (argmin, argmax), a part of the declared box (at a t of the slab)"
    )
    cov.informative.append("ratios, drivers, natural enclosures, run statistics")
    cov.informative.append("tolerances (text); horizon.searched_up_to_s")
    return cov


@dataclass
class ObserverReport:
    """The collected results of :meth:`ObserverAnalysis.report` (SI units)."""

    settings: ObserverSettings
    tolerances: list[str]
    observer: dict[str, float]
    dp: Enclosure
    headline: dict[str, Enclosure]
    error: Enclosure
    horizon: Horizon
    force_bias: Enclosure
    leakage_gap: Enclosure
    envelope: list[tuple[float, float, Enclosure]] = field(default_factory=list)

    def __str__(self) -> str:
        """The table that ``robustpiezo observer`` prints (:meth:`table`)."""
        return self.table()

    def as_dict(self) -> dict[str, Any]:
        ymax = float(self.settings.ymax)
        return {
            "settings": self.settings.as_dict(),
            "tolerances": self.tolerances,
            "observer": self.observer,
            "headline": {k: e.as_dict() for k, e in self.headline.items()},
            "yhat_error_m": self.error.as_dict(),
            "yhat_error_relative_to_ymax": [float(self.error.outer.lo) / ymax, float(self.error.outer.hi) / ymax],
            "horizon": self.horizon.as_dict(),
            "force_bias_m": self.force_bias.as_dict(),
            "leakage_gap_m": self.leakage_gap.as_dict(),
            "envelope": [
                {
                    "t": [a, b],
                    "outer": _provable_outer(e),  # what the result claims (verify re-proves it)
                    "inner": [float(e.inner.lo), float(e.inner.hi)],
                    "argmin": dict(e.argmin),
                    "argmax": dict(e.argmax),
                }
                for a, b, e in self.envelope
            ],
        }

    def table(self) -> str:
        """The headline table as text: ``[inner] / [outer]``, ratio, drivers, then the
        observer error, the horizon ``T*``, the force bias and the leakage gap.

        Every number that is a claim is printed through :mod:`robustpiezo.formatting`:
        guaranteed (outer) ranges rounded outward at the printed digit, attained (inner)
        ranges inward, ``T* >=`` rounded down and ``T* <=`` up, so the printed text
        claims no more than what was proved. Ratios, shares and times are no claims
        (rounded to nearest); the settings are printed exactly.
        """
        lines = [
            f"{'quantity':<11} {'unit':<5} {'inner (attained)':>27} {'outer (guaranteed)':>27} {'ratio':>8}  drivers",
        ]
        for name, unit in HEADLINE:
            e = self.headline[name]
            drv = ", ".join(f"{n} {100 * s:.0f}%" for n, s in e.drivers[:3] if s > 0)
            inner = format_enclosure(e.inner, unit, kind="inner")
            outer = format_enclosure(e.outer, unit, kind="outer")
            lines.append(f"{name:<11} {unit:<5} {inner:>27} {outer:>27} {e.ratio:8.5f}  {drv}")
        s = self.settings
        e = self.error
        # e / ymax exactly (ymax is an exact rational), then rounded outward like e itself
        relative = format_interval(
            Fraction(float(e.outer.lo)) / s.ymax, Fraction(float(e.outer.hi)) / s.ymax, "%", kind="outer", digits=4
        )
        h = self.horizon
        lines += [
            "",
            f"observer error e = yhat - y over the box, |y| <= {_setting(s.ymax, 'µm')},"
            f" t in [0, {_setting(s.T, 's').removesuffix(' s')}] s:",
            f"  guaranteed {format_enclosure(e.outer, 'µm', kind='outer')} µm = {relative} % of ymax;"
            f" attained {format_enclosure(e.inner, 'µm', kind='inner')} µm (ratio {e.ratio:.4f}, {e.elapsed:.2f} s)",
            f"  guaranteed horizon T* for |e| <= {_setting(s.spec, 'µm')}: T* >= {format_lower(h.lo, 's', digits=4)} s"
            + (
                f", T* <= {format_upper(h.hi, 's', digits=4)} s (violation proved)"
                if math.isfinite(h.hi)
                else f" (no violation found up to {_setting(Fraction(h.searched), 's')})"
            ),
            f"  tip force F = {_setting(s.F, 'mN')} misread by {format_enclosure(self.force_bias.outer, 'µm')} µm"
            f" (attained {format_enclosure(self.force_bias.inner, 'µm', kind='inner')} µm)",
            f"  first-order vs exact leakage gap: {format_enclosure(self.leakage_gap.outer, 'nm')} nm",
        ]
        return "\n".join(lines)


def _setting(value: Fraction, unit: str) -> str:
    """A setting (exact rational, SI) with its unit; exact for decimal input up to 15 digits."""
    return format_number(value, unit, rounding="nearest", digits=15, trim=True, with_unit=True)


# ---------------------------------------------------------------------------------
# figure
# ---------------------------------------------------------------------------------


def plot_envelope(report: ObserverReport, path: str | os.PathLike[str], observer: str = "") -> Path:
    """Write the envelope ``e(t)`` (µm) as a PNG (matplotlib Agg), atomically.

    ``report`` needs ``settings``, ``envelope`` and ``horizon`` only; ``observer`` names
    the observer in the title (e.g. ``"calibrated"``; default: the nominal one).

    The guaranteed band of each slab is drawn from its enclosure converted to µm with
    outward rounding (:func:`robustpiezo.formatting.to_unit_float`), the attained lines
    with inward rounding, so even the plotted floats claim nothing unproved. The legend
    sits below the axes, where it covers no curve.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    s = report.settings
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    for i, (a, b, e) in enumerate(report.envelope):
        first = i == 0
        ax.fill_between(
            [a, b],
            to_unit_float(e.outer.lo, "µm", rounding="down"),
            to_unit_float(e.outer.hi, "µm", rounding="up"),
            color="tab:blue",
            alpha=0.25,
            lw=0,
            label="guaranteed enclosure (outer)" if first else None,
        )
        for end, rounding in ((e.inner.hi, "down"), (e.inner.lo, "up")):
            value = to_unit_float(end, "µm", rounding=rounding)
            ax.plot([a, b], [value] * 2, color="tab:blue", lw=1.2, label="attained range (inner)" if first else None)
            first = False
    spec = to_unit_float(s.spec, "µm", rounding="nearest")
    ax.axhline(spec, color="tab:red", ls="--", lw=1, label=f"spec |e| <= {_setting(s.spec, 'µm')}")
    ax.axhline(-spec, color="tab:red", ls="--", lw=1)
    reach = max([spec] + [max(abs(float(e.outer.lo)), abs(float(e.outer.hi))) * 1e6 for _, _, e in report.envelope])
    ax.set_ylim(-1.12 * reach, 1.12 * reach)  # (view limits only: room around the spec lines)
    h = report.horizon
    horizon = f"T* >= {format_lower(h.lo, 's', digits=4)} s"
    if math.isfinite(h.hi):
        horizon += f", T* <= {format_upper(h.hi, 's', digits=4)} s"
    ax.set_xlabel("t since the integrator reset (s)")
    ax.set_ylabel("e = yhat - y (µm)")
    ax.set_title(
        f"{observer + ' ' if observer else ''}observer error over the tolerance box, |y| <= {_setting(s.ymax, 'µm')}\n"
        f"horizon for |e| <= {_setting(s.spec, 'µm')}: {horizon}",
        fontsize=10,
    )
    ax.grid(True, alpha=0.3)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=3, fontsize=8, frameon=False)
    fig.tight_layout()
    try:
        save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)
    return path


# ---------------------------------------------------------------------------------
# command line: robustpiezo observer
# ---------------------------------------------------------------------------------


def load_config(path: str | os.PathLike[str] | None) -> tuple[ToleranceSet, ObserverSettings]:
    """Tolerances (``[parameters]``) and settings (``[observer]``) from a TOML file, or the defaults.

    The file is read bounded (:mod:`robustpiezo.inputs`); errors name the file and the key.
    ``y``, ``t`` and ``F`` are the analysis window's (``[observer]`` ``ymax``, ``T``, ``F``)
    and are refused in ``[parameters]``.
    """
    if path is None:
        return ToleranceSet.defaults(), ObserverSettings()
    where = os.fspath(path)
    data = load_toml(where if where else "")
    extra = sorted(set(data) - {"parameters", "observer"})
    if extra:
        raise InputError(f"{where}: config", extra, "", "unknown table(s); known: [parameters], [observer]")
    params = inputs.table(data.get("parameters", {}), f"{where}: [parameters]")
    obs = inputs.table(data.get("observer", {}), f"{where}: [observer]")
    for key in WINDOW_INPUTS:
        if key in params:
            raise InputError(
                f"{where}: [parameters].{key}",
                inputs.shown(params[key]),
                "",
                "is set by the analysis window: use [observer] ymax (y in [-ymax, ymax]), T (t in [0, T]) or F",
            )
    try:
        ts, settings = ToleranceSet.from_mapping(params), ObserverSettings.from_mapping(obs)
        check_window(ts, settings)
        return ts, settings
    except InputError as exc:
        table = "observer" if exc.name.startswith("observer.") else "parameters"
        key = exc.name.removeprefix("observer.")
        raise InputError(f"{where}: [{table}].{key}", exc.value, exc.unit, exc.reason) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``robustpiezo observer``."""
    parser.add_argument("--config", metavar="FILE", help="TOML file with [parameters] and [observer] tables")
    parser.add_argument(
        "--json",
        nargs="?",
        const="-",
        metavar="PATH",
        help="write the re-checkable JSON result to PATH (default: stdout); check it with robustpiezo verify",
    )
    parser.add_argument(
        "--plot",
        metavar="PNG",
        default="observer-envelope.png",
        help="envelope figure (default: %(default)s in the current directory; its path is printed)",
    )
    parser.add_argument("--no-plot", action="store_true", help="do not write the envelope figure")
    parser.add_argument(
        "--calibration",
        metavar="FILE",
        help="analyse the observer calibrated on each part: a TOML file with a [calibration] table, or 'default'"
        " for the embedded defaults (robustpiezo.calibration); prints the error budget and the reset period"
        " and draws the calibrated observer's envelope (--plot, --no-plot)",
    )


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse unwritable output paths and an unknown figure format before any work."""
    from .files import check_figure_format, check_output

    plot = None if args.no_plot else check_output(args.plot, "--plot")
    if plot is not None:
        check_figure_format(args.plot)
    if args.json is not None and args.json != "-" and check_output(args.json, "--json") == plot:
        raise InputError("--json", args.json, "", "is also the --plot path")


def run(args: argparse.Namespace) -> int:
    """``robustpiezo observer``: table of enclosures, observer error, ``T*``, envelope PNG."""
    from .files import transaction

    ts, settings = load_config(args.config)
    if getattr(args, "calibration", None) is not None:  # an empty value is refused by the loader, not ignored
        from .calibration import run_calibrated

        return run_calibrated(args, ts, settings)
    _check_outputs(args)
    analysis = ObserverAnalysis(ts, settings)
    report = analysis.report(envelope=not args.no_plot)
    with transaction():  # the figure and the JSON together, or neither
        written = None if args.no_plot else plot_envelope(report, args.plot)
        if args.json:
            from .results import write_result

            result = analysis.result(report)
            if args.json != "-":
                write_result(args.json, result)
    print_outputs(report.table(), args.json, result if args.json else None, written, "envelope e(t)")
    return 0


def print_outputs(text: str, json_path: str | None, result: Mapping | None, figure: str | None, what: str) -> None:
    """The end of an observer command: ``text`` and where each file went, on stdout, or
    on stderr when the JSON ``result`` goes to stdout (``json_path == "-"``), so that the
    table never mixes into the JSON."""
    out = sys.stderr if json_path == "-" else sys.stdout
    print(text, file=out)
    if figure:
        print(f"\n{what} written to {figure}", file=out)
    if json_path == "-":
        print(json.dumps(result, indent=1, sort_keys=True, allow_nan=False))
    elif json_path:
        from .results import verify_hint

        print(f"result written to {json_path} {verify_hint(json_path)}", file=out)
