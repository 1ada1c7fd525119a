"""Tightness and speed of the Sec. 4.2 sine tubes (``uo_sine``, ``yhat_error_sine``).

Usage::

    .venv/bin/python benchmarks/bench_sine_tubes.py [--runs 3] [--cells 10]

On the default tolerance box with ``u = 100 V``, ``f = 1 Hz`` and ``--cells`` cells of
``[0, 1]`` s, prints per quantity and method the worst and median per-cell ratio
``wid(outer)/wid(inner)`` and the wall and CPU time of the tube (medians of ``--runs``
fresh processes, the range in brackets; the 2-core machine is shared, so CPU is the fair
measure):

- ``sine_tube``: :func:`robustpiezo.dynamics.sine_tube` (the affine form, ``eta`` enclosed
  per sub-cell, the bound engine with ``eta`` a variable);
- ``engine, composition``: the bound engine on the full box with ``t`` a parameter
  (``quantity_tube``'s settings) on the quantity written as ``yhat(uo(y_sine)) - y_sine``,
  the form the model had before session 6;
- ``engine, affine form``: the same on ``model.QUANTITIES[name]`` (the affine form).

Goal (session 6): ``yhat_error_sine`` median <= 1.05, worst <= 1.15, in no more time than
the engine on the composition.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robustpiezo import dynamics, interval, model
from robustpiezo.bounds import bound_many
from robustpiezo.intervals import Interval
from robustpiezo.physics import dynamics as physics_dynamics
from robustpiezo.physics import observer
from robustpiezo.physics.actuation import static_gain
from robustpiezo.physics.stack import cantilever_from_parameters
from robustpiezo.uncertainty import ToleranceSet

NAMES = ("uo_sine", "yhat_error_sine")
METHODS = ("sine_tube", "engine, composition", "engine, affine form")


def composition(name: str):
    """The quantity composed as ``yhat(uo(y_sine)) - y_sine`` (the pre-session-6 model)."""

    def f(p):
        beam = cantilever_from_parameters(p)
        wr = physics_dynamics.natural_angular_frequency(beam)
        y = physics_dynamics.sine_response(static_gain(beam), wr, p["zeta"], p["u"], p["f"], p["t"])
        uo = observer.true_output(p, y, p["t"], p.get("F", 0))
        return uo if name == "uo_sine" else model.default_observer().estimate(uo, p["t"]) - y

    return f


def one(method: str, name: str, cells: int) -> dict:
    box = ToleranceSet.defaults().to_box() | {"u": interval("100"), "f": interval("1")}
    wall, cpu = time.perf_counter(), time.process_time()
    if method == "sine_tube":
        tube = dynamics.sine_tube(name, box, 1.0, cells)
        outer, inner = tube.codomain, tube.attained
    else:
        f = composition(name) if method == "engine, composition" else model.QUANTITIES[name].func
        t = dynamics.time_cells(1.0, cells)
        boxes = [box | {"t": t[k]} for k in range(cells)]
        encs = bound_many(f, boxes, ratio_goal=1.005, max_iter=20, samples=64, batch=16)  # quantity_tube's
        outer = Interval(np.array([e.lo for e in encs]), np.array([e.hi for e in encs]))
        inner = Interval(np.array([float(e.inner.lo) for e in encs]), np.array([float(e.inner.hi) for e in encs]))
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    r = (outer.hi - outer.lo) / (inner.hi - inner.lo)
    return {"worst": float(r.max()), "median": float(np.median(r)), "wall": wall, "cpu": cpu}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--cells", type=int, default=10)
    ap.add_argument("--child", nargs=2, metavar=("METHOD", "NAME"), help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(one(a.child[0], a.child[1], a.cells)))
        return
    print(f"| quantity | method | worst ratio | median ratio | wall (s) | CPU (s) |  ({a.runs} fresh processes)")
    print("|---|---|---|---|---|---|")
    for name in NAMES:
        for method in METHODS:
            rows = []
            for _ in range(a.runs):
                out = subprocess.run(
                    [sys.executable, __file__, "--cells", str(a.cells), "--child", method, name],
                    capture_output=True,
                    text=True,
                    check=True,
                )
                rows.append(json.loads(out.stdout.strip().splitlines()[-1]))

            def med(key: str, rows: list = rows) -> str:
                v = np.array([r[key] for r in rows])
                return f"{np.median(v):.2f} [{v.min():.2f}, {v.max():.2f}]"

            ratios = f"{rows[0]['worst']:.4f} | {rows[0]['median']:.4f}"
            print(f"| {name} | {method} | {ratios} | {med('wall')} | {med('cpu')} |")


if __name__ == "__main__":
    main()
