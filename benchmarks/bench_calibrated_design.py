"""Benchmark: example (c) with the calibrated observer (issue 14: complete within 60 s)
and the three-tolerance synthesis (issue 14: within 30 s).

Run:  .venv/bin/python benchmarks/bench_calibrated_design.py [--max-seconds 120] [--repeats 1]

The design query of ``examples/observer_levers.py`` (L, hah, hal and the PVDF film; the
actuator specs, ``|dp| >= 5e-8 C/m`` and the calibrated observer error
``|yhat - y| <= 5 um`` over ``t in [0, 1] s``, ``|y| <= 100 um``; the default tolerances
and calibration). Prints one row per run: wall time, whether the paving is complete
(every box decided down to its eps), the box counts and the inside share of the design
box (a lower bound, rounded down). Then one row per run of the tolerance synthesis of
``examples/observer_levers.py`` (t): tolerances on Rp, Cp (relative) and hs (absolute) for
the calibrated observer error <= 5 um over 1 s: wall time, completeness, box counts,
robust corner checks and the number of front corners. Then the same synthesis read from
the TOML spec ``examples/tolerance_front.toml`` (the path of ``robustpiezo design``), whose
front must be the same corners.
"""

from __future__ import annotations

import argparse
import sys
import time
from fractions import Fraction
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))

from observer_levers import query_c_calibrated, tolerance_front

from robustpiezo import design
from robustpiezo.calibration import Calibration
from robustpiezo.formatting import format_lower
from robustpiezo.observer_error import ObserverSettings
from robustpiezo.tolerances import Front


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--max-seconds", type=float, default=120.0)
    ap.add_argument("--repeats", type=int, default=1)
    args = ap.parse_args()
    spec = query_c_calibrated(Calibration())
    print("| run | wall time | complete | inside | boundary | outside | inside share |")
    print("|---|---|---|---|---|---|---|")
    for i in range(args.repeats):
        start = time.perf_counter()
        pv = design.solve(spec, max_seconds=args.max_seconds)
        wall = time.perf_counter() - start
        total = sum(design.exact_volume(pv, part) for part in (pv.inside, pv.boundary, pv.outside))
        share = format_lower(design.exact_volume(pv, pv.inside) / total, "%", digits=4)
        c = pv.counts
        boxes = f"{c['inside']} | {c['boundary']} | {c['outside']}"
        print(f"| {i + 1} | {wall:.1f} s | {pv.complete} | {boxes} | >= {share} % |")
    um = Fraction(1, 10**6)
    settings = ObserverSettings(ymax=100 * um, T=Fraction(1), spec=5 * um, horizon_max=Fraction(600))
    print("\nthree-tolerance synthesis (Rp, Cp rel; hs abs), calibrated observer, 5 um over 1 s")
    print("| run | wall time | complete | inside | boundary | outside | corner checks | front corners |")
    print("|---|---|---|---|---|---|---|---|")
    for i in range(args.repeats):
        start = time.perf_counter()
        front = tolerance_front(Calibration(), settings)
        wall = time.perf_counter() - start
        if not isinstance(front, Front):
            print(f"| {i + 1} | {wall:.1f} s | {front} |")
            continue
        c = front.counts
        boxes = f"{c['inside']} | {c['boundary']} | {c['outside']}"
        print(f"| {i + 1} | {wall:.1f} s | {front.complete} | {boxes} | {front.checks} | {len(front.front)} |")
    spec = design.load(Path(__file__).resolve().parents[1] / "examples" / "tolerance_front.toml")
    print("\nthe same synthesis from examples/tolerance_front.toml (robustpiezo design)")
    print("| run | wall time | complete | inside | boundary | outside | corner checks | same front |")
    print("|---|---|---|---|---|---|---|---|")
    for i in range(args.repeats):
        start = time.perf_counter()
        from_spec = spec.solve()
        wall = time.perf_counter() - start
        if not isinstance(from_spec, Front):
            print(f"| {i + 1} | {wall:.1f} s | {from_spec} |")
            continue
        c = from_spec.counts
        boxes = f"{c['inside']} | {c['boundary']} | {c['outside']}"
        same = isinstance(front, Front) and from_spec.front == front.front
        print(f"| {i + 1} | {wall:.1f} s | {from_spec.complete} | {boxes} | {from_spec.checks} | {same} |")


if __name__ == "__main__":
    main()
