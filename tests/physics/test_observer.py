import pytest

from robustpiezo import parameters
from robustpiezo.errors import InputError, SensorInsensitive
from robustpiezo.physics import circuit, observer, sensing
from robustpiezo.physics.stack import cantilever_from_parameters


def test_paper_mode_is_printed_eq_15():
    p = parameters.nominal(hal=180e-6)
    obs = observer.Observer.from_parameters(p)
    uo = 0.7
    rpcp = p["Rp"] * p["Cp"]
    printed = rpcp / (obs.dp * (rpcp - 1)) * (p["ibias"] - p["C"] * uo)
    assert obs.estimate(uo, circuit.PAPER_T) == pytest.approx(printed, rel=1e-14)


@pytest.mark.parametrize("t", [0.0, 1.0, 30.0])
@pytest.mark.parametrize("y", [-2e-4, 0.0, 1.5e-4])
def test_observer_inverts_the_model_at_its_design_point(t, y):
    p = {**parameters.nominal(hal=150e-6), "y": y, "t": t}
    obs = observer.Observer.from_parameters(p)
    assert observer.observer_error(p, obs) == pytest.approx(0.0, abs=1e-18)


def test_tip_force_is_misread_by_a_quarter():
    p = {**parameters.nominal(hal=150e-6), "F": 1e-3}
    beam = cantilever_from_parameters(p)
    y_f = p["F"] * beam.length**3 / (3 * beam.rigidity())
    p["y"] = y_f
    obs = observer.Observer.from_parameters(p)
    assert observer.observer_error(p, obs) == pytest.approx(-0.25 * y_f, rel=1e-10)


def test_bias_drift_error_of_a_wrong_ibias():
    # ibias off by +50 %: yhat drifts by tau/(dp (tau - t)) * 0.5 ibias t / 1 ... about 7 um/s
    nominal = parameters.nominal(hal=180e-6)
    obs = observer.Observer.from_parameters(nominal)
    p = {**nominal, "ibias": 1.5 * nominal["ibias"], "t": 1.0, "y": 0.0}
    err = observer.observer_error(p, obs)
    tau = nominal["Rp"] * nominal["Cp"]
    expected = -tau / (obs.dp * (tau - 1.0)) * 0.5 * nominal["ibias"] * 1.0
    assert err == pytest.approx(expected, rel=1e-10)
    assert abs(err) == pytest.approx(7e-6, rel=0.05)


def test_observer_refuses_symmetric_stack():
    with pytest.raises(SensorInsensitive, match="sensor insensitive"):
        observer.Observer.from_parameters(parameters.nominal())
    with pytest.raises(SensorInsensitive):
        observer.Observer(437e9, 8.2e-9, -1.7e-12, 4.7e-12, 0.0)


def test_observer_time_domain():
    obs = observer.Observer.from_parameters(parameters.nominal(hal=180e-6))
    with pytest.raises(InputError, match="t = "):
        obs.estimate(0.1, obs.tau)
    with pytest.raises(InputError, match="t = "):
        obs.estimate(0.1, -1.0)


def test_dp_sign_enters_the_estimate():
    obs = observer.Observer.from_parameters(parameters.nominal(hal=180e-6))
    assert obs.dp == sensing.dp_voltage(cantilever_from_parameters(parameters.nominal(hal=180e-6)))
    # u > 0 bends up; with dp < 0 the charge is < 0 and uo swings positive
    p = {**parameters.nominal(hal=180e-6), "y": 1e-4, "t": 0.0}
    assert observer.true_output(p, 1e-4, 0.0) > 0
