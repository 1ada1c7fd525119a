"""Format-1 results (the first result format): ``verify`` re-proves their claims as
format 1 stated them, but never calls the result VERIFIED: format 1 does not record
what its payload needs. A well-formed format-1 file whose claims hold is NOT
VERIFIABLE (exit 3); a refuted claim or a wrong hash is exit 1; a file that mixes in
format-2 claim keys is malformed (exit 2)."""

from __future__ import annotations

import copy
import json

import pytest

from robustpiezo import cli, model, results
from robustpiezo.bounds import bound
from robustpiezo.uncertainty import ToleranceSet


@pytest.fixture(scope="module")
def format1():
    """A format-1 paving-like result written by hand to the format-1 documentation: one
    inside box of ``hs`` claimed ``y >= y_lo`` over the box, tolerances in the claim box."""
    ts = ToleranceSet.defaults()
    tol_box = {k: v for k, v in ts.to_box().items() if k in ts.uncertain_names()}
    hs = (50e-6, 51e-6)
    box = {**ts.to_box(), "hs": results.decode_interval(list(hs)), "u": results.decode_interval([100, 100])}
    enc = bound(model.QUANTITIES["y"].func, box)
    data = {
        "format": results.FORMAT,
        "format_version": 1,
        "kind": "paving",
        "robustpiezo_version": "0.1.0",
        "created": "2025-01-01T12:00:00Z",
        "parameters": {k: results.encode_exact(u.nominal) for k, u in ts.items()},
        "tolerances": {k: [float(v.lo), float(v.hi)] for k, v in tol_box.items() if k != "hs"},
        "resolution": {"hs": 1e-6},
        "box": {"u": [100, 100]},
        "claims": [
            {
                "label": "inside box 0, y >= lower end",
                "quantity": "y",
                "box": {**{k: [float(v.lo), float(v.hi)] for k, v in tol_box.items() if k != "hs"}, "hs": list(hs)},
                "within": [float(enc.outer.lo), "inf"],
            }
        ],
        "payload": {"inside": [[list(hs)]], "counts": {"inside": 1}},
    }
    data["sha256"] = results.content_hash(data)
    return data


def _run(data, tmp_path, capsys):
    path = tmp_path / "old.json"
    path.write_text(json.dumps(data))
    capsys.readouterr()
    status = cli.main(["verify", str(path)])
    out = capsys.readouterr()
    return status, out.out, out.err


def test_a_true_format1_result_is_not_verifiable_with_its_claims_reproved(format1, tmp_path, capsys):
    status, out, err = _run(format1, tmp_path, capsys)
    assert status == results.EXIT_NOT_VERIFIABLE == 3, out + err
    assert "1 claims: 1 hold, 0 refuted" in out
    assert "NOT VERIFIABLE (format_version 1: 1 of 1 claims re-proved from scratch;" in out
    assert "VERIFIED" not in out.replace("NOT VERIFIABLE", "")
    report = results.verify(format1)
    assert not report.ok and not report.verifiable and report.verdicts[0].status == "holds"


def test_an_unproved_format1_claim_says_what_was_done(format1, tmp_path, capsys):
    # the true claim with a budget of 8 box evaluations (not enough to prove it over 15
    # parameters): the verdict says what was done, how many claims were proved and how
    # many were left within which budget
    data = copy.deepcopy(format1)
    path = tmp_path / "old.json"
    path.write_text(json.dumps(data))
    capsys.readouterr()
    status = cli.main(["verify", str(path), "--max-evaluations", "8"])
    out = capsys.readouterr().out
    assert status == results.EXIT_NOT_VERIFIABLE, out
    assert "0 of 1 claims re-proved from scratch, 1 neither proved nor refuted within 8 evaluations a claim" in out
    assert "re-checked" not in out


def test_a_false_format1_claim_is_refuted_exit_1(format1, tmp_path, capsys):
    data = copy.deepcopy(format1)
    data["claims"][0]["within"] = [1.0, "inf"]  # y >= 1 m: false everywhere
    data["sha256"] = results.content_hash(data)
    status, out, _ = _run(data, tmp_path, capsys)
    assert status == 1 and "REFUTED" in out and "NOT VERIFIED" in out


def test_a_format1_hash_mismatch_is_exit_1(format1, tmp_path, capsys):
    data = copy.deepcopy(format1)
    data["payload"]["counts"]["inside"] = 7
    status, out, _ = _run(data, tmp_path, capsys)
    assert status == 1 and "MISMATCH" in out


def test_a_format1_claim_narrower_than_the_tolerances_is_invalid(format1, tmp_path, capsys):
    data = copy.deepcopy(format1)
    data["claims"][0]["box"]["Rp"] = [437e9, 437e9]  # the declared tolerance of Rp is wider
    data["sha256"] = results.content_hash(data)
    status, out, _ = _run(data, tmp_path, capsys)
    assert status == 1 and "INVALID" in out and "narrower than the declared tolerances for ['Rp']" in out


def test_format2_keys_in_a_format1_file_are_malformed(format1, tmp_path, capsys):
    data = copy.deepcopy(format1)
    data["claims"][0]["rows"] = {"payload": "inside", "columns": ["hs"]}
    data["sha256"] = results.content_hash(data)
    status, _, err = _run(data, tmp_path, capsys)
    assert status == 2 and err.count("\n") == 1 and "format_version 1 claim" in err
