"""The parameter registry: units, exact nominal values, overrides."""

from fractions import Fraction

import pytest

from robustpiezo.parameters import PARAMETERS, PVDF_THICKNESSES, check_names, nominal


def test_every_parameter_has_unit_and_decimal_nominal():
    for name, spec in PARAMETERS.items():
        assert spec.name == name
        assert spec.unit
        Fraction(spec.nominal)  # an exact decimal, raises otherwise


def test_signs_agree_with_nominal_values():
    for spec in PARAMETERS.values():
        if spec.sign:
            assert spec.sign * Fraction(spec.nominal) > 0, spec.name


def test_table1_values():
    # the paper's Table 1, read as exact decimals
    assert Fraction(PARAMETERS["d31a"].nominal) == Fraction(-320, 10**12)
    assert Fraction(PARAMETERS["s11s"].nominal) == Fraction(365, 10**12)
    assert [Fraction(t) * 10**6 for t in PVDF_THICKNESSES] == [9, 28, 52, 110]


def test_nominal_overrides_and_refuses_unknown_names():
    p = nominal(hal=150e-6)
    assert p["hal"] == 150e-6 and p["hah"] == 200e-6
    with pytest.raises(KeyError, match="hxx"):
        nominal(hxx=1.0)
    with pytest.raises(KeyError, match="zz"):
        check_names({"zz": 1})
