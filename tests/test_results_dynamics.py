"""``robustpiezo verify`` on dynamics results: every cell of every tube is re-proved, and
forgeries (built with the documented hash, as a forger would) are refuted or rejected.

The result is written by the real writer (:func:`robustpiezo.dynamics.result`) for a
small grid (12 step cells over one period, 10 Bode cells over one decade around f_r),
without the full-box refinement to keep the fixture short.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
from helpers import rehashed, tiny_dynamics_result

from robustpiezo import dynamics, model, results
from robustpiezo.intervals import Interval


@pytest.fixture(scope="module")
def dyn_result():
    return tiny_dynamics_result(time_cells=12, frequency_cells=10)


_rehashed = rehashed  # tests/helpers.py


def _forged(r, edit):
    """``edit`` the payload, derive the claims again from it (as the writer does), re-hash."""
    r = copy.deepcopy(r)
    edit(r["payload"])
    r["claims"] = dynamics.dynamics_claims(r["payload"])
    return _rehashed(r)


def test_a_real_dynamics_result_verifies_and_every_cell_is_claimed(dyn_result):
    report = results.verify(dyn_result)
    assert report.ok, (report.problems, [v for v in report.verdicts if v.status != "holds"])
    tubes = dyn_result["payload"]["tubes"]
    rows = {c["rows"]["payload"]: c for c in dyn_result["claims"] if "rows" in c}
    for name, tube in tubes.items():
        claim = rows[f"tubes.{name}.cells"]
        assert claim["rows"]["within"] == f"tubes.{name}.outer"
        assert len(tube["cells"]) == len(tube["outer"]) > 0
    verdicts = {v.index: v for v in report.verdicts}
    for i, c in enumerate(dyn_result["claims"]):
        if "rows" in c:
            assert f"all {len(tubes[c['quantity']]['cells'])} cells" in verdicts[i].detail
    # the given enclosures are claims of their own, and the modal table is covered
    quantities = {c["quantity"] for c in dyn_result["claims"] if "rows" not in c}
    assert set(dynamics.GIVEN) | {n for n, _ in dynamics.MODAL_TABLE} <= quantities


def _loosest(r, name):
    t = r["payload"]["tubes"][name]
    widths = [(o[1] - o[0]) - (i[1] - i[0]) for o, i in zip(t["outer"], t["inner"], strict=True)]
    return int(np.argmax(widths))


@pytest.mark.parametrize("name", ["y_step", "G_db", "G_phase"])
def test_one_cell_narrowed_below_its_attained_value_is_refuted(dyn_result, name):
    k = _loosest(dyn_result, name)

    def edit(p):
        cell = p["tubes"][name]
        lo, hi = cell["inner"][k]
        mid = 0.5 * lo + 0.5 * hi
        cell["outer"][k] = [mid, mid]  # inside the attained range: false
        cell["inner"][k] = [mid, mid]  # (kept consistent, so that only the claim can fail)

    report = results.verify(_forged(dyn_result, edit))
    assert not report.ok and not report.problems
    bad = [v for v in report.verdicts if v.status != "holds"]
    assert [v.quantity for v in bad] == [name]
    assert bad[0].status == "refuted" and f"cell {k} of payload.tubes.{name}.cells" in bad[0].detail


def test_one_cell_narrowed_to_its_attained_range_is_not_verified(dyn_result):
    k = _loosest(dyn_result, "y_step")

    def edit(p):
        cell = p["tubes"]["y_step"]
        cell["outer"][k] = list(cell["inner"][k])

    report = results.verify(_forged(dyn_result, edit))
    assert not report.ok
    (bad,) = [v for v in report.verdicts if v.status != "holds"]
    assert bad.quantity == "y_step" and bad.status in ("refuted", "unproved")


def test_payload_edit_without_new_claims_is_checked_against_the_payload(dyn_result):
    # the tube claim reads each cell's target from the payload: editing the payload alone
    # (claims unchanged, hash recomputed) changes what is proved
    r = copy.deepcopy(dyn_result)
    k = _loosest(r, "G_db")
    lo, hi = r["payload"]["tubes"]["G_db"]["inner"][k]
    r["payload"]["tubes"]["G_db"]["outer"][k] = [lo + 0.25 * (hi - lo), hi]
    report = results.verify(_rehashed(r))
    assert not report.ok


def test_a_narrowed_given_enclosure_is_refuted_and_the_tubes_are_not_proved(dyn_result):
    def edit(p):
        lo, hi = p["given"]["omega_r"]
        p["given"]["omega_r"] = [lo + 0.25 * (hi - lo), hi]

    report = results.verify(_forged(dyn_result, edit))
    assert not report.ok
    status = {v.label: v.status for v in report.verdicts}
    assert status["omega_r over the box (given to the tube claims)"] == "refuted"
    for v in report.verdicts:
        if v.quantity in model.MODAL_FORMS:
            assert v.status != "holds", v  # they lean on the false omega_r enclosure


@pytest.mark.parametrize(
    ("what", "edit"),
    [
        ("a tube claim dropped", lambda r: r["claims"].pop()),
        (
            "the given claims dropped",
            lambda r: r["claims"].__setitem__(slice(None), r["claims"][:7] + r["claims"][11:]),
        ),
        ("no claims", lambda r: r["claims"].clear()),
        ("a cell dropped", lambda r: [r["payload"]["tubes"]["y_step"][k].pop() for k in ("cells", "outer", "inner")]),
        (
            "cells with a gap",
            lambda r: r["payload"]["tubes"]["G_db"]["cells"][3].__setitem__(
                0, 1.0 + r["payload"]["tubes"]["G_db"]["cells"][3][0]
            ),
        ),
        ("uncertain list edited", lambda r: r["payload"]["uncertain"].pop()),
        ("tolerances dropped", lambda r: r["tolerances"].clear()),
        (
            "an attained range outside the guarantee",
            lambda r: r["payload"]["modal"]["K"].__setitem__("inner", [0.0, 1.0]),
        ),
    ],
)
def test_uncovered_or_inconsistent_payloads_are_rejected(dyn_result, what, edit):
    r = copy.deepcopy(dyn_result)
    edit(r)
    report = results.verify(_rehashed(r))
    assert report.problems, what
    assert not report.ok


def test_prove_sides_encloses_a_known_range_and_nothing_tighter():
    # f(x, y) = x (1 - x) + y on rows of boxes: the exact range on [0, 1] x [0, c] is [0, 1/4 + c]
    def f(p):
        return p["x"] * (1 - p["x"]) + p["y"]

    c = np.array([0.0, 0.5, 2.0])
    lo = np.column_stack([np.zeros(3), np.zeros(3)])
    hi = np.column_stack([np.ones(3), c])
    todo = np.ones((3, 2), dtype=bool)
    exact_hi = 0.25 + c
    # the minimum 0 sits at vertices (monotone faces: exact); the maximum at the interior
    # point x = 1/2, where the centred form closes in quadratically: any margin is provable
    proved, _ = results.prove_sides(f, {}, ["x", "y"], lo, hi, np.zeros(3), exact_hi + 1e-9, todo)
    assert proved.all()
    tight = np.nextafter(exact_hi, -np.inf)  # below the true maximum: must never be proved
    proved, _ = results.prove_sides(f, {}, ["x", "y"], lo, hi, np.zeros(3), tight, todo)
    assert proved[:, 0].all() and not proved[:, 1].any()
    proved, _ = results.prove_sides(f, {}, ["x", "y"], lo, hi, np.full(3, 1e-300), exact_hi, todo)
    assert not proved[:, 0].any()  # f = 0 at x = 0, y = 0


def test_a_given_enclosure_may_not_come_with_a_changed_modal_box(dyn_result):
    r = copy.deepcopy(dyn_result)
    tube = next(c for c in r["claims"] if c.get("rows", {}).get("payload") == "tubes.y_step.cells")
    tube["box"]["L"] = [0.0199, 0.0201]  # K and omega_r read L: the given enclosures do not hold there
    report = results.verify(_rehashed(r))
    assert not report.ok
    assert any(v.status == "invalid" and "may only set" in v.detail for v in report.verdicts)


def test_cli_writes_a_dynamics_result_that_verify_accepts_cell_by_cell(tmp_path, dyn_result, capsys):
    from robustpiezo import cli

    path = tmp_path / "dyn.json"
    results.write_result(path, dyn_result)
    capsys.readouterr()
    assert cli.main(["verify", str(path)]) == 0
    out = capsys.readouterr().out
    assert "VERIFIED" in out and "the outer bound of every cell" in out
    assert "informative, not re-proved: attained (inner) ranges" in out
    assert isinstance(results.decode_interval(dyn_result["payload"]["given"]["K"]), Interval)


def _tube_claim(r, name="y_step"):
    return next(c for c in r["claims"] if c.get("rows", {}).get("payload") == f"tubes.{name}.cells")


MALFORMED = {
    "given-unknown": (lambda r: _tube_claim(r).__setitem__("given", {"X": [0, 1]}), "given: unknown enclosure"),
    "given-list": (lambda r: _tube_claim(r).__setitem__("given", [1, 2]), ".given = [1, 2]"),
    "given-string-bound": (lambda r: _tube_claim(r)["given"].__setitem__("K", ["a", "b"]), "given.K[0]"),
    "rows-within-int": (lambda r: _tube_claim(r)["rows"].__setitem__("within", 5), ".rows = "),
    "rows-within-missing": (
        lambda r: _tube_claim(r)["rows"].__setitem__("within", "tubes.nope.outer"),
        "no payload field",
    ),
    "cells-not-pairs": (
        lambda r: r["payload"]["tubes"]["y_step"].__setitem__("outer", [[1, 2, 3]]),
        "payload.tubes.y_step.outer",
    ),
    "tubes-missing": (lambda r: r["payload"].pop("tubes"), "no payload field 'tubes.y_step.cells'"),
}


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_dynamics_results_exit_2_naming_the_field(case, dyn_result, tmp_path, capsys, monkeypatch):
    from guards import forbid_proofs

    from robustpiezo import cli

    edit, fragment = MALFORMED[case]
    r = copy.deepcopy(dyn_result)
    edit(r)
    path = tmp_path / "bad.json"
    results.write_result(path, r)
    capsys.readouterr()
    proofs = forbid_proofs(monkeypatch)  # refused before any claim is proved
    status = cli.main(["verify", str(path)])
    err = capsys.readouterr().err
    assert status == 2 and err.count("\n") == 1 and fragment in err and str(path) in err, err
    assert proofs == []
