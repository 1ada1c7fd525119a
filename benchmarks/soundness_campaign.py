"""The long soundness campaign: random (box, point) pairs for every public model quantity.

    python benchmarks/soundness_campaign.py --pairs 100000            # per quantity
    python benchmarks/soundness_campaign.py --pairs 2000 --quantities y f_r uo

For each quantity of ``robustpiezo.model.QUANTITIES``, ``--pairs`` random sub-boxes
(split evenly over the outer boxes of ``robustpiezo.testing.campaign_boxes()``: the
paper's tolerance box, the observer design's box, the physical ranges) are evaluated as
interval arrays of ``--batch`` boxes; one point per box is evaluated rigorously at 50
digits (mpmath interval arithmetic) and must lie in the enclosure. The first
``--pyinterval`` boxes of each outer box are also evaluated with pyinterval scalars.
Prints one row per quantity with the counts and the time per pair; exits 1 on any
escape (so it can gate a release), 0 otherwise.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from robustpiezo import model
from robustpiezo.testing import campaign_boxes, soundness_campaign


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=100_000, help="(box, point) pairs per quantity (default 100000)")
    ap.add_argument("--pyinterval", type=int, default=300, help="pyinterval pairs per quantity and outer box")
    ap.add_argument("--quantities", nargs="*", default=None, help="names (default: all of model.QUANTITIES)")
    ap.add_argument("--seed", type=int, default=12345)
    ap.add_argument("--batch", type=int, default=4096, help="boxes per interval array")
    args = ap.parse_args(argv)
    if args.pairs <= 0:
        ap.error(f"--pairs = {args.pairs}: must be > 0")
    names = args.quantities or sorted(model.QUANTITIES)
    unknown = sorted(set(names) - set(model.QUANTITIES))
    if unknown:
        ap.error(f"unknown quantities {unknown}; known: {sorted(model.QUANTITIES)}")
    try:
        import interval  # noqa: F401
    except ImportError:
        print("pyinterval not installed: pyinterval cross-check skipped")
        args.pyinterval = 0
    boxes = campaign_boxes()
    per_box = [args.pairs // len(boxes) + (1 if i < args.pairs % len(boxes) else 0) for i in range(len(boxes))]

    head = (
        f"{'quantity':>17s} {'pairs':>8s} {'escapes':>7s} {'undec':>5s} {'refused':>7s} "
        f"{'pyi':>6s} {'pyi_esc':>7s} {'disj':>4s} {'w/w_pyi':>8s} {'us/pair':>8s}"
    )
    print(head)
    print("-" * len(head))
    grand = {"pairs": 0, "escapes": 0}
    bad = False
    t_all = time.perf_counter()
    for name in names:
        func = model.QUANTITIES[name].func
        tot = dict.fromkeys(("pairs", "escapes", "undecided", "refused", "pyi", "pyi_esc", "disjoint"), 0)
        ratios: list[float] = []
        seconds = 0.0
        examples: list[str] = []
        for k, (outer, n) in enumerate(zip(boxes.values(), per_box, strict=True)):
            if n == 0:
                continue
            r = soundness_campaign(
                name, func, outer, n, seed=args.seed + 1000 * k, pyinterval_pairs=args.pyinterval, batch=args.batch
            )
            tot["pairs"] += r.pairs
            tot["escapes"] += r.escapes
            tot["undecided"] += r.undecided
            tot["refused"] += r.refused
            tot["pyi"] += r.pyinterval_pairs
            tot["pyi_esc"] += r.pyinterval_escapes
            tot["disjoint"] += r.disjoint
            ratios.extend(r.width_ratios)
            seconds += r.seconds
            examples.extend(r.examples)
        ratio = f"{np.median(ratios):.3g}" if ratios else "-"
        print(
            f"{name:>17s} {tot['pairs']:>8d} {tot['escapes']:>7d} {tot['undecided']:>5d} {tot['refused']:>7d} "
            f"{tot['pyi']:>6d} {tot['pyi_esc']:>7d} {tot['disjoint']:>4d} {ratio:>8s} "
            f"{1e6 * seconds / max(args.pairs, 1):>8.0f}",
            flush=True,
        )
        for e in examples[:3]:
            print("   ESCAPE:", e)
        grand["pairs"] += tot["pairs"]
        grand["escapes"] += tot["escapes"] + tot["pyi_esc"] + tot["disjoint"]
        bad = bad or bool(examples) or tot["escapes"] or tot["pyi_esc"] or tot["disjoint"]
    print("-" * len(head))
    print(
        f"{len(names)} quantities, {grand['pairs']} decided pairs in all, {grand['escapes']} escapes, "
        f"{time.perf_counter() - t_all:.1f} s"
    )
    print("w/w_pyi: median width of the kernel enclosure over pyinterval's on the same box")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
