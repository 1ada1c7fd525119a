"""The QUANTITIES registry: structure, units, agreement with the physics functions, typed outcomes."""

import dataclasses

import pytest

from robustpiezo import model, parameters
from robustpiezo.errors import SensorInsensitive
from robustpiezo.physics import actuation, circuit, sensing
from robustpiezo.physics.stack import cantilever_from_parameters

REQUIRED = ["y", "slope", "F_b", "f_r", "mu", "D", "zb", "dp", "dp_F", "Qp", "uo", "yhat_error"]


def test_registry_has_the_required_quantities_with_units_and_descriptions():
    for name in REQUIRED:
        assert name in model.QUANTITIES
    for name, q in model.QUANTITIES.items():
        assert q.name == name and q.unit and q.description and callable(q.func)
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.QUANTITIES["y"].unit = "mm"


def test_every_quantity_evaluates_to_a_finite_float_on_the_observer_design_point():
    p = parameters.nominal(**model.OBSERVER_DESIGN, y=1e-4, F=1e-4)
    for name, q in model.QUANTITIES.items():
        v = q(p)
        assert isinstance(float(v), float) and abs(float(v)) < float("inf"), name


def test_quantities_agree_with_physics_calls():
    p = parameters.nominal(hal=180e-6, u=75.0, t=2.0, F=2e-4)
    beam = cantilever_from_parameters(p)
    assert model.evaluate("y", p) == actuation.tip_deflection(beam, 75.0)
    assert model.evaluate("dp", p) == sensing.dp_voltage(beam)
    qp = sensing.charge(beam, 75.0, 2e-4)
    uo = circuit.amplifier_output(circuit.leaked_charge_first_order(qp, 2.0, p["Rp"], p["Cp"]), 2.0, p["C"], p["ibias"])
    assert model.evaluate("uo", p) == pytest.approx(uo, rel=1e-15)
    assert model.evaluate("rail_margin", p) == pytest.approx(15.0 - abs(uo), rel=1e-15)


def test_yhat_error_zero_at_design_point_and_exposes_ibias():
    p = parameters.nominal(**model.OBSERVER_DESIGN, y=1e-4, t=1.0)
    assert model.evaluate("yhat_error", p) == pytest.approx(0.0, abs=1e-18)
    p["ibias"] *= 1.3
    assert abs(model.evaluate("yhat_error", p)) > 1e-6
    # the real exact leakage differs from the observer's Eq. 12 by O((t/tau)^2)
    p = parameters.nominal(**model.OBSERVER_DESIGN, y=1e-4, t=100.0)
    assert 0 < abs(model.evaluate("yhat_error_exact", p)) < 1e-4 * (100.0 / 3583.4) ** 2


def test_observer_gain_refused_on_symmetric_stack():
    with pytest.raises(SensorInsensitive, match="sensor insensitive"):
        model.evaluate("observer_gain", parameters.nominal())
    assert model.evaluate("dp", parameters.nominal()) == 0.0


def test_unknown_quantity():
    with pytest.raises(KeyError, match="known"):
        model.evaluate("nope", parameters.nominal())


def test_make_yhat_error_for_another_observer():
    from robustpiezo.physics.observer import Observer

    design = parameters.nominal(hal=170e-6)
    q = model.make_yhat_error(Observer.from_parameters(design))
    assert q({**design, "y": 5e-5}) == pytest.approx(0.0, abs=1e-18)
