"""The observation pytree the environment produces and the networks read.

Kept in its own small module so that both ``jaxloco.env`` and ``jaxloco.networks`` can import it
without importing each other.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import NamedTuple

import jax.numpy as jnp

__all__ = ["PROPRIO_DIM", "PROPRIO_SLICES", "SCAN_SHAPE", "NUM_FEET", "Observation"]

PROPRIO_DIM = 48
"""Base lin vel 3, base ang vel 3, projected gravity 3, command 3, joint pos 12, joint vel 12,
previous action 12 (the paper's order)."""

PROPRIO_SLICES = MappingProxyType({
    "lin_vel": slice(0, 3),
    "ang_vel": slice(3, 6),
    "gravity": slice(6, 9),
    "command": slice(9, 12),
    "joint_pos": slice(12, 24),
    "joint_vel": slice(24, 36),
    "last_action": slice(36, 48),
})
"""Where each part of ``Observation.proprio`` sits (``PROPRIO_DIM``'s order), e.g.
``proprio[..., PROPRIO_SLICES["command"]]`` is the scaled command: base lin vel x, y and the
yaw rate, in the base frame, times ``EnvConfig.obs_scales.command``."""

SCAN_SHAPE = (17, 11)
"""Heightmap points ``(H, W)``: 17 along the base's x axis, 11 along its y axis, 0.1 m apart."""

NUM_FEET = 4
"""Foot order everywhere: FR, FL, RR, RL."""


class Observation(NamedTuple):
    """What the policy (and the critic) sees at one control step.

    Attributes:
      proprio: ``(..., 48)`` proprioception, scaled as the environment documents.
      scan_xyz: ``(..., 17, 11, 3)`` m: the heightmap points in the yaw-aligned base frame, relative
        to the base (``z`` is terrain height minus base height, so negative below the base).
      footmap: ``(..., 17, 11, 4)`` foot position map, one channel per foot (FR, FL, RR, RL).
      privileged: ``(..., P)`` extra critic-only inputs (``P`` may be 0).
    """

    proprio: jnp.ndarray
    scan_xyz: jnp.ndarray
    footmap: jnp.ndarray
    privileged: jnp.ndarray
