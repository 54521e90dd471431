"""Static pytree nodes: values that travel through ``jax.jit`` in a pytree's structure, not as
arrays (jax only).

One helper for one job: :class:`Static` holds a value as a leafless pytree node, compared by a
key (jit's cache key). ``jaxloco.env`` keeps the environment's non-array attributes in one (keyed
by value, so equal configurations share a compilation); ``jaxloco.training`` passes an
environment that is not a pytree of arrays (a test's toy) as one (keyed by identity) through
:func:`as_argument`.
"""

from __future__ import annotations

from collections.abc import Hashable
from typing import Any

import jax
import numpy as np

__all__ = ["Static", "as_argument", "unwrap"]


class Static:
    """A value held as static data of a pytree: no leaves; two are equal when their keys are.

    Args:
      value: the value (anything).
      key: a hashable summary of what traced code reads from ``value``, so that equal values
        share one compilation; ``None`` (default): ``value`` itself by identity.
    """

    def __init__(self, value: Any, key: Hashable | None = None):
        self.value = value
        self._key = key

    def __eq__(self, other) -> bool:
        if not isinstance(other, Static):
            return False
        if self._key is None or other._key is None:
            return self._key is other._key and self.value is other.value
        return self._key == other._key

    def __hash__(self) -> int:
        return hash(("id", id(self.value)) if self._key is None else self._key)


# leafless: the node itself is the static part of the tree
jax.tree_util.register_pytree_node(Static, lambda s: ((), s), lambda s, _: s)


def as_argument(obj: Any) -> Any:
    """``obj`` itself if it is a pytree of arrays (e.g. a ``LocomotionEnv``), else
    ``Static(obj)`` (compared by identity): either way a jitted function can take it as an
    argument, and :func:`unwrap` gives ``obj`` back inside.

    Args:
      obj: the object to pass.

    Returns:
      ``obj`` or a :class:`Static` holding it.
    """
    leaves = jax.tree.leaves(obj)
    if leaves and all(isinstance(x, jax.Array | np.ndarray) for x in leaves):
        return obj
    return Static(obj)


def unwrap(obj: Any) -> Any:
    """``obj.value`` for a :class:`Static`, else ``obj``.

    Args:
      obj: what :func:`as_argument` returned (or any object).

    Returns:
      The object it holds.
    """
    return obj.value if isinstance(obj, Static) else obj
