# ruff: noqa: N803, N806 - physics symbols (L, D) keep their paper names
"""Query-specialised evaluation plans (robustpiezo/plan.py): the same bits as the direct
evaluation, enclosures of exact values, folding on and off alike, pickling, refusals."""

from __future__ import annotations

import pickle
import warnings
from fractions import Fraction

import mpmath
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robustpiezo import numeric, plan
from robustpiezo.autodiff import IntervalDual, seed
from robustpiezo.intervals import Interval, interval
from robustpiezo.model import QUANTITIES
from robustpiezo.parameters import PARAMETERS
from robustpiezo.paving import ModelQuantity
from robustpiezo.testing import assert_encloses

# a hull around the observer design (hal = 150 um): geometry and two materials traced
_FIXED = {k: interval(s.nominal) for k, s in PARAMETERS.items()}
_FIXED["hal"] = interval("150e-6")
_WIDTH = {"L": 0.2, "hah": 0.2, "hal": 0.2, "d31a": 0.05, "s11a": 0.05}
_TRACED = list(_WIDTH)


def _widened(name: str) -> Interval:
    v = float(_FIXED[name].lo)
    a, b = sorted((v * (1 - _WIDTH[name]), v * (1 + _WIDTH[name])))
    return Interval(a, b)


_HULL = {**_FIXED, **{k: _widened(k) for k in _TRACED}}


def _plan_of(name: str, **kw) -> plan.Plan | None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            p = plan.record(QUANTITIES[name].unchecked, _HULL, _TRACED, **kw)
            plan.confirm(p, _HULL, _TRACED) if not kw.get("identities") else None
        except (plan.PlanRefusedError, ArithmeticError, ValueError):
            return None
    return p


_PLANS = {name: _plan_of(name) for name in sorted(QUANTITIES)}
#: the quantities whose recording reads a traced value for more than a check (a branch),
#: or fails on the hull; they are evaluated directly
_REFUSED = {"cal_g0", "observer_gain", "yhat_error_calibrated"}


def _boxes(fractions: list[float]) -> dict[str, Interval]:
    """Rows inside the hull: per traced name, a box [a, b] from two fractions per row."""
    out = dict(_FIXED)
    f = np.array(fractions).reshape(len(_TRACED), -1, 2)
    for k, name in enumerate(_TRACED):
        h = _HULL[name]
        a, b = np.sort(float(h.lo) + f[k] * (float(h.hi) - float(h.lo)), axis=1).T
        out[name] = Interval._make(np.clip(a, h.lo, h.hi), np.clip(b, h.lo, h.hi))
    return out


def _outcome(fn, mapping):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return fn(mapping)
        except (ArithmeticError, ValueError) as exc:
            return type(exc)


def _assert_same_bits(a, b) -> None:
    if isinstance(a, type) or isinstance(b, type):
        assert a is b
        return
    assert plan._same_bits(a, b), (a, b)


_ROWS = st.lists(st.floats(0.0, 1.0), min_size=len(_TRACED) * 6, max_size=len(_TRACED) * 6)


def test_every_quantity_gets_a_plan_but_those_that_branch_on_a_traced_value():
    refused = {name for name, p in _PLANS.items() if p is None}
    assert refused == _REFUSED


_PLANNED = sorted(set(QUANTITIES) - _REFUSED)


@pytest.mark.parametrize("names", [_PLANNED[k::4] for k in range(4)], ids=lambda n: f"{n[0]}...")
@settings(max_examples=3, deadline=None)
@given(rows=_ROWS)
def test_plan_gives_the_direct_evaluations_bits(names, rows):
    for name in names:
        _same_as_direct(name, rows)


def _same_as_direct(name, rows):
    # values (natural interval evaluation) and AD numbers in every traced name (the
    # mean-value forms and monotonicity tests of the paving): the same floats
    p = _PLANS[name]
    box = _boxes(rows)
    for mapping in (box, seed(box, _TRACED), seed(box, ["L", "s11a"])):
        _assert_same_bits(_outcome(p, mapping), _outcome(QUANTITIES[name].unchecked, mapping))


@settings(max_examples=40, deadline=None)
@given(
    name=st.sampled_from(_PLANNED),
    rows=_ROWS,
    at=st.lists(st.floats(0.0, 1.0), min_size=len(_TRACED), max_size=len(_TRACED)),
)
def test_plan_with_identities_encloses_exact_values(name, rows, at):
    # the plan that leaves out 0 + x, 1 * x, ... is inside the plain one on the box, and
    # holds the value at a point of each row computed rigorously at 50 digits (mpmath)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tight = plan.record(QUANTITIES[name].unchecked, _HULL, _TRACED, identities=True)
    box = _boxes(rows[: len(_TRACED) * 2])  # one row: the reference is evaluated per row
    plain = _outcome(_PLANS[name], box)
    if isinstance(plain, type):
        return  # undefined on the row: no claim either way
    assert plan._within(_outcome(tight, box), plain)
    point = {k: float(v.lo) for k, v in _FIXED.items()}
    for k, name_ in enumerate(_TRACED):
        lo, hi = float(box[name_].lo[0]), float(box[name_].hi[0])
        point[name_] = min(max(lo + at[k] * (hi - lo), lo), hi)
    box = {k: (v[0] if v.shape else v) for k, v in box.items()}  # the row as scalars
    assert_encloses(tight, QUANTITIES[name].unchecked, box, point)


def _exact_symmetric(L: Fraction, h: Fraction) -> tuple[mpmath.mpf, mpmath.mpf]:
    """y (m) at u = 100 V and f_r (Hz) of the symmetric stack hah = hal = h, in mpmath at
    80 digits from the decimal data: the closed form D = (w/3)(2 Ea (a^3 - b^3) + 2 Es b^3),
    a = h + hs/2, b = hs/2, m = w |d31a| Ea (h + hs) (neutral axis at mid-height),
    y = m L^2 u / (2 D), f_r = lambda1^2 / (2 pi L^2) sqrt(D / mu)."""
    with mpmath.workdps(80):
        f = {
            k: mpmath.mpf(Fraction(PARAMETERS[k].nominal).numerator) / Fraction(PARAMETERS[k].nominal).denominator
            for k in ("w", "hs", "d31a", "s11a", "s11s", "rho_a", "rho_s")
        }
        L, h = mpmath.mpf(L.numerator) / L.denominator, mpmath.mpf(h.numerator) / h.denominator
        ea, es = 1 / f["s11a"], 1 / f["s11s"]
        a, b = h + f["hs"] / 2, f["hs"] / 2
        D = f["w"] / 3 * (2 * ea * (a**3 - b**3) + 2 * es * b**3)
        m = f["w"] * (-f["d31a"]) * ea * (h + f["hs"])
        y = m * L**2 * 100 / (2 * D)
        lam = mpmath.findroot(lambda x: mpmath.cos(x) * mpmath.cosh(x) + 1, 1.875)
        mu = f["w"] * (f["rho_a"] * 2 * h + f["rho_s"] * f["hs"])
        fr = lam**2 / (2 * mpmath.pi * L**2) * mpmath.sqrt(D / mu)
        return y, fr


@settings(max_examples=10, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0), st.floats(0.0, 1.0))
def test_paving_plans_of_y_and_f_r_enclose_the_exact_closed_form(a, b, c, d):
    # the 2-D plain query's plans (what robustpiezo design evaluates): each box's
    # enclosure holds the exact value at its corners, from an independent closed form
    hull = {**{k: v for k, v in _FIXED.items() if k not in ("L", "hah", "hal")}}
    hull.update(L=Interval(5e-3, 30e-3), h=Interval(50e-6, 300e-6), u=interval("100"))
    L0, L1 = sorted((5e-3 + a * 25e-3, 5e-3 + b * 25e-3))
    h0, h1 = sorted((50e-6 + c * 250e-6, 50e-6 + d * 250e-6))
    box = {**hull, "L": Interval(L0, L1), "h": Interval(h0, h1)}
    for name, k in (("y", 0), ("f_r", 1)):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            evaluate = ModelQuantity(name, sets={"hah": "h", "hal": "h"}).prechecked(hull)
            assert isinstance(evaluate, plan.Plan) and evaluate.applies(box)
            enc = evaluate(box)
        for L in (L0, L1):
            for h in (h0, h1):
                exact = _exact_symmetric(Fraction(L), Fraction(h))[k]
                assert mpmath.mpf(float(enc.lo)) <= exact <= mpmath.mpf(float(enc.hi)), (name, L, h)


@settings(max_examples=4, deadline=None)
@given(rows=_ROWS)
def test_folding_on_and_off_give_the_same_bits(rows):
    # fold=False records every operation, the fixed values' too (the direct evaluation's
    # work per batch); the folded plan runs fewer and gives the same floats
    box = _boxes(rows)
    for name in ("y", "f_r", "F_b", "dp", "yhat_error", "uo"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            unfolded = plan.record(QUANTITIES[name].unchecked, _HULL, _TRACED, fold=False)
        folded = _PLANS[name]
        assert folded.ops < unfolded.ops
        assert unfolded.applies(box) and folded.applies(box)
        for mapping in (box, seed(box, _TRACED)):
            _assert_same_bits(_outcome(folded, mapping), _outcome(unfolded, mapping))


def test_operation_counts_per_batch(report):
    rows = []
    for name in ("y", "f_r", "F_b"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            unfolded = plan.record(QUANTITIES[name].unchecked, _HULL, _TRACED, fold=False)
            tight = plan.record(QUANTITIES[name].unchecked, _HULL, _TRACED, identities=True)
        rows.append(f"{name} {unfolded.ops}/{_PLANS[name].ops}/{tight.ops}")
        assert tight.ops < _PLANS[name].ops < unfolded.ops
    report("plan operations per batch (direct / folded / identities left out): " + ", ".join(rows))


def test_plan_of_a_model_quantity_pickles_as_its_data():
    hull = {**_FIXED, "L": _widened("L"), "h": Interval(100e-6, 200e-6)}
    del hull["hah"], hull["hal"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        evaluate = ModelQuantity("y", sets={"hah": "h", "hal": "h"}).prechecked(hull)
    assert isinstance(evaluate, plan.Plan)
    back = pickle.loads(pickle.dumps(evaluate))
    assert isinstance(back, plan.Plan) and back.ops == evaluate.ops
    box = {
        **hull,
        "L": Interval._make(np.array([0.02, 0.021]), np.array([0.021, 0.022])),
        "h": Interval._make(np.array([1e-4, 1.5e-4]), np.array([1.2e-4, 1.6e-4])),
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _assert_same_bits(back(box), evaluate(box))
        _assert_same_bits(back(seed(box, ["L", "h"])), evaluate(seed(box, ["L", "h"])))


def test_a_mapping_of_another_query_is_evaluated_directly():
    p = _PLANS["y"]
    box = _boxes([0.25, 0.75] * (len(_TRACED) * 3))
    other = {**box, "u": interval("50")}  # another drive voltage than the recorded one
    assert p.applies(box) and not p.applies(other)
    assert not p.applies({**box, "L": 0.02})  # a float is no kind the plan replays on
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _assert_same_bits(p(other), QUANTITIES["y"].unchecked(other))
        assert not plan._same_bits(p(other), p(box))


def test_a_branch_on_a_traced_value_refuses_the_plan():
    def branching(q):
        lo, _hi = numeric.bounds(q["L"])  # a decision, not a check
        return q["L"] * 2 if np.all(lo > 0.01) else q["L"]

    def truthy(q):
        return q["L"] if q["L"] else q["L"] * 2

    for f in (branching, truthy):
        with pytest.raises(plan.PlanRefusedError):
            plan.record(f, _HULL, _TRACED)
        assert plan.cached_plan(("test", f.__name__), f, _HULL, _TRACED, f) is None


def test_a_check_that_fails_on_the_hull_refuses_the_plan():
    # dp may be 0 on this hull (hah and hal both span 150 um): the observer gain's
    # check raises there, so there is no plan; the direct evaluation refuses such rows
    assert _PLANS["observer_gain"] is None
    narrow = {**_HULL, "hah": Interval(200e-6, 220e-6)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert (
            plan.cached_plan(
                ("observer_gain",),
                QUANTITIES["observer_gain"].unchecked,
                narrow,
                _TRACED,
                QUANTITIES["observer_gain"].unchecked,
            )
            is not None
        )


def test_tracer_has_no_truth_value_comparison_or_shape():
    tape = plan._Tape()
    t = tape.leaf("L", Interval(1.0, 2.0))
    for probe in (bool, float, lambda x: x < 1, lambda x: x == 1, lambda x: x.shape):
        with pytest.raises(plan.PlanRefusedError):
            probe(t)
    assert tape.refused is not None
    assert isinstance(2 * t + numeric.sqrt(t), plan.Tracer)
    assert isinstance(seed({"L": Interval(1.0, 2.0)}, ["L"])["L"], IntervalDual)


@settings(max_examples=6, deadline=None)
@given(picks=st.lists(st.lists(st.integers(0, 7), min_size=5, max_size=40), min_size=2, max_size=5))
def test_the_row_memo_gives_the_direct_evaluations_bits_across_batches(picks):
    # batches drawn from a few thickness values (rows repeat within a batch and from one
    # batch to the next, as the faces of neighbouring boxes do) and distinct lengths:
    # the memoised parts computed on earlier rows give the same floats
    hull = {**_FIXED, "L": Interval(5e-3, 30e-3), "hah": Interval(50e-6, 300e-6), "hal": Interval(50e-6, 300e-6)}
    grid = np.linspace(50e-6, 300e-6, 9)
    rng = np.random.default_rng(len(picks))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plans = [plan.record(QUANTITIES[q].unchecked, hull, ["L", "hah", "hal"]) for q in ("y", "f_r", "F_b")]
        for pl in plans:
            assert pl.memo is not None and any(part.memoised for part in pl.memo.parts)
        for pick in picks:
            k = np.array(pick)
            h = Interval._make(grid[k], np.where(k % 2 == 0, grid[k], grid[k + 1]))  # thin and wide rows
            length = np.sort(rng.uniform(5e-3, 30e-3, (len(pick), 2)), axis=1)
            box = {**_FIXED, "L": Interval._make(length[:, 0].copy(), length[:, 1].copy()), "hah": h, "hal": h}
            for pl in plans:
                assert pl.applies(box)
                _assert_same_bits(pl(box), pl.direct(box))
                _assert_same_bits(pl(box), pl.replay(box))


@pytest.mark.parametrize("buckets", [1, 3])
def test_the_row_memo_gives_the_direct_evaluations_bits_when_row_hashes_collide(monkeypatch, buckets):
    # every row hashed into one or three buckets: distinct thickness rows share hashes,
    # within a batch and across batches; a hash only finds a candidate, the bits decide
    def colliding(bits):
        return (bits[:, 0].view(np.uint64) % np.uint64(buckets)).astype(np.uint64)

    monkeypatch.setattr(plan, "_row_hashes", colliding)
    hull = {**_FIXED, "L": Interval(5e-3, 30e-3), "hah": Interval(50e-6, 300e-6), "hal": Interval(50e-6, 300e-6)}
    grid = np.linspace(50e-6, 300e-6, 9)
    rng = np.random.default_rng(buckets)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pl = plan.record(QUANTITIES["y"].unchecked, hull, ["L", "hah", "hal"])
        assert pl.memo is not None and pl.memo.region.memoised
        for _batch in range(4):
            k = rng.integers(0, 8, 30)
            h = Interval._make(grid[k], np.where(k % 2 == 0, grid[k], grid[k + 1]))
            length = np.sort(rng.uniform(5e-3, 30e-3, (k.size, 2)), axis=1)
            box = {**_FIXED, "L": Interval._make(length[:, 0].copy(), length[:, 1].copy()), "hah": h, "hal": h}
            _assert_same_bits(pl(box), pl.direct(box))
        assert pl.memo.region.hits > 0  # rows were found in the memo, not only recomputed
