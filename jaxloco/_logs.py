"""Dropping chosen log records of a library for a ``with`` block (orbax logs through ``absl``)."""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable, Iterator

__all__ = ["dropping"]


@contextlib.contextmanager
def dropping(drop: Callable[[logging.LogRecord], bool], logger: str = "absl") -> Iterator[None]:
    """Drop the records of ``logger`` for which ``drop(record)`` is true, inside the block.

    Args:
      drop: the test; records it rejects pass on as usual.
      logger: the logger's name (default ``"absl"``, the one orbax logs through).
    """

    def keep(record: logging.LogRecord) -> bool:
        return not drop(record)

    log = logging.getLogger(logger)
    log.addFilter(keep)
    try:
        yield
    finally:
        log.removeFilter(keep)
