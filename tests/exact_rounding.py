"""Exact rounding oracles for the soundness tests, deliberately independent of the
library (``robustpiezo.numeric.exact_bounds`` is what they check)."""

from __future__ import annotations

import math
from fractions import Fraction


def float_down(x: Fraction) -> float:
    """The largest float <= x."""
    f = float(x)
    return f if Fraction(f) <= x else math.nextafter(f, -math.inf)


def float_up(x: Fraction) -> float:
    """The smallest float >= x."""
    f = float(x)
    return f if Fraction(f) >= x else math.nextafter(f, math.inf)
