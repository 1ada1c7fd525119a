"""The result envelope, atomic writing, and ``robustpiezo verify``.

Claims are checked against facts independent of the verifier: a claim built from the
kernel's own enclosure widened outward must hold; a claim narrower than a value the
quantity takes at a known point (computed in exact rationals) must be refuted; any
change to a written file must be detected by the content hash.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from fractions import Fraction

import pytest

from robustpiezo import cli, model, parameters
from robustpiezo.intervals import Interval
from robustpiezo.results import (
    ResultError,
    content_hash,
    decode_interval,
    encode_interval,
    load_result,
    make_result,
    verify,
    write_result,
)
from robustpiezo.testing import tolerance_box

# a small box: the observer design's stack, u = 100 V, a few tolerances
TOL = {"hal": (148e-6, 152e-6), "s11a": (15.2e-12, 16.8e-12), "d31a": (-352e-12, -288e-12)}
BOX = {**TOL, "u": 100.0}


def _fresh(claims):
    return make_result(
        "enclosure",
        parameters={k: p.nominal for k, p in parameters.PARAMETERS.items()},
        tolerances=TOL,
        resolution=None,
        box=BOX,
        claims=claims,
    )


def _y_enclosure():
    box = tolerance_box(overrides={**TOL, "u": 100.0}, inputs={})
    box = {k: (v if k in BOX else Interval(parameters.PARAMETERS[k].nominal)) for k, v in box.items()}
    return model.QUANTITIES["y"].func(box)


def test_hash_is_sha256_of_canonical_json_without_the_hash():
    r = _fresh([])
    body = {k: v for k, v in r.items() if k != "sha256"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)
    assert r["sha256"] == hashlib.sha256(text.encode()).hexdigest() == content_hash(r)
    for key in ("robustpiezo_version", "parameters", "tolerances", "resolution"):
        assert key in r


def test_interval_encoding_round_trip():
    for iv in (Interval(1.0, 2.0), Interval(-float("inf"), 3.0), Interval(0.1)):
        back = decode_interval(json.loads(json.dumps(encode_interval(iv))))
        assert bool(back.set_equal(iv))
    assert bool(decode_interval("0.1").contains(Fraction(1, 10).__float__()))
    with pytest.raises(ResultError, match="NaN"):
        encode_interval(float("nan"))


def test_write_is_atomic_and_load_verifies(tmp_path):
    path = tmp_path / "r.json"
    write_result(path, _fresh([]))
    assert load_result(path)["kind"] == "enclosure"
    assert [p.name for p in tmp_path.iterdir()] == ["r.json"]  # no temporary file left
    # a result that cannot be serialised leaves nothing behind
    bad = dict(_fresh([]))
    bad["payload"] = {"x": object()}
    with pytest.raises(ResultError, match="canonical JSON"):
        write_result(tmp_path / "s.json", bad)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_tampered_file_is_rejected(tmp_path):
    path = tmp_path / "r.json"
    write_result(path, _fresh([]))
    text = path.read_text().replace('"20e-3"', '"21e-3"')
    assert text != path.read_text()
    path.write_text(text)
    with pytest.raises(ResultError, match="hash mismatch"):
        load_result(path)


def test_verify_holds_for_a_true_claim():
    enc = _y_enclosure()
    claim = {"quantity": "y", "within": (float(enc.lo) * 0.999, float(enc.hi) * 1.001), "label": "y range"}
    rep = verify(_fresh([claim]))
    assert rep.hash_ok and rep.ok, rep.verdicts


def test_verify_needs_bisection_for_a_tight_claim():
    # The naive enclosure over-estimates (dependency problem); a claim at 0.5 % above the
    # true range is still provable by bisection. True range: y is monotone in each
    # coordinate here, so it is attained at corners: hull over the 8 corners (floats).
    import itertools

    vals = []
    for c in itertools.product(*[TOL[k] for k in ("hal", "s11a", "d31a")]):
        p = parameters.nominal(hal=c[0], s11a=c[1], d31a=c[2], u=100.0)
        vals.append(model.QUANTITIES["y"].func(p))
    lo, hi = min(vals), max(vals)
    enc = _y_enclosure()
    claim = {"quantity": "y", "within": (lo * 0.995, hi * 1.005)}
    # the naive enclosure alone does not prove it: bisection is what proves it
    assert not (float(enc.lo) >= lo * 0.995 and float(enc.hi) <= hi * 1.005), (enc, lo, hi)
    rep = verify(_fresh([claim]), max_evaluations=20000)
    assert rep.verdicts[0].status == "holds", rep.verdicts[0]


def test_verify_refutes_a_false_claim():
    # at the nominal corner y(hal=150um, nominal s11a, d31a, u=100) is inside the box;
    # a claim whose upper bound is below that value is false
    p = parameters.nominal(hal=150e-6, u=100.0)
    y0 = model.QUANTITIES["y"].func(p)
    claim = {"quantity": "y", "within": (0.0, y0 * 0.9)}
    rep = verify(_fresh([claim]))
    assert rep.verdicts[0].status == "refuted" and not rep.ok


def test_verify_flags_a_claim_narrower_than_the_tolerances():
    enc = _y_enclosure()
    claim = {"quantity": "y", "box": {"hal": (149e-6, 151e-6)}, "within": (float(enc.lo), float(enc.hi))}
    rep = verify(_fresh([claim]))
    assert not rep.ok and any("narrower" in p for p in rep.problems), rep.problems
    # the same claim about nominal parts, said so, is a valid statement (and holds)
    rep = verify(_fresh([{**claim, "parts": "nominal"}]))
    assert rep.ok, (rep.problems, rep.verdicts)


def test_verify_unknown_quantity_is_unproved():
    rep = verify(_fresh([{"quantity": "nope", "within": (0, 1)}]))
    assert rep.verdicts[0].status == "unproved"


def _cli(*argv):
    r = subprocess.run([sys.executable, "-m", "robustpiezo.cli", *argv], capture_output=True, text=True, check=False)
    return r.returncode, r.stdout, r.stderr


def test_cli_verify_fresh_and_tampered(tmp_path):
    assert "verify" in cli.COMMANDS
    enc = _y_enclosure()
    path = tmp_path / "r.json"
    write_result(path, _fresh([{"quantity": "y", "within": (float(enc.lo) * 0.999, float(enc.hi) * 1.001)}]))
    status, out, err = _cli("verify", str(path))
    assert status == 0 and "VERIFIED" in out and "NOT VERIFIED" not in out, out + err
    # tamper: narrow the claimed range (a too-good result), keep the old hash
    data = json.loads(path.read_text())
    data["claims"][0]["within"][1] = float(enc.lo) * 1.0001
    path.write_text(json.dumps(data))
    status, out, err = _cli("verify", str(path))
    assert status == 1 and "MISMATCH" in out and "REFUTED" in out and "Traceback" not in err, out + err
    # tamper and recompute the hash: the claim itself is still refuted
    data["sha256"] = content_hash(data)
    path.write_text(json.dumps(data))
    status, out, _ = _cli("verify", str(path))
    assert status == 1 and "content hash: ok" in out and "REFUTED" in out


def test_results_written_with_os_replace(monkeypatch, tmp_path):
    calls = []
    real = os.replace
    monkeypatch.setattr(os, "replace", lambda a, b: (calls.append((a, b)), real(a, b)))
    write_result(tmp_path / "r.json", _fresh([]))
    assert calls and str(calls[0][1]).endswith("r.json") and os.path.dirname(calls[0][0]) == str(tmp_path)


@pytest.mark.filterwarnings("ignore::robustpiezo.errors.DepolarizationWarning")
def test_paving_result_verifies_and_a_tampered_inside_box_is_refuted(tmp_path):
    """Every inside box of a real paving is re-proved; a forged one is refuted."""
    import dataclasses

    from robustpiezo import design, results

    spec = design.load()
    coarse = tuple(dataclasses.replace(v, eps=v.eps * 20) for v in spec.variables)
    spec = dataclasses.replace(spec, variables=coarse)
    pv = design.solve(spec)
    result = design.paving_result(spec, pv)
    # per requirement: one claim over every inside box, one over every nominal-inside box,
    # one over the outside boxes it proves violated at a point
    assert len(result["claims"]) == 3 * len(spec.requirements) and len(pv.inside) > 0
    kinds = {c["rows"]["payload"] for c in result["claims"]}
    assert kinds == {"inside", "nominal_inside"} | {f"outside_proof_{i}" for i in range(len(spec.requirements))}
    path = results.write_result(tmp_path / "paving.json", result)
    report = results.verify(results.load_result(path))
    assert report.ok, report.counts()
    forged = dict(result)
    claim = dict(result["claims"][0])
    claim["within"] = [1.0, "inf"]  # |y| >= 1 m: false everywhere
    forged["claims"] = [claim]
    forged = results.make_result(
        "paving",
        parameters=forged["parameters"],
        tolerances=forged["tolerances"],
        box=forged["box"],
        claims=forged["claims"],
        payload=forged["payload"],
    )
    report = results.verify(forged)
    assert report.counts()["refuted"] == 1 and not report.ok
    assert report.problems  # and the payload's claims are no longer covered


# ------------------------------------------------------------------ adversarial reads (session 7)
def test_load_result_refuses_special_files_from_their_stat(tmp_path, monkeypatch):
    # a fifo's open waits for a writer and /dev/zero's read never ends: `verify` hung on
    # both; they are refused from their stat, never opened
    from guards import never_opened

    fifo = tmp_path / "r.json"
    os.mkfifo(fifo)
    opened = never_opened(monkeypatch, "/dev/zero", fifo)
    for path in (fifo, "/dev/zero"):
        with pytest.raises(ResultError, match="not a regular file"):
            load_result(path)
    assert opened == []
    with pytest.raises(ResultError, match="directory"):
        load_result(tmp_path)


@pytest.mark.parametrize(
    ("literal", "word"),
    [("1e400", "overflows"), ("-1e400", "overflows"), ("1e-400", "underflows"), ("-2.5e-999", "underflows")],
)
def test_load_result_refuses_number_literals_no_float_holds(tmp_path, literal, word):
    # json.loads reads 1e400 as inf and 1e-400 as 0.0: a claim "q <= -1e-400" would be
    # checked as "q <= 0"; such a literal is refused, naming it
    enc = _y_enclosure()
    path = tmp_path / "r.json"
    write_result(path, _fresh([{"quantity": "y", "within": (float(enc.lo) * 0.999, float(enc.hi) * 1.001)}]))
    text = path.read_text()
    data = json.loads(text)
    hi = json.dumps(data["claims"][0]["within"][1])
    assert text.count(hi) == 1
    path.write_text(text.replace(hi, literal))
    with pytest.raises(ResultError, match=word) as err:
        load_result(path, check_hash=False)
    assert literal in str(err.value) and 'key "within"' in str(err.value)
    # the smallest subnormal and the largest float are numbers a float holds
    for fine in ("5e-324", "1.7976931348623157e308", "0.0", "-0e5"):
        path.write_text(text.replace(hi, fine))
        assert load_result(path, check_hash=False)["claims"][0]["within"][1] == float(fine)


def test_load_result_refuses_duplicate_keys(tmp_path):
    # JSON readers differ on a repeated key (this one kept the last): a claim read one
    # way by a person and another way by verify is refused, naming the key
    enc = _y_enclosure()
    path = tmp_path / "r.json"
    write_result(path, _fresh([{"quantity": "y", "within": (float(enc.lo) * 0.999, float(enc.hi) * 1.001)}]))
    text = path.read_text()
    forged = text.replace('"quantity": "y"', '"quantity": "f_r", "quantity": "y"', 1)
    assert forged != text
    path.write_text(forged)
    with pytest.raises(ResultError, match="quantity") as err:
        load_result(path, check_hash=False)
    assert "twice" in str(err.value)


@pytest.mark.parametrize("value", ["0", "-1"])
def test_verify_max_bytes_not_positive_is_refused_naming_it(tmp_path, capsys, value):
    # --max-bytes -1 refused every file as "N bytes, more than the -1 a result may have"
    enc = _y_enclosure()
    claim = {"quantity": "y", "within": (float(enc.lo) * 0.99, float(enc.hi) * 1.01)}
    path = write_result(tmp_path / "r.json", _fresh([claim]))
    assert cli.main(["verify", str(path), "--max-bytes", value]) == 2
    out = capsys.readouterr()
    assert not out.out and f"--max-bytes = {value} bytes: must be > 0" in out.err, out


def test_a_paving_relabelled_enclosure_is_rejected():
    """A paving result relabelled kind "enclosure", its inside boxes forged and its claims
    dropped, verified (its payload was merely "informative"): a field no claim reads and
    a result with no claim are refused."""
    import dataclasses

    from helpers import rehashed

    from robustpiezo import design, results

    spec = design.load()
    coarse = tuple(dataclasses.replace(v, eps=v.eps * 20) for v in spec.variables)
    spec = dataclasses.replace(spec, variables=coarse)
    pv = design.solve(spec)
    result = design.paving_result(spec, pv)
    forged = dict(result, kind="enclosure")
    forged["payload"] = dict(result["payload"], inside=result["payload"]["inside"] + result["payload"]["outside"][:1])
    for claims in ([], result["claims"][:1]):
        report = results.verify(rehashed(dict(forged, claims=claims)))
        assert not report.ok, report.problems
    report = results.verify(rehashed(dict(forged, claims=[])))
    assert any("no claim" in p for p in report.problems) and any("payload.counts" in p for p in report.problems)
    # an enclosure result whose payload holds only its claims' rows still verifies
    enc = _y_enclosure()
    ok = _fresh([{"quantity": "y", "within": (float(enc.lo) * 0.99, float(enc.hi) * 1.01)}])
    assert results.verify(ok).ok
    extra = make_result(
        "enclosure",
        **{k: ok[k] for k in ("parameters", "tolerances", "resolution", "box", "claims")},
        payload={"note": 1},
    )
    assert any("payload.note" in p for p in results.verify(extra).problems)
