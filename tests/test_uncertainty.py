"""Tolerance sets: exact enclosure of declared intervals, TOML, bad input."""

from __future__ import annotations

from fractions import Fraction

import pytest

from robustpiezo.errors import InputError
from robustpiezo.parameters import PARAMETERS
from robustpiezo.uncertainty import ToleranceSet, Uncertain


def _encloses(iv, lo: Fraction, hi: Fraction) -> bool:
    return Fraction(float(iv.lo)) <= lo and hi <= Fraction(float(iv.hi))


def test_defaults_follow_the_registry_and_the_observer_stack():
    ts = ToleranceSet.defaults()
    assert ts["hal"].nominal == Fraction(150, 10**6)
    assert ts["hah"].nominal == Fraction(200, 10**6)
    for name, spec in PARAMETERS.items():
        u = ts[name]
        if spec.tolerance is None:
            assert u.is_exact
        elif spec.tolerance[0] == "rel":
            assert u.hi - u.lo == 2 * abs(u.nominal) * Fraction(spec.tolerance[1])
        else:
            assert u.hi - u.lo == 2 * Fraction(spec.tolerance[1])
    assert ToleranceSet.defaults(observer=False)["hal"].nominal == Fraction(200, 10**6)


def test_box_encloses_the_exact_decimal_intervals():
    ts = ToleranceSet.defaults()
    box = ts.to_box()
    for name, u in ts.items():
        assert _encloses(box[name], u.lo, u.hi), name
    # d31a = -320e-12 +- 10 %: exactly [-352e-12, -288e-12]
    assert ts["d31a"].lo == Fraction(-352, 10**12) and ts["d31a"].hi == Fraction(-288, 10**12)
    # tight: one float either side at most
    import math

    iv = box["L"]
    assert math.nextafter(float(iv.lo), 1) >= float(Fraction("0.01995")) * (1 - 1e-16)


def test_python_api_and_toml_agree():
    a = (
        ToleranceSet.defaults()
        .with_(Uncertain.absolute("hal", "150e-6", "1e-6"))
        .with_(Uncertain.relative("Rp", "437e9", "0.25"))
        .with_(Uncertain.between("ibias", "-2.2e-12", "-1.2e-12"))
        .fixed(rho_a="7800")
    )
    b = ToleranceSet.from_toml(
        """[parameters]
hal = { nominal = "150e-6", abs = 1e-6 }
Rp = { rel = 0.25 }
ibias = { interval = ["-2.2e-12", "-1.2e-12"] }
rho_a = { exact = true }
"""
    )
    for name in ("hal", "Rp", "ibias", "rho_a"):
        assert (a[name].lo, a[name].hi) == (b[name].lo, b[name].hi), name
    # TOML floats are read as the decimals written, not as binary floats
    assert b["hal"].hi == Fraction(151, 10**6)


def test_toml_file(tmp_path):
    path = tmp_path / "tol.toml"
    path.write_text('[parameters]\nC = { rel = "0.01" }\n')
    ts = ToleranceSet.from_toml(path)
    assert ts["C"].hi == Fraction("4.7e-12") * Fraction("1.01")
    assert "C in" in "\n".join(ts.describe())


@pytest.mark.parametrize(
    "text, name, unit",
    [
        ('hal = { abs = "1e-3" }', "hal", "m"),  # thickness would cross 0
        ("Rp = { rel = 1.5 }", "Rp", "ohm"),  # negative Rp inside the box
        ("C = { interval = [-1e-12, 5e-12] }", "C", "F"),
        ("d31a = { rel = 2 }", "d31a", "m/V"),  # must stay < 0
        ("foo = 1", "foo", ""),
        ("ibias = { interval = [1, 0] }", "ibias", "A"),
        ("C = { rel = nan }", "C", ""),
        ("Rp = { rel = -0.1 }", "Rp", ""),
        ('L = { abs = "inf" }', "L", "m"),
        ("L = { abs = 1e-6, rel = 0.1 }", "L", "m"),
        ("L = { tolerance = 1 }", "L", "m"),
    ],
)
def test_bad_input_names_the_parameter(text, name, unit):
    with pytest.raises(InputError) as err:
        ToleranceSet.from_toml("[parameters]\n" + text)
    msg = str(err.value)
    assert msg.startswith(name), msg
    if unit:
        assert unit in msg


def test_sign_error_message_is_explicit():
    with pytest.raises(InputError, match=r"Rp .*<= 0.*must be > 0"):
        Uncertain.relative("Rp", "437e9", "1.2")
    # ibias has no sign constraint: crossing 0 is fine
    u = Uncertain.absolute("ibias", "-1.7e-12", "5e-12")
    assert u.lo < 0 < u.hi


def test_unknown_name_everywhere():
    with pytest.raises(InputError, match="unknown parameter"):
        ToleranceSet.defaults(Lx=1)
    with pytest.raises(InputError, match="unknown parameter"):
        ToleranceSet.defaults()["nope"]
    with pytest.raises(InputError, match="unknown parameter"):
        Uncertain.exact("nope", 1)


def test_invalid_toml_text():
    with pytest.raises(InputError, match="invalid TOML"):
        ToleranceSet.from_toml("[parameters\nx = = 1\n")
