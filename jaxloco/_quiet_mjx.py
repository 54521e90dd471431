"""Keep mujoco-mjx's "Failed to import warp" notice off the user's terminal.

``mujoco.mjx.warp`` (imported by ``mujoco.mjx``) tries the optional MuJoCo Warp GPU backend and
``print``s to stdout when it is missing: ``Failed to import warp: No module named 'warp'`` and
``Failed to import mujoco_warp: No module named 'warp'``. jaxloco runs MJX on its JAX backend and
never needs warp, so every ``import jaxloco.env`` would show two lines of noise.

:func:`install` puts a one-shot finder on ``sys.meta_path`` that, when ``mujoco.mjx.warp`` is
first imported, runs its module body with stdout captured; the captured lines are written back to
stdout except exactly those two "warp is not installed" lines, which go to the ``jaxloco`` logger
at DEBUG level. Any other output (warp installed but failing, e.g. ``Failed to import warp:
<CUDA error>``) and any exception pass through unchanged. The finder imports nothing itself, so
installing it from ``jaxloco/__init__`` keeps the package import light.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import importlib.machinery
import io
import logging
import re
import sys

__all__: list[str] = []

_MODULE = "mujoco.mjx.warp"
_WARP_MISSING = re.compile(r"Failed to import (?:warp|mujoco_warp): No module named 'warp'")


def filter_output(text: str) -> str:
    """``text`` without the lines that only say warp is not installed (those are logged).

    Args:
      text: what the module body printed.

    Returns:
      The other lines, each with its newline, in order.
    """
    kept = []
    for line in text.splitlines(keepends=True):
        if _WARP_MISSING.fullmatch(line.rstrip("\n")):
            logging.getLogger("jaxloco").debug("mujoco-mjx: %s", line.rstrip("\n"))
        else:
            kept.append(line)
    return "".join(kept)


class _QuietLoader(importlib.abc.Loader):
    """Delegates to the real loader; runs ``exec_module`` with stdout filtered."""

    def __init__(self, loader: importlib.abc.Loader):
        self._loader = loader

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module) -> None:
        buffer = io.StringIO()
        try:
            with contextlib.redirect_stdout(buffer):
                self._loader.exec_module(module)
        finally:
            sys.stdout.write(filter_output(buffer.getvalue()))

    def __getattr__(self, name):  # get_source, get_resource_reader, ...
        return getattr(self._loader, name)


class _Finder(importlib.abc.MetaPathFinder):
    """Finds ``mujoco.mjx.warp`` as the normal path finder does, with a quiet loader; once."""

    def find_spec(self, fullname, path, target=None):
        if fullname != _MODULE:
            return None
        with contextlib.suppress(ValueError):
            sys.meta_path.remove(self)
        spec = importlib.machinery.PathFinder.find_spec(fullname, path, target)
        if spec is not None and spec.loader is not None:
            spec.loader = _QuietLoader(spec.loader)
        return spec


def install() -> None:
    """Put the finder in front of ``sys.meta_path`` unless mjx's warp module is already loaded.

    Returns:
      None.
    """
    if _MODULE not in sys.modules and not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
