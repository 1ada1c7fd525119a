"""Progress lines on stderr: the fraction of a stage done and an estimate of the time left.

A long command (``robustpiezo design`` on a fine query) runs in stages: the paving's
levels, its sub-paving tasks, the final refinement, the nominal paving, the writing of
the result (the outside proofs, then the files). Each stage gets one :class:`Progress`,
which rewrites one line (``\\r``) on its stream, at most every ``every`` seconds of its
clock, and ends it with the stage's total time. The clock is a parameter, so the
estimates are tested with a fake clock, never by timing.

Estimates (all labelled "about": they extrapolate, they do not bound):

* :func:`linear_left`: the work left at the rate so far (``elapsed * (1 - f) / f``), for
  stages made of similar pieces (tasks, refinement chunks, bytes written);
* :func:`levels_left`: the paving's levels, whose cost grows with the frontier: the
  boxes of the levels still to come, from the frontier's growth over the last level and
  the bisections its boxes still need to reach ``eps`` (a geometric series), at the
  last level's time per box.

Progress goes to stderr only (never into a JSON written to stdout); ``robustpiezo design``
and ``robustpiezo verify`` show it when stderr is a terminal or with ``--progress``
(:func:`wanted`). A closed stderr ends the lines, never the command.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

import numpy as np

__all__ = ["Progress", "counter", "format_duration", "levels_left", "linear_left", "remaining_bisections", "wanted"]


def format_duration(seconds: float | None) -> str:
    """``"45 s"``, ``"3 min 05 s"``, ``"2 h 10 min"``; ``"?"`` when unknown."""
    if seconds is None or not math.isfinite(seconds) or seconds < 0:
        return "?"
    s = round(seconds)
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s // 3600} h {s % 3600 // 60:02d} min"


def linear_left(elapsed: float, fraction: float) -> float | None:
    """Seconds left when ``fraction`` (0..1) of the work took ``elapsed`` s and the rest
    goes at the same rate; None before anything is done."""
    if not fraction > 0:
        return None
    return elapsed * (1.0 - min(fraction, 1.0)) / fraction


def remaining_bisections(lo: np.ndarray, hi: np.ndarray, eps: np.ndarray) -> int:
    """Bisections a typical (median) box of ``lo, hi`` (``(n, d)``, SI) still needs before
    every variable is at its ``eps`` (``inf`` for a variable never cut): the levels left."""
    if lo.shape[0] == 0:
        return 0
    finite = np.isfinite(eps) & (eps > 0)
    if not finite.any():
        return 0
    w = (hi - lo)[:, finite] / eps[finite]
    with np.errstate(divide="ignore"):
        cuts = np.ceil(np.log2(np.maximum(w, 1.0)))
    return int(np.median(cuts.sum(axis=1)))


def levels_left(
    frontier: int, previous: int, seconds_per_box: float, levels: int, dims: int = 1
) -> tuple[float, float]:
    """(boxes, seconds) of the paving's levels to come, estimated.

    ``frontier``: boxes of the next level; ``previous``: those of the level just done;
    ``levels``: the bisections still needed (:func:`remaining_bisections`); ``dims``: the
    variables being bisected. The frontier is taken to keep growing by its last ratio
    ``r`` for ``levels`` levels: ``frontier * (1 + r + ... + r**(levels - 1))`` boxes at
    ``seconds_per_box`` each. ``r`` is kept in ``[1/2, 2**((dims - 1) / dims)]``: the
    boundary of a ``dims``-dimensional set crosses about ``2**(dims - 1)`` of the ``2**dims``
    boxes a box becomes after one cut in every variable (the early levels, where most of
    the box is still undecided, grow faster, but they are the cheap ones)."""
    if frontier <= 0 or levels <= 0:
        return 0.0, 0.0
    top = 2.0 ** ((dims - 1) / dims) if dims >= 1 else 1.0
    r = min(top, max(0.5, frontier / previous)) if previous > 0 else 1.0
    boxes = frontier * (levels if abs(r - 1.0) < 1e-12 else (r**levels - 1.0) / (r - 1.0))
    return boxes, boxes * seconds_per_box


def wanted(asked: bool) -> bool:
    """Whether a command shows progress lines: ``asked`` (``--progress``), or stderr is a
    terminal (a closed or missing stderr is not one)."""
    if asked:
        return True
    try:
        return bool(sys.stderr is not None and sys.stderr.isatty())
    except (OSError, ValueError):
        return False


class Progress:
    """One stage's progress line: ``label: 42.0 %  detail  about 1 min 05 s left  (12.3 s)``.

    ``stream``: where the line goes (default ``sys.stderr``, looked up at each write; a
    stream that is closed or fails ends the lines, never the command);
    ``clock``: seconds (default :func:`time.monotonic`); ``every``: the least time between
    two lines (the first update and :meth:`close` always show).
    """

    def __init__(
        self,
        label: str,
        *,
        stream: TextIO | None = None,
        clock: Callable[[], float] = time.monotonic,
        every: float = 0.5,
    ) -> None:
        self.label = label
        self._stream = stream
        self.clock = clock
        self.every = every
        self.start = clock()
        self._last: float | None = None
        self._width = 0
        self._broken = False
        self.closed = False
        self.lines: list[str] = []  # every line shown (what a test reads)

    @property
    def stream(self) -> TextIO | None:
        return self._stream if self._stream is not None else sys.stderr

    @property
    def elapsed(self) -> float:
        return self.clock() - self.start

    def _show(self, text: str, end: str = "") -> None:
        pad = " " * max(0, self._width - len(text))
        self._width = len(text)
        self.lines.append(text)
        stream = self.stream
        if stream is None or self._broken:  # stderr closed at start (sys.stderr is None)
            return
        try:
            print("\r" + text + pad, end=end, file=stream, flush=True)
        except (OSError, ValueError):
            # a closed stderr (EBADF, EPIPE, a closed file object): the lines are
            # informative, the command goes on without them
            self._broken = True

    def update(self, fraction: float, detail: str = "", left: float | None = None, *, force: bool = False) -> bool:
        """Show ``fraction`` (0..1) of the stage done; ``left``: seconds left when the
        caller estimates better than :func:`linear_left`. Returns whether a line was shown."""
        now = self.clock()
        if not force and self._last is not None and now - self._last < self.every:
            return False
        self._last = now
        elapsed = now - self.start
        f = min(1.0, max(0.0, fraction))
        if left is None:
            left = linear_left(elapsed, f)
        parts = [f"{self.label}: {100 * f:5.1f} %"]
        if detail:
            parts.append(detail)
        parts.append(f"about {format_duration(left)} left")
        self._show("  ".join(parts) + f"  ({elapsed:.1f} s)")
        return True

    def count(self, done: int, total: int, unit: str = "", detail: str = "", *, force: bool = False) -> bool:
        """``done`` of ``total`` pieces (tasks, boxes, bytes), time left at the rate so far."""
        text = f"{done}/{total}{' ' + unit if unit else ''}"
        return self.update(done / total if total else 1.0, f"{text}  {detail}".strip(), force=force)

    def close(self, detail: str = "") -> None:
        """End the line: the stage's total time."""
        text = f"{self.label}: done in {self.elapsed:.1f} s" + (f"  {detail}" if detail else "")
        self.closed = True
        self._show(text, end="\n")


def counter(label: str, unit: str = "", **kw: Any) -> Callable[[int, int], None]:
    """A ``progress(done, total)`` callback drawing one :class:`Progress` line (``kw``:
    its ``stream``, ``clock``, ``every``), ended when ``done`` reaches ``total``. The
    :class:`Progress` is the callback's ``line`` attribute (what a test reads)."""
    line = Progress(label, **kw)

    def report(done: int, total: int) -> None:
        if line.closed:
            return
        line.count(done, total, unit, force=done >= total)
        if done >= total:
            line.close()

    report.line = line  # type: ignore[attr-defined]
    return report
