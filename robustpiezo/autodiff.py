"""Forward-mode automatic differentiation over any number kind.

A :class:`Dual` carries a ``value`` and a ``grad``: the value is a float, a numpy array
or a kernel :class:`~robustpiezo.intervals.Interval` of some batch shape ``S``; the
gradient is of the same kind with shape ``S + (n,)``, ``n`` the number of independent
variables. The operators ``+ - * /``, integer ``**`` and the math layer's
``sqrt/exp/log/abs`` propagate both by the chain rule, so the physics code written once
(:mod:`robustpiezo.model`) runs on duals unchanged.

Soundness (Interval-valued duals)
---------------------------------
Each rule computes the gradient of a result from the values and gradients of the
operands with the *same formula* as the real chain rule, evaluated in interval
arithmetic. By induction over the expression: if, for every point ``x`` of the box,
the operands' true values and true gradients lie in their enclosures, then the result's
true value and true gradient (the real formula applied to those true numbers) lie in
the interval evaluation of that formula (inclusion property of the kernel). The seeds
satisfy the hypothesis (the variable's box and the exact unit vector). So
``value_and_gradient`` returns enclosures of ``f`` and of every ``df/dx_i`` over the
whole box: the interval-Taylor ("gradient enclosure") used by :mod:`robustpiezo.bounds`
for monotonicity tests and mean-value forms. Where a function is not differentiable
(``abs`` at 0) the rule gives the hull of the one-sided derivatives, which is a
valid Lipschitz / Clarke generalized-gradient enclosure, enough for the mean-value form;
``sqrt`` at 0 gives an unbounded derivative enclosure (never a wrong finite one).

Constants
---------
``numeric.constant("pi", x)`` with ``x`` a dual asks the dual kind for a constant: an
Interval-valued dual returns a guaranteed two-float enclosure (an ``Interval``, not a
dual: a constant has zero gradient), a float-valued dual the nearest float. This is why
there are two concrete classes, :class:`IntervalDual` and :class:`FloatDual`;
``Dual(value, grad)`` picks the right one.
"""

from __future__ import annotations

import numbers
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from . import numeric
from .intervals import Interval

__all__ = ["Dual", "FloatDual", "IntervalDual", "is_dual", "seed", "value_and_gradient"]


def _expand(v: Any) -> Any:
    """``v`` with a trailing axis of length 1, to broadcast against a gradient."""
    if isinstance(v, Interval):
        return Interval._make(v.lo[..., None], v.hi[..., None])
    return np.asarray(v, dtype=np.float64)[..., None]


def _value_of(x: Any) -> Any:
    return x.value if isinstance(x, Dual) else x


def _check_constant(x: Any) -> None:
    # Python bools would silently be numbers; everything else numeric is accepted.
    if isinstance(x, (bool, np.bool_)):
        raise TypeError(f"booleans are not numbers (operand {x!r})")


class Dual:
    """A value and its gradient with respect to ``n`` variables (trailing axis of ``grad``).

    Build with ``Dual(value, grad)``; the result is an :class:`IntervalDual` when
    ``value`` is an :class:`Interval`, a :class:`FloatDual` otherwise. Plain numbers
    (float, int, ndarray, Interval) mix freely as constants on either side of an
    operator. Order comparisons are not defined (physics code never branches).
    """

    __slots__ = ("grad", "value")
    __array_ufunc__ = None  # numpy defers to our reflected operators
    __array_priority__ = 30

    value: Any
    grad: Any

    def __new__(cls, value: Any, grad: Any) -> Dual:
        if cls is Dual:
            cls = IntervalDual if isinstance(value, Interval) or isinstance(grad, Interval) else FloatDual
        return object.__new__(cls)

    def __init__(self, value: Any, grad: Any) -> None:
        if isinstance(value, Dual) or isinstance(grad, Dual):
            raise TypeError("nested duals (higher-order AD) are not supported")
        if isinstance(self, IntervalDual) and not isinstance(value, Interval):
            value = Interval(value)
        self.value = value
        self.grad = grad

    # -- helpers ---------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of independent variables (length of the gradient's trailing axis)."""
        return int(np.shape(self.grad)[-1])

    @property
    def shape(self) -> tuple[int, ...]:
        """Batch shape of the value."""
        return tuple(np.shape(self.value)) if not isinstance(self.value, Interval) else self.value.shape

    def __repr__(self) -> str:
        return f"{type(self).__name__}(value={self.value!r}, grad={self.grad!r})"

    def __bool__(self) -> bool:
        raise TypeError("the truth value of a dual number is undefined (physics code never branches)")

    __hash__ = None  # type: ignore[assignment]

    # -- arithmetic ----------------------------------------------------------------
    def __neg__(self) -> Dual:
        return Dual(-self.value, -self.grad)

    def __pos__(self) -> Dual:
        return self

    def __add__(self, other: Any) -> Dual:
        if isinstance(other, Dual):
            return Dual(self.value + other.value, self.grad + other.grad)
        _check_constant(other)
        return Dual(self.value + other, self.grad)

    __radd__ = __add__

    def __sub__(self, other: Any) -> Dual:
        if isinstance(other, Dual):
            return Dual(self.value - other.value, self.grad - other.grad)
        _check_constant(other)
        return Dual(self.value - other, self.grad)

    def __rsub__(self, other: Any) -> Dual:
        _check_constant(other)
        return Dual(other - self.value, -self.grad)

    def __mul__(self, other: Any) -> Dual:
        # (a b)' = a' b + a b'
        if isinstance(other, Dual):
            return Dual(
                self.value * other.value,
                self.grad * _expand(other.value) + other.grad * _expand(self.value),
            )
        _check_constant(other)
        return Dual(self.value * other, self.grad * _expand(other))

    __rmul__ = __mul__

    def __truediv__(self, other: Any) -> Dual:
        if isinstance(other, Dual):
            # q = a/b, q' = (a' - q b')/b: at every point the true q lies in the value
            # enclosure, so this real identity evaluated on enclosures is an enclosure.
            q = self.value / other.value
            return Dual(q, (self.grad - _expand(q) * other.grad) / _expand(other.value))
        _check_constant(other)
        return Dual(self.value / other, self.grad / _expand(other))

    def __rtruediv__(self, other: Any) -> Dual:
        # (c/b)' = -(c/b) b'/b
        _check_constant(other)
        q = other / self.value
        return Dual(q, -(_expand(q) * self.grad) / _expand(self.value))

    def __pow__(self, n: Any) -> Dual:
        if isinstance(n, Dual):
            raise TypeError("a dual exponent is not supported; use exp(b*log(a))")
        if isinstance(n, (bool, np.bool_)) or not isinstance(n, numbers.Integral):
            if isinstance(n, float) and n.is_integer():
                n = int(n)
            else:
                raise TypeError(f"dual power needs an integer exponent, got {n!r}; use sqrt/exp/log")
        n = int(n)
        if n == 0:
            return Dual(self.value**0, self.grad * 0)
        if n == 1:
            return self
        # (a^n)' = n a^(n-1) a'
        return Dual(self.value**n, (n * _expand(self.value ** (n - 1))) * self.grad)

    # -- math layer ------------------------------------------------------------------
    def sqrt(self) -> Dual:
        r = numeric.sqrt(self.value)
        return Dual(r, self.grad / _expand(2 * r))

    def exp(self) -> Dual:
        r = numeric.exp(self.value)
        return Dual(r, _expand(r) * self.grad)

    def log(self) -> Dual:
        return Dual(numeric.log(self.value), self.grad / _expand(self.value))

    def abs(self) -> Dual:
        v = self.value
        if isinstance(v, Interval):
            # If a >= 0 on the whole box then |a| == a there and (|a|)' = a' exactly;
            # likewise -a' for a <= 0. Only where a takes both signs is |a| possibly not
            # differentiable: [-1, 1] * a' encloses every one-sided derivative (Clarke).
            s_lo = np.where(v.lo >= 0, 1.0, -1.0)
            s_hi = np.where(v.hi <= 0, -1.0, 1.0)
            s_lo, s_hi = np.minimum(s_lo, s_hi), np.maximum(s_lo, s_hi)
            return Dual(numeric.abs(v), _expand(Interval._make(s_lo, s_hi)) * self.grad)
        return Dual(np.abs(v), _expand(np.sign(v)) * self.grad)


class IntervalDual(Dual):
    """A :class:`Dual` whose value and gradient are :class:`Interval` enclosures."""

    __slots__ = ()


class FloatDual(Dual):
    """A :class:`Dual` whose value and gradient are floats / numpy arrays."""

    __slots__ = ()


def is_dual(x: Any) -> bool:
    """Whether ``x`` is a :class:`Dual`."""
    return isinstance(x, Dual)


# registration with the math layer: the physics code calls numeric.sqrt(x) etc.
numeric.register_kind(
    IntervalDual,
    numeric.Kind(
        "Dual[Interval]",
        20,
        Dual.sqrt,
        Dual.exp,
        Dual.log,
        Dual.abs,
        # a constant's enclosure [lo, hi] (exact decimal or proved bracket) stays an
        # Interval: sound, and a constant has no gradient.
        lambda lo, hi: Interval._make(np.float64(lo), np.float64(hi)),
        True,
        bounds=lambda d: numeric.bounds(d.value),  # input checks apply to the value
    ),
)
numeric.register_kind(
    FloatDual,
    numeric.Kind(
        "Dual[float]",
        20,
        Dual.sqrt,
        Dual.exp,
        Dual.log,
        Dual.abs,
        lambda lo, hi: lo if lo == hi else 0.5 * lo + 0.5 * hi,
        False,
        bounds=lambda d: numeric.bounds(d.value),
    ),
)


# ---------------------------------------------------------------------------------
# the contract used by bounds.py and design.py
# ---------------------------------------------------------------------------------


def _batch_shape(x: Any) -> tuple[int, ...]:
    return x.shape if isinstance(x, Interval) else np.shape(x)


def seed(box: Mapping[str, Any], wrt: Sequence[str]) -> dict[str, Any]:
    """A copy of ``box`` whose entries named in ``wrt`` are duals seeded with unit vectors.

    The gradient of variable ``wrt[i]`` is ``e_i`` (exact), broadcast to the common
    batch shape of the seeded values; other entries are passed through unchanged.
    """
    wrt = list(wrt)
    if len(set(wrt)) != len(wrt):
        raise ValueError(f"wrt names a variable twice: {wrt}")
    missing = [name for name in wrt if name not in box]
    if missing:
        raise KeyError(f"wrt names {missing} are not in the box; box has {sorted(box)}")
    n = len(wrt)
    try:
        shape = np.broadcast_shapes(*(_batch_shape(box[name]) for name in wrt)) if wrt else ()
    except ValueError:
        raise ValueError(
            "the batch shapes of the variables do not broadcast: "
            + ", ".join(f"{name}: {_batch_shape(box[name])}" for name in wrt)
        ) from None
    out = dict(box)
    for i, name in enumerate(wrt):
        x = box[name]
        e = np.zeros((*shape, n))
        e[..., i] = 1.0
        if isinstance(x, Interval):
            out[name] = IntervalDual(x, Interval._make(e, e.copy()))
        else:
            arr = np.asarray(x, dtype=np.float64)
            if arr.dtype.kind not in "f":  # pragma: no cover - asarray to float64 above
                raise TypeError(f"{name}: unsupported value {x!r}")
            out[name] = FloatDual(arr if arr.ndim else float(arr), e)
    return out


def value_and_gradient(
    f: Callable[[Mapping[str, Any]], Any], box: Mapping[str, Any], wrt: Sequence[str]
) -> tuple[Any, dict[str, Any]]:
    """Value of ``f`` over ``box`` and its partial derivatives with respect to ``wrt``.

    ``box`` maps parameter names to values of one kind (floats / ndarrays, or
    :class:`Interval` s of any batch shape, broadcast together). Returns ``(value,
    {name: df/dname})``: for an interval box, guaranteed enclosures of ``f`` and of each
    partial derivative over the whole box (module docstring), vectorised over the batch
    shape; for a float box, the value and the exact-arithmetic gradient up to rounding.
    Units: ``df/dname`` is in (unit of f)/(unit of name).
    """
    wrt = list(wrt)
    out = f(seed(box, wrt))
    if isinstance(out, Dual):
        value, grad = out.value, out.grad
        shape = _batch_shape(value)
        grads = {}
        for i, name in enumerate(wrt):
            if isinstance(grad, Interval):
                g = grad[..., i]
                g = Interval._make(np.broadcast_to(g.lo, shape), np.broadcast_to(g.hi, shape))
            else:
                g = np.broadcast_to(np.asarray(grad)[..., i], shape)
                g = g if np.ndim(g) else float(g)
            grads[name] = g
        return value, grads
    # f does not depend on the variables: its gradient is exactly zero.
    shape = _batch_shape(out)
    if isinstance(out, Interval):
        zero: Any = Interval._make(np.zeros(shape), np.zeros(shape))
    else:
        zero = np.zeros(shape) if shape else 0.0
    return out, {name: zero for name in wrt}
