"""The robot's configuration (:class:`RobotConfig`) and the terrain-collision choices, as data.

Read by ``jaxloco.robot`` (the model and the PD law) and ``jaxloco.env``; importable without MuJoCo.
"""

from __future__ import annotations

import dataclasses
from typing import Literal

import numpy as np

from jaxloco import _validate
from jaxloco.kinematics import A1_DEFAULT_JOINT_ANGLES

__all__ = [
    "TerrainCollision",
    "TERRAIN_COLLISION",
    "DEFAULT_TERRAIN_COLLISION",
    "RobotConfig",
]

TerrainCollision = Literal["feet", "feet+knees", "feet+legs", "all"]
"""A key of ``TERRAIN_COLLISION``."""

TERRAIN_COLLISION: dict[TerrainCollision, tuple[str, ...]] = {
    "feet": ("foot",),
    "feet+knees": ("foot", "knee", "shin"),
    "feet+legs": ("foot", "calf", "thigh"),
    "all": ("foot", "calf", "thigh", "trunk"),
}
"""``build_model``'s ``terrain_collision`` options: which robot geoms collide with the terrain.

* ``"feet"`` (default, ``DEFAULT_TERRAIN_COLLISION``): the 4 foot spheres (MuJoCo Playground's
  Go1 choice), the cheapest; MJX sees no leg contact (the environment then reads its collision
  penalty from the terrain array, ``EnvConfig.terrain_collision``).
* ``"feet+knees"``: feet plus a sphere at each knee and one mid-shin (all spheres: MJX's
  sphere-heightfield test looks at ~4 cells, so this costs little more than ``"feet"``); the
  collision penalty sees knee and shin strikes but not the rest of the thigh.
* ``"feet+legs"``: feet plus thigh and calf capsules, the paper's (legged_gym's)
  thigh/calf collision penalty in full. On a heightfield each capsule is tested against every cell
  prism under its bounding sphere (~25 cells at 0.05 m), about 15x the physics cost of ``"feet"``
  on CPU (``bench/results/physics.md``).
* ``"all"``: ``"feet+legs"`` plus the trunk box, so ``trunk_contact`` sees base contact and the
  base cannot sink into the ground; the box-heightfield test (~64 cells at 0.05 m) is the costliest
  pair of all. Without it, detect base contact from the terrain array."""

DEFAULT_TERRAIN_COLLISION: TerrainCollision = "feet"
"""The one default of ``build_model(terrain_collision=)`` and ``EnvConfig.terrain_collision``."""

_A1_TORQUE_LIMITS = (20.0, 55.0, 55.0) * 4
_A1_JOINT_LOWER = (-0.802851455917, -1.0471975512, -2.69653369433) * 4
_A1_JOINT_UPPER = (0.802851455917, 4.18879020479, -0.916297857297) * 4


def _floats12(name: str, value) -> tuple[float, ...]:
    out = tuple(float(v) for v in np.asarray(value, dtype=np.float64).reshape(-1))
    if len(out) != 12:
        raise ValueError(f"RobotConfig: argument '{name}' must have 12 values; got {len(out)}")
    return out


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """The robot's control and reset settings (paper and legged_gym A1 values as defaults).

    Hashable (tuples only), so it can be closed over or passed as a static argument.

    Attributes:
      default_joint_angles: ``(12,)`` rad, the PD law's offset and the ``home`` keyframe: hip -0.1
        (FR, RR) / +0.1 (FL, RL), thigh 0.8 front / 1.0 rear, calf -1.5 (legged_gym A1).
      kp: N m / rad, PD stiffness (paper: 40).
      kd: N m s / rad, PD damping (paper: 1.0).
      action_scale: rad per action unit (paper: 0.25).
      torque_limits: ``(12,)`` N m, |tau| clip: the A1 URDF effort limits, 20 (hip) / 55 (thigh,
        calf). Unitree's own description states 33.5 N m for all joints; pass
        ``(33.5,) * 12`` for that.
      joint_lower, joint_upper: ``(12,)`` rad, joint ranges (A1 URDF): hip +-0.8029, thigh
        -1.0472..4.1888, calf -2.6965..-0.9163.
      start_height: m, trunk height at reset (legged_gym: 0.42).
      base_height_target: m, the base-height reward's target (legged_gym: 0.25).
      friction: sliding friction of the terrain and of every robot geom (MuJoCo takes the pair's
        maximum; legged_gym's terrain: 1.0).
    """

    default_joint_angles: tuple[float, ...] = tuple(float(v) for v in A1_DEFAULT_JOINT_ANGLES)
    kp: float = 40.0
    kd: float = 1.0
    action_scale: float = 0.25
    torque_limits: tuple[float, ...] = _A1_TORQUE_LIMITS
    joint_lower: tuple[float, ...] = _A1_JOINT_LOWER
    joint_upper: tuple[float, ...] = _A1_JOINT_UPPER
    start_height: float = 0.42
    base_height_target: float = 0.25
    friction: float = 1.0

    def __post_init__(self) -> None:
        for name in ("default_joint_angles", "torque_limits", "joint_lower", "joint_upper"):
            object.__setattr__(self, name, _floats12(name, getattr(self, name)))
        for name in ("kd", "action_scale", "start_height", "friction"):
            if not getattr(self, name) >= 0:
                raise ValueError(
                    f"RobotConfig: argument '{name}' must be >= 0; got {getattr(self, name)!r}"
                )
        _validate.positive("RobotConfig", "kp", self.kp)
        if any(t <= 0 for t in self.torque_limits):
            raise ValueError(f"RobotConfig: 'torque_limits' must be > 0; got {self.torque_limits}")
        if any(lo >= hi for lo, hi in zip(self.joint_lower, self.joint_upper, strict=True)):
            raise ValueError("RobotConfig: every 'joint_lower' must be < its 'joint_upper'")

    @property
    def q_default(self) -> np.ndarray:
        """``(12,)`` float32 rad, ``default_joint_angles`` as an array."""
        return np.asarray(self.default_joint_angles, dtype=np.float32)

    @property
    def torque_limit(self) -> np.ndarray:
        """``(12,)`` float32 N m, ``torque_limits`` as an array."""
        return np.asarray(self.torque_limits, dtype=np.float32)

    @property
    def joint_range(self) -> np.ndarray:
        """``(12, 2)`` float32 rad, ``(lower, upper)`` per joint."""
        return np.stack([self.joint_lower, self.joint_upper], axis=-1).astype(np.float32)
