# ruff: noqa: N806 - physics symbols (K, U) keep their usual names
"""The closed-form first-mode dynamics: against scipy.signal.lsim on floats, textbook
limits, rigorous 50-digit enclosure on intervals, and the refused inputs."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, optimize, signal

from robustpiezo import interval, model, numeric, parameters
from robustpiezo.errors import InputError
from robustpiezo.intervals import Interval
from robustpiezo.physics import actuation, dynamics
from robustpiezo.physics.stack import cantilever_from_parameters
from robustpiezo.testing import assert_encloses, classify, reference_value, tolerance_box

K, WR = 2.1e-6, 3000.0  # m/V, rad/s: the order of the paper's stack (f_r ~ 480 Hz)
ZETAS = [0.02, 0.3, 1.0, 2.5]  # lightly damped (default), moderately, critical, overdamped


def lti(zeta: float) -> signal.lti:
    return actuation.SecondOrder(K, WR, zeta).lti()


def close(a: np.ndarray, b: np.ndarray, rel: float) -> None:
    """``a`` equals ``b`` to ``rel`` relative to the largest ``|b|`` (zero crossings included)."""
    scale = float(np.max(np.abs(b)))
    assert scale > 0
    err = float(np.max(np.abs(a - b)))
    assert err <= rel * scale, f"max error {err:.3e} > {rel:g} * {scale:.3e}"


# --------------------------------------------------------------------------- floats vs lsim
@pytest.mark.parametrize("zeta", ZETAS)
def test_step_agrees_with_lsim(zeta):
    t = np.linspace(0.0, 0.05, 4001)
    _, ref, _ = signal.lsim(lti(zeta), np.full_like(t, 100.0), t)
    close(dynamics.step_response(K, WR, zeta, 100.0, t), ref, 1e-9)


@pytest.mark.parametrize("zeta", ZETAS)
def test_piecewise_linear_agrees_with_lsim(zeta):
    # lsim interpolates its input linearly between samples: exact for this drive when
    # every breakpoint is a sample
    drive = dynamics.PiecewiseLinearDrive((0.0, 0.002, 0.005, 0.006, 0.012), (20.0, 100.0, 100.0, -50.0, 0.0))
    t = np.linspace(0.0, 0.03, 3001)  # step 1e-5: every breakpoint is a sample (to 1e-18 s)
    assert all(np.min(np.abs(t - b)) < 1e-15 for b in drive.times)
    _, ref, _ = signal.lsim(lti(zeta), drive(t), t)
    close(dynamics.piecewise_linear_response(K, WR, zeta, drive, t), ref, 1e-9)


@pytest.mark.parametrize("zeta", ZETAS)
def test_sine_agrees_with_ode_solution(zeta):
    # lsim's linear interpolation of a sine is not exact: the reference is the ODE
    # y'' + 2 zeta wr y' + wr^2 y = K wr^2 U sin(W t) integrated to 1e-13 (DOP853)
    U, f = 100.0, 50.0
    W = 2 * math.pi * f

    def rhs(t, x):
        return [x[1], K * WR**2 * U * math.sin(W * t) - 2 * zeta * WR * x[1] - WR**2 * x[0]]

    t = np.linspace(0.0, 0.04, 801)
    sol = integrate.solve_ivp(rhs, (0.0, 0.04), [0.0, 0.0], t_eval=t, method="DOP853", rtol=1e-13, atol=1e-22)
    close(dynamics.sine_response(K, WR, zeta, U, f, t), sol.y[0], 1e-9)


@pytest.mark.parametrize("zeta", [0.02, 0.3])
def test_sine_agrees_with_lsim_on_a_fine_grid(zeta):
    # the Sec. 4.2 drive (1 Hz): lsim's interpolation error U W^2 h^2/8 relative to the
    # quasi-static response K U is (2 pi)^2 (2e-5)^2 / 8 = 2e-9 at h = 2e-5 s
    t = np.linspace(0.0, 0.04, 2001)
    u = 100.0 * np.sin(2 * math.pi * t)
    _, ref, _ = signal.lsim(lti(zeta), u, t)
    close(dynamics.sine_response(K, WR, zeta, 100.0, 1.0, t), ref, 1e-8)


# --------------------------------------------------------------------------- textbook limits
def test_step_limits():
    # final value K U; first overshoot exp(-pi zeta/sqrt(1 - zeta^2)) at t = pi/wd
    zeta = 0.02
    wd = WR * math.sqrt(1 - zeta**2)
    assert dynamics.step_response(K, WR, zeta, 100.0, 50.0) == pytest.approx(K * 100.0, rel=1e-12)
    peak = dynamics.step_response(K, WR, zeta, 100.0, math.pi / wd) / (K * 100.0) - 1
    assert peak == pytest.approx(math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2)), rel=1e-12)
    # critical damping: 1 - (1 + wr t) exp(-wr t)
    t = 1 / WR
    assert dynamics.step_response(K, WR, 1.0, 1.0, t) == pytest.approx(K * (1 - 2 * math.exp(-1.0)), rel=1e-13)


def test_regimes_are_continuous_across_critical_damping():
    t = np.linspace(0.0, 0.01, 101)
    crit = dynamics.step_response(K, WR, 1.0, 1.0, t)
    for z in (1 - 1e-6, 1 + 1e-6):
        np.testing.assert_allclose(dynamics.step_response(K, WR, z, 1.0, t), crit, rtol=0, atol=1e-5 * K)


def test_ramp_lags_by_two_zeta_over_wr():
    zeta, rate, t = 0.3, 1000.0, 1.0  # long after the transient: y = K rate (t - 2 zeta/wr)
    assert dynamics.ramp_response(K, WR, zeta, rate, t) == pytest.approx(K * rate * (t - 2 * zeta / WR), rel=1e-13)


def test_frequency_response_limits():
    zeta = 0.02
    assert dynamics.magnitude(K, WR, zeta, 1e-3) == pytest.approx(K, rel=1e-12)
    assert dynamics.magnitude(K, WR, zeta, WR) == pytest.approx(K / (2 * zeta), rel=1e-13)
    assert dynamics.phase(WR, zeta, WR) == pytest.approx(-math.pi / 2, abs=1e-15)
    assert dynamics.phase(WR, zeta, 1e-3) == pytest.approx(0.0, abs=1e-7)
    assert dynamics.phase(WR, zeta, 1e6) == pytest.approx(-math.pi, abs=1e-3)
    # phase and magnitude of scipy's freqresp
    w = np.geomspace(WR / 10, WR * 10, 50)
    _, h = lti(zeta).freqresp(w)
    np.testing.assert_allclose(dynamics.magnitude(K, WR, zeta, w), np.abs(h), rtol=1e-12)
    np.testing.assert_allclose(dynamics.phase(WR, zeta, w), np.unwrap(np.angle(h)), rtol=0, atol=1e-12)
    np.testing.assert_allclose(dynamics.gain_db(K, WR, zeta, w), 20 * np.log10(np.abs(h) / 1e-6), atol=1e-10)


@pytest.mark.parametrize("zeta", [0.01, 0.02, 0.3, 0.6])
def test_peak_and_bandwidth_against_numerical_search(zeta):
    res = optimize.minimize_scalar(
        lambda w: -dynamics.magnitude(K, WR, zeta, w),
        bounds=(0.1 * WR, WR * 1.2),
        method="bounded",
        options={"xatol": 1e-9 * WR},
    )
    assert dynamics.peak_magnification(zeta) * K == pytest.approx(-res.fun, rel=1e-10)
    assert dynamics.peak_angular_frequency(WR, zeta) == pytest.approx(res.x, rel=1e-5)
    w_b = dynamics.bandwidth_angular_frequency(WR, zeta)
    assert dynamics.magnitude(K, WR, zeta, w_b) == pytest.approx(K / math.sqrt(2), rel=1e-12)


def test_settling_time_is_where_the_envelope_reaches_two_percent():
    zeta = 0.02
    ts = dynamics.settling_time(WR, zeta)
    assert math.exp(-zeta * WR * ts) == pytest.approx(0.02, rel=1e-13)


def test_sine_response_is_quasi_static_at_1_hz():
    # at 1 Hz << f_r the response is K u(t) (up to the lag 2 zeta/wr and the transient)
    t = np.linspace(0.5, 1.0, 11)
    y = dynamics.sine_response(K, WR, 0.02, 100.0, 1.0, t)
    np.testing.assert_allclose(y, K * 100.0 * np.sin(2 * math.pi * (t - 2 * 0.02 / WR)), rtol=0, atol=1e-5 * K * 100)


@pytest.mark.parametrize("zeta", [0.01, 0.3, 1.0, 2.5])
def test_normalised_sine_response_is_the_response_over_k_u(zeta):
    # y_sine/(K U) at W t, W/wr, wr t (under-, critically and overdamped), at 50 digits
    K, wr, U, f = 2.7e-6, 3000.0, 100.0, 1.0
    for t in (0.0, 3e-4, 2e-3, 0.137, 0.9):
        point = {"wr": wr, "z": zeta, "f": f, "t": t}
        exact = reference_value(lambda p: dynamics.sine_response(K, p["wr"], p["z"], U, p["f"], p["t"]), point)

        def shape(p):
            w = 2 * numeric.constant("pi", p["f"]) * p["f"]
            return dynamics.normalised_sine_response(w * p["t"], w / p["wr"], p["z"], p["wr"] * p["t"]) * (K * U)

        ours = reference_value(shape, point)
        # to ~1e-17 of K U: the kit's pi enters the phase (-pi/2) as well as W
        assert classify(ours - exact, -1e-14 * K * U, 1e-14 * K * U) == "inside", (zeta, t, ours, exact)


def _eta(p):
    return dynamics.normalised_sine_response(p["x"] * p["theta"], p["x"], p["z"], p["theta"])


@pytest.mark.parametrize("zeta", [0.01, 0.3, 1.0, 2.5])
def test_normalised_sine_envelope_bounds_the_response_at_50_digits(zeta):
    # |eta| <= x theta^3/6 everywhere, eta >= 0 where sine_is_nonnegative says so; the
    # bound is the Taylor term, so it is tight as theta -> 0 (what the tubes rely on)
    big = 1e300
    for x in (2.1e-3, 0.3, 1.0, 2.0):
        for theta in (1e-4, 1e-2, 0.5, 1.5, 2.99, 4.5, 20.0):
            p = {"x": x, "theta": theta, "z": zeta}
            env = reference_value(lambda q: dynamics.normalised_sine_envelope(q["x"], q["theta"]), p)
            eta = reference_value(_eta, p)
            assert classify(env - eta, 0.0, big) == "inside", (p, eta, env)
            assert classify(env + eta, 0.0, big) == "inside", (p, eta, env)
            if dynamics.sine_is_nonnegative(x, theta):
                assert classify(eta, 0.0, big) == "inside", (p, eta)

        def gap(q):
            return 1 - _eta(q) / dynamics.normalised_sine_envelope(q["x"], q["theta"])

        tight = reference_value(gap, p | {"theta": 1e-4})
        assert classify(tight, 0.0, 1e-4 * max(zeta, 1.0)) == "inside", (x, zeta, tight)


def test_sine_nonnegativity_needs_its_condition():
    # at resonance (x = 1) the response from rest dips below 0 at theta = 4.5 > pi:
    # (sin theta - theta cos theta)/2 undamped; the check must not claim eta >= 0 there
    p = {"x": 1.0, "theta": 4.5, "z": 0.01}
    assert classify(reference_value(_eta, p), -1.0, 0.0) == "inside"
    assert not dynamics.sine_is_nonnegative(1.0, 4.5)
    assert not dynamics.sine_is_nonnegative(2.0, 2.0)  # x theta = 4 > pi: sin(x s) < 0 late on
    # on intervals, from the upper bounds, elementwise
    theta = Interval(np.array([0.0, 2.5, 2.9]), np.array([1e-3, 2.9, 3.2]))
    np.testing.assert_array_equal(dynamics.sine_is_nonnegative(interval("2e-3"), theta), [True, True, False])
    env = dynamics.normalised_sine_envelope(Interval(2e-3, 2.2e-3), theta)
    assert np.all(env.hi >= 2.2e-3 * theta.hi**3 / 6 * (1 - 1e-15))


# --------------------------------------------------------------------------- quantities
def test_modal_quantities_of_the_nominal_stack():
    p = parameters.nominal(hal=150e-6)
    beam = cantilever_from_parameters(p)
    f_r = actuation.first_resonance(beam)
    q = model.QUANTITIES
    assert q["omega_r"](p) == pytest.approx(2 * math.pi * f_r, rel=1e-15)
    assert q["f_d"](p) == pytest.approx(f_r * math.sqrt(1 - 0.02**2), rel=1e-14)
    assert q["t_s"](p) == pytest.approx(math.log(50) / (0.02 * 2 * math.pi * f_r), rel=1e-14)
    K0 = actuation.static_gain(beam)
    assert q["G_peak"](p) == pytest.approx(K0 / (2 * 0.02 * math.sqrt(1 - 0.02**2)), rel=1e-14)
    assert q["y_step"](p | {"t": 10.0}) == pytest.approx(q["y"](p), rel=1e-12)


def _dynamic_box(**extra):
    box = tolerance_box(overrides={"hal": interval("150e-6")} | extra)
    return box


@pytest.mark.parametrize(
    "name, extra",
    [
        ("omega_r", {}),
        ("f_d", {}),
        ("t_s", {}),
        ("y_step", {"u": interval("100"), "t": Interval(1e-4, 3e-3)}),
        ("y_sine", {"u": interval("100"), "t": Interval(0.2, 0.21)}),
        ("uo_sine", {"u": interval("100"), "t": Interval(0.2, 0.21)}),
        ("yhat_error_sine", {"u": interval("100"), "t": Interval(0.2, 0.21)}),
        ("G_mag", {"f": Interval(400.0, 500.0)}),
        ("G_db", {"f": Interval(400.0, 500.0)}),
        ("G_phase", {"f": Interval(400.0, 500.0)}),
        ("f_peak", {}),
        ("G_peak", {}),
        ("f_bw", {}),
    ],
)
def test_quantities_enclose_the_50_digit_reference(name, extra):
    box = _dynamic_box(**extra)
    assert_encloses(model.QUANTITIES[name].func, box)  # midpoint and corners


@pytest.mark.parametrize("zeta", [Interval(0.2, 0.4), interval("1"), Interval(1.5, 3.0)])
def test_every_regime_encloses(zeta):
    t = Interval(np.array([0.0, 1e-3, 5e-3]), np.array([1e-4, 2e-3, 8e-3]))
    box = {"K": Interval(2e-6, 2.2e-6), "wr": Interval(2900.0, 3100.0), "zeta": zeta, "t": t}

    def step(p):
        return dynamics.step_response(p["K"], p["wr"], p["zeta"], 100, p["t"])

    def ramp(p):
        return dynamics.ramp_response(p["K"], p["wr"], p["zeta"], 1000, p["t"])

    def sine(p):
        return dynamics.sine_response(p["K"], p["wr"], p["zeta"], 100, 200, p["t"])

    pts = [
        {"K": 2.1e-6, "wr": w, "zeta": float(zeta.lo) if i else float(zeta.hi), "t": tt}
        for i, (w, tt) in enumerate([(2900.0, 5e-5), (3100.0, 1e-4), (3000.0, 0.0)])
    ]
    pts = [p | {"t": np.array([p["t"], 1.5e-3, 7e-3])} for p in pts]
    for f in (step, ramp, sine):
        assert_encloses(f, box, pts)


def test_piecewise_linear_encloses_on_cells_cut_at_breakpoints():
    drive = dynamics.PiecewiseLinearDrive((0.0, 0.002, 0.005), (0.0, 100.0, 0.0))
    cuts = np.linspace(0.0, 0.008, 17)  # 0.002 and 0.005 are cuts
    t = Interval(cuts[:-1], cuts[1:])
    box = {"K": Interval(2e-6, 2.2e-6), "wr": Interval(2900.0, 3100.0), "zeta": Interval(0.01, 0.03), "t": t}

    def f(p):
        return dynamics.piecewise_linear_response(p["K"], p["wr"], p["zeta"], drive, p["t"])

    mids = 0.5 * (cuts[:-1] + cuts[1:])
    assert_encloses(
        f,
        box,
        [{"K": 2.2e-6, "wr": 2900.0, "zeta": 0.01, "t": mids}, {"K": 2e-6, "wr": 3100.0, "zeta": 0.03, "t": cuts[1:]}],
    )
    with pytest.raises(InputError, match=r"straddles the drive breakpoint 0\.002 s"):
        f(box | {"t": Interval(0.001, 0.003)})


# --------------------------------------------------------------------------- refused inputs
def test_refused_inputs_name_field_value_unit():
    with pytest.raises(InputError, match=r"zeta = .*must be > 0"):
        dynamics.step_response(K, WR, 0.0, 1.0, 0.1)
    with pytest.raises(InputError, match=r"zeta = .*must be > 0"):
        dynamics.step_response(K, WR, Interval(-0.01, 0.03), 1.0, 0.1)
    with pytest.raises(InputError, match=r"zeta = '\[0.9, 1.1\]' \(dimensionless.*split the box at 1"):
        dynamics.step_response(K, WR, Interval(0.9, 1.1), 1.0, 0.1)
    with pytest.raises(InputError, match=r"t = '-0.1' s: must be >= 0"):
        dynamics.step_response(K, WR, 0.02, 1.0, -0.1)
    with pytest.raises(InputError, match=r"f = '0.0' Hz: must be > 0"):
        dynamics.sine_response(K, WR, 0.02, 1.0, 0.0, 0.1)
    with pytest.raises(InputError, match=r"omega = '-1.0' rad/s: must be > 0"):
        dynamics.magnitude(K, WR, 0.02, -1.0)
    with pytest.raises(InputError, match=r"zeta = '0.8' .*1/sqrt\(2\)"):
        dynamics.peak_magnification(0.8)
    with pytest.raises(InputError, match=r"drive.times\[0\] = 0.1 s"):
        dynamics.PiecewiseLinearDrive((0.1, 0.2), (0.0, 1.0))
    with pytest.raises(InputError, match=r"drive.times\[2\] = 0.1 s: must be > times\[1\]"):
        dynamics.PiecewiseLinearDrive((0.0, 0.2, 0.1), (0.0, 1.0, 2.0))
