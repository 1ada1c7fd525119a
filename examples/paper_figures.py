"""Regenerate the paper's figures (Fig. 3 a-f, Fig. 4 a-b, Sec. 4.2) and summary.json.

    python examples/paper_figures.py --out paper_out

Same as ``robustpiezo paper --out DIR``. See docs/REPRODUCTION.md for the comparison.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from robustpiezo.reproduce import main


def cli() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("paper_out"), help="output directory (created)")
    parser.add_argument("--quick", action="store_true", help="few points, low resolution")
    args = parser.parse_args()
    summary = main(args.out, quick=args.quick)
    sym, asym = summary["symmetric"], summary["hal_180um"]
    print(
        json.dumps(
            {
                "y_100V_symmetric_m": sym["y_100V"],
                "f_r_Hz": sym["f_r"],
                "dp_symmetric_C_per_m": sym["dp"],
                "y_100V_hal180_m": asym["y_100V"],
                "dp_hal180_C_per_m": asym["dp_voltage"],
            },
            indent=2,
        )
    )
    print(f"wrote {len(summary['files'])} files to {args.out}")


if __name__ == "__main__":
    cli()
