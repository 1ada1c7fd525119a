import math

import numpy as np
import pytest

from robustpiezo.errors import InputError
from robustpiezo.physics import circuit

RP, CP, C, IB = 437e9, 8.2e-9, 4.7e-12, -1.7e-12


def test_paper_mode_reproduces_printed_eqs_12_and_14():
    qp = 3e-13
    t = circuit.PAPER_T
    q = circuit.leaked_charge_first_order(qp, t, RP, CP)
    assert q == pytest.approx(qp * (1 - 1 / (RP * CP)), rel=1e-15)  # printed Eq. 12
    uo = circuit.amplifier_output(q, t, C, IB)
    assert uo == pytest.approx(IB / C - qp / C * (1 - 1 / (RP * CP)), rel=1e-14)  # printed Eq. 14
    # the drift alone: the centre of the paper's -401 ... -310 mV range
    assert circuit.amplifier_output(0.0, 1.0, C, IB) == pytest.approx(-0.3617, abs=5e-5)


def test_exact_leakage_and_gap_bound():
    qp, tau = 2e-11, RP * CP
    for t in (1.0, 100.0, 1000.0):
        exact = circuit.leaked_charge_step(qp, t, RP, CP)
        first = circuit.leaked_charge_first_order(qp, t, RP, CP)
        assert exact == pytest.approx(qp * math.exp(-t / tau), rel=1e-14)
        gap = circuit.leakage_gap_bound(qp, t, RP, CP)
        assert 0 <= exact - first <= gap
        assert gap == pytest.approx(qp * (t / tau) ** 2 / 2, rel=1e-14)


def test_history_of_a_step_matches_single_pole():
    t = np.linspace(0, 50.0, 501)
    tau = 20.0
    q = circuit.leaked_charge_history(t, np.full_like(t, 1e-12), tau, 1.0)
    assert np.allclose(q, 1e-12 * np.exp(-t / tau), rtol=1e-12)
    # a ramp: Q = s tau (1 - exp(-t/tau))
    q = circuit.leaked_charge_history(t, 1e-13 * t, tau, 1.0)
    assert np.allclose(q, 1e-13 * tau * (1 - np.exp(-t / tau)), rtol=1e-10, atol=1e-30)


def test_sign_convention_and_linearity_of_uo():
    # uo = (ibias t - Q)/C: a positive charge gives a negative swing
    assert circuit.amplifier_output(1e-12, 0.0, C, IB) == pytest.approx(-1e-12 / C, rel=1e-15)
    assert circuit.amplifier_output(0.0, 0.0, C, IB) == 0.0


def test_finite_gain_and_cable():
    assert circuit.effective_feedback_capacitance(C) == C
    c_eff = circuit.effective_feedback_capacitance(C, 1e5, CP + 100e-12)
    assert c_eff == pytest.approx(C + (C + CP + 100e-12) / 1e5, rel=1e-15)
    assert circuit.cable_time_constant(50.0, CP, 100e-12) == pytest.approx(50 * (CP + 100e-12), rel=1e-15)


def test_rails_are_reported_never_clipped():
    uo = np.array([-20.0, 0.0, 3.0])
    rep = circuit.check_rails(uo, 15.0)
    assert rep.status is circuit.RailStatus.SATURATED and rep.max_abs == 20.0
    assert uo[0] == -20.0  # untouched
    assert circuit.check_rails(np.array([1.0, -2.0]), 15.0).ok
    assert circuit.rail_margin(-20.0, 15.0) == -5.0


@pytest.mark.parametrize("t", [-1.0, RP * CP, 2 * RP * CP])
def test_first_order_leakage_refuses_time_outside_its_domain(t):
    with pytest.raises(InputError, match=r"t = .* s"):
        circuit.leaked_charge_first_order(1e-12, t, RP, CP)


def test_negative_time_refused_everywhere():
    with pytest.raises(InputError, match="t = "):
        circuit.amplifier_output(0.0, -0.5, C, IB)
    with pytest.raises(InputError, match="t = "):
        circuit.leaked_charge_step(1e-12, -0.5, RP, CP)


def test_bad_circuit_values():
    with pytest.raises(InputError, match="Rp"):
        circuit.leakage_time_constant(-1.0, CP)
    with pytest.raises(InputError, match=r"C = .* F"):
        circuit.amplifier_output(0.0, 1.0, 0.0, IB)
