"""``robustpiezo verify`` against forged and malformed results.

Each forgery is built the way a forger would: the result is edited, then written with
the project's own writer (so the documented content hash is valid). ``verify`` must
refute or reject every one (exit 1) without crashing; a malformed file must give one
line naming the file and the field (exit 2), fast, without hanging; real results from
``design --json`` and ``observer --json`` must verify (exit 0).
"""

from __future__ import annotations

import copy
import json
import math
import re
import subprocess
import sys
from fractions import Fraction

import pytest
from guards import forbid_proofs

from robustpiezo import cli, results

pytestmark = pytest.mark.filterwarnings("ignore::robustpiezo.errors.DepolarizationWarning")


@pytest.fixture(scope="module")
def paving_result(tmp_path_factory):
    path = tmp_path_factory.mktemp("paving") / "paving.json"
    assert cli.main(["design", "--eps", "L=0.4e-3", "--eps", "h=2e-6", "--workers", "1", "--json", str(path)]) == 0
    return results.load_result(path)


@pytest.fixture(scope="module")
def observer_result(tmp_path_factory):
    d = tmp_path_factory.mktemp("observer")
    cfg = d / "c.toml"
    cfg.write_text("[observer]\nT = 2\nhorizon_max = 40\nslabs = 4\n")
    path = d / "obs.json"
    assert cli.main(["observer", "--config", str(cfg), "--plot", str(d / "e.png"), "--json", str(path)]) == 0
    return results.load_result(path)


def _verify(result, tmp_path, capsys, *, rehash=True, name="r.json"):
    path = tmp_path / name
    if rehash:
        results.write_result(path, result)
    else:
        path.write_text(json.dumps(result))
    capsys.readouterr()
    status = cli.main(["verify", str(path)])
    out = capsys.readouterr()
    return status, out.out, out.err


# ------------------------------------------------------------------ real results verify
def test_real_results_verify(paving_result, observer_result, tmp_path, capsys):
    for r in (paving_result, observer_result):
        status, out, err = _verify(r, tmp_path, capsys)
        assert status == 0 and "  VERIFIED" in out and not err, out + err
        assert "informative, not re-proved" in out  # what is not re-proved is said


def test_observer_error_requirement_with_over_is_reproved(tmp_path, capsys):
    """A spec on ``observer_error`` with ``over`` ranges: written with --json, re-proved."""
    spec = tmp_path / "s.toml"
    spec.write_text(
        'name = "observer"\n[variables]\n'
        'hah = { range = ["100e-6", "300e-6"], eps = "20e-6" }\nhal = { range = ["100e-6", "300e-6"], eps = "20e-6" }\n'
        '[[constraints]]\nquantity = "observer_error"\nabs = true\nat_most = "60e-6"\n'
        'inputs = { u = "100", F = "0" }\nover = { t = ["0", "1"], y = ["-100e-6", "100e-6"] }\n'
        '[parameters]\ndefaults = false\nd31s = { rel = "0.02" }\n'
    )
    path = tmp_path / "o.json"
    assert cli.main(["design", str(spec), "--workers", "1", "--json", str(path)]) == 0
    r = results.load_result(path)
    assert r["payload"]["counts"]["inside"] > 0
    assert {c["quantity"] for c in r["claims"]} == {"observer_error"}
    capsys.readouterr()
    assert cli.main(["verify", str(path)]) == 0, capsys.readouterr().out


# ------------------------------------------------------------------ refute, never crash
def _claim(r, quantity):
    return next(c for c in r["claims"] if c["quantity"] == quantity)


def _point(detail):
    """The refutation point printed by verify, as floats."""
    body = re.search(r"at the point \{([^}]*)\}", detail).group(1)
    return {k.strip(): float(v) for k, v in (item.split(":") for item in body.split(","))}


def test_halved_f_r_rehashed_is_refuted_with_a_counterexample(observer_result, tmp_path, capsys):
    from robustpiezo import model, parameters

    r = copy.deepcopy(observer_result)
    claim = _claim(r, "f_r")
    lo, hi = claim["within"]
    claim["within"] = [lo, lo + 0.5 * (hi - lo)]
    status, out, err = _verify(r, tmp_path, capsys)
    assert status == 1 and "content hash: ok" in out and "REFUTED" in out and not err, out + err
    # the counterexample is real: at that point (floats; the rest nominal) f_r leaves the claim
    line = next(x for x in out.splitlines() if "REFUTED" in x)
    p = parameters.nominal(hal=150e-6)
    p.update(_point(line))
    value = model.QUANTITIES["f_r"].func(p)
    assert value > claim["within"][1] * (1 + 1e-9), (value, claim["within"])


def test_raised_y_bound_without_rehash_is_refuted(observer_result, tmp_path, capsys):
    r = copy.deepcopy(observer_result)
    _claim(r, "y")["within"][0] *= 1.05
    status, out, err = _verify(r, tmp_path, capsys, rehash=False)
    assert status == 1 and "MISMATCH" in out and "REFUTED" in out and not err, out + err


def test_refutation_point_shows_the_tie_applied(paving_result, tmp_path, capsys):
    r = copy.deepcopy(paving_result)
    claim = r["claims"][0]
    assert claim["tie"] == {"hal": "hah"}
    claim["within"] = [1.0, "inf"]  # |y| >= 1 m: false everywhere
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1
    line = next(x for x in out.splitlines() if "REFUTED" in x)
    point = _point(line)
    assert point["hal"] == point["hah"], line


def test_without_the_test_extras_refutation_still_works_and_says_what_is_missing(
    observer_result, tmp_path, capsys, monkeypatch
):
    monkeypatch.setitem(sys.modules, "robustpiezo.testing", None)  # import fails: no mpmath/hypothesis
    r = copy.deepcopy(observer_result)
    claim = _claim(r, "f_r")
    claim["within"][1] = claim["within"][0] + 0.5 * (claim["within"][1] - claim["within"][0])
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and "REFUTED" in out  # the kernel's thin enclosure is the proof
    # a claim false by less than a rounding error: only the 50-digit reference decides
    a = 150e-6
    exact = Fraction(100) / Fraction(a)
    fl = float(exact)
    if Fraction(fl) >= exact:
        fl = math.nextafter(fl, 0.0)
    assert Fraction(fl) < exact  # the claim [0, fl] is false at hah = a (E_h = u/hah)
    tight = results.make_result(
        "enclosure",
        parameters={"u": "100"},
        tolerances={},
        box={"hah": (a, a)},
        claims=[{"quantity": "E_h", "within": (0.0, fl)}],
    )
    rep = results.verify(tight)
    assert rep.verdicts[0].status == "unproved" and "robustpiezo[test]" in rep.verdicts[0].detail, rep.verdicts
    monkeypatch.undo()
    pytest.importorskip("mpmath")
    rep = results.verify(tight)
    assert rep.verdicts[0].status == "refuted", rep.verdicts


# ------------------------------------------------------------------ forgeries with a valid hash
def test_circular_tie_is_invalid(paving_result, tmp_path, capsys):
    r = copy.deepcopy(paving_result)
    r["claims"][0]["tie"] = {"hal": "hah", "hah": "hal"}
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and "INVALID" in out and "cycles" in out, out


def test_no_claims_beside_a_full_payload_is_rejected(paving_result, tmp_path, capsys):
    r = copy.deepcopy(paving_result)
    assert r["payload"]["counts"]["inside"] > 0
    r["claims"] = []
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and "no claim covers" in out and "NOT VERIFIED" in out, out


def test_tripled_inside_volume_is_rejected(paving_result, tmp_path, capsys):
    r = copy.deepcopy(paving_result)
    r["payload"]["inside_volume"] *= 3
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and "inside_volume" in out, out


def test_outside_boxes_moved_to_inside_are_refuted(paving_result, tmp_path, capsys):
    from robustpiezo import paving

    r = copy.deepcopy(paving_result)
    p = r["payload"]
    p["inside"] = p["inside"] + p["outside"][:50]
    p["outside"] = p["outside"][50:]
    # every derived number made consistent, as a careful forger would
    import numpy as np

    pv = paving.Paving((), (), np.array(p["inside"]), np.array(p["boundary"]), np.array(p["outside"]), np.zeros(0))
    cont = list(range(len(p["variables"])))
    vol = lambda a: __import__("math").fsum(np.prod(np.array(a)[:, cont, 1] - np.array(a)[:, cont, 0], axis=1))  # noqa: E731
    p["counts"] = {"inside": len(p["inside"]), "boundary": len(p["boundary"]), "outside": len(p["outside"])}
    p["inside_volume"], p["outside_volume"] = vol(p["inside"]), vol(p["outside"])
    del pv
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and "REFUTED" in out and "payload.inside" in out, out


def test_tolerances_dropped_while_the_payload_lists_them_is_rejected(paving_result, tmp_path, capsys):
    r = copy.deepcopy(paving_result)
    for k in r["tolerances"]:
        r["parameters"][k] = r["payload"]["spec"]["nominal"][k]
    r["tolerances"] = {}
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and "payload.uncertain" in out, out


def test_observer_t_star_set_to_60_s_is_rejected(observer_result, tmp_path, capsys):
    r = copy.deepcopy(observer_result)
    r["payload"]["horizon"]["T_star_guaranteed_s"] = 60.0
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and "proof slabs" in out, out


def test_observer_forged_horizon_proof_is_refuted(observer_result, tmp_path, capsys):
    """T* raised to 60 s with a proof slab reaching it and the claims re-derived: the
    slab claim itself is refuted (|e| > spec somewhere before 60 s)."""
    from robustpiezo.observer_error import observer_claims

    r = copy.deepcopy(observer_result)
    h = r["payload"]["horizon"]
    h["proof_slabs_s"].append([h["T_star_guaranteed_s"], 60.0])
    h["T_star_guaranteed_s"] = 60.0
    h["T_star_upper_s"] = h["witness"] = None
    r["claims"] = observer_claims(r["parameters"], r["resolution"], r["payload"])
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and "REFUTED" in out and "horizon proof" in out, out


def test_observer_forged_violation_witness_is_refuted(observer_result, tmp_path, capsys):
    from robustpiezo.observer_error import observer_claims

    r = copy.deepcopy(observer_result)
    h = r["payload"]["horizon"]
    h["witness"] = {**h["witness"], "t": 0.5}
    h["T_star_upper_s"] = 0.5  # "T* <= 0.5 s, violation proved": false
    r["claims"] = observer_claims(r["parameters"], r["resolution"], r["payload"])
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and "REFUTED" in out and "witness" in out, out


# ------------------------------------------------------------------ malformed files: exit 2, one line, fast
def _nested(depth):
    return "[" * depth + "]" * depth


MALFORMED = {
    "box-list": (lambda r: r["claims"][0].__setitem__("box", [1, 2]), "claims[0].box"),
    "box-string": (lambda r: r["claims"][0].__setitem__("box", "abc"), "claims[0].box"),
    "quantity-list": (lambda r: r["claims"][0].__setitem__("quantity", ["y"]), "claims[0].quantity"),
    "quantity-int": (lambda r: r["claims"][0].__setitem__("quantity", 3), "claims[0].quantity"),
    "format-version-string": (lambda r: r.__setitem__("format_version", "2"), "format_version"),
    "format-version-bool": (lambda r: r.__setitem__("format_version", True), "format_version"),
    "format-version-1": (lambda r: r.__setitem__("format_version", 1), "format_version"),
    "kind-int": (lambda r: r.__setitem__("kind", 3), "kind"),
    "kind-unknown": (lambda r: r.__setitem__("kind", "nope"), "kind"),
    "abs-string": (lambda r: r["claims"][0].__setitem__("abs", "yes"), "claims[0].abs"),
    "tie-list": (lambda r: r["claims"][0].__setitem__("tie", ["hal"]), "claims[0].tie"),
    "tie-int-value": (lambda r: r["claims"][0].__setitem__("tie", {"hal": 3}), "claims[0].tie"),
    "tie-unknown": (lambda r: r["claims"][0].__setitem__("tie", {"hxx": "hah"}), "claims[0].tie"),
    "label-int": (lambda r: r["claims"][0].__setitem__("label", 5), "claims[0].label"),
    "within-string": (lambda r: r["claims"][0].__setitem__("within", "abc"), "claims[0].within"),
    "within-three": (lambda r: r["claims"][0].__setitem__("within", [1, 2, 3]), "claims[0].within"),
    "within-object": (lambda r: r["claims"][0].__setitem__("within", {"lo": 1}), "claims[0].within"),
    "within-huge-exponent": (lambda r: r["claims"][0].__setitem__("within", ["1e999999999", "inf"]), "within[0]"),
    "within-long-decimal": (lambda r: r["claims"][0].__setitem__("within", ["1" * 5000, "inf"]), "within[0]"),
    "claim-unknown-key": (lambda r: r["claims"][0].__setitem__("trust_me", True), "claims[0]"),
    "claims-object": (lambda r: r.__setitem__("claims", {"a": 1}), "claims"),
    "tolerance-unknown": (lambda r: r["tolerances"].__setitem__("hxx", [1e-6, 2e-6]), "tolerances"),
    "tolerance-huge-exponent": (
        lambda r: r["tolerances"].__setitem__("d31a", ["-1e999999999", "1"]),
        "tolerances.d31a",
    ),
    "parameter-string": (lambda r: r["parameters"].__setitem__("L", "twenty"), "parameters.L"),
    "unknown-field": (lambda r: r.__setitem__("trust", True), "trust"),
    "payload-deep": (lambda r: r["payload"].__setitem__("x", json.loads(_nested(60))), "payload.x"),
    "spec-missing": (lambda r: r["payload"].pop("spec"), "payload.spec"),
    "inside-strings": (lambda r: r["payload"].__setitem__("inside", ["a", "b"]), "payload.inside"),
}

TEXT_EDITS = {
    "int-5000-digits": (lambda t: t.replace('"format_version": 2', '"format_version": ' + "9" * 5000), "digits"),
    "int-5000-digits-in-box": (lambda t: t.replace('"box": {}', '"box": {"u": [' + "9" * 5000 + ", 1]}"), "box.u"),
    "nested-100000": (lambda t: t.replace('"box": {}', '"box": ' + _nested(100000)), "nested"),
    "float-overflow": (lambda t: t.replace('"box": {}', '"box": {"u": [1e999, 1e999]}'), 'key "u"'),
    "nan": (lambda t: t.replace('"box": {}', '"box": {"u": NaN}'), "NaN"),
}


def _check_malformed(path, fragment, capsys, monkeypatch):
    proofs = forbid_proofs(monkeypatch)  # refused before any claim is re-proved
    capsys.readouterr()
    status = cli.main(["verify", str(path)])
    err = capsys.readouterr().err
    assert status == 2, err
    assert err.count("\n") == 1 and str(path) in err and fragment in err, err
    assert proofs == []


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_result_exits_2_naming_the_field(case, paving_result, tmp_path, capsys, monkeypatch):
    edit, fragment = MALFORMED[case]
    r = copy.deepcopy(paving_result)
    edit(r)
    path = tmp_path / f"{case}.json"
    path.write_text(json.dumps(r))  # hash left stale: the format check comes first
    _check_malformed(path, fragment, capsys, monkeypatch)


@pytest.mark.parametrize("case", sorted(TEXT_EDITS))
def test_malformed_text_exits_2(case, paving_result, tmp_path, capsys, monkeypatch):
    edit, fragment = TEXT_EDITS[case]
    text = json.dumps(paving_result, indent=1, sort_keys=True)
    edited = edit(text)
    assert edited != text
    path = tmp_path / f"{case}.json"
    path.write_text(edited)
    _check_malformed(path, fragment, capsys, monkeypatch)


def test_oversized_file_is_refused(paving_result, tmp_path, capsys):
    path = results.write_result(tmp_path / "r.json", paving_result)
    capsys.readouterr()
    assert cli.main(["verify", "--max-bytes", "1000", str(path)]) == 2
    err = capsys.readouterr().err
    assert "bytes" in err and str(path) in err


def test_malformed_subprocess_one_line_no_traceback(tmp_path):
    path = tmp_path / "r.json"
    path.write_text('{"format": "robustpiezo-result", "format_version": ' + "9" * 5000 + "}")
    # timeout: a hang guard only (this takes a second); at load 10 a start-up takes several
    r = subprocess.run(
        [sys.executable, "-m", "robustpiezo.cli", "verify", str(path)], capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr


# ------------------------------------------------------------------ the streamed hash
def test_streamed_hash_is_the_documented_one(paving_result, monkeypatch):
    import hashlib

    monkeypatch.setattr(results, "_CHUNK", 100)
    body = {k: v for k, v in paving_result.items() if k != "sha256"}
    assert len(body["payload"]["outside"]) > 100  # the chunked path is exercised
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    assert results.content_hash(paving_result) == hashlib.sha256(text.encode()).hexdigest()


def test_observer_tolerances_dropped_is_rejected(observer_result, tmp_path, capsys):
    r = copy.deepcopy(observer_result)
    r["tolerances"] = {}
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and "payload.tolerances lists" in out, out


def test_shared_box_narrowing_a_tolerance_is_rejected(paving_result, tmp_path, capsys):
    r = copy.deepcopy(paving_result)
    k = sorted(r["tolerances"])[0]
    nominal = results.decode_interval(r["payload"]["spec"]["nominal"][k])
    r["box"] = {k: [float(nominal.lo), float(nominal.hi)]}  # every claim silently at nominal parts
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and f"box.{k} is narrower" in out, out


def _volume(boxes):
    import numpy as np

    a = np.array(boxes)
    return math.fsum(np.prod(a[:, :, 1] - a[:, :, 0], axis=1))


def test_outside_boxes_are_reproved_and_a_forged_outside_proof_is_refuted(paving_result, tmp_path, capsys):
    p0 = paving_result["payload"]
    assert len(p0["outside_proof_0"]) + len(p0["outside_proof_1"]) > len(p0["outside"]) // 2  # most are re-proved
    r = copy.deepcopy(paving_result)
    p = r["payload"]
    box = p["inside"].pop(0)  # an inside box declared outside, "proved" at a point
    p["outside"].append(box)
    point = p["outside_proof_0"][0][len(box) :]
    p["outside_proof_0"].append(box + point)
    p["counts"] = {"inside": len(p["inside"]), "boundary": len(p["boundary"]), "outside": len(p["outside"])}
    p["inside_volume"], p["outside_volume"] = _volume(p["inside"]), _volume(p["outside"])
    if p["best_inside_box"] == dict(zip(["L", "h"], box, strict=True)):
        p["best_inside_box"] = dict(zip(["L", "h"], p["inside"][0], strict=True))
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and "REFUTED" in out and "outside_proof_0" in out, out


def test_outside_proof_point_beyond_the_tolerances_is_rejected(paving_result, tmp_path, capsys):
    r = copy.deepcopy(paving_result)
    row = r["payload"]["outside_proof_0"][0]
    d = len(r["payload"]["variables"])
    row[d] = [row[d][0] * 10, row[d][0] * 10]  # a part far outside the declared tolerance
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and "inside the declared ranges" in out, out


def test_observer_result_with_other_nominal_values_is_fully_reproved(tmp_path, capsys):
    """The observer-error claims carry the observer's design values, so a tolerance set
    with another nominal stack (here hal = 160 um) is re-proved too (it was payload-only)."""
    cfg = tmp_path / "c.toml"
    cfg.write_text(
        '[parameters]\nhal = { nominal = "160e-6", abs = "2e-6" }\n[observer]\nT = 2\nhorizon_max = 40\nslabs = 4\n'
    )
    path = tmp_path / "o.json"
    assert cli.main(["observer", "--config", str(cfg), "--no-plot", "--json", str(path)]) == 0
    r = results.load_result(path)
    errs = [c for c in r["claims"] if c["quantity"] == "yhat_error"]
    assert errs and all(c["args"]["observer_design"]["hal"] == 160e-6 for c in errs)
    capsys.readouterr()
    assert cli.main(["verify", str(path)]) == 0, capsys.readouterr().out


def test_inside_and_outside_claims_round_the_exact_threshold_on_their_own_safe_side(paving_result):
    """y >= 1e-4 m (not a float): an inside claim needs y >= the float above 1e-4, a
    violation needs y < the float below it (so it is below the exact 1e-4 too)."""
    t = Fraction(1, 10**4)
    inside = next(c for c in paving_result["claims"] if c["quantity"] == "y" and "within" in c)
    outside = next(c for c in paving_result["claims"] if c["quantity"] == "y" and "outside" in c)
    assert Fraction(inside["within"][0]) > t > Fraction(outside["outside"][0])
    assert math.nextafter(outside["outside"][0], 1.0) == inside["within"][0]  # the two tightest floats


def test_observer_force_bias_and_leakage_gap_are_reproved_claims(observer_result, tmp_path, capsys):
    from robustpiezo.observer_error import observer_claims

    quantities = [c["quantity"] for c in observer_result["claims"]]
    assert "force_bias" in quantities and "leakage_gap" in quantities
    # narrowed to a point inside the attained range, claims derived again: refuted
    r = copy.deepcopy(observer_result)
    lo, hi = r["payload"]["force_bias_m"]["inner"]
    r["payload"]["force_bias_m"]["outer"] = [0.5 * lo + 0.5 * hi] * 2
    r["claims"] = observer_claims(r["parameters"], r["resolution"], r["payload"])
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and re.search(r"\[force_bias\].*REFUTED", out), out
    # the leakage gap's claim dropped: the payload states it, nothing covers it
    r = copy.deepcopy(observer_result)
    r["claims"] = [c for c in r["claims"] if c["quantity"] != "leakage_gap"]
    status, out, _ = _verify(r, tmp_path, capsys)
    assert status == 1 and "no claim covers: leakage_gap enclosure" in out, out


def test_a_claim_repeated_under_other_labels_is_proved_once(observer_result, monkeypatch):
    # 50 copies of one claim (labels differ) cost one proof, and each copy gets its
    # verdict; a copy whose statement differs is proved on its own
    r = copy.deepcopy(observer_result)
    first = next(c for c in r["claims"] if "rows" not in c and c.get("mode", "within") == "within")
    copies = [{**first, "label": f"copy {k}"} for k in range(50)]
    changed = {**first, "label": "changed", "within": [first["within"][0], str(float(first["within"][1]) * 2)]}
    r["claims"] = r["claims"] + copies + [changed]
    calls = []
    real = results.verify_claim
    monkeypatch.setattr(results, "verify_claim", lambda *a, **k: calls.append(1) or real(*a, **k))
    report = results.verify(r)
    n_plain = sum(1 for c in observer_result["claims"] if "rows" not in c and "row_targets" not in c)
    assert len(report.verdicts) == len(r["claims"])
    by_label = {v.label: v for v in report.verdicts}
    assert all(by_label[f"copy {k}"].status == by_label[first.get("label", "")].status for k in range(50))
    assert by_label["changed"].status == "holds"
    assert len(calls) <= n_plain + 1  # the copies added no proof, the changed claim one
