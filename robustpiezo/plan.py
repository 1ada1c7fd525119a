"""Query-specialised evaluation plans: a model quantity recorded once, replayed per batch.

The set-inversion engine evaluates one model quantity thousands of times on batches of
boxes of ONE query: the design variables and uncertain parameters change from batch to
batch, the fixed parameters (materials, drive voltage, the thin parameters of a plain
query) never do. The direct evaluation recomputes everything that depends only on the
fixed parameters on every batch (``1/s11a``, the compliance ratios, ``lambda1^2``, the
rounding of the decimal constants), builds the layer stack and runs the parameter and
drive-field checks. A :class:`Plan` is the same physics with that work done once.

How a plan is made (:func:`record`)
-----------------------------------
The generic physics (written once over number kinds, :mod:`robustpiezo.numeric`) runs
once on a mapping whose design variables and uncertain parameters are :class:`Tracer`
values (a recording number kind) and whose fixed parameters are the query's own values.

- An operation whose operands are all fixed values is not seen by the recorder at all:
  Python runs it, right there, with the very kernel operation the direct evaluation
  runs, on the very same operands, so its result (a folded constant) is bit for bit the
  value the direct evaluation computes on every batch. Folding therefore changes no
  rounding: nothing is reordered, re-associated or rewritten; the plan runs exactly the
  direct evaluation's operations, in its order, minus the repeated ones.
- An operation with a tracer operand becomes a node: the Python operator or
  :mod:`robustpiezo.numeric` function, its operands in their positions (a tracer's node
  or a constant). Replaying ``operator.mul(a, b)`` is the expression ``a * b`` of the
  physics, with Python's operator dispatch deciding between ``a.__mul__`` and
  ``b.__rmul__`` exactly as it does in the direct evaluation.
- Identical nodes (same function, same operand nodes, same constant bits) are merged:
  the kernel is deterministic, so computing the value once gives the same bits as
  computing it twice. Nodes the output does not read (the drive-field check's fields)
  are dropped.
- Constants typed by ``numeric.constant(value, *like)`` with a tracer among ``like``
  take the enclosure ``Interval._make(lo, hi)``: what both the kernel's ``Interval`` kind
  and its interval AD kind give. A plan replays on those two kinds only (anything else
  is evaluated directly).

What a plan replays on, and why it is sound
-------------------------------------------
``plan(p)`` takes the paving's mapping: the same keys, the same fixed values (checked by
identity, or equal bits, on every call; otherwise the direct evaluation runs), and the
variables and uncertain parameters as kernel ``Interval`` arrays or interval AD numbers
(:class:`robustpiezo.autodiff.IntervalDual`). It runs the recorded nodes on them: the
same kernel operations on the same enclosures as the direct evaluation (the natural
interval evaluation, or the AD rules for the mean-value form and the monotonicity
tests), so every enclosure the engine gets is the one it got before, bit for bit, and
the inclusion property of the kernel is the whole soundness argument, unchanged.

What the plan does not do per batch are the checks. While recording, every tracer
carries its enclosure over the query's hull (the design box times the uncertain box, the
fixed values): the checks of the physics (``require_positive`` and its siblings, the
drive-field warning, the sensor's sensitivity) read those enclosures once. Each is a
predicate "every value the enclosure holds satisfies C" (or a warning when some value may
exceed a limit); every point of every batch lies in the hull, so its true value lies in
the hull's enclosure and satisfies C: the formulas downstream, which need C of the true
values only, hold on every batch (a check that fails on the hull makes the recording
fail: no plan, the direct evaluation with its per-call checks runs). A warning is given
once, for the hull. For the +, -, *, /, integer powers and square roots (directed or
correct rounding: monotone, so inclusion isotone) of the geometry and material chain, a
batch's own enclosure lies inside the hull's, so its check would have passed too and the
engine sees the same outcome. Any other reading of a tracer's value (a branch on an
enclosure, a truth value, a shape) refuses the recording, so a plan never freezes a
decision the direct evaluation takes per batch; and a new plan is compared, bit for bit,
with the direct evaluation on sample boxes of the hull (intervals and AD numbers) before
it is used.

Rows seen before (:class:`_RowMemo`)
------------------------------------
Folding alone saves little on a design query: the design variables (the thicknesses)
enter nearly every node of the stack's formulas (2-D plain query: 65 operations per
evaluation directly, 57 planned). What repeats is the rows: the faces and corners of
neighbouring boxes, and of a box and its children, share their bounds. The nodes whose
leaves all lie in a small set (the thicknesses: the stack's rigidity and lever arms) are
a region that keeps the rows it computed (keyed by the bits of the rows' bounds) and
computes only rows not seen before: on the 2-D plain query 7.9 operations per evaluated
row instead of 65 (``benchmarks/plan_ops.py``), with the same bits (the kernel is
elementwise). Interval AD numbers (the derivative enclosures) are replayed plainly.

Why a recorded plan and not a second formula: the physics stays written once, and the
plan runs its operations, so the rounding argument stays the kernel's. ``identities=True``
(off by default) also leaves out ``0 + x`` and ``1 * x`` (exact: an ulp tighter per
left-out operation, no longer the direct evaluation's bits; on the 4-D robust query it
changes which boxes are inside).

Plans are a per-process cache (:func:`cached_plan`); the plain data they are built from
(a :class:`~robustpiezo.paving.problem.ModelQuantity` and the query's hull) is what
travels to worker processes, and a plan pickles as that data (rebuilt where it lands).
"""

from __future__ import annotations

import operator
import struct
import sys
import threading
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from . import numeric
from .autodiff import IntervalDual, seed
from .intervals import Interval

__all__ = ["Plan", "PlanRefusedError", "Tracer", "cached_plan", "record"]


class PlanRefusedError(Exception):
    """The recording read a tracer's value for something other than a check (a branch,
    a truth value, a shape): the quantity is evaluated directly."""


class _Tape:
    """The nodes of one recording: ``nodes[k] = (fn, operands)``, an operand being
    ``("n", node index)`` or ``("c", constant)``; leaves have ``fn = None``."""

    def __init__(self, identities: bool = False) -> None:
        self.identities = identities
        self.nodes: list[tuple[Any, tuple[tuple[str, Any], ...]]] = []
        self.tracers: list[Tracer] = []
        self.memo: dict[Any, Tracer] = {}
        self.keep: list[Any] = []  # constants keyed by id stay alive (ids not reused)
        #: why the recording is refused (set before raising, so that a caller of the
        #: physics that catches the exception cannot hide it)
        self.refused: str | None = None

    def refuse(self, why: str) -> PlanRefusedError:
        self.refused = self.refused or why
        return PlanRefusedError(why)

    def leaf(self, name: str, value: Any) -> Tracer:
        t = Tracer(self, len(self.nodes), value)
        self.nodes.append((None, (("c", name),)))
        self.tracers.append(t)
        return t

    def apply(self, fn: Callable[..., Any], *args: Any) -> Tracer:
        """The node ``fn(*args)`` (merged with an identical one); its value over the hull
        is ``fn`` of the operands' hull values, the same kernel operation."""
        ops = tuple(("n", a.node) if isinstance(a, Tracer) and a.tape is self else ("c", a) for a in args)
        if any(isinstance(a, Tracer) and a.tape is not self for a in args):
            raise self.refuse("tracers of two recordings mixed")
        if self.identities:
            same = _identity(fn, args)
            if same is not None:
                return same
        key = (fn, tuple(o[1] if o[0] == "n" else _constant_key(o[1], self.keep) for o in ops))
        hit = self.memo.get(key)
        if hit is not None:
            return hit
        value = fn(*(a.value if isinstance(a, Tracer) else a for a in args))
        t = Tracer(self, len(self.nodes), value)
        self.nodes.append((fn, ops))
        self.tracers.append(t)
        self.memo[key] = t
        return t


def _exact_number(c: Any) -> float | None:
    """The real number a constant is exactly (a Python or numpy number, or a thin scalar
    ``Interval``), or None."""
    if isinstance(c, (bool, np.bool_)):
        return None
    if isinstance(c, (int, float, np.integer, np.floating)):
        return float(c) if float(c) == c else None
    if isinstance(c, Interval) and c.shape == () and float(c.lo) == float(c.hi):
        return float(c.lo)
    return None


def _identity(fn: Any, args: tuple[Any, ...]) -> Tracer | None:
    """The operand ``x`` of ``0 + x``, ``x + 0``, ``x - 0``, ``1 * x``, ``x * 1``, ``x / 1``
    (``x`` a tracer, the other operand exactly that number): the exact result of the
    operation is ``x`` itself, so ``x``'s enclosure encloses it; the kernel's result is
    ``x`` rounded outward once more (an ulp wider; AD numbers: the same partials). Used
    only with ``identities=True`` (:func:`record`): tighter than the direct evaluation,
    never by reordering or re-associating a rounded operation (none is left out that
    rounds anything: each of these is exact)."""
    if len(args) != 2:
        return None
    a, b = args
    if fn is operator.add or fn is operator.sub:
        if isinstance(a, Tracer) and _exact_number(b) == 0.0:
            return a
        if fn is operator.add and isinstance(b, Tracer) and _exact_number(a) == 0.0:
            return b
    elif fn is operator.mul:
        if isinstance(a, Tracer) and _exact_number(b) == 1.0:
            return a
        if isinstance(b, Tracer) and _exact_number(a) == 1.0:
            return b
    elif fn is operator.truediv and isinstance(a, Tracer) and _exact_number(b) == 1.0:
        return a
    return None


def _constant_key(c: Any, keep: list[Any]) -> Any:
    """A key equal for constants that give the same kernel results: the type and the
    bits (``-0.0`` and ``0.0`` differ), or the object's identity."""
    if isinstance(c, Interval):
        return ("I", c.lo.dtype.str, c.shape, np.asarray(c.lo).tobytes(), np.asarray(c.hi).tobytes())
    if isinstance(c, float):
        return (type(c).__name__, struct.pack("<d", c))
    if isinstance(c, (int, np.integer)) and not isinstance(c, (bool, np.bool_)):
        return (type(c).__name__, int(c))
    if isinstance(c, np.ndarray):
        return ("a", c.dtype.str, c.shape, c.tobytes())
    keep.append(c)
    return ("o", id(c))


def _validation_codes() -> frozenset[Any]:
    """The code objects of the physics' checks: the only callers allowed to read a
    tracer's enclosure (predicates that raise or warn and compute nothing)."""
    from .physics import _checks, actuation, sensing

    return frozenset(
        f.__code__
        for f in (
            _checks.require_positive,
            _checks.require_nonnegative,
            _checks.require_finite,
            _checks.require_below,
            _checks.warn_if_above,
            actuation.check_drive_field,
            sensing.require_sensitive,
        )
    )


_VALIDATION: frozenset[Any] | None = None


def _pass_through_codes() -> frozenset[Any]:
    from .physics import _checks

    return frozenset({numeric.bounds.__code__, _checks.bounds.__code__, _checks._show.__code__})


_PASS_THROUGH: frozenset[Any] | None = None


def _tracer_bounds(t: Tracer) -> tuple[Any, Any]:
    """The enclosure over the hull, for a check; any other caller refuses the recording."""
    global _VALIDATION, _PASS_THROUGH
    if _VALIDATION is None:
        _VALIDATION, _PASS_THROUGH = _validation_codes(), _pass_through_codes()
    frame = sys._getframe(1)
    while frame is not None and frame.f_code in _PASS_THROUGH:  # type: ignore[operator]
        frame = frame.f_back
    if frame is None or frame.f_code not in _VALIDATION:
        where = "?" if frame is None else frame.f_code.co_name
        raise t.tape.refuse(f"the physics reads the enclosure of a recorded value in {where}()")
    return numeric.bounds(t.value)


class Tracer:
    """A recorded value: its node in the tape and its enclosure over the query's hull.

    Supports what the physics is written with (``+ - * /``, integer ``**``, the
    :mod:`robustpiezo.numeric` functions); a truth value, a comparison or a conversion
    refuses the recording (:class:`PlanRefusedError`)."""

    __slots__ = ("node", "tape", "value")
    __array_ufunc__ = None  # numpy and the kernel defer to the reflected operators
    __array_priority__ = 40

    def __init__(self, tape: _Tape, node: int, value: Any) -> None:
        self.tape = tape
        self.node = node
        self.value = value

    def __repr__(self) -> str:  # what a check's message shows: the hull's enclosure
        return repr(self.value)

    def _refuse(self, *_a: Any) -> Any:
        raise self.tape.refuse("the physics takes a truth value, comparison or conversion of a recorded value")

    __bool__ = __float__ = __int__ = __index__ = __len__ = __iter__ = _refuse
    __lt__ = __le__ = __gt__ = __ge__ = __eq__ = __ne__ = _refuse
    __hash__ = None  # type: ignore[assignment]

    def __getattr__(self, name: str) -> Any:  # .shape, .lo, ...: a reading of the value
        if name.startswith("__"):  # a protocol probe (hasattr): not there
            raise AttributeError(name)
        raise self.tape.refuse(f"the physics reads .{name} of a recorded value")

    def __add__(self, o: Any) -> Tracer:
        return self.tape.apply(operator.add, self, o)

    def __radd__(self, o: Any) -> Tracer:
        return self.tape.apply(operator.add, o, self)

    def __sub__(self, o: Any) -> Tracer:
        return self.tape.apply(operator.sub, self, o)

    def __rsub__(self, o: Any) -> Tracer:
        return self.tape.apply(operator.sub, o, self)

    def __mul__(self, o: Any) -> Tracer:
        return self.tape.apply(operator.mul, self, o)

    def __rmul__(self, o: Any) -> Tracer:
        return self.tape.apply(operator.mul, o, self)

    def __truediv__(self, o: Any) -> Tracer:
        return self.tape.apply(operator.truediv, self, o)

    def __rtruediv__(self, o: Any) -> Tracer:
        return self.tape.apply(operator.truediv, o, self)

    def __pow__(self, o: Any) -> Tracer:
        return self.tape.apply(operator.pow, self, o)

    def __rpow__(self, o: Any) -> Tracer:
        return self.tape.apply(operator.pow, o, self)

    def __neg__(self) -> Tracer:
        return self.tape.apply(operator.neg, self)

    def __pos__(self) -> Tracer:
        return self.tape.apply(operator.pos, self)


def _unary(fn: Callable[[Any], Any]) -> Callable[[Tracer], Tracer]:
    return lambda t: t.tape.apply(fn, t)


def _atan2(y: Any, x: Any) -> Tracer:
    t = y if isinstance(y, Tracer) else x
    return t.tape.apply(numeric.atan2, y, x)


numeric.register_kind(
    Tracer,
    numeric.Kind(
        "tracer",
        15,  # above Interval (10): a constant typed by a tracer is an interval enclosure
        _unary(numeric.sqrt),
        _unary(numeric.exp),
        _unary(numeric.log),
        _unary(numeric.abs),
        # the constant of both kinds a plan replays on (Interval, Dual[Interval])
        lambda lo, hi: Interval._make(np.float64(lo), np.float64(hi)),
        True,
        bounds=_tracer_bounds,
        sin=_unary(numeric.sin),
        cos=_unary(numeric.cos),
        atan=_unary(numeric.atan),
        atan2=_atan2,
    ),
)


_MISSING = object()


def _same_value(a: Any, b: Any) -> bool:
    """``a`` is ``b``, or of the same type with the same bits (a fixed value rebuilt)."""
    if a is b:
        return True
    if type(a) is not type(b):
        return False
    key = _constant_key(a, [])
    return key[0] != "o" and key == _constant_key(b, [])


class Plan:
    """A model quantity specialised to one query (module docstring): ``plan(p)`` equals
    ``direct(p)`` bit for bit for the paving's mappings ``p`` (Interval or interval-AD
    values of the variables and uncertain parameters, the recorded fixed values), and is
    ``direct(p)`` itself for any other mapping. Units: the quantity's.

    ``ops_direct``: operations a direct evaluation runs (the recorded nodes with the
    fixed parameters recorded too); ``ops``: those the plan runs per batch."""

    def __init__(
        self,
        direct: Callable[[Mapping[str, Any]], Any],
        leaves: list[str],
        fixed: dict[str, Any],
        steps: list[tuple[Any, int, int, int]],
        registers: list[Any],
        out: int,
        ops_direct: int,
        rebuild: tuple[Any, ...] | None = None,
    ) -> None:
        self.direct = direct
        self.leaves = leaves
        self.fixed = fixed
        self.steps = steps
        self.registers = registers
        self.out = out
        self.ops_direct = ops_direct
        self.rebuild = rebuild
        self._nkeys = len(leaves) + len(fixed)
        self.memo = _RowMemo(self) if MEMO and steps else None
        self._lock = threading.Lock()

    @property
    def ops(self) -> int:
        return len(self.steps)

    def __reduce__(self) -> Any:
        if self.rebuild is None:
            raise TypeError("this plan was built from a closure; pickle the data it was built from")
        return self.rebuild

    def applies(self, p: Mapping[str, Any]) -> bool:
        """Whether ``p`` is a mapping of the recorded query (keys, fixed values, kinds)."""
        if len(p) != self._nkeys:
            return False
        for k, v in self.fixed.items():
            if not _same_value(p.get(k, _MISSING), v):
                return False
        for k in self.leaves:
            t = type(p.get(k, _MISSING))
            if t is not Interval and t is not IntervalDual:
                return False
        return True

    def __call__(self, p: Mapping[str, Any]) -> Any:
        if not self.applies(p):
            return self.direct(p)
        if self.memo is not None and _memo_applies(p, self.leaves):
            with self._lock:
                return self.memo.replay(p)
        return self.replay(p)

    def replay(self, p: Mapping[str, Any]) -> Any:
        """The recorded nodes on ``p``'s variables (no check of ``p``: see ``applies``)."""
        reg = list(self.registers)
        for slot, name in enumerate(self.leaves):
            reg[slot] = p[name]
        for fn, o, a, b in self.steps:
            reg[o] = fn(reg[a]) if b < 0 else fn(reg[a], reg[b])
        return reg[self.out]


#: whether plans keep the per-row results of their variable-only parts (:class:`_RowMemo`)
MEMO = True

#: the memoised region: the nodes whose leaves are all in the smallest set of leaves S
#: that holds at least this share of the plan's steps (and MEMO_MIN_STEPS steps); one
#: look-up per batch, keyed by the rows' bounds in S
MEMO_MIN_SHARE = 0.6
MEMO_MIN_STEPS = 6

#: after this many rows, a region that found fewer than MEMO_MIN_HITS of them in its
#: memo stops memoising (the look-ups then cost more than they save)
MEMO_TRIAL_ROWS = 20000
MEMO_MIN_HITS = 0.5

#: rows a part keeps at most (then it starts again, empty)
MEMO_MAX_ROWS = 1 << 20


def _memo_applies(p: Mapping[str, Any], leaves: list[str]) -> bool:
    """Every leaf a kernel ``Interval`` of one shape ``(n,)`` (the natural evaluations)."""
    n = None
    for k in leaves:
        v = p[k]
        if type(v) is not Interval or v.lo.ndim != 1:
            return False
        if n is None:
            n = v.lo.shape[0]
        elif v.lo.shape[0] != n:
            return False
    return n is not None


_MIX = np.array([0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F, 0x165667B19E3779F9, 0x27D4EB2F165667C5], dtype=np.uint64)


def _row_hashes(bits: np.ndarray) -> np.ndarray:
    """A 64-bit hash of each row of ``bits`` ((n, w) int64; arithmetic modulo 2^64). Only
    a search key: a row is found in a memo when its bits equal the stored row's."""
    u = bits.view(np.uint64)
    h = np.zeros(bits.shape[0], dtype=np.uint64)
    for j in range(bits.shape[1]):
        h ^= u[:, j] * _MIX[j % 4] + np.uint64(j)
        h ^= h >> np.uint64(29)
    return h


class _Part:
    """The steps of one support (a set of leaves): its imports (results of smaller
    supports it reads), exports (its results read by larger supports, or the output),
    and, when memoised, the rows computed so far: the bits of their leaf bounds
    (``keys``, one row per bound), their hashes in sorted order with their store positions (``sorted_h``,
    ``sorted_pos``: a vectorised search) and, per export, their lower and upper bounds
    (``store``). A hash only finds a candidate: a row is found when its bits equal the
    stored row's bits, so a collision of hashes costs a recomputation, never a value."""

    def __init__(self, support: frozenset[int], steps: list[tuple[Any, int, int, int]]) -> None:
        self.support = sorted(support)
        self.steps = steps
        self.imports: list[int] = []
        self.exports: list[int] = []
        self.memoised = True
        self.seen = self.hits = 0  # rows looked up, rows found (the memo's worth)
        self.computed = 0  # rows its steps ran on (operation counts: benchmarks/plan_ops.py)
        self.clear()

    def clear(self) -> None:
        w = 2 * len(self.support)
        self.count = 0
        self.keys = np.empty((w, 0), dtype=np.int64)  # column-major: 1-D gathers per column
        self.sorted_h = np.empty(0, dtype=np.uint64)
        self.sorted_pos = np.empty(0, dtype=np.intp)
        self.store: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def lookup(self, bits: np.ndarray) -> tuple[np.ndarray, np.ndarray, Any]:
        """Store positions of the rows ``bits`` ((n, w) int64): found ones, and new
        positions ``count, count + 1, ...`` for the distinct rows not found (``rows``:
        their first occurrence in the batch). The new rows enter the memo only by
        :meth:`add` (after their values are computed)."""
        n = bits.shape[0]
        h = _row_hashes(bits)
        at = np.full(n, -1, dtype=np.intp)
        if self.sorted_h.size:
            i = np.minimum(np.searchsorted(self.sorted_h, h), self.sorted_h.size - 1)
            cand = self.sorted_pos[i]
            # the first stored row of that hash, taken only when its bits are the row's
            ok = self.sorted_h[i] == h
            for j in range(bits.shape[1]):  # column by column: a short-axis reduction is slow
                ok &= self.keys[j].take(cand) == bits[:, j]
            at[ok] = cand[ok]
        miss = np.flatnonzero(at < 0)
        if not miss.size:
            return at, miss, (h[miss], bits[miss])
        # the distinct rows among the rest (a row twice in this batch is computed once):
        # grouped by hash, which is exact when every row of a group has its first row's
        # bits (checked); a collision inside the batch groups by the bits themselves
        bm = bits[miss]
        _u, first, inverse = np.unique(h[miss], return_index=True, return_inverse=True)
        inverse = inverse.reshape(-1)
        if not (bm[first][inverse] == bm).all():
            _u, first, inverse = np.unique(bm, axis=0, return_index=True, return_inverse=True)
            inverse = inverse.reshape(-1)
        rows = miss[first]
        at[miss] = self.count + inverse
        return at, rows, (h[rows], np.ascontiguousarray(bits[rows]))

    def add(self, tentative: Any) -> None:
        """The new rows of the last :meth:`lookup` (their exports are stored)."""
        h, bits = tentative
        k = h.shape[0]
        if not k:
            return
        end = self.count + k
        if end > self.keys.shape[1]:  # capacity doubled: amortised O(1) per row
            cap = max(2 * self.keys.shape[1], end, 1024)
            keys = np.empty((self.keys.shape[0], cap), dtype=np.int64)
            keys[:, : self.count] = self.keys[:, : self.count]
            self.keys = keys
        self.keys[:, self.count : end] = bits.T
        # merged into the sorted hashes (sorted first, so that new hashes landing
        # between the same two stored ones go in in order; one pass over the stored ones)
        order = np.argsort(h, kind="stable")
        hs = h[order]
        where = np.searchsorted(self.sorted_h, hs)
        self.sorted_h = np.insert(self.sorted_h, where, hs)
        self.sorted_pos = np.insert(self.sorted_pos, where, self.count + order.astype(np.intp))
        self.count = end

    def put(self, reg: int, at: int, value: Any) -> None:
        """The rows ``at, at + 1, ...`` of export ``reg`` (growing the store by doubling)."""
        if type(value) is not Interval or value.lo.ndim != 1:
            raise _NoMemoError
        k = value.lo.shape[0]
        lo, hi = self.store.get(reg, (np.empty(0), np.empty(0)))
        if at + k > lo.shape[0]:
            cap = max(2 * lo.shape[0], at + k, 1024)
            lo, hi = np.concatenate([lo[:at], np.empty(cap - at)]), np.concatenate([hi[:at], np.empty(cap - at)])
            self.store[reg] = (lo, hi)
        lo[at : at + k] = value.lo
        hi[at : at + k] = value.hi


class _NoMemoError(Exception):
    """A result of an unexpected shape: this batch is replayed plainly."""


class _RowMemo:
    """The per-row results of the part of a plan that depends on some of the variables only.

    A paving evaluates the same rows again and again: the faces and corners of
    neighbouring boxes share their bounds, and a box's children share its faces (on the
    2-D plain query 109323 natural-evaluation rows hold 4100 distinct thickness rows).
    The region is the nodes whose leaves all lie in a set ``S`` (the smallest holding
    most of the steps: :data:`MEMO_MIN_SHARE`); it keeps the results of the rows it has
    computed, keyed by the bits of the rows' bounds in ``S``, and computes only the rows
    it has not seen (each distinct one once), with the same steps; the other nodes run on
    every row, reading the region's results gathered back to the rows.

    The same bits: the kernel's operations are elementwise (each row of a result is a
    function of the same row of the operands; the batch a row is in changes the speed,
    never the floats: the property that makes a paving independent of its batches and
    workers), so a row's value computed in an earlier batch is the value the direct
    evaluation computes in this one. Kernel ``Interval`` rows only (AD numbers are
    replayed plainly)."""

    def __init__(self, plan: Plan) -> None:
        support: dict[int, frozenset[int]] = {i: frozenset([i]) for i in range(len(plan.leaves))}
        for _fn, o, a, b in plan.steps:
            support[o] = support.get(a, frozenset()) | (support.get(b, frozenset()) if b >= 0 else frozenset())
        self.plan = plan
        total = len(plan.steps)
        chosen: frozenset[int] | None = None
        for cand in sorted({support[o] for _fn, o, _a, _b in plan.steps}, key=len):
            covered = sum(1 for _fn, o, _a, _b in plan.steps if support[o] <= cand)
            if covered >= max(MEMO_MIN_STEPS, MEMO_MIN_SHARE * total):
                chosen = cand
                break
        inside = [st for st in plan.steps if chosen is not None and support[st[1]] <= chosen]
        self.rest = [st for st in plan.steps if not (chosen is not None and support[st[1]] <= chosen)]
        self.region = _Part(chosen or frozenset(), inside)
        self.region.memoised = chosen is not None
        mine = {o for _fn, o, _a, _b in inside}
        exports = [r for _fn, _o, a, b in self.rest for r in (a, b) if r in mine]
        if plan.out in mine:
            exports.append(plan.out)
        self.region.exports = list(dict.fromkeys(exports))
        self.parts = [self.region]
        self.rows = 0  # rows evaluated through the memo (operation counts: benchmarks/plan_ops.py)

    def replay(self, p: Mapping[str, Any]) -> Any:
        try:
            return self._replay(p)
        except _NoMemoError:
            self.region.clear()
            return self.plan.replay(p)

    def _replay(self, p: Mapping[str, Any]) -> Any:
        plan, part = self.plan, self.region
        if not part.memoised:
            return plan.replay(p)
        leaves = [p[name] for name in plan.leaves]
        n = leaves[0].lo.shape[0]
        reg = list(plan.registers)
        if part.count + n > MEMO_MAX_ROWS:
            part.clear()
        bits = np.empty((n, 2 * len(part.support)), dtype=np.int64)
        for j, i in enumerate(part.support):
            bits[:, 2 * j] = leaves[i].lo.view(np.int64)
            bits[:, 2 * j + 1] = leaves[i].hi.view(np.int64)
        at, rows, tentative = part.lookup(bits)
        part.seen += n
        part.hits += n - rows.size
        part.computed += rows.size
        if rows.size:
            for i in part.support:
                reg[i] = Interval._make(leaves[i].lo[rows], leaves[i].hi[rows])
            for fn, o, a, b in part.steps:
                reg[o] = fn(reg[a]) if b < 0 else fn(reg[a], reg[b])
            for r in part.exports:
                part.put(r, part.count, reg[r])
            part.add(tentative)
        for r in part.exports:  # the region's results, back on every row
            lo, hi = part.store[r]
            reg[r] = Interval._make(lo[at], hi[at])
        for i, leaf in enumerate(leaves):
            reg[i] = leaf
        for fn, o, a, b in self.rest:
            reg[o] = fn(reg[a]) if b < 0 else fn(reg[a], reg[b])
        self.rows += n
        if part.seen >= MEMO_TRIAL_ROWS and part.hits < MEMO_MIN_HITS * part.seen:
            part.memoised = False  # rows that rarely repeat: replayed plainly from now on
            part.clear()
        return reg[plan.out]


def record(
    quantity: Callable[[Mapping[str, Any]], Any],
    hull: Mapping[str, Any],
    traced: list[str],
    direct: Callable[[Mapping[str, Any]], Any] | None = None,
    rebuild: tuple[Any, ...] | None = None,
    fold: bool = True,
    identities: bool = False,
) -> Plan:
    """The :class:`Plan` of ``quantity`` (a function of one mapping, written once over
    number kinds) for the query whose mapping ``hull`` holds the fixed values and, for
    the names ``traced`` (the design variables and uncertain parameters), enclosures of
    everything they will take (SI units). ``direct``: the function ``Plan`` falls back to
    (default ``quantity``). ``fold=False`` records the fixed values as nodes too (no
    folding: every operation of the direct evaluation runs per batch; for tests and the
    operation counts). ``identities=True`` also leaves out the exact operations
    ``0 + x``, ``1 * x``, ... (:func:`_identity`): tighter enclosures than the direct
    evaluation's, no longer the same bits. Raises :class:`PlanRefusedError` (or the physics' own error on the
    hull) when no plan can be made.
    """
    tape = _Tape(identities)
    names = list(traced) if fold else list(hull)
    p = dict(hull)
    for name in names:
        p[name] = tape.leaf(name, hull[name])
    out = quantity(p)
    if tape.refused is not None:
        raise PlanRefusedError(tape.refused)
    leaves = list(names)
    fixed = {k: v for k, v in hull.items() if k not in names}
    if not isinstance(out, Tracer):  # no traced value reaches the output: a constant
        registers = [None] * len(leaves) + [out]
        return Plan(direct or quantity, leaves, fixed, [], registers, len(leaves), 0, rebuild)
    # dead-node elimination: the nodes the output reads
    live = set()
    stack = [out.node]
    while stack:
        k = stack.pop()
        if k in live:
            continue
        live.add(k)
        stack.extend(o[1] for o in tape.nodes[k][1] if o[0] == "n")
    # registers: the leaves first (filled per call), then constants, then node results
    slot_of: dict[int, int] = {}
    registers: list[Any] = [None] * len(leaves)
    leaf_slot = {name: i for i, name in enumerate(leaves)}
    steps: list[tuple[Any, int, int, int]] = []
    for k, (fn, ops) in enumerate(tape.nodes):
        if fn is None:
            slot_of[k] = leaf_slot[ops[0][1]]
            continue
        if k not in live:
            continue
        if len(ops) > 2:  # pragma: no cover - every recorded function has 1 or 2 operands
            raise PlanRefusedError(f"{fn} with {len(ops)} operands")
        idx = []
        for kind, x in ops:
            if kind == "n":
                idx.append(slot_of[x])
            else:
                registers.append(x)
                idx.append(len(registers) - 1)
        registers.append(None)
        slot_of[k] = len(registers) - 1
        steps.append((fn, slot_of[k], idx[0], idx[1] if len(idx) > 1 else -1))
    ops_direct = sum(1 for fn, _ in tape.nodes if fn is not None)
    return Plan(direct or quantity, leaves, fixed, steps, registers, slot_of[out.node], ops_direct, rebuild)


def _samples(hull: Mapping[str, Any], traced: list[str]) -> dict[str, Any]:
    """Rows inside the hull for the check of a new plan: the hull itself, its lower and
    upper corners and centre as thin boxes, and the lower and upper halves."""
    out = dict(hull)
    for name in traced:
        lo, hi = float(np.min(hull[name].lo)), float(np.max(hull[name].hi))
        mid = min(max(0.5 * lo + 0.5 * hi, lo), hi)
        out[name] = Interval._make(np.array([lo, lo, hi, mid, lo, mid]), np.array([hi, lo, hi, mid, mid, hi]))
    return out


def _same_bits(a: Any, b: Any) -> bool:
    if type(a) is not type(b):
        return False
    if isinstance(a, IntervalDual):
        return a.cols == b.cols and _same_bits(a.value, b.value) and _same_bits(a.part, b.part)
    if isinstance(a, Interval):
        return (
            a.shape == b.shape
            and np.array_equal(a.lo, b.lo, equal_nan=True)
            and np.array_equal(a.hi, b.hi, equal_nan=True)
            and bool(np.all(np.signbit(a.lo) == np.signbit(b.lo)))
            and bool(np.all(np.signbit(a.hi) == np.signbit(b.hi)))
        )
    return bool(np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True))


def confirm(plan: Plan, hull: Mapping[str, Any], traced: list[str]) -> None:
    """Compare ``plan`` with its direct evaluation, bit for bit, on sample boxes of the
    hull, as intervals and as interval AD numbers in every traced name; raises
    :class:`PlanRefusedError` on any difference (in a value, a gradient or an exception)."""
    box = _samples(hull, traced)
    for mapping in (box, seed(box, traced)):
        outcomes = []
        for fn in (plan.direct, plan.replay):
            try:
                outcomes.append(("value", fn(mapping)))
            except (ArithmeticError, ValueError) as exc:
                outcomes.append(("raised", type(exc)))
        (ka, a), (kb, b) = outcomes
        if ka != kb or (ka == "value" and not _same_bits(a, b)) or (ka == "raised" and a is not b):
            raise PlanRefusedError("the plan and the direct evaluation differ on a sample box")


def _within(a: Any, b: Any) -> bool:
    """Every enclosure of ``a`` lies inside ``b``'s (values; AD numbers: also partials)."""
    if isinstance(a, IntervalDual) or isinstance(b, IntervalDual):
        return (
            isinstance(a, IntervalDual)
            and isinstance(b, IntervalDual)
            and a.cols == b.cols
            and _within(a.value, b.value)
            and _within(a.part, b.part)
        )
    if not (isinstance(a, Interval) and isinstance(b, Interval)) or a.shape != b.shape:
        return False
    return bool(np.all(b.lo <= a.lo) and np.all(a.hi <= b.hi))


def confirm_within(plan: Plan, reference: Plan, hull: Mapping[str, Any], traced: list[str]) -> None:
    """Check, on the sample boxes of :func:`confirm`, that ``plan`` (recorded with
    ``identities=True``) gives enclosures inside those of ``reference`` (the plan with
    the direct evaluation's bits); raises :class:`PlanRefusedError` otherwise. A sanity
    check of the recording: the soundness of the left-out operations is the argument of
    :func:`_identity`."""
    box = _samples(hull, traced)
    for mapping in (box, seed(box, traced)):
        try:
            ours, theirs = plan.replay(mapping), reference.replay(mapping)
        except (ArithmeticError, ValueError) as exc:
            raise PlanRefusedError("a sample box raises") from exc
        if not _within(ours, theirs):
            raise PlanRefusedError("the simplified plan is not inside the direct evaluation on a sample box")


#: whether plans leave out the exact operations ``0 + x``, ``1 * x``, ... (:func:`_identity`)
IDENTITIES = False

_CACHE: dict[Any, Plan | None] = {}
_CACHE_SIZE = 64


def _hull_key(hull: Mapping[str, Any]) -> Any:
    items = []
    for k in sorted(hull):
        key = _constant_key(hull[k], [])
        if key[0] == "o":
            return None
        items.append((k, key))
    return tuple(items)


def cached_plan(
    key: Any,
    quantity: Callable[[Mapping[str, Any]], Any],
    hull: Mapping[str, Any],
    traced: list[str],
    direct: Callable[[Mapping[str, Any]], Any],
    rebuild: tuple[Any, ...] | None = None,
    identities: bool | None = None,
) -> Plan | None:
    """The confirmed plan of ``quantity`` for ``hull`` (:func:`record`, then
    :func:`confirm`), or ``None`` when it is refused; cached per process under ``key``
    (a hashable description of the quantity) and the hull's bits. ``identities``
    (default :data:`IDENTITIES`): the plan also leaves out exact operations (checked
    against the confirmed plain plan with :func:`confirm_within`)."""
    identities = IDENTITIES if identities is None else identities
    hk = _hull_key(hull)
    full = None if hk is None else (key, tuple(traced), hk, identities)
    if full is not None and full in _CACHE:
        return _CACHE[full]
    plan: Plan | None
    try:
        plan = record(quantity, hull, traced, direct, rebuild)
        confirm(plan, hull, traced)
        if identities:
            simpler = record(quantity, hull, traced, direct, rebuild, identities=True)
            confirm_within(simpler, plan, hull, traced)
            plan = simpler
    except Exception:  # any failure: no plan, the direct evaluation runs (as before)
        plan = None
    if full is not None:
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[full] = plan
    return plan
