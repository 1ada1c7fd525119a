"""``robustpiezo verify`` on calibrated-observer results (``observer --calibration``):
the payload is covered by claims (error enclosure, calibrated s0 and g0, every slab of
the reset-period proof, the violation witness), and forgeries built with the documented
hash are refuted or rejected."""

from __future__ import annotations

import copy

import pytest
from helpers import rehashed

from robustpiezo import calibration, results

# cal_result: the session fixture of tests/conftest.py
_rehashed = rehashed  # tests/helpers.py


def _forged(r, edit):
    """``edit`` the result, derive the claims again from its payload (as the writer does), re-hash."""
    r = copy.deepcopy(r)
    edit(r)
    r["claims"] = calibration.calibrated_claims(r["resolution"], r["payload"])
    return _rehashed(r)


def test_a_real_calibrated_result_verifies_with_every_payload_number_claimed(cal_result):
    report = results.verify(cal_result)
    assert report.ok, (report.problems, [v for v in report.verdicts if v.status != "holds"])
    quantities = [c["quantity"] for c in cal_result["claims"]]
    assert {"yhat_error_calibrated", "cal_s0", "cal_g0"} <= set(quantities)
    slabs = cal_result["payload"]["reset_period"]["proof_slabs_s"]
    assert slabs and slabs[0][0] == 0.0
    assert slabs[-1][1] == cal_result["payload"]["reset_period"]["T_star_guaranteed_s"]
    # one claim per proof slab, and the witness of the upper bound when there is one
    assert sum("reset period proof" in c["label"] for c in cal_result["claims"]) == len(slabs)
    upper = cal_result["payload"]["reset_period"]["T_star_upper_s"]
    assert any("outside" in c for c in cal_result["claims"]) == (upper is not None)


@pytest.mark.parametrize("key", ["s0", "g0"])
def test_a_narrowed_calibrated_value_is_refuted(cal_result, key):
    def edit(r):
        e = r["payload"]["calibrated"][key]
        lo, hi = e["inner"]
        e["outer"] = [0.5 * lo + 0.5 * hi, 0.5 * lo + 0.5 * hi]  # inside the attained range: false

    report = results.verify(_forged(cal_result, edit))
    bad = [v for v in report.verdicts if v.status != "holds"]
    assert not report.ok and len(bad) == 1 and bad[0].status == "refuted", bad


def test_a_halved_error_enclosure_is_refuted(cal_result):
    def edit(r):
        lo, hi = r["payload"]["yhat_error_m"]["outer"]
        r["payload"]["yhat_error_m"]["outer"] = [lo / 2, hi / 2]

    report = results.verify(_forged(cal_result, edit))
    assert not report.ok
    assert any(v.status == "refuted" and v.quantity == "yhat_error_calibrated" for v in report.verdicts)


def test_a_longer_reset_period_is_rejected_or_refuted(cal_result):
    def edit(r):
        period = r["payload"]["reset_period"]
        t = period["T_star_guaranteed_s"]
        period["T_star_guaranteed_s"] = 3 * t + 1  # the payload alone: the slabs stop at t

    report = results.verify(_forged(cal_result, edit))
    assert not report.ok and any("proof slabs do not cover" in p for p in report.problems)

    def stretch(r):  # the last slab stretched to the claimed period: its claim must fail
        period = r["payload"]["reset_period"]
        new = 3 * period["T_star_guaranteed_s"] + 1
        period["proof_slabs_s"][-1][1] = new
        period["T_star_guaranteed_s"] = new
        if period["T_star_upper_s"] is not None:
            period["T_star_upper_s"] = max(period["T_star_upper_s"], new)
            period["witness"]["t"] = period["T_star_upper_s"]

    report = results.verify(_forged(cal_result, stretch))
    assert not report.ok


@pytest.mark.parametrize(
    ("what", "edit"),
    [
        ("a slab claim dropped", lambda r: r["claims"].pop(3)),
        ("the s0 claim dropped", lambda r: r["claims"].pop(1)),
        ("no claims", lambda r: r["claims"].clear()),
        ("y range narrowed in the box", lambda r: r["box"].__setitem__("y", [-1e-6, 1e-6])),
        ("F set in the box", lambda r: r["box"].__setitem__("F", [0.005, 0.005])),
        ("a fixed parameter changed", lambda r: r["box"].__setitem__("rail", [1.0, 1.0])),
        (
            "a calibration error bound narrowed",
            lambda r: (
                r["tolerances"].__setitem__("cal_ref_error", [0, 0]),
                r["box"].__setitem__("cal_ref_error", [0, 0]),
            ),
        ),
        ("a budget box edited", lambda r: r["payload"]["budget"][0].__setitem__("box", [0.0, 0.0])),
        ("spec edited in the payload", lambda r: r["payload"]["reset_period"].__setitem__("spec_m", 1.0)),
    ],
)
def test_uncovered_or_inconsistent_payloads_are_rejected(cal_result, what, edit):
    r = copy.deepcopy(cal_result)
    edit(r)
    report = results.verify(_rehashed(r))
    assert report.problems, what
    assert not report.ok


def test_the_attained_ends_are_claimed_at_their_witness_points(cal_result):
    # the error's and the calibrated values' attained ends were "informative, not claimed"
    witness = [c for c in cal_result["claims"] if c.get("parts") == "witness"]
    names = sorted({c["quantity"] for c in witness})
    assert names == sorted(["yhat_error_calibrated", *(f"cal_{k}" for k in cal_result["payload"]["calibrated"])])
    assert len(witness) == 2 * len(names)


@pytest.mark.parametrize("where", ["error", "g0"])
def test_an_attained_end_no_part_reaches_is_not_verified(cal_result, where):
    def edit(r):
        e = r["payload"]["yhat_error_m"] if where == "error" else r["payload"]["calibrated"][where]
        e["inner"][0] = e["outer"][0]  # still inside the guaranteed range: consistent, but no part gets there

    report = results.verify(_forged(cal_result, edit))
    assert not report.ok
    (bad,) = [v for v in report.verdicts if v.status != "holds"]
    assert "attains its min end" in bad.label and bad.status in ("refuted", "unproved"), bad


def test_witness_points_outside_the_analysis_box_or_setting_fixed_values_are_refused(cal_result):
    r = copy.deepcopy(cal_result)
    r["payload"]["yhat_error_m"]["argmax"]["t"] = 2.0  # T = 1 s
    with pytest.raises(results.ResultError, match=r"yhat_error_m\.argmax\.t = 2\.0: outside the analysis box"):
        results.verify(_rehashed(r))

    def fixed(r):
        r["payload"]["calibrated"]["s0"]["argmin"]["rail"] = 1.0  # not a declared tolerance

    report = results.verify(_forged(cal_result, fixed))
    assert any("payload.calibrated.s0.argmin sets ['rail']" in p for p in report.problems), report.problems

    r = copy.deepcopy(cal_result)
    del r["payload"]["calibrated"]["g0"]["argmax"]
    report = results.verify(_rehashed(r))
    assert any("payload.calibrated.g0.argmax: no witness point" in p for p in report.problems), report.problems
