"""Guards that make "refused before any work" a property of the code, not of a clock.

A test of a refusal used to time it (``perf_counter() - t0 < 1``): on a machine at load
8 such a limit can fail with no bug, and it says nothing about *what* was skipped. These
guards fail the test when the work itself starts:

- :func:`forbid`: the named functions of a module must not be called (the proof, the
  analysis, the Client): each call is recorded and raises, and the test asserts that
  nothing was recorded (a call swallowed by a broad ``except`` still fails the test);
- :func:`no_huge_expansion`: no exact rational is built from a number with a decimal
  exponent beyond ``10**4`` (``Fraction("1e999999999")`` builds a billion-digit
  integer: the hang that the exponent checks prevent);
- :func:`never_opened`: the paths are refused from their ``stat`` alone, never opened
  (a read of ``/dev/zero`` or an open of a fifo never ends);
- :class:`FakeClock`: a ``time`` module stand-in whose clock advances only when the
  test says so, for the time limits of the paver (a budget is checked in simulated
  seconds, so it holds at any load).
"""

from __future__ import annotations

import builtins
import os
from decimal import Decimal
from fractions import Fraction
from types import ModuleType
from typing import Any

import pytest

#: Decimal exponents (and integer bit lengths) beyond these are "huge": expanding them
#: exactly costs far more than any refusal may (10**10000 takes microseconds, 10**999999999
#: does not end in a test's lifetime). Far above the library's own limits (400 for a
#: decimal exponent, 1100 bits for an integer), so they flag the expansion, not a detail.
HUGE_EXPONENT = 10_000
HUGE_BITS = 100_000


class Forbidden(list):
    """The calls made to forbidden functions: ``(name, args)``; empty when the code kept off them."""


def forbid(monkeypatch: pytest.MonkeyPatch, module: ModuleType, *names: str) -> Forbidden:
    """Replace ``module.<name>`` for each name by a function that records its call and
    raises ``AssertionError``; returns the record (assert it is empty after the call)."""
    calls = Forbidden()
    for name in names:
        getattr(module, name)  # a typo in a name must not make the guard vacuous

        def refuse(*args: Any, _name: str = name, **kwargs: Any) -> Any:
            calls.append((_name, args))
            raise AssertionError(f"{module.__name__}.{_name} was called: the work started before the refusal")

        monkeypatch.setattr(module, name, refuse)
    return calls


def _huge(x: Any) -> bool:
    if isinstance(x, bool):
        return False
    if isinstance(x, int):
        return x.bit_length() > HUGE_BITS
    if isinstance(x, str):
        try:
            x = Decimal(x.strip().replace("_", ""))
        except ArithmeticError:
            return False  # not a decimal: Fraction parses it (or refuses it) cheaply
    if isinstance(x, Decimal):
        return x.is_finite() and bool(x) and abs(x.adjusted()) > HUGE_EXPONENT
    return False


def no_huge_expansion(monkeypatch: pytest.MonkeyPatch, *modules: ModuleType) -> Forbidden:
    """Replace ``Fraction`` in each module by a subclass that refuses (records and raises)
    to expand a huge number (:data:`HUGE_EXPONENT`); ``isinstance(x, Fraction)`` in those
    modules still holds for every real Fraction. Returns the record of refused expansions."""
    calls = Forbidden()

    class GuardedFraction(Fraction):
        @classmethod
        def __subclasshook__(cls, sub: type) -> bool:  # isinstance(real Fraction, GuardedFraction)
            return Fraction in sub.__mro__  # not issubclass: ABCMeta would come back here

        def __new__(cls, numerator: Any = 0, denominator: Any = None) -> Fraction:  # type: ignore[misc]
            if _huge(numerator) or _huge(denominator):
                calls.append(("Fraction", (str(numerator)[:40],)))
                raise AssertionError(f"Fraction({str(numerator)[:40]}...): a huge exact expansion was started")
            return Fraction(numerator, denominator)

    for module in modules:
        assert module.Fraction is Fraction, module  # the module uses the real one
        monkeypatch.setattr(module, "Fraction", GuardedFraction)
    return calls


def never_opened(monkeypatch: pytest.MonkeyPatch, *paths: str | os.PathLike[str]) -> Forbidden:
    """Make ``os.open`` and ``open`` refuse (record and raise ``AssertionError``) for each
    of ``paths``; other paths open as usual. Returns the record of refused opens."""
    calls = Forbidden()
    banned = {os.path.realpath(os.fspath(p)) for p in paths}
    real_os_open, real_open = os.open, builtins.open

    def check(path: Any) -> None:
        if isinstance(path, (str, bytes, os.PathLike)) and os.path.realpath(os.fsdecode(path)) in banned:
            calls.append(("open", (os.fsdecode(path),)))
            raise AssertionError(f"{os.fsdecode(path)} was opened: it should be refused from its stat alone")

    def guarded_os_open(path: Any, *args: Any, **kwargs: Any) -> int:
        check(path)
        return real_os_open(path, *args, **kwargs)

    def guarded_open(file: Any, *args: Any, **kwargs: Any) -> Any:
        check(file)
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(os, "open", guarded_os_open)
    monkeypatch.setattr(builtins, "open", guarded_open)
    return calls


class FakeClock:
    """A stand-in for the ``time`` module of a module under test: ``perf_counter``,
    ``monotonic``, ``time``, ``thread_time`` and ``process_time`` read one simulated clock
    (s) that moves only by :meth:`advance` or ``sleep`` (which returns at once)."""

    def __init__(self, start: float = 1000.0) -> None:
        self.now = start

    def advance(self, seconds: float) -> None:
        """Move the clock on by ``seconds`` (s, >= 0)."""
        assert seconds >= 0, seconds
        self.now += seconds

    def sleep(self, seconds: float) -> None:
        self.advance(seconds)

    def perf_counter(self) -> float:
        return self.now

    monotonic = thread_time = process_time = perf_counter

    def time(self) -> float:
        return 1.7e9 + self.now  # a wall clock: the same simulated seconds, another origin


#: The steps of ``robustpiezo verify`` that re-prove claims (each costs model
#: evaluations): a malformed result is refused before any of them runs.
PROOF_STEPS = (
    "_prepare",
    "_engine_batches",
    "verify_claim",
    "_verify_rows",
    "_verify_cells",
    "prove_rows",
    "prove_sides",
)


def forbid_proofs(monkeypatch: pytest.MonkeyPatch) -> Forbidden:
    """:func:`forbid` every step of :data:`PROOF_STEPS` in :mod:`robustpiezo.results`."""
    from robustpiezo import results

    return forbid(monkeypatch, results, *PROOF_STEPS)
