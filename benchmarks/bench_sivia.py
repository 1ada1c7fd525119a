# ruff: noqa: N806  (L, D, H are the paper symbols)
"""Benchmark: codac.sivia against robustpiezo.paving on the same design queries, same eps.

Run:  .venv/bin/python benchmarks/bench_sivia.py [--codac-python .venv-codac/bin/python] [--only QUERY]
      [--repeats 3] [--timeout 600]    (time column: the median of the repeats)

codac 2.1 (PyPI ``codac``, an optional bench dependency: install it in its own venv,
e.g. ``python -m venv /tmp/venv-codac && /tmp/venv-codac/bin/pip install codac``) runs in
its own subprocess: importing codac switches the process to upward rounding. Every run
(codac and robustpiezo) is a fresh subprocess, so peak memory (max RSS) is per run: the
"RSS MB" column is the run's own process (for dask: the driver, which also holds the
LocalCluster's scheduler and nannies), "wRSS MB" its largest worker process's (local
processes: the largest child; dask: the largest worker's, asked with ``Client.run``).
robustpiezo runs with pave's default, every core, except the "1 process" rows; the 4-D
query also runs on 2 local processes and on a dask LocalCluster of 2 worker processes
over TCP (robustpiezo[distributed]; the cluster's start is not timed, the tasks' transfer is).

Queries (units of the table: L, w in mm, thicknesses in um, areas in mm*um):
* actuator 2-D, plain: L in [5, 30] mm, h in [50, 300] um (hah = hal = h, hs = 50 um,
  w = 2 mm), y(100 V) >= 100 um, f_r >= 400 Hz, eps = 0.1 (mm, um);
* actuator 2-D, robust: the same for every d31a in +-10 %, s11a in +-5 % (codac: the
  parameters as interval constants);
* 4-D robust: L in [5, 30] mm, w in [1, 4] mm, hah, hal in [50, 300] um, the full
  default tolerance box (d31a, s11a, d31s, s11s, hs +-2 um), same specs plus a blocking
  force F_b >= 50 mN (so that w matters), eps = 2 in (mm, 0.1 mm, um, um). Its formula
  is the library's form of Eqs. 2-6 (per unit width, moduli relative to the PZT, the
  rigidity in Lagrange's form: no cancellation), for both engines: the textbook form
  with the neutral axis zb and cubes gives derivative enclosures containing 0 or
  infinite on large boxes, and no interval engine decided anything in 60 s with it.
* 5-D robust (``--only 5d-robust``, the scaling query): the 4-D query with the film
  thickness hs in [20, 100] um as a fifth design variable (no longer a tolerance),
  eps = 4, hah's 3.85 and w's 3.7 (one bisection more each than at 4: see QUERIES for
  the times that sized it, >= 60 s in one process); rows on 1 and 2 local processes and a
  dask LocalCluster of 2 workers, and the machine's ceiling: the 1-process run twice at
  once ("2 side by side": two independent processes, no communication), whose tasks'
  CPU against the 1-process row's is what two busy cores cost the same work (printed
  under CEILING, with the speed-up of 2 workers that this CPU inflation leaves).
``--rows TEXT`` (repeatable) runs only the robustpiezo rows whose label holds TEXT.
The exact robust area of the 2-D query is computed independently on a fine grid at the
parameter box's corners (y and f_r are monotone in d31a and s11a).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import textwrap

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)

# The model in closed form (docs/MODEL.md, three-layer stack), written once as text so that
# codac (its expression language) and robustpiezo (Interval kind) run the same formula.
FORMULA = """
def cube(e):  # products, not powers: both engines evaluate the same operations
    return e * e * e


def sq(e):
    return e * e


def stack(L, w, hah, hal, hs, d31a, s11a, s11s, u, rho_a, rho_s, sqrt, lam2, pi, want=("y", "fr", "fb")):
    # per unit width and per PZT modulus (the library's form: w and s11a cancel), with the
    # rigidity about the neutral axis in Lagrange's form, a sum of positive terms
    # D/(w Ea) = sum_i r_i t_i^3/12 + sum_{i<j} r_i t_i r_j t_j (c_i - c_j)^2 / sum_i r_i t_i
    # (r = E/Ea; c_i - c_j: distances between the layer centres), equal to Eqs. 3-5.
    # Only the outputs in `want` are computed (None for the others).
    arm = hal / 2 + hs + hah / 2  # centre distance of the two PZT layers
    y = fr = fb = None
    if "y" in want or "fr" in want:
        rs = s11a / s11s
        Drel = (cube(hal) + rs * cube(hs) + cube(hah)) / 12 + (
            hal * rs * hs * sq(hal / 2 + hs / 2) + hal * hah * sq(arm) + rs * hs * hah * sq(hs / 2 + hah / 2)
        ) / (hal + rs * hs + hah)
    if "y" in want:
        y = (-d31a) * arm * L * L * u / (2 * Drel)
    if "fr" in want:
        mu_w = rho_a * hah + rho_s * hs + rho_a * hal
        fr = lam2 / (2 * pi * L * L) * sqrt(Drel / (s11a * mu_w))
    if "fb" in want:
        fb = 3 * w * (-d31a) * arm * u / (2 * s11a * L)  # blocking force 3 D y / L^3
    return y, fr, fb


def stack_sym(L, w, h, hs, d31a, s11a, s11s, u, rho_a, rho_s, sqrt, lam2, pi, want=("y", "fr")):
    # symmetric stack hah = hal = h: zb at mid-height, so D needs no zb (no dependency)
    Ea = 1 / s11a
    Es = 1 / s11s
    a = h + hs / 2
    b = hs / 2
    D = (w / 3) * (2 * Ea * (cube(a) - cube(b)) + 2 * Es * cube(b))
    y = fr = None
    if "y" in want:
        m = w * (-d31a) * Ea * (h + hs)
        y = m * L * L * u / (2 * D)
    if "fr" in want:
        mu = w * (rho_a * 2 * h + rho_s * hs)
        fr = lam2 / (2 * pi * L * L) * sqrt(D / mu)
    return y, fr, None
"""

QUERIES = {
    # name: (variables [(name, lo, hi, unit scale to SI)], uncertain?, eps in design units)
    "2d-plain": ([("L", 5, 30, 1e-3), ("h", 50, 300, 1e-6)], "none", 0.1),
    "2d-robust": ([("L", 5, 30, 1e-3), ("h", 50, 300, 1e-6)], "d31a,s11a", 0.1),
    "4d-robust": (
        [("L", 5, 30, 1e-3), ("w", 10, 40, 1e-4), ("hah", 50, 300, 1e-6), ("hal", 50, 300, 1e-6)],
        "full",
        2.0,
    ),
    # the 4-D query plus the film thickness hs as a design variable (no longer a
    # tolerance), all three specs depending on it
    "5d-robust": (
        [
            ("L", 5, 30, 1e-3),
            ("w", 10, 40, 1e-4),
            ("hah", 50, 300, 1e-6),
            ("hal", 50, 300, 1e-6),
            ("hs", 20, 100, 1e-6),
        ],
        "full",
        # sized for >= 60 s in one process (issue 15). Boxes are halved, so the work changes
        # only where an eps crosses a width range/2^k: hah's 3.85 gives it one bisection
        # more (250/64 = 3.906 um), w's 3.7 one more (30/8 = 3.75, in 0.1 mm). Session 7
        # (the engine of cc47913, one process, CPU seconds side by side at load 10-17): the session-6
        # sizing {"*": 4, "hah": 3.85} 78.7 s CPU (58.7 s on a quiet machine, lead, cc47913:
        # under the 60 s asked), with w at 3.7 104.3 s (x 1.33; 95.9 s, 95.0 s CPU, at load 1.1-1.8 on 01daab5; 2.97e6
        # inside, 4.28e6 boundary boxes), with hal at 3.85 instead over 154 s (x 1.96, stopped);
        # L in [5, 35] mm (coarser L boxes, 3.75 mm) 82.8 s against 83.6 s, no more work.
        # Earlier: eps 4 for all 52.7 s (575675a); 3.5 for all over 334 s of CPU.
        {"*": 4.0, "hah": 3.85, "w": 3.7},
    ),
}

# the 4-D query also asks for a blocking force (N), so that the width w matters
# The 5-D query's up-front memory estimate (pave's check: 4 boundary boxes per constraint
# and eps cell, ~500 bytes each) is 13.0 GB at eps 3.5, over half of this machine's memory,
# while the run's peak is about 1 GB (at eps 4: 0.9 GB, 2.5e6 boxes against 1.6e7
# estimated): the query passes its own budget, 16 GiB (max_memory, bytes).
EXTRA = {"4d-robust": {"fb": 0.05}, "5d-robust": {"fb": 0.05, "max_memory": 2**34}}

# The symmetric closed form has s11a twice (in m and in D): the sign of dy/ds11a is then
# unknown on the whole tolerance interval, so robustpiezo splits it into 4 pieces there.
# The library's form (relative moduli, s11a cancels) and the 4-D form need no splits.
CLOSED_FORM_SPLITS = {"2d-robust": {"s11a": 4}}

CODAC = (
    textwrap.dedent(
        """
    import json, resource, sys, time
    from codac import *
    """
    )
    + FORMULA
    + textwrap.dedent(
        """
    q = json.loads(sys.argv[1])
    names = [v[0] for v in q["vars"]]
    x = VectorVar(len(names))
    v = {n: x[i] * q["vars"][i][3] for i, n in enumerate(names)}
    P = q["params"]
    def par(k):
        lo, hi = P[k]
        return Interval(lo, hi) if lo != hi else lo
    if "h" in v:
        y, fr, fb = stack_sym(v["L"], par("w"), v["h"], par("hs"), par("d31a"), par("s11a"), par("s11s"), 100.0,
                          7800.0, 1780.0, sqrt, 1.87510406871196 ** 2, 3.141592653589793)
    else:
        y, fr, fb = stack(v["L"], v.get("w", par("w")), v["hah"], v["hal"], v.get("hs", par("hs")), par("d31a"),
                      par("s11a"),
                      par("s11s"), 100.0, 7800.0, 1780.0, sqrt, 1.87510406871196 ** 2, 3.141592653589793)
    if q.get("fb"):
        f = AnalyticFunction([x], vec(y * 1e6, fr, fb * 1e3))
        Y = IntervalVector([[100, oo], [400, oo], [q["fb"] * 1e3, oo]])
    else:
        f = AnalyticFunction([x], vec(y * 1e6, fr))
        Y = IntervalVector([[100, oo], [400, oo]])
    X = IntervalVector([[a, b] for (_, a, b, _) in q["vars"]])
    t = time.perf_counter()
    p = sivia(X, f, Y, min(q["eps"].values()) if isinstance(q["eps"], dict) else q["eps"])
    t = time.perf_counter() - t
    def area(boxes):
        s = 0.0
        for b in boxes:
            a = 1.0
            for i in range(len(names)):
                a *= b[i].diam()
            s += a
        return s
    ins = p.boxes(PavingInOut.inner)
    bnd = p.boxes(PavingInOut.bound)
    print(json.dumps({"time": t, "inside": area(ins), "boundary": area(bnd), "n_inside": len(ins),
                      "n_boundary": len(bnd), "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
    """
    )
)

RP = (
    textwrap.dedent(
        """
    import json, os, resource, sys, time, warnings
    import numpy as np
    from robustpiezo import numeric
    from robustpiezo.intervals import Interval, interval
    from robustpiezo.paving import Constraint, Problem, Uncertain, Variable, pave
    from robustpiezo.physics.actuation import lambda1_bracket
    """
    )
    + FORMULA
    + textwrap.dedent(
        """
    q = json.loads(sys.argv[1])
    lam = Interval(*lambda1_bracket())
    lam2 = lam ** 2
    pi = Interval(3.141592653589793, np.nextafter(3.141592653589793, 4))
    def quantity(which):
        def f(p):
            if "h" in p:
                y, fr, fb = stack_sym(p["L"], p["w"], p["h"], p["hs"], p["d31a"], p["s11a"], p["s11s"], p["u"],
                                  p["rho_a"], p["rho_s"], numeric.sqrt, lam2, pi, want=(which,))
            else:
                y, fr, fb = stack(p["L"], p["w"], p["hah"], p["hal"], p["hs"], p["d31a"], p["s11a"], p["s11s"], p["u"],
                              p["rho_a"], p["rho_s"], numeric.sqrt, lam2, pi, want=(which,))
            return {"y": y, "fr": fr, "fb": fb}[which]
        return f
    if q["model"] == "library":
        from robustpiezo.paving import ModelQuantity
        tied = {"hah": "h", "hal": "h"} if any(n == "h" for (n, *_r) in q["vars"]) else {}
        def quantity(which):  # noqa: F811 - the library's model, as robustpiezo design builds it
            return ModelQuantity({"y": "y", "fr": "f_r", "fb": "F_b"}[which], sets=tied)
        warnings.simplefilter("ignore")
    eps = q["eps"] if isinstance(q["eps"], dict) else {}  # per variable, "*" for the others
    vs = tuple(Variable(n, a * s, b * s, eps.get(n, eps.get("*", q["eps"])) * s) for (n, a, b, s) in q["vars"])
    fixed = {k: interval(v) for k, v in q["fixed"].items()}
    if q["model"] == "library":
        from robustpiezo.parameters import PARAMETERS
        names = {v.name for v in vs} | ({"hah", "hal"} if "h" in {v.name for v in vs} else set()) | set(q["params"])
        for k, spec in PARAMETERS.items():
            if k not in names:
                fixed.setdefault(k, interval(spec.nominal))
    unc = []
    for k, (lo, hi) in q["params"].items():
        if k in {v.name for v in vs}:
            continue  # a design variable, not a parameter
        if lo == hi:
            fixed.setdefault(k, Interval(lo))
        else:
            unc.append(Uncertain(k, lo, hi))
    cs = (Constraint("y", quantity("y"), lo=100e-6), Constraint("f_r", quantity("fr"), lo=400.0))
    if q.get("fb"):
        cs += (Constraint("F_b", quantity("fb"), lo=q["fb"]),)
    prob = Problem(vs, cs, tuple(unc), fixed, q.get("splits", {}))
    kw = {}
    if q.get("dask"):  # a LocalCluster of worker processes over TCP; its start is not timed
        import dask
        import yaml
        from distributed import Client, LocalCluster
        # examples/dask/robustpiezo.yaml, the config the README gives dask's workers and
        # scheduler (each setting's measured cost is in the file): loaded before the
        # cluster starts, so that its scheduler, nannies and workers all read it
        with open(q["dask_config"]) as fh:
            dask.config.update(dask.config.config, yaml.safe_load(fh), priority="new")
        cluster = LocalCluster(n_workers=q["dask"], threads_per_worker=1, processes=True, dashboard_address=None,
                               protocol="tcp")
        kw["executor"] = Client(cluster)
    def workers_cpu():  # CPU seconds of the dask workers so far
        def own():
            u = resource.getrusage(resource.RUSAGE_SELF)
            return u.ru_utime + u.ru_stime
        return sum(kw["executor"].run(own).values()) if q.get("dask") else 0.0
    w0, c0, ch0 = workers_cpu(), time.process_time(), resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    pv = pave(prob, nominal=q["nominal"], workers=q.get("workers"), refine_slices=q.get("refine", 8),
              max_memory=q.get("max_memory"), **kw)
    t = time.perf_counter() - t
    cpu, ch1 = time.process_time() - c0, resource.getrusage(resource.RUSAGE_CHILDREN)
    # the paving's peak, before the volumes below add their temporaries
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    # local workers are reaped when pave closes its pool, so they count as children here
    wcpu = workers_cpu() - w0 + (ch1.ru_utime + ch1.ru_stime) - (ch0.ru_utime + ch0.ru_stime)
    worker_rss = 0
    if q.get("dask"):  # the largest worker's peak memory, like RUSAGE_CHILDREN for local processes
        peaks = kw["executor"].run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
        worker_rss = max(peaks.values(), default=0)
        kw["executor"].close()
        cluster.close()
    scale = np.prod([s for (_, _, _, s) in q["vars"]])
    print(json.dumps({"time": t, "inside": pv.inside_volume / scale, "boundary": pv.boundary_volume / scale,
                      "n_inside": len(pv.inside), "n_boundary": len(pv.boundary), "complete": pv.complete,
                      "cpu": cpu, "workers_cpu": wcpu, "tasks": pv.task_times, "load": os.getloadavg()[0],
                      "rss_mb": rss / 1024,
                      "worker_rss_mb": max(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, worker_rss) / 1024}))
    """
    )
)


def _params(kind: str) -> dict[str, tuple[float, float]]:
    """Uncertain box as outward float pairs (the tolerance decimals of parameters.PARAMETERS)."""
    nominal = {"d31a": -320e-12, "s11a": 16e-12, "s11s": 3.65e-10, "hs": 50e-6, "w": 2e-3}
    p = {k: (v, v) for k, v in nominal.items()}
    if kind in ("d31a,s11a", "full"):
        p["d31a"] = (-352e-12, -288e-12)
        p["s11a"] = (15.2e-12, 16.8e-12)
    if kind == "full":
        p["s11s"] = (3.285e-10, 4.015e-10)
        p["hs"] = (48e-6, 52e-6)
    return {k: (min(a, b), max(a, b)) for k, (a, b) in p.items()}


def _exact_area_2d(n: int = 4000) -> tuple[float, float]:
    """Exact nominal and robust areas (mm*um) of the 2-D query on an n x n midpoint grid."""
    import numpy as np

    lam2 = 1.87510406871196**2
    L = (np.arange(n) + 0.5) / n * 25e-3 + 5e-3
    h = (np.arange(n) + 0.5) / n * 250e-6 + 50e-6
    LL, HH = np.meshgrid(L, h, indexing="ij")
    ns = {}
    exec(FORMULA, ns)  # the same closed form, in floats
    cell = 25 * 250 / n**2

    def ok(d31, s11):
        y, fr, _fb = ns["stack"](
            LL, 2e-3, HH, HH, 50e-6, d31, s11, 3.65e-10, 100.0, 7800.0, 1780.0, np.sqrt, lam2, np.pi
        )
        return (y >= 100e-6) & (fr >= 400)

    nominal = ok(-320e-12, 16e-12).sum() * cell
    robust = np.ones_like(LL, dtype=bool)
    for d in (-288e-12, -352e-12):
        for s in (15.2e-12, 16.8e-12):
            robust &= ok(d, s)
    return float(nominal), float(robust.sum() * cell)


def _run(python: str, script: str, q: dict, timeout: float) -> dict | None:
    env = dict(os.environ, PYTHONPATH=ROOT)
    try:
        r = subprocess.run(
            [python, "-c", script, json.dumps(q)], capture_output=True, text=True, timeout=timeout, env=env, check=False
        )
    except subprocess.TimeoutExpired:
        return {"error": f"timeout {timeout:.0f} s"}
    if r.returncode != 0:
        return {"error": r.stderr.strip().splitlines()[-1] if r.stderr.strip() else f"exit {r.returncode}"}
    return json.loads(r.stdout.strip().splitlines()[-1])


def _run_pair(python: str, script: str, q: dict, timeout: float) -> dict:
    """Two independent runs of ``q`` started at once (two processes side by side, no
    communication): what the machine gives each of two processes busy at the same time.

    Returns the slower one's time as ``time``, both runs as ``pair`` (or ``error``)."""
    env = dict(os.environ, PYTHONPATH=ROOT)
    procs = [
        subprocess.Popen(
            [python, "-c", script, json.dumps(q)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
        )
        for _ in range(2)
    ]
    runs = []
    for p in procs:
        try:
            out, err = p.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            for other in procs:
                other.kill()
                other.communicate()
            return {"error": f"timeout {timeout:.0f} s"}
        if p.returncode != 0:
            return {"error": err.strip().splitlines()[-1] if err.strip() else f"exit {p.returncode}"}
        runs.append(json.loads(out.strip().splitlines()[-1]))
    slow = max(runs, key=lambda r: r["time"])
    return {**slow, "pair": runs}


def _median_run(python: str, script: str, q: dict, timeout: float, repeats: int) -> dict | None:
    """``repeats`` fresh runs (each its own process); the median time, the rest of the last run."""
    runs = []
    for _ in range(max(1, repeats)):
        r = _run_pair(python, script, q, timeout) if q.get("pair") else _run(python, script, q, timeout)
        if r is None or "error" in r:  # a timeout or failure is not repeated
            return r
        runs.append(r)
    times = sorted(r["time"] for r in runs)
    return {**runs[-1], "time": times[len(times) // 2], "spread": (times[0], times[-1])}


def _makespan(costs: list[float], workers: int) -> float:
    """Longest-processing-time-first schedule of ``costs`` on ``workers``: the finish time."""
    load = [0.0] * max(1, workers)
    for c in sorted(costs, reverse=True):
        load[load.index(min(load))] += c
    return max(load)


def _print_accounting(rows: list[tuple[str, str, dict | None]]) -> None:
    """CPU accounting of the rows that ran sub-paving tasks, and the projection to N machines.

    Per row: the driver's CPU, the workers' CPU (local processes or dask workers) and the
    tasks' own CPU (each task's thread, where it ran): the difference is the executor's
    overhead (transfers, the dask scheduler, client and worker threads). The projection
    takes the 1-process row of the query: its serial part (the driver's CPU beyond its
    tasks': the first levels, the split, the merge) plus the tasks' CPU scheduled on
    N machines of ``CORES`` workers each, longest first; a projection, not a measurement
    (no transfer costs, the tasks as measured; with ``tasks`` raised to 8 per worker the
    same work in smaller tasks, the second column, as the split of the frontier keeps the
    total work nearly constant: 7.0-7.5 s CPU for 1 to 16 tasks on the 4-D query).
    """
    cores = 2
    shown = False
    for name, label, r in rows:
        if not r or "error" in r or not r.get("tasks"):
            continue
        if not shown:
            print("CPU accounting (s): driver, workers, the tasks' own; load = 1-min load average at the end")
            shown = True
        task_cpu = sum(c for _w, c in r["tasks"])
        print(
            f"  {name:10s} {label:34s} driver {r['cpu']:7.2f}  workers {r['workers_cpu']:7.2f}  "
            f"tasks {task_cpu:7.2f} ({len(r['tasks'])})  load {r.get('load', float('nan')):.1f}"
        )
    alone = {n: r for n, lbl, r in rows if r and "error" not in r and r.get("tasks") and lbl.endswith("1 process")}
    for name, _label, r in rows:
        if not r or "error" in r or "pair" not in r:
            continue
        print(f"CEILING {name}: the 1-process run twice at once (two independent processes, both cores busy)")
        for k, p in enumerate(r["pair"]):
            print(
                f"  run {k + 1}: {p['time']:7.2f} s wall, {p['cpu']:7.2f} s CPU, tasks "
                f"{sum(c for _w, c in p['tasks']):7.2f} s CPU, peak RSS {p['rss_mb']:.0f} MB"
            )
        one = alone.get(name)
        if one is None:
            continue
        t1, c1, k1 = one["time"], one["cpu"], sum(c for _w, c in one["tasks"])
        k2 = sum(sum(c for _w, c in p["tasks"]) for p in r["pair"]) / 2
        serial = max(0.0, c1 - k1)
        infl = k2 / k1
        # CPU seconds, which the other jobs of a shared machine disturb less than wall times
        bound = c1 / (serial + infl * k1 / 2)
        print(
            f"  alone: {t1:.2f} s wall, {c1:.2f} s CPU, tasks {k1:.2f} s; side by side the same tasks cost "
            f"{100 * (infl - 1):.1f} % more CPU ({k2:.2f} s each)"
        )
        print(
            f"  ceiling of 2 workers from CPU seconds: {c1:.2f} / ({serial:.2f} serial + {k1:.2f} x {infl:.3f} / 2) "
            f"= {bound:.2f}x (no tail, no driver, no transfer); from wall times (a quiet machine only): "
            f"2 x {t1:.2f} / {r['time']:.2f} = {2 * t1 / r['time']:.2f}x"
        )
    for name, label, r in rows:
        if not r or "error" in r or not r.get("tasks") or not label.endswith("1 process"):
            continue
        costs = [c for _w, c in r["tasks"]]
        serial = max(0.0, r["cpu"] - sum(costs))
        print(
            f"PROJECTION (not measured) {name}, from the {label!r} row: serial {serial:.2f} s + "
            f"{len(costs)} tasks of {min(costs):.2f}-{max(costs):.2f} s CPU on N machines x {cores} workers"
        )
        for n in (1, 2, 4, 8, 16, 64):
            p = n * cores
            as_run = serial + _makespan(costs, p)
            finer = serial + sum(costs) / p
            print(
                f"  N = {n:3d}: {as_run:7.2f} s with these {len(costs)} tasks ({r['cpu'] / as_run:5.1f}x), "
                f"{finer:7.2f} s with {8 * p} tasks ({r['cpu'] / finer:5.1f}x)"
            )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--codac-python", default="/tmp/venv-codac/bin/python")
    ap.add_argument("--skip-codac-4d", action="store_true", help="no codac run on the 4-D and 5-D queries")
    ap.add_argument("--timeout", type=float, default=600)
    ap.add_argument("--only", choices=sorted(QUERIES))
    ap.add_argument("--repeats", type=int, default=3, help="runs per engine; the table shows the median time")
    ap.add_argument("--s11a-pieces", type=int, help="pieces of s11a for the closed form's robust 2-D query (default 4)")
    ap.add_argument("--rows", action="append", metavar="TEXT", help="only the robustpiezo rows whose label holds TEXT")
    args = ap.parse_args()
    have_codac = os.path.exists(args.codac_python)
    rows = []
    fixed = {"u": "100", "rho_a": "7800", "rho_s": "1780"}
    for name, (vars_, kind, eps) in QUERIES.items():
        if args.only and name != args.only:
            continue
        q = {"vars": vars_, "params": _params(kind), "eps": eps, "fixed": fixed, **EXTRA.get(name, {})}
        if name == "5d-robust" and not args.only:
            continue  # the scaling query: only on request (--only 5d-robust)
        if have_codac and not (name in ("4d-robust", "5d-robust") and args.skip_codac_4d):
            rows.append((name, "codac.sivia", _median_run(args.codac_python, CODAC, q, args.timeout, args.repeats)))
        splits = CLOSED_FORM_SPLITS.get(name, {})
        if args.s11a_pieces is not None and splits:
            splits = {"s11a": args.s11a_pieces}
        # pave's default: every core (the frontier dealt out to worker processes)
        variants = (
            []
            if name == "5d-robust"
            else [
                ("robustpiezo (closed form)", dict(model="closed", nominal=False, splits=splits)),
                ("robustpiezo +nominal set", dict(model="closed", nominal=True, splits=splits)),
                ("robustpiezo model.QUANTITIES", dict(model="library", nominal=False, splits={})),
                ("robustpiezo closed, 1 process", dict(model="closed", nominal=False, splits=splits, workers=1)),
            ]
        )
        if name == "5d-robust":
            variants.append(("robustpiezo closed, 1 process", dict(model="closed", nominal=False, workers=1)))
            # the machine's ceiling: the same one-process run twice at once, side by side
            variants.append(
                ("closed, 1 process, 2 side by side", dict(model="closed", nominal=False, workers=1, pair=True))
            )
        if name == "4d-robust":
            variants.append(("robustpiezo closed, no refinement", dict(model="closed", nominal=False, refine=0)))
        if name in ("4d-robust", "5d-robust"):
            # scaling: the same sub-pavings on 2 local processes and on a dask LocalCluster
            # of 2 worker processes talking over TCP (the same boxes: compare the counts)
            variants.append(("robustpiezo closed, 2 processes", dict(model="closed", nominal=False, workers=2)))
            try:
                import distributed  # noqa: F401
            except ImportError:
                pass
            else:
                dask_config = os.path.join(ROOT, "examples", "dask", "robustpiezo.yaml")
                variants.append(
                    (
                        "robustpiezo closed, dask 2 workers",
                        dict(model="closed", nominal=False, dask=2, dask_config=dask_config),
                    )
                )
        for label, extra in variants:
            if args.rows and not any(r in label for r in args.rows):
                continue
            rows.append((name, label, _median_run(sys.executable, RP, {**q, **extra}, args.timeout, args.repeats)))
    # after the runs: a child's max RSS on Linux starts from the parent's at fork time
    nominal_area, robust_area = _exact_area_2d()
    print(f"exact areas (fine grid 4000^2, at P's corners): nominal {nominal_area:.1f}, robust {robust_area:.1f} mm*um")
    print()
    hdr = (
        f"{'query':10s} {'engine':30s} {'time s':>8s} {'inside':>9s} {'boundary':>9s} {'#inside':>8s} "
        f"{'#bound':>8s} {'RSS MB':>7s} {'wRSS MB':>7s} {'codac/x':>8s}  [min, max] s"
    )
    print(hdr)
    print("-" * len(hdr))
    codac_time = {}
    for name, label, r in rows:
        if r is None or "error" in r:
            print(f"{name:10s} {label:30s} {(r or {}).get('error', 'not run')}")
            continue
        if label == "codac.sivia":
            codac_time[name] = r["time"]
        ratio = codac_time.get(name, float("nan")) / r["time"] if label != "codac.sivia" else float("nan")
        # peak RSS of the run's own process, and of its largest worker process (none: "-")
        worker_rss = f"{r['worker_rss_mb']:.0f}" if r.get("worker_rss_mb") and r.get("tasks") else "-"
        print(
            f"{name:10s} {label:30s} {r['time']:8.3f} {r['inside']:9.1f} {r['boundary']:9.2f} {r['n_inside']:8d} "
            f"{r['n_boundary']:8d} {r['rss_mb']:7.0f} {worker_rss:>7s} {ratio:8.1f}  "
            f"[{r['spread'][0]:.3f}, {r['spread'][1]:.3f}]"
        )
    print()
    _print_accounting(rows)
    get = {(n, lbl): r for n, lbl, r in rows if r and "error" not in r}
    rp = get.get(("2d-robust", "robustpiezo (closed form)"))
    pl = get.get(("2d-plain", "robustpiezo (closed form)"))
    if rp and pl:
        print(
            f"goal inside >= 99 % of exact robust area: {rp['inside']:.1f} / {robust_area:.1f} = "
            f"{100 * rp['inside'] / robust_area:.2f} %"
        )
        print(
            f"goal robust boundary <= 1.5 x plain: {rp['boundary']:.2f} / {pl['boundary']:.2f} = "
            f"{rp['boundary'] / pl['boundary']:.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
