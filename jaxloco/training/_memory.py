"""Whether a compiled iteration fits its device: checked before the first iteration runs."""

from __future__ import annotations

import math
import os
from typing import Any

import jax

__all__ = ["device_memory_bytes", "check_memory"]


def device_memory_bytes(device: jax.Device) -> int | None:
    """What ``device`` can hold: a GPU's allocator limit, a CPU's physical memory.

    Args:
      device: the device.

    Returns:
      Bytes, or ``None`` where neither is known.
    """
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"])
    if device.platform == "cpu":
        try:
            return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        except (ValueError, OSError, AttributeError):
            return None
    return None


def check_memory(analysis: Any, device: jax.Device) -> None:
    """Fail before the first iteration if the compiled iteration cannot fit ``device``.

    Args:
      analysis: the compiled program's ``memory_analysis()`` (``None``: nothing is checked).
      device: where it runs.

    Raises:
      MemoryError: its temporary buffers alone exceed what the device holds, naming the two
        settings that shrink them (XLA would otherwise fail at the first allocation, or the
        operating system would kill the process).
    """
    limit = device_memory_bytes(device)
    need = getattr(analysis, "temp_size_in_bytes", None)
    if limit is None or need is None or need <= limit:
        return
    chunks = 2 ** math.ceil(math.log2(need / limit * 1.25))
    raise MemoryError(
        f"train: the compiled training iteration needs {need / 1e9:.1f} GB of temporary buffers, "
        f"more than the {limit / 1e9:.1f} GB of {device.platform} memory; split each minibatch's "
        f"backward pass (e.g. --set ppo.grad_chunks={chunks}, the same update in less memory) "
        "or simulate fewer robots (num_envs)"
    )
