from fractions import Fraction

import pytest

from robustpiezo.errors import InputError
from robustpiezo.physics.materials import PVDF, PZT, Material


def test_table1_records_are_exact_decimals():
    assert Fraction(PZT.d31) == Fraction(-320, 10**12)
    assert Fraction(PZT.s11) == Fraction(16, 10**12)
    assert Fraction(PVDF.s11) == Fraction(365, 10**12)
    assert Fraction(PVDF.d31) == Fraction(20, 10**12)
    assert PZT.rho == "7800" and PVDF.rho == "1780"


def test_stiffness_is_one_over_compliance_not_the_printed_modulus():
    pzt = PZT.material()
    assert pzt.E == pytest.approx(62.5e9, rel=1e-15)
    assert PVDF.material().E == pytest.approx(1 / 3.65e-10, rel=1e-15)
    # Table 1's printed moduli are kept as data and disagree with 1/s11
    assert float(PZT.table["E_printed"]) == 115e9
    assert float(PVDF.table["E_printed"]) == 3e9
    assert abs(pzt.E - 115e9) / 115e9 > 0.4


@pytest.mark.parametrize("s11", [0.0, -16e-12])
def test_non_positive_compliance_refused_with_name_and_unit(s11):
    with pytest.raises(InputError, match=r"PZT\.s11 = .*m\^2/N"):
        Material("PZT", s11=s11, d31=-320e-12, rho=7800.0)
