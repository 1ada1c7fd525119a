"""Tightness and speed of the enclosure engine against naive intervals, pyinterval and Monte Carlo.

Usage::

    .venv/bin/python benchmarks/bench_bounds.py [--repeats 3] [--mc 100000]

For each headline quantity (``y``, ``f_r``, ``F_b``, ``dp``, ``uo`` at ``t = 1 s``,
and the observer error ``yhat_error`` over all uncertain parameters plus
``y in [-300, 300] um`` and ``t in [0, 10] s``) on the default tolerance box
(``ToleranceSet.defaults()``, ``hal = 150 um``), prints, side by side:

- ``naive``: one interval evaluation of the model on the box (robustpiezo ``Interval``);
- ``pyinterval``: the same with pyinterval scalars (the correctly rounded reference);
- ``engine``: ``robustpiezo.bounds.bound`` (monotonicity + mean-value form + batched
  branch and bound), median time of ``--repeats`` runs;
- ``MC``: ``--mc`` uniform random samples (floats); not a guarantee.

Every ratio is ``wid(method) / wid(inner)`` where ``inner`` is the engine's attained
range (values proved attained in the box): the true range lies between ``inner`` and the
engine's ``outer``, so a ratio is an upper bound of that method's true overestimation
(for Monte Carlo, ``shortfall = 1 - wid(MC)/wid(inner)`` is a lower bound of how far its
worst case falls short of the true one).

Goals (issue 4): ratio <= 1.01 in <= 1 s for each headline quantity; the observer-error
enclosure within 1 % of the inner estimate in <= 2 s.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from robustpiezo import model
from robustpiezo.bounds import bound
from robustpiezo.intervals import Interval, interval
from robustpiezo.uncertainty import ToleranceSet

QUANTITIES = ["y", "f_r", "F_b", "dp", "uo", "yhat_error"]


def boxes() -> dict[str, dict[str, Interval]]:
    base = ToleranceSet.defaults().to_box()
    out = {}
    for name in QUANTITIES:
        b = dict(base)
        if name == "yhat_error":
            b["y"] = interval("-300e-6").hull(interval("300e-6"))
            b["t"] = interval(0).hull(interval(10))
        else:
            b["y"], b["t"] = interval(0), interval(1)
        out[name] = b
    return out


def timed(fn, repeats: int):
    times, result = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return result, statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--mc", type=int, default=100_000)
    args = ap.parse_args()
    try:
        from interval import interval as pyi
    except ImportError:  # pragma: no cover - optional reference
        pyi = None
    rng = np.random.default_rng(0)
    bound(model.QUANTITIES["y"].func, boxes()["y"], max_time=0.2)  # warm-up (imports, caches)

    head = f"{'quantity':<11} {'naive':>14} {'pyinterval':>16} {'engine':>22} {f'MC n={args.mc}':>24}"
    sub = (
        f"{'':<11} {'ratio':>7} {'time':>6} {'ratio':>7} {'time':>8} {'ratio':>9} {'time':>6} ok"
        f" {'shortfall':>10} {'time':>6}"
    )
    print(head)
    print(sub)
    for name, box in boxes().items():
        f = model.QUANTITIES[name].func
        goal_t = 2.0 if name == "yhat_error" else 1.0
        enc, t_engine = timed(lambda f=f, box=box, goal_t=goal_t: bound(f, box, max_time=goal_t), args.repeats)
        w_in = float(enc.inner.hi - enc.inner.lo)
        nat, t_nat = timed(lambda f=f, box=box: f(box), args.repeats)
        r_nat = float(nat.hi - nat.lo) / w_in
        if pyi is not None:
            pbox = {k: pyi[float(v.lo), float(v.hi)] for k, v in box.items()}
            pv, t_py = timed(lambda f=f, pbox=pbox: f(pbox), args.repeats)
            r_py = (max(c.sup for c in pv) - min(c.inf for c in pv)) / w_in
            py_txt = f"{r_py:7.3f} {t_py * 1e3:6.1f}ms"
        else:
            py_txt = f"{'n/a':>7} {'':>8}"
        variables = enc.variables

        def mc(f=f, box=box, variables=variables):
            p = {k: float(v.mid()) for k, v in box.items()}
            for k in variables:
                p[k] = rng.uniform(float(box[k].lo), float(box[k].hi), args.mc)
            v = f(p)
            return float(np.min(v)), float(np.max(v))

        (mc_lo, mc_hi), t_mc = timed(mc, 1)
        shortfall = 1 - (mc_hi - mc_lo) / w_in
        ok = "yes" if enc.ratio <= 1.01 and t_engine <= goal_t else "NO"
        print(
            f"{name:<11} {r_nat:7.3f} {t_nat * 1e3:4.1f}ms {py_txt} {enc.ratio:9.5f} {t_engine:5.2f}s {ok:>3}"
            f" {shortfall:9.2%} {t_mc:5.2f}s"
        )
    print("\nratio = wid(method)/wid(engine inner); engine ok = ratio <= 1.01 within 1 s (observer error: 2 s)")
    print("shortfall = how much narrower the Monte Carlo range is than the attained range (a lower bound)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
