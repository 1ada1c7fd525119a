from fractions import Fraction as Fr

import numpy as np
import pytest

from robustpiezo import parameters
from robustpiezo.errors import InputError
from robustpiezo.physics.materials import PVDF, PZT, Material
from robustpiezo.physics.stack import Cantilever, Layer, Role, Stack, cantilever_from_parameters, three_layer


def test_symmetric_neutral_axis_at_mid_thickness(paper_p):
    beam = cantilever_from_parameters(paper_p)
    h = paper_p["hal"] + paper_p["hs"] + paper_p["hah"]
    assert beam.stack.neutral_axis() == pytest.approx(h / 2, rel=1e-14)
    # the PVDF's lever arm is exactly 0.0 in floating point for the mirror-image stack
    assert beam.stack.offset_from_neutral_axis(1) == 0.0


def test_homogeneous_beam_rigidity():
    e, w, h = 70e9, 3e-3, 0.5e-3
    mat = Material("Al", s11=1 / e, d31=0.0, rho=2700.0)
    beam = Cantilever(Stack((Layer(mat, h),)), 10e-3, w)
    assert beam.rigidity() == pytest.approx(e * w * h**3 / 12, rel=1e-14)
    # splitting the homogeneous beam into layers changes nothing
    split = Cantilever(Stack((Layer(mat, 0.1e-3), Layer(mat, 0.15e-3), Layer(mat, 0.25e-3))), 10e-3, w)
    assert split.rigidity() == pytest.approx(e * w * h**3 / 12, rel=1e-13)
    assert split.stack.neutral_axis() == pytest.approx(h / 2, rel=1e-14)


@pytest.mark.parametrize("hal", ["150e-6", "180e-6", "200e-6", "260e-6"])
def test_neutral_axis_and_rigidity_match_hand_eqs_3_to_5(hal, hand):
    ref = hand(hal=hal)
    beam = cantilever_from_parameters(parameters.nominal(hal=float(Fr(hal))))
    assert beam.stack.neutral_axis() == pytest.approx(float(ref["zb"]), rel=1e-13)
    assert beam.rigidity() == pytest.approx(float(ref["D"]), rel=1e-13)
    assert beam.stack.offset_from_neutral_axis(1) == pytest.approx(float(ref["zs"] - ref["zb"]), rel=1e-10, abs=1e-25)


def test_neutral_axis_moves_towards_the_thicker_pzt(paper_p):
    thin_low = cantilever_from_parameters({**paper_p, "hal": 150e-6})
    assert thin_low.stack.offset_from_neutral_axis(1) < 0  # PVDF below the axis
    thin_up = cantilever_from_parameters({**paper_p, "hah": 150e-6})
    assert thin_up.stack.offset_from_neutral_axis(1) > 0


def test_vectorised_over_geometry_sweeps(paper_p):
    hal = np.linspace(100e-6, 250e-6, 7)
    beam = cantilever_from_parameters({**paper_p, "hal": hal})
    d = beam.rigidity()
    assert d.shape == (7,)
    for k, h in enumerate(hal):
        one = cantilever_from_parameters({**paper_p, "hal": float(h)})
        assert d[k] == pytest.approx(one.rigidity(), rel=1e-14)


@pytest.mark.parametrize("name,value", [("hal", 0.0), ("hs", -1e-6), ("L", 0.0), ("w", -2e-3)])
def test_non_positive_geometry_refused(paper_p, name, value):
    with pytest.raises(InputError, match=rf"{name}.* = .* m"):
        cantilever_from_parameters({**paper_p, name: value})


def test_nan_thickness_refused():
    with pytest.raises(InputError):
        three_layer(float("nan"), 50e-6, 200e-6, PZT.material(), PVDF.material())


def test_roles_and_drive_of_the_preset():
    s = three_layer(200e-6, 50e-6, 200e-6, PZT.material(), PVDF.material())
    assert [layer.role for layer in s.layers] == [Role.ACTUATOR, Role.SENSOR, Role.ACTUATOR]
    assert [layer.drive for layer in s.layers] == [-1, 0, 1]
    assert "hal" in str(s) and "sensor" in str(s)
