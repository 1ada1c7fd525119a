"""A reader for the ITF1788 ``.itl`` test-vector format (IEEE 1788 interval tests).

Written for this project from the format description in ``tests/data/itf1788/README.md``
and the files themselves:

    testcase NAME {
        OP ARG ARG ... = RESULT RESULT ... [signal EXCEPTION];
    }

An argument or result is an interval literal ``[lo,hi]``, ``[empty]``, ``[entire]``,
``[nai]`` (optionally with a decoration suffix such as ``_com``), a number (decimal,
hexadecimal ``0X1.8P+1``, ``infinity``), or a boolean ``true``/``false``. Comments are
``/* ... */`` and ``// ...``.

Numbers are read *exactly* as :class:`fractions.Fraction` (or ``+-inf``); converting
them to binary64 is left to the caller (:func:`outward`, :func:`exact_float`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path

Number = Fraction | float  # a Fraction, or math.inf / -math.inf


@dataclass(frozen=True)
class Literal:
    """An interval literal: ``lo``/``hi`` exact numbers, or ``empty`` (``lo is None``)."""

    lo: Number | None
    hi: Number | None
    decoration: str | None = None
    nai: bool = False

    @property
    def is_empty(self) -> bool:
        return self.lo is None and not self.nai


@dataclass(frozen=True)
class Case:
    """One test line: ``op(*args) == results``."""

    testcase: str
    op: str
    args: tuple[object, ...]
    results: tuple[object, ...]
    signal: str | None
    text: str
    file: str


_COMMENT = re.compile(r"/\*.*?\*/|//[^\n]*", re.S)
_TESTCASE = re.compile(r"testcase\s+(\w+)\s*\{(.*?)\}", re.S)
_TOKEN = re.compile(r"\[[^\]]*\](?:_\w+)?|[^\s\[\]]+")
_HEX = re.compile(r"([+-]?)0x([0-9a-f]*)(?:\.([0-9a-f]*))?p([+-]?\d+)$")


def parse_number(token: str) -> Number:
    """Read a decimal, hexadecimal or infinite number exactly."""
    t = token.strip().lower()
    if t in ("infinity", "+infinity", "inf", "+inf"):
        return math.inf
    if t in ("-infinity", "-inf"):
        return -math.inf
    m = _HEX.match(t)
    if m:
        sign, whole, frac, exp = m.groups()
        frac = frac or ""
        mant = Fraction(int((whole or "0") + frac, 16), 16 ** len(frac))
        value = mant * Fraction(2) ** int(exp)
        return -value if sign == "-" else value
    if t.startswith(("0x", "-0x", "+0x")):
        raise ValueError(f"unreadable hexadecimal number {token!r}")
    return Fraction(t)


def parse_value(token: str) -> object:
    """One argument or result token."""
    if token.startswith("["):
        body, _, deco = token[1:].partition("]")
        deco = deco[1:] if deco.startswith("_") else None
        b = body.strip().lower()
        if b == "empty":
            return Literal(None, None, deco)
        if b == "nai":
            return Literal(None, None, deco, nai=True)
        if b == "entire":
            return Literal(-math.inf, math.inf, deco)
        parts = [p.strip() for p in b.split(",")]
        if len(parts) == 1:
            parts = parts * 2
        if len(parts) != 2:
            raise ValueError(f"unreadable interval literal {token!r}")
        return Literal(parse_number(parts[0]), parse_number(parts[1]), deco)
    low = token.lower()
    if low in ("true", "false"):
        return low == "true"
    if low == "nan":
        return math.nan
    return parse_number(token)


def parse_text(text: str, file: str = "<string>") -> list[Case]:
    """All test lines of an ``.itl`` text, in order."""
    cases: list[Case] = []
    for name, body in _TESTCASE.findall(_COMMENT.sub(" ", text)):
        for stmt in body.split(";"):
            stmt = " ".join(stmt.split())
            if not stmt:
                continue
            signal = None
            if " signal " in f" {stmt} ":
                stmt, _, signal = stmt.partition(" signal ")
                signal = signal.strip()
            lhs, eq, rhs = stmt.partition("=")
            if not eq:
                raise ValueError(f"{file}: {name}: no '=' in {stmt!r}")
            left = _TOKEN.findall(lhs)
            cases.append(
                Case(
                    testcase=name,
                    op=left[0],
                    args=tuple(parse_value(t) for t in left[1:]),
                    results=tuple(parse_value(t) for t in _TOKEN.findall(rhs)),
                    signal=signal,
                    text=stmt.strip(),
                    file=file,
                )
            )
    return cases


def parse_file(path: str | Path) -> list[Case]:
    path = Path(path)
    return parse_text(path.read_text(encoding="utf-8"), path.name)


def exact_float(x: Number) -> float:
    """``x`` as a float, insisting that it is exactly representable."""
    if isinstance(x, float):
        return x
    f = float(x)
    if Fraction(f) != x:
        raise ValueError(f"{x} is not a binary64 number")
    return f


def outward(x: Number, direction: int) -> float:
    """The nearest float to ``x`` on the side ``direction`` (-1 down, +1 up); exact if representable."""
    if isinstance(x, float):
        return x
    try:
        f = float(x)
    except OverflowError:
        f = math.copysign(math.inf, x)
    if math.isinf(f):
        big = math.copysign(1.7976931348623157e308, x)
        f = big if (direction < 0) == (x > 0) else f
        return f
    if Fraction(f) == x:
        return f
    if (Fraction(f) < x) == (direction > 0):
        return math.nextafter(f, direction * math.inf)
    return f
