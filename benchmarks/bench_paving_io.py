"""Writing and reading a paving result: one JSON with every box, or the compact form.

Run:  .venv/bin/python benchmarks/bench_paving_io.py [--eps L=0.002e-3 --eps h=0.01e-6] [--verify]

Paves the default design query at the given resolution once (every core), then writes
its result both ways with :func:`robustpiezo.design.write_paving_result` and reads it
back as ``robustpiezo verify`` does (``load_result``, plus the side file for the compact
form); ``--verify`` also re-proves every claim of both (about a minute each on the fine
query). Prints one table: file sizes, write time (the outside proofs included: the same
work in both forms), read time, and the process's peak RSS after each stage
(``ru_maxrss``: it only grows, so the compact form runs first). Wall times of one run;
the machine's load is printed with them.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
import warnings

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv: list[str] | None = None) -> int:
    from robustpiezo import design, results
    from robustpiezo.design import DesignSpec, VariableSpec
    from robustpiezo.errors import DepolarizationWarning
    from robustpiezo.paving import storage

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--eps", action="append", default=None, metavar="NAME=VALUE")
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--verify", action="store_true", help="also re-prove every claim of both results")
    args = ap.parse_args(argv)
    eps = dict(item.split("=", 1) for item in (args.eps or ["L=0.002e-3", "h=0.01e-6"]))
    warnings.simplefilter("ignore", DepolarizationWarning)
    spec = design.load(None)
    spec = DesignSpec(
        spec.name,
        tuple(
            VariableSpec(v.name, v.range, float(eps[v.name]) if v.name in eps else v.eps, v.choices, v.display, v.sets)
            for v in spec.variables
        ),
        spec.requirements,
        spec.tolerances,
        spec.source,
        spec.param_splits,
    )
    t = time.perf_counter()
    pv = design.solve(spec, workers=args.workers)
    print(f"paving {pv.counts} in {time.perf_counter() - t:.1f} s; peak RSS {_peak_mb():.0f} MB")
    print(f"load average {os.getloadavg()[0]:.1f} (2 cores shared)")
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for form in ("side", "inline"):
            path = os.path.join(d, f"{form}.json")
            t = time.perf_counter()
            written = design.write_paving_result(spec, pv, path, boxes=form)
            t_write = time.perf_counter() - t
            peak_write = _peak_mb()
            size = sum(os.path.getsize(p) for p in written)
            t = time.perf_counter()
            data = results.load_result(path)
            side = storage.read_side_file(data, path)
            t_read = time.perf_counter() - t
            peak_read = _peak_mb()
            t_verify = None
            if args.verify:
                t = time.perf_counter()
                report = results.verify(data, where=path, arrays=None if side is None else side.arrays)
                t_verify = time.perf_counter() - t
                assert report.ok, report.problems
            rows.append((form, size, t_write, peak_write, t_read, peak_read, t_verify))
            del data, side
    print()
    head = ["form", "files", "write (proofs included)", "peak RSS after writing", "read", "peak RSS after reading"]
    print("| " + " | ".join([*head, "verify"]) + " |")
    print("|---|---|---|---|---|---|---|")
    for form, size, tw, pw, tr, pr, tv in rows:
        name = "JSON + side file (compact)" if form == "side" else "one JSON (inline)"
        shown = "-" if tv is None else f"{tv:.1f} s"
        print(f"| {name} | {size / 1e6:.1f} MB | {tw:.1f} s | {pw:.0f} MB | {tr:.2f} s | {pr:.0f} MB | {shown} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
