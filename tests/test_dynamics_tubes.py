# ruff: noqa: N806 - K keeps its usual name
"""Tubes and envelopes: every sampled real trajectory inside the guaranteed codomain
(checked rigorously at 50 digits), attained values inside the codomain, refused grids."""

from __future__ import annotations

import math

import numpy as np
import pytest
from guards import forbid

from robustpiezo import dynamics as D  # noqa: N812 - short name for the module under test
from robustpiezo import interval, model
from robustpiezo.errors import InputError
from robustpiezo.intervals import Interval
from robustpiezo.testing import classify, reference_value
from robustpiezo.uncertainty import ToleranceSet


@pytest.fixture(scope="module")
def box():
    return ToleranceSet.defaults().to_box()


@pytest.fixture(scope="module")
def modal(box):
    return D.modal_enclosure(box, samples=1024)


def _random_points(box, rng, n):
    """Real points of the box (floats strictly inside it)."""
    pts = []
    for _ in range(n):
        p = {}
        for k, v in box.items():
            lo, hi = float(v.lo), float(v.hi)
            if hi > lo:
                lo, hi = math.nextafter(lo, math.inf), math.nextafter(hi, -math.inf)
                p[k] = lo if rng.random() < 0.2 else hi if rng.random() < 0.25 else lo + rng.random() * (hi - lo)
            else:
                p[k] = lo
        pts.append(p)
    return pts


def _check_tube_contains(tube, quantity, points, extra, rng, per_point=6):
    cells = tube.domain
    f = model.QUANTITIES[quantity].func
    for p in points:
        for k in rng.choice(len(tube), size=per_point, replace=False):
            x = float(cells.lo[k]) + rng.random() * float(cells.hi[k] - cells.lo[k])
            value = reference_value(f, p | extra | {tube_coordinate(tube): x})
            verdict = classify(value, float(tube.codomain.lo[k]), float(tube.codomain.hi[k]))
            assert verdict == "inside", (quantity, k, x, value, tube[k])


def tube_coordinate(tube):
    return "f" if tube.quantity.startswith("G_") else "t"


def test_step_tube_contains_real_trajectories(box, modal):
    T = 20 * 2 * math.pi / float(modal.omega_r.outer.mid())
    tube = D.step_tube(box, T, 60, modal=modal)
    assert len(tube) == 60
    assert np.all(tube.attained.lo >= tube.codomain.lo) and np.all(tube.attained.hi <= tube.codomain.hi)
    assert np.all(tube.ratios >= 1)
    rng = np.random.default_rng(1)
    _check_tube_contains(tube, "y_step", _random_points(box, rng, 8), {"u": 100.0}, rng)
    # the first cell starts at rest: y(0) = 0 is in it, and the tube settles to K U
    assert float(tube.codomain.lo[0]) <= 0 <= float(tube.codomain.hi[0])
    assert tube.hull().hi > modal.K.outer.hi * 100  # overshoot above the static deflection


def test_step_tube_is_tight_over_the_first_period(box, modal):
    # the K-wr decoupling costs width (README "Dynamics"); over the first period the
    # typical cell stays within 10 % of the attained range
    T = 2 * math.pi / float(modal.omega_r.outer.mid())
    tube = D.step_tube(box, T, 20, modal=modal)
    assert np.median(tube.ratios) < 1.1


def test_bode_envelope_contains_real_responses(box, modal):
    f_r = float(modal.omega_r.outer.mid()) / (2 * math.pi)
    gain, phase = D.frequency_envelope(box, f_r / 3, f_r * 3, 40, modal=modal)
    rng = np.random.default_rng(2)
    pts = _random_points(box, rng, 6)
    _check_tube_contains(gain, "G_db", pts, {}, rng)
    _check_tube_contains(phase, "G_phase", pts, {}, rng)
    assert np.all(phase.codomain.hi <= 0) and np.all(phase.codomain.lo >= -math.pi - 1e-12)
    assert np.max(phase.ratios) < 1.05  # phase depends on wr and zeta only: no decoupling loss


def test_sine_tubes_under_the_sec42_drive_contain_real_values(box):
    b = box | {"u": interval("100"), "f": interval("1")}
    for name in ("uo_sine", "yhat_error_sine"):
        tube = D.quantity_tube(name, b, 0.1, cells=8)
        rng = np.random.default_rng(3)
        _check_tube_contains(tube, name, _random_points(box, rng, 4), {"u": 100.0, "f": 1.0}, rng, per_point=3)
        assert np.all(tube.attained.lo >= tube.codomain.lo) and np.all(tube.attained.hi <= tube.codomain.hi)


def test_grids_and_inputs_are_refused_before_the_work(box):
    with pytest.raises(InputError, match=r"cells = 100000000 time cells: needs about .* GiB of memory .* GiB allowed"):
        D.time_cells(1.0, 10**8)
    with pytest.raises(InputError, match=r"duration = -1.0 s: must be a finite number > 0"):
        D.time_cells(-1.0, 10)
    with pytest.raises(InputError, match=r"f_lo = 0.0 Hz: must be a finite frequency > 0"):
        D.frequency_cells(0.0, 10.0, 10)
    with pytest.raises(InputError, match=r"f_hi = 1.0 Hz: must be > f_lo"):
        D.frequency_cells(2.0, 1.0, 10)
    with pytest.raises(InputError, match=r"cells = 0 "):
        D.time_cells(1.0, 0)
    with pytest.raises(InputError, match=r"zeta = .*must be > 0"):
        D.modal_enclosure(box | {"zeta": Interval(-0.01, 0.03)})
    for bad in (0, 9, 2.0, True):
        with pytest.raises(InputError, match=r"splits = .* pieces per parameter: must be a whole number in \[1, 8\]"):
            D.modal_enclosure(box, splits=bad)


def test_time_cells_are_cut_at_breakpoints():
    cells = D.time_cells(1.0, 4, breakpoints=[0.1, 0.6])
    assert list(cells.lo) == [0.0, 0.1, 0.25, 0.5, 0.6, 0.75]
    assert list(cells.hi) == [0.1, 0.25, 0.5, 0.6, 0.75, 1.0]


def _cli(*args, cwd):
    import subprocess
    import sys

    # timeout: a hang guard only, far above the small configurations' run time
    return subprocess.run(
        [sys.executable, "-m", "robustpiezo.cli", "dynamics", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
    )


def test_cli_runs_on_a_small_config_and_writes_plot_and_json(tmp_path):
    import json
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    cfg = tmp_path / "dyn.toml"
    cfg.write_text("[dynamics]\nperiods = 2\ntime_cells = 40\nfrequency_cells = 30\nsine_cells = 2\n")
    out = _cli("--config", str(cfg), "--json", str(tmp_path / "r.json"), "--plot", str(tmp_path / "d.png"), cwd=root)
    assert out.returncode == 0, out.stderr
    assert "step tube y(t), u = 100 V step, 2 periods: 40 cells" in out.stdout
    assert "uo_sine(t) under u = 100 V sin(2 pi 1 Hz t), t in [0, 1] s: 2 cells" in out.stdout
    assert (tmp_path / "d.png").stat().st_size > 0
    res = json.loads((tmp_path / "r.json").read_text())
    assert res["kind"] == "dynamics" and {c["quantity"] for c in res["claims"]} >= {"K", "f_r", "y_step", "G_db"}
    # every printed guaranteed modal range contains the claim's enclosure (outward text)
    from fractions import Fraction

    scale = {"µm/V": Fraction(10) ** 6, "Hz": Fraction(1), "ms": Fraction(1000)}
    for c in res["claims"][:7]:
        line = next(ln for ln in out.stdout.splitlines() if ln.startswith(c["quantity"] + " "))
        unit = line.split()[1]
        outer = line.split("[")[2].split("]")[0].split(",")
        lo, hi = (Fraction(x.strip()) / scale[unit] for x in outer)
        assert lo <= Fraction(c["within"][0]) and Fraction(c["within"][1]) <= hi, (line, c["within"])
    # the printed hull of the JSON's (re-provable) tube contains every cell the JSON holds
    claimed = [ln for ln in out.stdout.splitlines() if "the JSON claims the tube verify re-proves" in ln]
    for line, name, to_si in zip(claimed, ("y_step", "G_db"), (Fraction(1, 10**6), Fraction(1)), strict=True):
        lo, hi = (Fraction(x.strip().split()[0]) * to_si for x in line.split("[")[1].split("]")[0].split(","))
        cells = res["payload"]["tubes"][name]["outer"]
        assert lo <= min(Fraction(c[0]) for c in cells) and max(Fraction(c[1]) for c in cells) <= hi, line
    # verify re-proves every claim: the modal enclosures and every cell of every tube
    from robustpiezo import results

    report = results.verify(res)
    assert report.ok, (report.problems, [v for v in report.verdicts if v.status != "holds"])


def test_cli_refuses_a_grid_too_large_before_the_work(tmp_path):
    from pathlib import Path

    cfg = tmp_path / "dyn.toml"
    cfg.write_text("[dynamics]\ntime_cells = 100000000\n")
    out = _cli("--config", str(cfg), cwd=Path(__file__).resolve().parents[1])
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "dynamics.time_cells = 100000000 time cells" in out.stderr
    assert "GiB" in out.stderr and "Traceback" not in out.stderr


def test_cli_refuses_bad_outputs_before_the_work(tmp_path, monkeypatch, capsys):
    # before the work: the analysis is never started (it would take tens of seconds),
    # and nothing is written
    from robustpiezo import cli

    started = forbid(monkeypatch, D, "analyse")
    cases = (
        (("--plot", str(tmp_path / "tube.nosuchformat")), "unknown figure format"),
        (("--json", "/dev/full"), "special file"),
        (("--plot", str(tmp_path / "no" / "tube.png")), "does not exist"),
        (("--plot", str(tmp_path / "same.png"), "--json", str(tmp_path / "same.png")), "also the --plot path"),
    )
    for args, reason in cases:
        capsys.readouterr()
        status = cli.main(["dynamics", *args])
        err = capsys.readouterr().err
        assert status == 2 and reason in err and "Traceback" not in err, (args, err)
        assert err.count("\n") == 1
    assert started == []
    assert list(tmp_path.iterdir()) == []


def test_adaptive_pieces_narrow_the_loose_cells_and_stay_sound(box, modal):
    # method step 4: the pieces that hold the loose cells' guaranteed ends are cut in
    # two. Over the first period the first 64 pieces leave cells above 1.02; the refined
    # tube lies inside the plain one, is narrower where it was loose, and its loosest
    # cells still hold real trajectories, checked at 50 digits.
    T = 2 * math.pi / float(modal.omega_r.outer.mid())
    plain = D.step_tube(box, T, 20, modal=modal, refine_rounds=0, refine_above=math.inf)
    refined = D.step_tube(box, T, 20, modal=modal, refine_above=math.inf)
    assert np.all(refined.codomain.lo >= plain.codomain.lo) and np.all(refined.codomain.hi <= plain.codomain.hi)
    assert np.max(plain.ratios) > 1.02 and np.max(refined.ratios) < np.max(plain.ratios)
    assert np.all(refined.attained.lo >= refined.codomain.lo) and np.all(refined.attained.hi <= refined.codomain.hi)
    worst = np.argsort(refined.ratios)[::-1][:3]
    rng = np.random.default_rng(4)
    f = model.QUANTITIES["y_step"].func
    for p in _random_points(box, rng, 10):
        for k in worst:
            x = float(refined.domain.lo[k]) + rng.random() * float(refined.domain.hi[k] - refined.domain.lo[k])
            value = reference_value(f, p | {"u": 100.0, "t": x})
            lo, hi = float(refined.codomain.lo[k]), float(refined.codomain.hi[k])
            assert classify(value, lo, hi) == "inside", (k, x, value, refined[k])


def test_pieces_cover_the_box_and_their_enclosures_hold_real_points(box, modal):
    # every real point lies in some piece, where K wr^a and wr are inside the piece's
    # enclosures (50-digit reference values)
    rng = np.random.default_rng(5)
    K_f, wr_f = model.QUANTITIES["K"].func, model.QUANTITIES["omega_r"].func
    for p in _random_points(box, rng, 6):
        home = [
            j
            for j, b in enumerate(modal.piece_boxes)
            if all(float(b[n].lo) <= p[n] <= float(b[n].hi) for n in modal.coupled)
        ]
        assert home, p
        j = home[0]
        K, wr = reference_value(K_f, p), reference_value(wr_f, p)
        assert classify(wr, float(modal.piece_wr.lo[j]), float(modal.piece_wr.hi[j])) == "inside"
        for a, g in modal.piece_gains.items():
            assert classify(K * wr**a, float(g.lo[j]), float(g.hi[j])) == "inside", (a, j)


def test_profile_table_encloses_the_normalised_step_response():
    # the table of sigma(theta, zeta) over bins x the damping box holds sigma at random
    # (theta, zeta), checked at 50 digits; a query over an interval holds every bin in it
    from robustpiezo import profiles
    from robustpiezo.physics import dynamics as pd

    zeta = interval("[0.01, 0.03]")
    table = profiles.build_profile(D._sigma, profiles.uniform_edges(0.0, 40.0, 0.01, 1e-2), zeta)
    rng = np.random.default_rng(6)
    for _ in range(60):
        th, z = float(rng.uniform(0, 40)), float(rng.uniform(0.0100001, 0.0299999))
        lo, hi = table.over(np.array([th]), np.array([th]))
        ref = reference_value(lambda p: pd.step_response(1, 1, p["z"], 1, p["t"]), {"z": z, "t": th})
        assert classify(ref, float(lo[0]), float(hi[0])) == "inside", (th, z)
    lo, hi = table.over(np.array([3.0]), np.array([3.3]))
    inner_lo, inner_hi = table.over(np.array([3.1]), np.array([3.2]))
    assert lo[0] <= inner_lo[0] and hi[0] >= inner_hi[0]
    # sigma peaks at theta = pi/sqrt(1 - zeta^2) at 1 + exp(-zeta pi/sqrt(1 - zeta^2)) (zeta = 0.01)
    peak = 1 + math.exp(-0.01 * math.pi / math.sqrt(1 - 0.01**2))
    assert hi[0] >= peak and hi[0] - peak < 1e-3
