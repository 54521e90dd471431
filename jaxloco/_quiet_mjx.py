"""Keep mujoco-mjx's "Failed to import warp" notice off the user's terminal, where MJX is imported.

``mujoco.mjx.warp`` (imported by ``mujoco.mjx``) tries the optional MuJoCo Warp GPU backend and
``print``s to stdout when it is missing: ``Failed to import warp: No module named 'warp'`` and
``Failed to import mujoco_warp: No module named 'warp'``. jaxloco runs MJX on its JAX backend and
never needs warp, so every ``import jaxloco.env`` would show two lines of noise.

``jaxloco.env`` imports MJX inside :func:`warp_notice_hidden`: stdout is captured while that one
import runs and written back afterwards, except exactly those two "warp is not installed" lines,
which go to the ``jaxloco`` logger at DEBUG level. Any other output (warp installed but failing,
e.g. ``Failed to import warp: <CUDA error>``) and any exception pass through unchanged. Nothing is
installed in the interpreter (no import hook): ``import jaxloco`` has no side effects.
"""

from __future__ import annotations

import contextlib
import io
import logging
import re
import sys
from collections.abc import Iterator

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


@contextlib.contextmanager
def warp_notice_hidden() -> Iterator[None]:
    """Run the ``with`` body (the first ``from mujoco import mjx``) with stdout filtered.

    Once ``mujoco.mjx.warp`` is imported, nothing prints again, and the body runs as it is.

    Yields:
      None; what the body printed, less the two "warp is not installed" lines, is written to
      stdout when it ends (also when it raises).
    """
    if _MODULE in sys.modules:
        yield
        return
    buffer = io.StringIO()
    try:
        with contextlib.redirect_stdout(buffer):
            yield
    finally:
        sys.stdout.write(filter_output(buffer.getvalue()))
