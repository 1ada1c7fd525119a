"""Reading what a user typed: numbers, ranges, flags, names and files, refused before any work.

The one place every entry point (tolerance TOML, design specs, the observer config, the
command line) parses its input. Each helper returns the value or raises
:class:`~robustpiezo.errors.InputError` naming the field, the value (shortened when
long), its unit and what is allowed.

Cost is bounded before anything is converted: a number's text is at most
:data:`MAX_NUMBER_TEXT` characters and its decimal exponent within
``+-``:data:`MAX_EXPONENT` (``Fraction("1e999999999")`` would build a billion-digit
integer and hang), an exact value beyond the float range is refused (it would become
``inf`` in the first float operation), and a file is read only when it is a regular file
of at most :data:`MAX_FILE_BYTES` bytes (``/dev/zero`` or a fifo never ends). A grid-size
input (``param_splits``, cell counts) is refused when its memory estimate exceeds
:func:`memory_budget` (:func:`check_memory`).
"""

from __future__ import annotations

import math
import os
import stat
import sys
import tomllib
from collections.abc import Mapping
from decimal import Decimal, InvalidOperation
from fractions import Fraction
from typing import Any

from .errors import InputError

__all__ = [
    "MAX_EXPONENT",
    "MAX_FILE_BYTES",
    "MAX_NUMBER_TEXT",
    "MAX_TEXT",
    "MEMORY_BUDGET_BYTES",
    "boolean",
    "check_memory",
    "exact_number",
    "exact_range",
    "finite_float",
    "integer",
    "memory_budget",
    "no_unknown_keys",
    "parse_toml",
    "plausible",
    "read_bytes_bounded",
    "read_toml_file",
    "shown",
    "table",
    "text",
]

#: Longest decimal string read as a number (characters): 40 significant digits and an
#: exponent fit easily; a longer string is a mistake, not data.
MAX_NUMBER_TEXT = 100
#: Largest decimal exponent accepted (|e| in ``d.ddd e``); binary64 spans 4.9e-324 to 1.8e308.
MAX_EXPONENT = 400
#: Longest name or label accepted (characters).
MAX_TEXT = 200
#: Largest configuration, spec or result file read (bytes).
MAX_FILE_BYTES = 4 * 1024 * 1024
#: Most memory (bytes) one analysis process may be estimated to need; a grid-size input
#: (``param_splits``, dynamics cell counts) whose estimate exceeds it is refused before
#: any work. Fixed, so that the same input is accepted or refused on every machine;
#: :func:`memory_budget` lowers it on a machine with less memory available.
MEMORY_BUDGET_BYTES = 2 * 1024**3

_FLOAT_MAX = Fraction(sys.float_info.max)


def shown(value: Any, limit: int = 60) -> Any:
    """``value`` for a message: a string or sequence longer than ``limit`` is cut (with its length)."""
    if isinstance(value, Decimal):  # a TOML float: its text, not Decimal('1E+6')
        return str(value)
    if isinstance(value, str) and len(value) > limit:
        return f"{value[:limit]}... ({len(value)} characters)"
    if isinstance(value, (list, tuple)) and len(value) > 8:
        return f"{list(value[:8])!r}... ({len(value)} items)"
    return value


def _unit_of(name: str) -> str:
    from .parameters import PARAMETERS

    spec = PARAMETERS.get(name.rsplit(".", 1)[-1].rsplit(": ", 1)[-1])
    return spec.unit if spec is not None else ""


def exact_number(value: Any, name: str, what: str = "value", unit: str | None = None) -> Fraction:
    """``value`` as an exact rational (SI unit ``unit``); refuses NaN, infinities,
    booleans, non-numbers, strings longer than :data:`MAX_NUMBER_TEXT`, decimal exponents
    beyond ``+-MAX_EXPONENT`` (checked before any conversion) and magnitudes beyond the
    float range.

    Strings are read as decimals (``"320e-12"``), ``float`` as the binary number it is.
    """
    unit = _unit_of(name) if unit is None else unit
    if isinstance(value, bool):
        raise InputError(name, value, unit, f"{what} must be a number, not a boolean")
    if isinstance(value, str):
        text_ = value.strip()
        if len(text_) > MAX_NUMBER_TEXT:
            raise InputError(name, shown(value), unit, f"{what} is longer than {MAX_NUMBER_TEXT} characters")
        try:
            value = Decimal(text_)
        except InvalidOperation:
            raise InputError(name, value, unit, f"{what} is not a decimal number") from None
    if isinstance(value, float):
        if not math.isfinite(value):
            raise InputError(name, value, unit, f"{what} must be a finite number")
        return Fraction(value)  # a finite float is exact and within range
    if isinstance(value, Decimal):
        if not value.is_finite():
            raise InputError(name, str(value), unit, f"{what} must be a finite number")
        # the exponent is checked on the Decimal (cheap) before Fraction expands it
        if value and not -MAX_EXPONENT <= value.adjusted() <= MAX_EXPONENT:
            raise InputError(
                name, str(value), unit, f"{what} has a decimal exponent beyond +-{MAX_EXPONENT}: no float is near it"
            )
        x = Fraction(value)
    elif isinstance(value, int):
        if value.bit_length() > 1100:  # beyond 2^1024: no float holds it
            raise InputError(name, shown(str(value)), unit, f"{what} is beyond the float range")
        x = Fraction(value)
    elif isinstance(value, Fraction):
        x = value
    else:
        raise InputError(
            name,
            shown(value),
            unit,
            f"{what} must be a number (decimal string, int, Decimal or float), not {type(value).__name__}",
        )
    if abs(x) > _FLOAT_MAX:
        raise InputError(name, shown(str(value)), unit, f"{what} is beyond the float range +-{sys.float_info.max:.4g}")
    return x


def exact_range(
    value: Any, name: str, unit: str, *, allow_point: bool = False, what: str = "range"
) -> tuple[Fraction, Fraction]:
    """``[lo, hi]`` as exact rationals with ``lo < hi`` (``lo <= hi`` with ``allow_point``)."""
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise InputError(name, shown(value), unit, f"{what} must be a list [lo, hi]")
    lo = exact_number(value[0], f"{name}[0]", what, unit)
    hi = exact_number(value[1], f"{name}[1]", what, unit)
    if lo > hi or (lo == hi and not allow_point):
        need = "lo <= hi" if allow_point else "lo < hi (a zero-width range pins the value: use a fixed input)"
        raise InputError(name, list(value), unit, f"{what} must have {need}")
    return lo, hi


def plausible(param: str, lo: Fraction, hi: Fraction, name: str, value: Any = None) -> None:
    """Refuse ``[lo, hi]`` (SI) unless it lies in ``param``'s plausible range and
    respects its sign (:data:`robustpiezo.parameters.PLAUSIBLE_RANGES`, ``Parameter.sign``)."""
    from .parameters import PARAMETERS, PLAUSIBLE_RANGES

    spec = PARAMETERS[param]
    shown_value = [float(lo), float(hi)] if value is None else shown(value)
    if spec.sign > 0 and lo <= 0:
        raise InputError(name, shown_value, spec.unit, f"{spec.description} must be > 0")
    if spec.sign < 0 and hi >= 0:
        raise InputError(name, shown_value, spec.unit, f"{spec.description} must be < 0")
    plo, phi = (Fraction(v) for v in PLAUSIBLE_RANGES[param])
    if lo < plo or hi > phi:
        raise InputError(
            name,
            shown_value,
            spec.unit,
            f"outside the plausible range [{float(plo):g}, {float(phi):g}] {spec.unit} of {spec.description} "
            "(values are in SI units: 150 um is 150e-6)",
        )


def _available_memory() -> int | None:
    """Bytes of memory available now (``MemAvailable`` of /proc/meminfo), or None if unknown."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def memory_budget() -> int:
    """The memory (bytes) a grid-size input may be estimated to need: :data:`MEMORY_BUDGET_BYTES`,
    or half the memory available now when that is less (a small or loaded machine)."""
    available = _available_memory()
    return MEMORY_BUDGET_BYTES if available is None else min(MEMORY_BUDGET_BYTES, available // 2)


def check_memory(name: str, value: Any, unit: str, need: float, advice: str) -> None:
    """Refuse ``value`` of field ``name`` when its estimated memory ``need`` (bytes) exceeds
    :func:`memory_budget`; the message gives the estimate, the budget and ``advice``."""
    budget = memory_budget()
    if need > budget:
        raise InputError(
            name,
            shown(value),
            unit,
            f"needs about {need / 1024**3:.3g} GiB of memory (estimated before any work), more than the "
            f"{budget / 1024**3:.3g} GiB allowed: {advice}",
        )


def boolean(value: Any, name: str) -> bool:
    """``value`` if it is ``true`` or ``false`` (not a string, not a number)."""
    if not isinstance(value, bool):
        raise InputError(name, shown(value), "", "must be true or false")
    return value


def integer(value: Any, name: str, lo: int, hi: int, unit: str = "") -> int:
    """``value`` if it is an integer (not a boolean) in ``[lo, hi]``."""
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise InputError(name, shown(value), unit, f"must be an integer in [{lo}, {hi}]")
    return value


def text(value: Any, name: str, limit: int = MAX_TEXT) -> str:
    """``value`` if it is a string of at most ``limit`` characters."""
    if not isinstance(value, str):
        raise InputError(name, shown(value), "", "must be a string")
    if len(value) > limit:
        raise InputError(name, shown(value), "", f"must be at most {limit} characters")
    return value


def finite_float(
    value: str, name: str, unit: str, *, positive: bool = False, lo: float | None = None, hi: float | None = None
) -> float:
    """A command-line number: a decimal string read with :func:`exact_number` (so
    ``1e400`` and ``nan`` are refused), then the nearest float, optionally ``> 0`` and in ``[lo, hi]``."""
    x = exact_number(value, name, "value", unit)
    if positive and x <= 0:
        raise InputError(name, value, unit, "must be > 0")
    if (lo is not None and x < Fraction(lo)) or (hi is not None and x > Fraction(hi)):
        raise InputError(name, value, unit, f"must be in [{lo:g}, {hi:g}]")
    return float(x)


def read_bytes_bounded(path: str | os.PathLike[str], what: str, limit: int = MAX_FILE_BYTES) -> bytes:
    """The content of the regular file ``path``, at most ``limit`` bytes; ``what`` names it in errors.

    Refused before reading: an empty path, a missing file, a directory, a device, a fifo
    or a socket (their reads may never end), and a file larger than ``limit``.
    """
    raw = os.fspath(path)
    if raw == "":
        raise InputError(what, raw, "", "empty path: give a file name")
    try:
        st = os.stat(raw)
    except FileNotFoundError:
        raise InputError(what, raw, "", "file not found") from None
    except OSError as exc:
        raise InputError(what, raw, "", f"cannot read: {exc.strerror}") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(what, raw, "", "is a directory, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(what, raw, "", "is not a regular file (a device, fifo or socket is not read)")
    if st.st_size > limit:
        raise InputError(what, raw, "", f"is {st.st_size} bytes, more than the {limit} bytes read")
    try:
        # O_NONBLOCK: should the path have become a fifo since the stat, open does not wait
        fd = os.open(raw, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise InputError(what, raw, "", f"cannot read: {exc.strerror}") from None
    with os.fdopen(fd, "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            raise InputError(what, raw, "", "is not a regular file")
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise InputError(what, raw, "", f"is more than the {limit} bytes read")
    return data


def read_toml_file(path: str | os.PathLike[str], what: str = "config", parse_float: Any = Decimal) -> dict[str, Any]:
    """Parse the TOML file ``path`` (bounded, UTF-8); errors name the file."""
    data = read_bytes_bounded(path, what)
    try:
        source = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(what, os.fspath(path), "", f"is not UTF-8 text (byte {exc.start})") from None
    return parse_toml(source, what, os.fspath(path), parse_float)


def parse_toml(source: str, what: str, shown_as: str, parse_float: Any = Decimal) -> dict[str, Any]:
    """Parse TOML text; the error names ``what = shown_as`` and the line."""
    if len(source) > MAX_FILE_BYTES:
        raise InputError(what, shown(shown_as), "", f"TOML text longer than {MAX_FILE_BYTES} characters")
    try:
        return tomllib.loads(source, parse_float=parse_float)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(what, shown(shown_as), "", f"invalid TOML: {exc}") from None
    except RecursionError:
        raise InputError(what, shown(shown_as), "", "invalid TOML: nested too deeply") from None
    except ValueError as exc:  # an integer of more than 4300 digits (int's own guard)
        raise InputError(what, shown(shown_as), "", f"invalid TOML value: {exc}") from None


def table(value: Any, name: str) -> Mapping[str, Any]:
    """``value`` if it is a TOML table (a mapping)."""
    if not isinstance(value, Mapping):
        raise InputError(name, shown(value), "", "must be a TOML table { key = value, ... }")
    return value


def no_unknown_keys(data: Mapping[str, Any], allowed: Any, name: str) -> None:
    """Refuse keys of ``data`` not in ``allowed``, listing the allowed ones."""
    extra = sorted(set(data) - set(allowed), key=str)
    if extra:
        raise InputError(
            f"{name}.{shown(str(extra[0]))}", shown(data[extra[0]]), "", f"unknown key; allowed: {sorted(allowed)}"
        )
