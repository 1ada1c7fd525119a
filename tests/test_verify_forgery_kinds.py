"""``robustpiezo verify`` against forgeries of this session's result kinds (issue 11).

Each forgery keeps the documented content hash valid (a forger recomputes it) and
states something the result does not prove: the stored parameters or the units of a
dynamics result edited, its settings changed so that they no longer describe the tubes,
a calibrated result naming another observer or an unknown calibration field, an
attained range outside its guaranteed one, a side file declaring a huge array. Each
must be REJECTED (a coverage problem) or refused as malformed, never accepted; true
results (a TOML config with decimal settings) must verify.

The dynamics result is the real writer's on a tiny grid (4 step cells over one period,
3 Bode cells over half a decade each side), without the full-box refinement.
"""

from __future__ import annotations

import copy
import io
import json
import tracemalloc
import zipfile

import numpy as np
import pytest
from helpers import rehashed, tiny_dynamics_result

from robustpiezo import calibration, cli, dynamics, results
from robustpiezo.paving import storage

pytestmark = pytest.mark.filterwarnings("ignore::robustpiezo.errors.DepolarizationWarning")


@pytest.fixture(scope="module")
def dyn_result():
    return tiny_dynamics_result(time_cells=4, frequency_cells=3)


# cal_result: the session fixture of tests/conftest.py
_rehashed = rehashed  # tests/helpers.py


def _rejected(r, fragment):
    report = results.verify(_rehashed(r))
    assert not report.ok
    assert any(fragment in p for p in report.problems), report.problems


def test_the_real_results_verify(dyn_result, cal_result):
    for r in (dyn_result, cal_result):
        report = results.verify(r)
        assert report.ok, (report.problems, [v for v in report.verdicts if v.status != "holds"])


# ------------------------------------------------------------------ dynamics
def test_dynamics_stored_parameter_other_than_the_proved_box_is_rejected(dyn_result):
    # the claims are proved at the shared box's rho_a = 7800; the envelope says 5000
    r = copy.deepcopy(dyn_result)
    r["parameters"]["rho_a"] = 5000.0
    _rejected(r, "box.rho_a is not the stored value")
    # and a fixed input of the shared box moved away from its stored value
    r = copy.deepcopy(dyn_result)
    r["box"]["u"] = [0.0, 0.0]
    _rejected(r, "box.u is not the stored value")


@pytest.mark.parametrize(
    ("where", "edit"),
    [
        ("tubes.y_step", lambda p: p["tubes"]["y_step"].__setitem__("unit", "µm")),
        ("tubes.G_db", lambda p: p["tubes"]["G_db"].__setitem__("unit", "m")),
        ("modal.K", lambda p: p["modal"]["K"].__setitem__("unit", "µm/V")),
    ],
)
def test_dynamics_unit_other_than_the_quantity_s_is_rejected(dyn_result, where, edit):
    # the numbers are SI; a unit field that is not the quantity's would misread them by 1e6
    r = copy.deepcopy(dyn_result)
    edit(r["payload"])
    _rejected(r, f"payload.{where}.unit")


def test_dynamics_coordinate_other_than_the_quantity_s_is_rejected(dyn_result):
    r = copy.deepcopy(dyn_result)
    r["payload"]["tubes"]["G_phase"]["coordinate"] = "t"
    r["claims"] = dynamics.dynamics_claims(r["payload"])
    _rejected(r, "payload.tubes.G_phase.coordinate")


@pytest.mark.parametrize(
    ("key", "value", "fragment"),
    [
        ("periods", 20.0, "payload.tubes.y_step: the cells end at"),
        ("decades", 3.0, "payload.tubes.G_db: the cells span"),
        ("decades", 0.25, "payload.tubes.G_phase: the cells span"),
    ],
)
def test_dynamics_settings_that_do_not_describe_the_tubes_are_rejected(dyn_result, key, value, fragment):
    # the payload says "20 periods" (or 3 decades each side) over tubes of one period
    # (half a decade): every cell holds, the settings state what no claim proves
    r = copy.deepcopy(dyn_result)
    r["payload"]["settings"][key] = value
    r["claims"] = dynamics.dynamics_claims(r["payload"])
    _rejected(r, fragment)


@pytest.mark.parametrize(("key", "value"), [("periods", 20.0), ("periods", 0.5), ("decades", 0.25)])
def test_dynamics_settings_are_checked_against_verify_s_own_omega_r(dyn_result, key, value):
    # given.omega_r widened to [1, 1e9] rad/s (true: a looser claim that holds) used to
    # widen the settings check with it: "20 periods" over a tube of one was accepted by
    # the coverage. The check now uses verify's own enclosure over the declared box
    r = copy.deepcopy(dyn_result)
    r["payload"]["given"]["omega_r"] = [1.0, 1e9]
    r["payload"]["settings"][key] = value
    r["claims"] = dynamics.dynamics_claims(r["payload"])
    report = results.verify(_rehashed(r))
    pairs = zip(r["claims"], report.verdicts, strict=True)
    given = [v for c, v in pairs if c["label"].startswith("omega_r over the box")]
    assert [v.status for v in given] == ["holds"]  # the widened enclosure is true...
    assert not report.ok  # ...and buys nothing
    fragment = "payload.tubes.y_step: the cells end at" if key == "periods" else "payload.tubes.G_db: the cells span"
    assert any(fragment in p and "verify's own enclosure" in p for p in report.problems), report.problems


def test_dynamics_modal_attained_end_no_part_reaches_is_not_verified(dyn_result):
    # f_r's attained upper end raised to its guaranteed one (consistent with it, and
    # VERIFIED while attained ranges were informative): its witness point does not reach it
    r = copy.deepcopy(dyn_result)
    f_r = r["payload"]["modal"]["f_r"]
    f_r["inner"][1] = f_r["outer"][1]
    r["claims"] = dynamics.dynamics_claims(r["payload"])
    report = results.verify(_rehashed(r))
    bad = [v for v in report.verdicts if v.status != "holds"]
    assert [v.label for v in bad] == ["f_r attains its max end at payload.modal.f_r.argmax"], bad
    assert not report.ok


def test_dynamics_result_without_witness_points_is_rejected_not_malformed(dyn_result):
    # a result written before the attained ends were claimed (no argmin/argmax in modal):
    # well-formed (not exit 2), but its attained ranges are not covered: REJECTED
    r = copy.deepcopy(dyn_result)
    for e in r["payload"]["modal"].values():
        del e["argmin"], e["argmax"]
    r["claims"] = dynamics.dynamics_claims(r["payload"])
    _rejected(r, "payload.modal.f_r.argmin: no witness point for the attained range")


def test_dynamics_toml_settings_with_decimal_points_are_read(tmp_path):
    # TOML floats are read as exact Decimals: periods = 1.0 and decades = 0.5 are valid
    cfg = tmp_path / "d.toml"
    cfg.write_text("[dynamics]\nperiods = 1.0\ndecades = 0.5\nsine_duration = 0.25\ntime_cells = 3\n")
    _, settings = dynamics.load_config(str(cfg))
    assert (settings.periods, settings.decades, settings.sine_duration) == (1.0, 0.5, 0.25)
    assert all(type(v) is float for v in (settings.periods, settings.decades, settings.sine_duration))
    # what the writer stores reads back the same (the coverage compares them)
    assert dynamics.DynamicsSettings.from_mapping(dict(settings.__dict__)) == settings


# ------------------------------------------------------------------ calibrated observer
def test_calibrated_unknown_calibration_field_is_rejected(cal_result):
    r = copy.deepcopy(cal_result)
    r["resolution"]["calibration"]["drift_error"] = "0"  # claims nothing was proved about
    _rejected(r, "resolution.calibration: unknown field(s) ['drift_error']")


@pytest.mark.parametrize("path", [("observer",), ("reset_period", "observer")])
def test_calibrated_result_naming_another_observer_is_rejected(cal_result, path):
    # the claims are about yhat_error_calibrated: a payload that says the nominal
    # observer meets the spec for T* states what no claim proves
    r = copy.deepcopy(cal_result)
    node = r["payload"]
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = "nominal"
    _rejected(r, f"payload.{'.'.join(path)}")


@pytest.mark.parametrize(
    "path",
    [("yhat_error_m",), ("calibrated", "s0"), ("calibrated", "g0")],
)
def test_attained_range_outside_the_guaranteed_one_is_rejected(cal_result, path):
    # an attained (inner) range is a set of values the model takes: it must lie in the
    # proved outer enclosure, or the payload contradicts its own claim
    r = copy.deepcopy(cal_result)
    node = r["payload"]
    for key in path:
        node = node[key]
    lo, hi = node["outer"]
    node["inner"] = [lo - abs(lo) - 1.0, hi]
    _rejected(r, f"payload.{'.'.join(path)}: the attained range")


# ------------------------------------------------------------------ compact paving side file
def test_side_file_declaring_a_huge_array_is_refused_before_allocating_it(tmp_path):
    # a member whose .npy header declares 2**23 boxes (256 MB) but holds 64 bytes: the
    # declared member size is checked against the shape before any buffer is allocated
    arrays = {"inside": np.array([[[0.0, 1.0]]])}
    side = storage.write_side_file(tmp_path / "r.boxes.npz", arrays)
    refs = storage.side_references(arrays, side.name)
    big = (1 << 23, 1, 2)
    header = io.BytesIO()
    np.lib.format.write_array_header_1_0(header, {"descr": "<f8", "fortran_order": False, "shape": big})
    with zipfile.ZipFile(side) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    members["inside.npy"] = header.getvalue() + b"\0" * 64
    with zipfile.ZipFile(side, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    refs["inside"]["shape"] = list(big)
    result = {"payload": refs}
    tracemalloc.start()
    try:
        with pytest.raises(storage.SideFileError, match="truncated"):
            storage.read_side_file(result, tmp_path / "r.json")
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 16 * 2**20, peak  # far below the 256 MB the header declares


def test_calibrated_claims_still_cover_every_payload_number(cal_result):
    # the real result: the claims derived from its payload are the stored ones
    assert calibration.calibrated_claims(cal_result["resolution"], cal_result["payload"]) == cal_result["claims"]


# ------------------------------------------------------------------ format 1
def test_format1_field_of_the_wrong_type_is_malformed(tmp_path, capsys):
    # every envelope field is type-checked in format 1 too (exit 2, one line naming it)
    data = {
        "format": results.FORMAT,
        "format_version": 1,
        "kind": "paving",
        "robustpiezo_version": "0.1.0",
        "created": 5,
        "parameters": {},
        "tolerances": {},
        "resolution": None,
        "claims": [],
        "payload": {},
    }
    data["sha256"] = results.content_hash(data)
    path = tmp_path / "old.json"
    path.write_text(json.dumps(data))
    capsys.readouterr()
    assert cli.main(["verify", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "created = 5" in err and str(path) in err, err


# ------------------------------------------------------------------ tolerance front
_FRONT_SPEC = """name = "tiny front"
[synthesis]
L = { rel = ["0", "0.5"], eps = "0.05" }
hs = { abs = ["0", "20e-6"], eps = "5e-6" }
[[constraints]]
quantity = "y"
abs = true
at_least = "1e-4"
inputs = { u = "100" }
[[constraints]]
quantity = "f_r"
at_least = "440"
[parameters]
defaults = true
"""


@pytest.fixture(scope="module")
def front_result(tmp_path_factory):
    d = tmp_path_factory.mktemp("front")
    (d / "f.toml").write_text(_FRONT_SPEC)
    assert cli.main(["design", str(d / "f.toml"), "--json", str(d / "f.json")]) == 0
    return results.load_result(d / "f.json")


def _front_forged(r, edit):
    from robustpiezo import tolerances

    r = copy.deepcopy(r)
    p = r["payload"]
    edit(p)
    p["counterexamples"] = []  # (they would have to move with the spec; weaker without them)
    r["claims"] = tolerances.front_claims(p["spec"], p["front"]) + tolerances.counterexample_claims(p["spec"], [])
    return r


def test_the_real_front_verifies_and_states_its_requirements(front_result):
    report = results.verify(front_result)
    assert report.ok, (report.problems, [v for v in report.verdicts if v.status != "holds"])
    assert any(line.startswith("requirement 0: |y| in [1e-4, inf] (SI), u = 1e2") for line in report.statement)


@pytest.mark.parametrize("part", ["inputs", "over"])
def test_front_whose_requirement_fixes_a_tolerance_variable_is_rejected(front_result, part):
    # L and hs fixed at their nominal values in every requirement: each corner's claim no
    # longer varies them, so a front of L +- 50 %, hs +- 20 um "holds" for every part
    def edit(p):
        p["front"] = [["0.5", "2e-5"]]
        for r in p["spec"]["requirements"]:
            r[part].update({"L": "2e-2", "hs": "5e-5"} if part == "inputs" else {"L": ["2e-2"] * 2, "hs": ["5e-5"] * 2})

    r = _front_forged(front_result, edit)
    assert all(v.status == "holds" for v in results.verify(_rehashed(r)).verdicts)  # each claim is true...
    _rejected(r, f"payload.spec.requirements[0].{part}.L: L is a tolerance variable")  # ...the front is not


def _declared(r, name):
    lo, hi = (results.exact_value(x, name) for x in r["tolerances"][name])
    return lo, hi


@pytest.mark.parametrize("part", ["inputs", "over"])
def test_front_whose_requirement_narrows_a_declared_tolerance_is_rejected(front_result, part):
    # hal (a declared tolerance) fixed at its lower end, or taken over the lower half of
    # its range, in the f_r requirement: each corner's claim is then true over less than
    # the declared box, while the front states every part for every value of it
    lo, hi = _declared(front_result, "hal")

    def edit(p):
        r = p["spec"]["requirements"][1]
        enc = results.encode_exact
        r[part]["hal"] = enc(lo) if part == "inputs" else [enc(lo), enc((lo + hi) / 2)]

    r = _front_forged(front_result, edit)
    assert all(v.status == "holds" for v in results.verify(_rehashed(r)).verdicts)  # each claim is true...
    _rejected(r, f"payload.spec.requirements[1].{part}.hal = ")  # ...the front is not
    _rejected(r, "narrows the declared tolerance of hal")


def test_front_requirement_over_a_wider_range_than_the_declared_tolerance_is_accepted(front_result):
    # covering the declared tolerance is a stronger statement (here still true): no problem
    lo, hi = _declared(front_result, "hal")

    def edit(p):
        p["spec"]["requirements"][1]["over"]["hal"] = [results.encode_exact(lo * 99 / 100), results.encode_exact(hi)]

    r = _front_forged(front_result, edit)
    report = results.verify(_rehashed(r))
    assert not any("hal" in p for p in report.problems), report.problems


def test_front_listing_a_tolerance_variable_twice_is_rejected(front_result):
    # L listed again with tolerance 0 in every corner: each corner's parts keep the last
    # range of L (exact), so every claim holds with L fixed while the front states L +- r
    def edit(p):
        p["spec"]["variables"].append(dict(p["spec"]["variables"][0]))
        p["front"] = [[*c, "0"] for c in p["front"]]

    r = _front_forged(front_result, edit)
    assert all(v.status == "holds" for v in results.verify(_rehashed(r)).verdicts)
    _rejected(r, "payload.spec.variables[2] (L): L is already a tolerance variable")


def test_empty_front_is_rejected(front_result):
    # the writer refuses a spec infeasible at zero tolerance: a front has at least one
    # corner, and "front = []" (no claims to prove: every stored claim matches) is no result
    _rejected(_front_forged(front_result, lambda p: p.__setitem__("front", [])), "payload.front = []")


def test_synthesis_spec_narrowing_a_declared_tolerance_is_refused(tmp_path, capsys):
    spec = tmp_path / "f.toml"
    spec.write_text(_FRONT_SPEC.replace('at_least = "440"', 'at_least = "440"\nover = { hal = ["199e-6", "201e-6"] }'))
    capsys.readouterr()
    assert cli.main(["design", str(spec), "--json", str(tmp_path / "f.json")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "constraints[1].over.hal" in err and "narrows the declared tolerance" in err, err
    assert not (tmp_path / "f.json").exists()


def test_front_without_requirements_is_rejected(front_result):
    def edit(p):
        p["front"] = [["0.5", "2e-5"]]
        p["spec"]["requirements"] = []

    _rejected(_front_forged(front_result, edit), "a front needs at least one requirement")


def test_front_requirement_abs_of_the_wrong_type_is_rejected(front_result):
    _rejected(
        _front_forged(front_result, lambda p: p["spec"]["requirements"][0].__setitem__("abs", "yes")),
        "requirements[0].abs = 'yes': must be true or false",
    )


def test_front_observer_designed_on_other_values_is_rejected(front_result):
    # the observer_error claims design the observer on payload.spec.observer_nominal: it
    # must be the declared values (rho_a = 7800 stored; 5000 claims another observer)
    def edit(p):
        p["spec"]["observer_nominal"] = {
            **{k: float(results.exact_value(x, k)) for k, x in front_result["parameters"].items()},
            **{
                k: float((results.exact_value(lo, k) + results.exact_value(hi, k)) / 2)
                for k, (lo, hi) in front_result["tolerances"].items()
            },
            "rho_a": 5000.0,
        }

    _rejected(_front_forged(front_result, edit), "observer_nominal differs from the declared values for ['rho_a']")


# ------------------------------------------------------------------ observer error
@pytest.fixture(scope="module")
def obs_result(tmp_path_factory):
    d = tmp_path_factory.mktemp("obs")
    (d / "c.toml").write_text("[observer]\nT = 2\nhorizon_max = 40\nslabs = 4\n")
    path = d / "obs.json"
    argv = ["observer", "--config", str(d / "c.toml"), "--plot", str(d / "e.png"), "--json", str(path)]
    assert cli.main(argv) == 0
    return results.load_result(path)


def test_observer_envelope_other_than_the_settings_slabs_is_rejected(obs_result):
    from robustpiezo.observer_error import observer_claims

    r = copy.deepcopy(obs_result)
    assert len(r["payload"]["envelope"]) == 4 and results.verify(r).ok
    # two slabs merged into one (their hull): true, but not the settings' 4 slabs
    e = r["payload"]["envelope"]
    a, b = e[0], e[1]
    e[0:2] = [
        {
            "t": [a["t"][0], b["t"][1]],
            "outer": [min(a["outer"][0], b["outer"][0]), max(a["outer"][1], b["outer"][1])],
            "inner": a["inner"],
        }
    ]
    r["claims"] = observer_claims(r["parameters"], r["resolution"], r["payload"])
    _rejected(r, "payload.envelope: 3 slabs, not the settings' 4 equal slabs")


# ------------------------------------------------------------------ a true paving verify refused
def test_paving_with_outside_proofs_over_the_default_tolerances_verifies(tmp_path, capsys):
    # the default box's uncertain parameters are not in alphabetical order; the JSON
    # stores objects sorted: the outside proofs' point columns must follow one order
    spec = tmp_path / "s.toml"
    spec.write_text(
        'name = "f_r only"\n[variables]\nL = { range = ["10e-3", "30e-3"], eps = "1e-3" }\n'
        'hs = { choices = ["9e-6", "28e-6", "52e-6"] }\n[[constraints]]\nquantity = "f_r"\nat_least = "400"\n'
        "[parameters]\ndefaults = true\n"
    )
    path = tmp_path / "p.json"
    assert cli.main(["design", str(spec), "--workers", "1", "--json", str(path)]) == 0
    r = results.load_result(path)
    nominal = list(r["payload"]["spec"]["nominal"])
    assert len(nominal) > 2 and len(r["payload"]["outside_proof_0"]) > 0
    capsys.readouterr()
    assert cli.main(["verify", str(path)]) == 0, capsys.readouterr().out
    # its inside boxes dropped (counts, volume, best box updated): every statement left is
    # true, but the paving says it is complete while part of the design box is unclassified
    assert r["payload"]["complete"] is True and r["payload"]["counts"]["inside"] > 0
    r["payload"].update(inside=[], inside_margin=[], inside_volume=0.0, best_inside_box=None)
    r["payload"]["counts"]["inside"] = 0
    _rejected(r, "payload.complete is true but the boxes' volumes add up to")
