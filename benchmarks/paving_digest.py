"""Digest of a paving's boxes, to check that a refactor of the engine changes no box.

Run:  .venv/bin/python benchmarks/paving_digest.py QUERY [--workers N] [--model closed|library]
      [--set NAME=JSON ...]

QUERY: ``default`` (the embedded design query of ``robustpiezo design``) or a query of
``benchmarks/bench_sivia.py`` (``2d-plain``, ``2d-robust``, ``4d-robust``, ``5d-robust``;
closed form by default, ``--model library`` for the library's model quantities as
``robustpiezo design`` builds them, with the nominal set). ``--set`` passes extra keywords to ``pave`` (e.g.
``--set tasks=4``). Prints one JSON line: per box array (inside, boundary, outside,
nominal_inside, nominal_boundary) its count and the first 16 hex digits of the sha256 of
its rows in lexicographic order, and the digest of the sorted inside margins. Two runs
hold the same boxes exactly when their lines are equal (the order of the boxes aside).
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import os
import sys
import time
from typing import Any

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)


def digest(pv: Any) -> dict[str, Any]:
    """Count and sha256 prefix of each box array (rows sorted) and of the sorted margins."""
    out: dict[str, Any] = {}
    for key in ("inside", "boundary", "outside", "nominal_inside", "nominal_boundary"):
        arr = getattr(pv, key)
        if arr is None:
            out[key] = None
            continue
        flat = arr.reshape(arr.shape[0], -1)
        rows = flat[np.lexsort(flat.T[::-1])] if len(flat) else flat
        out[key] = (len(arr), hashlib.sha256(np.ascontiguousarray(rows).tobytes()).hexdigest()[:16])
    out["margin"] = hashlib.sha256(np.sort(pv.inside_margin).tobytes()).hexdigest()[:16]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("query")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--model", choices=("closed", "library"), default="closed")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=JSON", help="extra keyword of pave")
    args = ap.parse_args()
    extra = {k: json.loads(v) for k, _, v in (s.partition("=") for s in args.set)}
    from robustpiezo import paving

    t = time.perf_counter()
    if args.query == "default":
        import warnings

        from robustpiezo import design

        warnings.simplefilter("ignore")
        pv = design.solve(design.load(None), workers=args.workers, **extra)
    else:
        import bench_sivia

        vars_, kind, eps = bench_sivia.QUERIES[args.query]
        q = {
            "vars": vars_,
            "params": bench_sivia._params(kind),
            "eps": eps,
            "fixed": {"u": "100", "rho_a": "7800", "rho_s": "1780"},
            **bench_sivia.EXTRA.get(args.query, {}),
            "model": args.model,
            "nominal": True,
            "splits": bench_sivia.CLOSED_FORM_SPLITS.get(args.query, {}) if args.model == "closed" else {},
            "workers": args.workers,
        }
        saved = {}
        pave = paving.pave

        def keep(*a: Any, **k: Any) -> Any:  # the benchmark's own pave call, with the extras
            saved["pv"] = pave(*a, **{**k, **extra})
            return saved["pv"]

        paving.pave = keep
        sys.argv = [sys.argv[0], json.dumps(q)]
        with contextlib.redirect_stdout(io.StringIO()):
            exec(bench_sivia.RP, {"__name__": "bench"})
        pv = saved["pv"]
    model = {} if args.query == "default" else {"model": args.model}
    print(json.dumps({"query": args.query, "workers": args.workers, **model, **extra, **digest(pv)}, sort_keys=True))
    print(f"{args.query}: {time.perf_counter() - t:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
