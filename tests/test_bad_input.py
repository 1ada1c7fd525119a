"""Bad input, everywhere a user types something: one test per row of docs/bad-input.md.

Each test asserts the documented outcome: the error type, and that the message names
the field (and its value or unit) so the user can fix it. Rows whose current outcome
is wrong (accepted silently, or refused without naming the field) are strict xfail
tests: they document the gap and start failing (so the marker must go) once fixed.
The kernel's own bad input (lo > hi, NaN bounds, ...) is covered by the kernel's tests.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

from robustpiezo import cli, model, parameters
from robustpiezo.errors import InputError, SensorInsensitive
from robustpiezo.intervals import Interval
from robustpiezo.uncertainty import ToleranceSet

# ------------------------------------------------------------------ TOML tolerance configs

TOML_REFUSED = {
    # id: (TOML text, words the message must contain)
    "toml-unknown-parameter": ('[parameters]\nhxx = "1e-6"\n', ["hxx", "unknown parameter"]),
    "toml-unknown-key": ('[parameters]\nhal = { nominal = "150e-6", tol = "2e-6" }\n', ["hal", "tol", "unknown key"]),
    "toml-unit-key": ('[parameters]\nhal = { nominal = "150e-6", unit = "um" }\n', ["hal", "unit", "unknown key"]),
    "toml-unit-in-value": ('[parameters]\nhal = "150 um"\n', ["hal", "150 um", "not a decimal"]),
    "toml-missing-value": ('[parameters]\nhal = { nominal = "" }\n', ["hal", "not a decimal"]),
    "toml-lo-gt-hi": ('[parameters]\nhal = { interval = ["152e-6", "148e-6"] }\n', ["hal", "152e-6", "empty"]),
    "toml-interval-not-pair": ('[parameters]\nhal = { interval = ["1e-6", "2e-6", "3e-6"] }\n', ["hal", "[lo, hi]"]),
    "toml-bare-list": ('[parameters]\nhal = ["1e-6", "2e-6"]\n', ["hal", "interval"]),
    "toml-nan": ("[parameters]\nhal = nan\n", ["hal", "finite"]),
    "toml-nan-string": ('[parameters]\nhal = "nan"\n', ["hal", "finite"]),
    "toml-inf": ("[parameters]\nhal = inf\n", ["hal", "finite"]),
    "toml-boolean": ("[parameters]\nhal = true\n", ["hal", "boolean"]),
    "toml-negative-thickness": ('[parameters]\nhal = "-150e-6"\n', ["hal", "m", "> 0"]),
    "toml-thickness-reaches-zero": ('[parameters]\nhs = { interval = ["0", "1e-6"] }\n', ["hs", "m", "> 0"]),
    "toml-negative-tolerance": ('[parameters]\nhal = { abs = "-2e-6" }\n', ["hal", "-2e-6", ">= 0"]),
    "toml-two-tolerances": ('[parameters]\nhal = { abs = "1e-6", rel = 0.1 }\n', ["hal", "at most one"]),
    "toml-exact-false": ("[parameters]\nhal = { exact = false }\n", ["hal", "exact"]),
    "toml-nominal-outside-interval": (
        '[parameters]\nhal = { interval = ["1e-6", "2e-6"], nominal = "5e-6" }\n',
        ["hal", "5e-6", "outside"],
    ),
    "toml-rel-sign-change": ("[parameters]\nRp = { rel = 1.5 }\n", ["Rp", "ohm"]),
    "toml-syntax-error": ("[parameters\nhal = 1\n", ["invalid TOML", "line 1"]),
    "toml-parameters-not-table": ("parameters = 3\n", ["parameters", "table"]),
}


@pytest.mark.parametrize("row", sorted(TOML_REFUSED))
def test_toml_refused(row):
    text, words = TOML_REFUSED[row]
    with pytest.raises(InputError) as err:
        ToleranceSet.from_toml(text)
    for w in words:
        assert w in str(err.value), (row, str(err.value))


def test_toml_missing_file(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(InputError, match="file not found") as err:
        ToleranceSet.from_toml(str(missing))
    assert str(missing) in str(err.value)


def test_toml_error_names_the_file(tmp_path):
    # The issue asks for "file and key" in TOML errors; the key is named, the file is not.
    path = tmp_path / "tol.toml"
    path.write_text('[parameters]\nhal = { abs = "-2e-6" }\n')
    with pytest.raises(InputError) as err:
        ToleranceSet.from_toml(str(path))
    assert str(path) in str(err.value)


def test_toml_misspelt_table():
    with pytest.raises(InputError, match="paramters"):
        ToleranceSet.from_toml('[paramters]\nhal = "150e-6"\n')


def test_toml_wrong_unit_magnitude():
    # a 150 m thick PZT layer is a unit mistake (um typed as m); no plausibility check yet
    with pytest.raises(InputError, match="hal"):
        ToleranceSet.from_toml("[parameters]\nhal = { nominal = 150, abs = 2 }\n")


def test_toml_empty_spec_keeps_the_default():
    # {} is legal: the default declaration is kept (documented behaviour, not an error)
    ts = ToleranceSet.from_toml("[parameters]\nhal = {}\n")
    assert ts["hal"].interval().contains(150e-6)


# ------------------------------------------------------------------ model API calls

P = parameters.nominal()
Y = model.QUANTITIES["y"].func


def _refused(exc_type, fn, *words):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(exc_type) as err:
            fn()
    for w in words:
        assert w in str(err.value), str(err.value)


def test_api_negative_thickness():
    _refused(InputError, lambda: Y({**P, "hal": -1e-4}), "hal", "-0.0001", "m", "> 0")


def test_api_nan_thickness():
    _refused(InputError, lambda: Y({**P, "hal": math.nan}), "hal", "nan", "m")


def test_api_zero_compliance():
    _refused(InputError, lambda: Y({**P, "s11a": 0.0}), "s11", "m^2/N")


def test_api_interval_thickness_reaching_zero():
    _refused(InputError, lambda: Y({**P, "hs": Interval(-1e-6, 1e-6)}), "hs", "m")


def test_api_time_beyond_leakage_constant():
    _refused(InputError, lambda: model.QUANTITIES["uo"].func({**P, "t": 1e5}), "t", "s", "Rp*Cp")


def test_api_symmetric_stack_observer_gain():
    _refused(SensorInsensitive, lambda: model.QUANTITIES["observer_gain"].func(P), "dp contains 0")


def test_api_unknown_quantity():
    _refused(KeyError, lambda: model.evaluate("nope", P), "nope", "known")


def test_api_unknown_parameter_override():
    _refused(KeyError, lambda: parameters.nominal(foo=1.0), "foo")


def test_api_missing_parameter():
    _refused(KeyError, lambda: Y({k: v for k, v in P.items() if k != "hal"}), "missing parameter 'hal'", "(m")


def test_api_mismatched_interval_shapes():
    _refused(
        ValueError,
        lambda: Y({**P, "hal": Interval(np.full(3, 1e-4)), "hah": Interval(np.full(2, 2e-4))}),
        "shape",
        "hal (3,)",
        "hah (2,)",
    )


def test_api_infinite_length():
    _refused(InputError, lambda: Y({**P, "L": math.inf}), "L", "m", "finite")


def test_api_string_value():
    _refused(TypeError, lambda: Y({**P, "hal": "150e-6"}), "hal", "(m)")


def test_api_boolean_value():
    _refused(TypeError, lambda: Y({**P, "hal": True}), "hal")


def test_api_mismatched_array_shapes():
    _refused(ValueError, lambda: Y({**P, "hal": np.full(3, 1e-4), "hah": np.full(2, 2e-4)}), "hal (3,)", "hah (2,)")


# ------------------------------------------------------------------ paving (design variables)


def test_paving_eps_not_positive():
    paving = pytest.importorskip("robustpiezo.paving")
    for eps in (0.0, -1e-6, math.nan):
        with pytest.raises(ValueError, match="eps"):
            paving.Variable("hs", 5e-6, 100e-6, eps=eps, unit="m")


# ------------------------------------------------------------------ command line


def _cli(*argv):
    """Run the real entry point in a subprocess: status, stdout, stderr."""
    r = subprocess.run(
        [sys.executable, "-m", "robustpiezo.cli", *argv], capture_output=True, text=True, timeout=60, check=False
    )
    return r.returncode, r.stdout, r.stderr


@pytest.mark.parametrize(
    "argv",
    [["no-such-command"], [], ["demo", "--bogus"]],
    ids=["cli-unknown-command", "cli-no-command", "cli-unknown-option"],
)
def test_cli_usage_errors(argv):
    status, _, err = _cli(*argv)
    assert status == 2
    assert "Traceback" not in err


def _verify_available() -> bool:
    return "verify" in cli.COMMANDS


@pytest.mark.skipif(not _verify_available(), reason="verify command not registered")
def test_cli_verify_missing_file(tmp_path):
    status, _, err = _cli("verify", str(tmp_path / "none.json"))
    assert status == 2 and "Traceback" not in err and "none.json" in err


@pytest.mark.skipif(not _verify_available(), reason="verify command not registered")
def test_cli_verify_not_json(tmp_path):
    path = tmp_path / "r.json"
    path.write_text("{ not json")
    status, _, err = _cli("verify", str(path))
    assert status == 2 and "Traceback" not in err and "JSON" in err


@pytest.mark.skipif(not _verify_available(), reason="verify command not registered")
def test_cli_verify_not_an_envelope(tmp_path):
    path = tmp_path / "r.json"
    path.write_text(json.dumps({"hello": 1}))
    status, _, err = _cli("verify", str(path))
    assert status == 2 and "Traceback" not in err and "format" in err


# ------------------------------------------------------------------ design, observer, paper commands


def test_cli_design_bad_spec_exits_2_naming_file_and_key(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(
        'name = "bad"\n[variables]\nL = { range = ["30e-3", "5e-3"], eps = "1e-3" }\n'
        '[[constraints]]\nquantity = "f_r"\nat_least = "400"\n'
    )
    out = tmp_path / "paving.json"
    status, _, err = _cli("design", str(spec), "--json", str(out))
    assert status == 2 and "Traceback" not in err
    assert str(spec) in err and "variables.L" in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["spec.toml"]


def test_cli_design_unknown_eps_variable_exits_2():
    status, _, err = _cli("design", "--eps", "Q=1e-3")
    assert status == 2 and "Traceback" not in err and "Q" in err and "known" in err


def test_cli_design_too_fine_eps_refused_before_work():
    status, _, err = _cli("design", "--eps", "L=1e-12", "--eps", "h=1e-13")
    assert status == 2 and "Traceback" not in err and "eps" in err


def test_cli_design_negative_workers_exits_2():
    status, _, err = _cli("design", "--workers", "-1")
    assert status == 2 and "Traceback" not in err and "--workers" in err


def test_cli_observer_missing_config_exits_2(tmp_path):
    status, _, err = _cli("observer", "--config", str(tmp_path / "none.toml"), "--no-plot")
    assert status == 2 and "Traceback" not in err and "none.toml" in err


def test_cli_paper_unwritable_output_exits_2(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    status, _, err = _cli("paper", "--quick", "--out", str(blocker / "sub"))
    assert status == 2 and "Traceback" not in err
    assert blocker.read_text() == "not a directory"
