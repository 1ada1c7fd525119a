"""Results that can be re-checked: the JSON result envelope, atomic writing, ``verify``.

Every JSON result robustpiezo writes is one *envelope* (a JSON object)::

    {
      "format": "robustpiezo-result",     # fixed marker
      "format_version": 2,
      "kind": "paving",                   # "paving" | "observer_error" | "observer_error_calibrated"
                                          # | "dynamics" | "enclosure" | "tolerance_front"
      "robustpiezo_version": "0.1.0",
      "created": "2025-01-01T12:00:00Z",  # UTC, informative
      "parameters": {"L": "20e-3", ...},  # fixed values (SI; exact decimal strings or numbers)
      "tolerances": {"d31a": ["-352e-12", "-288e-12"], ...},  # the declared uncertainty box (SI, exact)
      "resolution": {...} | null,         # eps per design variable, or the analysis settings
      "box": {"u": [100, 100], ...},      # values shared by every claim ([lo, hi], SI)
      "claims": [...],                    # what the result asserts, re-checkable from scratch
      "payload": {...},                   # the result itself (boxes, headline numbers, ...)
      "sha256": "..."                     # content hash, see below
    }

Numbers are JSON numbers (Python's ``repr`` of a float, which round-trips exactly) or
exact decimal strings (``"320e-12"``, or a rational ``"1/3"``); infinities are the
strings ``"inf"``/``"-inf"``; NaN is refused. Interval values are ``[lo, hi]`` pairs (a
single number means ``[x, x]``; a decimal string is enclosed by the tightest floats).
``sha256`` is the SHA-256 of the *canonical JSON* of the envelope without the ``sha256``
field: ``json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True,
allow_nan=False)`` encoded as UTF-8. The hash only detects accidental edits: it is
documented, so a forger recomputes it; what protects a result is that ``verify``
re-proves it (below).

Compact paving results
----------------------
In a paving result each box array of the payload (``inside``, ``boundary``, ``outside``,
``nominal_inside``, ``nominal_boundary``, ``inside_margin``, ``outside_proof_i``) may
be, instead of a list, a *reference* into one NPZ side file next to the JSON
(``robustpiezo design --json FILE`` writes ``FILE.boxes.npz`` for a large paving; the
format is in :mod:`robustpiezo.paving.storage`)::

    "inside": {"side_file": "out.boxes.npz", "shape": [n, d, 2], "dtype": "float64",
               "sha256": "..."}   # SHA-256 of the little-endian float64 values in C order

The envelope's ``sha256`` covers the references, hence the side file's content.
``robustpiezo verify RESULT.json`` reads the side file, checks each array against its
reference (shape, dtype, finite values: exit 2 otherwise; data that do not give the
recorded SHA-256 are REJECTED like a hash mismatch) and then verifies exactly as for
the inline form; from Python, ``verify(result, arrays=read_side_file(result, path).arrays)``.

Claims
------
A claim is an object with these keys (every other key is refused)::

    {"label": "...",                       # free text
     "quantity": "y",                      # see "quantities" below
     "args": {...},                        # data the quantity needs (optional)
     "abs": true,                          # the claim is about |quantity| (optional)
     "tie": {"hal": "hah"},                # target parameter := source parameter (optional)
     "box": {"L": [lo, hi], ...},          # overrides the shared values
     "rows": {"payload": "inside", "columns": ["L", "hah"]},   # optional, see below
     "given": {"K": [lo, hi], ...},        # optional: enclosures the proof may use, see below
     "parts": "nominal",                   # optional: tolerances deliberately overridden ("witness": one part)
     "within": [lo, hi]}                   # or "outside": [lo, hi]

The *box* of a claim is, from the weakest to the strongest: the registry's nominal value
of every parameter, ``parameters``, ``tolerances``, the shared ``box``, the claim's
``box``. ``"within": [lo, hi]`` asserts that for every point of the box the quantity
lies in ``[lo, hi]``; ``"outside": [lo, hi]`` asserts that for every point of the box it
lies outside ``[lo, hi]`` (written with a thin box, this is the existential statement "at
this point the quantity violates [lo, hi]": a proved violation). ``rows`` makes one claim
stand for one claim per row of the ``(n, d, 2)`` box array ``payload[rows.payload]``, whose
column ``j`` is the interval of parameter ``rows.columns[j]`` (the inside boxes of a
paving: no per-box claim objects). With ``rows.within`` (a payload path, dotted keys, of
an ``(n, 2)`` array) each row has its own target (the cells of a dynamics tube: rows
``tubes.y_step.cells`` of the column ``t``, targets ``tubes.y_step.outer``); ``within``
is then their hull. ``given`` names enclosures over the declared box of ``K``,
``omega_r``, ``K_omega_r`` or ``K_omega_r2`` that the proof of a first-mode quantity
(``model.MODAL_FORMS``: its value is a function of ``K``, ``omega_r`` and the inputs it
reads) may use; each must be a holding claim of the same result (same quantity and
bounds, no box), and the claim may set only the inputs the form reads. A tie target
takes its source's value at every point; ties may not chain or form cycles, and a tie
target may not be a declared tolerance. A claim that overrides a declared tolerance with a narrower interval must say
``"parts": "nominal"`` (it is about nominal parts, e.g. the nominal paving), or
``"parts": "witness"``: a ``within`` claim at one part, every declared tolerance it
narrows set to a single value inside it (an existential statement: "this part, which
the declared box holds, attains a value in [lo, hi]"; an attained end of a range, e.g.
``[-inf, inner_lo]`` at the enclosure's ``argmin``).

Quantities: a name of :data:`robustpiezo.model.QUANTITIES`; ``"yhat_error"`` (and
``"yhat_error_exact"``) with ``args = {"observer_design": {name: value}}``, the observer
designed on that parameter set (default: ``model.default_observer()``);
``"force_bias"`` and ``"leakage_gap"`` with the same ``args``; and
``"observer_error"`` with ``args = {"designed": [names], "nominal": {name: value}}``, the
error of the observer designed on each design (:func:`robustpiezo.design.observer_error_quantity`).

What ``verify`` checks
----------------------
1. The file: size (at most ``MAX_BYTES``), JSON nesting, every field's type, every number
   (huge integers, exponents and decimal strings are refused before any conversion),
   every parameter name. A malformed file is a :class:`ResultError` (exit 2).
2. Coverage: for each ``kind``, a function written next to the code that writes that
   kind derives, from the payload and the spec stored in the result, the claims the
   payload needs (every inside box, every guaranteed headline number, each side of the
   observer horizon) and recomputes the derived numbers (volumes, counts, ratios from
   the boxes; exactly the way the writer computed them). A payload statement that no
   stored claim covers, or a derived number that does not match, is a *coverage
   problem*: the result is REJECTED. Payload fields that are not re-provable are listed
   as *informative* in the output (never silently trusted).
3. Every stored claim, from scratch with the interval kernel: a claim over one box is
   re-derived by the enclosure engine (:func:`robustpiezo.bounds.bound_many`, claims of
   the same function and target in shared batches; a witness claim first by one interval
   evaluation over its point box, those of one function together), and what that leaves by plain
   bisection (a few thousand evaluations, vectorised); a ``rows`` claim is bisected in
   batches over all its rows at once (:func:`prove_rows`), then the engine and the
   one-box check take the rows left; a claim with per-row targets is proved side by
   side, row by row, by batched centred-form bisection (:func:`prove_sides`), first over
   the reduced boxes its ``given`` enclosures allow, then over the full box. A claim
   holds when every piece's enclosure lies within (or outside) the claimed interval. Every
   stage counts the boxes and points it evaluates against ``max_evaluations``
   (``--max-evaluations``): per claim, and per row of a ``rows`` claim (the engine at
   most half of it, its batches sharing the shares of their claims); no stage starts a
   batch beyond it, and a claim it leaves undecided is unproved. A claim is *refuted* when the
   kernel's enclosure at a point of the box (a thin box: the varied parameters at floats,
   the others at their stored values) lies entirely on the wrong side: that is a proof,
   no extra package is needed. Where the thin enclosure straddles the bound, the 50-digit
   reference of :mod:`robustpiezo.testing` (extra ``robustpiezo[test]``: mpmath,
   hypothesis) decides when installed; otherwise the verdict says so. A claim neither
   proved nor refuted within the budget is *unproved*.

Format 1 (the first format, before the coverage derivation) is still read: its claims
are re-proved as written (:func:`verify_format1`), but such a result does not record
what its payload needs, so it is never VERIFIED.

``robustpiezo verify RESULT.json`` prints the verdicts; exit status 0 when the hash
matches, the claims cover the payload and every claim holds; 3 (NOT VERIFIABLE) for a
well-formed format-1 result whose hash matches and none of whose claims is refuted or
invalid; 1 otherwise (a refuted, unproved or invalid claim, a payload statement not
covered, a wrong hash); 2 on unreadable or malformed input.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import functools
import hashlib
import importlib
import json
import math
import os
import re
import stat
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .errors import RobustPiezoError
from .files import write_text
from .intervals import Interval

__all__ = [
    "EXIT_NOT_VERIFIABLE",
    "FORMAT",
    "FORMAT_VERSION",
    "LEGACY_VERSIONS",
    "MAX_BYTES",
    "Claim",
    "ClaimVerdict",
    "Coverage",
    "Envelope",
    "InlineArray",
    "ResultError",
    "VerifyReport",
    "base_box",
    "claim_function",
    "content_hash",
    "decode_interval",
    "encode_claim",
    "encode_exact",
    "encode_interval",
    "encode_optional",
    "exact_value",
    "jsonable",
    "load_result",
    "make_result",
    "parse_claim",
    "parse_envelope",
    "payload_boxes",
    "payload_pairs",
    "probe_point",
    "prove_rows",
    "prove_sides",
    "verify",
    "verify_claim",
    "verify_format1",
    "verify_hint",
    "write_result",
]

FORMAT = "robustpiezo-result"
FORMAT_VERSION = 2
#: Older versions ``verify`` still reads: their claims are re-proved, but a result of
#: these versions does not record what its payload needs, so it is NOT VERIFIABLE (exit 3)
LEGACY_VERSIONS = (1,)
#: ``robustpiezo verify`` exit status of a well-formed result that cannot be verified as a whole
EXIT_NOT_VERIFIABLE = 3
#: The largest result file ``load_result`` reads (bytes); ``--max-bytes`` raises it.
MAX_BYTES = 2**31
_REQUIRED = ("format", "format_version", "kind", "robustpiezo_version", "parameters", "tolerances", "resolution")
_OPTIONAL = ("created", "box", "claims", "payload", "sha256")
_CLAIM_KEYS = {"label", "quantity", "args", "abs", "tie", "box", "rows", "given", "parts", "within", "outside"}
#: Enclosures a claim may be ``given`` (each over the declared box, each a claim of its own)
_LEMMAS = ("K", "omega_r", "K_omega_r", "K_omega_r2")
_MAX_DIGITS = 1000  # digits of a decimal string or integer (an exact binary64 has at most 767)
_MAX_EXPONENT = 1000  # |exponent| of a decimal string (binary64 spans 1e-324 .. 1e308)
_MAX_DEPTH = 32  # nesting of the envelope's values outside the box arrays
_DECIMAL = re.compile(r"[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE]([+-]?\d+))?")
_RATIONAL = re.compile(r"[+-]?\d+/\d+")


class ResultError(RobustPiezoError, ValueError):
    """An unreadable or malformed result file (the message names the file and field)."""


class _HugeInt(str):
    """An integer literal too long to convert (kept as text, refused where it is used)."""


# ---------------------------------------------------------------------------------
# numbers: checked before any conversion
# ---------------------------------------------------------------------------------


def exact_value(v: Any, where: str) -> Fraction:
    """The exact rational value of a stored number (int, float, decimal or ``p/q`` string).

    Sizes are checked before converting: a decimal string of more than ``_MAX_DIGITS``
    digits or an exponent beyond ``_MAX_EXPONENT`` (``"1e999999999"``, which would make
    ``Fraction`` run for minutes) is refused, as is an integer literal longer than the
    JSON reader converts. Infinities and NaN are refused (use :func:`decode_interval`).
    """
    if isinstance(v, _HugeInt):
        raise ResultError(f"{where}: an integer of {len(v.lstrip('-'))} digits is not a plausible value")
    if isinstance(v, Fraction):
        return v
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise ResultError(f"{where} = {_short(v)}: not a number")
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ResultError(f"{where} = {v!r}: not a finite number")
        return Fraction(v)
    if isinstance(v, int):
        return Fraction(v)
    text = v.strip()
    if len(text) > _MAX_DIGITS + 8:
        raise ResultError(f"{where}: a decimal string of {len(text)} characters is not a plausible value")
    m = _DECIMAL.fullmatch(text)
    if m is not None:
        exp = m.group(1)
        if exp is not None and (len(exp.lstrip("+-")) > 5 or abs(int(exp)) > _MAX_EXPONENT):
            raise ResultError(f"{where} = {_short(v)}: exponent beyond +-{_MAX_EXPONENT}")
        return Fraction(text)
    if _RATIONAL.fullmatch(text):
        num, den = text.split("/")
        if int(den) == 0:
            raise ResultError(f"{where} = {_short(v)}: division by zero")
        return Fraction(int(num), int(den))
    raise ResultError(f"{where} = {_short(v)}: not a decimal number")


def _short(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _bound(v: Any, where: str, side: int) -> float:
    """One end of an interval, rounded outward (``side`` -1: down, +1: up).

    A float is taken as the binary number it is; an exact decimal is enclosed by
    ``numeric.exact_bounds`` (the tightest floats), of which the outward one is taken,
    so the decoded interval always contains the stored one."""
    from .numeric import exact_bounds

    if isinstance(v, str) and v.strip() in ("inf", "+inf", "-inf"):
        return -math.inf if v.strip().startswith("-") else math.inf
    x = exact_value(v, where)
    if isinstance(v, float):
        return v
    lo, hi = exact_bounds(x)
    return lo if side < 0 else hi


def decode_interval(v: Any, where: str = "interval") -> Interval:
    """The :class:`Interval` of a stored ``[lo, hi]`` (or number, or decimal string), outward."""
    if isinstance(v, list):
        if len(v) != 2:
            raise ResultError(f"{where}: expected [lo, hi], got a list of {len(v)} items")
        lo, hi = _bound(v[0], f"{where}[0]", -1), _bound(v[1], f"{where}[1]", +1)
    elif isinstance(v, dict):
        raise ResultError(f"{where}: expected [lo, hi] or a number, got an object")
    else:
        lo, hi = _bound(v, where, -1), _bound(v, where, +1)
    if not lo <= hi or lo == math.inf or hi == -math.inf:
        raise ResultError(f"{where} = [{lo!r}, {hi!r}]: empty interval")
    return Interval._make(np.float64(lo), np.float64(hi))


def _exact_pair(v: Any, where: str) -> tuple[Fraction, Fraction]:
    """The exact ``(lo, hi)`` of a stored finite ``[lo, hi]`` (or a single number)."""
    if isinstance(v, list):
        if len(v) != 2:
            raise ResultError(f"{where}: expected [lo, hi], got a list of {len(v)} items")
        lo, hi = exact_value(v[0], f"{where}[0]"), exact_value(v[1], f"{where}[1]")
    else:
        lo = hi = exact_value(v, where)
    if lo > hi:
        raise ResultError(f"{where}: empty interval (lo > hi)")
    return lo, hi


def encode_exact(x: Fraction | int | float | str) -> str:
    """An exact decimal string of ``x`` (a rational with a terminating expansion; else ``p/q``)."""
    import decimal

    q = Fraction(x)
    if q == 0:
        return "0"
    d = q.denominator
    while d % 2 == 0:
        d //= 2
    while d % 5 == 0:
        d //= 5
    if d != 1:
        return f"{q.numerator}/{q.denominator}"
    with decimal.localcontext() as ctx:
        ctx.prec = 1200  # enough for the exact expansion of any binary64 value
        dec = decimal.Decimal(q.numerator) / decimal.Decimal(q.denominator)
    return format(dec.normalize(), "E").replace("E+0", "").replace("E+", "e").replace("E", "e")


def encode_optional(x: Fraction | int | float | str | None) -> str | None:
    """:func:`encode_exact` of ``x``, or None (JSON null) for an absent value (a threshold
    not given)."""
    return None if x is None else encode_exact(Fraction(x))


def verify_hint(path: str | os.PathLike[str]) -> str:
    """``(check it with: robustpiezo verify PATH)``: what a command prints after the result
    file it wrote (the one wording, for every command)."""
    return f"(check it with: robustpiezo verify {os.fspath(path)})"


def witness_problems(
    entries: Iterable[tuple[str, Any]], tolerances: Iterable[str], inputs: Sequence[str] = ()
) -> list[str]:
    """What is wrong with the witness points of ``entries`` (``(path, entry)`` pairs of a
    payload whose ``entry["argmin"]``/``entry["argmax"]`` are the points where the
    attained ends are claimed), for a result's coverage check: a missing point, or one
    that sets a name other than the declared ``tolerances`` and the analysis ``inputs``
    (a witness is a part of the declared box: it may set only what the box varies)."""
    allowed = set(tolerances) | set(inputs)
    nor = f" nor {', '.join(inputs)}" if inputs else ""
    problems = []
    for path, entry in entries:
        for key in ("argmin", "argmax"):
            point = entry.get(key) if isinstance(entry, dict) else None
            if not isinstance(point, dict) or not point:
                problems.append(
                    f"{path}.{key}: no witness point for the attained range (a result written before"
                    " attained ends were claimed: write it again)"
                )
                continue
            stray = sorted(set(point) - allowed)
            if stray:
                problems.append(f"{path}.{key} sets {stray}: not declared tolerances{nor}")
    return problems


def _num(x: float, where: str) -> float | str:
    x = float(x)
    if math.isnan(x):
        raise ResultError(f"{where}: NaN cannot be stored in a result")
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def encode_interval(x: Any, where: str = "interval") -> list[Any]:
    """``[lo, hi]`` of a scalar :class:`Interval` (or a number, a decimal string, a pair)."""
    if isinstance(x, Interval):
        if x.ndim:
            raise ResultError(f"{where}: expected a scalar interval, got shape {x.shape}")
        if bool(x.is_empty()):
            raise ResultError(f"{where}: an empty interval cannot be stored as a claim")
        return [_num(x.lo, where), _num(x.hi, where)]
    if isinstance(x, (tuple, list)) and len(x) == 2:
        return [_scalar(x[0], where), _scalar(x[1], where)]
    return [_scalar(x, where), _scalar(x, where)]


def _scalar(x: Any, where: str) -> float | str:
    if isinstance(x, Fraction):
        return encode_exact(x)
    if isinstance(x, str):
        if x.strip() not in ("inf", "+inf", "-inf"):
            exact_value(x, where)  # refuse a string that is not a number now, not at verify time
        return x
    return _num(x, where)


def _jsonable(x: Any, where: str = "result") -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v, f"{where}.{k}") for k, v in x.items()}
    if isinstance(x, Interval):
        return encode_interval(x, where)
    if isinstance(x, Fraction):
        return encode_exact(x)
    if isinstance(x, (list, tuple)):
        return [_jsonable(v, f"{where}[{i}]") for i, v in enumerate(x)]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist(), where)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return _num(x, where)
    if x is None or isinstance(x, str):
        return x
    raise ResultError(f"{where}: cannot store {type(x).__name__} {x!r} in a JSON result")


def jsonable(x: Any, where: str = "payload") -> Any:
    """``x`` as the JSON values a result stores (Intervals as ``[lo, hi]``, arrays as
    lists, exact ``Fraction`` s as decimal strings); ``ResultError`` naming ``where`` for
    what cannot be stored (NaN, unknown types)."""
    return _jsonable(x, where)


# ---------------------------------------------------------------------------------
# hashing: the canonical JSON, streamed
# ---------------------------------------------------------------------------------


def _dumps(x: Any) -> str:
    return json.dumps(x, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False)


_CHUNK = 4096  # list items dumped at a time while hashing
ROW_ROUNDS = 8  # rounds of batched bisection of a rows claim before the enclosure engine
OUTSIDE_ROUNDS = 16  # the same for outside claims (no engine behind; their boxes are cut in the design only)
OUTSIDE_CHUNK = 2048  # rows bisected together (at most 2**18 pieces: up to 128 a row)


class InlineArray:
    """A box array of an inline paving result read as float64 instead of nested lists
    (:func:`robustpiezo.paving.storage.read_inline`, ``load_result(..., streamed=True)``):
    ``array`` holds the numbers the text holds, and :meth:`canonical` gives the same
    canonical JSON as the lists the whole-text reader builds, so the content hash is that
    of the text.

    Why the same: the reader takes such an array only when every number in it is a float
    literal (no integer, no NaN, Infinity or string; each converted by ``float``, as
    ``json.loads`` converts it), finite (``inside_margin``: finite or ``null``). float64
    holds each of those floats exactly, ``tolist`` gives them back, and ``json.dumps``
    writes a float as its ``repr``; so the text below is the canonical text of the parsed
    lists, byte for byte (``null`` in ``inside_margin`` read as ``inf`` and written back
    as ``null``). A box array (``(n, d, 2)``, or ``(0, 0, 2)`` when empty) has passed
    :func:`payload_boxes`' checks (finite, ``lo <= hi``); ``inside_margin`` is ``(n,)``."""

    __slots__ = ("array", "key")

    def __init__(self, key: str, array: np.ndarray) -> None:
        self.key, self.array = key, array

    def __repr__(self) -> str:
        return f"InlineArray({self.key!r}, shape {list(self.array.shape)})"

    def __len__(self) -> int:
        return int(self.array.shape[0])

    #: rows written as text at a time (1024 boxes of 2 variables: ~0.5 MB as lists)
    ROWS = 1024

    def canonical(self) -> Any:
        """The canonical JSON text of the array (bytes, in pieces of ``ROWS`` rows)."""
        a = self.array
        if a.shape[0] == 0:
            yield b"[]"
            return
        yield b"["
        for i in range(0, a.shape[0], self.ROWS):
            rows = a[i : i + self.ROWS].tolist()
            if self.key == "inside_margin":  # the text's null (a margin without bound) was read as inf
                rows = [m if math.isfinite(m) else None for m in rows]
            yield (b"," if i else b"") + _dumps(rows)[1:-1].encode()
        yield b"]"


def _feed(h: Any, x: Any, depth: int = 0) -> None:
    """Feed the canonical JSON of ``x`` to ``h`` piece by piece: the same bytes as
    ``_dumps(x)`` (objects in sorted key order, long lists in chunks), so a large result
    is hashed without holding its whole canonical text in memory."""
    if isinstance(x, dict) and depth < 3:
        h.update(b"{")
        for n, k in enumerate(sorted(x)):
            h.update((("," if n else "") + _dumps(k) + ":").encode())
            _feed(h, x[k], depth + 1)
        h.update(b"}")
    elif isinstance(x, InlineArray):
        for piece in x.canonical():
            h.update(piece)
    elif isinstance(x, list) and len(x) > _CHUNK:
        h.update(b"[")
        for i in range(0, len(x), _CHUNK):
            h.update((b"," if i else b"") + _dumps(x[i : i + _CHUNK])[1:-1].encode())
        h.update(b"]")
    else:
        h.update(_dumps(x).encode())


def content_hash(result: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of the canonical JSON of ``result`` without its ``sha256`` field."""
    h = hashlib.sha256()
    try:
        _feed(h, {k: v for k, v in result.items() if k != "sha256"})
    except RecursionError:
        raise ResultError("result: nested too deeply to hash") from None
    except (TypeError, ValueError) as exc:
        raise ResultError(f"result: cannot be written as canonical JSON: {exc}") from None
    return h.hexdigest()


# ---------------------------------------------------------------------------------
# building
# ---------------------------------------------------------------------------------


def encode_claim(c: Mapping[str, Any], where: str = "claim") -> dict[str, Any]:
    """The stored form of a claim (module docstring) from Python values (Intervals, pairs)."""
    if "quantity" not in c or ("within" in c) == ("outside" in c):
        raise ResultError(f"{where}: a claim needs 'quantity' and one of 'within', 'outside'")
    bad = set(c) - _CLAIM_KEYS
    if bad:
        raise ResultError(f"{where}: unknown claim key(s) {sorted(bad)}")
    claim: dict[str, Any] = {
        "label": str(c.get("label", "")),
        "quantity": str(c["quantity"]),
        "box": {str(k): encode_interval(v, f"{where}.box.{k}") for k, v in dict(c.get("box", {})).items()},
    }
    if c.get("args"):
        claim["args"] = _jsonable(dict(c["args"]), f"{where}.args")
    if c.get("abs"):
        claim["abs"] = True
    if c.get("tie"):
        claim["tie"] = {str(k): str(v) for k, v in dict(c["tie"]).items()}
    if c.get("rows"):
        claim["rows"] = {"payload": str(c["rows"]["payload"]), "columns": [str(k) for k in c["rows"]["columns"]]}
        if c["rows"].get("within"):
            claim["rows"]["within"] = str(c["rows"]["within"])
    if c.get("given"):
        claim["given"] = {str(k): encode_interval(v, f"{where}.given.{k}") for k, v in dict(c["given"]).items()}
    if c.get("parts"):
        claim["parts"] = str(c["parts"])
    mode = "within" if "within" in c else "outside"
    claim[mode] = encode_interval(c[mode], f"{where}.{mode}")
    return claim


def make_result(
    kind: str,
    *,
    parameters: Mapping[str, Any],
    tolerances: Mapping[str, Any],
    resolution: Any = None,
    box: Mapping[str, Any] | None = None,
    claims: Sequence[Mapping[str, Any]] = (),
    payload: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """A complete envelope (module docstring) with its content hash.

    ``tolerances`` values are exact ``(lo, hi)`` pairs (``Fraction``, decimal strings) or
    :class:`Interval` scalars, pairs of floats, numbers; ``parameters`` values numbers,
    ``Fraction`` or decimal strings; ``box`` values like ``tolerances``; each claim as in
    :func:`encode_claim`.
    """
    if not isinstance(kind, str) or not kind:
        raise ResultError(f"kind = {kind!r}: must be a non-empty string")
    out: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "robustpiezo_version": __version__,
        "created": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "parameters": {str(k): _scalar(v, f"parameters.{k}") for k, v in dict(parameters).items()},
        "tolerances": {str(k): encode_interval(v, f"tolerances.{k}") for k, v in tolerances.items()},
        "resolution": _jsonable(resolution, "resolution"),
        "box": {str(k): encode_interval(v, f"box.{k}") for k, v in (box or {}).items()},
        "claims": [encode_claim(c, f"claims[{i}]") for i, c in enumerate(claims)],
        "payload": _jsonable(dict(payload or {}), "payload"),
    }
    out["sha256"] = content_hash(out)
    return out


# ---------------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------------


def write_result(path: str | os.PathLike[str], result: Mapping[str, Any]) -> Path:
    """Write ``result`` atomically: a temporary file in the same directory, then
    ``os.replace`` (no partial file is ever visible under ``path``). The content hash
    is (re)computed. Returns the path.
    """
    path = Path(path)
    data = dict(result)
    data["sha256"] = content_hash(data)
    text = json.dumps(data, indent=1, sort_keys=True, allow_nan=False) + "\n"
    write_text(path, text)
    return path


def _parse_int(text: str) -> int | _HugeInt:
    # refuse before converting: int() of a 5000-digit literal raises (3.11) or is slow
    return int(text) if len(text) <= 40 else _HugeInt(text)


def float_literal_misread(text: str, x: float) -> str | None:
    """Why the JSON float literal ``text``, read by ``float`` as ``x``, is not the number it
    writes, or None: ``float`` reads 1e400 as inf and 1e-400 as 0.0, so a stored number no
    float holds would be read as another one (a claim "q <= -1e-400" checked as "q <= 0")."""
    if math.isinf(x):
        return 'overflows a float (use "inf" or an exact decimal string)'
    if x == 0.0 and any(c in "123456789" for c in text.lower().split("e")[0]):
        return "underflows to 0 (use an exact decimal string)"
    return None


def _parse_float(path: Any, raw: bytes, text: str) -> float:
    # a literal float_literal_misread names is refused, never read as another number
    x = float(text)
    why = float_literal_misread(text, x)
    if why is None:
        return x
    # where it is (the parser does not say): its first occurrence, and the key before it
    at = max(raw.find(text.encode()), 0)
    keys = re.findall(rb'"([^"\\]{1,60})"\s*:', raw[max(0, at - 400) : at])
    line = raw.count(b"\n", 0, at) + 1
    where = f' (after the key "{keys[-1].decode(errors="replace")}", line {line})' if keys else f" (line {line})"
    raise ResultError(f"{path}: the number {_short(text)}{where} {why}")


def _refuse_constant(path: Any, c: str) -> Any:
    raise ResultError(f'{path}: {c} is not allowed in a result (use "inf"/"-inf")')


def _refuse_duplicates(path: Any) -> Callable[[list[tuple[str, Any]]], dict[str, Any]]:
    """``object_pairs_hook``: an object as a dict, refusing a key given twice (``json.loads``
    would keep the last value silently: a file whose earlier value is another's)."""

    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        out = dict(items)
        if len(out) != len(items):
            seen: set[str] = set()
            twice = next(k for k, _ in items if k in seen or seen.add(k))
            raise ResultError(f"{path}: key {_short(twice)} appears twice in one object; a result names each once")
        return out

    return pairs


def load_result(
    path: str | os.PathLike[str], *, check_hash: bool = True, max_bytes: int = MAX_BYTES, streamed: bool = False
) -> dict[str, Any]:
    """Read an envelope; refuse a missing, oversized, invalid or malformed file
    (``ResultError`` naming the file and the field), and, with ``check_hash``, a content
    hash that does not match (a modified file). Reads the file once (bytes, no copy as text).

    ``streamed``: a paving result with its boxes inline is read piece by piece, each box
    array as float64 (:class:`InlineArray` in the payload, the same numbers and hash;
    :func:`robustpiezo.paving.storage.read_inline`), never as the whole text or as lists;
    a file not laid out as robustpiezo writes it is read whole, as without ``streamed``.
    """
    path = Path(path)
    try:
        st = path.stat()
        if stat.S_ISDIR(st.st_mode):
            raise ResultError(f"{path}: is a directory, not a result file")
        if not stat.S_ISREG(st.st_mode):
            # a fifo's open waits for a writer, a device's read may never end: refused
            # from the stat, never opened
            raise ResultError(f"{path}: is not a regular file (a device, fifo or socket is not read)")
        size = st.st_size
        if size > max_bytes:
            raise ResultError(f"{path}: {size} bytes, more than the {max_bytes} a result may have (--max-bytes)")
        data = None
        if streamed:
            from .paving.storage import read_inline

            data = read_inline(path)
        if data is None:
            data = _load_whole(path, max_bytes)
    except FileNotFoundError:
        raise ResultError(f"{path}: file not found") from None
    except ResultError:
        raise
    except OSError as exc:
        raise ResultError(f"{path}: cannot read: {exc}") from None
    check_envelope(data, str(path))
    if check_hash and data["sha256"] != content_hash(data):
        raise ResultError(f"{path}: content hash mismatch: the file was modified after it was written")
    return data


def _load_whole(path: Path, max_bytes: int = MAX_BYTES) -> Any:
    """The JSON value of the file ``path``, read whole (``ResultError`` if it is not JSON)."""
    # O_NONBLOCK: should the path have become a fifo since the stat, open does not wait
    with os.fdopen(os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0)), "rb") as fh:
        if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
            raise ResultError(f"{path}: is not a regular file")
        raw = fh.read(max_bytes + 1)
    if len(raw) > max_bytes:
        raise ResultError(f"{path}: more than the {max_bytes} bytes a result may have (--max-bytes)")
    try:
        return json.loads(
            raw,
            parse_int=_parse_int,
            parse_float=functools.partial(_parse_float, path, raw),
            parse_constant=lambda c: _refuse_constant(path, c),
            object_pairs_hook=_refuse_duplicates(path),
        )
    except ResultError:
        raise
    except RecursionError:
        raise ResultError(f"{path}: not a result: JSON nested too deeply") from None
    except UnicodeDecodeError as exc:
        raise ResultError(f"{path}: cannot read: not UTF-8 ({exc.reason})") from None
    except json.JSONDecodeError as exc:
        raise ResultError(f"{path}: not valid JSON: {exc}") from None
    except ValueError as exc:  # e.g. a number the decoder cannot convert
        raise ResultError(f"{path}: not valid JSON: {exc}") from None


def _check_depth(x: Any, where: str, skip: Callable[[str], bool] = lambda w: False) -> None:
    """Refuse values nested deeper than ``_MAX_DEPTH`` (iteratively; box arrays skipped)."""
    stack: list[tuple[Any, str, int]] = [(x, where, 0)]
    while stack:
        v, w, d = stack.pop()
        if d > _MAX_DEPTH:
            raise ResultError(f"{w}: nested deeper than {_MAX_DEPTH} levels")
        if isinstance(v, dict):
            stack.extend((e, f"{w}.{k}", d + 1) for k, e in v.items() if not skip(f"{w}.{k}"))
        elif isinstance(v, list):
            stack.extend((e, f"{w}[{i}]", d + 1) for i, e in enumerate(v) if isinstance(e, (list, dict)))


def check_envelope(data: Any, where: str = "result") -> None:
    """Raise ``ResultError`` unless ``data`` has the envelope's fields and types."""
    if not isinstance(data, dict):
        raise ResultError(f"{where}: not a robustpiezo result (format {FORMAT!r}): top level is not an object")
    if data.get("format") != FORMAT:
        raise ResultError(
            f"{where}: not a robustpiezo result: format = {_short(data.get('format'))}, expected {FORMAT!r}"
        )
    missing = [k for k in (*_REQUIRED, "sha256") if k not in data]
    if missing:
        raise ResultError(f"{where}: result format: missing field(s) {missing}")
    extra = sorted(set(data) - set(_REQUIRED) - set(_OPTIONAL))
    if extra:
        raise ResultError(f"{where}: result format: unknown field(s) {extra}")
    fv = data["format_version"]
    if isinstance(fv, bool) or not isinstance(fv, int) or fv not in (FORMAT_VERSION, *LEGACY_VERSIONS):
        raise ResultError(
            f"{where}: format_version = {_short(fv)}; this robustpiezo reads {FORMAT_VERSION}"
            f" (and {', '.join(map(str, LEGACY_VERSIONS))}: claims only, NOT VERIFIABLE)"
        )
    for key in ("kind", "robustpiezo_version", "sha256"):
        if not isinstance(data[key], str) or not data[key]:
            raise ResultError(f"{where}: {key} = {_short(data[key])}: must be a non-empty string")
    if "created" in data and not isinstance(data["created"], str):
        raise ResultError(f"{where}: created = {_short(data['created'])}: must be a string")
    if fv in LEGACY_VERSIONS:
        for key in ("parameters", "tolerances", "box", "payload"):
            if not isinstance(data.get(key, {}), dict):
                raise ResultError(f"{where}: {key} = {_short(data[key])}: must be an object")
        if not isinstance(data.get("claims", []), list):
            raise ResultError(f"{where}: claims = {_short(data['claims'])}: must be a list")
        _check_depth({k: v for k, v in data.items() if k != "payload"}, where)
        return  # the payload of a format-1 result is not read (see verify_format1)
    if data["kind"] not in KINDS:
        raise ResultError(f"{where}: kind = {_short(data['kind'])}: known kinds {sorted(KINDS)}")
    for key in ("parameters", "tolerances", "box", "payload"):
        if not isinstance(data.get(key, {}), dict):
            raise ResultError(f"{where}: {key} = {_short(data[key])}: must be an object")
    if not isinstance(data.get("claims", []), list):
        raise ResultError(f"{where}: claims = {_short(data['claims'])}: must be a list")
    _check_depth({k: v for k, v in data.items() if k != "payload"}, where)
    _check_depth(data.get("payload", {}), f"{where}.payload", KINDS[data["kind"]].is_array_field)


# ---------------------------------------------------------------------------------
# the parsed envelope and claims
# ---------------------------------------------------------------------------------


@dataclass
class Claim:
    """A parsed claim (module docstring): ``mode`` is ``"within"`` or ``"outside"``."""

    index: int
    label: str
    quantity: str
    args: dict[str, Any]
    abs: bool
    tie: dict[str, str]
    box: dict[str, Interval]
    rows: tuple[str, tuple[str, ...]] | None
    parts: str | None
    mode: str
    target: Interval
    raw: dict[str, Any]
    #: the payload path of the rows' own targets ``(n, 2)`` (a tube's outer bounds), if any
    row_targets: str | None = None
    #: enclosures over the declared box the claim may use (lemmas: each must be a holding claim)
    given: dict[str, Interval] = field(default_factory=dict)


@dataclass
class Envelope:
    """The parsed, type-checked envelope: exact tolerances, decoded values, claims."""

    where: str
    data: dict[str, Any]
    parameters: dict[str, Fraction]
    tolerances: dict[str, tuple[Fraction, Fraction]]
    base_box: dict[str, Interval]  # registry nominal < parameters < tolerances < shared box
    claims: list[Claim]

    arrays: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def payload(self) -> dict[str, Any]:
        return self.data.get("payload", {})

    def boxes(self, key: str) -> np.ndarray:
        """``payload[key]`` as a checked ``(n, d, 2)`` float array, converted once."""
        if key not in self.arrays:
            self.arrays[key] = payload_boxes(self.payload, key, f"{self.where}.payload.{key}")
        return self.arrays[key]


def _check_names(names: Any, where: str) -> None:
    from .parameters import PARAMETERS

    unknown = sorted(str(k) for k in names if k not in PARAMETERS)
    if unknown:
        raise ResultError(f"{where}: unknown parameter(s) {unknown}")


def _point_box(values: Mapping[str, Fraction]) -> dict[str, Interval]:
    from .numeric import exact_bounds

    out = {}
    for k, x in values.items():
        lo, hi = exact_bounds(x)  # the tightest floats around the exact value
        out[k] = Interval._make(np.float64(lo), np.float64(hi))
    return out


def base_box(
    parameters: Mapping[str, Fraction], tolerances: Mapping[str, tuple[Fraction, Fraction]]
) -> dict[str, Interval]:
    """The box every claim starts from: the registry's nominal value of every parameter,
    then ``parameters``, then ``tolerances`` (each exact value or interval enclosed outward)."""
    from .parameters import PARAMETERS

    base = _point_box({k: Fraction(p.nominal) for k, p in PARAMETERS.items()})
    base.update(_point_box(parameters))
    for k, (lo, hi) in tolerances.items():
        a, b = _point_box({"lo": lo, "hi": hi}).values()
        base[k] = Interval._make(a.lo, b.hi)  # outward: contains the exact [lo, hi]
    return base


def _claim_box(result: Mapping[str, Any], claim: Mapping[str, Any], where: str = "claim") -> dict[str, Interval]:
    """The box of one stored claim of ``result`` (module docstring), tie targets left in."""
    params = {k: exact_value(v, f"{where}: parameters.{k}") for k, v in result.get("parameters", {}).items()}
    tols = {k: _exact_pair(v, f"{where}: tolerances.{k}") for k, v in result.get("tolerances", {}).items()}
    box = base_box(params, tols)
    for k, v in {**result.get("box", {}), **claim.get("box", {})}.items():
        box[k] = decode_interval(v, f"{where}.box.{k}")
    return box


def parse_claim(c: Any, index: int = 0, where: str = "claim") -> Claim:
    """A stored claim, type-checked and decoded (``ResultError`` naming the field)."""
    return _parse_claim(c, index, where, {})


def parse_envelope(data: dict[str, Any], where: str = "result") -> Envelope:
    """Type-check every field of ``data`` and decode it (``ResultError`` naming the field)."""
    check_envelope(data, where)
    _check_names(data["parameters"], f"{where}.parameters")
    _check_names(data["tolerances"], f"{where}.tolerances")
    _check_names(data.get("box", {}), f"{where}.box")
    params = {k: exact_value(v, f"{where}.parameters.{k}") for k, v in data["parameters"].items()}
    tols = {k: _exact_pair(v, f"{where}.tolerances.{k}") for k, v in data["tolerances"].items()}
    base = base_box(params, tols)
    for k, v in data.get("box", {}).items():
        base[k] = decode_interval(v, f"{where}.box.{k}")
    claims = [_parse_claim(c, i, f"{where}.claims[{i}]", tols) for i, c in enumerate(data.get("claims", []))]
    return Envelope(where, data, params, tols, base, claims)


def _parse_claim(c: Any, i: int, where: str, tols: Mapping[str, Any]) -> Claim:
    if not isinstance(c, dict):
        raise ResultError(f"{where}: a claim must be an object, got {type(c).__name__}")
    bad = sorted(set(c) - _CLAIM_KEYS)
    if bad:
        raise ResultError(f"{where}: unknown claim key(s) {bad}")
    if "quantity" not in c or ("within" in c) == ("outside" in c):
        raise ResultError(f"{where}: a claim needs 'quantity' and one of 'within', 'outside'")
    q = c["quantity"]
    if not isinstance(q, str) or not q:
        raise ResultError(f"{where}.quantity = {_short(q)}: must be a quantity name (a string)")
    label = c.get("label", "")
    if not isinstance(label, str):
        raise ResultError(f"{where}.label = {_short(label)}: must be a string")
    a = c.get("abs", False)
    if not isinstance(a, bool):
        raise ResultError(f"{where}.abs = {_short(a)}: must be true or false")
    args = c.get("args", {})
    if not isinstance(args, dict):
        raise ResultError(f"{where}.args = {_short(args)}: must be an object")
    tie = c.get("tie", {})
    if not isinstance(tie, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in tie.items()):
        raise ResultError(f"{where}.tie = {_short(tie)}: must map parameter names to parameter names")
    _check_names(list(tie) + list(tie.values()), f"{where}.tie")
    box = c.get("box", {})
    if not isinstance(box, dict):
        raise ResultError(f"{where}.box = {_short(box)}: must be an object of [lo, hi] values")
    _check_names(box, f"{where}.box")
    decoded = {k: decode_interval(v, f"{where}.box.{k}") for k, v in box.items()}
    rows = c.get("rows")
    row_targets = None
    if rows is not None:
        ok = (
            isinstance(rows, dict)
            and {"payload", "columns"} <= set(rows) <= {"payload", "columns", "within"}
            and isinstance(rows["payload"], str)
            and isinstance(rows.get("within", ""), str)
            and isinstance(rows["columns"], list)
            and rows["columns"]
            and all(isinstance(k, str) for k in rows["columns"])
        )
        if not ok:
            raise ResultError(
                f"{where}.rows = {_short(rows)}: must be {{'payload': name, 'columns': [names]}}"
                " (and optionally 'within': name)"
            )
        _check_names(rows["columns"], f"{where}.rows.columns")
        row_targets = rows.get("within")
        rows = (rows["payload"], tuple(rows["columns"]))
    given = c.get("given", {})
    if not isinstance(given, dict):
        raise ResultError(f"{where}.given = {_short(given)}: must be an object of [lo, hi] enclosures")
    unknown = sorted(k for k in given if k not in _LEMMAS)
    if unknown:
        raise ResultError(f"{where}.given: unknown enclosure(s) {unknown}; known {list(_LEMMAS)}")
    given = {k: decode_interval(v, f"{where}.given.{k}") for k, v in given.items()}
    parts = c.get("parts")
    if parts is not None and parts not in ("nominal", "witness"):
        raise ResultError(f"{where}.parts = {_short(parts)}: must be 'nominal' or 'witness'")
    mode = "within" if "within" in c else "outside"
    target = decode_interval(c[mode], f"{where}.{mode}")
    return Claim(i, label, q, args, a, dict(tie), decoded, rows, parts, mode, target, c, row_targets, given)


# ---------------------------------------------------------------------------------
# quantities
# ---------------------------------------------------------------------------------


def _number_map(v: Any, where: str) -> dict[str, float]:
    if not isinstance(v, dict):
        raise ValueError(f"{where} must be an object of parameter values")
    _check_names(v, where)
    return {k: float(exact_value(x, f"{where}.{k}")) for k, x in v.items()}


def _build_quantity(name: str, args: Mapping[str, Any], where: str) -> Callable[[Mapping[str, Any]], Any]:
    """The function a claim's ``quantity``/``args`` name (module docstring); ``KeyError``
    for an unknown quantity, ``ValueError`` for bad ``args``."""
    from . import model

    if name in ("yhat_error", "yhat_error_exact", "force_bias", "leakage_gap") and args:
        if set(args) != {"observer_design"}:
            raise ValueError(f"{where}.args: {name} takes only 'observer_design'")
        from .physics.observer import Observer

        design = {**model.parameters.nominal(), **_number_map(args["observer_design"], f"{where}.args.observer_design")}
        obs = Observer.from_parameters(design)
        if name == "force_bias":
            return model.make_force_bias(obs).func
        if name == "leakage_gap":
            return model.make_leakage_gap(obs).func
        return model.make_yhat_error(obs, "first_order" if name == "yhat_error" else "exact").func
    if name == "observer_error":
        from .design import observer_error_quantity

        if set(args) != {"designed", "nominal"}:
            raise ValueError(f"{where}.args: observer_error takes 'designed' and 'nominal'")
        designed = args["designed"]
        if not isinstance(designed, list) or not all(isinstance(k, str) for k in designed):
            raise ValueError(f"{where}.args.designed must be a list of parameter names")
        _check_names(designed, f"{where}.args.designed")
        nominal = _number_map(args["nominal"], f"{where}.args.nominal")
        return model._checked(observer_error_quantity(designed, nominal))
    if args:
        raise ValueError(f"{where}.args: quantity {name!r} takes no args")
    if name not in model.QUANTITIES:
        raise KeyError(f"unknown quantity {name!r}")
    return model.QUANTITIES[name].func


def claim_function(
    quantity: str,
    abs_value: bool = False,
    tie: Mapping[str, str] | None = None,
    args: Mapping[str, Any] | None = None,
) -> Callable[[Mapping[str, Any]], Any]:
    """The function a claim is about: the quantity (with its ``args``), of ``|.|`` when
    ``abs_value``, with each parameter ``target`` of ``tie`` set to the value of its
    source parameter (a design variable that sets several parameters, ``hah = hal``)."""
    from . import numeric

    func = _build_quantity(quantity, dict(args or {}), "claim")
    ties = dict(tie or {})

    def claimed(p: Mapping[str, Any]) -> Any:
        if ties:
            p = {**p, **{target: p[source] for target, source in ties.items()}}
        out = func(p)
        return numeric.abs(out) if abs_value else out

    return claimed


# ---------------------------------------------------------------------------------
# verification of one box
# ---------------------------------------------------------------------------------

# what may go wrong evaluating a quantity on a box: a typed outcome (RobustPiezoError), a
# parameter outside its domain (ValueError), a kind or shape problem (TypeError)
_UNDEFINED = (RobustPiezoError, ValueError, TypeError, ArithmeticError, KeyError)
_EXTRA_HINT = "install robustpiezo[test] (mpmath) to decide such points at 50 digits"


def _reference() -> tuple[Any, Any] | None:
    """``(reference_value, classify)`` of the testing kit, or None without its extras."""
    try:
        from .testing import classify, reference_value
    except ImportError:
        return None
    return reference_value, classify


def _violates(lo: Any, hi: Any, mode: str, wlo: float, whi: float) -> np.ndarray:
    """Where an enclosure ``[lo, hi]`` proves the claim false (entirely on the wrong side)."""
    if mode == "within":
        return (hi < wlo) | (lo > whi)
    return (lo >= wlo) & (hi <= whi)


def _holds(lo: Any, hi: Any, mode: str, wlo: float, whi: float) -> np.ndarray:
    """Where an enclosure ``[lo, hi]`` proves the claim (within, or entirely outside)."""
    if mode == "within":
        return (lo >= wlo) & (hi <= whi)
    return (hi < wlo) | (lo > whi)


@dataclass
class _Probe:
    """The outcome of a point check: ``status`` ``"refuted"``, ``"consistent"`` or ``"undecided"``."""

    status: str
    detail: str = ""


def _show_point(func: Any, point: Mapping[str, float], tie: Mapping[str, str]) -> str:
    shown = dict(point)
    for target, source in tie.items():
        if source in shown:
            shown[target] = shown[source]  # the tie applied: the value the quantity saw
    return "{" + ", ".join(f"{k}: {shown[k]!r}" for k in sorted(shown)) + "}"


def probe_point(
    func: Any,
    box: Mapping[str, Interval],
    point: Mapping[str, float],
    mode: str,
    target: Interval,
    tie: Mapping[str, str] | None = None,
) -> _Probe:
    """Is the claim false at ``point`` (floats for some parameters; the others keep their
    box values, thin enclosures of exact decimals)?

    The kernel encloses the quantity on that thin box; an enclosure entirely on the wrong
    side of the claim is a proof (every point of the thin box, which lies in the claim's
    box, violates it). Where the enclosure straddles a bound, the 50-digit reference
    decides if the test extras are installed (at the float point, the others at their
    lower ends, which are points of the box too).
    """
    wlo, whi = float(target.lo), float(target.hi)
    thin = dict(box)
    for k, v in point.items():
        if k not in box or not float(box[k].lo) <= v <= float(box[k].hi):
            return _Probe("consistent")  # not a point of the claim's box: proves nothing
        thin[k] = Interval._make(np.float64(v), np.float64(v))
    shown = _show_point(func, point, tie or {})
    try:
        enc = func(thin)
    except _UNDEFINED:
        return _Probe("consistent")
    lo, hi = float(np.min(enc.lo)), float(np.max(enc.hi))
    side = "outside" if mode == "within" else "inside"
    if bool(_violates(lo, hi, mode, wlo, whi)):
        return _Probe(
            "refuted",
            f"at the point {shown} (other parameters at their stored values) the value is "
            f"enclosed in [{lo!r}, {hi!r}], {side} [{wlo!r}, {whi!r}]",
        )
    if bool(_holds(lo, hi, mode, wlo, whi)):
        return _Probe("consistent")
    ref = _reference()
    if ref is None:
        return _Probe(
            "undecided", f"the value at {shown} lies within rounding error of the claimed bound; {_EXTRA_HINT}"
        )
    reference_value, classify = ref
    full = {k: float(v.lo) for k, v in box.items()}
    full.update(point)
    try:
        value = reference_value(func, full)
        where = classify(value, wlo, whi)
    except _UNDEFINED:
        return _Probe("undecided", "the 50-digit reference could not evaluate the point")
    if where == "undecided":
        return _Probe("undecided", f"the value at {shown} lies within 50-digit rounding of the claimed bound")
    if where == ("escape" if mode == "within" else "inside"):
        return _Probe("refuted", f"at the point {shown} the 50-digit value is {value}, {side} [{wlo!r}, {whi!r}]")
    return _Probe("consistent")


def verify_claim(
    func: Any,
    box: Mapping[str, Interval],
    within: Interval,
    max_evaluations: int = 4096,
    *,
    mode: str = "within",
    tie: Mapping[str, str] | None = None,
    engine: Any = None,
    engine_cost: int = 0,
) -> tuple[str, str, int]:
    """Re-check one claim on one box from scratch: ``(status, detail, evaluations)``.

    A ``within`` claim is first re-derived with the enclosure engine
    (:func:`robustpiezo.bounds.bound_many`: monotonicity, centred forms, bisection;
    ``engine`` is its enclosure when the caller already ran it on a batch, at
    ``engine_cost`` evaluations of this claim's share), whose extreme points are then
    probed for a counterexample (:func:`probe_point`); what that leaves is decided by
    plain bisection (:func:`_verify_by_bisection`, which shares no code with the engines
    beyond the interval kernel, and probes midpoints). An ``outside`` claim (usually on
    a thin box) goes to bisection directly. Every stage counts its evaluations (boxes
    and points, probes included) against ``max_evaluations``: the engine at most half
    of it, the bisection the rest; out of evaluations the claim is unproved.
    """
    wlo, whi = float(within.lo), float(within.hi)
    notes: list[str] = []
    spent = 0
    if mode == "within":
        enc = engine
        spent = engine_cost if engine is not None else 0
        if enc is None:
            from .bounds import bound_many

            try:
                enc = bound_many(
                    func,
                    [box],
                    ratio_goal=1.0,
                    decide=(wlo, whi),
                    samples=32,
                    max_evaluations=_engine_share(max_evaluations),
                )[0]
                spent = enc.evaluations
            except _UNDEFINED as exc:
                notes.append(f"the engine refused the box: {exc}")
        if enc is not None:
            if float(enc.outer.lo) >= wlo and float(enc.outer.hi) <= whi:
                return "holds", f"proved by the enclosure engine (outer {enc.outer}, {spent} evaluations)", spent
            for point in (enc.argmin, enc.argmax):
                if point and spent < max_evaluations:
                    spent += 1
                    probe = probe_point(func, box, point, mode, within, tie)
                    if probe.status == "refuted":
                        return "refuted", probe.detail, spent
                    if probe.status == "undecided":
                        notes.append(probe.detail)
            notes.append(f"the enclosure engine reached {enc.outer} in {spent} evaluations")
    left = max_evaluations - spent
    if left <= 0:
        notes.insert(0, f"budget of {max_evaluations} evaluations exhausted (--max-evaluations)")
        return "unproved", "; ".join(dict.fromkeys(notes)), spent
    status, detail, evals = _verify_by_bisection(func, box, within, left, mode, tie or {})
    if status != "unproved":
        return status, detail, spent + evals
    return "unproved", "; ".join(dict.fromkeys([detail, *notes])), spent + evals


def _engine_share(max_evaluations: int) -> int:
    """The evaluations of a claim's budget the enclosure engine may take (half; the
    bisection and its probes take the rest)."""
    return max(1, max_evaluations // 2)


def _verify_by_bisection(
    func: Any,
    box: Mapping[str, Interval],
    within: Interval,
    max_evaluations: int,
    mode: str = "within",
    tie: Mapping[str, str] | None = None,
) -> tuple[str, str, int]:
    """Re-check a claim by bisection alone: ``(status, detail, evaluations)``.

    Vectorised branch and bound: the pending pieces of the box are evaluated as one
    interval array per round; a piece is done when its enclosure proves the claim on it;
    otherwise the midpoints of the worst pieces are probed (:func:`probe_point`: a
    counterexample refutes the claim), and the pieces are bisected along their widest
    coordinate relative to the box. Stops before ``max_evaluations`` would be exceeded
    (every box and every probed point counts).
    """
    names = list(box)
    lo = np.array([[float(box[k].lo) for k in names]])
    hi = np.array([[float(box[k].hi) for k in names]])
    # bisect along the widest coordinate relative to its magnitude, so that the one-ulp
    # enclosures of exact decimals are never split
    mag = np.maximum(np.abs(lo[0]), np.abs(hi[0]))
    scale = np.where((mag > 0) & np.isfinite(mag), mag, 1.0)
    thin = (hi[0] - lo[0]) <= 4 * np.spacing(mag)  # exact decimals: kept as they are
    wlo, whi = float(within.lo), float(within.hi)
    evals = 0
    notes: list[str] = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        while lo.shape[0]:
            if evals + lo.shape[0] > max_evaluations:
                left = lo.shape[0]
                notes.insert(0, f"budget of {max_evaluations} evaluations exhausted, {left} pieces left")
                return "unproved", "; ".join(dict.fromkeys(notes)), evals
            pieces = {k: Interval._make(lo[:, j], hi[:, j]) for j, k in enumerate(names)}
            evals += lo.shape[0]
            try:
                enc = func(pieces)
                elo = np.broadcast_to(enc.lo, (lo.shape[0],))
                ehi = np.broadcast_to(enc.hi, (lo.shape[0],))
                ok = _holds(elo, ehi, mode, wlo, whi)
                excess = np.maximum(wlo - elo, ehi - whi) if mode == "within" else -(ehi - elo)
            except _UNDEFINED:
                ok = np.zeros(lo.shape[0], dtype=bool)  # no enclosure for some piece: split all
                excess = np.zeros(lo.shape[0])
            if ok.all():
                return "holds", f"proved with {evals} box evaluations", evals
            lo, hi, excess = lo[~ok], hi[~ok], excess[~ok]
            mid = np.clip(0.5 * lo + 0.5 * hi, lo, hi)
            # look for a counterexample at the midpoints of the worst pieces (at most 8 a
            # round: each costs one thin-box evaluation)
            for i in np.argsort(-excess)[:8]:
                if evals >= max_evaluations:
                    break
                evals += 1
                point = {k: float(mid[i, j]) for j, k in enumerate(names) if not thin[j]}
                probe = probe_point(func, box, point, mode, within, tie)
                if probe.status == "refuted":
                    return "refuted", probe.detail, evals
                if probe.status == "undecided":
                    notes.append(probe.detail)
            rel = np.where(thin, 0.0, (hi - lo) / scale)
            j = np.argmax(rel, axis=1)
            if not (rel[np.arange(len(j)), j] > 0).all():
                notes.insert(0, "a degenerate piece is not decided (enclosure too wide)")
                return "unproved", "; ".join(dict.fromkeys(notes)), evals
            cut = mid[np.arange(len(j)), j]
            lo2, hi2 = lo.copy(), hi.copy()
            hi[np.arange(len(j)), j] = cut
            lo2[np.arange(len(j)), j] = cut
            lo, hi = np.concatenate([lo, lo2]), np.concatenate([hi, hi2])
    return "holds", f"proved with {evals} box evaluations", evals


# ---------------------------------------------------------------------------------
# verification of a claim (one box, or every row of a payload box array)
# ---------------------------------------------------------------------------------


@dataclass
class ClaimVerdict:
    """``status`` is ``"holds"``, ``"refuted"``, ``"unproved"`` or ``"invalid"``; ``detail`` says why."""

    index: int
    label: str
    quantity: str
    status: str
    detail: str = ""
    evaluations: int = 0


@dataclass
class Coverage:
    """What a payload states, as the kind-specific derivation sees it.

    ``required``: the claims (stored form) the payload needs; ``problems``: mismatches
    between the payload and what it must be (each one REJECTS the result); ``informative``:
    payload fields that are not re-proved (reported, not trusted)."""

    required: list[dict[str, Any]] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    informative: list[str] = field(default_factory=list)
    statement: list[str] = field(default_factory=list)


@dataclass
class VerifyReport:
    """The outcome of :func:`verify`: hash check, coverage, one verdict per claim."""

    hash_ok: bool
    verdicts: list[ClaimVerdict] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    informative: list[str] = field(default_factory=list)
    statement: list[str] = field(default_factory=list)
    #: False for a format-1 result: its claims are checked, but not what its payload states
    verifiable: bool = True

    @property
    def ok(self) -> bool:
        return (
            self.verifiable and self.hash_ok and not self.problems and all(v.status == "holds" for v in self.verdicts)
        )

    def counts(self) -> dict[str, int]:
        out = {"holds": 0, "refuted": 0, "unproved": 0, "invalid": 0}
        for v in self.verdicts:
            out[v.status] += 1
        return out


def _claim_problem(claim: Claim, tols: Mapping[str, tuple[Fraction, Fraction]]) -> str | None:
    """Why a well-typed claim is still not a valid statement (ties, narrowed tolerances)."""
    targets, sources = set(claim.tie), set(claim.tie.values())
    if targets & sources:
        both = sorted(targets & sources)
        return f"tie {claim.tie} chains or cycles through {both} (a tie target may not be a source)"
    if targets & set(tols):
        return (
            f"tie targets {sorted(targets & set(tols))} are declared tolerances: the tie would drop their uncertainty"
        )
    if claim.rows is not None and targets & set(claim.rows[1]):
        return f"tie targets {sorted(targets & set(claim.rows[1]))} are also row columns"
    if claim.parts == "witness":
        # one part of the declared box: each declared tolerance it sets is one value in it
        if claim.mode != "within" or claim.rows is not None or claim.given or claim.tie:
            return "a witness claim is a 'within' claim at one part (no rows, given or tie)"
        bad = sorted(
            k
            for k, (lo, hi) in tols.items()
            if k in claim.box
            and not (
                float(claim.box[k].lo) == float(claim.box[k].hi) and lo <= Fraction(float(claim.box[k].lo)) <= hi
            )
        )
        if bad:
            return f"a witness claim sets each declared tolerance to one value inside it; not so for {bad}"
    if claim.given:
        from . import model

        if claim.quantity not in model.MODAL_FORMS:
            return f"given enclosures are for the first-mode quantities {sorted(model.MODAL_FORMS)}"
        reads = set(model.MODAL_FORMS[claim.quantity].reads)
        changed = set(claim.box) | set(claim.tie) | set(claim.rows[1] if claim.rows else ())
        if changed - reads:
            # the given enclosures hold over the declared box: the claim may not change
            # what K and omega_r read
            return f"a claim with given enclosures may only set {sorted(reads)}, not {sorted(changed - reads)}"
    return None


def _narrowed(claim: Claim, tols: Mapping[str, tuple[Fraction, Fraction]]) -> list[str]:
    """The declared tolerances a ``within`` claim's box does not cover (exact comparison)."""
    if claim.mode != "within" or claim.parts in ("nominal", "witness"):
        return []
    narrow = [
        k
        for k, (lo, hi) in tols.items()
        if k in claim.box and not (Fraction(float(claim.box[k].lo)) <= lo and hi <= Fraction(float(claim.box[k].hi)))
    ]
    if claim.rows is not None:
        narrow += [k for k in claim.rows[1] if k in tols]
    return sorted(narrow)


def _rows_array(env: Envelope, claim: Claim) -> np.ndarray:
    key, columns = claim.rows
    where = f"{env.where}.payload.{key}"
    arr = env.boxes(key)
    if arr.shape[0] and arr.shape[1] != len(columns):
        raise ResultError(f"{where}: boxes of {arr.shape[1]} columns, claim {claim.index} names {len(columns)}")
    return arr


def payload_boxes(payload: Mapping[str, Any], key: str, where: str) -> np.ndarray:
    """``payload[key]`` as a float array ``(n, d, 2)`` of finite ``[lo, hi]`` boxes (``ResultError`` if not)."""
    raw = payload.get(key)
    if raw is None:
        return np.zeros((0, 0, 2))
    if isinstance(raw, InlineArray):  # read as float64 and checked as below (storage.read_inline)
        return raw.array
    if isinstance(raw, dict) and "side_file" in raw:  # compact result: the caller passes the arrays
        raise ResultError(f"{where}: in the side file {_short(raw['side_file'])}, which was not read")
    if not isinstance(raw, list):
        raise ResultError(f"{where} = {_short(raw)}: must be a list of boxes")
    if not raw:
        return np.zeros((0, 0, 2))
    try:
        arr = np.asarray(raw, dtype=np.float64)
    except (ValueError, TypeError, OverflowError):
        raise ResultError(f"{where}: not a list of boxes of [lo, hi] pairs (numbers)") from None
    if arr.ndim != 3 or arr.shape[2] != 2:
        raise ResultError(f"{where}: boxes of shape {arr.shape[1:]}, expected (variables, 2)")
    if not np.isfinite(arr).all() or (arr[:, :, 0] > arr[:, :, 1]).any():
        raise ResultError(f"{where}: a box with a non-finite or inverted [lo, hi]")
    return arr


def prove_rows(
    func: Any,
    base: Mapping[str, Interval],
    columns: Sequence[str],
    arr: np.ndarray,
    mode: str,
    target: Interval,
    rounds: int = 12,
    max_pieces: int = 1 << 17,
    max_evaluations: float = math.inf,
) -> tuple[np.ndarray, int]:
    """Which rows of ``arr`` (boxes over ``columns``, the rest from ``base``) the claim is
    proved on by batched bisection: ``(mask, evaluations)``; no round is evaluated that
    would take the evaluations beyond ``max_evaluations``.

    All pending pieces of all rows are evaluated in one vectorised call per round; a
    piece is done when its enclosure proves the claim; the others are halved along their
    widest column relative to the row's magnitude (thin columns, e.g. a point, are never
    cut), for at most ``rounds`` rounds and ``max_pieces`` pieces. A row is proved when
    none of its pieces is left. Sound for any split: the pieces cover the row's box."""
    wlo, whi = float(target.lo), float(target.hi)
    n = arr.shape[0]
    lo, hi = arr[:, :, 0].copy(), arr[:, :, 1].copy()
    owner = np.arange(n)
    stuck = np.zeros(n, dtype=bool)
    mag = np.maximum(np.abs(lo), np.abs(hi))
    scale = np.where(mag > 0, mag, 1.0)
    evals = 0
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        for rnd in range(rounds):
            if not owner.size or evals + owner.size > max_evaluations:
                break
            p = dict(base)
            p.update({k: Interval._make(lo[:, j], hi[:, j]) for j, k in enumerate(columns)})
            evals += owner.size
            try:
                enc = func(p)
                ok = np.broadcast_to(_holds(enc.lo, enc.hi, mode, wlo, whi), (owner.size,))
            except _UNDEFINED:
                ok = np.zeros(owner.size, dtype=bool)
            lo, hi, owner = lo[~ok], hi[~ok], owner[~ok]
            if rnd == rounds - 1 or 2 * owner.size > max_pieces:
                break
            rel = (hi - lo) / scale[owner]
            j = np.argmax(rel, axis=1)
            idx = np.arange(owner.size)
            splittable = rel[idx, j] > 0
            stuck[owner[~splittable]] = True  # a point piece not proved: its row stays unproved
            lo, hi, owner, j = lo[splittable], hi[splittable], owner[splittable], j[splittable]
            idx = np.arange(owner.size)
            cut = 0.5 * lo[idx, j] + 0.5 * hi[idx, j]
            lo2, hi2 = lo.copy(), hi.copy()
            hi[idx, j] = cut
            lo2[idx, j] = cut
            lo, hi, owner = np.concatenate([lo, lo2]), np.concatenate([hi, hi2]), np.concatenate([owner, owner])
        pending = stuck.copy()
        pending[owner] = True
    return ~pending, evals


def _verify_rows(
    func: Any,
    claim: Claim,
    base: Mapping[str, Interval],
    arr: np.ndarray,
    max_evaluations: int,
    progress: Callable[[int], None] | None = None,
) -> ClaimVerdict:
    """Every row of ``arr`` (a box of the claim's columns): batch first, then row by row.

    1. the natural enclosure of a chunk of rows, one vectorised call;
    2. the rows it leaves open, in shared batches of the enclosure engine;
    3. what is still open, row by row (:func:`verify_claim`, counterexample search).
    Only the open rows of one chunk are ever expanded into per-row mappings. The claim
    stands for one claim per row: its budget is ``max_evaluations`` per row, every stage
    counted against it (a chunk may use what earlier chunks left).
    ``progress(rows)``: the rows done, after each chunk."""
    from .bounds import bound_many

    wlo, whi = float(claim.target.lo), float(claim.target.hi)
    columns = claim.rows[1]
    n = arr.shape[0]
    wide = [k for k, v in base.items() if k not in columns and float(v.hi) - float(v.lo) > 4 * np.spacing(float(v.hi))]
    wide_box = np.array([[float(base[k].lo), float(base[k].hi)] for k in wide]).reshape(len(wide), 2)
    ext_columns = [*columns, *wide]
    rounds = OUTSIDE_ROUNDS if claim.mode == "outside" else ROW_ROUNDS
    evals, unproved, first_bad = 0, [], None
    chunk = OUTSIDE_CHUNK if claim.mode == "outside" else 8192
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for start in range(0, n, chunk):
            part = arr[start : start + chunk]
            budget = max_evaluations * (start + part.shape[0])  # this chunk's rows and the ones before
            # batched bisection of the rows over their columns and every wide parameter of
            # the shared box (the tolerances), each row cut on its own; then the engine
            ext = np.concatenate([part, np.broadcast_to(wide_box, (part.shape[0], *wide_box.shape))], axis=1)
            ok, k = prove_rows(func, base, ext_columns, ext, claim.mode, claim.target, rounds, 1 << 18, budget - evals)
            evals += k
            open_rows = np.flatnonzero(~ok)
            for s in range(0, open_rows.size, 512):
                rows = open_rows[s : s + 512]
                boxes = []
                for r in rows:
                    b = dict(base)
                    b.update({k: Interval._make(part[r, j, 0], part[r, j, 1]) for j, k in enumerate(columns)})
                    boxes.append(b)
                share = min(len(boxes) * _engine_share(max_evaluations), (budget - evals) // 2)
                try:
                    encs = (
                        bound_many(func, boxes, ratio_goal=1.0, decide=(wlo, whi), samples=16, max_evaluations=share)
                        if claim.mode == "within" and share >= len(boxes)
                        else []
                    )
                except _UNDEFINED:
                    encs = []
                cost = -(-encs[0].evaluations // len(boxes)) if encs else 0  # each row's share, rounded up
                evals += cost * len(boxes)
                for r, b, e in zip(rows, boxes, encs or [None] * len(boxes), strict=True):
                    if e is not None and bool(_holds(float(e.outer.lo), float(e.outer.hi), claim.mode, wlo, whi)):
                        continue
                    room = min(max_evaluations, budget - evals + cost)
                    if room <= cost:
                        unproved.append((start + int(r), f"budget of {max_evaluations} evaluations a box exhausted"))
                        continue
                    status, detail, k = verify_claim(
                        func, b, claim.target, room, mode=claim.mode, tie=claim.tie, engine=e, engine_cost=cost
                    )
                    evals += k - (cost if e is not None else 0)
                    if status == "refuted":
                        first_bad = first_bad or (start + int(r), detail)
                        break
                    if status != "holds":
                        unproved.append((start + int(r), detail))
                if first_bad:
                    break
            if first_bad:
                break
            if progress is not None:
                progress(min(start + chunk, n))
    key = claim.rows[0]
    if first_bad:
        return ClaimVerdict(
            claim.index,
            claim.label,
            claim.quantity,
            "refuted",
            f"box {first_bad[0]} of payload.{key}: {first_bad[1]}",
            evals,
        )
    if unproved:
        r, detail = unproved[0]
        return ClaimVerdict(
            claim.index,
            claim.label,
            claim.quantity,
            "unproved",
            f"{len(unproved)} of {n} boxes of payload.{key} unproved; box {r}: {detail}",
            evals,
        )
    return ClaimVerdict(
        claim.index,
        claim.label,
        claim.quantity,
        "holds",
        f"all {n} boxes of payload.{key} proved ({evals} evaluations)",
        evals,
    )


# ---------------------------------------------------------------------------------
# claims with one target per row (tube cells): batched centred-form proofs
# ---------------------------------------------------------------------------------

CELL_ROUNDS = 24  # rounds of batched bisection per stage of a cells claim
CELL_PIECES = 1 << 16  # pieces evaluated at most per round (then the tasks left stay unproved)
CELL_TASK_PIECES = 512  # pieces of one side of one row in a reduced stage (then left to the next)
CELL_REFUTE = 4  # unproved rows searched for a counterexample (each a short engine run)


def payload_pairs(payload: Mapping[str, Any], path: str, where: str) -> np.ndarray:
    """The ``(n, 2)`` float array of finite ``[lo, hi]`` pairs at ``path`` (dotted keys) of
    ``payload`` (``ResultError`` if it is missing or not such an array)."""
    node: Any = payload
    for key in path.split("."):
        if not isinstance(node, dict) or key not in node:
            raise ResultError(f"{where}: no payload field {path!r}")
        node = node[key]
    if not isinstance(node, list) or not node:
        raise ResultError(f"{where} = {_short(node)}: must be a non-empty list of [lo, hi] pairs")
    try:
        arr = np.asarray(node, dtype=np.float64)
    except (ValueError, TypeError, OverflowError):
        raise ResultError(f"{where}: not a list of [lo, hi] pairs (numbers)") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ResultError(f"{where}: pairs of shape {arr.shape[1:]}, expected (2,)")
    if not np.isfinite(arr).all() or (arr[:, 0] > arr[:, 1]).any():
        raise ResultError(f"{where}: a pair that is non-finite or has lo > hi")
    return arr


def _ad(func: Any, const: Mapping[str, Interval], names: Sequence[str], lo: np.ndarray, hi: np.ndarray) -> Any:
    """Value ``(m,)`` and gradient ``(m, k)`` enclosures of ``func`` over ``m`` pieces
    (NaN, where the function is undefined, becomes the whole line: no information)."""
    from .autodiff import value_and_gradient

    m = lo.shape[0]
    p = dict(const)
    p.update({k: Interval._make(lo[:, j], hi[:, j]) for j, k in enumerate(names)})
    value, grads = value_and_gradient(func, p, names)

    def batch(x: Any) -> tuple[np.ndarray, np.ndarray]:
        if not isinstance(x, Interval):
            x = Interval(np.asarray(x, dtype=np.float64))
        xl, xh = np.broadcast_to(x.lo, (m,)).astype(float), np.broadcast_to(x.hi, (m,)).astype(float)
        bad = np.isnan(xl) | np.isnan(xh)
        return np.where(bad, -np.inf, xl), np.where(bad, np.inf, xh)

    v_lo, v_hi = batch(value)
    g = [batch(grads[k]) for k in names]
    g_lo = np.stack([a for a, _ in g], -1) if names else np.zeros((m, 0))
    g_hi = np.stack([b for _, b in g], -1) if names else np.zeros((m, 0))
    return v_lo, v_hi, g_lo, g_hi


def prove_sides(
    func: Any,
    const: Mapping[str, Interval],
    names: Sequence[str],
    lo: np.ndarray,
    hi: np.ndarray,
    goal_lo: np.ndarray,
    goal_hi: np.ndarray,
    todo: np.ndarray,
    rounds: int = CELL_ROUNDS,
    max_pieces: int = CELL_PIECES,
    task_pieces: int = CELL_TASK_PIECES,
    max_evaluations: float = math.inf,
) -> tuple[np.ndarray, int]:
    """Which sides of which rows are proved: ``todo[r, 0]`` asks ``func >= goal_lo[r]`` and
    ``todo[r, 1]`` asks ``func <= goal_hi[r]`` on the box ``[lo[r], hi[r]]`` of ``names``
    (the rest from ``const``). Returns ``(proved (n, 2), evaluations)``.

    Every side of every row is a task; all pending pieces of all tasks are evaluated in
    one vectorised call per round: value and gradient enclosures ``V``, ``G`` over the
    piece ``X`` (automatic differentiation in interval arithmetic), and ``f`` at a centre
    ``c`` of the piece. A lower bound of ``s f`` (``s = +1`` for the lower side, ``-1``
    for the upper) on ``X`` is the larger of ``s V`` and the mean-value form
    ``s f(c) + sum_j s G_j (X_j - c_j)`` (valid for any ``c`` in the convex ``X``: ``f(x) =
    f(c) + grad f(xi) . (x - c)`` with ``xi`` in ``X``; every operation rounded outward by the
    kernel). The centre is the corner where ``s f`` is least in each coordinate in which it
    is monotone, Baumann's optimal point elsewhere. A piece is done when its bound
    reaches the goal; the others are halved along the coordinate of largest
    ``mag(G_j) wid(X_j)``. A task is proved when none of its pieces is left: the pieces
    always cover the row's box, so that is a proof on the whole box. A task that needs
    more than ``task_pieces`` pieces is given up (not proved). No round is evaluated that
    would take the evaluations (two per piece: the piece and its centre) beyond
    ``max_evaluations``."""
    n, k = lo.shape
    task_row, task_side = np.nonzero(todo)
    sign = np.where(task_side == 0, 1.0, -1.0)
    goal = np.where(task_side == 0, goal_lo[task_row], -goal_hi[task_row])
    plo, phi = lo[task_row].copy(), hi[task_row].copy()
    owner = np.arange(task_row.size)
    failed = np.zeros(task_row.size, dtype=bool)
    evals = 0
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        for _ in range(rounds):
            if not owner.size or owner.size > max_pieces or evals + 2 * owner.size > max_evaluations:
                break
            s = sign[owner][:, None]
            try:
                v_lo, v_hi, g_lo, g_hi = _ad(func, const, names, plo, phi)
                sg_lo, sg_hi = np.where(s > 0, g_lo, -g_hi), np.where(s > 0, g_hi, -g_lo)
                with np.errstate(all="ignore"):
                    c = (sg_hi * plo - sg_lo * phi) / (sg_hi - sg_lo)  # Baumann's centre
                c = np.where(np.isfinite(c), c, 0.5 * plo + 0.5 * phi)
                c = np.clip(np.where(sg_lo >= 0, plo, np.where(sg_hi <= 0, phi, c)), plo, phi)
                pc = dict(const)
                pc.update({name: Interval._make(c[:, j], c[:, j]) for j, name in enumerate(names)})
                fc = func(pc)
                fc_lo = np.broadcast_to(fc.lo, (owner.size,))
                fc_hi = np.broadcast_to(fc.hi, (owner.size,))
            except _UNDEFINED:
                break  # no enclosure for some piece: what is left stays unproved
            evals += 2 * owner.size
            s1 = s[:, 0]
            nat = np.where(s1 > 0, v_lo, -v_hi)
            sfc = Interval._make(np.where(s1 > 0, fc_lo, -fc_hi), np.where(s1 > 0, fc_hi, -fc_lo))
            if k:
                terms = Interval._make(sg_lo, sg_hi) * (Interval._make(plo, phi) - c)
                mv = (sfc + np.sum(terms, axis=1)).lo
                bound = np.fmax(nat, np.where(np.isnan(mv), -np.inf, mv))
            else:
                bound = np.fmax(nat, sfc.lo)
            left = ~(bound >= goal[owner])
            plo, phi, owner = plo[left], phi[left], owner[left]
            sg_lo, sg_hi = sg_lo[left], sg_hi[left]
            if not owner.size or not k:
                break
            # monotonicity: where s f is non-decreasing in x_j over the piece (its gradient
            # enclosure, valid on every segment inside the box, is >= 0) the least value of
            # s f on the piece lies on the face x_j = lo_j (and on x_j = hi_j where it is
            # non-increasing): the piece is replaced by that face, evaluated next round
            up = (sg_lo >= 0) & (phi > plo)
            down = (sg_hi <= 0) & (phi > plo) & ~up
            face = (up | down).any(axis=1)
            phi = np.where(up, plo, phi)
            plo = np.where(down, phi, plo)
            mag = np.maximum(np.abs(sg_lo), np.abs(sg_hi))
            smear = np.where(phi > plo, np.where(np.isfinite(mag), mag, 1e300) * (phi - plo), -1.0)
            j = np.argmax(smear, axis=1)
            idx = np.arange(owner.size)
            can = (smear[idx, j] > 0) & ~face  # a face is evaluated before it is cut
            stuck = ~can & ~face
            failed[owner[stuck]] = True  # a point piece not proved: its task stays unproved
            keep_lo, keep_hi, keep_owner = plo[face], phi[face], owner[face]
            plo, phi, owner, j = plo[can], phi[can], owner[can], j[can]
            idx = np.arange(owner.size)
            cut = np.clip(0.5 * plo[idx, j] + 0.5 * phi[idx, j], plo[idx, j], phi[idx, j])
            lo2, hi2 = plo.copy(), phi.copy()
            phi[idx, j] = cut
            lo2[idx, j] = cut
            plo = np.concatenate([keep_lo, plo, lo2])
            phi = np.concatenate([keep_hi, phi, hi2])
            owner = np.concatenate([keep_owner, owner, owner])
            # a task that needs more than task_pieces pieces is left to the next stage
            crowded = np.bincount(owner, minlength=task_row.size) > task_pieces
            if crowded.any():
                failed |= crowded
                alive = ~crowded[owner]
                plo, phi, owner = plo[alive], phi[alive], owner[alive]
    proved = np.zeros((n, 2), dtype=bool)
    open_tasks = np.zeros(task_row.size, dtype=bool)
    open_tasks[owner] = True
    open_tasks |= failed
    proved[task_row[~open_tasks], task_side[~open_tasks]] = True
    return proved, evals


def _wide(box: Mapping[str, Interval]) -> list[str]:
    """The entries of ``box`` wider than an exact decimal's enclosure (variables)."""
    return [
        k for k, v in box.items() if float(v.hi) - float(v.lo) > 4 * np.spacing(max(abs(float(v.lo)), abs(float(v.hi))))
    ]


def _reduced_forms(claim: Claim) -> list[tuple[str, Any, str]]:
    """``(label, function of (g, wr, parameters), name of g's enclosure)`` for each reduction
    the claim's ``given`` enclosures allow: ``K`` itself, ``K = g/wr`` with ``g = K wr``,
    ``K = g/wr^2`` with ``g = K wr^2`` (the tubes' reduced boxes, robustpiezo.dynamics)."""
    from . import model, numeric

    if claim.quantity not in model.MODAL_FORMS or "omega_r" not in claim.given:
        return []
    form = model.MODAL_FORMS[claim.quantity].func
    out = []
    for power, name in ((0, "K"), (1, "K_omega_r"), (2, "K_omega_r2")):
        if name not in claim.given:
            continue

        def f(q: Mapping[str, Any], power: int = power) -> Any:
            v = form(q["g"] / q["wr"] ** power if power else q["g"], q["wr"], q)
            return numeric.abs(v) if claim.abs else v

        out.append((f"({name}, omega_r)", f, name))
    return out


def _verify_cells(
    func: Any, claim: Claim, base: Mapping[str, Interval], env: Envelope, max_evaluations: int = 4096
) -> ClaimVerdict:
    """A claim with one target per row (``rows.within``: a tube's cells, each with its own
    outer bound): each side of each row proved by :func:`prove_sides`, first on the
    reduced boxes the ``given`` enclosures allow (the first mode through ``(K, wr)``; sound
    because every point's ``(K(p), wr(p))`` lies in them, which the ``given`` claims
    prove), then on the full box; rows left are searched for a counterexample. The
    budget is ``max_evaluations`` per row, every stage counted against it."""
    from . import model

    key, columns = claim.rows
    where = f"{env.where}.claims[{claim.index}]"
    cells = payload_pairs(env.payload, key, f"{where}: payload.{key}")
    targets = payload_pairs(env.payload, claim.row_targets, f"{where}: payload.{claim.row_targets}")

    def verdict(status: str, detail: str, evals: int = 0) -> ClaimVerdict:
        return ClaimVerdict(claim.index, claim.label, claim.quantity, status, detail, evals)

    if len(columns) != 1 or cells.shape != targets.shape or claim.mode != "within":
        return verdict("invalid", f"rows of {len(columns)} columns, {cells.shape[0]} cells, {targets.shape[0]} targets")
    wlo, whi = float(claim.target.lo), float(claim.target.hi)
    if (targets[:, 0] < wlo).any() or (targets[:, 1] > whi).any():
        return verdict(
            "invalid", f"a row's target in payload.{claim.row_targets} leaves the claim's [{wlo!r}, {whi!r}]"
        )
    n = cells.shape[0]
    budget = max_evaluations * n
    todo = np.ones((n, 2), dtype=bool)
    evals = 0
    stages = []
    for label, f, g in _reduced_forms(claim):
        reads = model.MODAL_FORMS[claim.quantity].reads
        const = {k: v for k, v in base.items() if k in reads and k not in columns}
        const.update({"g": claim.given[g], "wr": claim.given["omega_r"]})
        stages.append((label, f, const, CELL_TASK_PIECES))
    # each reduction is tight on other cells (K late in a step response, K wr^2 at its
    # start): a cheap pass through all of them first (few pieces a side), then the full
    # limit, then the full box without a per-task limit (what it leaves is unproved)
    stages = [(*stage[:3], CELL_TASK_PIECES // 16) for stage in stages] + stages
    stages.append(("the full box", func, {k: v for k, v in base.items() if k not in columns}, CELL_PIECES))
    for _label, f, const, task_pieces in stages:
        if not todo.any():
            break
        names = [k for k in _wide(const) if k not in columns] + list(columns)
        rows = np.flatnonzero(todo.any(axis=1))
        lo = np.empty((rows.size, len(names)))
        hi = np.empty((rows.size, len(names)))
        for j, k in enumerate(names):
            if k in columns:
                lo[:, j], hi[:, j] = cells[rows, 0], cells[rows, 1]
            else:
                lo[:, j], hi[:, j] = float(const[k].lo), float(const[k].hi)
        fixed = {k: v for k, v in const.items() if k not in names}
        proved, e = prove_sides(
            f,
            fixed,
            names,
            lo,
            hi,
            targets[rows, 0],
            targets[rows, 1],
            todo[rows],
            task_pieces=task_pieces,
            max_evaluations=budget - evals,
        )
        evals += e
        todo[rows] &= ~proved
    open_rows = np.flatnonzero(todo.any(axis=1))
    if not open_rows.size:
        return verdict("holds", f"all {n} cells of payload.{key} proved ({evals} evaluations)", evals)
    for r in open_rows[:CELL_REFUTE]:
        room = min(max_evaluations, budget - evals)
        if room < 3:
            break
        box = dict(base)
        box[columns[0]] = Interval._make(np.float64(cells[r, 0]), np.float64(cells[r, 1]))
        detail, e = _refute_row(func, box, targets[r], claim.tie, room)
        evals += e
        if detail:
            return verdict("refuted", f"cell {r} of payload.{key}: {detail}", evals)
    r = int(open_rows[0])
    exhausted = f", the budget of {max_evaluations} evaluations a cell used up" if evals >= budget - 2 else ""
    return verdict(
        "unproved",
        f"{open_rows.size} of {n} cells of payload.{key} unproved within {CELL_ROUNDS} rounds{exhausted}"
        f" (first: cell {r}, target [{float(targets[r, 0])!r}, {float(targets[r, 1])!r}]; {evals} evaluations)",
        evals,
    )


def _refute_row(
    func: Any, box: Mapping[str, Interval], target: np.ndarray, tie: Mapping[str, str], max_evaluations: int
) -> tuple[str, int]:
    """A counterexample to ``func in target`` on ``box`` found by a short engine run (its
    extreme points, probed by :func:`probe_point`), or ``""``; and the evaluations spent
    (at most ``max_evaluations``, >= 3)."""
    from .bounds import bound_many

    within = Interval._make(np.float64(target[0]), np.float64(target[1]))
    try:
        enc = bound_many(
            func,
            [box],
            ratio_goal=1.0,
            max_iter=30,
            decide=(float(target[0]), float(target[1])),
            samples=16,
            max_evaluations=max_evaluations - 2,
        )[0]
    except _UNDEFINED:
        return "", max_evaluations - 2
    spent = enc.evaluations
    for point in (enc.argmin, enc.argmax):
        if point:
            spent += 1
            probe = probe_point(func, box, point, "within", within, tie)
            if probe.status == "refuted":
                return probe.detail, spent
    return "", spent


def _check_given(claims: Sequence[Claim], verdicts: list[ClaimVerdict]) -> None:
    """A claim that uses ``given`` enclosures holds only if each is a holding claim of the
    result over the declared box (same quantity and bounds, no box, tie, abs, args or rows)."""
    held = {
        (c.quantity, float(c.target.lo), float(c.target.hi))
        for c, v in zip(claims, verdicts, strict=True)
        if v.status == "holds"
        and c.mode == "within"
        and not (c.box or c.tie or c.abs or c.args or c.rows or c.given or c.parts)
    }
    for i, (c, v) in enumerate(zip(claims, verdicts, strict=True)):
        if v.status != "holds" or not c.given:
            continue
        missing = [k for k, iv in c.given.items() if (k, float(iv.lo), float(iv.hi)) not in held]
        if missing:
            verdicts[i] = ClaimVerdict(
                c.index,
                c.label,
                c.quantity,
                "unproved",
                f"{v.detail}, but the given enclosure(s) of {missing} are not proved claims of this result",
                v.evaluations,
            )


def verify(
    result: Mapping[str, Any],
    *,
    max_evaluations: int = 4096,
    where: str = "result",
    arrays: Mapping[str, np.ndarray] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> VerifyReport:
    """Check the content hash, the coverage of the payload and every claim (module docstring);
    a format-1 result: :func:`verify_format1`.

    ``arrays``: the payload's box arrays kept in a side file (compact paving results,
    :func:`robustpiezo.paving.storage.read_side_file`), by payload field.
    ``progress(done, total)``: the work proved so far, in boxes (each row of a rows claim
    counts one, any other claim one), after each chunk of rows and each claim."""
    data = dict(result)
    if isinstance(data.get("format_version"), int) and data.get("format_version") in LEGACY_VERSIONS:
        return verify_format1(data, max_evaluations=max_evaluations, where=where)
    env = parse_envelope(data, where)
    env.arrays.update(arrays or {})  # side-file arrays: read and checked by the caller
    for claim in env.claims:  # the payload arrays a claim names, checked before any work
        if claim.row_targets is not None:
            for path in (claim.rows[0], claim.row_targets):
                payload_pairs(env.payload, path, f"{where}.claims[{claim.index}]: payload.{path}")
    report = VerifyReport(hash_ok=data["sha256"] == content_hash(data))
    try:
        coverage = KINDS[data["kind"]].derive(env)
    except ResultError as exc:
        msg = str(exc)
        raise ResultError(msg if msg.startswith(where) else f"{where}: {msg}") from None
    except (KeyError, IndexError, TypeError, ValueError, ArithmeticError) as exc:
        # a well-typed envelope whose payload contradicts itself: rejected, not a crash
        coverage = Coverage(problems=[f"the payload cannot be checked: {type(exc).__name__}: {exc}"])
    for k, v in data.get("box", {}).items():
        if k in env.tolerances:
            iv = decode_interval(v, f"{where}.box.{k}")
            lo, hi = env.tolerances[k]
            if not (Fraction(float(iv.lo)) <= lo and hi <= Fraction(float(iv.hi))):
                coverage.problems.append(f"box.{k} is narrower than the declared tolerance of {k}")
    if not KINDS[data["kind"]].shared_box and data.get("box"):  # derived kinds build every box
        coverage.problems.append(f"box = {_short(data['box'])}: a {data['kind']} result has no shared box")
    coverage.problems += _attained_outside(env.payload, KINDS[data["kind"]].is_array_field)
    stored = {_dumps(c.raw) for c in env.claims}
    for c in coverage.required:
        if _dumps(c) not in stored:
            coverage.problems.append(f"no claim covers: {c.get('label') or c['quantity']} (the payload states it)")
    report.problems = coverage.problems
    report.informative = coverage.informative
    tols = ", ".join(f"{k} in [{encode_exact(lo)}, {encode_exact(hi)}]" for k, (lo, hi) in env.tolerances.items())
    report.statement = [*coverage.statement, f"under the declared tolerances (SI): {tols or 'none'}"]
    funcs: dict[str, Any] = {}
    prepared = [_prepare(claim, env, funcs) for claim in env.claims]
    direct = _witness_enclosures(env.claims, prepared)
    engines = _engine_batches(env.claims, prepared, max_evaluations, skip=set(direct))
    # A claim is a function of its stored form and of the envelope only, so claims that
    # differ in their label alone get one proof (a file repeating one costly claim a
    # thousand times must not cost a thousand proofs).
    proved: dict[str, ClaimVerdict] = {}
    weights = [
        1 if progress is None else _weight(env, claim, prep) for claim, prep in zip(env.claims, prepared, strict=True)
    ]
    total, done = sum(weights), 0
    for claim, prep, weight in zip(env.claims, prepared, weights, strict=True):
        if progress is not None:
            progress(done, total)
        done += weight
        if isinstance(prep, ClaimVerdict):
            report.verdicts.append(prep)
            continue
        same = _dumps({k: v for k, v in claim.raw.items() if k != "label"})
        if same in proved:
            first = proved[same]
            detail = f"the statement of claim #{first.index} (proved once): {first.detail}"
            report.verdicts.append(dataclasses.replace(first, index=claim.index, label=claim.label, detail=detail))
            continue
        func, box = prep
        if claim.index in direct:
            # the kernel's enclosure over the witness claim's (point) box lies in its
            # target: a proof for every point of that box (one evaluation)
            enc = direct[claim.index]
            detail = f"proved at the witness point: the kernel's enclosure {enc} lies in the target (1 evaluation)"
            verdict = ClaimVerdict(claim.index, claim.label, claim.quantity, "holds", detail, 1)
        elif claim.row_targets is not None:
            verdict = _verify_cells(func, claim, box, env, max_evaluations)
        elif claim.rows is not None:
            rows_done = None if progress is None else (lambda n, d=done - weight: progress(d + n, total))
            verdict = _verify_rows(func, claim, box, _rows_array(env, claim), max_evaluations, rows_done)
        else:
            engine, cost = engines.get(claim.index, (None, 0))
            status, detail, n = verify_claim(
                func,
                box,
                claim.target,
                max_evaluations,
                mode=claim.mode,
                tie=claim.tie,
                engine=engine,
                engine_cost=cost,
            )
            verdict = ClaimVerdict(claim.index, claim.label, claim.quantity, status, detail, n)
        proved[same] = verdict
        report.verdicts.append(verdict)
    if progress is not None:
        progress(done, total)
    _check_given(env.claims, report.verdicts)
    return report


def _weight(env: Envelope, claim: Claim, prep: Any) -> int:
    """The work of a claim for ``verify``'s progress: its rows (a rows claim), else 1."""
    if isinstance(prep, ClaimVerdict) or claim.rows is None or claim.row_targets is not None:
        return 1
    try:
        return max(1, int(env.boxes(claim.rows[0]).shape[0]))
    except ResultError:
        return 1  # reported by the proof itself


def _number_pair(v: Any) -> tuple[float, float] | None:
    """``(lo, hi)`` of a stored ``[lo, hi]`` of plain numbers (or infinities), else None."""
    if not (isinstance(v, list) and len(v) == 2):
        return None
    ok = all((isinstance(x, (int, float)) and not isinstance(x, bool)) or x in ("inf", "-inf", "+inf") for x in v)
    if not ok:
        return None
    lo, hi = float(v[0]), float(v[1])
    return (lo, hi) if lo <= hi else None


def _attained_outside(payload: Mapping[str, Any], is_array: Callable[[str], bool]) -> list[str]:
    """Every ``{"outer": [lo, hi], "inner": [lo, hi]}`` of the payload (box arrays skipped)
    whose attained (inner) range is not inside its guaranteed (outer) one: values the
    model takes lie in the proved enclosure, so such a payload contradicts its own claim
    (the inner ranges are informative, but never inconsistent with what is proved)."""
    out = []
    stack: list[tuple[Any, str]] = [(payload, "payload")]
    while stack:
        node, path = stack.pop()
        if isinstance(node, dict):
            outer, inner = _number_pair(node.get("outer")), _number_pair(node.get("inner"))
            if outer and inner and not outer[0] <= inner[0] <= inner[1] <= outer[1]:
                out.append(f"{path}: the attained range {list(inner)} is not inside the guaranteed {list(outer)}")
            stack.extend((v, f"{path}.{k}") for k, v in node.items() if not is_array(f"{path}.{k}"))
        elif isinstance(node, list):
            stack.extend((v, f"{path}[{i}]") for i, v in enumerate(node) if isinstance(v, (dict, list)))
    return sorted(out)


_FORMAT1_CLAIM_KEYS = {"label", "quantity", "box", "within", "abs", "tie"}


def verify_format1(result: Mapping[str, Any], *, max_evaluations: int = 4096, where: str = "result") -> VerifyReport:
    """A format-1 result: its claims re-proved as format 1 stated them, the result NOT VERIFIABLE.

    Format 1 claims are ``{"quantity", "box", "within"}`` (optionally ``label``, ``abs``,
    ``tie``) over the registry's nominal values, updated by ``parameters``, the shared
    ``box`` and the claim's ``box``; the declared ``tolerances`` were not applied to a
    claim, only required to be covered by its box (a narrower box is invalid). That is
    re-proved exactly as in format 2 (a ``refuted`` claim is a counterexample, exit 1).
    What format 1 does not record is what its payload needs (no spec record, sampled
    tube cells, no per-kind coverage): so the result as a whole is never VERIFIED, and a
    file whose claims all hold is NOT VERIFIABLE (``robustpiezo verify`` exit 3)."""
    data = dict(result)
    check_envelope(data, where)
    report = VerifyReport(hash_ok=data["sha256"] == content_hash(data), verifiable=False)
    _check_names(data["parameters"], f"{where}.parameters")
    _check_names(data["tolerances"], f"{where}.tolerances")
    _check_names(data.get("box", {}), f"{where}.box")
    params = {k: exact_value(v, f"{where}.parameters.{k}") for k, v in data["parameters"].items()}
    tols = {k: _exact_pair(v, f"{where}.tolerances.{k}") for k, v in data["tolerances"].items()}
    base = base_box(params, {})
    for k, v in data.get("box", {}).items():
        base[k] = decode_interval(v, f"{where}.box.{k}")
    claims = []
    for i, c in enumerate(data.get("claims", [])):
        w = f"{where}.claims[{i}]"
        if isinstance(c, dict) and "within" not in c:
            raise ResultError(f"{w}: a format_version 1 claim needs 'quantity' and 'within'")
        bad = sorted(set(c) - _FORMAT1_CLAIM_KEYS) if isinstance(c, dict) else []
        if bad:
            raise ResultError(f"{w}: unknown key(s) {bad} in a format_version 1 claim")
        claims.append(_parse_claim(c, i, w, {}))
    funcs: dict[str, Any] = {}
    for claim in claims:
        box = {**base, **claim.box}
        narrow = sorted(
            k
            for k, (lo, hi) in tols.items()
            if k in claim.tie or not (Fraction(float(box[k].lo)) <= lo and hi <= Fraction(float(box[k].hi)))
        )
        if narrow:
            report.verdicts.append(
                ClaimVerdict(
                    claim.index,
                    claim.label,
                    claim.quantity,
                    "invalid",
                    f"box narrower than the declared tolerances for {narrow}",
                )
            )
            continue
        env = Envelope(where, data, params, {}, base, claims)
        prep = _prepare(claim, env, funcs)
        if isinstance(prep, ClaimVerdict):
            report.verdicts.append(prep)
            continue
        func, cbox = prep
        status, detail, n = verify_claim(func, cbox, claim.target, max_evaluations, mode="within", tie=claim.tie)
        report.verdicts.append(ClaimVerdict(claim.index, claim.label, claim.quantity, status, detail, n))
    tolerances = ", ".join(f"{k} in [{encode_exact(lo)}, {encode_exact(hi)}]" for k, (lo, hi) in tols.items())
    report.statement = [
        f"format_version 1 ({data['kind']}): each claim as written, over the nominal values updated by"
        " parameters, the shared box and its own box",
        f"declared tolerances (SI, each required inside every claim's box): {tolerances or 'none'}",
    ]
    report.informative = [
        "the payload: format 1 does not record what it needs (write the result again with this version to verify it)"
    ]
    return report


def _prepare(claim: Claim, env: Envelope, funcs: dict[str, Any]) -> ClaimVerdict | tuple[Any, dict[str, Interval]]:
    """``(function, box)`` of a claim, or its verdict when it cannot be checked at all."""
    problem = _claim_problem(claim, env.tolerances)
    if problem:
        return ClaimVerdict(claim.index, claim.label, claim.quantity, "invalid", problem)
    key = _dumps([claim.quantity, claim.args, claim.abs, claim.tie])
    if key not in funcs:
        try:
            funcs[key] = claim_function(claim.quantity, claim.abs, claim.tie, claim.args)
        except KeyError as exc:
            funcs[key] = exc
        except (ValueError, TypeError) as exc:
            raise ResultError(f"{env.where}.claims[{claim.index}]: {exc}") from None
    func = funcs[key]
    if isinstance(func, KeyError):
        return ClaimVerdict(claim.index, claim.label, claim.quantity, "unproved", str(func.args[0]))
    box = dict(env.base_box)
    box.update(claim.box)
    for target in claim.tie:
        box.pop(target, None)  # not a variable of its own: set from its source at every point
    return func, box


def _witness_enclosures(claims: list[Claim], prepared: list[Any]) -> dict[int, Interval]:
    """The witness claims (``parts = "witness"``: a ``within`` claim at one part, no rows or
    ties) that one interval evaluation over their box proves: claim index -> the kernel's
    enclosure, each inside its claim's target. The boxes of claims of one function and
    parameter names are evaluated together (one call on arrays: a batch of the sine
    tubes' cells costs one evaluation, not one engine run each). Sound: an enclosure of
    the function over the claim's whole box inside the target proves the claim for every
    point of that box; a claim it does not prove (the enclosure reaches beyond the
    target, or the function refuses the batch) takes the usual path (engine, probes,
    bisection), so no claim is decided otherwise than before when this fails."""
    groups: dict[tuple[Any, ...], tuple[Any, list[tuple[Claim, dict[str, Interval]]]]] = {}
    for claim, prep in zip(claims, prepared, strict=True):
        if isinstance(prep, ClaimVerdict) or claim.parts != "witness" or claim.mode != "within":
            continue
        if claim.rows is not None or claim.tie:
            continue  # (an invalid witness claim: _prepare has its verdict already)
        func, box = prep
        groups.setdefault((id(func), tuple(sorted(box))), (func, []))[1].append((claim, box))
    out: dict[int, Interval] = {}
    for (_, names), (func, members) in groups.items():
        stacked = {
            k: Interval(np.array([float(b[k].lo) for _, b in members]), np.array([float(b[k].hi) for _, b in members]))
            for k in names
        }
        try:
            with np.errstate(all="ignore"):
                v = func(stacked)
        except _UNDEFINED:
            continue
        if not isinstance(v, Interval):
            continue
        lo, hi = np.broadcast_to(v.lo, (len(members),)), np.broadcast_to(v.hi, (len(members),))
        for j, (claim, _) in enumerate(members):
            a, b = float(lo[j]), float(hi[j])
            # NaN ends (an undefined value) compare false: such a claim takes the usual path
            if float(claim.target.lo) <= a and b <= float(claim.target.hi):
                out[claim.index] = Interval(a, b)
    return out


def _engine_batches(
    claims: list[Claim], prepared: list[Any], max_evaluations: int, skip: set[int] = frozenset()
) -> dict[int, tuple[Any, int]]:
    """The enclosure engine on the single-box ``within`` claims, in shared batches (one per
    function, target and parameter names, e.g. the horizon's slabs): claim index ->
    (enclosure, the claim's share of the batch's evaluations, rounded up). A batch of
    ``m`` claims may take ``m`` times one claim's engine share of ``max_evaluations``.
    ``skip``: claims proved already (:func:`_witness_enclosures`)."""
    from .bounds import bound_many

    groups: dict[tuple[Any, ...], tuple[Any, list[tuple[int, dict[str, Interval]]]]] = {}
    for claim, prep in zip(claims, prepared, strict=True):
        if isinstance(prep, ClaimVerdict) or claim.rows is not None or claim.mode != "within":
            continue
        if claim.index in skip:
            continue
        func, box = prep
        key = (id(func), float(claim.target.lo), float(claim.target.hi), tuple(sorted(box)))
        groups.setdefault(key, (func, []))[1].append((claim.index, box))
    out: dict[int, Any] = {}
    for (_, wlo, whi, _), (func, members) in groups.items():
        m = len(members)
        try:
            encs = bound_many(
                func,
                [b for _, b in members],
                ratio_goal=1.0,
                decide=(wlo, whi),
                samples=32,
                max_evaluations=m * _engine_share(max_evaluations),
            )
        except _UNDEFINED:
            continue  # each claim then runs the engine on its own (and reports why it fails)
        cost = -(-encs[0].evaluations // m)
        out.update({i: (e, cost) for (i, _), e in zip(members, encs, strict=True)})
    return out


# ---------------------------------------------------------------------------------
# kinds: what a payload asserts
# ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Kind:
    """A result kind: ``derive(env) -> Coverage`` and the payload's box-array fields."""

    module: str
    function: str
    arrays: tuple[str, ...] = ()
    #: whether the envelope's shared ``box`` may hold values (else the claims build every box)
    shared_box: bool = False

    def derive(self, env: Envelope) -> Coverage:
        return getattr(importlib.import_module(self.module), self.function)(env)

    def is_array_field(self, where: str) -> bool:
        key = where.rsplit(".", 1)[-1]
        return key in self.arrays or any(a.endswith("_") and key.startswith(a) for a in self.arrays)


def enclosure_coverage(env: Envelope) -> Coverage:
    """Kind ``"enclosure"``: the claims are the whole statement; every claim must cover
    the declared tolerances (a narrower one is invalid unless about nominal parts); a
    payload, if any, holds only the rows (and row targets) of its claims: a field no
    claim reads is refused, as is a result with no claim (another kind's result relabelled
    ``"enclosure"``, its claims dropped, would otherwise verify with its payload unread)."""
    cov = Coverage()
    if not env.claims:
        cov.problems.append("an enclosure result with no claim states nothing that can be verified")
    read = {c.rows[0] for c in env.claims if c.rows} | {
        c.row_targets.split(".")[0] for c in env.claims if c.row_targets
    }
    for key in sorted(set(env.payload) - read):
        cov.problems.append(f"payload.{key}: no claim reads it (an enclosure result's statement is its claims)")
    for claim in env.claims:
        narrow = _narrowed(claim, env.tolerances)
        if narrow:
            cov.problems.append(
                f"claim {claim.index}: box narrower than the declared tolerances for {narrow}"
                " (it would not cover the declared uncertainty; mark a claim about nominal parts parts = 'nominal')"
            )
        if claim.parts == "witness":
            # existential: the reader must not take it for a statement about every part
            cov.statement.append(
                f"claim {claim.index} ({claim.label}) is about one part of the declared box (a witness), not every part"
            )
    return cov


KINDS: dict[str, _Kind] = {
    "enclosure": _Kind("robustpiezo.results", "enclosure_coverage", shared_box=True),
    "dynamics": _Kind("robustpiezo.dynamics", "dynamics_coverage", ("cells", "outer", "inner"), shared_box=True),
    "observer_error_calibrated": _Kind("robustpiezo.calibration", "calibrated_coverage", shared_box=True),
    "paving": _Kind(
        "robustpiezo.design",
        "paving_coverage",
        ("inside", "boundary", "outside", "nominal_inside", "nominal_boundary", "inside_margin", "outside_proof_"),
    ),
    "observer_error": _Kind("robustpiezo.observer_error", "observer_coverage"),
    "tolerance_front": _Kind("robustpiezo.tolerances", "front_coverage"),
}


# ---------------------------------------------------------------------------------
# command line: robustpiezo verify RESULT.json
# ---------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``robustpiezo verify``."""
    parser.add_argument("result", help="a JSON result written by robustpiezo")
    parser.add_argument(
        "--max-evaluations",
        type=int,
        default=4096,
        help="boxes and points evaluated per claim, every stage counted (per row of a claim over payload rows;"
        " default 4096); a claim not decided within it is UNPROVED",
    )
    parser.add_argument(
        "--max-bytes", type=int, default=MAX_BYTES, help=f"largest result file read (default {MAX_BYTES} bytes)"
    )
    parser.add_argument("--all", action="store_true", help="print every claim (default: only those that fail)")
    parser.add_argument(
        "--progress",
        action="store_true",
        help="progress lines on stderr (boxes proved, time left; default: when stderr is a terminal)",
    )


def _side_file(data: Mapping[str, Any], args: argparse.Namespace) -> Any:
    """The side file of a compact paving result, next to the JSON (None when it has none)."""
    from .paving.storage import has_side_file, read_side_file

    return read_side_file(data, args.result, args.max_bytes) if has_side_file(data) else None


def run(args: argparse.Namespace) -> int:
    """``robustpiezo verify RESULT.json``: hash, coverage, then every claim re-evaluated."""
    if args.max_evaluations <= 0:
        raise ResultError(f"--max-evaluations = {args.max_evaluations}: must be > 0")
    if args.max_bytes <= 0:  # (every file would be "larger than" it: a misleading refusal)
        raise ResultError(f"--max-bytes = {args.max_bytes} bytes: must be > 0")
    from .progress import counter, wanted

    # a paving's inline box arrays read as float64, piece by piece (not as the whole text and lists)
    data = load_result(args.result, check_hash=False, max_bytes=args.max_bytes, streamed=True)
    side = _side_file(data, args)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = verify(
            data,
            max_evaluations=args.max_evaluations,
            where=str(args.result),
            arrays=None if side is None else side.arrays,
            progress=counter("verify", "boxes") if wanted(getattr(args, "progress", False)) else None,
        )
    print(f"{args.result}: {data['kind']} result, robustpiezo {data['robustpiezo_version']}")
    # the model's warnings (e.g. a drive field beyond the coercive field) hold for the
    # claims' boxes: reported once each, not once per evaluation
    seen: dict[str, int] = {}
    for w in caught:
        key = f"{w.category.__name__}: {str(w.message).split(' (')[0]}"
        seen[key] = seen.get(key, 0) + 1
    for key, n in seen.items():
        print(f"  note: {key} ({n} times while re-evaluating)")
    if report.hash_ok:
        print("  content hash: ok")
    else:
        print("  content hash: MISMATCH (the file was modified after it was written): REJECTED")
    if side is not None:
        if side.mismatched:
            report.hash_ok = False
            print(
                f"  side file {side.path}: sha256 MISMATCH for {', '.join(side.mismatched)} "
                "(the side file was modified after it was written): REJECTED"
            )
        else:
            print(f"  side file {side.path}: {len(side.arrays)} arrays, sha256 ok")
    for line in report.statement:
        print(f"  statement: {line}")
    for p in report.problems:
        print(f"  payload not covered: {p}: REJECTED")
    for v in report.verdicts:
        if args.all or v.status != "holds":
            print(f"  claim {v.index} [{v.quantity}] {v.label}: {v.status.upper()} ({v.detail})")
    c = report.counts()
    print(
        f"  {len(report.verdicts)} claims: {c['holds']} hold, {c['refuted']} refuted, {c['unproved']} unproved"
        + (f", {c['invalid']} invalid" if c["invalid"] else "")
    )
    for note in report.informative:
        print(f"  informative, not re-proved: {note}")
    c_bad = c["refuted"] + c["invalid"]
    if not report.verifiable and report.hash_ok and not c_bad:
        done = f"{c['holds']} of {len(report.verdicts)} claims re-proved from scratch"
        if c["unproved"]:
            done += (
                f", {c['unproved']} neither proved nor refuted within {args.max_evaluations} evaluations a claim"
                " (--max-evaluations)"
            )
        print(
            f"  NOT VERIFIABLE (format_version {data['format_version']}: {done}; this format"
            " does not record what its payload needs, so the payload is not checked; write the result again"
            " to verify it)"
        )
        return EXIT_NOT_VERIFIABLE
    print("  VERIFIED" if report.ok else "  NOT VERIFIED")
    return 0 if report.ok else 1
