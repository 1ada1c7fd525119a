"""Fuzz the command line: hostile specs, configs, arguments, result files and output paths.

Usage (by hand, the long run)::

    python tests/fuzz_entry_points.py --cases 400 [--seed N]      # a fixed set of cases
    python tests/fuzz_entry_points.py --seconds 120 [--seed N]    # as many as fit in 120 s

The cases are a fixed stream for a given seed (hypothesis draws, ``@seed``, no database):
``--cases N`` runs its first N cases on every machine; ``--seconds`` stops the same stream
early. ``tests/test_bad_input_fuzz.py`` runs a fixed number of cases in the default suite.

Each case is drawn with hypothesis strategies, one per entry point (``--kinds`` selects):

- ``spec``: a design spec (the embedded default with one to three fields replaced by
  hostile values: huge exponents, ``1e400``, NaN, inf, negative, zero, empty, wrong
  types, unknown keys, long strings, huge ``param_splits``);
- ``observer``: an observer config; ``calibration``: a ``[calibration]`` file for
  ``observer --calibration`` (NaN/inf/negative errors, zero stroke, ...);
- ``dynamics``: a ``dynamics --config`` file (zeta box reaching 0, zero or huge spans,
  huge grids, a bad amplitude, ...);
- ``cli``: command lines (hostile option values, ``--scheduler`` addresses, special
  output paths: ``/dev/null``, ``/dev/full``, a fifo, a directory, a missing directory);
- ``verify``, ``verify-dynamics``: malformed result files, and real calibrated-observer
  and dynamics results (made once per source version, cached) with a corrupted hash,
  field or text (``verify-dynamics`` is slow: verify re-proves all of a dynamics result);
- ``levers``: a tolerance-synthesis spec (``design`` with a ``[synthesis]`` table) with
  one field or option made bad.

It runs ``robustpiezo`` in a subprocess (its own process group) with a timeout, and
reports, by kind:

- a traceback in stderr, or a multi-line error message;
- a hang: a case that must be refused (``must_refuse``) still running after
  ``REFUSE_SECONDS``, or any case after ``RUN_SECONDS``;
- exit 0 on input that must be refused;
- damaged output: a pre-existing output file changed by a refused run, a special file
  replaced, a temporary ``.*.tmp`` file or a new file left by a refused run;
- a process of the run's group still alive after it exited.
"""

from __future__ import annotations

import argparse
import copy
import hashlib
import json
import math
import os
import signal
import stat
import subprocess
import sys
import tempfile
import time
import tomllib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import seed as hypothesis_seed
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script: the package of this checkout, not an installed one
    sys.path.insert(0, str(ROOT))
#: A run that must be refused has this long (s) to exit (the import alone takes ~1 s).
REFUSE_SECONDS = 8.0
#: Any run has this long (s).
RUN_SECONDS = 40.0
#: Cases drawn per hypothesis run of a kind's stream (see :func:`case_stream`).
BLOCK = 50


class Raw:
    """A TOML value written as is (``1e400``, ``nan``: no Python float holds the first)."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return f"Raw({self.text!r})"


def to_toml(data: dict[str, Any]) -> str:
    """Minimal TOML writer: top-level scalars, tables of inline values, arrays of tables."""

    def value(v: Any) -> str:
        if isinstance(v, Raw):
            return v.text
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, int):
            return str(v)
        if isinstance(v, float):
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
        if isinstance(v, str):
            return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
        if isinstance(v, list):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{key(k)} = {value(x)}" for k, x in v.items()) + " }"
        raise TypeError(type(v))

    def key(k: str) -> str:
        return k if k.replace("_", "").isalnum() and k.isascii() else value(k)

    lines = [f"{key(k)} = {value(v)}" for k, v in data.items() if not isinstance(v, (dict, list)) or _inline(k, v)]
    for k, v in data.items():
        if isinstance(v, dict) and not _inline(k, v):
            lines.append(f"[{key(k)}]")
            lines += [f"{key(a)} = {value(b)}" for a, b in v.items()]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            for item in v:
                lines.append(f"[[{key(k)}]]")
                lines += [f"{key(a)} = {value(b)}" for a, b in item.items()]
    return "\n".join(lines) + "\n"


def _inline(k: str, v: Any) -> bool:
    if isinstance(v, dict):
        return False
    return not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))


# ------------------------------------------------------------------ hostile values

#: Values no numeric field accepts.
BAD_NUMBERS = [
    "1e999999999",
    "-1e999999999",
    "1e-999999999",
    Raw("1e400"),
    "1e400",
    Raw("nan"),
    Raw("inf"),
    Raw("-inf"),
    "nan",
    "inf",
    "",
    "abc",
    "1 um",
    True,
    [],
    {},
    ["1", "2"],
    "9" * 200_000,
    Raw("1" * 5000),  # beyond int's 4300-digit guard
    Raw("[" * 3000),  # nested too deeply
]
#: Values a numeric field may or may not accept (depends on the field).
MAYBE_NUMBERS = ["0", "-1", "-1e-3", "1e-30", "1e30", 0, -5, "1e308"]
BAD_BOOLS = ["no", "false", 1, 0, "true", [], Raw("nan")]
BAD_TABLES = [3, "x", [1], ["u"], True]
LONG = "x" * 1_000_000


def _pick(draw: Any, options: list[Any]) -> Any:
    return draw(st.sampled_from(options))


def _default_spec() -> dict[str, Any]:
    with open(ROOT / "robustpiezo" / "data" / "default_design.toml", "rb") as fh:
        return tomllib.load(fh)


@dataclass
class Case:
    """One run: argv, files to create in the work dir, whether it must be refused."""

    argv: list[str]
    files: dict[str, str] = field(default_factory=dict)
    must_refuse: bool = True
    kind: str = ""
    note: str = ""
    edit: Any = None  # a ResultEdit: the r.json it writes (verify-result cases)
    limit: float | None = None  # time (s) this case may take, if not the default


@st.composite
def spec_cases(draw: Any) -> Case:
    spec = _default_spec()
    notes = []
    must = False
    for _ in range(draw(st.integers(1, 3))):
        target = draw(
            st.sampled_from(
                [
                    "range",
                    "eps",
                    "at_least",
                    "abs",
                    "inputs",
                    "defaults",
                    "tolerance",
                    "split",
                    "unknown",
                    "choices",
                    "name",
                    "over",
                    "within",
                    "parameter",
                    "sets",
                    "display",
                    "quantity",
                ]
            )
        )
        bad = draw(st.booleans())
        num = _pick(draw, BAD_NUMBERS if bad else MAYBE_NUMBERS)
        var = draw(st.sampled_from(["L", "h"]))
        con = spec["constraints"][draw(st.integers(0, 1))]
        if target in ("range", "eps") and "range" not in spec["variables"][var]:
            target = "at_least"  # the variable became discrete (choices) in an earlier edit
        if target == "range":
            spec["variables"][var]["range"][draw(st.integers(0, 1))] = num
        elif target == "eps":
            spec["variables"][var]["eps"] = num
        elif target == "at_least":
            con["at_least"] = num
        elif target == "abs":
            con["abs"] = _pick(draw, BAD_BOOLS)
            bad = True
        elif target == "inputs":
            choice = draw(st.sampled_from(["value", "table", "variable", "unknown"]))
            if choice == "value":
                con["inputs"] = {"u": num}
            elif choice == "table":
                con["inputs"], bad = _pick(draw, BAD_TABLES), True
            elif choice == "variable":
                con["inputs"], bad = {"u": "100", "hah": "1e-4"}, True
            else:
                con["inputs"], bad = {"uu": "100"}, True
        elif target == "defaults":
            spec["parameters"]["defaults"] = _pick(draw, BAD_BOOLS)
            bad = True
        elif target == "tolerance":
            spec["parameters"]["d31a"] = {"rel": num}
        elif target == "split":
            spec["paving"]["param_splits"] = {
                draw(st.sampled_from(["s11a", "nope", "w"])): _pick(draw, [True, 10**9, -1, 0, "2", 2.5, 10**4])
            }
            bad = True
        elif target == "unknown":
            where = draw(st.sampled_from(["top", "paving", "variable", "constraint"]))
            {"top": spec, "paving": spec["paving"], "variable": spec["variables"][var], "constraint": con}[where][
                "bogus_key"
            ] = 1
            bad = True
        elif target == "choices":
            spec["variables"][var] = {"choices": draw(st.lists(st.sampled_from(BAD_NUMBERS), min_size=1, max_size=3))}
            bad = True
        elif target == "name":
            spec["name"], bad = _pick(draw, [LONG, 3, [], True]), True
        elif target == "over":
            # a scalar, an inverted or an empty range is bad whatever num is; [num, "1"] only
            # when num is (a good num, e.g. "0", makes it the valid range [0, 1])
            con["over"] = {"t": _pick(draw, [num, ["1", "0"], []] + ([[num, "1"]] if bad else []))}
            bad = True
        elif target == "within":
            con.pop("at_least", None)
            con["within"] = [num, "1e9"] if draw(st.booleans()) else ["-1e9", num]
            if draw(st.booleans()):
                con["at_least"], bad = "1", True
        elif target == "parameter":
            from robustpiezo.parameters import PARAMETERS

            pname = draw(st.sampled_from(sorted(PARAMETERS)))
            form = draw(st.sampled_from(["value", "abs", "rel", "interval", "nominal"]))
            spec["parameters"][pname] = num if form == "value" else {form: [num, "1"] if form == "interval" else num}
            bad = bad and num != {}
        elif target == "sets":
            if "range" in spec["variables"][var]:
                spec["variables"][var]["sets"], bad = (
                    _pick(draw, [[], ["hah", "hah"], ["nope"], "hah", [1], ["L", "u"]]),
                    True,
                )
        elif target == "display":
            spec["variables"][var]["display"], bad = _pick(draw, ["pF", "", "x" * 1000, 3, "Hz"]), True
        elif target == "quantity":
            con["quantity"], bad = _pick(draw, ["f_rr", "", ["y"], 3, LONG]), True
        must = must or bad
        notes.append(f"{target}={num!r}"[:80])
    text = to_toml(spec)
    extra = ["--max-seconds", "2", "--workers", "1"]
    return Case(["design", "spec.toml", *extra], {"spec.toml": text}, must, "spec", "; ".join(notes))


OBSERVER_KEYS = ["ymax", "T", "spec", "F", "horizon_max", "slabs", "t_tol"]


@st.composite
def observer_cases(draw: Any) -> Case:
    data: dict[str, Any] = {"observer": {}, "parameters": {}}
    what = draw(st.sampled_from(["setting", "parameter", "window", "table", "unknown", "tolerance"]))
    num = _pick(draw, BAD_NUMBERS)
    if what == "setting":
        key = draw(st.sampled_from(OBSERVER_KEYS))
        data["observer"][key] = num if key != "ymax" or draw(st.booleans()) else "2"
    elif what == "parameter":
        # ({} is a valid declaration of a parameter: it keeps the default)
        data["parameters"][draw(st.sampled_from(["hal", "L", "Rp", "C"]))] = num if num != {} else "nan"
    elif what == "window":
        data["parameters"][draw(st.sampled_from(["t", "y", "F"]))] = "1e-3"
    elif what == "table":
        data = {"observer": _pick(draw, BAD_TABLES)}
    elif what == "unknown":
        data["observer"]["bogus"] = 1
    else:
        data["parameters"]["hal"] = {draw(st.sampled_from(["abs", "rel", "nominal"])): num}
    text = to_toml({k: v for k, v in data.items() if v != {}})
    return Case(
        ["observer", "--config", "obs.toml", "--no-plot"], {"obs.toml": text}, True, "observer", f"{what}={num!r}"[:80]
    )


SPECIAL_PATHS = ["/dev/null", "/dev/full", "fifo", ".", "nodir/out.json", "", "existing_dir", "out.json/"]


@st.composite
def cli_cases(draw: Any) -> Case:
    kind = draw(
        st.sampled_from(["design-option", "output", "config-file", "paper", "axes", "eps", "partial", "symlink"])
    )
    if kind == "design-option":
        opt = draw(st.sampled_from(["--max-seconds", "--workers"]))
        val = draw(st.sampled_from(["nan", "-1", "0", "1e400", "1e999999999", "inf", "x", "", "100000", "-0"]))
        valid = {"--max-seconds": {"100000"}, "--workers": {"0", "-0"}}[opt]
        return Case(["design", opt, val], must_refuse=val not in valid, kind=kind, note=f"{opt} {val}")
    if kind == "eps":
        val = draw(st.sampled_from(["L=nan", "L=1e400", "L=1e999999999", "L=-1", "L=", "Q=1e-3", "=1", "L", "L=0"]))
        return Case(["design", "--eps", val], kind=kind, note=val)
    if kind == "axes":
        val = draw(st.sampled_from(["L,h", "L", "L,L", "L,q", "", "a,b,c"]))
        plot = draw(st.booleans())
        argv = ["design", "--axes", val] + (["--plot", "p.png"] if plot else [])
        return Case(argv, must_refuse=not (plot and val == "L,h"), kind=kind, note=f"--axes {val!r} plot={plot}")
    if kind == "paper":
        out = draw(st.sampled_from(["", "regular_file", "regular_file/sub", "/dev/null"]))
        return Case(["paper", "--quick", "--out", out], kind=kind, note=out)
    if kind == "config-file":
        path = draw(st.sampled_from(["/dev/zero", "", ".", "missing.toml", "fifo", "latin1.toml", "big.toml"]))
        cmd = draw(st.sampled_from([["observer", "--no-plot", "--config"], ["design"]]))
        return Case([*cmd, path], kind=kind, note=path)
    if kind == "partial":
        # a partial paving must not replace the existing out.json (exit 1, file intact)
        return Case(["design", "--max-seconds", "1e-9", "--json", "out.json", "--workers", "1"], kind=kind)
    if kind == "symlink":
        # a valid run writing through a symlink: the link stays a link (checked by the snapshot)
        argv = ["design", "--eps", "L=5e-3", "--eps", "h=50e-6", "--workers", "1", "--json", "link.json"]
        return Case(argv, must_refuse=False, kind=kind)
    # output paths
    cmd = draw(st.sampled_from(["design-json", "design-plot", "design-npz", "observer-json", "observer-plot"]))
    path = draw(st.sampled_from(SPECIAL_PATHS))
    plot_fmt = draw(st.sampled_from(["", "p.nosuch"]))
    argv = {
        "design-json": ["design", "--json", path],
        "design-plot": ["design", "--plot", path],
        "design-npz": ["design", "--npz", path],
        "observer-json": ["observer", "--json", path] + (["--plot", plot_fmt] if plot_fmt else ["--no-plot"]),
        "observer-plot": ["observer", "--plot", path],
    }[cmd]
    if cmd.startswith("design") and plot_fmt:
        argv += ["--plot", plot_fmt]
    return Case(argv, kind="output", note=f"{cmd} {path!r} {plot_fmt}")


DYNAMICS_BASE = {"dynamics": {"periods": "1", "time_cells": 2, "frequency_cells": 2, "sine_cells": 0}}
#: Values each [dynamics] span refuses (besides BAD_NUMBERS).
DYNAMICS_BAD = {
    "amplitude": ["0", "1e9", "-1e9", "1e-999"],
    "periods": ["0", "-1", "1e7", "1e300"],
    "decades": ["0", "-1", "7", "400"],
    "sine_duration": ["0", "-1", "1e8"],
}
#: Values each [dynamics] grid refuses.
GRID_BAD = [-1, 10**8, 10**12, 2**40, "10", True, Raw("1.5"), Raw("1e6"), Raw("nan"), []]
ZETA_BAD = [{"interval": ["0", "0.02"]}, {"interval": ["-0.01", "0.02"]}, "0", "-0.02", {"abs": "0.05"}, {"rel": "1.5"}]


@st.composite
def dynamics_cases(draw: Any) -> Case:
    """``robustpiezo dynamics --config FILE``: a small valid config with one field made bad."""
    data: dict[str, Any] = copy.deepcopy(DYNAMICS_BASE)
    what = draw(st.sampled_from(["span", "grid", "zeta", "parameter", "table", "unknown", "output"]))
    note = what
    if what == "span":
        key = draw(st.sampled_from(sorted(DYNAMICS_BAD)))
        data["dynamics"][key] = v = _pick(draw, BAD_NUMBERS + DYNAMICS_BAD[key])
        note = f"{key}={v!r}"
    elif what == "grid":
        key = draw(st.sampled_from(["time_cells", "frequency_cells", "sine_cells"]))
        bad = GRID_BAD + ([0] if key != "sine_cells" else [])
        data["dynamics"][key] = v = _pick(draw, bad)
        note = f"{key}={v!r}"
    elif what == "zeta":
        data["parameters"] = {"zeta": (v := _pick(draw, ZETA_BAD))}
        note = f"zeta={v!r}"
    elif what == "parameter":
        name = draw(st.sampled_from(["hal", "L", "Rp", "s11a"]))
        v = _pick(draw, BAD_NUMBERS)
        data["parameters"] = {name: v if v != {} else "nan"}
        note = f"{name}={v!r}"
    elif what == "table":
        data = {"dynamics": _pick(draw, BAD_TABLES)}
    elif what == "unknown":
        if draw(st.booleans()):
            data["dynamics"]["bogus"] = 1
        else:
            data["observer"] = {"T": "1"}
    argv = ["dynamics", "--config", "dyn.toml"]
    if what == "output":  # a bad grid together with an output path: nothing written
        data["dynamics"]["time_cells"] = 10**8
        argv += [draw(st.sampled_from(["--json", "--plot"])), draw(st.sampled_from([*SPECIAL_PATHS, "out.json"]))]
    return Case(argv, {"dyn.toml": to_toml(data)}, True, "dynamics", note[:80])


#: Values each [calibration] field refuses (besides BAD_NUMBERS).
CALIBRATION_BAD = {
    "stroke": ["0", "-1e-6", "1e300", "2"],
    "stroke_time": ["0", "-1", "1e6"],
    "ref_error": ["-1e-9", "1e-3", "1"],
    "stroke_noise": ["-1", "1e300", "100"],
    "rest_time": ["0", "-10", "1e-300"],
    "rest_noise": ["-1e-3", "1e9"],
    "shift_d31s": ["-0.01", "0.95", "2"],
    "shift_s11s": ["-0.01", "0.95", "2"],
}


@st.composite
def calibration_cases(draw: Any) -> Case:
    """``robustpiezo observer --calibration FILE``: one field (or the file itself) made bad."""
    what = draw(st.sampled_from(["field", "field", "unknown", "table", "no-table", "extra-table", "path"]))
    cal: dict[str, Any] = {}
    data: dict[str, Any] = {"calibration": cal}
    path, note = "cal.toml", what
    if what == "field":
        key = draw(st.sampled_from(sorted(CALIBRATION_BAD)))
        cal[key] = v = _pick(draw, BAD_NUMBERS + CALIBRATION_BAD[key])
        note = f"{key}={v!r}"
    elif what == "unknown":
        cal["strok"] = "1e-4"
    elif what == "table":
        data = {"calibration": _pick(draw, BAD_TABLES)}
    elif what == "no-table":
        data = {"stroke": "1e-4"}
    elif what == "extra-table":
        data["observer"] = {"T": "1"}
    else:
        path = draw(st.sampled_from(["", "/dev/zero", ".", "fifo", "missing.toml", "latin1.toml", "big.toml"]))
        note = f"path={path!r}"
    argv = ["observer", "--calibration", path, "--no-plot"]
    if draw(st.booleans()):
        argv += ["--json", draw(st.sampled_from([*SPECIAL_PATHS, "out.json"]))]
    return Case(argv, {"cal.toml": to_toml(data)}, True, "calibration", note[:80])


SCHEDULERS = [
    "",
    "x",
    "tcp://",
    "tcp://host:0",
    "tcp://host:70000",
    "tcp://127.0.0.1:1",
    "inproc://x",
    "tcp://" + "a" * 1000 + ":1",
    "tcp://[zz]:1",
    "file:///etc/passwd",
]


@st.composite
def scheduler_cases(draw: Any) -> Case:
    """``robustpiezo design --scheduler ADDR``: malformed or silent addresses, refused at once."""
    addr = draw(st.sampled_from(SCHEDULERS))
    argv = ["design", "--scheduler", addr, "--max-seconds", "2"]
    if draw(st.booleans()):
        argv += ["--json", "out.json"]
    return Case(argv, kind="scheduler", note=addr[:60])


#: A valid tolerance-synthesis spec (`robustpiezo design` with a [synthesis] table: the
#: analytic tau_p front of tests/test_tolerances.py); each levers case makes one part bad.
SYNTHESIS_BASE = {
    "name": "tau_p tolerances",
    "synthesis": {
        "Rp": {"rel": ["0", "0.5"], "eps": "0.02"},
        "Cp": {"rel": ["0", "0.5"], "eps": "0.02"},
    },
    "constraints": [{"quantity": "tau_p", "at_most": "4335.914"}],
    "parameters": {"defaults": False},
}


@st.composite
def levers_cases(draw: Any) -> Case:
    """``robustpiezo design SPEC`` with a ``[synthesis]`` table (tolerance variables, the
    "levers" work of session 5): one field of a valid spec, or one option, made bad."""
    spec: dict[str, Any] = copy.deepcopy(SYNTHESIS_BASE)
    entry = spec["synthesis"]["Rp"]
    what = draw(
        st.sampled_from(
            ["range", "eps", "entry-key", "entry-kind", "name", "table", "paving", "clash", "over", "option"]
        )
    )
    note, extra = what, []
    if what == "range":
        v = _pick(draw, [*BAD_NUMBERS, "-0.1", "1", "1.5"])
        if draw(st.booleans()):
            entry["rel"] = [v, "0.5"] if v not in ("1", "1.5") else ["0.5", "0.1"]
        else:
            entry["rel"] = ["0", v]
        note = f"rel={entry['rel']!r}"
    elif what == "eps":
        entry["eps"] = v = _pick(draw, [*BAD_NUMBERS, "0", "-0.02"])
        note = f"eps={v!r}"
    elif what == "entry-key":
        entry["width"] = 1
    elif what == "entry-kind":
        choice = draw(st.sampled_from(["none", "both", "not-table"]))
        if choice == "none":
            del entry["rel"]
        elif choice == "both":
            entry["abs"] = ["0", "1e9"]
        else:
            spec["synthesis"]["Rp"] = _pick(draw, BAD_TABLES)
        note = choice
    elif what == "name":
        spec["synthesis"][draw(st.sampled_from(["Cx", "", "x" * 300]))] = {"rel": ["0", "0.5"], "eps": "0.02"}
    elif what == "table":
        spec["synthesis"] = _pick(draw, BAD_TABLES)
    elif what == "paving":
        spec["paving"] = {"param_splits": {"Rp": 2}}
    elif what == "clash":
        spec["parameters"]["Rp"] = "400e9"
    elif what == "over":
        spec["constraints"][0]["over"] = {"Cp": ["7e-9", "9e-9"]}
    else:
        extra = draw(
            st.sampled_from(
                [
                    ["--npz", "x.npz"],
                    ["--workers", "2"],
                    ["--json-boxes", "side"],
                    ["--axes", "Rp,Cp"],
                    ["--eps", "Rp=-1"],
                ]
            )
        )
        spec["synthesis"]["Rp"]["eps"] = "1e999999999" if draw(st.booleans()) else "0.02"  # bad, or only the option
        note = " ".join(extra)
    return Case(["design", "syn.toml", *extra], {"syn.toml": to_toml(spec)}, True, "levers", note[:80])


VERIFY_TEXTS = [
    "{",
    "[]",
    '{"format": 1}',
    '{"format": "robustpiezo-result", "claims": 3}',
    "\xff",
    LONG,
    '{"a": 1e400}',
]
#: Hostile JSON values (text) put in place of a field of a real result.
JSON_BAD = ["NaN", "Infinity", "1e400", '"x"', "[]", "{}", "null", "true", "-1", '"' + "9" * 100_000 + '"']


def _cache_dir() -> Path:
    """Where the real results are kept: one directory per version of the package's sources."""
    h = hashlib.sha256()
    for f in sorted((ROOT / "robustpiezo").rglob("*.py")):
        h.update(f.read_bytes())
    d = Path(tempfile.gettempdir()) / f"rp-fuzz-results-{h.hexdigest()[:16]}"
    d.mkdir(exist_ok=True)
    return d


def base_result(kind: str) -> str:
    """The JSON text of a real ``dynamics`` (a 2-cell config) or ``calibrated`` result (made once)."""
    path = _cache_dir() / f"{kind}.json"
    if not path.exists():
        with tempfile.TemporaryDirectory(prefix="rp-fuzz-base-") as tmp:
            if kind == "dynamics":
                (Path(tmp) / "dyn.toml").write_text(to_toml(DYNAMICS_BASE))
                argv = ["dynamics", "--config", "dyn.toml", "--json", "r.json"]
            else:
                argv = ["observer", "--calibration", "default", "--no-plot", "--json", "r.json"]
            env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
            subprocess.run(
                [sys.executable, "-m", "robustpiezo.cli", *argv],
                cwd=tmp,
                env=env,
                check=True,
                capture_output=True,
                timeout=600,
            )
            os.replace(Path(tmp) / "r.json", path)
    return path.read_text(encoding="utf-8")


@dataclass
class ResultEdit:
    """A corruption of a real result, applied when the case is prepared (the base is made lazily)."""

    kind: str  # "dynamics" or "calibrated"
    how: str  # "hash", "field", "delete", "truncate"
    pick: int  # which field (an index into the leaf paths, modulo their number)
    value: str  # JSON text of the new value ("field")
    rehash: bool  # recompute the content hash after the edit

    def apply(self) -> tuple[str, bool]:
        """The corrupted result's text, and whether verify must refuse it: always, unless
        the hash was recomputed over a value JSON can hold (then a type-correct value may
        be a legitimate result: only tracebacks, hangs and damage count) or nothing changed."""
        text = base_result(self.kind)
        data = json.loads(text)
        if self.how == "truncate":
            return text[: max(1, (self.pick % 97) * len(text) // 100)], True
        if self.how == "hash":
            h = data["sha256"]
            data["sha256"] = ("0" if h[0] != "0" else "1") + h[1:]
            return json.dumps(data), True
        paths = _leaf_paths(data)
        path = paths[self.pick % len(paths)]
        parent = data
        for k in path[:-1]:
            parent = parent[k]
        before = copy.deepcopy(data)
        finite = self.value not in ("NaN", "Infinity", "1e400")  # JSON (and a result) holds no others
        marker = "__RP_FUZZ_MARKER__"
        if self.how == "delete" and isinstance(parent, dict):
            del parent[path[-1]]
        else:
            parent[path[-1]] = json.loads(self.value) if finite else marker
        if data == before:
            return text, False
        if self.rehash and finite:
            from robustpiezo.results import content_hash

            data["sha256"] = content_hash(data)  # a consistent forgery: verify re-checks the claims
            return json.dumps(data), False
        return json.dumps(data).replace(json.dumps(marker), self.value), True


def _leaf_paths(data: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out: list[tuple[Any, ...]] = []
    if isinstance(data, dict):
        for k, v in data.items():
            if k != "sha256":
                out += _leaf_paths(v, (*prefix, k)) or [(*prefix, k)]
    elif isinstance(data, list):
        for i, v in enumerate(data[:40]):
            out += _leaf_paths(v, (*prefix, i)) or [(*prefix, i)]
    return out


#: Time (s) a verify run of a corrupted dynamics result may take: verify re-proves every
#: claim and reports them all, even after a hash mismatch; for the 2-cell result that takes
#: 35-50 s here whatever --max-evaluations (the suite leaves this kind out for that reason).
VERIFY_DYNAMICS_SECONDS = 150.0


@st.composite
def verify_cases(draw: Any, result: str = "calibrated") -> Case:
    """``robustpiezo verify FILE``: malformed texts (``calibrated`` only), or a real
    ``result`` (``"calibrated"`` or ``"dynamics"``) with a corrupted hash, field (a hostile
    JSON value; the hash recomputed or not), a deleted key or a cut text. Each must be
    refused (exit 1 or 2) unless it is a consistent forgery of a JSON-valid value (the
    hash recomputed: then only tracebacks, hangs and damage count, see
    :meth:`ResultEdit.apply`); ``--max-evaluations`` bounds the re-proof."""
    if result == "calibrated" and draw(st.integers(0, 3)) == 0:
        t = draw(st.sampled_from(VERIFY_TEXTS))
        return Case(["verify", "r.json"], {"r.json": t}, True, "verify", t[:40])
    edit = ResultEdit(
        result,
        draw(st.sampled_from(["hash", "field", "field", "delete", "truncate"])),
        draw(st.integers(0, 10**6)),
        draw(st.sampled_from(JSON_BAD)),
        draw(st.booleans()),
    )
    case = Case(["verify", "r.json", "--max-evaluations", "64"], {}, True, f"verify-{result}", str(edit)[:80])
    case.edit = edit
    if result == "dynamics":
        case.limit = VERIFY_DYNAMICS_SECONDS
    return case


def strategies(kinds: list[str] | None = None) -> dict[str, st.SearchStrategy[Case]]:
    """The case strategies by kind (all of them, or those named in ``kinds``)."""
    every = {
        "spec": spec_cases(),
        "observer": observer_cases(),
        "calibration": calibration_cases(),
        "dynamics": dynamics_cases(),
        "cli": st.one_of(cli_cases(), scheduler_cases()),
        "verify": verify_cases(),
        "verify-dynamics": verify_cases("dynamics"),
    }
    every["levers"] = levers_cases()
    unknown = sorted(set(kinds or ()) - set(every))
    if unknown:
        raise SystemExit(f"fuzz: unknown kind(s) {unknown}; known: {sorted(every)}")
    return {k: v for k, v in every.items() if not kinds or k in kinds}


def case_stream(seed: int, kinds: list[str] | None = None) -> Any:
    """The cases of ``seed``, in order, without end: the kinds in turn (case ``i`` is of kind
    ``i mod K``, so any K consecutive cases reach every entry point), each kind's cases in
    blocks of :data:`BLOCK` hypothesis draws (block ``b`` of kind ``j`` seeded
    ``(seed * 1_000_003 + b) * 16 + j``; no database, generation only): the same seed gives
    the same cases on every machine."""
    by_kind = list(strategies(kinds).values())

    def one_kind(j: int, strategy: st.SearchStrategy[Case]) -> Any:
        b = 0
        while True:
            yield from _block(strategy, (seed * 1_000_003 + b) * 16 + j)
            b += 1

    streams = [one_kind(j, s_) for j, s_ in enumerate(by_kind)]
    while True:
        for stream in streams:
            yield next(stream)


def _block(strategy: st.SearchStrategy[Case], block_seed: int) -> list[Case]:
    """:data:`BLOCK` cases of one seeded hypothesis run (generation only: nothing is run)."""
    block: list[Case] = []

    @hypothesis_seed(block_seed)
    @settings(
        max_examples=BLOCK,
        database=None,
        phases=[Phase.generate],
        deadline=None,
        suppress_health_check=list(HealthCheck),
    )
    @given(strategy)
    def draw(case: Case) -> None:
        block.append(case)

    draw()
    return block


# ------------------------------------------------------------------ running


def _prepare(work: Path, case: Case) -> None:
    for name, text in case.files.items():
        (work / name).write_text(text, encoding="utf-8")
    if case.edit is not None:
        text, case.must_refuse = case.edit.apply()
        (work / "r.json").write_text(text, encoding="utf-8")
    (work / "out.json").write_text("GOOD")
    (work / "regular_file").write_text("GOOD")
    (work / "existing_dir").mkdir()
    (work / "latin1.toml").write_bytes(b"[observer]\n# caf\xe9\n")
    (work / "big.toml").write_bytes(b"#" * (8 * 1024 * 1024))
    os.mkfifo(work / "fifo")
    (work / "link.json").symlink_to("out.json")


def _snapshot(work: Path) -> dict[str, Any]:
    out = {}
    for p in sorted(work.rglob("*")):
        st_ = os.lstat(p)
        kind = stat.S_IFMT(st_.st_mode)
        data = p.read_bytes() if stat.S_ISREG(st_.st_mode) else os.readlink(p) if stat.S_ISLNK(st_.st_mode) else None
        out[str(p.relative_to(work))] = (kind, data)
    return out


def run_case(case: Case, refuse_seconds: float = REFUSE_SECONDS) -> list[str]:
    """Findings of one case (empty: clean); a must-refuse run has ``refuse_seconds`` to exit."""
    findings = []
    devices = {d: os.stat(d).st_mode for d in ("/dev/null", "/dev/full") if os.path.exists(d)}
    with tempfile.TemporaryDirectory(prefix="rp-fuzz-") as tmp:
        work = Path(tmp)
        _prepare(work, case)
        before = _snapshot(work)
        limit = case.limit or (refuse_seconds if case.must_refuse else RUN_SECONDS)
        env = {**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"}
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            [sys.executable, "-m", "robustpiezo.cli", *case.argv],
            cwd=work,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        try:
            _, err_b = proc.communicate(timeout=limit)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            return [f"hang: still running after {limit:g} s"]
        elapsed = time.perf_counter() - t0
        err = err_b.decode("utf-8", "replace")
        try:
            os.killpg(proc.pid, 0)
            findings.append("leftover process: the run's process group is still alive")
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        if "Traceback" in err:
            findings.append("traceback: " + err.strip().splitlines()[-1][:200])
        if proc.returncode not in (0, 1, 2, 130):
            findings.append(f"exit {proc.returncode}")
        if proc.returncode == 2 and len([ln for ln in err.splitlines() if ln.strip()]) != 1:
            findings.append(f"error of {len(err.splitlines())} lines")
        if case.must_refuse and proc.returncode == 0:
            findings.append(f"accepted: exit 0 on input that must be refused ({elapsed:.1f} s)")
        after = _snapshot(work)
        temps = [k for k in after if Path(k).name.startswith(".") and k.endswith(".tmp")]
        if temps:
            findings.append(f"temporary files left: {temps}")
        for name, (kind, data) in before.items():
            if name not in after or after[name][0] != kind:
                findings.append(f"damaged: {name} replaced or removed")
            elif proc.returncode != 0 and after[name][1] != data:
                findings.append(f"damaged: {name} changed by a refused run")
        if proc.returncode != 0:
            new = sorted(set(after) - set(before))
            if new:
                findings.append(f"files left by a refused run: {new[:5]}")
    for d, mode in devices.items():
        if os.stat(d).st_mode != mode:
            findings.append(f"damaged: {d} is no longer the device it was")
    return findings


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=None, help="run the first N cases of the stream")
    parser.add_argument("--seconds", type=float, default=None, help="stop the stream after this long (s)")
    parser.add_argument("--seed", type=int, default=12, help="seed of the case stream (default %(default)s)")
    parser.add_argument(
        "--kinds", default=None, help="comma-separated kinds (default: all): " + ", ".join(strategies())
    )
    parser.add_argument("--quiet", action="store_true", help="print only the summary")
    parser.add_argument(
        "--refuse-seconds",
        type=float,
        default=REFUSE_SECONDS,
        help="time (s) a run that must be refused may take (default %(default)s; more on a loaded machine)",
    )
    args = parser.parse_args(argv)
    if args.cases is None and args.seconds is None:
        args.cases = 100
    kinds = args.kinds.split(",") if args.kinds else None
    counts: Counter[str] = Counter()
    found: list[tuple[Case, list[str]]] = []
    deadline = math.inf if args.seconds is None else time.monotonic() + args.seconds
    for i, case in enumerate(case_stream(args.seed, kinds)):
        if (args.cases is not None and i >= args.cases) or time.monotonic() >= deadline:
            break
        findings = run_case(case, args.refuse_seconds)
        counts["runs"] += 1
        counts[f"kind {case.kind}"] += 1
        for f in findings:
            counts[f.split(":")[0]] += 1
        if findings:
            found.append((case, findings))
            if not args.quiet:
                print(f"FINDING #{i} {case.argv} [{case.note}]: {findings}", flush=True)
    print(f"fuzz summary (seed {args.seed}): " + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    print(f"cases with findings: {len(found)}")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())
