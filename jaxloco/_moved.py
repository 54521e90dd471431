"""Old import paths of names that moved: a module ``__getattr__`` that finds them where they live
now and says so with a ``DeprecationWarning`` (stdlib only)."""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable, Mapping


def moved(module: str, table: Mapping[str, str]) -> Callable[[str], object]:
    """A module ``__getattr__`` for names that moved out of ``module``.

    Args:
      module: the old module's name, e.g. ``"jaxloco.training"``.
      table: old name -> the module that holds it now, e.g. ``{"load_config": "jaxloco.config"}``.

    Returns:
      ``__getattr__(name)``: the moved object, after a ``DeprecationWarning`` naming its new path;
      ``AttributeError`` for any other name.
    """

    def __getattr__(name: str):
        if name not in table:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        warnings.warn(f"{module}.{name} moved to {table[name]}.{name}; import it from there",
                      DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(table[name]), name)

    return __getattr__
