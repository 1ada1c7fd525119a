"""Suite-wide test plumbing: counts that tests report, printed once in pytest's summary.

The soundness campaign, the libm rounding measurement and the ITF1788 conformance
table report what they checked (pairs, escapes, ulps, cases). Printing from a test
lands in the middle of pytest's progress line; instead a test calls the ``report``
fixture, which stores the text with ``record_property`` (so it also reaches a
``--junitxml`` file), and :func:`pytest_terminal_summary` prints every stored text
in a section of its own after the run.
"""

from __future__ import annotations

import signal
from collections.abc import Callable

import pytest

# A suite started in the background by a non-interactive shell inherits SIGINT ignored
# (POSIX shells do that to background jobs when job control is off), and so would every
# interpreter it starts; the Ctrl-C tests need Python's usual KeyboardInterrupt, here
# and in their subprocesses (an exec resets a handler, never an ignored signal).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

REPORT_KEY = "robustpiezo_report"


@pytest.fixture
def report(record_property: Callable[[str, object], None]) -> Callable[[str], None]:
    """``report(text)``: show ``text`` (one or more lines) in the summary of the run."""

    def add(text: str) -> None:
        record_property(REPORT_KEY, text.strip("\n"))

    return add


def pytest_terminal_summary(terminalreporter: pytest.TerminalReporter) -> None:
    texts: list[tuple[str, str]] = []
    for reports in terminalreporter.stats.values():
        for rep in reports:
            if getattr(rep, "when", None) != "call":
                continue
            texts.extend((rep.nodeid, v) for k, v in getattr(rep, "user_properties", ()) if k == REPORT_KEY)
    if not texts:
        return
    terminalreporter.section("what the soundness, rounding and conformance tests checked")
    for _, text in sorted(texts):
        for line in text.splitlines():
            terminalreporter.write_line(line)


_ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True, scope="session")
def _nothing_written_into_the_repository():
    """The suite writes only into temporary directories: a file left in the
    repository's root (a figure drawn under its default name into the working
    directory, say) fails the run."""
    before = {p.name for p in _ROOT.iterdir()}
    yield
    caches = {".pytest_cache", ".hypothesis", ".ruff_cache", "__pycache__"}
    new = sorted({p.name for p in _ROOT.iterdir()} - before - caches)
    assert not new, f"the test suite wrote into the repository root: {new}"


@pytest.fixture(scope="session")
def cal_result(tmp_path_factory):
    """A calibrated-observer result written by ``observer --calibration default --json``
    (T = 1 s, |y| <= 100 µm, spec 5 µm), loaded; shared by the verify tests (read only:
    a test that edits it edits a deep copy)."""
    from robustpiezo import cli, results

    d = tmp_path_factory.mktemp("cal")
    cfg = d / "obs.toml"
    cfg.write_text('[observer]\nymax = "100e-6"\nT = 1\nspec = "5e-6"\nhorizon_max = 100\nt_tol = 1\n')
    path = d / "cal.json"
    argv = ["observer", "--config", str(cfg), "--calibration", "default", "--no-plot", "--json", str(path)]
    assert cli.main(argv) == 0  # (--no-plot: no figure left in the working directory)
    return results.load_result(path)
