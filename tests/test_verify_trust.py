"""``robustpiezo verify``: the leftovers of the session-5 forgery review (issue 11).

Each test forges with the project's own writers and re-hashes (the hash is documented),
or crafts a hostile side file; each failed before its fix:

* the dynamics settings are checked against enclosures verify derives from the declared
  box itself, never against a ``given`` enclosure the file widened;
* ``--max-evaluations`` bounds every stage of a claim's proof, the enclosure engine's
  included (counted evaluations, not wall time);
* a tolerance front's requirement may not narrow a declared tolerance, and an empty
  front is not a complete result;
* a format-1 UNPROVED verdict says what was done;
* a side file whose arrays declare more than the memory budget is refused before any
  allocation (peak RSS measured in a subprocess).
"""

from __future__ import annotations

import copy
import hashlib
import io
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from robustpiezo import results
from robustpiezo.paving import storage

ROOT = Path(__file__).resolve().parents[1]


# ------------------------------------------------------------------ side-file memory
def _zero_bomb(path: Path, shape: tuple[int, int, int]) -> dict:
    """A side file whose ``inside`` member really holds ``shape`` zeros (deflated at level 9:
    about 1/1000 of its size), written and hashed piece by piece; its envelope reference."""
    nbytes = 8 * shape[0] * shape[1] * shape[2]
    digest = hashlib.sha256()
    piece = bytes(1 << 22)
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=9) as zf:
        zf.writestr("robustpiezo.json", json.dumps({"format": storage.SIDE_FORMAT, "format_version": 1}))
        with zf.open("inside.npy", "w", force_zip64=True) as member:
            header = io.BytesIO()
            np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": shape})
            member.write(header.getvalue())
            for start in range(0, nbytes, len(piece)):
                chunk = piece[: min(len(piece), nbytes - start)]
                member.write(chunk)
                digest.update(chunk)
    return {"side_file": path.name, "shape": list(shape), "dtype": "float64", "sha256": digest.hexdigest()}


_CHILD = """
import json, resource, sys, tracemalloc
from robustpiezo import inputs
from robustpiezo.paving import storage
inputs.MEMORY_BUDGET_BYTES = int(sys.argv[1])
result = {"payload": {"inside": json.loads(sys.argv[2])}}
with open("/proc/self/clear_refs", "w") as fh:  # the peak so far (imports) reset to the RSS now
    fh.write("5")
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
tracemalloc.start()
try:
    side = storage.read_side_file(result, sys.argv[3])
    outcome = "read %d bytes" % side.arrays["inside"].nbytes
except storage.SideFileError as exc:
    outcome = "refused: %s" % exc
allocated = tracemalloc.get_traced_memory()[1]
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"grew": (after - before) * 1024, "allocated": allocated, "outcome": outcome}))
"""


def _read_in_child(budget: int, ref: dict, json_path: Path) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", _CHILD, str(budget), json.dumps(ref), str(json_path)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        timeout=120,
        check=True,
    )
    return json.loads(out.stdout)


@pytest.mark.skipif(not Path("/proc/self/clear_refs").exists(), reason="needs Linux's peak-RSS reset")
def test_side_file_bomb_beyond_the_memory_budget_is_refused_before_allocating(tmp_path):
    # 64 MB of zeros in a ~65 kB file: a genuine deflate bomb (its data are exactly what
    # the envelope declares, digest included), 1000 times its size
    shape = (1 << 21, 2, 2)
    ref = _zero_bomb(tmp_path / "r.boxes.npz", shape)
    assert (tmp_path / "r.boxes.npz").stat().st_size < 2**20
    refused = _read_in_child(16 * 2**20, ref, tmp_path / "r.json")
    assert refused["outcome"].startswith("refused"), refused
    for fragment in ("'inside'", str(2**26), str(16 * 2**20), "memory budget"):
        assert fragment in refused["outcome"], refused
    assert refused["grew"] < 16 * 2**20 and refused["allocated"] < 2**20, refused  # peak RSS, Python heap
    # the control: within the budget the same file is read: one buffer of the declared
    # 64 MB is allocated (the heap's peak; the peak RSS does not always show all of it
    # resident on this machine), no decompressed copy beside it
    read = _read_in_child(2**31, ref, tmp_path / "r.json")
    assert read["outcome"] == f"read {2**26} bytes", read
    assert 2**26 <= read["allocated"] < 2**26 + 16 * 2**20, read
    assert read["grew"] < 2**26 + 48 * 2**20, read


# ------------------------------------------------------------------ evaluation budgets
def _rows(p) -> int:
    """How many boxes or points one call of a model function evaluates (the batch size of
    its widest input), counted from outside the engine."""
    n = 1
    for v in p.values():
        x = getattr(v, "value", v)  # an automatic-differentiation number: its value
        x = getattr(x, "lo", x)  # an interval: its lower ends
        n = max(n, int(np.size(x)))
    return n


class _Counting:
    """A model quantity that counts the rows it is evaluated on."""

    def __init__(self, name: str) -> None:
        from robustpiezo import model

        self.q = model.QUANTITIES[name]
        self.unit = self.q.unit
        self.rows = 0

    def __call__(self, p):
        self.rows += _rows(p)
        return self.q.func(p)


def test_bound_many_never_evaluates_beyond_max_evaluations():
    from robustpiezo.bounds import bound_many
    from robustpiezo.uncertainty import ToleranceSet

    box = {**ToleranceSet.defaults().to_box(), "u": results.decode_interval([100, 100])}
    free = _Counting("y")
    e_free = bound_many(free, [box], ratio_goal=1.0)[0]  # the engine's own 400 iterations
    assert free.rows == e_free.evaluations > 500  # what the unbudgeted engine costs here
    for budget in (1, 7, 60, 500):
        f = _Counting("y")
        e = bound_many(f, [box], ratio_goal=1.0, max_evaluations=budget)[0]
        assert f.rows <= budget and e.evaluations == f.rows, (budget, f.rows, e.evaluations)
        # still guaranteed: it encloses the unbudgeted engine's attained range
        assert e.outer.lo <= e_free.inner.lo and e_free.inner.hi <= e.outer.hi
    with pytest.raises(ValueError, match="max_evaluations = 0"):
        bound_many(free, [box], max_evaluations=0)


def _tight_y_result(rows: int = 0):
    """An enclosure result over the default tolerance box (15 parameters): ``y`` within
    the engine's own guaranteed enclosure (true, hard to re-prove in a few evaluations);
    with ``rows``, one claim over that many payload boxes of ``hs`` instead."""
    from robustpiezo import parameters
    from robustpiezo.bounds import bound
    from robustpiezo.model import QUANTITIES
    from robustpiezo.uncertainty import ToleranceSet

    ts = ToleranceSet.defaults()
    tol = {k: (ts[k].lo, ts[k].hi) for k in ts.uncertain_names()}
    box = {**ts.to_box(), "u": results.decode_interval([100, 100])}
    enc = bound(QUANTITIES["y"].func, box)
    claim = {"label": "y", "quantity": "y", "within": [float(enc.outer.lo), float(enc.outer.hi)]}
    payload = {}
    if rows:
        hs = [float(ts["hs"].lo), float(ts["hs"].hi)]
        payload = {"boxes": [[hs]] * rows}
        claim["rows"] = {"payload": "boxes", "columns": ["hs"]}
    return results.make_result(
        "enclosure",
        parameters={k: p.nominal for k, p in parameters.PARAMETERS.items() if k not in tol},
        tolerances=tol,
        box={"u": 100},
        claims=[claim],
        payload=payload,
    )


def _counted_verify(monkeypatch, result, budget):
    counters = []
    real = results.claim_function

    def counting(*args, **kwargs):
        func = real(*args, **kwargs)
        box = {"n": 0}
        counters.append(box)

        def wrapped(p):
            box["n"] += _rows(p)
            return func(p)

        wrapped.unit = getattr(func, "unit", "")
        return wrapped

    monkeypatch.setattr(results, "claim_function", counting)
    report = results.verify(result, max_evaluations=budget)
    return report, sum(c["n"] for c in counters)


@pytest.mark.parametrize("budget", [8, 64, 300])
def test_verify_max_evaluations_bounds_every_stage_of_a_claim(monkeypatch, budget):
    # the enclosure engine's first stage used to run its own 400 iterations whatever the
    # flag (about 700 evaluations of y here, at any --max-evaluations)
    report, rows = _counted_verify(monkeypatch, _tight_y_result(), budget)
    assert rows <= budget, rows
    (v,) = report.verdicts
    assert v.evaluations <= budget
    if v.status != "holds":
        assert v.status == "unproved" and ("exhausted" in v.detail or "reached" in v.detail), v.detail


def test_verify_max_evaluations_is_per_row_of_a_rows_claim(monkeypatch):
    report, rows = _counted_verify(monkeypatch, _tight_y_result(rows=3), 16)
    assert rows <= 3 * 16, rows
    assert report.verdicts[0].status == "unproved"


# ------------------------------------------------------------------ attained ends at witness points
@pytest.fixture(scope="module")
def obs_result(tmp_path_factory):
    from robustpiezo import cli

    d = tmp_path_factory.mktemp("obs")
    (d / "c.toml").write_text("[observer]\nT = 2\nhorizon_max = 40\nslabs = 4\n")
    path = d / "obs.json"
    # with the figure: the envelope (4 slabs) is computed for it and stored in the payload
    args = ["observer", "--config", str(d / "c.toml"), "--plot", str(d / "env.png"), "--json", str(path)]
    assert cli.main(args) == 0
    return results.load_result(path)


def _reclaimed(r):
    from robustpiezo.observer_error import observer_claims

    r["claims"] = observer_claims(r["parameters"], r["resolution"], r["payload"])
    r["sha256"] = results.content_hash(r)
    return r


def test_the_observer_s_attained_ends_are_claimed_at_their_witness_points(obs_result):
    report = results.verify(obs_result)
    assert report.ok, (report.problems, [v for v in report.verdicts if v.status != "holds"])
    witness = [c for c in obs_result["claims"] if c.get("parts") == "witness"]
    # the headline, the force bias, the leakage gap and every envelope slab: two ends each
    payload = obs_result["payload"]
    assert len(payload["envelope"]) == 4
    assert len(witness) == 2 * (len(payload["headline"]) + 2 + len(payload["envelope"]))
    # independently: the kernel at each stored argmin (argmax) point lies at or below the
    # attained lower end (at or above the upper end), and the point is in the declared box
    from robustpiezo.intervals import Interval

    env = results.parse_envelope(obs_result)
    for c in witness:
        claim = results.parse_claim(c)
        box = {**env.base_box, **claim.box}
        for k, (lo, hi) in env.tolerances.items():
            assert lo <= results.exact_value(c["box"][k][0], k) <= hi
        v = results.claim_function(claim.quantity, claim.abs, claim.tie, claim.args)(box)
        assert isinstance(v, Interval)
        assert float(claim.target.lo) <= float(v.lo) <= float(v.hi) <= float(claim.target.hi)


def test_witness_claims_are_proved_by_one_evaluation_at_their_point(obs_result):
    # each witness claim went through its own engine run (~60 ms of CPU each: 4000 of them
    # for the step and Bode cells would take minutes); one batched interval evaluation at
    # the points proves them, and what it cannot prove takes the usual path (below)
    report = results.verify(obs_result)
    witness = {c["label"] for c in obs_result["claims"] if c.get("parts") == "witness"}
    verdicts = [v for v in report.verdicts if v.label in witness]
    assert len(verdicts) == len(witness) > 20
    for v in verdicts:
        assert v.status == "holds" and v.evaluations == 1, v
        assert "proved at the witness point: the kernel's enclosure" in v.detail, v


def test_a_witness_claim_the_point_evaluation_cannot_prove_takes_the_usual_path(obs_result):
    # a true witness claim whose target the point's enclosure straddles (its end moved to
    # the middle of that enclosure): not proved by the evaluation, nor refuted by it; the
    # engine and bisection cannot decide a point either: unproved, never "holds"
    from robustpiezo.intervals import Interval

    r = copy.deepcopy(obs_result)
    claim = next(c for c in r["claims"] if c.get("parts") == "witness" and c["quantity"] == "yhat_error")
    parsed = results.parse_claim(claim)
    env = results.parse_envelope(r)
    v = results.claim_function(parsed.quantity, parsed.abs, parsed.tie, parsed.args)({**env.base_box, **parsed.box})
    assert isinstance(v, Interval) and float(v.lo) < float(v.hi)
    lo, hi = claim["within"]
    mid = 0.5 * float(v.lo) + 0.5 * float(v.hi)
    claim["within"] = [lo, mid] if lo == "-inf" else [mid, hi]
    r["sha256"] = results.content_hash(r)
    report = results.verify(r)
    (bad,) = [x for x in report.verdicts if x.label == claim["label"]]
    assert bad.status != "holds" and "proved at the witness point" not in bad.detail, bad


def test_an_attained_end_no_part_reaches_is_not_verified(obs_result):
    # y's attained lower end moved down to its guaranteed one (inside it: the payload is
    # consistent, and this was VERIFIED as "informative"); the witness point does not get there
    r = copy.deepcopy(obs_result)
    y = r["payload"]["headline"]["y"]
    y["inner"][0] = y["outer"][0]
    report = results.verify(_reclaimed(r))
    assert not report.ok
    (bad,) = [v for v in report.verdicts if v.status != "holds"]
    assert "attains its min end" in bad.label and bad.status in ("refuted", "unproved"), bad


@pytest.mark.parametrize("where", ["envelope", "force_bias_m", "leakage_gap_m"])
def test_an_attained_envelope_end_no_part_reaches_is_not_verified(obs_result, where):
    # attained ends of the envelope slabs, the force bias and the leakage gap were
    # "informative, not claimed": moved out to the guaranteed end, the result was VERIFIED
    r = copy.deepcopy(obs_result)
    entry = r["payload"]["envelope"][2] if where == "envelope" else r["payload"][where]
    entry["inner"][1] = entry["outer"][1]
    report = results.verify(_reclaimed(r))
    assert not report.ok
    (bad,) = [v for v in report.verdicts if v.status != "holds"]
    assert "attains its max end" in bad.label and bad.status in ("refuted", "unproved"), bad


def test_an_envelope_witness_outside_its_slab_is_refused(obs_result):
    # the slab's attained end must be reached at a t of that slab, not of another one
    r = copy.deepcopy(obs_result)
    slab = r["payload"]["envelope"][0]
    slab["argmax"]["t"] = r["payload"]["envelope"][3]["t"][1]
    with pytest.raises(results.ResultError, match=r"envelope\[0\]\.argmax\.t = .*outside the analysis box"):
        results.verify(_reclaimed_keep(r))
    # and a stored witness claim that drops it is a missing claim
    del slab["argmin"]
    r2 = copy.deepcopy(obs_result)
    del r2["payload"]["envelope"][1]["argmin"]
    r2["sha256"] = results.content_hash(r2)
    report = results.verify(r2)
    assert any("payload.envelope[1].argmin: no witness point" in p for p in report.problems), report.problems


def _reclaimed_keep(r):
    # the forged payload with the claims it had (observer_claims refuses the forged witness)
    r["sha256"] = results.content_hash(r)
    return r


def test_a_witness_point_outside_the_declared_box_is_invalid(obs_result):
    r = copy.deepcopy(obs_result)
    hi = results.exact_value(r["tolerances"]["hs"][1], "hs")
    r["payload"]["headline"]["f_r"]["argmax"]["hs"] = float(hi) * 1.1  # a thicker layer than any part
    report = results.verify(_reclaimed(r))
    bad = [v for v in report.verdicts if v.status != "holds"]
    assert [v.status for v in bad] == ["invalid"] and "not so for ['hs']" in bad[0].detail, bad


def test_a_witness_point_setting_a_fixed_parameter_is_rejected(obs_result):
    r = copy.deepcopy(obs_result)
    r["payload"]["headline"]["f_r"]["argmax"]["rho_a"] = 5000.0  # not a declared tolerance
    report = results.verify(_reclaimed(r))
    assert any("payload.headline.f_r.argmax sets ['rho_a']" in p for p in report.problems), report.problems


def test_a_witness_claim_in_an_enclosure_result_is_stated_as_one_part():
    # an enclosure result's claims are its whole statement: a thin-box witness claim
    # (narrower than the declared tolerances, which parts = "witness" allows) must not
    # read as a statement about every part
    r = _tight_y_result()
    ex = results.exact_value
    mid = {k: float((ex(a, k) + ex(b, k)) / 2) for k, (a, b) in r["tolerances"].items()}
    point = {k: [x, x] for k, x in mid.items()}  # one float inside each declared tolerance
    r["claims"] = [{**r["claims"][0], "box": point, "parts": "witness", "within": ["-inf", "inf"]}]
    r["sha256"] = results.content_hash(r)
    report = results.verify(r)
    assert report.ok, (report.problems, report.verdicts)
    assert any("is about one part of the declared box (a witness), not every part" in s for s in report.statement)
    # without the marker the same thin box is narrower than the declared tolerances
    del r["claims"][0]["parts"]
    r["sha256"] = results.content_hash(r)
    assert not results.verify(r).ok
