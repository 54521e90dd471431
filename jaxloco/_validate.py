"""Argument checks shared by the public functions.

Shapes are checked at trace time (they are static under ``jit``), so a wrong shape fails before
any computation with a message that names the function, the argument, what it got and what it
wanted.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import jax.numpy as jnp


def _fmt(tail: Sequence[int | None]) -> str:
    dims = ["..."] + ["*" if d is None else str(d) for d in tail]
    return "(" + ", ".join(dims) + ")"


def trailing(fn: str, name: str, x, tail: Sequence[int | None]) -> jnp.ndarray:
    """Return ``x`` as an array after checking that its trailing axes are ``tail``.

    Args:
      fn: name of the public function doing the check (for the message).
      name: name of the argument.
      x: the array-like argument.
      tail: wanted trailing dimensions; ``None`` accepts any size on that axis.

    Raises:
      ValueError: ``x`` has fewer axes than ``tail`` or a mismatching trailing dimension.
    """
    x = jnp.asarray(x)
    ok = x.ndim >= len(tail) and all(
        want is None or got == want
        for got, want in zip(x.shape[x.ndim - len(tail) :], tail, strict=True)
    )
    if not ok:
        raise ValueError(
            f"{fn}: argument '{name}' has shape {tuple(x.shape)}; expected {_fmt(tail)}"
        )
    return x


def broadcast_batch(fn: str, **named: tuple[jnp.ndarray, int]) -> tuple[int, ...]:
    """Broadcast the batch shapes of several arguments, naming them if they disagree.

    Args:
      fn: the public function's name.
      **named: ``arg_name=(array, number_of_trailing_axes)``.

    Returns:
      The broadcast batch shape.
    """
    shapes = {k: tuple(a.shape[: a.ndim - n]) for k, (a, n) in named.items()}
    try:
        return tuple(jnp.broadcast_shapes(*shapes.values()))
    except ValueError:
        desc = ", ".join(f"'{k}' {s}" for k, s in shapes.items())
        raise ValueError(f"{fn}: batch axes do not broadcast: {desc}") from None


def positive(fn: str, name: str, value: float) -> float:
    """Check that a Python scalar hyper-parameter is > 0."""
    if not value > 0:
        raise ValueError(f"{fn}: argument '{name}' must be > 0; got {value!r}")
    return value


def real(fn: str, name: str, value) -> float:
    """``value`` as a Python float, or a TypeError naming the argument (no strings, no bools)."""
    if isinstance(value, str | bytes | bool):
        raise TypeError(f"{fn}: argument '{name}' must be a real number; got {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise TypeError(
            f"{fn}: argument '{name}' must be a real number (a Python float, not a traced "
            f"array); got {type(value).__name__}"
        ) from None


def finite_positive(fn: str, name: str, value) -> float:
    """Check that a Python scalar hyper-parameter is a finite real number > 0; return it as float.

    Raises:
      TypeError: ``value`` is not a real number (a string, a bool, a traced array, ...).
      ValueError: ``value`` is <= 0, NaN or infinite.
    """
    v = real(fn, name, value)
    if not (v > 0 and math.isfinite(v)):
        raise ValueError(f"{fn}: argument '{name}' must be > 0 and finite; got {value!r}")
    return v


def finite_range(fn: str, name: str, value) -> tuple[float, float]:
    """Check a ``(low, high)`` pair of finite reals with ``low <= high``; return it as floats.

    Raises:
      ValueError: not a pair, a non-real or non-finite bound, or ``low > high``.
    """
    want = "(low, high), two finite real numbers with low <= high"
    try:
        pair = tuple(real(fn, name, v) for v in value)
    except TypeError:  # not iterable, or a non-real bound
        raise ValueError(f"{fn}: argument '{name}' must be {want}; got {value!r}") from None
    if len(pair) != 2 or not all(math.isfinite(v) for v in pair) or not pair[0] <= pair[1]:
        raise ValueError(f"{fn}: argument '{name}' must be {want}; got {value!r}")
    return pair
