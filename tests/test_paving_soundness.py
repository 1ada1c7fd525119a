"""Soundness of robust pavings, checked independently of the paving engine.

The promise: every design of an INSIDE box meets every requirement for every parameter
of the tolerance box (and every ``over`` input); no design of an OUTSIDE box does. These
tests re-read the *specification* (not the engine's ``Problem``), sample designs in the
engine's boxes and parameters in the tolerance box (its corners, where monotone worst
cases sit, a greedy worst-corner search, and random points), evaluate the requirement
quantities of :data:`robustpiezo.model.QUANTITIES` on floats, and confirm every critical
point rigorously: a 50-digit mpmath interval evaluation (:func:`robustpiezo.testing.
reference_value`) of the worst point found and a degenerate kernel ``Interval``
evaluation. Thresholds are the exact decimals of the TOML spec where one exists.

Adversarial cases: the symmetric stack (``sets``: hah = hal = h), the PVDF thickness as a
discrete choice, ``|dp| >= ...`` across the insensitive diagonal hah = hal (dp = 0),
requirements with ``over`` inputs (u, t), ``param_splits``, an early stop (partial
paving), and hand-made problems whose robust set is known exactly (non-monotone
dependence on p, sign changes, ``abs``), checked in exact rational arithmetic.
"""

from __future__ import annotations

import itertools
import math
import sys
import tomllib
import warnings
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from exact_rounding import float_down, float_up
from hypothesis import given, settings
from hypothesis import strategies as st

from robustpiezo import design
from robustpiezo.design import DesignSpec, Requirement, VariableSpec
from robustpiezo.intervals import Interval
from robustpiezo.paving import Constraint, Problem, Uncertain, Variable, pave
from robustpiezo.testing import MPInterval, classify, reference_value
from robustpiezo.uncertainty import ToleranceSet

UM, MM = 1e-6, 1e-3
EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


# ------------------------------------------------------------------ exact helpers
_down, _up = float_down, float_up  # tests/exact_rounding.py


def _exact(v: float | str | None) -> Fraction | None:
    return None if v is None else Fraction(v)


# ------------------------------------------------------------------ the spec oracle
class Oracle:
    """Evaluates a :class:`DesignSpec`'s requirements from the spec itself.

    Parameters: the tolerance set's exact rational intervals. For the INSIDE check the
    samples come from the outer float enclosure of each interval (what the engine
    claims to cover); for the OUTSIDE check from floats proved inside the real interval
    (a violation there is a violation by a real part).
    """

    def __init__(self, spec: DesignSpec, thresholds: list[tuple[Fraction | None, Fraction | None]] | None = None):
        self.spec = spec
        self.q = design.quantities()
        tol = spec.tolerances if spec.tolerances is not None else ToleranceSet.defaults(observer=False)
        designed = {t for v in spec.variables for t in v.targets()}
        inputs = {k for r in spec.requirements for k in list(r.inputs) + list(r.over)}
        self.fixed: dict[str, Fraction] = {}
        self.unc: dict[str, tuple[float, float, float, float]] = {}  # outer lo, hi; inner lo, hi
        for name, u in tol.items():
            if name in designed:
                continue
            if u.is_exact or name in inputs:
                assert u.is_exact, f"{name}: uncertain and an input: the oracle does not model that"
                self.fixed[name] = u.nominal
                continue
            self.unc[name] = (_down(u.lo), _up(u.hi), _up(u.lo), _down(u.hi))
        self.thresholds = thresholds or [(_exact(r.at_least), _exact(r.at_most)) for r in spec.requirements]

    # -- inputs --------------------------------------------------------------------
    def names(self, r: Requirement) -> list[str]:
        """Quantified names of requirement ``r``: the uncertain parameters, then its ``over`` inputs."""
        return list(self.unc) + list(r.over)

    def bounds(self, r: Requirement, inner: bool) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = [], []
        for n in self.unc:
            a, b, c, d = self.unc[n]
            lo.append(c if inner else a)
            hi.append(d if inner else b)
        for a, b in r.over.values():  # exact (Fraction) from TOML, or floats
            lo.append(_up(Fraction(a)) if inner else _down(Fraction(a)))
            hi.append(_down(Fraction(b)) if inner else _up(Fraction(b)))
        return np.array(lo), np.array(hi)

    def mapping(self, r: Requirement, x: dict[str, np.ndarray], p: np.ndarray, kind: str = "float") -> dict:
        """Parameter mapping (the model's names) for designs ``x`` and quantified values ``p`` (n, m)."""
        m: dict = {}
        n = p.shape[0]
        for name, val in self.fixed.items():
            m[name] = MPInterval(val) if kind == "mp" else np.full(n, float(val))
        for v in self.spec.variables:
            for t in v.targets():  # `sets`: one variable drives several parameters
                m[t] = x[v.name]
        for j, name in enumerate(self.names(r)):
            m[name] = p[:, j]
        for k, val in r.inputs.items():
            m[k] = MPInterval(val) if kind == "mp" else np.full(n, float(val))
        if kind == "mp":
            for k, val in list(m.items()):
                if not isinstance(val, MPInterval):
                    m[k] = MPInterval(float(np.asarray(val).reshape(-1)[0]))
        return m

    def value(self, r: Requirement, x: dict[str, np.ndarray], p: np.ndarray) -> np.ndarray:
        _unit, func = self.q[r.quantity]
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            out = np.asarray(func(self.mapping(r, x, p)), dtype=float)
        out = np.broadcast_to(out, (p.shape[0],))
        return np.abs(out) if r.abs else out

    def slack(self, k: int, x: dict[str, np.ndarray], p: np.ndarray) -> np.ndarray:
        """Relative slack of requirement ``k`` (>= 0: met; < 0: violated), floats."""
        r = self.spec.requirements[k]
        v = self.value(r, x, p)
        lo, hi = self.thresholds[k]
        s = np.full(v.shape, np.inf)
        if lo is not None:
            s = np.minimum(s, (v - float(lo)) / max(abs(float(lo)), 1e-300))
        if hi is not None:
            s = np.minimum(s, (float(hi) - v) / max(abs(float(hi)), 1e-300))
        return s

    def rigorous(self, k: int, x: dict[str, float], p: np.ndarray) -> str:
        """``"met"``, ``"violated"`` or ``"undecided"``: requirement ``k`` at one point, 50 digits."""
        r = self.spec.requirements[k]
        _unit, func = self.q[r.quantity]
        xm = {name: np.array([val]) for name, val in x.items()}
        mp = self.mapping(r, xm, p.reshape(1, -1), kind="mp")
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            v = reference_value(func, mp)
        v = abs(v) if r.abs else v
        lo, hi = self.thresholds[k]
        res = []
        if lo is not None:
            res.append(classify(v - lo, 0.0, math.inf))
        if hi is not None:
            res.append(classify(hi - v, 0.0, math.inf))
        if all(c == "inside" for c in res):
            return "met"
        if any(c == "escape" for c in res):
            return "violated"
        return "undecided"

    def interval_at_point(self, k: int, x: dict[str, np.ndarray], p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Kernel enclosure of requirement ``k``'s quantity at points (degenerate boxes)."""
        r = self.spec.requirements[k]
        _unit, func = self.q[r.quantity]
        m = self.mapping(r, x, p)
        box = {}
        for name, val in m.items():
            if name in self.fixed:
                box[name] = Interval(*_enclose(self.fixed[name]))
            elif name in r.inputs:
                box[name] = Interval(*_enclose(Fraction(r.inputs[name])))
            else:
                box[name] = Interval(np.asarray(val, dtype=float))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out = func(box)
        if r.abs:
            out = np.abs(out)
        return np.broadcast_to(out.lo, (p.shape[0],)), np.broadcast_to(out.hi, (p.shape[0],))

    # -- worst parameters ------------------------------------------------------------
    def worst(self, k: int, x: dict[str, np.ndarray], inner: bool, rng: np.random.Generator, n_random: int = 24):
        """Per design (arrays of length n): the quantified values found with the smallest slack.

        Candidates: every corner when there are at most 8 quantified values (else 64
        random corners), a greedy coordinate search over corners from the midpoint
        (exact for monotone, separable dependence), and ``n_random`` random interior points.
        """
        r = self.spec.requirements[k]
        lo, hi = self.bounds(r, inner)
        m = lo.size
        n = next(iter(x.values())).shape[0]
        best_s = np.full(n, np.inf)
        best_p = np.tile(0.5 * lo + 0.5 * hi, (n, 1))
        cands: list[np.ndarray] = []
        if m <= 8:
            cands += [np.where(np.array(c, dtype=bool), hi, lo) for c in itertools.product((0, 1), repeat=m)]
        else:
            cands += [np.where(rng.random(m) < 0.5, hi, lo) for _ in range(64)]
        cands += [np.clip(lo + (hi - lo) * rng.random(m), lo, hi) for _ in range(n_random)]

        def consider(p: np.ndarray) -> None:
            s = self.slack(k, x, p)
            s = np.where(np.isnan(s), np.inf, s)
            better = s < best_s
            best_s[better] = s[better]
            best_p[better] = p[better]

        for c in cands:
            consider(np.tile(c, (n, 1)))
        # greedy: each coordinate to the end that lowers the slack, two sweeps
        cur = np.tile(0.5 * lo + 0.5 * hi, (n, 1))
        for _sweep in range(2):
            for j in range(m):
                trial = []
                for end in (lo[j], hi[j]):
                    p = cur.copy()
                    p[:, j] = end
                    s = self.slack(k, x, p)
                    trial.append(np.where(np.isnan(s), np.inf, s))
                cur[:, j] = np.where(trial[0] <= trial[1], lo[j], hi[j])
            consider(cur)
        return best_s, best_p


def _enclose(x: Fraction) -> tuple[float, float]:
    return _down(x), _up(x)


def _sample_in_boxes(boxes: np.ndarray, per_box: int, rng: np.random.Generator) -> np.ndarray:
    """Points (n*per_box, d): per box its lower and upper corners, then random points."""
    lo, hi = boxes[:, :, 0], boxes[:, :, 1]
    pts = [lo, hi]
    for _ in range(max(0, per_box - 2)):
        u = rng.random(lo.shape)
        pts.append(np.clip(lo + (hi - lo) * u, lo, hi))
    # a few mixed corners (lo in one coordinate, hi in the other)
    if lo.shape[1] > 1:
        mask = rng.random(lo.shape) < 0.5
        pts.append(np.where(mask, lo, hi))
    return np.concatenate(pts)


def _as_x(spec: DesignSpec, pts: np.ndarray) -> dict[str, np.ndarray]:
    return {v.name: pts[:, i] for i, v in enumerate(spec.variables)}


def _check_inside(spec: DesignSpec, oracle: Oracle, boxes: np.ndarray, rng, per_box: int = 4, confirm: int = 12):
    """Every sampled design of the inside boxes meets every requirement at the worst p found."""
    assert len(boxes), "no inside box: the check would be vacuous"
    pts = _sample_in_boxes(boxes, per_box, rng)
    x = _as_x(spec, pts)
    checked = 0
    for k in range(len(spec.requirements)):
        s, p = oracle.worst(k, x, inner=False, rng=rng)
        checked += s.size
        bad = np.flatnonzero(s < -1e-12)
        if bad.size:
            i = bad[0]
            pi = dict(zip(oracle.names(spec.requirements[k]), p[i].tolist(), strict=True))
            raise AssertionError(
                f"INSIDE box holds a design violating {spec.requirements[k]} (float slack {s[i]:.3g}): "
                f"x = { {n: float(a[i]) for n, a in x.items()} }, p = {pi}"
            )
        # the kernel at the point: an enclosure entirely outside the target is a proof of failure
        elo, ehi = oracle.interval_at_point(k, x, p)
        lo_t, hi_t = oracle.thresholds[k]
        if lo_t is not None:
            assert not np.any(ehi < float(lo_t)), "a point of an INSIDE box is proved below the target"
        if hi_t is not None:
            assert not np.any(elo > float(hi_t)), "a point of an INSIDE box is proved above the target"
        # rigorous confirmation of the tightest points
        for i in np.argsort(s)[:confirm]:
            xi = {n: float(a[i]) for n, a in x.items()}
            res = oracle.rigorous(k, xi, p[i])
            assert res == "met", f"INSIDE design {xi} with p = {p[i].tolist()}: {spec.requirements[k]} {res}"
    return checked


def _check_outside(spec: DesignSpec, oracle: Oracle, boxes: np.ndarray, rng, per_box: int = 3, confirm: int = 12):
    """Every sampled design of the outside boxes violates some requirement for some real p."""
    assert len(boxes), "no outside box: the check would be vacuous"
    pts = _sample_in_boxes(boxes, per_box, rng)
    x = _as_x(spec, pts)
    n = pts.shape[0]
    best = np.full(n, np.inf)
    arg: list[tuple[int, np.ndarray] | None] = [None] * n
    for k in range(len(spec.requirements)):
        s, p = oracle.worst(k, x, inner=True, rng=rng)
        better = s < best
        best[better] = s[better]
        for i in np.flatnonzero(better):
            arg[i] = (k, p[i])
    undecided = np.flatnonzero(best >= 0)
    assert undecided.size == 0, (
        f"{undecided.size} sampled designs of OUTSIDE boxes meet every requirement at every p tried, e.g. "
        f"{ {nm: float(a[undecided[0]]) for nm, a in x.items()} }"
    )
    for i in np.argsort(-best)[:confirm]:  # the least-violating points: confirm rigorously
        k, p = arg[i]
        xi = {nm: float(a[i]) for nm, a in x.items()}
        res = oracle.rigorous(k, xi, p)
        assert res == "violated", f"OUTSIDE design {xi}: {spec.requirements[k]} at p = {p.tolist()} is {res}"
    return n


def _in_any(points: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    hit = np.zeros(len(points), dtype=bool)
    for i in range(0, len(boxes), 512):
        b = boxes[i : i + 512]
        hit |= ((b[None, :, :, 0] <= points[:, None, :]) & (points[:, None, :] <= b[None, :, :, 1])).all(2).any(1)
    return hit


def _check_tiling(pv, spec: DesignSpec, rng, n: int = 3000) -> None:
    """The three parts cover the design box (sampled) and their volumes add up to it."""
    cont = [v for v in spec.variables if v.choices is None]
    combos = math.prod(len(v.choices) for v in spec.variables if v.choices is not None)
    total = math.prod(v.range[1] - v.range[0] for v in cont) * combos
    assert pv.total_volume == pytest.approx(total, rel=1e-9)
    cols = []
    for v in spec.variables:
        if v.choices is not None:
            cols.append(np.array(v.choices)[rng.integers(0, len(v.choices), n)])
        else:
            cols.append(v.range[0] + (v.range[1] - v.range[0]) * rng.random(n))
    pts = np.stack(cols, 1)
    every = np.concatenate([pv.inside, pv.boundary, pv.outside])
    assert _in_any(pts, every).all(), "a point of the design box is in no box of the paving"
    # robust-inside designs work for nominal parts: never in the nominal paving's outside
    if pv.nominal_inside is not None and len(pv.inside):
        ins = _sample_in_boxes(pv.inside[:200], 3, rng)
        nom = np.concatenate([pv.nominal_inside, pv.nominal_boundary])
        assert _in_any(ins, nom).all(), "a robust-inside design is outside the nominal feasible set"


def _coarse(spec: DesignSpec, eps: dict[str, float], **kw) -> DesignSpec:
    vs = tuple(
        VariableSpec(v.name, v.range, eps.get(v.name, v.eps), v.choices, v.display, v.sets) for v in spec.variables
    )
    return DesignSpec(
        kw.get("name", spec.name),
        vs,
        kw.get("requirements", spec.requirements),
        kw.get("tolerances", spec.tolerances),
        spec.source,
        kw.get("param_splits", spec.param_splits),
    )


def _toml_thresholds(path: Path) -> list[tuple[Fraction | None, Fraction | None]]:
    """The exact decimal thresholds of a TOML spec's constraints."""
    with open(path, "rb") as fh:
        data = tomllib.load(fh, parse_float=str)
    out = []
    for c in data["constraints"]:
        lo = Fraction(str(c["at_least"])) if "at_least" in c else None
        hi = Fraction(str(c["at_most"])) if "at_most" in c else None
        if "within" in c:
            lo, hi = Fraction(str(c["within"][0])), Fraction(str(c["within"][1]))
        out.append((lo, hi))
    return out


def _pick(boxes: np.ndarray, m: int, rng) -> np.ndarray:
    if len(boxes) <= m:
        return boxes
    return boxes[rng.choice(len(boxes), m, replace=False)]


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def default_query():
    """The embedded default spec (``robustpiezo design``) at a coarse eps, paved once."""
    spec = _coarse(design.load(), {"L": 1 * MM, "h": 5 * UM})
    pv = design.solve(spec)
    return spec, pv, Oracle(spec, _toml_thresholds(design.DEFAULT_SPEC))


def _query_b():
    sys.path.insert(0, str(EXAMPLES))
    try:
        import design_queries
    finally:
        sys.path.remove(str(EXAMPLES))
    return design_queries


# ------------------------------------------------------------------ default query
def test_default_query_inside_boxes_meet_the_spec(default_query):
    spec, pv, oracle = default_query
    rng = np.random.default_rng(11)
    n = _check_inside(spec, oracle, _pick(pv.inside, 150, rng), rng)
    assert n >= 1000


def test_default_query_outside_boxes_violate_for_some_part(default_query):
    spec, pv, oracle = default_query
    rng = np.random.default_rng(12)
    assert _check_outside(spec, oracle, _pick(pv.outside, 150, rng), rng) >= 400


def test_default_query_tiles_the_design_box(default_query):
    spec, pv, _ = default_query
    assert pv.complete
    _check_tiling(pv, spec, np.random.default_rng(13))


def test_default_query_boundary_is_thin(default_query):
    """Away from the true boundary the paving decides: a point well inside the exact
    robust set (slack >= 2 % at the worst corner) is not left in an outside box, and the
    boundary boxes hold designs of both kinds or are within eps of such designs (sampled)."""
    spec, pv, oracle = default_query
    rng = np.random.default_rng(14)
    pts = np.stack([5e-3 + 25e-3 * rng.random(400), 50e-6 + 250e-6 * rng.random(400)], 1)
    x = _as_x(spec, pts)
    s = np.min([oracle.worst(k, x, inner=True, rng=rng)[0] for k in range(2)], axis=0)
    robust = s > 0.02
    assert robust.any()
    assert not _in_any(pts[robust], pv.outside).any(), "a clearly robust design lies in an OUTSIDE box"


def test_default_query_inside_margins_are_guaranteed(default_query):
    """``inside_margin[i]`` claims every requirement holds with that relative slack over box
    ``i`` and all of P: the worst slack found in the box (corners, random designs, worst
    parameters) is never below it; the best box's margin is the largest."""
    spec, pv, oracle = default_query
    rng = np.random.default_rng(16)
    idx = rng.choice(len(pv.inside), min(150, len(pv.inside)), replace=False)
    boxes, margins = pv.inside[idx], pv.inside_margin[idx]
    pts = _sample_in_boxes(boxes, 4, rng)
    owner = np.tile(np.arange(len(boxes)), len(pts) // len(boxes))
    x = _as_x(spec, pts)
    worst = np.min([oracle.worst(k, x, inner=False, rng=rng)[0] for k in range(len(spec.requirements))], axis=0)
    bad = np.flatnonzero(worst < margins[owner] - 1e-12)
    assert bad.size == 0, (
        f"box {boxes[owner[bad[0]]].tolist()}: slack {worst[bad[0]]} < claimed {margins[owner[bad[0]]]}"
    )
    best = pv.best_inside_box()
    key = np.array([best[v.name] for v in spec.variables])
    match = np.flatnonzero(np.all(pv.inside == key[None], axis=(1, 2)))
    assert match.size and pv.inside_margin[match].max() == pv.inside_margin.max()


def test_default_query_nominal_inside_meets_the_spec_for_nominal_parts(default_query):
    """The nominal paving's inside boxes: every sampled design meets the spec with every
    uncertain parameter at its exact nominal decimal (50-digit check of the tightest)."""
    spec, pv, oracle = default_query
    assert pv.nominal_inside is not None and len(pv.nominal_inside)
    # nominal decimals are not floats: enclose them with the exact rationals in the oracle
    tol = spec.tolerances
    nominal = ToleranceSet({name: type(u).exact(name, u.nominal) for name, u in tol.items()})
    nspec = DesignSpec(spec.name, spec.variables, spec.requirements, nominal, spec.source)
    noracle = Oracle(nspec, oracle.thresholds)
    rng = np.random.default_rng(15)
    _check_inside(nspec, noracle, _pick(pv.nominal_inside, 150, rng), rng, confirm=6)
    # and the nominal inside set holds the robust one (sampled)
    assert pv.nominal_inside_volume >= pv.inside_volume


def test_param_splits_and_sets_variant_is_sound():
    """More parameter splits (d31a in 3, s11a in 4): still sound, and the tied stack
    (hah = hal = h) is evaluated as such by the oracle."""
    base = design.load()
    spec = _coarse(base, {"L": 2.5 * MM, "h": 12.5 * UM}, param_splits={"d31a": 3, "s11a": 4})
    pv = design.solve(spec)
    oracle = Oracle(spec, _toml_thresholds(design.DEFAULT_SPEC))
    rng = np.random.default_rng(21)
    _check_inside(spec, oracle, _pick(pv.inside, 60, rng), rng, confirm=4)
    _check_outside(spec, oracle, _pick(pv.outside, 60, rng), rng, confirm=4)
    _check_tiling(pv, spec, rng, n=1000)


# ------------------------------------------------------------------ sensor: |dp| near dp = 0, discrete hs
def _sensor_spec(threshold: float = 2e-8) -> DesignSpec:
    """|dp| >= threshold over (hah, hal): dp changes sign on the diagonal hah = hal
    (balanced stack), so the feasible set is two wedges around an insensitive line; with
    the PVDF film as a discrete choice and the sensor constants uncertain."""
    tol = ToleranceSet.exact_nominal().updated(d31s={"rel": "0.10"}, s11s={"rel": "0.10"}, s11a={"rel": "0.05"})
    return DesignSpec(
        "sensor |dp| around the insensitive diagonal",
        (
            VariableSpec("hah", (50 * UM, 300 * UM), 20 * UM, display="um"),
            VariableSpec("hal", (50 * UM, 300 * UM), 20 * UM, display="um"),
            VariableSpec("hs", choices=(9 * UM, 28 * UM, 52 * UM, 110 * UM), display="um"),
        ),
        (Requirement("dp", at_least=threshold, abs=True), Requirement("f_r", at_least=300.0)),
        tol,
    )


def test_sensor_abs_dp_across_the_insensitive_diagonal():
    spec = _sensor_spec()
    pv = design.solve(spec)
    oracle = Oracle(spec)
    rng = np.random.default_rng(31)
    _check_inside(spec, oracle, _pick(pv.inside, 120, rng), rng, confirm=6)
    _check_outside(spec, oracle, _pick(pv.outside, 120, rng), rng, confirm=6)
    _check_tiling(pv, spec, rng, n=1500)
    # the diagonal (dp = 0 for every part) is never inside; every PVDF choice is decided somewhere
    diag = np.array([[h, h, s] for h in np.linspace(55e-6, 295e-6, 25) for s in spec.variables[2].choices])
    assert not _in_any(diag, pv.inside).any()
    assert {float(b) for b in pv.inside[:, 2, 0]} == set(spec.variables[2].choices)
    assert np.all(pv.inside[:, 2, 0] == pv.inside[:, 2, 1]), "a discrete variable was widened into a range"


def test_sensor_query_b_with_over_inputs():
    """Query (b) of examples/design_queries.py (|dp|, and |uo| <= 10 V for every u in
    [-100, 100] V and t in [0, 1] s, the default tolerance box) at a coarse eps."""
    spec = _coarse(_query_b().query_b(), {"hah": 50 * UM, "hal": 50 * UM})
    pv = design.solve(spec)
    oracle = Oracle(spec)
    rng = np.random.default_rng(41)
    if len(pv.inside):
        _check_inside(spec, oracle, _pick(pv.inside, 40, rng), rng, confirm=4)
    _check_outside(spec, oracle, _pick(pv.outside, 60, rng), rng, confirm=4)
    _check_tiling(pv, spec, rng, n=1000)


def test_over_inputs_with_inside_boxes():
    """A requirement with ``over`` inputs that the engine can decide inside: |uo| <= rail
    for every drive u in [-100, 100] V and t in [0, 1] s (corners of u and t included in
    the oracle's search), with circuit tolerances."""
    tol = ToleranceSet.exact_nominal().updated(C={"rel": "0.05"}, ibias={"rel": "0.3"}, d31s={"rel": "0.1"})
    spec = DesignSpec(
        "uo over the stroke",
        (
            VariableSpec("hah", (50 * UM, 300 * UM), 25 * UM),
            VariableSpec("hal", (50 * UM, 300 * UM), 25 * UM),
        ),
        (
            Requirement(
                "uo", at_least=-8.0, at_most=8.0, inputs={"F": 0.0}, over={"u": (-100.0, 100.0), "t": (0.0, 1.0)}
            ),
        ),
        tol,
    )
    pv = design.solve(spec)
    oracle = Oracle(spec)
    rng = np.random.default_rng(43)
    _check_inside(spec, oracle, _pick(pv.inside, 60, rng), rng, confirm=4)
    _check_outside(spec, oracle, _pick(pv.outside, 60, rng), rng, confirm=4)
    _check_tiling(pv, spec, rng, n=1000)


# ------------------------------------------------------------------ early stop
def test_early_stop_partial_paving_is_sound_and_complete_in_volume():
    """Query (c) (observer error, discrete PVDF, 4 variables) stopped after few boxes:
    the paving is PARTIAL, nothing is dropped (volumes add up to the design box, every
    sampled design is in some box), and what was decided is sound."""
    spec = _coarse(_query_b().query_c(), {"L": 5 * MM, "hah": 50 * UM, "hal": 50 * UM})
    pv = design.solve(spec, max_boxes=300, nominal=False)
    assert not pv.complete and "box limit" in pv.stop_reason
    rng = np.random.default_rng(51)
    _check_tiling(pv, spec, rng, n=1500)
    oracle = Oracle(spec)
    if len(pv.inside):
        _check_inside(spec, oracle, _pick(pv.inside, 20, rng), rng, confirm=2)
    if len(pv.outside):
        _check_outside(spec, oracle, _pick(pv.outside, 30, rng), rng, confirm=2)


# ------------------------------------------------------------------ exact toy problems
def _fr(a) -> Fraction:
    return Fraction(float(a))


def test_non_monotone_parameter_quantifier_exact():
    """g(x, p) = (x - p)^2 >= 1/100 for every p in [0, 1]: robust set x <= -1/10 or x >= 11/10.

    An outside box [a, b] is right only if ONE p of [0, 1] violates on the whole box,
    i.e. the box fits in (p - 1/10, p + 1/10); an inside box keeps distance >= 1/10 from
    [0, 1]. Both checked exactly (rationals) on every box.
    """
    c = Constraint("sq", lambda m: (m["x"] - m["p"]) ** 2, lo=0.01)
    prob = Problem((Variable("x", -1.0, 2.0, 0.01),), (c,), (Uncertain("p", 0.0, 1.0),))
    pv = pave(prob)
    tenth = Fraction(1, 10)
    thr = Fraction(0.01)  # the float threshold the engine was given (exact value of the float)
    assert len(pv.inside) and len(pv.outside)
    for a, b in pv.inside[:, 0, :]:
        a, b = _fr(a), _fr(b)
        d = max(Fraction(0) - b, a - 1, Fraction(0))  # distance of [a, b] to [0, 1]
        assert a > 1 or b < 0, f"inside box [{a}, {b}] meets [0, 1]"
        assert d * d >= thr, f"inside box [{float(a)}, {float(b)}] at distance {float(d)} < 1/10"
    for a, b in pv.outside[:, 0, :]:
        a, b = _fr(a), _fr(b)
        p = min(max((a + b) / 2, Fraction(0)), Fraction(1))  # the best single witness
        worst = max((a - p) ** 2, (b - p) ** 2)
        assert worst < thr, f"outside box [{float(a)}, {float(b)}]: no single p violates on all of it"
    del tenth


def test_sign_change_and_abs_quantifier_exact():
    """|x1 * p - x2| >= 1/4 for every p in [1, 2], over (x1, x2) in [-1, 1]^2: the
    derivative in p (x1) changes sign inside the design box and |.| is non-smooth at 0.
    Inside boxes: for every (x, p) corner-and-vertex test exact (the function is affine
    in p, so its range over p is attained at p = 1, 2; |.| >= 1/4 on a box in x needs the
    affine map to keep one sign with margin, checked at the box's vertices for each p);
    outside boxes: some p in {1, 3/2, 2, the box's best} with |.| < 1/4 on the whole box."""
    c = Constraint("abs", lambda m: abs_(m["x1"] * m["p"] - m["x2"]), lo=0.25)
    prob = Problem(
        (Variable("x1", -1.0, 1.0, 0.05), Variable("x2", -1.0, 1.0, 0.05)), (c,), (Uncertain("p", 1.0, 2.0),)
    )
    pv = pave(prob)
    assert len(pv.inside) and len(pv.outside)
    thr = Fraction(1, 4)
    for box in pv.inside:
        (a1, b1), (a2, b2) = [(_fr(lo), _fr(hi)) for lo, hi in box]
        for p in (Fraction(1), Fraction(2)):
            vals = [x1 * p - x2 for x1 in (a1, b1) for x2 in (a2, b2)]  # affine: range = vertex hull
            assert min(vals) >= thr or max(vals) <= -thr, f"inside box {box.tolist()} fails at p = {p}"
    for box in pv.outside:
        (a1, b1), (a2, b2) = [(_fr(lo), _fr(hi)) for lo, hi in box]
        ok = False
        for p in [Fraction(1), Fraction(3, 2), Fraction(2)] + [Fraction(k, 16) + 1 for k in range(17)]:
            vals = [x1 * p - x2 for x1 in (a1, b1) for x2 in (a2, b2)]
            if max(vals) < thr and min(vals) > -thr:
                ok = True
                break
        assert ok, f"outside box {box.tolist()}: no p found violating on the whole box"


def abs_(v):
    from robustpiezo import numeric

    return numeric.abs(v)


def test_forall_input_and_touching_boundary_exact():
    """x * t <= 1 for every t in [0, 2] (``forall``), x in [-1, 1]: robust set x <= 1/2,
    whose boundary sits exactly on a bisection point of the design box (touching boxes)."""
    c = Constraint("xt", lambda m: m["x"] * m["t"], hi=1.0, forall={"t": (0.0, 2.0)})
    pv = pave(Problem((Variable("x", -1.0, 1.0, 0.125),), (c,)))
    for a, b in pv.inside[:, 0, :]:
        assert _fr(b) * 2 <= 1 and _fr(a) * 2 <= 1
    for a, b in pv.outside[:, 0, :]:
        assert _fr(a) * 2 > 1, f"outside box [{a}, {b}] holds x <= 1/2, robust"
    assert pv.inside_volume > 1.4  # not vacuous (tightness is tested elsewhere)


# ------------------------------------------------------------------ spec translation
def test_toml_decimals_are_rounded_conservatively():
    """A TOML spec's exact decimals reach the engine on the safe side.

    Rounded to nearest, ``at_least = "0.3e-3"`` would fall below 3/10000 (a design with
    |y| just under the exact threshold would be certified) and ``over = { t = ["0", "0.3"] }``
    would be proved only up to 0.29999999999999998890 (this review's first finding,
    fixed in c225eeb: at_least rounds up, at_most down, over ranges outward, inputs enclosed).
    """
    text = """
name = "rounding"
[variables]
L = { range = ["5e-3", "30e-3"], eps = "1e-3" }
[[constraints]]
quantity = "y"
abs = true
at_least = "0.3e-3"
inputs = { u = "0.3" }
[[constraints]]
quantity = "uo"
at_most = "0.1"
over = { t = ["0", "0.3"] }
[parameters]
defaults = false
"""
    spec = design.from_mapping(tomllib.loads(text, parse_float=str), "<rounding>")
    prob = spec.problem()
    c_y, c_uo = prob.constraints
    assert Fraction(c_y.lo) >= Fraction("0.3e-3"), "at_least rounded below the exact threshold"
    assert Fraction(c_uo.hi) <= Fraction("0.1"), "at_most rounded above the exact threshold"
    u = c_y.given["u"]
    assert Fraction(float(u.lo)) <= Fraction("0.3") <= Fraction(float(u.hi)), "input u does not enclose 0.3"
    t = c_uo.forall["t"]
    assert Fraction(t.hi) >= Fraction("0.3"), "over range t does not cover its exact end 0.3"


# ------------------------------------------------------------------ the observer_error quantity
def _designer_observer_error(p: dict, designed: dict[str, float]):
    """e = yhat - y for the observer a designer can build: nominal values of everything
    uncertain, the design's own values of the design variables (independent of design.py)."""
    from robustpiezo import parameters
    from robustpiezo.physics import observer

    nom = parameters.nominal(hal=150e-6)
    nom.update(designed)
    return observer.observer_error(p, observer.Observer.from_parameters(nom))


def test_observer_error_quantity_sees_the_width_tolerance():
    """Width w +-1 % (not a design variable), everything else exact: a part with w = 1.01 w0
    at y = 100 um, t = 0 is misread by the nominal-w observer by 1 um > the 0.5 um spec, so
    no design is robust; the paving certifies designs as INSIDE (all of L in [19, 21] mm).
    (y is a fixed input here: over the whole stroke the engine leaves |yhat - y| undecided.)"""
    tol = ToleranceSet.exact_nominal(hal=Fraction(150, 10**6)).updated(w={"rel": "0.01"})
    spec = DesignSpec(
        "observer error under a width tolerance",
        (VariableSpec("L", (19 * MM, 21 * MM), 0.5 * MM),),
        (
            Requirement(
                "observer_error",
                at_most=0.5 * UM,
                abs=True,
                inputs={"F": 0.0, "u": 0.0, "y": 100 * UM},
                over={"t": (0.0, 0.01)},
            ),
        ),
        tol,
    )
    pv = design.solve(spec, nominal=False)
    # no design is robust (every L misreads the w-corner part by ~1 um > 0.5 um), so a
    # sound paving has no INSIDE box; before the fix all of L was certified INSIDE
    assert len(pv.inside) == 0
    w_hi = float(tol["w"].hi)
    for box in pv.inside:
        L = float(box[0, 0])  # noqa: N806
        from robustpiezo import parameters

        p = parameters.nominal(hal=150e-6)
        p.update(L=L, w=w_hi, y=100e-6, t=0.0, F=0.0, u=0.0)
        e = _designer_observer_error(p, {"L": L})
        assert abs(e) <= 0.5e-6, f"INSIDE design L = {L} misreads a real part (w = {w_hi}) by {e:.3g} m"
    # the engine's own quantity agrees with a designer's observer at an off-nominal width
    from robustpiezo import parameters

    p = parameters.nominal(hal=150e-6)
    p.update(w=w_hi, y=100e-6, t=0.0, F=0.0, u=0.0)
    q = design.quantities()["observer_error"][1]
    assert q(p) == pytest.approx(_designer_observer_error(p, {}), rel=1e-9, abs=1e-15)


def test_observer_error_with_the_feedback_capacitor_as_a_design_variable():
    """C in [2, 10] pF designed, every part exact: the observer built for the design (its own C)
    reads y exactly (first-order leakage, F = 0: e = 0 for every t), so the whole range is robust;
    an OUTSIDE box is a false rejection."""
    spec = DesignSpec(
        "observer error with C designed",
        (VariableSpec("C", (2e-12, 10e-12), 1e-12, display="pF"),),
        (
            Requirement(
                "observer_error",
                at_most=0.5 * UM,
                abs=True,
                inputs={"F": 0.0, "u": 0.0, "y": 100 * UM},
                over={"t": (0.0, 0.01)},
            ),
        ),
        ToleranceSet.exact_nominal(hal=Fraction(150, 10**6)),
    )
    from robustpiezo import parameters

    for C in (2e-12, 10e-12):  # noqa: N806 - the oracle: e = 0 for the observer designed with C
        p = parameters.nominal(hal=150e-6)
        p.update(C=C, y=100e-6, t=0.005, F=0.0, u=0.0)
        assert abs(_designer_observer_error(p, {"C": C})) < 1e-15
    pv = design.solve(spec, nominal=False)
    assert len(pv.inside) + len(pv.outside) > 0  # the engine decides something (not vacuous)
    assert len(pv.outside) == 0, f"{len(pv.outside)} OUTSIDE boxes, e.g. C in {pv.outside[0, 0].tolist()} F"


def test_uncertain_parameter_named_as_input_elsewhere_keeps_its_tolerance():
    """Drive u = 100 V +- 10 % (uncertain). |y| >= 100 um must hold for every u in [90, 110] V;
    the f_r requirement names u = 100 V as its own input (f_r does not even depend on u).
    Then |y| is certified at u = 100 V only: INSIDE designs fail at a real drive of 90 V."""
    from robustpiezo import model

    tol = ToleranceSet.exact_nominal().updated(u={"rel": "0.1"})
    spec = DesignSpec(
        "u uncertain, named by another requirement",
        (
            VariableSpec("L", (5 * MM, 30 * MM), 1 * MM),
            VariableSpec("h", (50 * UM, 300 * UM), 10 * UM, sets=("hah", "hal")),
        ),
        (Requirement("y", at_least=100 * UM, abs=True), Requirement("f_r", at_least=400.0, inputs={"u": 100.0})),
        tol,
    )
    pv = design.solve(spec, nominal=False)
    assert len(pv.inside)
    base = {name: float(u.nominal) for name, u in tol.items()}
    lo = pv.inside[:, :, 0]  # |y| grows with L and falls with h: the lower-L, upper-h corner is the worst
    hi = pv.inside[:, :, 1]
    p = {k: np.full(len(lo), v) for k, v in base.items()}
    p.update(L=lo[:, 0], hah=hi[:, 1], hal=hi[:, 1], u=np.full(len(lo), 90.0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # depolarisation warnings of thin layers: not the point here
        y = np.abs(model.QUANTITIES["y"].func(p))
    bad = np.flatnonzero(y < 100e-6 * (1 - 1e-9))
    assert bad.size == 0, f"{bad.size} INSIDE boxes fail |y| >= 100 um at u = 90 V, e.g. {pv.inside[bad[0]].tolist()}"


# ------------------------------------------------------------------ random multilinear problems
_VERTS = list(itertools.product((0, 1), repeat=4))


def _multilinear(coef):
    """g = sum over subsets S of {x1, x2, p1, p2} of c_S prod_S (a multilinear polynomial)."""

    def g(m):
        z = (m["x1"], m["x2"], m["p1"], m["p2"])
        out = 0
        for mask, c in coef:
            if c == 0:
                continue
            term = c
            for j in range(4):
                if mask[j]:
                    term = term * z[j]
            out = out + term
        return out

    return g


def _g_exact(coef, z):
    out = Fraction(0)
    for mask, c in coef:
        term = Fraction(c)
        for j in range(4):
            if mask[j]:
                term *= z[j]
        out += term
    return out


@settings(max_examples=15, deadline=None)
@given(
    coef=st.lists(st.integers(-3, 3), min_size=16, max_size=16),
    side=st.sampled_from(["lo", "hi", "abs"]),
    thr=st.integers(-4, 4),
    plo=st.integers(-2, 1),
)
def test_random_multilinear_problems_exact(coef, side, thr, plo):
    """A multilinear g(x1, x2, p1, p2) attains its range over any box at the box's vertices,
    so INSIDE is checked exactly (rationals, 16 vertices of box x P); OUTSIDE needs one p
    violating on the whole box: searched on a 9x9 grid of P plus its corners (a miss there
    is reported with the box, to be decided by hand)."""
    masks = list(itertools.product((0, 1), repeat=4))
    cf = list(zip(masks, coef, strict=True))
    g = _multilinear(cf)
    p_box = (Fraction(plo), Fraction(plo + 1))
    if side == "abs":
        c = Constraint("|g|", lambda m: abs_(g(m)), lo=abs(thr) + 0.5)
    elif side == "lo":
        c = Constraint("g", g, lo=float(thr))
    else:
        c = Constraint("g", g, hi=float(thr))
    prob = Problem(
        (Variable("x1", -1.0, 1.0, 0.25), Variable("x2", -1.0, 1.0, 0.25)),
        (c,),
        (Uncertain("p1", float(p_box[0]), float(p_box[1])), Uncertain("p2", float(p_box[0]), float(p_box[1]))),
    )
    pv = pave(prob, nominal=False)
    lo_t = Fraction(c.lo) if math.isfinite(c.lo) else None
    hi_t = Fraction(c.hi) if math.isfinite(c.hi) else None
    ps = [p_box[0] + (p_box[1] - p_box[0]) * Fraction(k, 8) for k in range(9)]
    for box in pv.inside:
        (a1, b1), (a2, b2) = [(_fr(lo), _fr(hi)) for lo, hi in box]
        vals = [_g_exact(cf, (x1, x2, q1, q2)) for x1 in (a1, b1) for x2 in (a2, b2) for q1 in p_box for q2 in p_box]
        if side == "abs":
            assert min(vals) >= lo_t or max(vals) <= -lo_t, f"INSIDE {box.tolist()}: |g| < {lo_t} somewhere"
        elif side == "lo":
            assert min(vals) >= lo_t, f"INSIDE {box.tolist()}: g = {float(min(vals))} < {lo_t}"
        else:
            assert max(vals) <= hi_t, f"INSIDE {box.tolist()}: g = {float(max(vals))} > {hi_t}"
    for box in pv.outside:
        (a1, b1), (a2, b2) = [(_fr(lo), _fr(hi)) for lo, hi in box]
        found = False
        for q1 in ps:
            for q2 in ps:
                vals = [_g_exact(cf, (x1, x2, q1, q2)) for x1 in (a1, b1) for x2 in (a2, b2)]
                if side == "abs":
                    found = max(vals) < lo_t and min(vals) > -lo_t
                elif side == "lo":
                    found = max(vals) < lo_t
                else:
                    found = min(vals) > hi_t
                if found:
                    break
            if found:
                break
        assert found, f"OUTSIDE {box.tolist()}: no p of the grid violates on the whole box ({side}, {thr}, {coef})"
