"""Scaffolding shared by several test modules (import it as ``helpers``: pytest puts
``tests/`` on ``sys.path``): the command line in a subprocess, the one-line refusal
check, a small valid design spec, the re-hash of an edited result and the dynamics
result of a tiny grid. The shared result fixtures are in ``tests/conftest.py``."""

from __future__ import annotations

import copy
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]


def run_cli(*argv: str, cwd: str | os.PathLike[str] | None = None, timeout: float = 120) -> tuple[int, str, str]:
    """``python -m robustpiezo.cli *argv`` in a subprocess (this checkout first on its
    path, figures headless): ``(exit status, stdout, stderr)``.

    ``timeout`` (s) is a hang guard only (an open of a fifo with no reader never
    returns); these commands end in seconds, and the start-up alone can take several
    on a machine at load 10."""
    proc = subprocess.run(
        [sys.executable, "-m", "robustpiezo.cli", *argv],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env={**os.environ, "PYTHONPATH": str(ROOT), "MPLBACKEND": "Agg"},
    )
    return proc.returncode, proc.stdout, proc.stderr


def one_line_error(status: int, err: str, *words: str) -> None:
    """A refusal as the brief wants it: exit 2, one line on stderr, no traceback, and
    each of ``words`` in that line."""
    assert status == 2, err
    assert "Traceback" not in err, err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    for w in words:
        assert w in lines[0], (w, lines[0])


#: A small valid design spec (TOML): two variables, two requirements, one tolerance.
SMALL_SPEC = """
name = "t"
[variables]
L = { range = ["5e-3", "30e-3"], eps = "1e-3", display = "mm" }
h = { range = ["50e-6", "300e-6"], eps = "10e-6", display = "um", sets = ["hah", "hal"] }
[[constraints]]
quantity = "y"
abs = true
at_least = "100e-6"
inputs = { u = "100" }
[[constraints]]
quantity = "f_r"
at_least = "400"
[parameters]
defaults = false
d31a = { rel = "0.10" }
"""


def rehashed(result: dict[str, Any]) -> dict[str, Any]:
    """A copy of ``result`` with its content hash recomputed (as a forger would)."""
    from robustpiezo import results

    r = copy.deepcopy(result)
    r["sha256"] = results.content_hash(r)
    return r


def tiny_dynamics_result(time_cells: int, frequency_cells: int) -> dict[str, Any]:
    """The real writer's dynamics result (:func:`robustpiezo.dynamics.result`) over the
    default tolerance box: ``time_cells`` step cells over one period, ``frequency_cells``
    Bode cells over half a decade each side of f_r, without the full-box refinement."""
    from robustpiezo import dynamics, model
    from robustpiezo.bounds import bound
    from robustpiezo.uncertainty import ToleranceSet

    ts = ToleranceSet.defaults()
    b = ts.to_box()
    settings = dynamics.DynamicsSettings(
        periods=1.0, time_cells=time_cells, frequency_cells=frequency_cells, decades=0.5, sine_cells=0
    )
    me = dynamics.modal_enclosure(b)
    modal = {
        name: bound(model.QUANTITIES[name].func, {k: v for k, v in b.items() if k in dynamics._reads(name)})
        for name, _ in dynamics.MODAL_TABLE
    }
    wr = float(me.omega_r.outer.mid())
    f_r = wr / (2 * math.pi)
    step = dynamics.step_tube(b, 2 * math.pi / wr, time_cells, "100", modal=me, refine_above=math.inf)
    gain, phase = dynamics.frequency_envelope(
        b, f_r / 10**0.5, f_r * 10**0.5, frequency_cells, modal=me, refine_above=math.inf
    )
    report = dynamics.DynamicsReport(modal, step, gain, phase, settings)
    return dynamics.result(report, b, ts.uncertain_names())
