"""The sine tubes (``uo_sine``, ``yhat_error_sine`` under the Sec. 4.2 drive): the
quantities' affine form equals the composition ``yhat(uo(y_sine)) - y_sine`` at 50
digits, real points of the box (corner-biased, the closest calls at 50 digits) stay in
every cell, the tubes are tight, and ``robustpiezo verify`` re-proves what the JSON claims."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from robustpiezo import dynamics as D  # noqa: N812 - short name for the module under test
from robustpiezo import interval, model, results
from robustpiezo.bounds import bound
from robustpiezo.errors import InputError
from robustpiezo.physics import dynamics as physics_dynamics
from robustpiezo.physics import observer
from robustpiezo.physics.actuation import static_gain
from robustpiezo.physics.stack import cantilever_from_parameters
from robustpiezo.testing import classify, reference_value
from robustpiezo.uncertainty import ToleranceSet

NAMES = ("uo_sine", "yhat_error_sine")
#: The size of each quantity under the Sec. 4.2 drive on the default box (V, m).
SIZE = {"uo_sine": 30.0, "yhat_error_sine": 1.3e-4}


@pytest.fixture(scope="module")
def drive():
    return ToleranceSet.defaults().to_box() | {"u": interval("100"), "f": interval("1")}


@pytest.fixture(scope="module")
def tubes(drive):
    return {name: D.sine_tube(name, drive, 1.0, 10) for name in NAMES}


def _composition(name, p):
    """The quantity as the physics composes it, independently of model.py's form: the
    sine response, the amplifier output from its charge (Eqs. 7-14), the observer (Eq. 15)."""
    beam = cantilever_from_parameters(p)
    wr = physics_dynamics.natural_angular_frequency(beam)
    y = physics_dynamics.sine_response(static_gain(beam), wr, p["zeta"], p["u"], p["f"], p["t"])
    uo = observer.true_output(p, y, p["t"], p.get("F", 0))
    return uo if name == "uo_sine" else model.default_observer().estimate(uo, p["t"]) - y


def _corner_points(box, rng, n):
    """``n`` real points of ``box`` (floats strictly inside it): each varying parameter at
    its lower end (35 %), its upper end (35 %) or uniform between (30 %), as arrays."""
    out = {}
    for k, v in box.items():
        lo, hi = float(v.lo), float(v.hi)
        if hi > lo:
            lo, hi = math.nextafter(lo, math.inf), math.nextafter(hi, -math.inf)
            u = rng.random(n)
            out[k] = np.where(u < 0.35, lo, np.where(u < 0.7, hi, lo + rng.random(n) * (hi - lo)))
        else:
            out[k] = np.full(n, float(v.mid()))
    return out


def _one(points, i):
    return {k: float(v[i]) for k, v in points.items()}


@pytest.mark.parametrize("name", NAMES)
def test_affine_form_equals_the_composition_at_50_digits(drive, name):
    rng = np.random.default_rng(11)
    pts = _corner_points(drive, rng, 12)
    for i in range(12):
        p = _one(pts, i) | {"t": float(rng.choice([0.0, 1e-4, rng.random(), 0.25, 1.0]))}
        for force in (0.0, 5e-3):  # with a tip force too (the value at rest carries it)
            q = p | {"F": force}
            a, b = reference_value(model.QUANTITIES[name].func, q), reference_value(lambda r: _composition(name, r), q)
            # the 50-digit kit takes pi as the midpoint of its float enclosure (one admissible
            # value, robustpiezo.testing), and the affine form reads pi also in the phase
            # (-pi/2): the two agree to ~1e-18 of the quantity's size over the drive (30 V,
            # 130 um); a wrong term would show at >= 1e-6 of it
            tol = 1e-14 * SIZE[name]
            assert classify(a - b, -tol, tol) == "inside", (q, a, b)
            assert abs(model.QUANTITIES[name].func(q) - _composition(name, q)) <= 1e-12 * SIZE[name]


def test_the_normalised_response_stays_public_in_model():
    # the formula lives with the oscillator (physics.dynamics, tested there); model keeps the name
    assert model.normalised_sine_response is physics_dynamics.normalised_sine_response
    assert "normalised_sine_response" in model.__all__


def _greedy_extremes(f, box, pts, ts, side, sweeps=2):
    """The points ``pts`` (arrays) moved, one parameter at a time, to whichever of its
    lower end, upper end or current value gives the largest ``side * max_t f`` over the
    times ``ts`` (floats: a search of this test, independent of the code under test)."""
    pts = {k: v.copy() for k, v in pts.items()}
    varied = [k for k, v in box.items() if float(v.hi) > float(v.lo)]
    for _ in range(sweeps):
        for k in varied:
            lo, hi = math.nextafter(float(box[k].lo), math.inf), math.nextafter(float(box[k].hi), -math.inf)
            options = np.stack([np.full_like(pts[k], lo), np.full_like(pts[k], hi), pts[k]])  # (3, n)
            q = {n: v[None, :, None] for n, v in pts.items()} | {k: options[:, :, None], "t": ts[None, None, :]}
            with np.errstate(all="ignore"):
                v = (np.asarray(f(q), dtype=float) * side).max(axis=2)  # (3, n)
            pts[k] = options[np.argmax(v, axis=0), np.arange(v.shape[1])]
    return pts


def test_real_points_stay_in_every_cell_the_closest_at_50_digits(drive, tubes):
    rng = np.random.default_rng(5)
    for name, tube in tubes.items():
        f = model.QUANTITIES[name].func
        lo, hi = tube.codomain.lo.astype(float), tube.codomain.hi.astype(float)
        calls = []  # (margin relative to the cell's width, point, t, cell)
        for k in range(len(tube)):
            a, b = float(tube.domain.lo[k]), float(tube.domain.hi[k])
            ts = np.concatenate([np.linspace(a, b, 33), [x for x in (0.25, 0.75) if a <= x <= b]])
            if a == 0.0:  # the sub-cells halved towards t = 0, where eta's a-priori bounds act
                ts = np.concatenate([ts, np.geomspace(1e-7, 5e-3, 24)])
            # corner-biased random points, and some of them pushed to each side's extreme
            pts = _corner_points(drive, rng, 200)
            seeds = _corner_points(drive, rng, 3)
            for side in (+1, -1):
                pushed = _greedy_extremes(f, drive, seeds, ts, side)
                pts = {n: np.concatenate([pts[n], pushed[n]]) for n in pts}
            v = np.asarray(f({**{n: x[:, None] for n, x in pts.items()}, "t": ts[None, :]}), dtype=float)
            margin = np.minimum(v - lo[k], hi[k] - v) / (hi[k] - lo[k])
            # every value clear of the bounds by more than float rounding could move it...
            i, j = np.unravel_index(np.argsort(margin, axis=None)[:6], margin.shape)
            clear = np.ones_like(margin, dtype=bool)
            clear[i, j] = False
            assert np.all(margin[clear] > 1e-9), (name, k, float(margin[clear].min()))
            calls += [
                (float(margin[r, c]), {n: float(x[r]) for n, x in pts.items()}, float(ts[c]), k)
                for r, c in zip(i, j, strict=True)
            ]
        # ...and the closest calls of the tube decided rigorously
        calls.sort(key=lambda c: c[0])
        for m, p, t, k in calls[:12]:
            verdict = classify(reference_value(f, p | {"t": t}), float(lo[k]), float(hi[k]))
            assert verdict == "inside", (name, k, m, p, t)
        # the search comes within 0.2 % of the cells' widths: it probes the bounds
        assert calls[0][0] < 2e-3, calls[0][0]


def test_sine_tubes_are_tight_and_their_claims_hold_the_printed_tube(tubes):
    for tube in tubes.values():
        r = tube.ratios
        assert np.all(r >= 1) and r.max() <= 1.05, r  # was median 1.44 with the engine on the composition
        assert np.all(tube.attained.lo >= tube.codomain.lo) and np.all(tube.attained.hi <= tube.codomain.hi)
        p = tube.provable
        assert p is not None and np.all(p.lo <= tube.codomain.lo) and np.all(p.hi >= tube.codomain.hi)


def test_the_first_uo_cell_starts_at_its_attained_value(tubes):
    # uo(0) = 0 from rest; the interval evaluation of eta near t = 0 loses its value in the
    # cancellation of steady state and transient (the cell's guaranteed lower end was
    # 0.0265 V below the attained ~-1e-5 V, 1.6e-3 of the cell's width): the bounds
    # 0 <= eta <= x theta^3/6 there bring it to within 1e-4 of the width
    tube = tubes["uo_sine"]
    width = float(tube.attained.hi[0] - tube.attained.lo[0])
    assert float(tube.domain.lo[0]) == 0.0
    assert 0.0 <= float(tube.attained.lo[0] - tube.codomain.lo[0]) <= 1e-4 * width
    assert tube.ratios[0] <= 1.001  # was 1.0024 (the upper end is now the looser one)


def test_bad_sine_tube_requests_are_refused(drive):
    with pytest.raises(ValueError, match=r"'y_step' is not one of \['uo_sine', 'yhat_error_sine'\]"):
        D.sine_tube("y_step", drive, 1.0, 2)
    with pytest.raises(InputError, match=r"subcells = 0 sub-cells per cell: must be a whole number in \[1, 64\]"):
        D.sine_tube("uo_sine", drive, 1.0, 2, subcells=0)
    with pytest.raises(KeyError, match=r"the box has no 'f'"):
        D.sine_tube("uo_sine", {k: v for k, v in drive.items() if k != "f"}, 1.0, 2)
    with pytest.raises(InputError, match=r"^t = '\[0.0, 4000.0\]' s: must be < Rp\*Cp"):  # before the work
        D.sine_tube("yhat_error_sine", drive, 4000.0, 2)


@pytest.fixture(scope="module")
def sine_result():
    """A dynamics result with small step and Bode tubes and 4 sine cells, by the real writer."""
    ts = ToleranceSet.defaults()
    b = ts.to_box()
    settings = D.DynamicsSettings(periods=1.0, time_cells=8, frequency_cells=6, decades=0.5, sine_cells=4)
    me = D.modal_enclosure(b, samples=512)
    modal = {
        name: bound(model.QUANTITIES[name].func, {k: v for k, v in b.items() if k in D._reads(name)})
        for name, _ in D.MODAL_TABLE
    }
    wr = float(me.omega_r.outer.mid())
    f_r = wr / (2 * math.pi)
    step = D.step_tube(b, 2 * math.pi / wr, 8, "100", modal=me, refine_above=math.inf)
    gain, phase = D.frequency_envelope(b, f_r / 10**0.5, f_r * 10**0.5, 6, modal=me, refine_above=math.inf)
    drive = b | {"u": interval("100"), "f": interval("1")}
    sine = tuple(D.sine_tube(name, drive, 1.0, 4) for name in NAMES)
    report = D.DynamicsReport(modal, step, gain, phase, settings, sine)
    return D.result(report, b, ts.uncertain_names())


def test_verify_re_proves_the_sine_claims_and_refutes_a_narrowed_cell(sine_result):
    report = results.verify(sine_result)
    assert report.ok, (report.problems, [v for v in report.verdicts if v.status != "holds"])
    for name in NAMES:
        tube = sine_result["payload"]["tubes"][name]
        # the claim is the printed tube plus its margin: tight too
        widths = [(o[1] - o[0]) / (i[1] - i[0]) for o, i in zip(tube["outer"], tube["inner"], strict=True)]
        assert max(widths) <= 1.05
    forged = copy.deepcopy(sine_result)
    cell = forged["payload"]["tubes"]["yhat_error_sine"]
    lo, hi = cell["inner"][2]
    cell["outer"][2] = [lo, lo + 0.5 * (hi - lo)]  # below values the model attains
    forged["claims"] = D.dynamics_claims(forged["payload"])
    forged["sha256"] = results.content_hash(forged)
    report = results.verify(forged)
    assert not report.ok
    verdict = next(v for v in report.verdicts if v.quantity == "yhat_error_sine")
    assert verdict.status == "refuted", verdict


def _reclaimed(r):
    r["claims"] = D.dynamics_claims(r["payload"])
    r["sha256"] = results.content_hash(r)
    return r


def test_the_sine_cells_attained_ends_are_claimed_at_their_witness_points(sine_result):
    # they were "informative, not claimed"; now 2 witness claims per sine cell, each at a
    # point of its cell, and the kernel at that point reaches the attained end
    from robustpiezo.intervals import Interval

    env = results.parse_envelope(sine_result)
    for name in NAMES:
        tube = sine_result["payload"]["tubes"][name]
        witness = [c for c in sine_result["claims"] if c.get("parts") == "witness" and c["quantity"] == name]
        assert len(witness) == 2 * len(tube["cells"]) == 8
        for key, col in (("argmin", 0), ("argmax", 1)):
            for (a, b), inner, point in zip(tube["cells"], tube["inner"], tube[key], strict=True):
                assert a <= point["t"] <= b
                box = {**env.base_box, "u": interval("100"), "f": interval("1")}
                box |= {k: Interval(v) for k, v in point.items()}
                v = model.QUANTITIES[name].func(box)
                assert (float(v.hi) <= inner[0]) if col == 0 else (float(v.lo) >= inner[1]), (name, key, v, inner)


@pytest.mark.parametrize("name", NAMES)
def test_a_sine_cell_attained_end_no_part_reaches_is_not_verified(sine_result, name):
    # the attained lower end of cell 1 moved down to its claimed (outer) end: consistent
    # (inside the guaranteed range), and VERIFIED while attained ranges were informative
    r = copy.deepcopy(sine_result)
    tube = r["payload"]["tubes"][name]
    tube["inner"][1][0] = tube["outer"][1][0]
    report = results.verify(_reclaimed(r))
    assert not report.ok
    (bad,) = [v for v in report.verdicts if v.status != "holds"]
    assert f"{name} cell 1 attains its min end" in bad.label and bad.status in ("refuted", "unproved"), bad


def _coverage(r):
    return D.dynamics_coverage(results.parse_envelope(_reclaimed(r)))


def test_sine_witnesses_outside_their_cell_or_missing_are_rejected(sine_result):
    # what verify's coverage step reports (results.verify: a coverage problem REJECTS)
    r = copy.deepcopy(sine_result)
    tube = r["payload"]["tubes"]["uo_sine"]
    tube["argmax"][0]["t"] = tube["cells"][3][1]  # the upper end of cell 0 reached in cell 3
    assert any("payload.tubes.uo_sine.argmax[0].t = 1.0 is not in the cell" in p for p in _coverage(r).problems)
    r = copy.deepcopy(sine_result)
    r["payload"]["tubes"]["yhat_error_sine"]["argmin"][2]["rho_a"] = 5000.0  # a fixed parameter
    assert any("argmin[2] sets ['rho_a']: not declared tolerances nor t" in p for p in _coverage(r).problems)
    r = copy.deepcopy(sine_result)
    del r["payload"]["tubes"]["uo_sine"]["argmin"]
    assert any("payload.tubes.uo_sine.argmin: no witness point per cell" in p for p in _coverage(r).problems)
    report = results.verify(_rehashed_only(r))
    assert not report.ok and any("no witness point per cell" in p for p in report.problems)
    # the real result: no problem, and the statement says which attained ranges stay
    # informative, and why
    cov = _coverage(copy.deepcopy(sine_result))
    assert not cov.problems, cov.problems
    text = " ".join(cov.statement + cov.informative)
    assert "every cell of uo_sine, yhat_error_sine: each at its witness point" in text
    assert "attained (inner) ranges of the cells of G_db, G_phase, y_step (found at points" in text


def _rehashed_only(r):
    r["sha256"] = results.content_hash(r)
    return r
