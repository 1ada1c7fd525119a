# ruff: noqa: N803, N806 - K (static gain) and T (duration) keep their usual names
"""Tightness and speed of the dynamics tubes against their goals, and Monte Carlo beside them.

Usage::

    .venv/bin/python benchmarks/bench_dynamics.py [--cells 1000] [--fcells 500] [--mc 10000]

On the default tolerance box (``ToleranceSet.defaults()``: hal = 150 um, zeta in
[0.01, 0.03]) prints one table:

- ``step tube``: ``y(t)`` after a 100 V step over 20 periods of the first mode in
  ``--cells`` time cells (``robustpiezo.dynamics.step_tube``): worst and median per-cell
  ratio ``wid(outer)/wid(inner)`` and the time (the modal enclosure of K and wr included);
- ``Bode |G|`` and ``Bode phase``: a decade each side of the resonance in ``--fcells``
  frequency cells (``frequency_envelope``);
- ``Monte Carlo``: ``--mc`` real parameter points (uniform floats) evaluated at the two
  ends and the middle of every cell: per cell, the share of the attained (inner) range
  that the Monte Carlo range misses, ``1 - wid(MC inter inner)/wid(inner)`` (worst and
  median): how far sampling falls short of the true worst case.

- ``codac``: codac 2.1's tube of the same oscillator (``CtcLohner`` on the state
  ``(y, y', K, wr, zeta)`` with ``K' = wr' = zeta' = 0``, from rest, over the box
  ``[K] x [wr] x [zeta]`` of robustpiezo's modal enclosure: codac has no model of
  ``K(p)``, ``wr(p)``), one slice per time cell, in its own process (``--codac-python``;
  importing codac switches the process to upward rounding) with a time-out
  (``--codac-timeout``; a time-out is a result): per cell ``wid(codac)/wid(attained)``.

Goals (issue 13): step tube worst <= 1.02, median <= 1.005, <= 5 s; Bode worst <= 1.02, <= 5 s.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robustpiezo import dynamics, model
from robustpiezo.physics import dynamics as physics_dynamics
from robustpiezo.uncertainty import ToleranceSet


def monte_carlo_miss(tube: dynamics.Tube, box: dict, n: int, rng: np.random.Generator, shape) -> np.ndarray:
    """Per cell, the share of the attained range the Monte Carlo range misses."""
    p = {}
    for k, v in box.items():
        lo, hi = float(v.lo), float(v.hi)
        p[k] = rng.uniform(lo, hi, n) if hi > lo else lo
    K = np.asarray(model.QUANTITIES["K"].func(p), dtype=float) * np.ones(n)
    wr = np.asarray(model.QUANTITIES["omega_r"].func(p), dtype=float) * np.ones(n)
    zeta = np.asarray(p["zeta"], dtype=float) * np.ones(n)
    lo_c, hi_c = tube.domain.lo, tube.domain.hi
    mc_lo = np.full(len(tube), np.inf)
    mc_hi = np.full(len(tube), -np.inf)
    for x in (lo_c, 0.5 * (lo_c + hi_c), hi_c):
        for chunk in range(0, n, 500):
            sl = slice(chunk, chunk + 500)
            v = shape(K[sl, None], wr[sl, None], zeta[sl, None], x[None, :])
            mc_lo = np.minimum(mc_lo, v.min(axis=0))
            mc_hi = np.maximum(mc_hi, v.max(axis=0))
    i_lo, i_hi = tube.attained.lo, tube.attained.hi
    covered = np.clip(np.minimum(mc_hi, i_hi) - np.maximum(mc_lo, i_lo), 0, None)
    width = i_hi - i_lo
    return np.where(width > 0, 1 - covered / np.where(width > 0, width, 1), 0.0)


# codac's run, as a script for its own interpreter: argv = K_lo K_hi wr_lo wr_hi z_lo z_hi
# amplitude duration cells; prints one JSON line (slice ends of y and the time)
CODAC = """
import json, sys, time
from codac import *
K0, K1, w0, w1, z0, z1, U, T = (float(a) for a in sys.argv[1:9])
n = int(sys.argv[9])
x = VectorVar(5)  # (y, y', K, wr, zeta): y'' = wr^2 (K U - y) - 2 zeta wr y'
acc = x[3] * x[3] * (x[2] * U - x[0]) - 2.0 * x[4] * x[3] * x[1]
f = AnalyticFunction([x], vec(x[1], acc, 0.0 * x[0], 0.0 * x[0], 0.0 * x[0]))
td = create_tdomain(Interval(0, T), T / n, False)
prior = IntervalVector([[-1e3, 1e3], [-1e9, 1e9], [K0, K1], [w0, w1], [z0, z1]])
X = SlicedTube(td, prior)
X.set(IntervalVector([[0, 0], [0, 0], [K0, K1], [w0, w1], [z0, z1]]), 0.0)
start = time.process_time()
CtcLohner(f, 5, 0.1).contract(X, TimePropag.FWD)
elapsed = time.process_time() - start
lo, hi, t0, t1 = [], [], [], []
s = X.first_slice()
while s is not None:
    c, d = s.codomain()[0], s.t0_tf()
    t0.append(d.lb()); t1.append(d.ub()); lo.append(c.lb()); hi.append(c.ub())
    s = s.next_slice()
print(json.dumps({"t0": t0, "t1": t1, "lo": lo, "hi": hi, "cpu_s": elapsed}))
"""


def run_codac(python: str, me: dynamics.ModalEnclosure, box: dict, T: float, cells: int, timeout: float) -> dict:
    """codac's tube in its own process: ``{"lo", "hi", "cpu_s", "wall_s"}`` or ``{"error": why}``."""
    if not os.path.exists(python):
        return {"error": f"no codac interpreter at {python}"}
    args = [float(me.K.outer.lo), float(me.K.outer.hi), float(me.omega_r.outer.lo), float(me.omega_r.outer.hi)]
    args += [float(box["zeta"].lo), float(box["zeta"].hi), 100.0, T, cells]
    start = time.perf_counter()
    try:
        out = subprocess.run(
            [python, "-c", CODAC, *map(repr, args)], capture_output=True, text=True, timeout=timeout, check=False
        )
    except subprocess.TimeoutExpired:
        return {"error": f"time-out after {timeout:g} s"}
    wall = time.perf_counter() - start
    if out.returncode != 0:
        return {"error": (out.stderr.strip().splitlines() or ["failed"])[-1]}
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["wall_s"] = wall
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=1000)
    ap.add_argument("--fcells", type=int, default=500)
    ap.add_argument("--mc", type=int, default=10_000)
    root = Path(__file__).resolve().parents[1]
    ap.add_argument("--codac-python", default=str(root / ".venv-codac" / "bin" / "python"))
    ap.add_argument("--codac-timeout", type=float, default=300.0, help="seconds (a time-out is a result)")
    args = ap.parse_args()
    box = ToleranceSet.defaults().to_box()

    t0, c0 = time.perf_counter(), time.process_time()
    me = dynamics.modal_enclosure(box)
    t_modal, c_modal = time.perf_counter() - t0, time.process_time() - c0
    wr = float(me.omega_r.outer.mid())
    T = 20 * 2 * math.pi / wr
    t0, c0 = time.perf_counter(), time.process_time()
    step = dynamics.step_tube(box, T, args.cells, modal=me)
    t_step, c_step = time.perf_counter() - t0 + t_modal, time.process_time() - c0 + c_modal
    f_r = wr / (2 * math.pi)
    t0, c0 = time.perf_counter(), time.process_time()
    gain, phase = dynamics.frequency_envelope(box, f_r / 10, f_r * 10, args.fcells, modal=me)
    t_bode, c_bode = time.perf_counter() - t0 + t_modal, time.process_time() - c0 + c_modal

    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    miss = monte_carlo_miss(
        step, box, args.mc, rng, lambda K, w, z, t: physics_dynamics.step_response(K, w, z, 100.0, t)
    )
    t_mc = time.perf_counter() - t0

    def row(name: str, tube: dynamics.Tube, seconds: float, cpu: float, goal: str) -> str:
        r = tube.ratios
        timing = f"{seconds:.2f} s ({cpu:.2f} s CPU)"
        return f"| {name} | {len(tube)} | {r.max():.4f} | {np.median(r):.4f} | {timing} | {goal} |"

    print(f"default box, modal enclosure of K and wr: {t_modal:.2f} s (included in the times below)")
    print("| tube | cells | worst ratio | median ratio | time (wall, CPU of this process) | goal |")
    print("|---|---|---|---|---|---|")
    print(row("step y(t), 100 V, 20 periods", step, t_step, c_step, "1.02 / 1.005 / 5 s"))
    print(row("Bode |G| (dB), f_r/10 .. 10 f_r", gain, t_bode, c_bode, "1.02 / - / 5 s (both Bode rows together)"))
    print(row("Bode phase, f_r/10 .. 10 f_r", phase, t_bode, c_bode, "1.02 / - / 5 s"))
    print(
        f"| Monte Carlo {args.mc} trajectories, step | {len(step)} | miss worst {miss.max():.1%} | "
        f"miss median {np.median(miss):.1%} | {t_mc:.2f} s | (share of the attained range missed) |"
    )
    cod = run_codac(args.codac_python, me, box, T, args.cells, args.codac_timeout)
    if "error" in cod:
        print(f"| codac 2.1 CtcLohner, step, same oscillator | {len(step)} | {cod['error']} | - | - | - |")
    else:
        # per cell, the hull of codac's slices that meet the cell's interior
        s0, s1 = np.array(cod["t0"]), np.array(cod["t1"])
        s_lo, s_hi = np.array(cod["lo"]), np.array(cod["hi"])
        meet = (s0[None, :] < step.domain.hi[:, None]) & (s1[None, :] > step.domain.lo[:, None])
        c_lo = np.where(meet, s_lo[None, :], np.inf).min(axis=1)
        c_hi = np.where(meet, s_hi[None, :], -np.inf).max(axis=1)
        w_in = step.attained.hi - step.attained.lo
        r = (c_hi - c_lo) / np.where(w_in > 0, w_in, np.nan)
        prior = (c_hi - c_lo) >= 1e3  # the prior box (+-1 km): no information left
        gone = float(step.domain.lo[int(np.argmax(prior))]) * 1e3 if prior.any() else math.nan
        print(
            f"| codac 2.1 CtcLohner, step, same oscillator | {len(step)} | {np.nanmax(r):.3g} | "
            f"{np.nanmedian(r):.3g} | {cod['wall_s']:.2f} s ({cod['cpu_s']:.2f} s CPU) | "
            f"first cell {r[0]:.3g}, second {r[1]:.3g}; the prior box (no information) from t = {gone:.3f} ms |"
        )
    k = step.loosest()
    print(f"loosest step cell: t in [{step.domain.lo[k] * 1e3:.4f}, {step.domain.hi[k] * 1e3:.4f}] ms")


if __name__ == "__main__":
    main()
