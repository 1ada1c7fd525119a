"""Design specs as data: TOML round trip, bad input named by file and key, a small query."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import SMALL_SPEC

from robustpiezo import design
from robustpiezo.design import DesignSpec, Requirement, SpecError, VariableSpec


def _write(tmp_path, text):
    p = tmp_path / "spec.toml"
    p.write_text(text)
    return p


GOOD = SMALL_SPEC  # tests/helpers.py


def test_default_spec_loads_and_validates():
    spec = design.load()
    assert {v.name for v in spec.variables} == {"L", "h"}
    assert spec.problem().uncertain


def test_toml_round_trip(tmp_path):
    spec = design.load(_write(tmp_path, GOOD))
    again = design.load(_write(tmp_path, design.to_toml(spec)))
    assert again.variables == spec.variables
    assert again.requirements == spec.requirements
    a, b = spec.problem(), again.problem()
    assert [(u.name, u.lo, u.hi) for u in a.uncertain] == [(u.name, u.lo, u.hi) for u in b.uncertain]
    # print(spec) shows the same TOML, which reads back as the same spec
    printed = design.load(_write(tmp_path, str(spec)))
    assert printed.variables == spec.variables and printed.requirements == spec.requirements


@pytest.mark.parametrize(
    ("edit", "key"),
    [
        (('range = ["5e-3", "30e-3"]', 'range = ["30e-3", "5e-3"]'), "variables.L"),
        (('eps = "1e-3"', 'eps = "0"'), "variables.L"),
        (('eps = "1e-3"', 'eps = "1"'), "variables.L"),
        (('quantity = "f_r"', 'quantity = "f_rr"'), "constraints[1].quantity"),
        (('sets = ["hah", "hal"]', 'sets = ["hah", "nope"]'), "variables.h"),
        (('at_least = "400"', 'at_least = "abc"'), "constraints[1].at_least"),
    ],
)
def test_bad_input_names_file_and_key(tmp_path, edit, key):
    path = _write(tmp_path, GOOD.replace(*edit))
    with pytest.raises(SpecError) as exc:
        design.load(path)
    assert str(path) in str(exc.value) and key in str(exc.value)


def test_memory_estimate_refused_before_work(tmp_path):
    path = _write(tmp_path, GOOD.replace('eps = "1e-3"', 'eps = "1e-12"').replace('eps = "10e-6"', 'eps = "1e-13"'))
    with pytest.raises(SpecError, match="eps"):
        design.solve(design.load(path))


def test_small_robust_query_inside_boxes_meet_the_specs():
    from robustpiezo import model, parameters

    spec = DesignSpec(
        "small",
        (VariableSpec("L", (10e-3, 30e-3), 2e-3), VariableSpec("h", (100e-6, 300e-6), 20e-6, sets=("hah", "hal"))),
        (Requirement("y", at_least=100e-6, abs=True, inputs={"u": 100.0}),),
        None,
    )
    pv = design.solve(spec, nominal=False, refine_slices=0)
    assert len(pv.inside)
    # float spot checks at the corners of inside boxes, at the worst tolerance corners
    for b in pv.inside[:50]:
        for length in b[0]:
            for h in b[1]:
                for d in (-352e-12, -288e-12):
                    for s in (15.2e-12, 16.8e-12):
                        p = parameters.nominal(L=length, hah=h, hal=h, d31a=d, s11a=s, u=100.0)
                        assert abs(model.QUANTITIES["y"].func(p)) >= 100e-6 * (1 - 1e-12)
    assert np.isfinite(pv.inside_volume)


def test_two_sided_absolute_requirement_is_paved_as_the_signed_quantity():
    # |q| <= hi is exactly -hi <= q <= hi: the engine gets the signed quantity, whose
    # derivative signs survive where q changes sign (|q| has none there)
    spec = DesignSpec(
        "abs",
        (VariableSpec("L", (10e-3, 30e-3), 2e-3), VariableSpec("h", (100e-6, 300e-6), 20e-6, sets=("hah", "hal"))),
        (Requirement("y", at_most=150e-6, abs=True, inputs={"u": -100.0}),),
        None,
    )
    c = spec.problem().constraints[0]
    assert c.lo == -c.hi and c.hi <= 150e-6
    from robustpiezo.intervals import Interval
    from robustpiezo.parameters import nominal

    p = {k: Interval(v) for k, v in nominal(L=20e-3, u=100.0).items()} | {"h": Interval(150e-6)}
    assert float(c.func(p).hi) < 0  # the signed tip deflection (negative for u < 0)


def test_forall_inputs_can_be_split():
    # forall y in [-1, 1] in the constraint's own "over"; the model's y and the split
    spec = DesignSpec(
        "split stroke",
        (VariableSpec("hah", (100e-6, 300e-6), 20e-6), VariableSpec("hal", (100e-6, 140e-6), 20e-6)),
        (Requirement("uo", at_least=-10.0, at_most=10.0, inputs={"F": 0.0}, over={"u": (-100.0, 100.0)}),),
        None,
        param_splits={"u": 2},
    )
    prob = spec.problem()
    assert prob.param_splits == {"u": 2}
    from robustpiezo import paving

    (pc,) = paving._prepare(prob, use_gradient=True)
    j = [u.name for u in pc.unc].index("u")
    assert sorted((lo[j], hi[j]) for lo, hi in pc.pieces) == [(-100.0, 0.0), (0.0, 100.0)]
    with pytest.raises(ValueError, match="forall input"):
        paving.Problem(prob.variables, prob.constraints, prob.uncertain, prob.fixed, {"nothing": 2})


def test_observer_error_batch_with_an_insensitive_row_keeps_the_others():
    # a box meeting hah = hal has dp0 containing 0 (no observer can be designed there):
    # that row is undecided ([-inf, inf]), the other rows of the batch are still evaluated
    from robustpiezo.intervals import Interval
    from robustpiezo.parameters import nominal
    from robustpiezo.uncertainty import ToleranceSet

    f = design.observer_error_quantity({"hah", "hal"}, ToleranceSet.defaults(observer=False).nominal())
    p = {k: Interval(np.full(2, v)) for k, v in nominal(t=0.5, y=50e-6, u=0.0, F=0.0).items()}
    p["hah"] = Interval(np.array([140e-6, 200e-6]), np.array([160e-6, 210e-6]))
    p["hal"] = Interval(np.array([150e-6, 150e-6]))
    e = f(p)
    assert e.lo[0] == -np.inf and e.hi[0] == np.inf
    assert np.isfinite(e.lo[1]) and np.isfinite(e.hi[1])
    alone = f({k: Interval(v.lo[1:], v.hi[1:]) for k, v in p.items()})
    assert alone.lo[0] == e.lo[1] and alone.hi[0] == e.hi[1]


# -- printed summary against the JSON (issue 11 part 1) ------------------------------


def _exact_volume(boxes):
    """Sum of the boxes' volumes in exact rationals, written independently of design's."""
    from fractions import Fraction

    total = Fraction(0)
    for box in boxes:
        v = Fraction(1)
        for lo, hi in box:
            v *= Fraction(hi) - Fraction(lo)
        total += v
    return total


def test_printed_summary_is_on_the_side_of_each_claim(tmp_path, capsys):
    import json
    import re
    from decimal import Decimal
    from fractions import Fraction

    from robustpiezo.cli import main

    path = tmp_path / "d.json"
    assert main(["design", "--eps", "L=0.5e-3", "--eps", "h=2e-6", "--json", str(path)]) == 0
    text = capsys.readouterr().out
    p = json.loads(path.read_text())["payload"]
    unit = Fraction(1, 10**9)  # mm*µm in m^2, written out here
    num = r"(-?\d+(?:\.\d+)?(?:e[+-]\d+)?)"

    def printed(label):
        m = re.search(rf"^  {label}\s+{num} mm\*µm", text, re.M)
        assert m, (label, text)
        return Fraction(Decimal(m.group(1))) * unit

    inside, boundary = _exact_volume(p["inside"]), _exact_volume(p["boundary"])
    assert printed("inside") <= inside < printed("inside") * (1 + Fraction(1, 10**5))
    assert printed("boundary") >= boundary
    assert printed("outside") <= _exact_volume(p["outside"])
    assert printed("nominal inside") <= _exact_volume(p["nominal_inside"])
    m = re.search(rf"robust volume in \[{num}, {num}\] mm\*µm", text)
    assert m, text
    assert Fraction(Decimal(m.group(1))) * unit <= inside
    assert Fraction(Decimal(m.group(2))) * unit >= inside + boundary
    # the best inside box is printed inward: every printed point is in the proved box
    best = p["best_inside_box"]
    for name, size in (("L", Fraction(1, 10**3)), ("h", Fraction(1, 10**6))):
        m = re.search(rf"{name} in \[{num}, {num}\] {'mm' if name == 'L' else 'µm'}", text)
        assert m, text
        lo, hi = (Fraction(Decimal(t)) * size for t in m.group(1, 2))
        assert Fraction(best[name][0]) <= lo <= hi <= Fraction(best[name][1])
    assert " um" not in text


def test_requirement_text_never_claims_a_stricter_requirement():
    from robustpiezo import paving

    def g(p):
        return p["x"]

    at_least = paving.Constraint("y", g, lo=123.4567891e-6, unit="m")
    assert design.requirement_text(at_least) == "y >= 0.000123456 m"  # rounded down, not 0.000123457
    at_most = paving.Constraint("uo", g, hi=9.87654321, unit="V")
    assert design.requirement_text(at_most) == "uo <= 9.87655 V"  # rounded up, not 9.87654
    both = paving.Constraint("f_r", g, lo=400.0000001, hi=1e4, unit="Hz")
    assert design.requirement_text(both) == "f_r in [400, 10000] Hz"


def test_design_warns_when_inside_designs_exceed_the_coercive_field(capsys):
    import dataclasses

    from robustpiezo.cli import main
    from robustpiezo.physics.actuation import PZT_COERCIVE_FIELD

    spec = design.load()  # h in [50, 300] um at u = 100 V: its thin designs need 2 kV/mm
    pv = design.solve(spec, workers=1)
    h = next(j for j, v in enumerate(spec.variables) if v.name == "h")
    thinnest = float(pv.inside[:, h, 0].min())
    assert 100 / thinnest > PZT_COERCIVE_FIELD  # the premise, from the paving itself
    text = design.drive_field_warning(spec, pv)
    assert text is not None and f"{100 / thinnest / 1e6:.3g} kV/mm" in text and "E_h" in text
    # a box of thick layers only (>= 150 um: at most 0.67 kV/mm) draws no warning
    thick = dataclasses.replace(
        spec,
        variables=tuple(dataclasses.replace(v, range=(150e-6, 300e-6)) if v.name == "h" else v for v in spec.variables),
    )
    assert design.drive_field_warning(thick, design.solve(thick, workers=1)) is None
    # the command prints it, on stderr (stdout keeps the summary)
    assert main(["design", "--workers", "1"]) == 0
    captured = capsys.readouterr()
    assert "coercive field" in captured.err and "coercive" not in captured.out


def test_eps_given_twice_is_refused_naming_it(capsys, tmp_path, monkeypatch):
    from robustpiezo.cli import main

    # --eps L=1e-3 --eps L=2e-3 paved at the last one silently: which one was meant?
    monkeypatch.chdir(tmp_path)
    assert main(["design", "--eps", "L=1e-3", "--eps", "L=2e-3", "--json", "out.json"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "--eps L = '2e-3' m: given twice" in err, err  # L's unit
    assert list(tmp_path.iterdir()) == []
    assert main(["design", "--eps", "h=-1"]) == 2  # h sets hah and hal: their unit
    assert "--eps h = '-1' m: must be > 0" in capsys.readouterr().err


@pytest.mark.parametrize("new", ['L = { rel = "0.10" }', 'hal = { abs = "2e-6" }'])
def test_a_tolerance_on_a_design_variable_is_refused_not_dropped(tmp_path, new):
    # [parameters] L = { rel = "0.10" } with L a design variable paved L exact: the
    # tolerance was dropped silently (the result's tolerances had no L)
    text = design.DEFAULT_SPEC.read_text()
    old = 'd31a = { rel = "0.10" }'
    assert old in text
    with pytest.raises(design.SpecError, match=f"parameters.{new.split()[0]}.*design variable"):
        design.load(_write(tmp_path, text.replace(old, new)))
    # the TOML text of a spec (its defaults on: L, hah, hal have default tolerances) reads back
    spec = design.load(_write(tmp_path, text.replace("defaults = false", "defaults = true")))
    again = design.load(_write(tmp_path, design.to_toml(spec)))
    assert set(again.tolerances.uncertain_names()) == set(spec.tolerances.uncertain_names()) - {"L", "hah", "hal"}


@pytest.fixture(scope="module")
def coarse_result():
    """The default query's paving result at 20 times its eps (shared, read only)."""
    import dataclasses

    spec = design.load()
    coarse = tuple(dataclasses.replace(v, eps=v.eps * 20) for v in spec.variables)
    spec = dataclasses.replace(spec, variables=coarse)
    return design.paving_result(spec, design.solve(spec))


@pytest.mark.parametrize(("key", "value"), [("unit", "um"), ("lo", 2.5e-5), ("eps", 1e-3), (None, None)])
def test_paving_result_with_forged_variables_record_is_rejected(coarse_result, key, value):
    # payload.variables (range, resolution, unit of the boxes) was checked by name only:
    # a unit "um" over SI boxes (a 1e6 misreading) or another range was VERIFIED
    from helpers import rehashed

    from robustpiezo import results

    if key is None:  # the true result verifies
        assert results.verify(coarse_result).ok
        return
    forged = rehashed(coarse_result)
    forged["payload"]["variables"][1][key] = value
    report = results.verify(rehashed(forged))
    assert not report.ok and any(f"payload.variables[1] (h): ['{key}']" in p for p in report.problems), report.problems
