"""A short fixed run of the entry-point fuzzer (tests/fuzz_entry_points.py; the long run is by hand)."""

from __future__ import annotations

import itertools

import fuzz_entry_points as fuzz

#: The suite's run: the first CASES cases of seed 12's stream over KINDS (the same cases on
#: every machine; about 20-30 s here, each case a subprocess, plus a few seconds once per
#: source version for the real result the verify cases corrupt). ``verify-dynamics`` is
#: left out: verify re-proves a whole dynamics result (35-50 s a case); the long run by
#: hand includes it.
CASES = 21
KINDS = "spec,observer,calibration,dynamics,cli,verify,levers"


def test_fuzz_entry_points_finds_nothing_in_a_short_run(capsys):
    # hostile specs, configs, calibration and dynamics files, arguments, result files and
    # output paths, each in its own subprocess: no traceback, hang, accepted bad value,
    # damaged output or leftover process. By hand a refusal has 8 s; in the suite (a loaded
    # machine) the limit is a hang guard only, 120 s: a refusal that starts the work is
    # caught by the in-process tests of tests/test_bad_input_entry.py, which forbid the work
    status = fuzz.main(["--cases", str(CASES), "--seed", "12", "--kinds", KINDS, "--refuse-seconds", "120"])
    out = capsys.readouterr().out
    assert f"runs {CASES}" in out
    assert status == 0, out


def test_the_case_stream_is_fixed_by_its_seed():
    # the same seed gives the same cases (what makes a case count mean the same on every
    # machine); another seed gives others; every entry point is drawn in a long enough stream
    def first(seed, n=60):
        return [(c.kind, c.argv, c.files, c.note) for c in itertools.islice(fuzz.case_stream(seed), n)]

    assert first(12) == first(12)
    assert first(12) != first(13)
    kinds = {k for k, *_ in first(12, 300)}
    every = {"spec", "observer", "calibration", "dynamics", "verify", "verify-calibrated", "scheduler", "levers"}
    assert every <= kinds


def test_fuzzer_flags_a_bad_outcome():
    # the checker itself can fail: a valid run declared "must refuse" is reported as accepted
    case = fuzz.Case(["demo"], must_refuse=True, kind="self-check")
    assert any(f.startswith("accepted") for f in fuzz.run_case(case))
    # and a clean refusal is not reported
    assert fuzz.run_case(fuzz.Case(["design", "--workers", "x"], kind="self-check")) == []
