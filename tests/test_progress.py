"""Progress lines: the fraction done and the time left, with a fake clock (never timed)."""

from __future__ import annotations

import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from robustpiezo import design, paving
from robustpiezo.progress import Progress, format_duration, levels_left, linear_left, remaining_bisections

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.filterwarnings("ignore::robustpiezo.errors.DepolarizationWarning")


class Clock:
    """A clock that moves only when told."""

    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_constant_rate_work_gets_the_true_time_left():
    clock, out = Clock(), io.StringIO()
    line = Progress("stage", stream=out, clock=clock, every=0.0)
    for done in range(1, 11):  # ten equal pieces of 2 s each
        clock.t += 2.0
        line.count(done, 10, "pieces")
        # the work left really takes 2 s a piece: the estimate says so
        assert f"about {format_duration(2.0 * (10 - done))} left" in line.lines[-1], line.lines[-1]
        assert f"{100 * done / 10:5.1f} %" in line.lines[-1]
    line.close()
    assert line.lines[-1] == "stage: done in 20.0 s"
    text = out.getvalue()
    assert text.count("\r") == 11 and text.endswith("\n") and "\n" not in text[:-1]


def test_lines_are_throttled_by_the_clock_and_padded():
    clock, out = Clock(), io.StringIO()
    line = Progress("s", stream=out, clock=clock, every=0.5)
    assert line.update(0.1, "a long detail text")  # the first update always shows
    clock.t += 0.2
    assert not line.update(0.2)
    clock.t += 0.4
    assert line.update(0.3)
    assert line.update(0.31, force=True)
    assert len(line.lines) == 3
    # a shorter line blanks the rest of the longer one before it
    shown = out.getvalue().split("\r")
    assert len(shown[2]) == len(shown[1]) and shown[2].rstrip() == line.lines[1]


def test_unknown_time_left_is_a_question_mark():
    line = Progress("s", stream=io.StringIO(), clock=Clock())
    line.update(0.0)
    assert "about ? left" in line.lines[-1]
    assert linear_left(5.0, 0.0) is None and linear_left(5.0, 0.25) == 15.0
    assert [format_duration(x) for x in (None, math.inf, -1, 0.4, 59.6, 61, 3599, 7260)] == [
        "?",
        "?",
        "?",
        "0 s",
        "1 min 00 s",
        "1 min 01 s",
        "59 min 59 s",
        "2 h 01 min",
    ]


def test_levels_left_is_the_geometric_series_of_the_frontier():
    # a frontier that stays the same: levels x frontier boxes
    assert levels_left(1000, 1000, 1e-3, 5, dims=2) == (5000.0, 5.0)
    # growing by 1.2 a level: 1000 (1 + 1.2 + 1.44)
    boxes, seconds = levels_left(1000, 1000 / 1.2, 2e-3, 3, dims=2)
    assert boxes == pytest.approx(1000 * (1 + 1.2 + 1.44)) and seconds == pytest.approx(2e-3 * boxes)
    # faster growth is capped at a boundary's: 2**(1/2) a level in 2-D, 1 (no growth) in 1-D
    boxes, _ = levels_left(400, 100, 1.0, 4, dims=2)
    assert boxes == pytest.approx(sum(400 * math.sqrt(2) ** k for k in range(4)))
    assert levels_left(400, 100, 1.0, 4, dims=1)[0] == 1600
    assert levels_left(0, 100, 1.0, 4) == (0.0, 0.0) and levels_left(10, 5, 1.0, 0) == (0.0, 0.0)


def test_remaining_bisections_counts_the_halvings_to_eps():
    eps = np.array([1.0, 0.5, np.inf])
    lo = np.zeros((3, 3))
    hi = np.array([[8.0, 0.5, 9.0], [8.0, 2.0, 9.0], [1.0, 0.5, 9.0]])  # 3 + 0, 3 + 2, 0 + 0
    assert remaining_bisections(lo, hi, eps) == 3  # the median box
    assert remaining_bisections(lo[:0], hi[:0], eps) == 0


def test_paving_reports_each_stage_with_a_fake_clock():
    clock = Clock()
    shown: list[Progress] = []

    def make(label: str) -> Progress:
        clock.t += 1.0  # each stage starts a second after the last
        p = Progress(label, stream=io.StringIO(), clock=clock, every=0.0)
        shown.append(p)
        return p

    problem = design.load(None).problem()
    pv = paving.pave(problem, workers=1, progress=make)
    labels = [p.label for p in shown]
    assert labels[:2] == ["robust paving", "robust final refinement"]
    assert "nominal paving" in labels
    for p in shown:
        assert p.lines[-1].startswith(f"{p.label}: done in"), p.lines
        fractions = [float(x.split(": ", 1)[1].split(" %")[0]) for x in p.lines[:-1]]
        assert all(0.0 <= f <= 100.0 for f in fractions)
    refine = shown[1]
    n = pv.counts["boundary"]
    assert refine.lines[-2].startswith("robust final refinement: 100.0 %")
    # each final box leaves at most one boundary piece, and no other boxes are boundary here
    assert int(refine.lines[-2].split("/")[1].split()[0]) >= n
    levels = shown[0].lines[:-1]
    assert any("level" in x and "frontier" in x for x in levels)


def test_progress_goes_to_stderr_never_into_the_json_on_stdout():
    argv = ["design", "--eps", "L=0.4e-3", "--eps", "h=2e-6", "--workers", "1", "--json", "-", "--progress"]
    proc = subprocess.run(
        [sys.executable, "-m", "robustpiezo.cli", *argv],
        cwd=ROOT,
        capture_output=True,  # bytes: text mode would turn the lines' \r into \n
        timeout=300,
        check=False,
    )
    out, err = proc.stdout.decode(), proc.stderr.decode()
    assert proc.returncode == 0, err
    result = json.loads(out)  # nothing else on stdout
    assert result["kind"] == "paving" and "\r" not in out and "about" not in out
    assert "\rrobust paving: done in" in err and "left" in err and "\rnominal final refinement: 100.0 %" in err


def test_design_shows_progress_only_on_a_terminal_unless_asked(monkeypatch):
    from robustpiezo import cli

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    argv = ["design", "--eps", "L=0.4e-3", "--eps", "h=2e-6", "--workers", "1"]
    cases = ((Terminal(), [], True), (io.StringIO(), [], False), (io.StringIO(), ["--progress"], True))
    for stream, extra, shown in cases:
        monkeypatch.setattr(sys, "stderr", stream)
        monkeypatch.setattr(sys, "stdout", io.StringIO())
        assert cli.main([*argv, *extra]) == 0
        assert ("robust paving: done in" in stream.getvalue()) == shown, (extra, stream.getvalue()[:200])


def test_a_closed_stream_ends_the_lines_not_the_command():
    closed = io.StringIO()
    closed.close()
    p = Progress("writing", stream=closed, clock=Clock(), every=0.0)
    assert p.update(0.5, force=True)  # no ValueError: the line is dropped, the work goes on
    p.close()
    assert p.lines[-1].startswith("writing: done in")


def test_verify_reports_the_boxes_proved_with_a_fake_clock(tmp_path):
    from robustpiezo import cli, results
    from robustpiezo.paving import storage
    from robustpiezo.progress import counter

    path = tmp_path / "c.json"
    assert cli.main(["design", "--eps", "L=0.4e-3", "--eps", "h=2e-6", "--workers", "1", "--json", str(path)]) == 0
    data = results.load_result(path)
    side = storage.read_side_file(data, path)
    arrays = side.arrays if side is not None else {}
    clock = Clock()
    line = counter("verify", "boxes", stream=io.StringIO(), clock=clock, every=0.0)
    calls: list[tuple[int, int]] = []

    def report(done: int, total: int) -> None:
        clock.t += 1.0  # a second per report
        calls.append((done, total))
        line(done, total)

    assert results.verify(data, where=str(path), arrays=arrays, progress=report).ok
    # the work, counted here from the stored result: a row of a rows claim is a box, any other claim one
    boxes = [
        len(arrays[c["rows"]["payload"]] if c["rows"]["payload"] in arrays else data["payload"][c["rows"]["payload"]])
        if "rows" in c
        else 1
        for c in data["claims"]
    ]
    total = sum(boxes)
    assert {t for _, t in calls} == {total} and total > len(data["claims"])
    done = [d for d, _ in calls]
    assert done[0] == 0 and done[-1] == total and done == sorted(done)
    assert len(set(done)) > len(data["claims"])  # inside a claim too (chunks of rows), not only between
    shown = line.line.lines
    assert shown[-1].startswith("verify: done in") and shown[-2].startswith("verify: 100.0 %")
    assert f"{total}/{total} boxes" in shown[-2] and "about 0 s left" in shown[-2]


def test_verify_shows_progress_only_on_a_terminal_unless_asked(monkeypatch, tmp_path):
    from robustpiezo import cli

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    path = tmp_path / "c.json"
    assert cli.main(["design", "--eps", "L=0.4e-3", "--eps", "h=2e-6", "--workers", "1", "--json", str(path)]) == 0
    for stream, extra, shown in (
        (Terminal(), [], True),
        (io.StringIO(), [], False),
        (io.StringIO(), ["--progress"], True),
    ):
        monkeypatch.setattr(sys, "stderr", stream)
        out = io.StringIO()
        monkeypatch.setattr(sys, "stdout", out)
        assert cli.main(["verify", str(path), *extra]) == 0
        assert ("verify: done in" in stream.getvalue()) == shown, (extra, stream.getvalue()[:200])
        assert "\r" not in out.getvalue() and "VERIFIED" in out.getvalue()  # stdout: the report only
