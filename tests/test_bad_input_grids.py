"""Bad input at the entry points added in session 4 (issue 12): grid sizes refused by a
memory estimate, the ``[dynamics]`` and ``[calibration]`` tables, the control API's
budgets and ``design --scheduler``. One test (or parametrize id) per row of
docs/bad-input.md, section "Grid sizes, dynamics, calibration, control, scheduler".
"""

from __future__ import annotations

import socket
import threading
from decimal import Decimal

import pytest
from helpers import one_line_error, run_cli

from robustpiezo import design, inputs, paving
from robustpiezo.calibration import Calibration
from robustpiezo.control import MAX_PARTS, IntervalPlant, pid
from robustpiezo.dynamics import DynamicsSettings
from robustpiezo.errors import InputError, RobustPiezoError, SensorInsensitive
from robustpiezo.intervals import Interval
from robustpiezo.paving.executors import ClusterError, check_address
from robustpiezo.uncertainty import ToleranceSet

GIB = 1024**3
KIB = 1024


_cli, _one_line = run_cli, one_line_error  # tests/helpers.py


# ------------------------------------------------------------------ memory budget


def test_memory_budget_is_fixed_unless_less_memory_is_free(monkeypatch):
    monkeypatch.setattr(inputs, "_available_memory", lambda: 64 * GIB)
    assert inputs.memory_budget() == inputs.MEMORY_BUDGET_BYTES == 2 * GIB
    monkeypatch.setattr(inputs, "_available_memory", lambda: 1 * GIB)  # half of what is free
    assert inputs.memory_budget() == GIB // 2
    monkeypatch.setattr(inputs, "_available_memory", lambda: None)  # unknown: the fixed budget
    assert inputs.memory_budget() == 2 * GIB


def _spec(tmp_path, splits, defaults="false"):
    text = (
        'name = "t"\n[variables]\nL = { range = ["5e-3", "30e-3"], eps = "1e-3" }\n'
        'h = { range = ["50e-6", "300e-6"], eps = "10e-6", sets = ["hah", "hal"] }\n'
        '[[constraints]]\nquantity = "f_r"\nat_least = "400"\n'
        f'[parameters]\ndefaults = {defaults}\nd31a = {{ rel = "0.10" }}\ns11a = {{ rel = "0.05" }}\n'
        f"[paving]\nparam_splits = {{ {splits} }}\n"
    )
    path = tmp_path / "spec.toml"
    path.write_text(text)
    return path


def test_param_splits_refused_by_their_memory_estimate(tmp_path, monkeypatch):
    # the estimate: sub-boxes x (1 + variables + uncertain parameters) x 80 KiB; with
    # defaults = false the uncertain ones are d31a and s11a: 2 variables, 5 columns
    monkeypatch.setattr(inputs, "_available_memory", lambda: None)
    monkeypatch.setattr(inputs, "MEMORY_BUDGET_BYTES", GIB // 2)
    assert 1024 * 5 * 80 * KIB < GIB // 2 < 2048 * 5 * 80 * KIB
    design.load(_spec(tmp_path, "s11a = 32, d31a = 32"))  # 1024 sub-boxes: 0.39 GiB, accepted
    with pytest.raises(design.SpecError) as err:
        design.load(_spec(tmp_path, "s11a = 64, d31a = 32"))  # 2048: 0.781 GiB
    msg = str(err.value)
    for words in ("paving.param_splits", "'s11a': 64", "0.781 GiB", "0.5 GiB allowed", "2048 sub-boxes x 5"):
        assert words in msg, msg


def test_param_splits_estimate_counts_every_uncertain_parameter(tmp_path, monkeypatch):
    # with the default tolerances every other parameter is uncertain too: more derivative
    # columns, so the same 1024 sub-boxes are refused (1 + 2 + n columns x 80 KiB each)
    monkeypatch.setattr(inputs, "_available_memory", lambda: None)
    monkeypatch.setattr(inputs, "MEMORY_BUDGET_BYTES", GIB // 2)
    uncertain = set(ToleranceSet.defaults(observer=False).uncertain_names()) - {"L", "hah", "hal"}
    columns = 1 + 2 + len(uncertain)
    assert 1024 * columns * 80 * KIB > GIB // 2
    with pytest.raises(design.SpecError, match=f"1024 sub-boxes x {columns} derivative columns"):
        design.load(_spec(tmp_path, "s11a = 32, d31a = 32", defaults="true"))


def test_pave_refuses_param_splits_beyond_max_memory(tmp_path):
    spec = design.load(_spec(tmp_path, "s11a = 32, d31a = 32"))
    with pytest.raises(MemoryError, match=r"param_splits .* 1024 sub-boxes"):
        paving.pave(spec.problem(), max_memory=100 * 1024**2, workers=1)


# ------------------------------------------------------------------ [dynamics]

DYNAMICS_REFUSED = {
    "amplitude-nan": ({"amplitude": "nan"}, "dynamics.amplitude", "finite"),
    "amplitude-huge-exponent": ({"amplitude": "1e999999999"}, "dynamics.amplitude", "exponent"),
    "amplitude-list": ({"amplitude": [1, 2]}, "dynamics.amplitude", "not list"),
    "amplitude-zero": ({"amplitude": "0"}, "dynamics.amplitude", "0 V step"),
    "amplitude-implausible": ({"amplitude": "1e9"}, "dynamics.amplitude", "plausible"),
    "periods-huge": ({"periods": Decimal("1e300")}, "dynamics.periods", "<= 1e+06"),
    "periods-negative": ({"periods": -1}, "dynamics.periods", "> 0"),
    "decades-400": ({"decades": 400}, "dynamics.decades", "<= 6"),
    "decades-zero": ({"decades": 0}, "dynamics.decades", "> 0"),
    "sine-duration-huge": ({"sine_duration": Decimal("1e300")}, "dynamics.sine_duration", "<= 1e+07"),
    "time-cells-float": ({"time_cells": Decimal("1e6")}, "dynamics.time_cells = '1E+6'", "integer"),
    "time-cells-memory": ({"time_cells": 20000}, "dynamics.time_cells = 20000", "GiB of memory"),
    "sine-cells-memory": ({"sine_cells": 10**8}, "dynamics.sine_cells", "GiB of memory"),
    "sine-cells-negative": ({"sine_cells": -1}, "dynamics.sine_cells", "[0, "),
    "frequency-cells-zero": ({"frequency_cells": 0}, "dynamics.frequency_cells", "[1, "),
}


@pytest.mark.parametrize("row", sorted(DYNAMICS_REFUSED))
def test_dynamics_setting_refused_by_name(row, monkeypatch):
    monkeypatch.setattr(inputs, "_available_memory", lambda: None)  # the fixed 2 GiB budget
    data, name, words = DYNAMICS_REFUSED[row]
    with pytest.raises(InputError) as err:
        DynamicsSettings.from_mapping(data)
    assert name in str(err.value) and words in str(err.value), str(err.value)


def test_dynamics_settings_read_toml_floats():
    # `periods = 20.0` is a TOML float (a Decimal here): it was refused as "not a number > 0"
    s = DynamicsSettings.from_mapping({"periods": Decimal("20.0"), "decades": Decimal("1.5"), "amplitude": -50})
    assert (s.periods, s.decades, s.amplitude) == (20.0, 1.5, "-50")


def test_dynamics_cli_refuses_a_bad_setting_before_any_work(tmp_path):
    (tmp_path / "c.toml").write_text("[dynamics]\ndecades = 400\n")
    status, _, err = _cli("dynamics", "--config", "c.toml", "--json", "out.json", cwd=tmp_path)
    _one_line(status, err, "dynamics.decades = 400", "decades", "<= 6")
    assert not (tmp_path / "out.json").exists()


# ------------------------------------------------------------------ [calibration]


@pytest.mark.parametrize(
    ("field", "value", "unit"),
    [("stroke", "1e300", "m"), ("stroke_noise", "1e300", "V"), ("rest_time", "1e-300", "s"), ("shift_d31s", "1", "")],
)
def test_calibration_field_outside_its_plausible_range_is_named(field, value, unit):
    # refused under the field's own name (was: the model parameter cal_stroke, no file)
    with pytest.raises(InputError) as err:
        Calibration.from_mapping({field: value})
    msg = str(err.value)
    assert f"calibration.{field}" in msg and "plausible range" in msg and unit in msg, msg


def test_calibration_file_names_file_and_field(tmp_path):
    (tmp_path / "cal.toml").write_text('[calibration]\nstroke = "1e300"\n')
    status, _, err = _cli("observer", "--calibration", "cal.toml", "--no-plot", cwd=tmp_path)
    _one_line(status, err, "cal.toml", "calibration.stroke", "plausible range")


def test_sensor_insensitive_message_is_one_short_line():
    # dp shown as its hull, rounded outward (was the repr of an AD dual: 2 kB)
    msg = str(SensorInsensitive(Interval([-1.0, -0.5], [0.25, 2.0])))
    assert "dp = [-1.00000, 2.00000] C/m" in msg, msg
    assert len(msg) < 200 and "\n" not in msg


# ------------------------------------------------------------------ control API


@pytest.mark.parametrize(
    ("kw", "name"),
    [
        ({"max_pieces": -1}, "max_pieces"),
        ({"max_pieces": True}, "max_pieces"),
        ({"max_seconds": float("nan")}, "max_seconds"),  # NaN made the proof unbounded
        ({"max_seconds": -1.0}, "max_seconds"),
        ({"corner_limit": -3}, "corner_limit"),  # was numpy's "negative dimensions"
        ({"samples": 10**9}, "samples"),  # was a hang building 10^9 parts
        ({"samples": 2.5}, "samples"),
        ({"seed": "x"}, "seed"),
    ],
)
def test_robust_stability_budget_refused_by_name(kw, name):
    with pytest.raises(InputError, match=rf"^{name} = "):
        IntervalPlant().robust_stability(pid(1.0), **kw)


@pytest.mark.parametrize(
    ("kw", "name"),
    [({"rel_tol": float("nan")}, "rel_tol"), ({"rel_tol": 0.0}, "rel_tol"), ({"k_max": 1e308}, "k_max")],
)
def test_gain_margin_arguments_refused_by_name(kw, name):
    with pytest.raises(InputError, match=rf"^{name} = "):
        IntervalPlant().gain_margin(pid(1.0), **kw)


def test_sampled_parts_are_capped():
    plant = IntervalPlant()
    with pytest.raises(InputError, match="n = "):
        plant.sample_points(MAX_PARTS + 1)
    with pytest.raises(InputError, match="limit = "):
        plant.corner_points(-1)


# ------------------------------------------------------------------ --scheduler


@pytest.mark.parametrize(
    "address", ["", "x", "tcp://", "tcp://host:0", "tcp://host:70000", "inproc://x", "[::1]:1", "tcp://" + "a" * 400]
)
def test_scheduler_address_syntax_refused(address):
    with pytest.raises(ClusterError, match=r"--scheduler = .*tcp://HOST:PORT"):
        check_address(address)
    assert check_address("tcp://[::1]:8786") == ("::1", 8786)


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_scheduler_with_nothing_listening_is_refused_at_once(tmp_path):
    pytest.importorskip("distributed")
    port = _closed_port()
    status, _, err = _cli("design", "--scheduler", f"tcp://127.0.0.1:{port}", "--json", "o.json", cwd=tmp_path)
    _one_line(status, err, f"--scheduler = tcp://127.0.0.1:{port}", "nothing listens there")
    assert not (tmp_path / "o.json").exists()


def test_scheduler_that_is_not_dask_is_refused_in_one_line(tmp_path):
    # a peer that accepts and sends garbage: dask's half-built client failed with a
    # MemoryError and, at exit, a 10 s wait and a traceback from its __del__
    pytest.importorskip("distributed")
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    port = server.getsockname()[1]

    def serve():
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            try:
                conn.sendall(b"\xff" * 64)
            except OSError:
                pass

    threading.Thread(target=serve, daemon=True).start()
    try:
        status, _, err = _cli("design", "--scheduler", f"tcp://127.0.0.1:{port}", cwd=tmp_path)
    finally:
        server.close()
    _one_line(status, err, f"--scheduler = tcp://127.0.0.1:{port}", "no dask scheduler answered")


def test_scheduler_error_is_a_robustpiezo_error():
    assert issubclass(ClusterError, RobustPiezoError)
