"""The interval kernel: arrays of closed real intervals with guaranteed rounding.

An :class:`Interval` holds two float64 numpy arrays of one shape, the lower and upper
bounds. Every operation returns an interval array that *encloses* the exact real result
for every choice of reals inside the operands (the inclusion property of IEEE 1788-2015).
Operations are vectorised: one call processes a whole batch of boxes.

Layout, one concern per module:

* :mod:`.core`: the type (construction, array protocol, properties, predicates, set
  operations, bisection);
* :mod:`.rounding`: the one place where outward rounding is decided (next float down/up,
  the ulp widening of libm results, error-free transformations);
* :mod:`.arithmetic`: ``+ - * /``, ``sqr``, ``sqrt``, integer powers, ``abs``, ``min``,
  ``max`` (with the blockwise kernels for large arrays);
* :mod:`.elementary`: ``exp``, ``log``, ``sin``, ``cos``, ``atan``, ``atan2``;
* :mod:`.interop`: exact conversion of decimal input, the numpy ufunc/function dispatch
  tables, pyinterval conversion, registration with :mod:`robustpiezo.numeric`.

Rounding
--------
numpy's ``+ - * /`` and ``sqrt`` are IEEE 754 operations correctly rounded to nearest,
so the exact result lies within one ulp of the computed one: stepping one float outward
yields a guaranteed bound ("ulp mode" in IntervalArithmetic.jl's terms). ``+ - * /`` and
``sqrt`` do this step with integer arithmetic on the bit patterns (identical to
``np.nextafter`` but vectorised) over cache-sized blocks; other operations use
``np.nextafter``. Tightenings, each argued where it is made: an exact zero sum keeps 0;
a product or quotient whose exact values all have one sign is clamped at 0 (so
``[0, 0] * x == [0, 0]``); squares, odd powers and square roots use Dekker's error-free
product to keep exact results exact; ``wid`` and ``rad`` use Knuth's TwoSum. numpy's
``exp``, ``log``, ``sin``, ``cos`` and ``arctan`` are *not* correctly rounded; we widen
``exp``/``log`` by ``_TRANSCENDENTAL_ULPS`` ulps and step ``sin``/``cos``/``arctan``
results ``_LIBM_TRIG_STEPS`` floats outward, and ``tests/test_intervals_rounding.py``
measures the error on this machine against mpmath (numpy 2.4 on x86-64/AVX-512: below
0.7 ulp on 5*10^4 points per function incl. hard regions) so a worse libm is caught.
``sin``/``cos`` reduce their argument with a proved error bound (exactly, with pi/2 to
1200 bits, above 2**20), so they are sound for every finite argument.

Semantics
---------
* Empty intervals are stored as ``lo = hi = NaN`` and are created only by set
  operations (:meth:`Interval.intersection`, :meth:`Interval.empty`) or functions
  outside their domain (``sqrt([-2,-1])``); user-supplied NaN bounds are refused.
* Division by an interval containing 0 returns the hull of the result (IEEE 1788);
  :func:`extended_div` returns the two pieces.
* ``0 * [-inf, inf] == [0, 0]``; no NaN ever escapes an arithmetic operation.
* Python ``float``/numpy float operands are exact binary numbers. Decimal strings,
  ``Fraction``, ``Decimal`` and ``int`` are enclosed exactly (:func:`interval`).
"""

from __future__ import annotations

# isort: off
# core first: it binds the operators to the modules that import it (see its end)
from .core import Interval, _as_interval, hull  # noqa: F401

# isort: on
from .arithmetic import (
    _SMALL,  # noqa: F401 - read by tests (they patch arithmetic._SMALL)
    add,
    div,
    extended_div,
    fabs,
    maximum,
    minimum,
    mul,
    neg,
    pos,
    pown,
    recip,
    sqr,
    sqrt,
    sub,
)
from .elementary import _LN_MAX_UP, atan, atan2, cos, exp, log, sin  # noqa: F401
from .interop import from_pyinterval, interval, to_pyinterval
from .rounding import _TRANSCENDENTAL_ULPS, _pred_pos, _succ_pos  # noqa: F401

__all__ = [
    "Interval",
    "add",
    "atan",
    "atan2",
    "cos",
    "div",
    "exp",
    "extended_div",
    "fabs",
    "from_pyinterval",
    "hull",
    "interval",
    "log",
    "maximum",
    "minimum",
    "mul",
    "neg",
    "pos",
    "pown",
    "recip",
    "sin",
    "sqr",
    "sqrt",
    "sub",
    "to_pyinterval",
]
