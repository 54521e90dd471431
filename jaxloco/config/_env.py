"""The environment's configuration as data: :class:`EnvConfig` and its own parts.

:class:`EnvConfig` holds every setting of ``jaxloco.env.LocomotionEnv``: the rates, the stability
criterion, spawning, the trunk-contact test, and the configs of the parts it is made of. Those
parts that are primitives' own settings live with them (``terrain.TerrainConfig``,
``commands.CommandConfig``, ``footmap.FootMapConfig``, ``rewards.RewardWeights``,
``randomization.RandomizationConfig``); the robot's is :class:`~jaxloco.config.RobotConfig`; the
observation's scales and noise are here (:class:`ObsScales`, :class:`NoiseConfig`).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Literal, get_args

import numpy as np

from jaxloco.commands import CommandConfig
from jaxloco.config._robot import (
    DEFAULT_TERRAIN_COLLISION,
    TERRAIN_COLLISION,
    RobotConfig,
    TerrainCollision,
)
from jaxloco.footmap import FootMapConfig
from jaxloco.randomization import PAPER_PUSH_FORCE_N, RandomizationConfig
from jaxloco.rewards import RewardWeights
from jaxloco.stability import MIN_CONTACT_FORCE
from jaxloco.terrain import TerrainConfig

__all__ = [
    "StabilityCriterion",
    "BaseHeightReference",
    "STABILITY_CRITERIA",
    "ObsScales",
    "NoiseConfig",
    "EnvConfig",
]

StabilityCriterion = Literal["cop", "com", "cp", "none"]
"""The stability reward criterion of ``EnvConfig.stability`` (``"none"``: off)."""
BaseHeightReference = Literal["feet", "scan_mean"]
"""The ground the base-height reward measures from (``EnvConfig.base_height_reference``)."""

STABILITY_CRITERIA: tuple[str, ...] = get_args(StabilityCriterion)
"""Accepted values of ``EnvConfig.stability``, the stability reward criterion (``"none"``: off)."""

@dataclasses.dataclass(frozen=True)
class ObsScales:
    """Observation scales (legged_gym's ``normalization.obs_scales``)."""

    lin_vel: float = 2.0
    ang_vel: float = 0.25
    dof_pos: float = 1.0
    dof_vel: float = 0.05
    command: tuple[float, float, float] = (2.0, 2.0, 0.25)


@dataclasses.dataclass(frozen=True)
class NoiseConfig:
    """Uniform observation noise, raw units (legged_gym's ``noise_scales`` at level 1).

    ``None`` as the whole config (``EnvConfig.noise = None``) turns noise off.
    """

    lin_vel: float = 0.1
    ang_vel: float = 0.2
    gravity: float = 0.05
    dof_pos: float = 0.01
    dof_vel: float = 1.5
    height: float = 0.1


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """Everything the environment needs, with the paper's values as defaults.

    Attributes:
      sim_dt: physics step, s.
      substeps: physics steps per control step (4: 50 Hz control).
      episode_length_s: episode length, s (time-out, a truncation).
      stability: stability reward criterion, one of ``STABILITY_CRITERIA``.
      min_contact_force: N, a foot pushing harder than this is in contact.
      max_tilt: rad, the episode terminates when the base tilts further from upright.
      terrain_collision: which robot geoms collide with the terrain (``jaxloco.robot``). The
        default, ``"feet"``, is the cheapest (the choice of MuJoCo Playground's Go1 too): each
        extra pair against a heightfield costs (``bench/results/physics.md``). Without leg
        geoms, the paper's thigh/calf collision penalty is read from the terrain array instead:
        a link collides when its test points (mid-thigh and knee; mid-calf) come within
        ``leg_radius`` of the ground. With leg geoms, MJX's contacts are counted.
      leg_radius: m, radius of the legs for the terrain-array collision test.
      spawn_xy_range: m, spawn offset from the tile centre, uniform in ``[-r, r]^2``.
      spawn_yaw_range: rad, spawn heading uniform in ``[c - r, c + r]`` around ``spawn_yaw``
        ``c`` (0 and 0: facing world +x).
      spawn_yaw: rad, the centre of the spawn headings (world frame; 0 in training, where the
        range is a whole turn; the evaluation's ``EvalConfig.spawn_heading_deg``).
      trunk_contact_grid: ``(nx, ny)`` test points over the trunk box's underside (and its 4
        top corners) for base contact: the base touches the terrain when any point is below it.
        The trunk does not collide physically (``terrain_collision``), so this is the
        termination test; 5 x 3 puts a point every 6.7 cm x 9.7 cm, so a step or stone edge
        under the middle of the trunk is caught, not only one under a corner.
      base_height_reference: the ground height the base-height reward measures from:
        ``"feet"`` (default): the mean height of the feet in contact (all four feet when none
        is), minus the foot radius, i.e. the ground the robot stands on; ``"scan_mean"``: the mean
        of the 187 scan heights (legged_gym's formula), which over stones or pits sits far below
        the stones and charges a near-constant penalty.
      action_clip: the policy's actions are clipped to ``[-action_clip, action_clip]`` before
        they become joint targets (legged_gym's ``clip_actions``).
      action_history_len: actions kept for the randomized action delay, newest first
        (``EnvState.action_history``): a delay of up to ``(action_history_len - 1) * substeps``
        physics substeps can be represented, 40 ms at the defaults; ``__post_init__`` refuses a
        ``randomization.action_delay_s`` beyond that.
      privileged_payload_scale_kg: kg, the payload entry of ``Observation.privileged`` is the
        payload divided by this.
      privileged_push_scale_n: N, the push-force entries of ``Observation.privileged`` are the
        force divided by this (the paper's push range, ``randomization.PAPER_PUSH_FORCE_N``).
      commands: the command sampler; by default legged_gym's heading commands (a target heading
        uniform in ``(-pi, pi)``, yaw rate ``0.5 x`` the heading error), which keep every direction
        of the command in the robot's frame as common as it was sampled (see RESULTS.md).
    """

    sim_dt: float = 0.005
    substeps: int = 4
    episode_length_s: float = 20.0
    stability: StabilityCriterion = "cop"
    min_contact_force: float = MIN_CONTACT_FORCE
    max_tilt: float = 1.0
    terrain_collision: TerrainCollision = DEFAULT_TERRAIN_COLLISION
    leg_radius: float = 0.02
    spawn_xy_range: float = 0.5
    spawn_yaw_range: float = float(np.pi)
    spawn_yaw: float = 0.0
    trunk_contact_grid: tuple[int, int] = (5, 3)
    base_height_reference: BaseHeightReference = "feet"
    action_clip: float = 100.0
    action_history_len: int = 3
    privileged_payload_scale_kg: float = 2.0
    privileged_push_scale_n: float = PAPER_PUSH_FORCE_N
    terrain: TerrainConfig = TerrainConfig()
    commands: CommandConfig = CommandConfig(
        heading=(-float(np.pi), float(np.pi))
    )
    rewards: RewardWeights = RewardWeights()
    randomization: RandomizationConfig = RandomizationConfig()
    robot: RobotConfig = RobotConfig()
    footmap: FootMapConfig = FootMapConfig()
    obs_scales: ObsScales = ObsScales()
    noise: NoiseConfig | None = NoiseConfig()

    def __post_init__(self) -> None:
        if self.stability not in STABILITY_CRITERIA:
            raise ValueError(
                f"EnvConfig: argument 'stability' must be one of {STABILITY_CRITERIA}; "
                f"got {self.stability!r}"
            )
        if self.substeps < 1:
            raise ValueError(f"EnvConfig: argument 'substeps' must be >= 1; got {self.substeps}")
        if self.base_height_reference not in get_args(BaseHeightReference):
            raise ValueError(
                "EnvConfig: argument 'base_height_reference' must be 'feet' or 'scan_mean'; "
                f"got {self.base_height_reference!r}"
            )
        if self.terrain_collision not in TERRAIN_COLLISION:
            raise ValueError(
                f"EnvConfig: argument 'terrain_collision' must be one of "
                f"{tuple(TERRAIN_COLLISION)}; got {self.terrain_collision!r}"
            )
        if self.action_history_len < 1:
            raise ValueError(
                "EnvConfig: argument 'action_history_len' must be >= 1; "
                f"got {self.action_history_len}"
            )
        delay = self.randomization.action_delay_s
        max_delay = (self.action_history_len - 1) * self.substeps  # physics substeps
        if delay is not None and round(delay[1] / self.sim_dt) > max_delay:
            raise ValueError(
                f"EnvConfig: randomization.action_delay_s up to {delay[1]} s needs "
                f"{round(delay[1] / self.sim_dt)} substeps of action history; "
                f"action_history_len={self.action_history_len} holds {max_delay} "
                f"({max_delay * self.sim_dt:g} s): raise 'action_history_len'"
            )
        if not math.isfinite(self.spawn_yaw):
            raise ValueError(f"EnvConfig: argument 'spawn_yaw' must be a finite angle in rad; "
                             f"got {self.spawn_yaw!r}")
        nx, ny = self.trunk_contact_grid
        if nx < 2 or ny < 2:
            raise ValueError(
                "EnvConfig: argument 'trunk_contact_grid' must be (nx, ny) with nx, ny >= 2; "
                f"got {self.trunk_contact_grid!r}"
            )

    @property
    def dt(self) -> float:
        """Control period, s."""
        return self.sim_dt * self.substeps

    @property
    def max_episode_steps(self) -> int:
        """Control steps per episode."""
        return int(round(self.episode_length_s / self.dt))
