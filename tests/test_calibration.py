"""robustpiezo.calibration: calibration data, the calibrated analysis, error budget, reset schedule, CLI.

Soundness is checked against the step-by-step procedure
(:func:`robustpiezo.physics.calibration.calibrated_error_direct`, not the closed form the
engine bounds) on Monte Carlo parts drawn from the exact tolerance intervals.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest

from robustpiezo.bounds import bound
from robustpiezo.calibration import (
    CalibratedAnalysis,
    Calibration,
    error_budget,
    reset_schedule,
    schedule_table,
)
from robustpiezo.errors import InputError
from robustpiezo.observer_error import ObserverAnalysis, ObserverSettings
from robustpiezo.physics import calibration as cal
from robustpiezo.physics import sensing
from robustpiezo.physics.stack import cantilever_from_parameters
from robustpiezo.uncertainty import ToleranceSet

UM = Fraction(1, 10**6)
SETTINGS = ObserverSettings(ymax=100 * UM, T=Fraction(1), spec=5 * UM, horizon_max=Fraction(200), t_tol=Fraction(1))


@pytest.fixture(scope="module")
def analysis() -> CalibratedAnalysis:
    return CalibratedAnalysis(settings=SETTINGS)


def _inward(lo: Fraction, hi: Fraction) -> tuple[float, float]:
    a, b = float(lo), float(hi)
    a = a if Fraction(a) >= lo else math.nextafter(a, math.inf)
    b = b if Fraction(b) <= hi else math.nextafter(b, -math.inf)
    return a, b


def sample(analysis: CalibratedAnalysis, n: int, seed: int) -> list[dict[str, float]]:
    """Parts drawn from the exact rational intervals (floats rounded inward), corners biased."""
    rng = np.random.default_rng(seed)
    out = []
    box = analysis.box()
    for _ in range(n):
        p = {}
        for k, u in analysis.tolerances.items():
            lo, hi = _inward(u.lo, u.hi)
            p[k] = float(rng.choice([lo, hi, rng.uniform(lo, hi)])) if lo < hi else u.nominal_float()
        for k in ("y", "t"):
            lo, hi = float(box[k].lo), float(box[k].hi)
            p[k] = float(rng.choice([lo, hi, rng.uniform(lo, hi)]))
        p["F"] = 0.0
        out.append(p)
    return out


# ------------------------------------------------------------------ data


def test_defaults_and_table_round_trip(tmp_path):
    c = Calibration()
    assert c.stroke == Fraction(100, 10**6) and c.shift_d31s == Fraction(2, 100)
    f = tmp_path / "cal.toml"
    f.write_text('[calibration]\nstroke = "50e-6"\nref_error = 0.05e-6\nshift_s11s = 0\n')
    d = Calibration.load(f)
    assert d.stroke == Fraction(50, 10**6) and d.ref_error == Fraction(5, 10**8) and d.shift_s11s == 0
    assert d.rest_noise == c.rest_noise  # unspecified fields keep their defaults
    assert Calibration.load("default") == c


@pytest.mark.parametrize(
    ("field", "value", "unit"),
    [
        ("stroke", 0, "m"),
        ("stroke", -1e-6, "m"),
        ("rest_time", 0, "s"),
        ("stroke_time", float("nan"), "s"),
        ("ref_error", -1e-9, "m"),
        ("stroke_noise", float("inf"), "V"),
        ("rest_noise", -1e-3, "V"),
        ("shift_d31s", -0.01, "dimensionless"),
        ("ref_error", 100e-6, "m"),  # as large as the stroke: the reference reading may be 0
    ],
)
def test_bad_calibration_values_are_refused_by_name_and_unit(field, value, unit):
    with pytest.raises(InputError) as exc:
        Calibration(**{field: value})
    msg = str(exc.value)
    assert f"calibration.{field}" in msg and unit in msg


def test_unknown_field_and_table_are_refused(tmp_path):
    with pytest.raises(InputError, match=r"calibration\.strokes"):
        Calibration.from_mapping({"strokes": 1e-4})
    f = tmp_path / "cal.toml"
    f.write_text("[calibrate]\nstroke = 1e-4\n")
    with pytest.raises(InputError, match="unknown table"):
        Calibration.load(f)


def test_tolerances_add_the_error_boxes_and_keep_the_part(analysis):
    ts = analysis.tolerances
    assert ts["cal_ref_error"].lo == -Fraction(1, 10**7) and ts["cal_ref_error"].hi == Fraction(1, 10**7)
    assert ts["cal_stroke"].is_exact and ts["obs_tau"].nominal == ts["Rp"].nominal * ts["Cp"].nominal
    for name in ("Rp", "d31s", "hal"):
        assert ts[name] == analysis.part_tolerances[name]


# ------------------------------------------------------------------ soundness


def test_monte_carlo_parts_stay_inside_the_bound(analysis):
    enc = analysis.error()
    values = [cal.calibrated_error_direct(p) for p in sample(analysis, 3000, seed=1)]
    assert min(values) >= float(enc.outer.lo) and max(values) <= float(enc.outer.hi)
    # and the bound is not vacuous: the sampled range reaches most of it
    assert max(values) - min(values) > 0.9 * (float(enc.outer.hi) - float(enc.outer.lo))


def test_calibration_beats_the_nominal_observer():
    # the nominal observer's gain is up to ~30 % wrong; calibration leaves the 2 % shifts
    nominal = ObserverAnalysis(settings=SETTINGS).error()
    calibrated = CalibratedAnalysis(settings=SETTINGS).error()
    assert float(calibrated.outer.hi) < 0.25 * float(nominal.inner.hi)


# ------------------------------------------------------------------ tau_p from a step

TAU_STEP = Calibration(tau_time=Fraction(100))


@pytest.fixture(scope="module")
def stepped() -> CalibratedAnalysis:
    return CalibratedAnalysis(settings=SETTINGS, calibration=TAU_STEP)


def test_tau_step_fields_and_their_box():
    off = Calibration().tolerances(ToleranceSet.defaults())
    assert off["cal_tau_time"].nominal == 0 and off["cal_tau_noise"].is_exact and off["cal_tau_noise"].nominal == 0
    on = TAU_STEP.tolerances(ToleranceSet.defaults())
    assert on["cal_tau_time"].nominal == 100 and on["cal_tau_noise"].hi == Fraction(1, 1000)
    assert "tau_time = 100 s" in TAU_STEP.describe() and "tau_noise = +- 1 mV" in TAU_STEP.describe()
    assert not any("tau_noise" in line for line in Calibration().describe())


def test_tau_step_bad_values_are_refused_by_name_and_unit():
    with pytest.raises(InputError, match=r"calibration\.tau_time.* s: must be >= 0"):
        Calibration(tau_time=-1)
    with pytest.raises(InputError, match=r"calibration\.tau_noise.* V: an error bound"):
        Calibration(tau_time=100, tau_noise=-1e-3)
    with pytest.raises(InputError, match=r"calibration\.tau_noise.*set tau_time > 0"):  # not silently ignored
        Calibration.from_mapping({"tau_noise": "1e-3"})


def test_monte_carlo_parts_with_the_tau_step_stay_inside_the_bound(stepped):
    enc = stepped.error()
    parts = sample(stepped, 1000, seed=5)
    values = [cal.calibrated_error_direct(p) for p in parts]
    assert min(values) >= float(enc.outer.lo) and max(values) <= float(enc.outer.hi)
    assert max(values) - min(values) > 0.9 * (float(enc.outer.hi) - float(enc.outer.lo))
    # the measured tau0 of each part lies in the printed enclosure, and tracks Rp Cp
    tau0 = stepped.calibrated_values()["tau0"].outer
    for p in parts[:300]:
        t0 = cal.calibrate(p).tau0
        assert float(tau0.lo) <= t0 <= float(tau0.hi)
        # by hand: h1 - h2 = (A D/tau)(1 + eta), |eta| <= (|n_tau| + |n_stroke| + |sigma| D) tau/(|A| D)
        tau, ts, d = p["Rp"] * p["Cp"], p["cal_stroke_time"], 100.0
        a = abs(sensing.dp_voltage(cantilever_from_parameters(p)) * p["cal_stroke"] / p["C"])
        sigma = abs(p["cal_rest_noise"]) / p["cal_rest_time"]
        eta = (abs(p["cal_tau_noise"]) + abs(p["cal_stroke_noise"]) + sigma * d) * tau / (a * d)
        eps = (sigma * ts + abs(p["cal_stroke_noise"])) / (a * (1 - ts / tau))
        assert abs((t0 - ts) / (tau - ts) - 1) <= (eps + eta) / (1 - eta) * (1 + 1e-9)


def test_tau_step_lengthens_the_guaranteed_reset_period(analysis, stepped):
    # without the step the observer's tau0 = Rp0 Cp0 is off by the Rp, Cp tolerances,
    # a gain error growing with t; measured, only the reading errors remain
    (plain, step) = reset_schedule([analysis, stepped])
    assert step.horizon.lo > 1.5 * plain.horizon.hi  # proved better, not just estimated


# ------------------------------------------------------------------ budget


def test_budget_shares_and_the_capacitor_that_cancels(analysis):
    b = error_budget(analysis)
    shares = {r.name: r.share for r in b.rows}
    assert sum(shares.values()) == pytest.approx(1.0, abs=1e-9)
    assert {"y", "shift_d31s", "shift_s11s", "cal_ref_error", "C"} <= set(shares)
    assert shares["shift_d31s"] > 0.1 and shares["shift_s11s"] > 0.1
    # the calibrated gain is dp/C measured through the same C: C cancels from the gain and
    # is left only in the reading errors' weight (volts against the output swing ~ 1/C);
    # the nominal observer divides by the nominal C0, so C counts in full there
    nominal = {r.name: r.share for r in error_budget(ObserverAnalysis(settings=SETTINGS)).rows}
    assert nominal["C"] > 0.01
    assert shares["C"] < 0.01 * nominal["C"]
    text = b.table()
    assert "calibrated observer" in text and "shift_d31s" in text


# ------------------------------------------------------------------ reset schedule


def test_reset_period_is_proved_and_its_witness_violates(analysis):
    (p5,) = reset_schedule([analysis])
    h = p5.horizon
    assert h.lo > 1.0 and h.proof  # the calibrated observer meets 5 um beyond 1 s
    box = analysis.box((Fraction(0), Fraction(h.lo)))
    enc = bound(analysis._error_first, box)
    assert float(enc.outer.hi) <= 5e-6 and float(enc.outer.lo) >= -5e-6
    if math.isfinite(h.hi):
        w = {**analysis.nominal, **h.witness, "F": 0.0}
        assert abs(cal.calibrated_error_direct(w)) > 5e-6
    p10 = reset_schedule([analysis], specs=["10e-6"])[0]
    assert p10.horizon.lo >= h.lo  # a looser spec cannot shorten the period
    text = schedule_table([p5, p10], SETTINGS.ymax)
    assert "calibrated" in text and ">= " in text


# ------------------------------------------------------------------ command line


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    root = Path(__file__).resolve().parents[1]
    return subprocess.run(
        [sys.executable, "-m", "robustpiezo.cli", *args], cwd=root, capture_output=True, text=True, check=False
    )


def test_cli_calibrated_default_and_verify(tmp_path):
    cfg = tmp_path / "obs.toml"
    cfg.write_text('[observer]\nymax = "100e-6"\nT = 1\nspec = "5e-6"\nhorizon_max = 100\nt_tol = 1\n')
    out, png = tmp_path / "cal.json", tmp_path / "cal.png"
    r = _cli("observer", "--config", str(cfg), "--calibration", "default", "--json", str(out), "--plot", str(png))
    assert r.returncode == 0, r.stderr
    assert "share of width" in r.stdout and "reset schedule" in r.stdout
    assert f"calibrated observer written to {png}" in r.stdout  # --plot is drawn, not ignored
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    data = json.loads(out.read_text())
    assert data["kind"] == "observer_error_calibrated"
    assert {c["quantity"] for c in data["claims"]} == {"yhat_error_calibrated", "cal_s0", "cal_g0"}
    v = _cli("verify", str(out))
    assert v.returncode == 0 and "VERIFIED" in v.stdout, v.stdout + v.stderr


def test_cli_bad_calibration_file_is_one_line_exit_2(tmp_path, capsys):
    from robustpiezo.cli import main

    f = tmp_path / "bad.toml"
    f.write_text("[calibration]\nstroke = 0\n")
    r = _cli("observer", "--calibration", str(f), "--no-plot")  # one run as a process: no traceback
    assert r.returncode == 2
    assert "calibration.stroke" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    # the other refusals in this process (the same main; a subprocess each cost ~2 s)
    assert main(["observer", "--calibration", str(tmp_path / "none.toml"), "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert "--calibration" in err and "none.toml" in err
    # an empty value is refused, not taken for "no calibration"; a device is not read
    for value, reason in (("", "empty path"), ("/dev/zero", "not a regular file"), (str(tmp_path), "directory")):
        assert main(["observer", "--calibration", value, "--no-plot"]) == 2
        err = capsys.readouterr().err
        assert "--calibration" in err and reason in err, (value, err)
        assert len(err.strip().splitlines()) == 1


def test_cli_calibrated_plot_is_checked_before_work_and_no_plot_writes_none(tmp_path, capsys):
    from robustpiezo.cli import main

    assert main(["observer", "--calibration", "default", "--plot", str(tmp_path / "e.xyz")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--plot" in err and len(err.splitlines()) == 1
    same = tmp_path / "x.png"
    assert main(["observer", "--calibration", "default", "--plot", str(same), "--json", str(same)]) == 2
    assert "--json" in capsys.readouterr().err and not same.exists()


def test_calibrated_envelope_plot_bands_enclose_the_slab_enclosures(analysis, tmp_path, monkeypatch):
    # what is drawn: each slab's guaranteed band rounded outward in µm, attained lines inward
    from robustpiezo import observer_error
    from robustpiezo.calibration import CalibratedEnvelope

    slabs = analysis.envelope(slabs=4)
    bands, lines = [], []
    import matplotlib.axes

    def fill_between(self, x, lo, hi, **kw):
        bands.append((lo, hi))

    def plot(self, x, y, *a, **kw):
        lines.append(y[0])

    monkeypatch.setattr(matplotlib.axes.Axes, "fill_between", fill_between)
    monkeypatch.setattr(matplotlib.axes.Axes, "plot", plot)
    horizon = analysis.horizon(max_rounds=1)
    observer_error.plot_envelope(
        CalibratedEnvelope(analysis.settings, slabs, horizon), tmp_path / "e.png", "calibrated"
    )
    assert len(bands) == 4
    for (lo, hi), (_, _, e) in zip(bands, slabs, strict=True):
        assert (
            Fraction(lo) <= Fraction(float(e.outer.lo)) * 10**6 and Fraction(hi) >= Fraction(float(e.outer.hi)) * 10**6
        )
    for k, (_, _, e) in enumerate(slabs):
        top, bottom = lines[2 * k], lines[2 * k + 1]
        assert (
            Fraction(top) <= Fraction(float(e.inner.hi)) * 10**6
            and Fraction(bottom) >= Fraction(float(e.inner.lo)) * 10**6
        )


def test_nominal_only_analyses_are_refused_not_silently_nominal(analysis):
    # force_bias and the headline table use the nominal observer's fixed values
    for method in (analysis.force_bias, analysis.report, analysis.headline):
        with pytest.raises(TypeError, match="nominal observer only"):
            method()


def test_bias_current_shift_widens_the_bound_and_monte_carlo_stays_inside():
    shifted = CalibratedAnalysis(settings=SETTINGS, calibration=Calibration(shift_ibias=Fraction(2, 10**13)))
    enc = shifted.error()
    assert shifted.tolerances["shift_ibias"].hi == Fraction(2, 10**13)
    values = [cal.calibrated_error_direct(p) for p in sample(shifted, 1000, seed=9)]
    assert min(values) >= float(enc.outer.lo) and max(values) <= float(enc.outer.hi)
    budget = {r.name: r.share for r in error_budget(shifted).rows}
    assert budget["shift_ibias"] > 0.05  # a lever the budget shows
    with pytest.raises(InputError, match=r"calibration\.shift_ibias.* A: an error bound"):
        Calibration(shift_ibias=-1e-13)


def test_design_spec_calibration_table_adds_the_calibration_box():
    from robustpiezo import design

    spec = {
        "variables": {"L": {"range": ["10e-3", "30e-3"], "eps": "1e-3"}},
        "constraints": [{"quantity": "yhat_error_calibrated", "abs": True, "at_most": "5e-6"}],
        "parameters": {"hal": {"nominal": "150e-6"}},
        "calibration": {"ref_error": "0.2e-6", "tau_time": "100"},
    }
    tol = design.from_mapping(spec, "q.toml").tolerances
    assert tol["cal_ref_error"].hi == Fraction(2, 10**7) and tol["cal_tau_time"].nominal == 100
    assert tol["obs_tau"].nominal == tol["Rp"].nominal * tol["Cp"].nominal
    assert design.from_mapping({**spec, "calibration": "default"}, "q.toml").tolerances["shift_d31s"].hi == Fraction(
        2, 100
    )
    with pytest.raises(ValueError, match=r"q\.toml: calibration\.strokes"):
        design.from_mapping({**spec, "calibration": {"strokes": 1}}, "q.toml")


def test_tau_step_example_is_the_defaults_plus_the_step():
    example = Path(__file__).resolve().parents[1] / "examples" / "calibration_tau_step.toml"
    assert Calibration.load(example) == Calibration(tau_time=Fraction(100))  # (tau_noise: 1 mV with the step)
    assert Calibration.load(example).tau_noise == Fraction(1, 1000) and Calibration().tau_noise == 0


# ------------------------------------------------------------------ forged calibrated results (session 7)
@pytest.mark.parametrize(
    ("edit", "fragment"),
    [
        # the budget's numbers are SI: a unit other than the input's would misread them
        (lambda r: r["payload"]["budget"][0].__setitem__("unit", "µm"), "payload.budget: the unit of"),
        (lambda r: r["payload"]["budget"][1].__setitem__("unit", "%"), "payload.budget: the unit of"),
        # the claims are proved at F = 0: the stored fixed value may not say 1 N
        (lambda r: r["parameters"].__setitem__("F", 1.0), "box.F is not the stored value"),
    ],
)
def test_calibrated_result_with_a_forged_unit_or_force_is_rejected(cal_result, edit, fragment):
    import copy

    from helpers import rehashed

    from robustpiezo import results

    assert results.verify(cal_result).ok
    r = copy.deepcopy(cal_result)
    edit(r)
    report = results.verify(rehashed(r))
    assert not report.ok
    assert any(fragment in p for p in report.problems), report.problems
