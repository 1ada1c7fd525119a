"""What makes the observer meet a tight spec: calibration and the reset period.

Run:  .venv/bin/python examples/observer_levers.py [--out DIR] [--max-seconds S]

(c) again, with the calibrated observer: query (c) of examples/design_queries.py (L, hah,
    hal and the PVDF film, the actuator specs, |dp| >= 5e-8 C/m and |yhat - y| <= 5 um
    over t in [0, 1] s and |y| <= 100 um) with the observer calibrated on each part
    (robustpiezo.calibration, embedded defaults: reference sensor +-0.1 um on a 100 um
    stroke, +-1 mV readings, drift measured over 10 s, PVDF d31s and s11s allowed to
    shift +-2 % since the calibration). The nominal observer has no design; calibrated,
    the designs whose guaranteed error meets 5 um are found by the paving engine.
(t) the tolerance front: which tolerances on Rp, Cp (relative) and the PVDF film thickness
    hs (absolute) guarantee 5 um over 1 s (|y| <= 100 um) for the calibrated observer, every
    other parameter at its default tolerance (robustpiezo.tolerances: a staircase paving
    of the tolerance box by robust corner checks; its Pareto front, drawn).
    ibias is calibrated out (its share of the error budget is 0 %), so it is not a lever
    (its change after the calibration is: Calibration.shift_ibias).
(r) the longest integrator reset period for 5 um (and 10 um), nominal and calibrated
    observers (the latter also with the optional tau_p step: the stroke held 100 s more,
    Rp*Cp measured from its decay), at the observer design (hal = 150 um), with its proof.
"""

from __future__ import annotations

import argparse
import os
from dataclasses import replace
from fractions import Fraction

from robustpiezo import design, tolerances
from robustpiezo.calibration import CalibratedAnalysis, Calibration, error_budget, reset_schedule, schedule_table
from robustpiezo.design import DesignSpec, Requirement, VariableSpec
from robustpiezo.formatting import format_lower
from robustpiezo.observer_error import ObserverAnalysis, ObserverSettings
from robustpiezo.tolerances import Front, InfeasibleAtZero, ToleranceVariable, synthesize
from robustpiezo.uncertainty import ToleranceSet

MM, UM = 1e-3, 1e-6


def query_c_calibrated(calibration: Calibration) -> DesignSpec:
    """Query (c) with the requirement on ``yhat_error_calibrated`` (a model quantity)."""
    tol = calibration.tolerances(ToleranceSet.defaults(observer=False))
    return DesignSpec(
        "(c) full robust design, calibrated observer error <= 5 um over 1 s",
        (
            VariableSpec("L", (10 * MM, 30 * MM), 0.5 * MM, display="mm"),
            VariableSpec("hah", (100 * UM, 300 * UM), 5 * UM, display="um"),
            VariableSpec("hal", (100 * UM, 300 * UM), 5 * UM, display="um"),
            VariableSpec("hs", choices=(9 * UM, 28 * UM, 52 * UM, 110 * UM), display="um"),
        ),
        (
            Requirement("y", at_least=100 * UM, abs=True, inputs={"u": 100.0}),
            Requirement("f_r", at_least=400.0),
            Requirement("dp", at_least=5e-8, abs=True),
            Requirement(
                "yhat_error_calibrated",
                at_most=5 * UM,
                abs=True,
                inputs={"F": 0.0, "u": 0.0},
                over={"t": (0.0, 1.0), "y": (-100 * UM, 100 * UM)},
            ),
        ),
        tol,
        param_splits={"y": 2},  # e is linear in y with a part-dependent sign: split y at 0
    )


def tolerance_front(calibration: Calibration, settings: ObserverSettings) -> Front | InfeasibleAtZero:
    """(t): the front of the tolerances on Rp, Cp (relative) and hs (absolute) for which the
    calibrated observer's |yhat - y| <= spec holds for every part (SI units inside)."""
    analysis = CalibratedAnalysis(settings=settings, calibration=calibration)
    part = analysis.part_tolerances
    variables = [
        ToleranceVariable("Rp", part["Rp"].nominal, (0, Fraction(95, 100)), Fraction(5, 100)),
        ToleranceVariable("Cp", part["Cp"].nominal, (0, Fraction(95, 100)), Fraction(5, 100)),
        ToleranceVariable("hs", part["hs"].nominal, (0, Fraction(40, 10**6)), Fraction(5, 10**6), "abs", "um"),
    ]
    spec = tolerances.Requirement.of("yhat_error_calibrated", at_most=settings.spec, abs=True)
    return synthesize([spec], variables, analysis.box())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=".")
    ap.add_argument("--max-seconds", type=float, default=120.0)
    args = ap.parse_args()
    calibration = Calibration()

    spec = query_c_calibrated(calibration)
    pv = design.solve(spec, max_seconds=args.max_seconds)
    print(spec.name)
    for line in design.summary_lines(pv):
        print(line)
    total = sum(design.exact_volume(pv, part) for part in (pv.inside, pv.boundary, pv.outside))
    share = format_lower(design.exact_volume(pv, pv.inside) / total, "%", digits=4)
    status = "complete" if pv.complete else "PARTIAL: " + pv.stop_reason
    print(f"  inside >= {share} % of the design box; boxes {pv.counts}; {status}; {pv.elapsed:.1f} s")
    if not pv.best_inside_box():
        print("  no design is guaranteed at this resolution")
    png = os.path.join(args.out, "observer_levers_c.png")
    pv.plot(png, x="hah", y="hal")
    print(f"  plot: {png}")

    settings = ObserverSettings(
        ymax=Fraction(100, 10**6), T=Fraction(1), spec=Fraction(5, 10**6), horizon_max=Fraction(600)
    )
    print("\n(t) tolerances for the calibrated observer error <= 5 um over 1 s, |y| <= 100 um")
    front = tolerance_front(calibration, settings)
    print(front)
    if isinstance(front, Front):
        for x, y in (("Rp", "Cp"), ("Cp", "hs")):
            png = os.path.join(args.out, f"observer_levers_t_{x}_{y}.png")
            front.plot(png, x, y)
            print(f"  plot: {png}")
    nominal = ObserverAnalysis(settings=settings)
    calibrated = CalibratedAnalysis(settings=settings, calibration=calibration)
    print("\nerror budgets at the observer design (hal = 150 um), |y| <= 100 um, t in [0, 1] s:")
    for a in (nominal, calibrated):
        print(error_budget(a).table(top=6))
    stepped = CalibratedAnalysis(
        settings=settings, calibration=replace(calibration, tau_time=Fraction(100), tau_noise=Fraction(1, 1000))
    )
    periods = reset_schedule([nominal, calibrated, stepped], specs=["5e-6", "10e-6"])
    print("\n(r) " + schedule_table(periods, settings.ymax))


if __name__ == "__main__":
    main()
