"""robustpiezo.tolerances: tolerance synthesis by corner checks.

The analytic case ``f = a * b`` with ``a = 1 +- ra``, ``b = 1 +- rb`` and ``f <= 1.21`` has
the exact front ``(1 + ra)(1 + rb) = 1.21`` (the maximum of ``a b`` over the box is at
``a = 1 + ra``, ``b = 1 + rb``): every corner claimed feasible must lie on or below it,
every box claimed outside above it, and the boundary must hug it within ``eps``.
"""

from __future__ import annotations

import itertools
import json
import tomllib
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from robustpiezo import numeric
from robustpiezo.errors import InputError
from robustpiezo.formatting import format_lower
from robustpiezo.intervals import interval
from robustpiezo.tolerances import (
    Front,
    InfeasibleAtZero,
    Requirement,
    ToleranceVariable,
    synthesize,
    toleranced,
)

RP0, CP0 = Fraction(437 * 10**9), Fraction(82, 10**10)  # nominal Rp (ohm), Cp (F)
LIMIT = Fraction(121, 100)


def product(p):  # a * b with a = Rp/Rp0, b = Cp/Cp0 (dimensionless)
    return (p["Rp"] / numeric.constant(RP0, p["Rp"])) * (p["Cp"] / numeric.constant(CP0, p["Cp"]))


def variables(eps=Fraction(1, 50), hi=Fraction(1, 2)):
    return [ToleranceVariable("Rp", RP0, (0, hi), eps), ToleranceVariable("Cp", CP0, (0, hi), eps)]


@pytest.fixture(scope="module")
def front() -> Front:
    out = synthesize([Requirement("a*b", product, "", at_most=LIMIT)], variables(), {})
    assert isinstance(out, Front)
    return out


def g(ra, rb):  # the exact worst case of a*b within the tolerances (rationals)
    return (1 + ra) * (1 + rb)


def test_toleranced_is_the_reparametrisation_on_every_kind():
    assert toleranced(2.0, 0.1, -1.0, "rel") == pytest.approx(1.8)
    assert toleranced(2.0, 0.1, 1.0, "abs") == pytest.approx(2.1)
    x = toleranced(interval(2), interval("0.1"), interval(-1).hull(interval(1)), "rel")
    assert 1.8 in x and 2.2 in x and float(x.lo) <= 1.8 and float(x.hi) >= 2.2


def test_analytic_front_is_on_the_exact_curve(front):
    assert front.complete and front.front
    for ra, rb in front.front:
        assert g(ra, rb) <= LIMIT  # a claimed corner holds exactly
    for b in front.boxes:
        if b.status == "inside":
            assert g(*b.hi) <= LIMIT
        elif b.status == "outside":
            assert g(*b.lo) > LIMIT
        else:  # boundary boxes are at eps and straddle the exact curve (or touch it)
            assert all(h - lo <= Fraction(1, 50) for lo, h in zip(b.lo, b.hi, strict=True))
            assert g(*b.lo) <= LIMIT <= g(*b.hi)
    # the front reaches the axes' exact values within eps: ra = 0 -> rb = 0.21
    best_b = max(rb for ra, rb in front.front if ra == 0)
    assert Fraction(21, 100) - Fraction(1, 50) <= best_b <= Fraction(21, 100)


def test_paving_covers_the_tolerance_box_exactly(front):
    area = sum((b.hi[0] - b.lo[0]) * (b.hi[1] - b.lo[1]) for b in front.boxes)
    assert area == Fraction(1, 4)


def test_feasibility_is_monotone_in_the_checked_corners(front):
    feas = [c.r for c in front.corners.values() if c.verdict == "feasible"]
    infeas = [c.r for c in front.corners.values() if c.verdict == "infeasible"]
    assert feas and infeas
    for f, i in itertools.product(feas, infeas):
        assert not all(x >= y for x, y in zip(f, i, strict=True))  # no feasible corner above an infeasible one


def test_monte_carlo_parts_within_front_tolerances_meet_the_spec(front):
    rng = np.random.default_rng(7)
    for ra, rb in front.front:
        d = rng.uniform(-1, 1, size=(2000, 2))
        d[:4] = [[1, 1], [1, -1], [-1, 1], [-1, -1]]
        a = 1 + float(ra) * d[:, 0]
        b = 1 + float(rb) * d[:, 1]
        assert np.all(a * b <= float(LIMIT) * (1 + 1e-15))


def test_front_prints_corners_rounded_down(front):
    text = str(front)
    assert "maximal guaranteed corners" in text and "complete" in text
    # a corner 0.21 - 1/64 ... printed at 4 digits must not exceed the true value
    for line in text.splitlines()[1:-1]:
        for part in line.strip().split(", "):
            name, value = part.split(" <= ")
            assert Fraction(value) / 100 <= max(c[0 if name == "Rp" else 1] for c in front.front)


def test_plot_writes_a_png(front, tmp_path):
    path = tmp_path / "front.png"
    front.plot(str(path), "Rp", "Cp")
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_infeasible_at_zero_names_the_binding_requirement():
    req = Requirement("a*b", product, "", at_most=Fraction(99, 100))
    out = synthesize([req], variables(), {})
    assert isinstance(out, InfeasibleAtZero)
    assert out.binding == "a*b" and "zero tolerance" in str(out)


def test_three_variables_with_an_absolute_tolerance():
    # f = a*b + c with c = 0 +- rc (absolute, Rp used as a stand-in for c's slot is not
    # possible: use ibias, which may be of either sign): worst case (1+ra)(1+rb) + rc/I0
    i0 = Fraction(17, 10**13)

    def f(p):
        return product(p) + p["ibias"] / numeric.constant(i0, p["ibias"]) - 1

    vs = [
        *variables(eps=Fraction(1, 10), hi=Fraction(1, 5)),
        ToleranceVariable("ibias", i0, (0, i0 / 5), i0 / 10, kind="abs"),
    ]
    out = synthesize([Requirement("f", f, "", at_most=LIMIT)], vs, {})
    assert isinstance(out, Front)
    for ra, rb, rc in out.front:
        assert g(ra, rb) + rc / i0 <= LIMIT


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"range": (Fraction(-1, 10), Fraction(1, 2))}, "tolerance Rp.range"),
        ({"range": (0, 1)}, "tolerance Rp.range"),  # Rp would reach 0
        ({"range": (0, Fraction(3, 2))}, "tolerance Rp.range"),
        ({"range": (0, float("nan"))}, "tolerance Rp.range[1]"),
        ({"range": (0, float("inf"))}, "tolerance Rp.range[1]"),
        ({"range": (Fraction(1, 2), Fraction(1, 10))}, "tolerance Rp.range"),
        ({"eps": 0}, "tolerance Rp.eps"),
        ({"eps": float("nan")}, "tolerance Rp.eps"),
        ({"name": "Rq"}, "tolerance Rq.name"),
        ({"kind": "percent"}, "tolerance Rp.kind"),
    ],
)
def test_bad_tolerance_variables_are_refused_by_name(kw, field):
    args = {"name": "Rp", "nominal": RP0, "range": (0, Fraction(1, 2)), "eps": Fraction(1, 50)} | kw
    with pytest.raises(InputError) as e:
        ToleranceVariable(**args)
    assert e.value.name == field
    assert str(e.value).startswith(field)


def test_absolute_tolerance_reaching_zero_names_the_unit():
    with pytest.raises(InputError) as e:
        ToleranceVariable("hs", Fraction(50, 10**6), (0, Fraction(50, 10**6)), Fraction(1, 10**6), kind="abs")
    assert e.value.unit == "m" and "reach 0" in e.value.reason


def test_bad_requirements_and_variable_sets_are_refused():
    with pytest.raises(InputError):
        Requirement("a*b", product, "")
    with pytest.raises(InputError):
        Requirement("a*b", product, "", at_most=float("nan"))
    with pytest.raises(InputError):
        Requirement("a*b", product, "", at_least=1, abs=True)
    with pytest.raises(InputError):
        Requirement.of("no_such_quantity", at_most=1)
    req = Requirement("a*b", product, "", at_most=LIMIT)
    with pytest.raises(InputError):
        synthesize([req], [], {})
    with pytest.raises(InputError):
        synthesize([req], variables()[:1] * 2, {})


def test_calibrated_observer_front_is_sound_on_monte_carlo_parts():
    """One tolerance (Rp) on the calibrated observer, 5 um over 1 s: parts drawn within the
    front's tolerance (and the rest of the box) meet the spec (float evaluation of the
    model quantity, which the guarantee must cover up to rounding)."""
    from robustpiezo.calibration import CalibratedAnalysis
    from robustpiezo.model import QUANTITIES
    from robustpiezo.observer_error import ObserverSettings

    um = Fraction(1, 10**6)
    analysis = CalibratedAnalysis(settings=ObserverSettings(ymax=100 * um, T=Fraction(1), spec=5 * um))
    base = analysis.box()
    rp0 = analysis.part_tolerances["Rp"].nominal
    var = ToleranceVariable("Rp", rp0, (0, Fraction(95, 100)), Fraction(1, 4))
    out = synthesize([Requirement.of("yhat_error_calibrated", at_most=5 * um, abs=True)], [var], base)
    assert isinstance(out, Front) and out.front
    (r,) = max(out.front)
    rng = np.random.default_rng(3)
    n = 4000
    p = {k: rng.uniform(float(v.lo), float(v.hi), n) for k, v in base.items()}
    p["Rp"] = float(rp0) * (1 + float(r) * rng.choice([-1.0, 1.0], n) * rng.uniform(0.9, 1, n))
    p["y"] = float(100 * um) * rng.choice([-1.0, 1.0], n)
    p["t"] = rng.uniform(0.9, 1.0, n)  # the error grows with t: sample the late end
    e = np.asarray(QUANTITIES["yhat_error_calibrated"].func(p), dtype=float)
    assert np.all(np.abs(e) <= 5e-6 * (1 + 1e-9))
    assert np.max(np.abs(e)) > 1e-6  # the samples exercise the error, not a trivial zero


def test_tolerance_beyond_the_plausible_range_is_refused():
    with pytest.raises(InputError) as e:
        ToleranceVariable("ibias", Fraction(-17, 10**13), (0, Fraction(1, 10**5)), Fraction(1, 10**6), kind="abs")
    assert e.value.name == "tolerance ibias.range" and e.value.unit == "A" and "plausible" in e.value.reason


def test_time_limit_leaves_a_partial_sound_paving_and_bad_limits_are_refused():
    req = Requirement("a*b", product, "", at_most=LIMIT)
    out = synthesize([req], variables(), {}, max_seconds=0)
    assert isinstance(out, Front) and not out.complete
    assert all(b.status == "boundary" for b in out.boxes) and out.front == [(0, 0)]
    assert "PARTIAL" in str(out)
    for bad, field in ((-1, "max_seconds"), (float("nan"), "max_seconds")):
        with pytest.raises(InputError) as e:
            synthesize([req], variables(), {}, max_seconds=bad)
        assert e.value.name == field
    with pytest.raises(InputError) as e:
        synthesize([req], variables(), {}, max_iter=0)
    assert e.value.name == "max_iter"


# ---------------------------------------------------------------------------------
# tolerance variables in a `robustpiezo design` spec ([synthesis] table), CLI and verify
# ---------------------------------------------------------------------------------

# tau_p = Rp Cp (s): with every other parameter exact, tau_p <= 1.21 Rp0 Cp0 has the exact
# front (1 + ra)(1 + rb) = 1.21, as the analytic case above
TAU_SPEC = """
name = "tau_p tolerances"
[synthesis]
Rp = { rel = ["0", "0.5"], eps = "0.02" }
Cp = { rel = ["0", "0.5"], eps = "0.02" }
[[constraints]]
quantity = "tau_p"
at_most = "4335.914"
[parameters]
defaults = false
"""


def _design(tmp_path, text, *args):
    from robustpiezo.cli import main

    spec = tmp_path / "spec.toml"
    spec.write_text(text)
    return main(["design", str(spec), *args])


def test_tau_limit_is_the_analytic_one():
    assert Fraction("4335.914") == LIMIT * RP0 * CP0


def test_synthesis_spec_runs_from_the_cli_and_verify_proves_the_front(tmp_path, capsys):
    from robustpiezo.results import load_result, verify

    out_json, out_png = tmp_path / "front.json", tmp_path / "front.png"
    assert _design(tmp_path, TAU_SPEC, "--json", str(out_json), "--plot", str(out_png)) == 0
    printed = capsys.readouterr().out
    assert "tolerance front over Rp (rel, %), Cp (rel, %)" in printed and "require tau_p <= 4335.914 s" in printed
    assert out_png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    result = load_result(out_json)
    assert result["kind"] == "tolerance_front"
    front = [[Fraction(x) for x in c] for c in result["payload"]["front"]]
    assert front and all(g(ra, rb) <= LIMIT for ra, rb in front)  # each corner truly feasible
    # maximal up to the resolution: one eps more on either tolerance leaves the exact front
    eps = Fraction(1, 50)
    assert all(g(ra + eps, rb) > LIMIT or ra + eps > Fraction(1, 2) for ra, rb in front)
    # each printed corner is rounded down (a tolerance that is guaranteed)
    for ra, rb in front:
        shown = f"Rp <= {format_lower(ra, '%', digits=4)}, Cp <= {format_lower(rb, '%', digits=4)}"
        assert shown in printed
    # the counterexamples: parts beyond the exact front, at corners above the curve
    counter = result["payload"]["counterexamples"]
    assert counter and all(g(*(Fraction(x) for x in c["corner"])) > LIMIT for c in counter)
    for c in counter:
        rp, cp = (Fraction(c["point"].get(n, str(x))) for n, x in (("Rp", RP0), ("Cp", CP0)))  # absent: nominal
        assert rp * cp > LIMIT * RP0 * CP0  # the part's tau_p truly violates the spec
    report = verify(result)
    assert report.ok and report.counts()["holds"] == len(front) + len(counter), (report.problems, report.verdicts)


def test_forged_front_corner_is_refuted_or_uncovered(tmp_path, capsys):
    from robustpiezo.results import content_hash, load_result, verify
    from robustpiezo.tolerances import counterexample_claims, front_claims

    out_json = tmp_path / "front.json"
    assert _design(tmp_path, TAU_SPEC, "--json", str(out_json)) == 0
    capsys.readouterr()
    result = load_result(out_json)
    forged = json.loads(json.dumps(result))
    forged["payload"]["front"] = [["0.3", "0.3"]]  # (1.3)^2 = 1.69 > 1.21: parts violate it
    forged["sha256"] = content_hash(forged)
    report = verify(forged)  # claims unchanged: the new corner is covered by no claim
    assert not report.ok and any("no claim covers" in p for p in report.problems)
    forged["claims"] = front_claims(forged["payload"]["spec"], forged["payload"]["front"]) + counterexample_claims(
        forged["payload"]["spec"], forged["payload"]["counterexamples"]
    )
    forged["sha256"] = content_hash(forged)
    report = verify(forged)  # claims rebuilt for the forged corner: re-evaluation refutes it
    assert not report.ok and report.counts()["refuted"] == 1
    # a counterexample moved inside the front: its claim no longer holds
    forged = json.loads(json.dumps(result))
    cx = forged["payload"]["counterexamples"][0]
    cx["point"] = {"Rp": str(RP0), "Cp": str(CP0)}
    forged["claims"] = front_claims(forged["payload"]["spec"], forged["payload"]["front"]) + counterexample_claims(
        forged["payload"]["spec"], forged["payload"]["counterexamples"]
    )
    forged["sha256"] = content_hash(forged)
    report = verify(forged)
    assert not report.ok and report.counts()["refuted"] + report.counts()["unproved"] >= 1
    # a counterexample point beyond its corner's tolerances: not a part within them
    forged = json.loads(json.dumps(result))
    cx = forged["payload"]["counterexamples"][0]
    cx["point"]["Rp"] = str(RP0 * 10)
    forged["claims"] = front_claims(forged["payload"]["spec"], forged["payload"]["front"]) + counterexample_claims(
        forged["payload"]["spec"], forged["payload"]["counterexamples"]
    )
    forged["sha256"] = content_hash(forged)
    assert any("outside its range" in p for p in verify(forged).problems)
    forged = json.loads(json.dumps(result))
    forged["parameters"]["Rp"] = "500e9"  # the claims' nominal no longer the declared value
    forged["sha256"] = content_hash(forged)
    assert any("not the declared parameter value" in p for p in verify(forged).problems)


def test_calibrated_example_spec_parses_with_its_calibration():
    from robustpiezo import design
    from robustpiezo.tolerances import ToleranceSpec

    spec = design.load(Path(__file__).resolve().parents[1] / "examples" / "tolerance_front.toml")
    assert isinstance(spec, ToleranceSpec)
    assert [v.name for v in spec.variables] == ["Rp", "Cp", "hs"]
    tol = spec.tolerances
    assert tol["cal_ref_error"].hi == Fraction(1, 10**7) and tol["shift_d31s"].hi == Fraction(2, 100)
    assert tol["obs_tau"].nominal == RP0 * CP0 and tol["Rp"].is_exact and tol["hs"].is_exact
    assert tol["hal"].nominal == Fraction(150, 10**6)
    (req,) = spec.requirements()
    assert req.abs and req.at_most == Fraction(5, 10**6) and set(req.box) == {"F", "t", "y"}


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "Traceback" not in err, err
    return err


@pytest.mark.parametrize(
    "edit, needles",
    [
        (('Rp = { rel = ["0", "0.5"]', 'Rp = { rel = ["-0.1", "0.5"]'), ["synthesis.Rp.rel", "must be >= 0"]),
        (('Rp = { rel = ["0", "0.5"]', 'Rp = { rel = ["0", "1"]'), ["synthesis.Rp.rel", "would reach 0"]),
        (("Cp = {", "Cx = {"), ["synthesis.Cx", "unknown parameter"]),
        (('eps = "0.02" }\nCp', 'eps = "0.02", width = 1 }\nCp'), ["synthesis.Rp.width", "unknown key"]),
        (('rel = ["0", "0.5"], eps = "0.02" }\nCp', 'eps = "0.02" }\nCp'), ["synthesis.Rp", "exactly one of rel"]),
        (("[parameters]", "colour = 1\n[parameters]"), ["colour", "unknown key"]),
        (("[parameters]", "[paving]\n[parameters]"), ["paving", "not both"]),
        (("defaults = false", 'defaults = false\nRp = "400e9"'), ["parameters.Rp", "synthesis.Rp.nominal"]),
        (('at_most = "4335.914"', 'at_most = "4335.914"\nover = { Cp = ["8e-9", "9e-9"] }'), ["over.Cp"]),
        (('quantity = "tau_p"', 'quantity = "tau_q"'), ["constraints[0].quantity", "unknown quantity"]),
        (('eps = "0.02" }\nCp', 'eps = "0" }\nCp'), ["synthesis.Rp.eps", "must be > 0"]),
    ],
    ids=[
        "negative-width",
        "width-reaches-zero",
        "unknown-parameter",
        "unknown-entry-key",
        "no-rel-or-abs",
        "unknown-top-level-key",
        "paving-and-synthesis",
        "tolerance-also-in-parameters",
        "over-on-a-tolerance-variable",
        "unknown-quantity",
        "zero-resolution",
    ],
)
def test_bad_synthesis_specs_are_one_line_exit_2(tmp_path, capsys, edit, needles):
    text = TAU_SPEC.replace(*edit, 1)
    assert text != TAU_SPEC
    assert _design(tmp_path, text) == 2
    err = _one_line(capsys)
    assert all(n in err for n in needles), err


def test_relative_tolerance_of_a_zero_nominal_is_refused(tmp_path, capsys):
    text = TAU_SPEC.replace("[[constraints]]", 'cal_ref_error = { rel = ["0", "0.1"], eps = "0.01" }\n[[constraints]]')
    assert _design(tmp_path, text) == 2
    assert "zero nominal" in _one_line(capsys)


def test_spec_infeasible_at_zero_tolerance_names_the_binding_quantity(tmp_path, capsys):
    # tau_p <= 3000 s while the exact part has Rp0 Cp0 = 3583.4 s
    out = tmp_path / "never.json"
    assert _design(tmp_path, TAU_SPEC.replace("4335.914", "3000"), "--json", str(out)) == 2
    err = _one_line(capsys)
    assert "infeasible even at zero tolerance" in err and "tau_p" in err and "3583.4" in err
    assert not out.exists()


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--npz", "x.npz"], "--npz"),
        (["--workers", "2"], "--workers"),
        (["--json", "f.json", "--json-boxes", "side"], "--json-boxes"),
        (["--axes", "Rp,Cp"], "needs --plot"),
        (["--plot", "p.png", "--axes", "Rp,hs"], "--axes"),
        (["--eps", "Lx=0.1"], "unknown tolerance variable"),
        (["--eps", "Rp=-1"], "must be > 0"),
    ],
    ids=["npz", "workers", "json-boxes", "axes-without-plot", "axes-not-tolerances", "eps-unknown", "eps-negative"],
)
def test_bad_synthesis_options_are_refused_before_work(tmp_path, capsys, args, needle):
    assert _design(tmp_path, TAU_SPEC, *args) == 2
    assert needle in _one_line(capsys)


def test_plot_of_one_tolerance_is_refused(tmp_path, capsys):
    text = TAU_SPEC.replace('Cp = { rel = ["0", "0.5"], eps = "0.02" }\n', "")
    assert _design(tmp_path, text, "--plot", str(tmp_path / "p.png")) == 2
    assert "two tolerances" in _one_line(capsys)


def test_partial_front_does_not_replace_an_existing_result_and_json_to_stdout(tmp_path, capsys):
    out = tmp_path / "front.json"
    out.write_text("previous")
    assert _design(tmp_path, TAU_SPEC, "--max-seconds", "1e-9", "--json", str(out)) == 1
    assert out.read_text() == "previous" and "partial" in capsys.readouterr().err
    assert _design(tmp_path, TAU_SPEC, "--json") == 0  # '-': the JSON alone on stdout, the text on stderr
    captured = capsys.readouterr()
    assert json.loads(captured.out)["kind"] == "tolerance_front" and "tolerance front over" in captured.err


def test_calibration_accuracy_front_example_and_its_clash_with_the_table(tmp_path, capsys):
    # tolerances on calibration errors: chosen, so refused when [calibration] sets them too
    example = (Path(__file__).resolve().parents[1] / "examples" / "calibration_front.toml").read_text()
    from robustpiezo import design

    spec = design.from_mapping(tomllib.loads(example), "calibration_front.toml")
    assert [(v.name, v.kind, v.nominal) for v in spec.variables] == [
        ("cal_ref_error", "abs", 0),
        ("shift_d31s", "abs", 0),
    ]
    assert spec.tolerances["shift_s11s"].hi == Fraction(2, 100)  # the other calibration fields: defaults
    clash = example.replace('stroke_noise = "1e-3"', 'stroke_noise = "1e-3"\nref_error = "0.1e-6"')
    assert _design(tmp_path, clash) == 2
    err = _one_line(capsys)
    assert "synthesis.cal_ref_error" in err and "calibration.ref_error" in err
