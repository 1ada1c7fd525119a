"""Guaranteed stability margins of two loops around the actuator, over the whole tolerance box.

Run:  .venv/bin/python examples/control_margins.py [--samples N]

(the `robustpiezo dynamics` command takes no controller, so the margins are an API:
robustpiezo.control.IntervalPlant). The plant is the first bending mode, drive V -> tip m,
over the default tolerance box (zeta in [0.01, 0.03]); every claim holds for every part.

1. PI, kp = 1e5 V/m, ki = 1e7 V/(m s): three gain crossovers per part (one at low
   frequency, two around the lightly damped resonance, where |L| > 1).
2. A conditionally stable loop, C(s) = kc (s + 10)^2 / s^3 (kc = 20 / 2.7e-6 V/m):
   stable at its gain, unstable if the gain is reduced about 3.5 times (the low-frequency
   loop kc K (s + 10)^2 / s^3 needs kc K > 5) or raised about 2.5 times (the resonance).

Beside each guaranteed bound: python-control's `stability_margins` on N sampled plants
and the corners (an estimate that may miss the worst part; it must lie inside the bounds).
"""

from __future__ import annotations

import argparse
import sys

import control

from robustpiezo.control import IntervalPlant, controller_from, pid
from robustpiezo.errors import InputError


def sampled(plant: IntervalPlant, ctrl, n: int) -> dict[str, float]:
    """Worst sampled margins (python-control, every crossover): estimates, no guarantee."""
    c_tf = controller_from(ctrl).transfer_function()
    pms, ups, downs = [], [], []
    for g in [plant.nominal(), *plant.corners(64), *plant.samples(n, seed=1)]:
        gm, pm, *_ = control.stability_margins(c_tf * g, returnall=True)
        pms += list(pm)
        ups.append(min((m for m in gm if m > 1), default=float("inf")))
        downs.append(max((m for m in gm if m < 1), default=0.0))
    return {"pm_min": min(pms), "pm_max": max(pms), "gm_up": min(ups), "gm_down": max(downs), "plants": n + 65}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=200, help="sampled plants for the estimate (default 200)")
    args = parser.parse_args(argv)
    if args.samples < 0:
        print(f"error: --samples = {args.samples} plants: must be >= 0", file=sys.stderr)
        return 2
    plant = IntervalPlant()
    loops = {
        "PI kp = 1e5 V/m, ki = 1e7 V/(m s)": pid(1e5, 1e7),
        "conditionally stable kc (s + 10)^2 / s^3": control.tf(
            [20 / 2.7e-6, 2 * 10 * 20 / 2.7e-6, 100 * 20 / 2.7e-6], [1, 0, 0, 0]
        ),
    }
    try:
        for name, ctrl in loops.items():
            print(f"== {name}")
            print(plant.robust_stability(ctrl))
            print(plant.gain_margin(ctrl))
            print(plant.downward_gain_margin(ctrl))
            print(plant.phase_margin(ctrl))
            s = sampled(plant, ctrl, args.samples)
            print(
                f"sampled ({s['plants']} plants, estimate): phase margins in "
                f"[{s['pm_min']:.4f}, {s['pm_max']:.4f}] deg, smallest upward gain margin {s['gm_up']:.4g}, "
                f"largest downward {s['gm_down']:.4g}"
            )
            print()
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
