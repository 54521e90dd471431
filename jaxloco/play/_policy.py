"""The player's policies: :func:`load_policy` (the one loader, ``jaxloco.policy.load_policy``,
and the policy's ``policy.json`` dict) and :func:`zero_policy`; every one a
:class:`jaxloco.policy.Policy`, run through its ``act`` on numpy arrays."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxloco import policy as policy_lib
from jaxloco.policy import Policy

__all__ = ["load_policy", "zero_policy"]


def load_policy(path: str | Path, step: int | None = None) -> tuple[Policy, dict]:
    """A policy and its ``policy.json`` dict from an ONNX file, an export or a run directory.

    Args:
      path: a ``.onnx`` file (its JSON beside it: ``<stem>.json`` or ``policy.json``), a
        directory with ``policy.onnx`` (a ``jaxloco.export`` output; numpy and onnxruntime, no
        JAX; read first where the directory also holds a checkpoint), or a directory with
        ``config.json`` and ``checkpoints/`` (a training run, or an ``examples/export_policy.py``
        directory; run through JAX). Read by the one loader, :func:`jaxloco.policy.load_policy`.
      step: checkpoint step of a run directory (default the newest).

    Returns:
      ``(policy, policy.meta)``: the :class:`~jaxloco.policy.Policy` (its name the directory's,
      or the ONNX file's stem) and the export's ``policy.json``, or for a checkpoint the one
      ``jaxloco.export.policy_metadata`` writes for its config.

    Raises:
      FileNotFoundError: ``path`` is none of these (the message says what was looked for).
    """
    path = Path(path)
    policy = policy_lib.load_policy(path, step, name=None if step is None else path.name,
                                    prefer="onnx")
    return policy, policy.meta


def zero_policy() -> Policy:
    """A policy that always outputs zeros: it stands in the default pose (a test's baseline).

    Returns:
      The :class:`~jaxloco.policy.Policy` (backend ``"constant"``; ``act`` only).
    """

    def act(proprio, scan_xyz, footmap):
        return np.zeros((proprio.shape[0], 12), np.float32)

    return Policy("zero", act=act, backend="constant")
