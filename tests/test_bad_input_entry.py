"""Bad input at every entry point (issue 12, section 1): refused before any work, named.

One test (or parametrize id) per row of docs/bad-input.md, sections "Shared parsing",
"Design specs (every field)", "Observer config", "Command line (arguments, outputs,
faults)" and "Model API (plausible ranges)". Each asserts the refusal, that the message
names the field and the value, and for the command line: exit 2, one line, no
traceback, no output file.
"""

from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
from fractions import Fraction

import numpy as np
import pytest
from guards import forbid, never_opened, no_huge_expansion
from helpers import SMALL_SPEC, one_line_error, run_cli
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robustpiezo import design, files, inputs, model, parameters, uncertainty
from robustpiezo.bounds import bound
from robustpiezo.errors import InputError, RobustPiezoError
from robustpiezo.intervals import Interval
from robustpiezo.observer_error import ObserverAnalysis, ObserverSettings, load_config
from robustpiezo.uncertainty import ToleranceSet

_cli, _one_line_error = run_cli, one_line_error  # tests/helpers.py (timeout: a hang guard only)


# ------------------------------------------------------------------ shared parsing


@pytest.mark.parametrize(
    ("value", "words"),
    [
        ("1e999999999", ["exponent"]),
        ("-1e-999999999", ["exponent"]),
        ("1e400", ["float range"]),
        ("1.8e308", ["float range"]),
        ("9" * 1_000_000, ["longer than", "1000000 characters"]),
        (True, ["boolean"]),
        ("nan", ["finite"]),
        ("-inf", ["finite"]),
        (float("inf"), ["finite"]),
        ([1, 2], ["must be a number", "list"]),
        (10**400, ["float range"]),
    ],
    ids=[
        "huge-exp",
        "tiny-exp",
        "1e400",
        "beyond-max",
        "1MB-string",
        "bool",
        "nan",
        "-inf",
        "float-inf",
        "list",
        "bigint",
    ],
)
def test_exact_number_refuses_fast(value, words, monkeypatch):
    # "fast" as a property: the refusal comes before any exact expansion of the number
    # (Fraction("1e999999999") builds a billion-digit integer: the hang is the bug)
    expanded = no_huge_expansion(monkeypatch, inputs)
    with pytest.raises(InputError) as err:
        inputs.exact_number(value, "field", "value", "m")
    assert expanded == []
    for w in ["field", *words]:
        assert w in str(err.value), str(err.value)
    assert len(str(err.value)) < 400  # a 1 MB value is shortened in the message


def test_exact_number_keeps_exact_decimals():
    assert inputs.exact_number("320e-12", "d") == Fraction(320, 10**12)
    assert inputs.exact_number("1e308", "x") == 10**308
    assert inputs.exact_number(0.1, "x") == Fraction(0.1)


@pytest.mark.parametrize(
    ("value", "words"),
    [(["2", "1"], ["lo < hi"]), (["1", "1"], ["zero-width"]), ("1", ["[lo, hi]"]), (["1", "2", "3"], ["[lo, hi]"])],
    ids=["inverted", "zero-width", "scalar", "triple"],
)
def test_exact_range_refused(value, words):
    with pytest.raises(InputError) as err:
        inputs.exact_range(value, "r", "m")
    for w in ["r", *words]:
        assert w in str(err.value)


def test_bounded_read_refuses_special_files(tmp_path, monkeypatch):
    # a read of /dev/zero never ends, an open of a fifo waits for a writer: both are
    # refused from their stat, never opened
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    opened = never_opened(monkeypatch, "/dev/zero", fifo)
    with pytest.raises(InputError, match="not a regular file"):
        inputs.read_bytes_bounded("/dev/zero", "config")
    with pytest.raises(InputError, match="not a regular file"):
        inputs.read_bytes_bounded(fifo, "config")
    assert opened == []
    with pytest.raises(InputError, match="directory"):
        inputs.read_bytes_bounded(tmp_path, "config")
    with pytest.raises(InputError, match="empty path"):
        inputs.read_bytes_bounded("", "config")
    big = tmp_path / "big.toml"
    big.write_bytes(b"#" * (inputs.MAX_FILE_BYTES + 1))
    with pytest.raises(InputError, match="bytes"):
        inputs.read_bytes_bounded(big, "config")


def test_toml_giant_integer_and_deep_nesting_refused():
    for text in ("[parameters]\nhal = " + "1" * 5000 + "\n", "[parameters]\nhal = " + "[" * 5000 + "\n"):
        with pytest.raises(InputError, match="invalid TOML"):
            ToleranceSet.from_toml(text)


def test_non_utf8_config_names_the_file(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(b"[parameters]\n# caf\xe9\n")
    with pytest.raises(InputError) as err:
        load_config(path)
    assert str(path) in str(err.value) and "UTF-8" in str(err.value)


# ------------------------------------------------------------------ design specs

GOOD = (
    SMALL_SPEC  # tests/helpers.py; [parameters] is its last table
    + """s11a = { rel = "0.05" }
[paving]
param_splits = { s11a = 2 }
"""
)

SPEC_REFUSED = {
    # id: ((old, new) edit of GOOD, words the message must contain besides the file name)
    "range-huge-exponent": (('["5e-3", "30e-3"]', '["5e-3", "1e999999999"]'), ["variables.L.range[1]", "exponent"]),
    "range-1e400": (('["5e-3", "30e-3"]', '["5e-3", 1e400]'), ["variables.L.range[1]", "float range"]),
    "range-negative": (('["5e-3", "30e-3"]', '["-5e-3", "30e-3"]'), ["variables.L.range", "> 0"]),
    "range-zero-width": (('["5e-3", "30e-3"]', '["5e-3", "5e-3"]'), ["variables.L.range", "zero-width"]),
    "range-wrong-unit": (('["50e-6", "300e-6"]', '["50", "300"]'), ["variables.h.range", "plausible", "SI"]),
    "eps-huge-exponent": (('eps = "1e-3"', 'eps = "1e-999999999"'), ["variables.L.eps", "exponent"]),
    "eps-1e400": (('eps = "1e-3"', 'eps = "1e400"'), ["variables.L.eps"]),
    "eps-bool": (('eps = "1e-3"', "eps = true"), ["variables.L.eps", "boolean"]),
    "choices-negative": (('range = ["5e-3", "30e-3"], eps = "1e-3"', 'choices = ["-5e-3", "1e-2"]'), ["choices[0]"]),
    "choices-with-range": (('eps = "1e-3"', 'eps = "1e-3", choices = ["1e-2"]'), ["variables.L", "not both"]),
    "choices-1e400": (('range = ["5e-3", "30e-3"], eps = "1e-3"', "choices = [1e400]"), ["choices[0]"]),
    "choices-not-list": (('range = ["5e-3", "30e-3"], eps = "1e-3"', "choices = 3"), ["variables.L.choices"]),
    "display-wrong-unit": (('display = "mm"', 'display = "pF"'), ["variables.L.display", "m"]),
    "sets-not-list": (('sets = ["hah", "hal"]', 'sets = "hah"'), ["variables.h.sets"]),
    "variable-not-table": (
        ('L = { range = ["5e-3", "30e-3"], eps = "1e-3", display = "mm" }', "L = 3"),
        ["variables.L"],
    ),
    "at-least-huge-exponent": (('at_least = "400"', 'at_least = "1e999999999"'), ["constraints[1].at_least"]),
    "at-least-1e400": (('at_least = "400"', "at_least = 1e400"), ["constraints[1].at_least"]),
    "at-least-bool": (('at_least = "400"', "at_least = false"), ["constraints[1].at_least", "boolean"]),
    "abs-string": (("abs = true", 'abs = "no"'), ["constraints[0].abs", "true or false"]),
    "abs-int": (("abs = true", "abs = 1"), ["constraints[0].abs", "true or false"]),
    "within-and-at-least": (
        ('at_least = "400"', 'at_least = "400"\nwithin = ["1", "2"]'),
        ["constraints[1]", "not both"],
    ),
    "within-inverted": (('at_least = "400"', 'within = ["2", "1"]'), ["constraints[1].within"]),
    "input-is-variable": (
        ('inputs = { u = "100" }', 'inputs = { u = "100", hah = "1e-4" }'),
        ["constraints[0]", "hah"],
    ),
    "input-implausible": (
        ('inputs = { u = "100" }', 'inputs = { u = "1e9" }'),
        ["constraints[0].inputs.u", "plausible"],
    ),
    "input-negative-thickness": (
        ('inputs = { u = "100" }', 'inputs = { u = "100", hs = "-5e-5" }'),
        ["inputs.hs", "> 0"],
    ),
    "input-unknown": (('inputs = { u = "100" }', 'inputs = { uu = "100" }'), ["constraints[0].inputs", "uu"]),
    "inputs-not-table": (('inputs = { u = "100" }', "inputs = 3"), ["constraints[0].inputs", "table"]),
    "inputs-list": (('inputs = { u = "100" }', 'inputs = ["u"]'), ["constraints[0].inputs", "table"]),
    "over-scalar": (('inputs = { u = "100" }', 'over = { u = "100" }'), ["constraints[0].over.u", "[lo, hi]"]),
    "over-also-input": (('inputs = { u = "100" }', 'inputs = { u = "100" }\nover = { u = ["0", "1"] }'), ["over.u"]),
    "constraints-not-list": (('[[constraints]]\nquantity = "f_r"\nat_least = "400"\n', "constraints = 3\n"), []),
    "defaults-string": (("defaults = false", 'defaults = "false"'), ["parameters.defaults", "true or false"]),
    "parameters-huge-exponent": (('s11a = { rel = "0.05" }', 's11a = { rel = "1e999999999" }'), ["s11a"]),
    "paving-unknown-key": (
        ("param_splits = { s11a = 2 }", "param_splits = { s11a = 2 }\nsplits = 3"),
        ["paving.splits"],
    ),
    "param-splits-unknown": (("param_splits = { s11a = 2 }", "param_splits = { nope = 2 }"), ["param_splits", "nope"]),
    "param-splits-bool": (("param_splits = { s11a = 2 }", "param_splits = { s11a = true }"), ["param_splits.s11a"]),
    "param-splits-not-uncertain": (("param_splits = { s11a = 2 }", "param_splits = { w = 2 }"), ["param_splits.w"]),
    "param-splits-huge": (("param_splits = { s11a = 2 }", "param_splits = { s11a = 1000000000 }"), ["s11a", "1048576"]),
    "param-splits-product": (
        ("param_splits = { s11a = 2 }", "param_splits = { s11a = 1000, d31a = 1000 }"),
        ["param_splits", "1000000 sub-boxes", "GiB of memory", "allowed"],
    ),
    "name-1MB": (('name = "t"', 'name = "' + "x" * 1_000_000 + '"'), ["name", "characters"]),
    "top-level-unknown": (('name = "t"', 'name = "t"\nnmae = "u"'), ["nmae"]),
}


@pytest.mark.parametrize("row", sorted(SPEC_REFUSED))
def test_spec_field_refused_naming_file_and_key(tmp_path, row, monkeypatch):
    (old, new), words = SPEC_REFUSED[row]
    assert old in GOOD, row
    path = tmp_path / "spec.toml"
    path.write_text(GOOD.replace(old, new, 1))
    # refused before any work: no huge exact expansion (the hang of "1e999999999"), and
    # loading never builds the paving problem (the sub-boxes of param_splits)
    expanded = no_huge_expansion(monkeypatch, inputs, design, uncertainty)
    problems = forbid(monkeypatch, design.DesignSpec, "problem")
    with pytest.raises(design.SpecError) as err:
        design.load(path)
    assert expanded == [] and problems == []
    msg = str(err.value)
    assert str(path) in msg, msg
    for w in words:
        assert w in msg, (row, msg)
    assert len(msg) < 2000


def test_good_spec_still_loads(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text(GOOD)
    spec = design.load(path)
    assert spec.param_splits == {"s11a": 2}
    assert spec.requirements[0].inputs == {"u": 100}


def test_spec_from_dev_zero_refused_fast(monkeypatch):
    opened = never_opened(monkeypatch, "/dev/zero")  # its read never ends
    with pytest.raises(design.SpecError, match="not a regular file"):
        design.load("/dev/zero")
    assert opened == []


# ------------------------------------------------------------------ observer config

OBS_REFUSED = {
    "ymax-2m": ("[observer]\nymax = 2\n", ["[observer].ymax", "plausible"]),
    "T-huge-exponent": ('[observer]\nT = "1e999999999"\n', ["[observer].T", "exponent"]),
    "T-1e400": ("[observer]\nT = 1e400\n", ["[observer].T", "float range"]),
    "spec-negative": ('[observer]\nspec = "-1e-6"\n', ["[observer].spec", "> 0"]),
    "slabs-bool": ("[observer]\nslabs = true\n", ["[observer].slabs", "integer"]),
    "t-in-parameters": ('[parameters]\nt = "5"\n', ["[parameters].t", "[observer]"]),
    "y-in-parameters": ('[parameters]\ny = "1e-4"\n', ["[parameters].y"]),
    "F-in-parameters": ('[parameters]\nF = "1e-3"\n', ["[parameters].F"]),
    "observer-not-table": ("observer = 3\n", ["[observer]", "table"]),
    "unknown-setting": ("[observer]\nymx = 1e-4\n", ["ymx", "unknown setting"]),
    "T-beyond-leakage": ("[observer]\nT = 5000\nhorizon_max = 6000\n", ["[observer].T", "Rp*Cp"]),
    "horizon-beyond-leakage": ("[observer]\nhorizon_max = 3000\n", ["[observer].horizon_max", "Rp*Cp"]),
    "tolerance-huge-exponent": ('[parameters]\nhal = { abs = "1e999999999" }\n', ["[parameters].hal", "exponent"]),
}


@pytest.mark.parametrize("row", sorted(OBS_REFUSED))
def test_observer_config_refused_naming_file_and_key(tmp_path, row):
    text, words = OBS_REFUSED[row]
    path = tmp_path / "obs.toml"
    path.write_text(text)
    with pytest.raises(InputError) as err:
        load_config(path)
    msg = str(err.value)
    assert str(path) in msg, msg
    for w in words:
        assert w in msg, (row, msg)


def test_observer_settings_python_refused():
    with pytest.raises(InputError, match="ymax"):
        ObserverSettings(ymax=Fraction(2))
    with pytest.raises(InputError, match="slabs"):
        ObserverSettings(slabs=0)


# ------------------------------------------------------------------ command line


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["design", "--max-seconds", "nan"], ["--max-seconds", "finite"]),
        (["design", "--max-seconds", "-1"], ["--max-seconds", "> 0"]),
        (["design", "--max-seconds", "1e400"], ["--max-seconds"]),
        (["design", "--max-seconds", "1e999"], ["--max-seconds", "exponent"]),
        (["design", "--max-seconds", "0"], ["--max-seconds", "> 0"]),
        (["design", "--max-seconds", "-0.5"], ["--max-seconds", "> 0"]),
        (["design", "--max-seconds", "inf"], ["--max-seconds", "finite"]),
        (["design", "--max-seconds", "two"], ["--max-seconds", "not a decimal number"]),
        (["design", "--eps", "L=1e400"], ["--eps L"]),
        (["design", "--eps", "L=1e999999999"], ["--eps L", "exponent"]),
        (["design", "--eps", "L=-1"], ["--eps L", "> 0"]),
        (["design", "--workers", "1000000"], ["--workers"]),
        (["design", "--workers", "x"], ["--workers"]),
        (["design", "--axes", "L,h"], ["--axes", "--plot"]),
        (["design", "--plot", "p.png", "--axes", "L,q"], ["--axes"]),
        (["design", "--plot", "p.nosuchformat"], ["--plot", "format"]),
        (["design", "--json", "/dev/null"], ["--json", "special file"]),
        (["design", "--json", "/dev/full"], ["--json", "special file"]),
        (["design", "--json", "no/such/dir/out.json"], ["--json", "does not exist"]),
        (["design", "--json", "."], ["--json", "directory"]),
        (["design", "/dev/zero"], ["/dev/zero", "regular file"]),
        (["observer", "--config", "/dev/zero"], ["/dev/zero", "regular file"]),
        (["observer", "--config", ""], ["config", "empty path"]),
        (["observer", "--plot", "/dev/null"], ["--plot", "special file"]),
        (["observer", "--no-plot", "--json", "/dev/full"], ["--json", "special file"]),
        (["observer", "--plot", "e.nosuchformat"], ["--plot", "format"]),
        (["observer", "--json", "/dev/full"], ["--json", "special file"]),
        (["observer", "--json", "nodir/r.json"], ["--json", "does not exist"]),
        (["design", "--json", "o.json", "--plot", "p.nosuchformat"], ["--plot", "format"]),
        (["design", "--json", "o.json", "--plot", "o.json"], ["--plot", "another output"]),
        (["paper", "--out", ""], ["--out"]),
        (["design", "--bogus"], ["--bogus"]),
    ],
    ids=lambda v: " ".join(v) if isinstance(v, list) and v and v[0] in ("design", "observer", "paper") else "",
)
def test_cli_refuses_before_work_in_one_line(tmp_path, argv, words, monkeypatch, capsys):
    # in this process, so that "before work" is a property: the paving, the observer
    # analysis and the paper's figures are never started (each would take seconds to
    # minutes), and nothing is written
    from robustpiezo import cli, observer_error, reproduce

    started = [
        forbid(monkeypatch, design, "solve"),
        forbid(monkeypatch, observer_error, "ObserverAnalysis"),
        forbid(monkeypatch, reproduce, "main"),
    ]
    monkeypatch.chdir(tmp_path)
    try:
        status = cli.main(argv)
    except SystemExit as exc:  # argparse's one-line error (cli._Parser) exits 2
        status = exc.code
    _one_line_error(status, capsys.readouterr().err, *words)
    assert all(calls == [] for calls in started)
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # nothing written


def test_eps_of_a_discrete_variable_refused(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(
        GOOD.replace('h = { range = ["50e-6", "300e-6"], eps = "10e-6",', 'h = { choices = ["1e-4", "2e-4"],')
    )
    status, _, err = _cli("design", str(spec), "--eps", "h=1e-6", cwd=tmp_path)
    _one_line_error(status, err, "--eps h", "discrete")


def test_fifo_output_refused_and_kept(tmp_path):
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    status, _, err = _cli("design", "--json", str(fifo), cwd=tmp_path)
    _one_line_error(status, err, "--json", "special file")
    assert fifo.is_fifo()


def test_symlink_output_is_written_through(tmp_path):
    target = tmp_path / "real.txt"
    target.write_text("old")
    link = tmp_path / "link.txt"
    link.symlink_to(target)
    files.write_text(link, "new")
    assert link.is_symlink() and target.read_text() == "new"


def test_existing_file_keeps_its_permissions(tmp_path):
    path = tmp_path / "out.json"
    path.write_text("old")
    os.chmod(path, 0o640)
    files.write_text(path, "new")
    assert (os.stat(path).st_mode & 0o777) == 0o640


def test_disk_full_names_the_file_and_leaves_no_part(tmp_path, monkeypatch):
    old = tmp_path / "a.json"
    old.write_text("complete")
    real_fsync = os.fsync

    def full(fd):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(files.OutputError) as err:
        with files.transaction():
            files.write_text(old, "new")
            files.write_text(tmp_path / "b.png", "fig")
    monkeypatch.setattr(os, "fsync", real_fsync)
    assert "a.json" in str(err.value) and "disk full" in str(err.value)
    assert old.read_text() == "complete"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]  # no b.png, no temporary


def test_failed_transaction_writes_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with files.transaction():
            files.write_text(tmp_path / "a.json", "x")
            raise RuntimeError("plot failed")
    assert list(tmp_path.iterdir()) == []


def test_paper_on_full_disk_leaves_no_half_set(tmp_path, monkeypatch):
    from robustpiezo import reproduce

    calls = []
    real = files._write_temporary

    def fail_sixth(target, shown, data):
        calls.append(target)
        if len(calls) == 6:
            raise files.OutputError(f"{shown}: not written (disk full)")
        return real(target, shown, data)

    monkeypatch.setattr(files, "_write_temporary", fail_sixth)
    out = tmp_path / "paper"

    class Args:
        pass

    args = Args()
    args.out, args.quick = str(out), True
    with pytest.raises(files.OutputError, match="disk full"):
        reproduce.run(args)
    assert list(out.iterdir()) == []  # none of the ten files, no temporary


def test_design_writes_plot_and_json_together(tmp_path):
    # --plot and --json are one transaction, written after the paving
    status, _, err = _cli(
        "design", "--eps", "L=5e-3", "--eps", "h=50e-6", "--plot", "p.png", "--json", "o.json", cwd=tmp_path
    )
    assert status == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o.json", "p.png"]


def test_partial_paving_does_not_replace_a_result(tmp_path):
    out = tmp_path / "out.json"
    out.write_text("complete result")
    status, _, err = _cli("design", "--max-seconds", "1e-9", "--json", str(out), cwd=tmp_path)
    assert status == 1 and "partial" in err and "--allow-partial" in err, err
    assert out.read_text() == "complete result"
    status, _, err = _cli("design", "--max-seconds", "1e-9", "--json", str(out), "--allow-partial", cwd=tmp_path)
    assert status == 0, err
    assert out.read_text() != "complete result"


#: A query that takes about 20 s on one core (2-core machine): interrupted long before its end.
SLOW = ("--eps", "L=0.001e-3", "--eps", "h=0.005e-6")


def test_ctrl_c_keeps_the_old_result_and_exits_130(tmp_path):
    out = tmp_path / "out.json"
    out.write_text("complete result")
    proc = subprocess.Popen(
        [sys.executable, "-m", "robustpiezo.cli", "design", *SLOW, "--json", str(out), "--workers", "1", "--progress"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": os.getcwd()},
    )
    first = proc.stderr.read(1)  # the first progress output: imports done, the paving under way
    assert first, "no progress line"
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    err = first + err
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert out.read_text() == "complete result"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


# ------------------------------------------------------------------ model API


@pytest.mark.parametrize(
    ("override", "quantity"),
    [
        ({"s11a": 1e300}, "y"),
        ({"s11a": 1e300}, "f_r"),
        ({"s11a": 1e300}, "uo"),
        ({"s11a": 1e300}, "yhat_error"),
        ({"s11a": 1e300}, "rail_margin"),
        ({"hal": 1e308}, "y"),
        ({"L": 1e300}, "f_r"),
        ({"L": 1e-300}, "f_r"),
        ({"rail": -15.0}, "rail_margin"),
    ],
    ids=lambda v: str(v),
)
def test_model_refuses_implausible_values_naming_them(override, quantity):
    ((name, _),) = override.items()
    p = parameters.nominal(**{**model.OBSERVER_DESIGN, **override})
    with pytest.raises(InputError) as err:
        model.QUANTITIES[quantity].func(p)
    msg = str(err.value)
    assert name in msg and parameters.PARAMETERS[name].unit in msg, msg


def test_model_range_check_is_elementwise_on_arrays():
    p = parameters.nominal(s11a=np.array([16e-12, 1e300]))
    with pytest.raises(InputError, match="s11a"):
        model.QUANTITIES["y"].func(p)
    ok = model.QUANTITIES["y"].func(parameters.nominal(s11a=np.array([15e-12, 17e-12])))
    assert np.all(np.isfinite(ok))


def test_leakage_check_is_elementwise():
    # t = 4000 s is valid where Rp*Cp = 3.6e6 s, t = 1 s where it is 3583 s: every element is valid
    p = parameters.nominal(t=np.array([1.0, 4000.0]), Rp=np.array([437e9, 437e12]))
    uo = model.QUANTITIES["uo"].func(p)
    assert uo.shape == (2,) and np.all(np.isfinite(uo))
    with pytest.raises(InputError, match="Rp\\*Cp"):
        model.QUANTITIES["uo"].func(parameters.nominal(t=np.array([4000.0, 1.0]), Rp=np.array([437e9, 437e12])))


def test_unknown_key_in_a_parameter_mapping_is_an_error():
    p = parameters.nominal() | {"uu": 100.0}
    with pytest.raises(KeyError, match="uu"):
        model.QUANTITIES["y"].func(p)
    box = {k: Interval(v) for k, v in p.items()}
    with pytest.raises(KeyError, match="uu"):
        bound(model.QUANTITIES["y"].func, box)


@pytest.mark.parametrize(
    "kw",
    [{"max_time": -1}, {"max_time": float("nan")}, {"ratio_goal": 0}, {"max_iter": -5}, {"max_iter": True}],
    ids=str,
)
def test_bound_refuses_bad_settings(kw):
    box = {k: Interval(v) for k, v in parameters.nominal().items()}
    with pytest.raises(ValueError, match=next(iter(kw))):
        bound(model.QUANTITIES["y"].func, box, **kw)


def test_hal_just_below_hah_is_not_refused_as_insensitive():
    # dp < 0 on the whole box (the PVDF is below the neutral axis when hal < hah), but its
    # enclosure over every parameter at once straddles 0: the sign is proved, not refused
    ts = ToleranceSet.defaults(observer=False).updated(
        hal={"interval": ["199.990e-6", "199.995e-6"]}, hah={"exact": True, "nominal": "200e-6"}
    )
    enc = ObserverAnalysis(ts).check_sensitive()
    assert float(enc.outer.hi) <= 0
    # independent check: dp at sampled points of the box is negative
    rng = np.random.default_rng(1)
    box = ObserverAnalysis(ts).box()
    for _ in range(20):
        p = {k: float(v.lo) + rng.random() * (float(v.hi) - float(v.lo)) for k, v in box.items()}
        assert model.QUANTITIES["dp"].func(p) < 0


def test_ctrl_c_while_the_result_is_built_exits_130_and_keeps_the_file(tmp_path, monkeypatch, capsys):
    from robustpiezo import cli

    out = tmp_path / "out.json"
    out.write_text("complete result")

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(design, "_paving_parts", interrupted)  # what every result form builds first
    argv = ["design", "--eps", "L=5e-3", "--eps", "h=50e-6", "--workers", "1", "--json", str(out)]
    assert cli.main(argv) == 130
    err = capsys.readouterr().err
    assert "interrupted" in err and "Traceback" not in err
    assert out.read_text() == "complete result"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


@pytest.mark.parametrize(
    ("variable", "requirement", "words"),
    [
        (design.VariableSpec("L", (-1.0, 1.0), 1e-3), design.Requirement("f_r", at_least=400), ["L", "> 0"]),
        (design.VariableSpec("L", (1e-3, 1e-2), 1e-3), design.Requirement("f_r", at_least=float("nan")), ["at_least"]),
        (
            design.VariableSpec("L", (1e-3, 1e-2), 1e-3),
            design.Requirement("y", at_least=1e-4, inputs={"u": 1e9}),
            ["inputs.u", "plausible"],
        ),
    ],
    ids=["negative-range", "nan-threshold", "implausible-input"],
)
def test_python_built_spec_checked_like_toml(variable, requirement, words):
    with pytest.raises(design.SpecError) as err:
        design.DesignSpec("x", (variable,), (requirement,)).validate()
    for w in words:
        assert w in str(err.value), str(err.value)


# ------------------------------------------------------------------ model API, property

_WILD = [1e300, -1e300, 1e-300, -1e-300, 0.0, float("nan"), float("inf"), -5.0, 1e308]


@st.composite
def _parameter_sets(draw):
    p = parameters.nominal(**model.OBSERVER_DESIGN)
    for name in draw(st.lists(st.sampled_from(sorted(parameters.PARAMETERS)), min_size=1, max_size=6, unique=True)):
        lo, hi = (float(Fraction(v)) for v in parameters.PLAUSIBLE_RANGES[name])
        inside = st.floats(lo, hi, allow_nan=False)
        p[name] = draw(st.one_of(inside, inside, st.sampled_from(_WILD)))
    return p


@settings(max_examples=300, deadline=None, suppress_health_check=list(HealthCheck))
@given(_parameter_sets(), st.sampled_from(sorted(model.QUANTITIES)))
def test_every_quantity_refuses_or_returns_a_finite_value(p, name):
    # no NaN, no inf, no OverflowError/ZeroDivisionError: a typed refusal or a number
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (depolarisation warnings are legal)
        try:
            with np.errstate(over="raise", invalid="raise", divide="raise", under="ignore"):
                value = model.QUANTITIES[name].func(p)
        except (RobustPiezoError, ValueError):
            return
    assert np.all(np.isfinite(value)), (name, value)


def test_ctrl_c_during_paper_writes_none_of_its_files(tmp_path, monkeypatch, capsys):
    # the interrupt comes after nine figures were rendered (and, before the transaction,
    # written): none of them may be left, and the exit status is 130
    from robustpiezo import cli, reproduce

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(reproduce, "_plot_uo", interrupted)
    out = tmp_path / "paper"
    assert cli.main(["paper", "--quick", "--out", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert not out.exists() or list(out.iterdir()) == []


def test_paper_on_a_real_full_disk(tmp_path):
    # a 64 KiB tmpfs (needs the right to mount; skipped otherwise): the quick figures do
    # not all fit, so the run fails naming a file and leaves none of them
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    try:
        status, _, err = _cli("paper", "--quick", "--out", str(mnt / "paper"), timeout=120)
        _one_line_error(status, err, "disk full", str(mnt / "paper"))
        assert list((mnt / "paper").iterdir()) == []
    finally:
        subprocess.run(["umount", str(mnt)], check=False)
