"""Observer error under tolerances: soundness, independent closed forms, T*, typed outcomes."""

from __future__ import annotations

import itertools
import json
import math
import re
from decimal import Decimal
from fractions import Fraction

import numpy as np
import pytest

from robustpiezo import model, parameters
from robustpiezo.cli import main
from robustpiezo.errors import InputError, SensorInsensitive
from robustpiezo.intervals import Interval
from robustpiezo.observer_error import ObserverAnalysis, ObserverSettings, leak_excess, load_config
from robustpiezo.physics import actuation
from robustpiezo.physics.stack import cantilever_from_parameters
from robustpiezo.uncertainty import ToleranceSet


@pytest.fixture(scope="module")
def analysis():
    return ObserverAnalysis()


@pytest.fixture(scope="module")
def error(analysis):
    return analysis.error()


def _random_points(box, names, n, rng):
    p = {k: float(v.mid()) for k, v in box.items()}
    for k in names:
        lo, hi = float(box[k].lo), float(box[k].hi)
        u = rng.random(n)
        # a third of the coordinates at a vertex
        v = rng.integers(0, 3, n)
        p[k] = np.where(v == 0, lo, np.where(v == 1, hi, lo + u * (hi - lo)))
    return p


def test_error_enclosure_is_tight_and_contains_samples(analysis, error):
    assert error.ratio <= 1.01
    assert bool(error.inner.subset(error.outer))
    box = analysis.box()
    p = _random_points(box, error.variables, 5000, np.random.default_rng(3))
    e = model.QUANTITIES["yhat_error"].func(p)  # the model's own observer: same design point
    assert np.all(e >= float(error.outer.lo) - 1e-15) and np.all(e <= float(error.outer.hi) + 1e-15)


def test_error_is_the_independent_affine_form(analysis):
    # derived by hand from Eqs. 12-15: e = A + B y with
    # A = k0 (ibias0 - (C0/C) ibias) t,  B = k0 (C0/C) dp (1 - t/tau) - 1,  k0 = tau0/(dp0 (tau0 - t))
    o = analysis.observer
    rng = np.random.default_rng(5)
    box = analysis.box()
    p = _random_points(box, [k for k in box if float(box[k].wid()) > 0], 200, rng)
    dp = model.QUANTITIES["dp"].func(p)
    t, y = p["t"], p["y"]
    k0 = o.tau / (o.dp * (o.tau - t))
    a = k0 * (o.ibias - o.C / p["C"] * p["ibias"]) * t
    b = k0 * (o.C / p["C"]) * dp * (1 - t / (p["Rp"] * p["Cp"])) - 1
    e = model.QUANTITIES["yhat_error"].func(p)
    np.testing.assert_allclose(e, a + b * y, rtol=1e-9, atol=1e-15)


def test_nominal_system_has_zero_error(analysis):
    ts = ToleranceSet.exact_nominal(hal="150e-6")
    a = ObserverAnalysis(ts, ObserverSettings(T=5))
    e = a.error(max_iter=20)  # an iteration budget, not a time limit: the same bound on any machine
    assert bool(e.outer.contains(0.0))
    # the true error is rounding noise (~1e-20 m); the leakage factors of system and
    # observer cancel only in real arithmetic, so the guarantee is looser but < 10 nm
    assert float(e.outer.mag()) < 1e-8


def test_sensor_insensitive_symmetric_stack():
    # hah = hal: the PVDF lies on the neutral axis, dp0 = 0: no observer exists
    with pytest.raises(SensorInsensitive, match="dp contains 0"):
        ObserverAnalysis(ToleranceSet.defaults(observer=False))


def test_sensor_insensitive_when_the_box_straddles_zero():
    # nominal hal = 199 um gives dp0 != 0, but +-2 um reaches the symmetric stack
    ts = ToleranceSet.defaults(hal="199e-6")
    a = ObserverAnalysis(ts)
    with pytest.raises(SensorInsensitive) as err:
        a.error()
    assert "dp contains 0" in str(err.value) and "stack" in str(err.value)
    assert bool(err.value.dp.straddles_zero())


def test_force_bias_at_nominal_is_minus_a_quarter_of_the_force_deflection():
    ts = ToleranceSet.exact_nominal(hal="150e-6")
    a = ObserverAnalysis(ts, ObserverSettings(T="1e-9"))
    enc = a.force_bias(F="5e-3")
    p = parameters.nominal(hal=150e-6)
    y_f = actuation.tip_force_deflection(cantilever_from_parameters(p), 5e-3)
    assert float(enc.outer.lo) <= -0.25 * y_f * (1 - 1e-9) and -0.25 * y_f * (1 + 1e-9) <= float(enc.outer.hi)
    assert float(enc.outer.wid()) < 1e-6 * abs(y_f)


def test_force_bias_matches_the_model_difference(analysis):
    enc = analysis.force_bias()
    rng = np.random.default_rng(11)
    box = analysis.box(F=analysis.settings.F)
    p = _random_points(box, enc.variables, 500, rng)
    f = model.QUANTITIES["yhat_error"].func
    q = dict(p)
    q["F"] = 0.0
    diff = f(p) - f(q)
    assert np.all(diff >= float(enc.outer.lo) - 1e-12) and np.all(diff <= float(enc.outer.hi) + 1e-12)
    assert enc.ratio <= 1.05


def test_leakage_gap_matches_model_and_second_order_bound(analysis):
    enc = analysis.leakage_gap()
    box = analysis.box()
    p = _random_points(box, enc.variables, 500, np.random.default_rng(13))
    gap = model.QUANTITIES["yhat_error_exact"].func(p) - model.QUANTITIES["yhat_error"].func(p)
    assert np.all(gap >= float(enc.outer.lo) - 1e-13) and np.all(gap <= float(enc.outer.hi) + 1e-13)
    assert enc.ratio <= 1.01
    # 0 <= exp(-x) - 1 + x <= x^2/2: |gap| <= |k0 (C0/C) dp ymax| (T/tau_min)^2 / 2
    o = analysis.observer
    tau_min = float(box["Rp"].lo) * float(box["Cp"].lo)
    T = float(analysis.settings.T)  # noqa: N806
    k0 = abs(o.tau / (o.dp * (o.tau - T)))
    dp_max = 4.2e-7  # > max |dp| over the box (see test_bounds)
    limit = k0 * float(box["C"].hi) / float(box["C"].lo) * o.C / o.C * dp_max * 300e-6 * (T / tau_min) ** 2 / 2
    assert float(enc.outer.mag()) <= limit


def test_leak_excess_enclosure():
    x = Interval(0.0, 4e-3)
    v = leak_excess(x)
    assert float(v.lo) == 0.0
    true_hi = math.exp(-4e-3) - 1 + 4e-3
    assert float(v.hi) >= true_hi and float(v.hi) - true_hi < 5e-15


def test_horizon_is_guaranteed_and_the_witness_violates(analysis):
    h = analysis.horizon()
    s = analysis.settings
    assert 0 < h.lo <= h.hi
    # re-check each proof slab with a fresh search (other seed, local search on): inside the spec
    from robustpiezo.bounds import bound_many

    assert h.proof[0][0] == 0 and h.proof[-1][1] == pytest.approx(h.lo, rel=1e-12)
    for (_, b), (c, _) in zip(h.proof, h.proof[1:], strict=False):
        assert b == c
    boxes = [analysis.box((a, b)) for a, b in h.proof]
    spec = float(s.spec)
    encs = bound_many(analysis._error_first, boxes, ratio_goal=1.0, seed=99, decide=(-spec, spec))
    assert all(float(e.outer.mag()) <= spec for e in encs)
    # the witness point violates the spec (interval evaluation at that point)
    assert h.witness is not None
    w = {k: Interval(v) for k, v in analysis.box().items()}
    for k, v in h.witness.items():
        w[k] = Interval(v)
    ev = model.make_yhat_error(analysis.observer).func(w)
    assert float(ev.mig()) > float(s.spec)


def test_envelope_slabs_cover_and_grow(analysis):
    env = analysis.envelope(slabs=6, max_time=1.0)
    assert env[0][0] == 0 and env[-1][1] == float(analysis.settings.T)
    for (_, b, e), (c, _, _) in itertools.pairwise(env):
        assert b == c and bool(e.inner.subset(e.outer))
    # the worst error grows with t (the bias current integrates)
    assert float(env[-1][2].inner.mag()) > float(env[0][2].inner.mag())


def test_settings_bad_input(tmp_path):
    with pytest.raises(InputError, match=r"observer\.ymax"):
        ObserverSettings(ymax=-1)
    with pytest.raises(InputError, match="unknown setting"):
        ObserverSettings.from_mapping({"Tmax": 3})
    path = tmp_path / "c.toml"
    path.write_text('[observer]\nT = 2\nspec = "1e-4"\n[parameters]\nRp = { rel = 0.1 }\n')
    ts, st = load_config(path)
    assert float(st.T) == 2 and float(ts["Rp"].hi) == pytest.approx(437e9 * 1.1)
    path.write_text("[oops]\n")
    with pytest.raises(InputError, match="unknown table"):
        load_config(path)


def test_cli_observer_json(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("[observer]\nT = 2\nhorizon_max = 40\nslabs = 4\n")
    png = tmp_path / "env.png"
    assert main(["observer", "--config", str(cfg), "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert png.exists() and png.read_bytes()[:4] == b"\x89PNG"
    assert out["format"] == "robustpiezo-result" and out["kind"] == "observer_error"
    payload = out["payload"]
    assert set(payload["headline"]) == {"y", "f_r", "F_b", "dp", "uo", "yhat_error"}
    lo, hi = payload["yhat_error_m"]["outer"]
    assert lo < 0 < hi
    assert {c["quantity"] for c in out["claims"]} == {
        "y",
        "f_r",
        "F_b",
        "dp",
        "uo",
        "yhat_error",
        "force_bias",
        "leakage_gap",
    }
    assert not list(tmp_path.glob("*.png.*")) and len(list(tmp_path.glob("*.png"))) == 1


def test_observer_result_verifies_and_a_tampered_claim_is_refuted(tmp_path, capsys):
    from robustpiezo import results

    cfg = tmp_path / "c.toml"
    cfg.write_text("[observer]\nT = 2\nhorizon_max = 40\nslabs = 4\n")
    path = tmp_path / "obs.json"
    assert main(["observer", "--config", str(cfg), "--no-plot", "--json", str(path)]) == 0
    assert main(["verify", str(path)]) == 0
    assert "VERIFIED" in capsys.readouterr().out
    # halve the observer-error enclosure (and re-hash, as a forger would): refuted
    r = results.load_result(path)
    claim = next(c for c in r["claims"] if c["label"] == "yhat_error enclosure")
    lo, hi = claim["within"]
    claim["within"] = [lo, lo + 0.5 * (hi - lo)]
    r["claims"] = [claim]
    results.write_result(path, r)
    assert main(["verify", str(path)]) == 1
    assert "1 refuted" in capsys.readouterr().out


def test_cli_bad_config_exits_2(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[parameters]\nhal = { abs = "1e-3" }\n')
    assert main(["observer", "--config", str(cfg), "--no-plot"]) == 2
    assert "hal" in capsys.readouterr().err


# -- printed text against the JSON (issue 11 part 1) --------------------------------

# display unit -> its size in SI units, written out here (independent of the formatter)
_UNIT = {"µm": Fraction(1, 10**6), "nm": Fraction(1, 10**9), "mN": Fraction(1, 10**3)}
_UNIT |= {"nC/m": Fraction(1, 10**9), "Hz": Fraction(1), "V": Fraction(1), "s": Fraction(1), "%": Fraction(1, 100)}
_RANGE = r"\[(\S+), (\S+)\]"


def _si(text: str, unit: str) -> Fraction:
    """A printed decimal in ``unit``, exactly, in SI units."""
    return Fraction(Decimal(text)) * _UNIT[unit]


def _check_outer(printed: tuple[str, str], unit: str, value: list[float]) -> None:
    lo, hi = (_si(t, unit) for t in printed)
    assert lo <= Fraction(value[0]) and Fraction(value[1]) <= hi, (printed, unit, value)


def _check_inner(printed: tuple[str, str], unit: str, value: list[float]) -> None:
    lo, hi = (_si(t, unit) for t in printed)
    assert Fraction(value[0]) <= lo <= hi <= Fraction(value[1]), (printed, unit, value)


def test_printed_table_encloses_the_json_values(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('[observer]\nT = 2\nhorizon_max = 40\nslabs = 4\nymax = "250e-6"\n')
    path = tmp_path / "obs.json"
    assert main(["observer", "--config", str(cfg), "--no-plot", "--json", str(path)]) == 0
    table = capsys.readouterr().out
    payload = json.loads(path.read_text())["payload"]
    rows = {}
    for line in table.splitlines():
        m = re.match(rf"^(\w+)\s+(\S+)\s+{_RANGE}\s+{_RANGE}\s", line)
        if m and m.group(1) in payload["headline"]:
            rows[m.group(1)] = m
    assert set(rows) == set(payload["headline"])
    for name, m in rows.items():
        _check_inner(m.group(3, 4), m.group(2), payload["headline"][name]["inner"])
        _check_outer(m.group(5, 6), m.group(2), payload["headline"][name]["outer"])

    err = payload["yhat_error_m"]
    m = re.search(rf"guaranteed {_RANGE} µm = {_RANGE} % of ymax; attained {_RANGE} µm", table)
    assert m, table
    _check_outer(m.group(1, 2), "µm", err["outer"])
    ymax = Fraction(250, 10**6)  # e / ymax is compared exactly, not with the JSON's rounded quotient
    rel = [float(Fraction(err["outer"][0]) / ymax), float(Fraction(err["outer"][1]) / ymax)]
    lo, hi = (_si(t, "%") for t in m.group(3, 4))
    assert lo <= Fraction(err["outer"][0]) / ymax and Fraction(err["outer"][1]) / ymax <= hi, rel
    _check_inner(m.group(5, 6), "µm", err["inner"])

    h = payload["horizon"]
    m = re.search(r"T\* >= (\S+) s, T\* <= (\S+) s \(violation proved\)", table)
    assert m and h["T_star_upper_s"] is not None, table
    assert _si(m.group(1), "s") <= Fraction(h["T_star_guaranteed_s"])
    assert _si(m.group(2), "s") >= Fraction(h["T_star_upper_s"])
    assert "|y| <= 250 µm" in table and "|e| <= 150 µm" in table

    m = re.search(rf"misread by {_RANGE} µm \(attained {_RANGE} µm\)", table)
    assert m, table
    _check_outer(m.group(1, 2), "µm", payload["force_bias_m"]["outer"])
    _check_inner(m.group(3, 4), "µm", payload["force_bias_m"]["inner"])
    m = re.search(rf"leakage gap: {_RANGE} nm", table)
    assert m, table
    _check_outer(m.group(1, 2), "nm", payload["leakage_gap_m"]["outer"])
    assert "um" not in table.replace("µm", "")  # micro shown as µ


def test_cli_observer_json_file_still_prints_the_table_and_the_figure_path(tmp_path, capsys, monkeypatch):
    # like design --json FILE: the table is printed, and so is where each file went;
    # without --plot the figure lands in the current directory under its default name
    cfg = tmp_path / "c.toml"
    cfg.write_text("[observer]\nT = 2\nhorizon_max = 40\nslabs = 4\n")
    monkeypatch.chdir(tmp_path)
    assert main(["observer", "--config", str(cfg), "--json", "obs.json"]) == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0].split()[:2] == ["quantity", "unit"]
    assert "yhat_error" in out and "guaranteed horizon" in out
    assert "envelope e(t) written to observer-envelope.png" in out
    assert "result written to obs.json" in out
    assert (tmp_path / "observer-envelope.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((tmp_path / "obs.json").read_text())["kind"] == "observer_error"


def test_report_and_horizon_print_readably(analysis):
    from robustpiezo.observer_error import Horizon

    h = Horizon(lo=12.656249999999998, hi=12.734374999999998, searched=40.0, spec=1.5e-4)
    text = str(h)
    lower = text.split("T* >= ")[1].split(" s")[0]
    upper = text.split("T* <= ")[1].split(" s")[0]
    assert Fraction(lower) <= Fraction(h.lo) and Fraction(h.hi) <= Fraction(upper)  # rounded to the safe side
    assert (lower, upper) == ("12.65", "12.74") and "|e| <= 150 µm" in text
    assert "no violation found up to 40 s" in str(Horizon(lo=40.0, hi=math.inf, searched=40.0, spec=1.5e-4))


def test_default_result_with_its_envelope_verifies(analysis):
    # the default `robustpiezo observer --json` (the envelope drawn): every claim of the
    # result, the 24 envelope slabs included, is re-proved by verify's own engine runs.
    # Stated exactly as computed, one slab's lower end lay 1-2 ulps inside what verify's
    # run reaches at a monotone corner (NOT VERIFIED, whatever the budget).
    from robustpiezo import results

    report = analysis.report()
    assert len(report.envelope) == analysis.settings.slabs
    result = json.loads(json.dumps(analysis.result(report)))
    assert results.verify(result).ok


def test_envelope_slabs_are_stated_widened_by_the_margin(analysis):
    from robustpiezo.observer_error import ENVELOPE_PROVABLE_MARGIN

    report = analysis.report()
    for (a, b, e), slab in zip(report.envelope, report.as_dict()["envelope"], strict=True):
        lo, hi = slab["outer"]
        assert slab["t"] == [a, b]
        assert lo <= float(e.outer.lo) and hi >= float(e.outer.hi)  # an enclosure of the same set
        m = ENVELOPE_PROVABLE_MARGIN * (float(e.inner.hi) - float(e.inner.lo))
        assert float(e.outer.lo) - lo == pytest.approx(m, rel=1e-6)
        assert hi - float(e.outer.hi) == pytest.approx(m, rel=1e-6)
