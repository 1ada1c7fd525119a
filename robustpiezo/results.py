"""Results that can be re-checked: the JSON result envelope, atomic writing, ``verify``.

Every JSON result robustpiezo writes is one *envelope* (a JSON object)::

    {
      "format": "robustpiezo-result",     # fixed marker
      "format_version": 1,
      "kind": "paving",                   # "paving" | "observer_error" | "enclosure" | ...
      "robustpiezo_version": "0.1.0",
      "created": "2025-01-01T12:00:00Z",  # UTC, informative
      "parameters": {"L": "20e-3", ...},  # the nominal values used (SI; decimal strings or numbers)
      "tolerances": {"Rp": [3.496e11, 5.244e11], ...},   # the uncertainty box [lo, hi] (SI)
      "resolution": {"hs": 1e-6} | null,  # eps per design variable, or other resolution data
      "box": {"u": [100, 100], ...},      # values shared by every claim ([lo, hi], SI)
      "claims": [                         # what the result asserts, re-checkable from scratch
        {"label": "inside box 17, y >= 1e-4 m",
         "quantity": "y",                 # a name of robustpiezo.model.QUANTITIES
         "box": {"hs": [5e-5, 5.2e-5]},   # overrides/extends the shared box
         "within": [1e-4, "inf"]}         # claim: quantity(box) lies in [lo, hi]
      ],
      "payload": {...},                   # anything else the producer wants to keep
      "sha256": "..."                     # content hash, see below
    }

Numbers are JSON numbers (Python's ``repr`` of a float, which round-trips exactly);
infinities are the strings ``"inf"``/``"-inf"``; NaN is refused. Interval values are
``[lo, hi]`` pairs (a single number means ``[x, x]``; a decimal string is enclosed
exactly). ``sha256`` is the SHA-256 of the *canonical JSON* of the envelope without the
``sha256`` field: ``json.dumps(obj, sort_keys=True, separators=(",", ":"),
ensure_ascii=True, allow_nan=False)`` encoded as UTF-8.

A claim ``{"quantity": q, "box": B, "within": [lo, hi]}`` asserts that for every point of
the box (shared box updated by ``B``), ``QUANTITIES[q]`` lies in ``[lo, hi]``. This one
form covers an inside box of a paving (each constraint of each inside box, over the
design box times the uncertainty box), an enclosure of an observer-error result
(``yhat_error`` over the analysed box) and any bound.

:func:`verify` re-evaluates every claim from scratch with the interval kernel
(independently of the engine that produced it): the quantity is enclosed on the box,
and the box is bisected (a few thousand evaluations at most, vectorised) until every
piece's enclosure lies within the claim ("holds"), or a point of the box, evaluated
rigorously at 50 digits, lies outside it ("refuted": a counterexample), or the budget
runs out ("unproved"). A claim whose box is narrower than the declared ``tolerances``
for some parameter is "unproved" too: it would not cover the declared uncertainty.

``robustpiezo verify RESULT.json`` prints the verdicts; exit status 0 when the hash
matches and every claim holds, 1 when the hash does not match or a claim does not
hold, 2 on unreadable input.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import hashlib
import json
import math
import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .errors import RobustPiezoError
from .files import write_text
from .intervals import Interval

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "ClaimVerdict",
    "ResultError",
    "VerifyReport",
    "content_hash",
    "decode_interval",
    "encode_interval",
    "load_result",
    "make_result",
    "verify",
    "verify_claim",
    "write_result",
]

FORMAT = "robustpiezo-result"
FORMAT_VERSION = 1
_REQUIRED = ("format", "format_version", "kind", "robustpiezo_version", "parameters", "tolerances", "resolution")


class ResultError(RobustPiezoError, ValueError):
    """An unreadable or malformed result file (the message names the file and field)."""


# ---------------------------------------------------------------------------------
# encoding
# ---------------------------------------------------------------------------------


def _num(x: float, where: str) -> float | str:
    x = float(x)
    if math.isnan(x):
        raise ResultError(f"{where}: NaN cannot be stored in a result")
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def encode_interval(x: Any, where: str = "interval") -> list[float | str]:
    """``[lo, hi]`` of a scalar :class:`Interval` (or a number, or a ``(lo, hi)`` pair)."""
    if isinstance(x, Interval):
        if x.ndim:
            raise ResultError(f"{where}: expected a scalar interval, got shape {x.shape}")
        if bool(x.is_empty()):
            raise ResultError(f"{where}: an empty interval cannot be stored as a claim")
        return [_num(x.lo, where), _num(x.hi, where)]
    if isinstance(x, (tuple, list)) and len(x) == 2:
        return [_num(x[0], where), _num(x[1], where)]
    return [_num(x, where), _num(x, where)]


def _bound(v: Any, where: str) -> Any:
    if isinstance(v, str) and v in ("inf", "+inf", "-inf"):
        return -math.inf if v.startswith("-") else math.inf
    if isinstance(v, bool) or not isinstance(v, (int, float, str)):
        raise ResultError(f"{where}: {v!r} is not a number")
    return v


def decode_interval(v: Any, where: str = "interval") -> Interval:
    """The :class:`Interval` of a stored ``[lo, hi]`` (or number, or decimal string)."""
    try:
        if isinstance(v, list):
            if len(v) != 2:
                raise ResultError(f"{where}: expected [lo, hi], got {v!r}")
            return Interval(_bound(v[0], where), _bound(v[1], where))
        return Interval(_bound(v, where))
    except (ValueError, TypeError) as exc:
        if isinstance(exc, ResultError):
            raise
        raise ResultError(f"{where}: {exc}") from None


def _jsonable(x: Any, where: str = "result") -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v, f"{where}.{k}") for k, v in x.items()}
    if isinstance(x, Interval):
        return encode_interval(x, where)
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


def _canonical(obj: Mapping[str, Any]) -> bytes:
    body = {k: v for k, v in obj.items() if k != "sha256"}
    return json.dumps(body, sort_keys=True, separators=(",", ":"), ensure_ascii=True, allow_nan=False).encode()


def content_hash(result: Mapping[str, Any]) -> str:
    """SHA-256 (hex) of the canonical JSON of ``result`` without its ``sha256`` field."""
    return hashlib.sha256(_canonical(result)).hexdigest()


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

    ``tolerances`` and ``box`` values may be :class:`Interval` scalars, ``(lo, hi)``
    pairs or numbers; each claim is ``{"quantity", "within", "box"?, "label"?}``.
    """
    if not isinstance(kind, str) or not kind:
        raise ResultError(f"kind = {kind!r}: must be a non-empty string")
    out: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "kind": kind,
        "robustpiezo_version": __version__,
        "created": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "parameters": _jsonable(dict(parameters), "parameters"),
        "tolerances": {k: encode_interval(v, f"tolerances.{k}") for k, v in tolerances.items()},
        "resolution": _jsonable(resolution, "resolution"),
        "box": {k: encode_interval(v, f"box.{k}") for k, v in (box or {}).items()},
        "claims": [],
        "payload": _jsonable(dict(payload or {}), "payload"),
    }
    for i, c in enumerate(claims):
        where = f"claims[{i}]"
        if "quantity" not in c or "within" not in c:
            raise ResultError(f"{where}: a claim needs 'quantity' and 'within'")
        claim = {
            "label": str(c.get("label", "")),
            "quantity": str(c["quantity"]),
            "box": {k: encode_interval(v, f"{where}.box.{k}") for k, v in dict(c.get("box", {})).items()},
            "within": encode_interval(c["within"], f"{where}.within"),
        }
        if c.get("abs"):
            claim["abs"] = True
        if c.get("tie"):
            claim["tie"] = {str(k): str(v) for k, v in dict(c["tie"]).items()}
        out["claims"].append(claim)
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


def load_result(path: str | os.PathLike[str], *, check_hash: bool = True) -> dict[str, Any]:
    """Read an envelope; refuse a missing/invalid file or field (``ResultError``), and,
    with ``check_hash``, a content hash that does not match (a modified file).
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ResultError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ResultError(f"{path}: cannot read: {exc}") from None
    try:
        data = json.loads(text, parse_constant=lambda c: _refuse_constant(path, c))
    except json.JSONDecodeError as exc:
        raise ResultError(f"{path}: not valid JSON: {exc}") from None
    check_envelope(data, str(path))
    if check_hash and data["sha256"] != content_hash(data):
        raise ResultError(f"{path}: content hash mismatch: the file was modified after it was written")
    return data


def _refuse_constant(path: Path, c: str) -> Any:
    raise ResultError(f'{path}: {c} is not allowed in a result (use "inf"/"-inf")')


def check_envelope(data: Any, where: str = "result") -> None:
    """Raise ``ResultError`` unless ``data`` has the envelope's fields and types."""
    if not isinstance(data, dict):
        raise ResultError(f"{where}: not a robustpiezo result (format {FORMAT!r}): top level is not an object")
    if data.get("format") != FORMAT:
        raise ResultError(f"{where}: not a robustpiezo result: format = {data.get('format')!r}, expected {FORMAT!r}")
    missing = [k for k in (*_REQUIRED, "sha256") if k not in data]
    if missing:
        raise ResultError(f"{where}: result format: missing field(s) {missing}")
    if data["format_version"] != FORMAT_VERSION:
        raise ResultError(
            f"{where}: format_version = {data['format_version']!r}; this robustpiezo reads {FORMAT_VERSION}"
        )
    for key in ("parameters", "tolerances"):
        if not isinstance(data[key], dict):
            raise ResultError(f"{where}: result format: {key} must be an object")
    if not isinstance(data.get("claims", []), list) or not isinstance(data.get("box", {}), dict):
        raise ResultError(f"{where}: result format: claims must be a list and box an object")


# ---------------------------------------------------------------------------------
# verification
# ---------------------------------------------------------------------------------


@dataclass
class ClaimVerdict:
    """``status`` is ``"holds"``, ``"refuted"`` or ``"unproved"``; ``detail`` says why."""

    index: int
    label: str
    quantity: str
    status: str
    detail: str = ""
    evaluations: int = 0


@dataclass
class VerifyReport:
    """The outcome of :func:`verify`: hash check and one verdict per claim."""

    hash_ok: bool
    verdicts: list[ClaimVerdict] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.hash_ok and all(v.status == "holds" for v in self.verdicts)

    def counts(self) -> dict[str, int]:
        out = {"holds": 0, "refuted": 0, "unproved": 0}
        for v in self.verdicts:
            out[v.status] += 1
        return out


def _claim_box(result: Mapping[str, Any], claim: Mapping[str, Any], where: str) -> dict[str, Interval]:
    from .parameters import PARAMETERS

    values: dict[str, Any] = {}
    # parameters not given in a box take their stored value (exact decimal if a string)
    for k, v in result.get("parameters", {}).items():
        values[k] = v
    for k, v in result.get("box", {}).items():
        values[k] = v
    for k, v in claim.get("box", {}).items():
        values[k] = v
    unknown = sorted(set(values) - set(PARAMETERS))
    if unknown:
        raise ResultError(f"{where}: unknown parameter(s) {unknown}")
    box = {k: decode_interval(v, f"{where}.box.{k}") for k, v in values.items()}
    for k in sorted(set(PARAMETERS) - set(box)):
        box[k] = Interval(PARAMETERS[k].nominal)  # exact enclosure of the registry's decimal
    return box


def verify_claim(
    func: Any,
    box: Mapping[str, Interval],
    within: Interval,
    max_evaluations: int = 4096,
) -> tuple[str, str, int]:
    """Re-check ``func(box) in within`` from scratch: ``(status, detail, evaluations)``.

    First by plain bisection (:func:`_verify_by_bisection`, which shares no code with
    the engines beyond the interval kernel); a claim it leaves unproved, typically a
    tight enclosure over many parameters, is then re-derived with the enclosure engine
    (:func:`robustpiezo.bounds.bound_many`: monotonicity, centred forms, bisection),
    whose own soundness is tested separately. A value the engine attains outside the
    claim is confirmed at 50 digits before the claim is called refuted.
    """
    status, detail, evals = _verify_by_bisection(func, box, within, max_evaluations)
    if status != "unproved":
        return status, detail, evals
    from .bounds import bound_many
    from .errors import RobustPiezoError as _Refused

    wlo, whi = float(within.lo), float(within.hi)
    try:
        enc = bound_many(func, [box], ratio_goal=1.0, decide=(wlo, whi), samples=32)[0]
    except _Refused as exc:
        return "unproved", f"{detail}; the engine refused the box: {exc}", evals
    if float(enc.outer.lo) >= wlo and float(enc.outer.hi) <= whi:
        return "holds", f"proved by the enclosure engine (outer {enc.outer}) after {evals} bisection evaluations", evals
    try:
        from .testing import classify, reference_value
    except ImportError:
        classify = reference_value = None
    for point in (enc.argmin, enc.argmax):
        if reference_value is None or not point:
            continue
        ref = reference_value(func, point)
        if classify(ref, wlo, whi) == "escape":
            return "refuted", f"at the point {point} the value is {ref}, outside [{wlo!r}, {whi!r}]", evals
    return "unproved", f"{detail}; the enclosure engine reached {enc.outer}", evals


def _verify_by_bisection(
    func: Any,
    box: Mapping[str, Interval],
    within: Interval,
    max_evaluations: int,
) -> tuple[str, str, int]:
    """Re-check ``func(box) in within`` by bisection alone: ``(status, detail, evaluations)``.

    Vectorised branch and bound: the pending pieces of the box are evaluated as one
    interval array per round; a piece is done when its enclosure lies within
    ``within``; otherwise its midpoint is evaluated rigorously (50 digits) and, if it
    lies outside, the claim is refuted; otherwise the piece is bisected along its
    widest coordinate relative to the box. Stops at ``max_evaluations``.
    """
    from .errors import RobustPiezoError as _Refused

    try:  # the 50-digit reference lives in the testing kit (needs mpmath and hypothesis)
        from .testing import classify, reference_value
    except ImportError:  # without them no counterexample search: "holds" or "unproved" only
        classify = reference_value = None

    names = list(box)
    lo = np.array([[float(box[k].lo) for k in names]])
    hi = np.array([[float(box[k].hi) for k in names]])
    # bisect along the widest coordinate relative to its magnitude, so that the one-ulp
    # enclosures of exact decimals are never split
    mag = np.maximum(np.abs(lo[0]), np.abs(hi[0]))
    scale = np.where((mag > 0) & np.isfinite(mag), mag, 1.0)
    wlo, whi = float(within.lo), float(within.hi)
    evals = 0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        while lo.shape[0]:
            if evals + lo.shape[0] > max_evaluations:
                left = lo.shape[0]
                return "unproved", f"budget of {max_evaluations} evaluations exhausted, {left} pieces left", evals
            pieces = {k: Interval(lo[:, j], hi[:, j]) for j, k in enumerate(names)}
            evals += lo.shape[0]
            try:
                enc = func(pieces)
                elo = np.broadcast_to(enc.lo, (lo.shape[0],))
                ehi = np.broadcast_to(enc.hi, (lo.shape[0],))
                ok = (elo >= wlo) & (ehi <= whi)
                excess = np.maximum(wlo - elo, ehi - whi)
            except _Refused:
                ok = np.zeros(lo.shape[0], dtype=bool)  # no enclosure for some piece: split all
                excess = np.zeros(lo.shape[0])
            if ok.all():
                return "holds", f"proved with {evals} box evaluations", evals
            lo, hi, excess = lo[~ok], hi[~ok], excess[~ok]
            mid = np.clip(0.5 * lo + 0.5 * hi, lo, hi)
            # look for a counterexample at the midpoints of the worst pieces (at most 16 a
            # round: each costs a 50-digit evaluation)
            for i in np.argsort(-excess)[: 16 if reference_value is not None else 0]:
                p = {k: float(mid[i, j]) for j, k in enumerate(names)}
                try:
                    ref = reference_value(func, p)
                except _Refused:
                    continue
                if classify(ref, wlo, whi) == "escape":
                    return "refuted", f"at the point {p} the value is {ref}, outside [{wlo!r}, {whi!r}]", evals
            rel = (hi - lo) / scale
            j = np.argmax(rel, axis=1)
            if not (rel[np.arange(len(j)), j] > 0).all():
                return "unproved", "a degenerate piece is not within the claim (enclosure too wide)", evals
            cut = mid[np.arange(len(j)), j]
            lo2, hi2 = lo.copy(), hi.copy()
            hi[np.arange(len(j)), j] = cut
            lo2[np.arange(len(j)), j] = cut
            lo, hi = np.concatenate([lo, lo2]), np.concatenate([hi, hi2])
    return "holds", f"proved with {evals} box evaluations", evals


def claim_function(quantity: str, abs_value: bool = False, tie: Mapping[str, str] | None = None) -> Any:
    """The function a claim is about: ``QUANTITIES[quantity]``, of ``|.|`` when
    ``abs_value``, with each parameter ``target`` of ``tie`` set to the value of its
    source parameter (a design variable that sets several parameters, ``hah = hal``)."""
    from . import numeric
    from .model import QUANTITIES

    func = QUANTITIES[quantity].func
    ties = dict(tie or {})

    def claimed(p: Mapping[str, Any]) -> Any:
        if ties:
            p = {**p, **{target: p[source] for target, source in ties.items()}}
        out = func(p)
        return numeric.abs(out) if abs_value else out

    return claimed


def verify(result: Mapping[str, Any], *, max_evaluations: int = 4096, where: str = "result") -> VerifyReport:
    """Check the content hash and re-evaluate every claim (module docstring).

    Claims with the same quantity, ``abs``, ``tie`` and ``within`` (the inside boxes of
    a paving) are first decided together, in shared batches of the enclosure engine;
    what that leaves open is re-checked claim by claim with :func:`verify_claim`.
    """
    from .bounds import bound_many
    from .errors import RobustPiezoError as _Refused
    from .model import QUANTITIES
    from .parameters import PARAMETERS

    check_envelope(result, where)
    report = VerifyReport(hash_ok=result["sha256"] == content_hash(result))
    tolerances = {k: decode_interval(v, f"{where}.tolerances.{k}") for k, v in result["tolerances"].items()}
    groups: dict[tuple[Any, ...], list[tuple[int, str, dict[str, Interval], Interval]]] = {}
    verdicts: dict[int, ClaimVerdict] = {}
    for i, claim in enumerate(result.get("claims", [])):
        w = f"{where}.claims[{i}]"
        if not isinstance(claim, dict) or "quantity" not in claim or "within" not in claim:
            raise ResultError(f"{w}: result format: a claim needs 'quantity' and 'within'")
        name = claim["quantity"]
        label = str(claim.get("label", ""))
        if name not in QUANTITIES:
            verdicts[i] = ClaimVerdict(i, label, str(name), "unproved", f"unknown quantity {name!r}")
            continue
        tie = claim.get("tie", {})
        if not isinstance(tie, dict) or any(k not in PARAMETERS or v not in PARAMETERS for k, v in tie.items()):
            raise ResultError(f"{w}.tie = {tie!r}: must map parameter names to parameter names")
        box = _claim_box(result, claim, w)
        for target in tie:
            box[target] = Interval(PARAMETERS[target].nominal)  # set from its source by the claim
        narrow = [k for k, t in tolerances.items() if k in box and not bool(t.subset(box[k]))]
        if narrow:
            msg = f"box narrower than the declared tolerances for {narrow}"
            verdicts[i] = ClaimVerdict(i, label, name, "unproved", msg)
            continue
        within = decode_interval(claim["within"], f"{w}.within")
        key = (name, bool(claim.get("abs")), tuple(sorted(tie.items())), float(within.lo), float(within.hi))
        groups.setdefault(key, []).append((i, label, box, within))
    for (name, abs_value, tie, wlo, whi), members in groups.items():
        func = claim_function(name, abs_value, dict(tie))
        proved: set[int] = set()
        if len(members) > 1:
            try:
                encs = bound_many(func, [m[2] for m in members], ratio_goal=1.0, decide=(wlo, whi), samples=16)
            except _Refused:
                encs = []
            for (i, label, _, _), enc in zip(members, encs, strict=False):
                if float(enc.outer.lo) >= wlo and float(enc.outer.hi) <= whi:
                    verdicts[i] = ClaimVerdict(i, label, name, "holds", f"proved by the enclosure engine: {enc.outer}")
                    proved.add(i)
        for i, label, box, within in members:
            if i not in proved:
                status, detail, n = verify_claim(func, box, within, max_evaluations)
                verdicts[i] = ClaimVerdict(i, label, name, status, detail, n)
    report.verdicts = [verdicts[i] for i in sorted(verdicts)]
    return report


# ---------------------------------------------------------------------------------
# command line: robustpiezo verify RESULT.json
# ---------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``robustpiezo verify``."""
    parser.add_argument("result", help="a JSON result written by robustpiezo")
    parser.add_argument(
        "--max-evaluations", type=int, default=4096, help="box evaluations allowed per claim (default 4096)"
    )
    parser.add_argument("--all", action="store_true", help="print every claim (default: only those that fail)")


def run(args: argparse.Namespace) -> int:
    """``robustpiezo verify RESULT.json``: hash check, then every claim re-evaluated."""
    if args.max_evaluations <= 0:
        raise ResultError(f"--max-evaluations = {args.max_evaluations}: must be > 0")
    data = load_result(args.result, check_hash=False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        report = verify(data, max_evaluations=args.max_evaluations, where=str(args.result))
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
    for v in report.verdicts:
        if args.all or v.status != "holds":
            print(f"  claim {v.index} [{v.quantity}] {v.label}: {v.status.upper()} ({v.detail})")
    c = report.counts()
    print(f"  {len(report.verdicts)} claims: {c['holds']} hold, {c['refuted']} refuted, {c['unproved']} unproved")
    print("  VERIFIED" if report.ok else "  NOT VERIFIED")
    return 0 if report.ok else 1
