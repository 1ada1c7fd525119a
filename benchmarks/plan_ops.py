"""Operations per evaluated row of the library model on a design query: direct and planned.

Run:  .venv/bin/python benchmarks/plan_ops.py [QUERY]   (a query of bench_sivia.py, default 2d-plain)

For each model quantity of the query's constraints, prints the interval operations one
direct evaluation runs (the physics recorded with every value traced: what the direct
evaluation computes per batch, the fixed values' operations included), those the plan
runs per batch (robustpiezo.plan: fixed-only work folded, repeated nodes merged, dead
ones dropped), and, over one paving of the query in this process, the operations per
evaluated row of the natural evaluations (the row memo computes a row of a part once).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import sys
import warnings

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)


def main() -> int:
    import bench_sivia

    from robustpiezo import paving, plan

    query = sys.argv[1] if len(sys.argv) > 1 else "2d-plain"
    vars_, kind, eps = bench_sivia.QUERIES[query]
    q = {
        "vars": vars_,
        "params": bench_sivia._params(kind),
        "eps": eps,
        "fixed": {"u": "100", "rho_a": "7800", "rho_s": "1780"},
        **bench_sivia.EXTRA.get(query, {}),
        "model": "library",
        "nominal": True,
        "splits": {},
        "workers": 1,
    }
    made: list[tuple[str, plan.Plan]] = []
    cached = plan.cached_plan

    def keep(key, quantity, hull, traced, direct, rebuild=None, identities=None):  # the plans the paving makes
        p = cached(key, quantity, hull, traced, direct, rebuild, identities)
        if p is not None and all(p is not m for _k, m in made):
            unfolded = plan.record(quantity, hull, list(hull), fold=False)
            made.append((f"{key[0]} (direct {unfolded.ops})", p))
        return p

    plan.cached_plan = keep
    saved = {}
    pave = paving.pave

    def run(*a, **k):
        saved["pv"] = pave(*a, **k)
        return saved["pv"]

    paving.pave = run
    sys.argv = [sys.argv[0], json.dumps(q)]
    warnings.simplefilter("ignore")
    with contextlib.redirect_stdout(io.StringIO()):
        exec(bench_sivia.RP, {"__name__": "bench"})
    print(f"{query}, library model: operations per evaluation and per evaluated row (natural evaluations)")
    head = f"{'quantity':28s} {'plan/batch':>10s} {'rows':>9s} {'ops/row':>8s}"
    print(head + "  memoised region (rows found in its memo)")
    for name, p in made:
        memo = p.memo
        if memo is None or not memo.rows:
            print(f"{name:28s} {p.ops:10d}  (no rows through the memo)")
            continue
        region = memo.region
        ops = region.computed * len(region.steps) + memo.rows * len(memo.rest)
        found = f"{len(region.steps)} steps on {[p.leaves[i] for i in region.support]}, {region.hits} found"
        print(f"{name:28s} {p.ops:10d} {memo.rows:9d} {ops / memo.rows:8.1f}  {found}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
