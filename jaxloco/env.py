"""The paper's locomotion environment on MuJoCo MJX: an A1-class robot on the terrain curriculum.

``LocomotionEnv(config)`` builds the terrain grid, puts it under the robot as one MuJoCo
heightfield and holds the ``mjx.Model``. ``reset(key)`` and ``step(state, action)`` act on **one
robot** and are pure: ``jax.vmap`` them for a batch (the training loop does), ``jax.jit`` them.

One control step (50 Hz), ``step``, a sequence of named stages (methods, in this order in the
class too):

1. ``_physics``: the action (clipped to ``+-action_clip``) goes into a short history
   (``action_history_len``) so that the randomized delay (whole 5 ms physics substeps) can pick an
   older one; 4 physics substeps of ``mjx.step`` with the PD law of ``jaxloco.robot`` and the
   push force on the trunk;
2. ``_measure`` -> ``Measurements``: the ``BaseState`` (base pose and velocities from
   ``qpos``/``qvel``, joint angles, the command in the base frame: ``_measure_base``, which the
   observation uses too), foot contact forces from MJX's contacts, leg collisions, base contact
   with the terrain (from the terrain array: ``trunk_contact_grid`` test points of the trunk box
   below the ground), tilt, the ground under the robot, the stability margin;
3. ``_reward_terms``: the paper's reward terms (``jaxloco.rewards``) with the stability term from
   ``jaxloco.stability`` (CoP by default; CoM, capture point or none for the ablations);
4. ``_episode_end``: termination (``_termination``: base contact, tilt beyond ``max_tilt``) and
   truncation (time-out) kept apart; then ``_within_episode``: the episode's clocks, the command's
   resampling, the pushes (``_update_push``) and the step's metrics;
5. ``_auto_reset``: robots whose episode ended are respawned in place of the stepped state, their
   curriculum level moved by ``jaxloco.curriculum.update_levels``;
6. ``_observe``: proprioception (48), the height scan in the yaw frame, the foot position map
   from forward kinematics of the measured joint angles, and the privileged critic inputs.

The observation is computed from ``qpos``/``qvel``, the terrain array and the analytic kinematics
only, so a respawned robot needs no extra physics call. The settings are data: ``EnvConfig`` and
its parts live in ``jaxloco.config`` (``jaxloco.env.EnvConfig`` is the same class).

Privileged critic inputs (``Observation.privileged``, 12 values): foot contact flags (4), friction,
payload / ``privileged_payload_scale_kg`` (2 kg), the push force / ``privileged_push_scale_n``
(30 N) (3), true base-frame linear velocity (3). With legged_gym's velocity pushes (the default
``randomization``) no force acts and the push entries stay 0: a kick sets the base's velocity,
which the last three entries carry.
"""

from __future__ import annotations

import dataclasses
from types import MappingProxyType
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import _extras

with _extras.required_by("jaxloco.env", "env"):  # the env extra: one line naming it if missing
    import mujoco
    from flax import struct

from jaxloco import (
    commands,
    curriculum,
    footmap,
    frames,
    kinematics,
    randomization,
    rewards,
    robot,
    stability,
)
from jaxloco import terrain as terrain_lib
from jaxloco._quiet_mjx import warp_notice_hidden
from jaxloco._static import Static
from jaxloco.config import (  # the settings are data; the others keep their old paths here
    STABILITY_CRITERIA,  # noqa: F401
    BaseHeightReference,  # noqa: F401
    EnvConfig,
    NoiseConfig,  # noqa: F401
    ObsScales,  # noqa: F401
    StabilityCriterion,  # noqa: F401
)
from jaxloco.observation import Observation

# mjx prints a notice when the optional warp backend is missing
with _extras.required_by("jaxloco.env", "env"), warp_notice_hidden():
    from mujoco import mjx

__all__ = [
    "EnvState",
    "EnvMetrics",
    "LocomotionEnv",
    "BaseState",
    "Measurements",
    "NUM_PRIVILEGED",
    "PRIVILEGED_SLICES",
    "vmapped",
]

NUM_PRIVILEGED = 12
"""Length of ``Observation.privileged``: the critic-only inputs listed in the module docstring."""
PRIVILEGED_SLICES = MappingProxyType({
    "contact": slice(0, 4),
    "friction": slice(4, 5),
    "payload": slice(5, 6),
    "push": slice(6, 9),
    "B_v": slice(9, 12),
})
"""Where each part of ``Observation.privileged`` sits: foot contact flags (FR, FL, RR, RL),
friction, payload / ``privileged_payload_scale_kg``, push force / ``privileged_push_scale_n``
(world frame), true base-frame linear velocity (m/s)."""


class EnvMetrics(NamedTuple):
    """What the step reports for logging, each ``()`` per robot.

    ``terrain_level`` is the level the step started on; ``promoted`` / ``demoted`` are 1 where
    the step ended the episode and the curriculum's verdict was up / down
    (``curriculum.level_moves``; training logs their share of the resets per terrain type).
    """

    reward_terms: rewards.RewardTerms
    terrain_level: jnp.ndarray
    distance: jnp.ndarray
    base_contact: jnp.ndarray
    margin: jnp.ndarray
    episode_done: jnp.ndarray
    tracking_error: jnp.ndarray
    power: jnp.ndarray
    command_ahead: jnp.ndarray
    command_behind: jnp.ndarray
    heading_error: jnp.ndarray
    promoted: jnp.ndarray
    demoted: jnp.ndarray


@struct.dataclass
class EnvState:
    """One robot's state between control steps (add a leading axis for a batch).

    Attributes:
      data: the ``mjx.Data``.
      obs: the observation at this state.
      reward: ``()`` reward of the step that led here.
      termination: ``()`` float, 1 if that step ended the episode by failure.
      truncation: ``()`` float, 1 if it ended by time-out (bootstrap the value).
      W_command: ``(3,)`` the stored command (world frame in global mode, base frame in local;
        with heading commands the third entry is the target heading, rad).
      action_history: ``(3, 12)`` the last actions, newest first.
      last_qd: ``(12,)`` rad/s joint velocities of the previous control step.
      params: this robot's randomized ``RobotParams``.
      push_force: ``(3,)`` N, the push on the trunk now (world frame).
      push_steps_left: ``()`` int32, control steps the push still lasts.
      terrain_type, terrain_level: ``()`` int32, the robot's tile in the curriculum grid.
      W_start_xy: ``(2,)`` m, where the episode started.
      step_count: ``()`` int32, control steps into the episode.
      resample_phase: ``()`` int32, control steps; the command is resampled where
        ``step_count + resample_phase`` is a multiple of the resampling period. 0 after
        :meth:`~LocomotionEnv.reset` (the first command lasts ``resampling_time``, as the
        evaluation needs); uniform in ``[0, period)`` after an automatic reset, so that robots
        whose episodes end together (early in training, all of them fall within a few steps of
        each other) do not resample their commands together from then on.
      key: the robot's PRNG key.
      metrics: ``EnvMetrics`` of the step that led here.
    """

    data: mjx.Data
    obs: Observation
    reward: jnp.ndarray
    termination: jnp.ndarray
    truncation: jnp.ndarray
    W_command: jnp.ndarray
    action_history: jnp.ndarray
    last_qd: jnp.ndarray
    params: randomization.RobotParams
    push_force: jnp.ndarray
    push_steps_left: jnp.ndarray
    terrain_type: jnp.ndarray
    terrain_level: jnp.ndarray
    W_start_xy: jnp.ndarray
    step_count: jnp.ndarray
    resample_phase: jnp.ndarray
    key: jax.Array
    metrics: EnvMetrics


class BaseState(NamedTuple):
    """What the observation and the rewards read of one robot's base and joints, from
    ``qpos``/``qvel`` and the stored command (``LocomotionEnv._measure_base``).

    Attributes:
      W_p: ``(3,)`` m, base position, world frame (``qpos[0:3]``, the free joint).
      quat: ``(4,)`` base orientation ``(w, x, y, z)``, base to world (``qpos[3:7]``).
      B_v: ``(3,)`` m/s, base linear velocity, base frame.
      B_w: ``(3,)`` rad/s, base angular velocity, base frame (``qvel[3:6]``).
      B_g: ``(3,)`` unit gravity direction, base frame (the "projected gravity").
      yaw: ``()`` rad, heading of the base's x axis in the world.
      q: ``(12,)`` rad, joint angles; ``qd``: ``(12,)`` rad/s, joint velocities.
      B_command: ``(3,)`` the command as the robot sees it: base-frame linear velocity x, y (m/s)
        and yaw rate (rad/s; with heading commands resolved from the heading error).
    """

    W_p: jnp.ndarray
    quat: jnp.ndarray
    B_v: jnp.ndarray
    B_w: jnp.ndarray
    B_g: jnp.ndarray
    yaw: jnp.ndarray
    q: jnp.ndarray
    qd: jnp.ndarray
    B_command: jnp.ndarray


class Measurements(NamedTuple):
    """What one control step measures after the physics, for one robot (``_measure``).

    Attributes:
      base: the ``BaseState``.
      W_f_feet: ``(4, 3)`` N, contact force on each foot (FR, FL, RR, RL), world frame.
      in_contact: ``(4,)`` bool, the foot's normal force exceeds ``min_contact_force``.
      W_feet: ``(4, 3)`` m, foot positions from forward kinematics of ``base.q``, world frame.
      n_collisions: ``()`` thighs and calves touching the terrain.
      base_contact: ``()`` bool, a trunk test point is below the terrain.
      tilt: ``()`` rad, angle between the base's z axis and the world's.
      ground: ``()`` m, the ground height the base-height reward measures from.
      margin: ``()`` m, the stability margin of ``EnvConfig.stability`` (0 for ``"none"``).
    """

    base: BaseState
    W_f_feet: jnp.ndarray
    in_contact: jnp.ndarray
    W_feet: jnp.ndarray
    n_collisions: jnp.ndarray
    base_contact: jnp.ndarray
    tilt: jnp.ndarray
    ground: jnp.ndarray
    margin: jnp.ndarray


class _Episode(NamedTuple):
    """The per-episode variables a spawn sets."""

    qpos: jnp.ndarray
    qvel: jnp.ndarray
    W_command: jnp.ndarray
    params: randomization.RobotParams
    terrain_type: jnp.ndarray
    terrain_level: jnp.ndarray
    W_start_xy: jnp.ndarray


class _StepKeys(NamedTuple):
    """The PRNG keys one control step splits from ``EnvState.key``, in the order they are split."""

    next: jax.Array  # the state's key after the step
    push: jax.Array  # whether a push starts
    push_force: jax.Array  # its force or velocity
    command: jax.Array  # the command's resample
    episode: jax.Array  # the next episode's spawn, where this one ended
    level: jax.Array  # the curriculum's move of the level
    observation: jax.Array  # the observation's noise


class _Outcome(NamedTuple):
    """What stages 1-4 of a step give for one robot."""

    data: mjx.Data  # after the physics
    action_history: jnp.ndarray  # (action_history_len, 12), newest first
    measurements: Measurements
    tau: jnp.ndarray  # (12,) N m, the last substep's joint torques
    reward: jnp.ndarray  # ()
    reward_terms: rewards.RewardTerms  # weighted, () each
    termination: jnp.ndarray  # () bool
    truncation: jnp.ndarray  # () bool


def _trunk_test_points(half_extents, grid: tuple[int, int]) -> np.ndarray:
    """``(nx * ny + 4, 3)`` m, trunk frame: a grid over the box's underside and its top corners."""
    hx, hy, hz = half_extents
    nx, ny = grid
    xs, ys = np.linspace(-hx, hx, nx), np.linspace(-hy, hy, ny)
    bottom = [[x, y, -hz] for x in xs for y in ys]
    top = [[sx * hx, sy * hy, hz] for sx in (-1, 1) for sy in (-1, 1)]
    return np.array(bottom + top, np.float32)


class LocomotionEnv:
    """The MJX environment. Construct once (host work: terrain, model), then jit ``reset``/``step``.

    Args:
      config: the environment configuration.
      terrain_key: seed of the terrain grid (an int or a PRNG key).
      grid: an already built ``TerrainGrid`` (e.g. an evaluation grid); overrides
        ``config.terrain``.
    """

    def __init__(
        self,
        config: EnvConfig = EnvConfig(),  # noqa: B008 - frozen, so one shared default is safe
        terrain_key: int | jax.Array = 0,
        grid: terrain_lib.TerrainGrid | None = None,
    ):
        self.config = config
        if grid is None:
            key = jax.random.PRNGKey(terrain_key) if isinstance(terrain_key, int) else terrain_key
            grid = terrain_lib.build_grid(key, config.terrain)
        self.grid = grid
        hf = terrain_lib.to_hfield(grid)
        self.mj_model = robot.build_model(
            hfield_data=hf.data,
            hfield_size=hf.size,
            hfield_pos=hf.pos,
            terrain_collision=config.terrain_collision,
            config=config.robot,
            timestep=config.sim_dt,
        )
        self.index = robot.robot_index(self.mj_model)
        self.model = mjx.put_model(self.mj_model, impl="jax")
        self._data0 = mjx.make_data(self.model)
        rc = config.robot
        self.q_default = jnp.asarray(rc.default_joint_angles, jnp.float32)
        self.scan_xy = config.footmap.grid()
        self._scan_axes = config.footmap.axes()
        nbody = self.mj_model.nbody
        self._robot_bodies = np.arange(nbody) >= int(self.index.trunk_body)
        self._trunk_corners = jnp.asarray(
            _trunk_test_points(self.index.trunk_half_extents, config.trunk_contact_grid)
        )
        self._foot_radius = float(self.mj_model.geom_size[int(self.index.foot_geoms[0]), 0])
        self._num_types = len(grid.type_names)
        self._num_levels = int(grid.tile_origins.shape[0])
        self._legs_collide = any(
            part in robot.TERRAIN_COLLISION[config.terrain_collision] for part in ("thigh", "knee")
        )

    @property
    def _resample_period(self) -> int:
        """Control steps between two command resamples of one robot."""
        cfg = self.config
        return max(1, int(round(cfg.commands.resampling_time / cfg.dt)))

    @property
    def foot_radius(self) -> float:
        """m, the radius of the foot spheres (``Measurements.W_feet`` are their centres)."""
        return self._foot_radius

    def without_randomization(self) -> LocomotionEnv:
        """This environment with the nominal robot and exact observations (same terrain and
        model arrays): ``config.randomization`` = ``NO_RANDOMIZATION``, ``config.noise`` = None.

        The states of the two have the same structure, so a run can switch between them (the
        paper's randomization stage, ``TrainConfig.randomize_from_stage``).

        Returns:
          A new ``LocomotionEnv`` sharing this one's arrays.
        """
        env = object.__new__(LocomotionEnv)
        env.__dict__.update(self.__dict__)
        env.config = dataclasses.replace(
            self.config, randomization=randomization.NO_RANDOMIZATION, noise=None
        )
        return env

    def random_episode_start(self, key: jax.Array, state: EnvState) -> EnvState:
        """States whose episode clocks start at random steps in ``[0, max_episode_steps)``.

        legged_gym's ``init_at_random_ep_len``: the robots' time-outs, command resamples and
        curriculum moves are spread out instead of happening at once.

        Args:
          key: PRNG key.
          state: a batch of states, leaves ``(B, ...)`` (e.g. from ``jax.vmap(reset)``).

        Returns:
          ``state`` with ``step_count`` uniform in ``[0, max_episode_steps)``, int32 ``(B,)``.
        """
        n = state.step_count.shape
        steps = jax.random.randint(key, n, 0, self.config.max_episode_steps, jnp.int32)
        return state.replace(step_count=steps)

    def reset(self, key: jax.Array) -> EnvState:
        """A new episode for one robot: terrain type drawn by the grid's proportions (each robot
        independently; legged_gym assigns contiguous blocks, ``curriculum.assign_types``), a
        starting level uniform in ``0..config.terrain.max_init_level``
        (``curriculum.initial_levels``), spawn, command.

        Args:
          key: PRNG key.

        Returns:
          The ``EnvState`` at the episode's start (reward 0, not done).
        """
        k_type, k_level, k_rest = jax.random.split(key, 3)
        ttype = jax.random.choice(k_type, self._num_types, p=self.grid.type_weights)
        max_level = min(self.config.terrain.max_init_level, self._num_levels - 1)
        level = curriculum.initial_levels(k_level, (), max_level)
        return self.reset_at(k_rest, ttype, level)

    def reset_at(self, key: jax.Array, terrain_type, terrain_level) -> EnvState:
        """A new episode for one robot on a chosen tile (evaluation uses this).

        Args:
          key: PRNG key.
          terrain_type: ``()`` int, column of the grid (index into ``grid.type_names``).
          terrain_level: ``()`` int, row of the grid (difficulty level).

        Returns:
          The ``EnvState`` at the episode's start.
        """
        k_ep, k_obs, k_next = jax.random.split(key, 3)
        ep = self._sample_episode(k_ep, terrain_type, terrain_level)
        data = self._data0.replace(qpos=ep.qpos, qvel=ep.qvel)
        zeros12 = jnp.zeros(12, jnp.float32)
        obs = self._observe(
            k_obs, ep.qpos, ep.qvel, ep.W_command, zeros12, ep.params, jnp.zeros(3), jnp.zeros(4)
        )
        zero = jnp.float32(0.0)
        metrics = EnvMetrics(
            reward_terms=rewards.RewardTerms(*([zero] * len(rewards.RewardTerms._fields))),
            terrain_level=ep.terrain_level.astype(jnp.float32),
            distance=zero,
            base_contact=zero,
            margin=zero,
            episode_done=zero,
            tracking_error=zero,
            power=zero,
            command_ahead=zero,
            command_behind=zero,
            heading_error=zero,
            promoted=zero,
            demoted=zero,
        )
        return EnvState(
            data=data,
            obs=obs,
            reward=zero,
            termination=zero,
            truncation=zero,
            W_command=ep.W_command,
            action_history=jnp.zeros((self.config.action_history_len, 12), jnp.float32),
            last_qd=zeros12,
            params=ep.params,
            push_force=jnp.zeros(3, jnp.float32),
            push_steps_left=jnp.int32(0),
            terrain_type=ep.terrain_type,
            terrain_level=ep.terrain_level,
            W_start_xy=ep.W_start_xy,
            step_count=jnp.int32(0),
            resample_phase=jnp.int32(0),
            key=k_next,
            metrics=metrics,
        )

    # -------------------------------------------------- the step, stage by stage
    def step(self, state: EnvState, action: jnp.ndarray) -> EnvState:
        """Advance one robot by one control step (with auto-reset at the episode's end).

        The stages, in order: 1. physics (:meth:`_physics`), 2. measurement (:meth:`_measure`),
        3. reward (:meth:`_reward_terms`, weighted by ``rewards.total_reward``), 4. termination
        and truncation (:meth:`_episode_end`), then within the episode the command's resampling,
        the pushes and the step's metrics (:meth:`_within_episode`), 5. reset where the episode
        ended (:meth:`_auto_reset`), 6. the next observation (:meth:`_observe`).

        Args:
          state: the robot's state.
          action: ``(12,)`` policy output, clipped to ``+-config.action_clip``; joint targets are
            ``q_default + config.robot.action_scale * action``.

        Returns:
          The next state. Where the episode ended (``termination`` or ``truncation``), the state
          is already the next episode's first; ``reward`` and the flags belong to the step taken.
        """
        cfg = self.config
        keys = _StepKeys(*jax.random.split(state.key, len(_StepKeys._fields)))
        action = jnp.clip(action, -cfg.action_clip, cfg.action_clip)
        data, taus, history, model = self._physics(state, action)  # 1. physics
        m = self._measure(model, data, state.W_command)  # 2. measurement
        terms = self._reward_terms(m, state, action, taus[-1])  # 3. reward
        reward, weighted = rewards.total_reward(terms, cfg.rewards, cfg.dt)
        termination, truncation = self._episode_end(m, data.qpos, state.step_count + 1)  # 4.
        stepped = self._within_episode(keys, state, _Outcome(
            data, history, m, taus[-1], reward, weighted, termination, truncation))
        done = termination | truncation
        nxt = self._auto_reset(keys.episode, keys.level, state, stepped, done,  # 5. reset
                               stepped.metrics.distance)
        contact = jnp.where(done, jnp.zeros(4), m.in_contact.astype(jnp.float32))
        return nxt.replace(obs=self._observe(  # 6. observation
            keys.observation, nxt.data.qpos, nxt.data.qvel, nxt.W_command,
            nxt.action_history[0], nxt.params, nxt.push_force, contact))

    # -------------------------------------------------- 1. physics
    def _physics(self, state: EnvState, action: jnp.ndarray):
        """``(data, taus (substeps, 12) N m, action history, the robot's model)`` after the
        ``substeps`` physics steps of one control step: the PD law on the (delayed) action, the
        push force on the trunk, ``mjx.step`` on the robot's randomized model."""
        cfg, rc, idx = self.config, self.config.robot, self.index
        history = jnp.concatenate([action[None], state.action_history[:-1]], axis=0)
        model = randomization.apply_to_model(self.model, state.params, idx.trunk_body)
        kp = rc.kp * state.params.kp_scale
        kd = rc.kd * state.params.kd_scale
        xfrc = jnp.zeros((self.mj_model.nbody, 6), jnp.float32)
        xfrc = xfrc.at[idx.trunk_body, 0:3].set(state.push_force)
        max_lag = cfg.action_history_len - 1

        def substep(data, s):
            # the action issued at control step t reaches the motors `delay` substeps later
            lag = jnp.clip((state.params.delay - s + cfg.substeps - 1) // cfg.substeps, 0, max_lag)
            a = history[lag]
            tau = robot.pd_torque(
                a,
                data.qpos[idx.qpos_adr],
                data.qvel[idx.qvel_adr],
                q_default=self.q_default,
                kp=kp,
                kd=kd,
                action_scale=rc.action_scale,
                torque_limit=idx.torque_limit,
                motor_strength=state.params.motor_strength,
            )
            data = data.replace(ctrl=jnp.zeros_like(data.ctrl).at[idx.actuator_ids].set(tau))
            data = data.replace(xfrc_applied=xfrc)
            data = mjx.step(model, data)
            return data, tau

        data, taus = jax.lax.scan(substep, state.data, jnp.arange(cfg.substeps))
        return data, taus, history, model

    # -------------------------------------------------- 2. measurement
    def _measure(self, model, data, W_command) -> Measurements:
        """Everything the rewards and the termination read after the physics of one step."""
        cfg = self.config
        base = self._measure_base(data.qpos, data.qvel, W_command)
        W_f_feet = robot.foot_contact_forces(model, data, self.index)
        in_contact = W_f_feet[:, 2] > cfg.min_contact_force
        # hip, thigh, calf and foot origins of each leg from the measured angles, world frame
        W_links = base.W_p + frames.rotate(
            base.quat[None, None], kinematics.leg_body_positions(base.q)
        )
        W_feet = W_links[:, 3]
        return Measurements(
            base=base,
            W_f_feet=W_f_feet,
            in_contact=in_contact,
            W_feet=W_feet,
            n_collisions=self._leg_collisions(model, data, W_links),
            base_contact=self._base_contact(base),
            tilt=jnp.arccos(jnp.clip(-base.B_g[2], -1.0, 1.0)),
            ground=self._ground_under_robot(data.qpos, base.yaw, W_feet, in_contact),
            margin=self._stability_margin(data, W_feet, W_f_feet, in_contact),
        )

    def _measure_base(self, qpos, qvel, W_command) -> BaseState:
        """The ``BaseState`` of ``qpos (nq,)``, ``qvel (nv,)`` and the stored command ``(3,)``."""
        cfg, idx = self.config, self.index
        quat = qpos[3:7]
        yaw = frames.yaw_of(quat)
        return BaseState(
            W_p=qpos[0:3],
            quat=quat,
            B_v=frames.rotate_inverse(quat, qvel[0:3]),
            B_w=qvel[3:6],
            B_g=frames.rotate_inverse(quat, jnp.array([0.0, 0.0, -1.0])),
            yaw=yaw,
            q=qpos[idx.qpos_adr],
            qd=qvel[idx.qvel_adr],
            B_command=commands.command_observation(
                commands.resolve_heading(W_command, yaw, cfg.commands), yaw, cfg.commands.mode
            ),
        )

    def _base_contact(self, base: BaseState) -> jnp.ndarray:
        """``()`` bool: a trunk test point (``trunk_contact_grid``) is below the terrain."""
        W_points = base.W_p + frames.rotate(base.quat, self._trunk_corners)
        ground = terrain_lib.sample_heights(self.grid, W_points[:, :2])
        return jnp.any(W_points[:, 2] < ground)

    def _leg_collisions(self, model, data, W_links) -> jnp.ndarray:
        """Number of thighs and calves touching the terrain (the collision penalty's count)."""
        if self._legs_collide:
            return robot.collision_counts(model, data, self.index)
        thigh, knee, foot = W_links[:, 1], W_links[:, 2], W_links[:, 3]
        points = jnp.stack([(thigh + knee) / 2, knee, (knee + foot) / 2], axis=1)  # (4, 3, 3)
        ground = terrain_lib.sample_heights(self.grid, points[..., :2])
        touch = points[..., 2] - self.config.leg_radius < ground
        thigh_hit = touch[:, 0] | touch[:, 1]
        calf_hit = touch[:, 2]
        return jnp.sum(thigh_hit) + jnp.sum(calf_hit)

    def _ground_under_robot(self, qpos, yaw, W_feet, in_contact) -> jnp.ndarray:
        """``()`` m, the ground height the base-height reward measures from (see EnvConfig)."""
        if self.config.base_height_reference == "scan_mean":
            W_scan = qpos[0:2] + frames.yaw_to_world_xy(self.scan_xy, yaw)
            return jnp.mean(terrain_lib.sample_heights(self.grid, W_scan))
        w = jnp.where(jnp.any(in_contact), in_contact.astype(jnp.float32), 1.0)
        return jnp.sum(w * W_feet[:, 2]) / jnp.sum(w) - self._foot_radius

    def _stability_margin(self, data, W_feet, W_f_feet, in_contact):
        crit = self.config.stability
        if crit == "none":
            return jnp.float32(0.0)
        # relative to the base: float32 keeps ~1e-7 m there instead of ~1e-5 m at 100 m out.
        # MuJoCo's contact normal forces are never negative, so the paper's "negative pressure"
        # case cannot arise here; the CoP leaves the polygon only through sub-threshold feet.
        base_xy = data.qpos[0:2]
        feet_xy = W_feet[:, :2] - base_xy
        if crit == "cop":
            return stability.cop_margin(
                feet_xy, W_f_feet[:, 2], min_force=self.config.min_contact_force
            )
        com = data.subtree_com[self.index.trunk_body]
        if crit == "com":
            return stability.com_margin(com[:2] - base_xy, feet_xy, in_contact)
        height = com[2] - terrain_lib.sample_heights(self.grid, com[:2])
        return stability.capture_point_margin(
            com[:2] - base_xy, data.qvel[0:2], height, feet_xy, in_contact
        )

    def measure(self, state: EnvState) -> Measurements:
        """The :class:`Measurements` of one robot's ``state`` (unbatched; ``jax.vmap`` for a
        batch): what the rewards of the step that led to it read, recomputed from ``state.data``
        with the robot's randomized model (contact forces, forward-kinematics foot positions,
        ...). After a step that ended an episode they are those of the next episode's spawn.
        """
        model = randomization.apply_to_model(self.model, state.params, self.index.trunk_body)
        return self._measure(model, state.data, state.W_command)

    # -------------------------------------------------- 3. reward
    def _reward_terms(self, m: Measurements, state: EnvState, action, tau) -> rewards.RewardTerms:
        """The paper's reward terms, unweighted, of a step from ``state`` with ``action (12,)``
        that ended in the measurements ``m`` with the joint torques ``tau (12,)`` N m."""
        cfg, b = self.config, m.base
        sigma = cfg.rewards.tracking_sigma
        return rewards.RewardTerms(
            lin_vel_tracking=rewards.lin_vel_tracking(b.B_command[:2], b.B_v[:2], sigma),
            ang_vel_tracking=rewards.ang_vel_tracking(b.B_command[2], b.B_w[2], sigma),
            lin_vel_z=rewards.lin_vel_z(b.B_v),
            ang_vel_xy=rewards.ang_vel_xy(b.B_w),
            torques=rewards.torques(tau),
            joint_acc=rewards.joint_acc(b.qd, state.last_qd, cfg.dt),
            base_height=rewards.base_height(b.W_p[2] - m.ground, cfg.robot.base_height_target),
            action_rate=rewards.action_rate(action, state.action_history[0]),
            collisions=rewards.collisions(m.n_collisions),
            stumble=rewards.stumble(m.W_f_feet),
            joint_error=rewards.joint_error(b.q, self.q_default),
            stability=(
                jnp.float32(0.0)
                if cfg.stability == "none"
                else stability.stability_reward(m.margin)
            ),
        )

    # -------------------------------------------------- 4. termination; within the episode
    def _episode_end(self, m: Measurements, qpos,
                     step_count) -> tuple[jnp.ndarray, jnp.ndarray]:
        """``(termination, truncation)``, ``()`` bool each, kept apart: the episode fails (base
        contact, tilt beyond ``max_tilt``, a non-finite ``qpos``), or it times out at
        ``max_episode_steps`` without failing (``step_count``: steps taken, this one included)."""
        termination = self._termination(m, qpos)
        truncation = (step_count >= self.config.max_episode_steps) & ~termination
        return termination, truncation

    def _termination(self, m: Measurements, qpos) -> jnp.ndarray:
        """``()`` bool: the episode fails (base contact, tilt beyond ``max_tilt``, or a
        non-finite ``qpos``)."""
        return m.base_contact | (m.tilt > self.config.max_tilt) | ~jnp.all(jnp.isfinite(qpos))

    def _within_episode(self, keys: _StepKeys, state: EnvState, out: _Outcome) -> EnvState:
        """The stepped state within its episode (``obs`` not yet updated): the episode clock, the
        command's resampling clock, the pushes (``_update_push``; a velocity kick sets the base's
        horizontal velocity), the step's reward, flags and metrics; non-finite ``qpos`` /
        ``qvel`` entries are zeroed (the step has already terminated the episode)."""
        cfg = self.config
        step_count = state.step_count + 1
        resample = ((step_count + state.resample_phase) % self._resample_period) == 0
        W_command = commands.resample_where(keys.command, state.W_command, resample, cfg.commands)
        push_force, push_left, kick, kick_vel = self._update_push(keys.push, keys.push_force,
                                                                  state)
        qpos = out.data.qpos
        qvel = out.data.qvel.at[0:2].set(jnp.where(kick, kick_vel, out.data.qvel[0:2]))
        distance = jnp.linalg.norm(qpos[0:2] - state.W_start_xy)
        done = out.termination | out.truncation
        return state.replace(
            data=out.data.replace(
                qpos=jnp.where(jnp.isfinite(qpos), qpos, 0.0),
                qvel=jnp.where(jnp.isfinite(qvel), qvel, 0.0),
            ),
            reward=out.reward,
            termination=out.termination.astype(jnp.float32),
            truncation=out.truncation.astype(jnp.float32),
            W_command=W_command,
            action_history=out.action_history,
            last_qd=out.measurements.base.qd,
            push_force=push_force,
            push_steps_left=push_left,
            step_count=step_count,
            key=keys.next,
            metrics=self._metrics(out.measurements, state, out.reward_terms, distance, done,
                                  out.tau),
        )

    def _update_push(self, k_start, k_force, state: EnvState):
        """The push of this control step: ``(force (3,) N, steps left, start, velocity (2,))``.

        Velocity pushes (legged_gym) start with probability ``dt / push_interval_s`` and set the
        base's horizontal velocity to ``velocity`` (m/s, world frame) where ``start``; force
        pushes hold ``force`` on the trunk for ``push_duration_s``.
        """
        rcfg, dt = self.config.randomization, self.config.dt
        left = jnp.maximum(state.push_steps_left - 1, 0)
        rate = dt / rcfg.push_interval_s
        no_kick = (jnp.bool_(False), jnp.zeros(2, jnp.float32))
        if rcfg.push_velocity_mps is not None and rcfg.push_force_n is None:
            start = jax.random.uniform(k_start) < rate
            v = rcfg.push_velocity_mps
            kick = jax.random.uniform(k_force, (2,), minval=-v, maxval=v)
            return jnp.zeros(3), jnp.int32(0), start, kick
        if rcfg.push_force_n is None:
            return jnp.zeros(3), jnp.int32(0), *no_kick
        start = (left == 0) & (jax.random.uniform(k_start) < rate)
        f = rcfg.push_force_n
        new_force = jax.random.uniform(k_force, (3,), minval=-f, maxval=f)
        duration = jnp.int32(max(1, round(rcfg.push_duration_s / dt)))
        force = jnp.where(start, new_force, jnp.where(left > 0, state.push_force, 0.0))
        return force, jnp.where(start, duration, left), *no_kick

    def _metrics(self, m: Measurements, state, weighted, distance, done, tau) -> EnvMetrics:
        """The step's ``EnvMetrics`` (``state``: the state the step started from)."""
        b = m.base
        # the probes of the heading habit: is the command within 45 degrees of the robot's +x?
        # how far (rad) is the robot from its target heading (0 without heading commands)?
        ahead, behind = commands.command_direction_flags(b.B_command[:2])
        # the curriculum's verdict on the episode that ends here (_auto_reset applies it)
        up, down = curriculum.level_moves(distance, self._commanded_distance(state),
                                          tile_size=self.grid.tile_size)
        heading_error = (
            jnp.abs(commands.wrap_angle(state.W_command[2] - b.yaw))
            if self.config.commands.heading is not None
            else jnp.float32(0.0)
        )
        return EnvMetrics(
            reward_terms=weighted,
            terrain_level=state.terrain_level.astype(jnp.float32),
            distance=distance,
            base_contact=m.base_contact.astype(jnp.float32),
            margin=m.margin,
            episode_done=done.astype(jnp.float32),
            tracking_error=jnp.linalg.norm(b.B_command[:2] - b.B_v[:2]),
            power=jnp.sum(jnp.abs(tau * b.qd)),
            command_ahead=ahead.astype(jnp.float32),
            command_behind=behind.astype(jnp.float32),
            heading_error=heading_error,
            promoted=(done & up).astype(jnp.float32),
            demoted=(done & down).astype(jnp.float32),
        )

    def _commanded_distance(self, state: EnvState) -> jnp.ndarray:
        """``()`` m, the distance the curriculum judges ``state``'s episode against: the commanded
        speed times the full episode length (legged_gym)."""
        return jnp.linalg.norm(state.W_command[:2]) * self.config.episode_length_s

    # -------------------------------------------------- 5. reset
    def _auto_reset(self, k_episode, k_level, prev: EnvState, nxt: EnvState, done, distance):
        """Where ``done``: the curriculum moves the level, then a fresh episode replaces ``nxt``.

        Args:
          k_episode, k_level: PRNG keys of the new episode and of the level update.
          prev: the state the step started from (its level and command judge the episode).
          nxt: the stepped state (``obs`` not yet updated).
          done: ``()`` bool, the episode ended at this step.
          distance: ``()`` m, how far the robot got from its episode's start.

        Returns:
          ``nxt`` where not ``done``, else the next episode's first state (same ``reward``,
          flags, metrics and key; ``obs`` still to be computed).
        """
        new_level = curriculum.update_levels(
            k_level,
            prev.terrain_level,
            distance,
            self._commanded_distance(prev),
            tile_size=self.grid.tile_size,
            num_levels=self._num_levels,
        )
        ep = self._sample_episode(k_episode, prev.terrain_type, new_level)

        def pick(fresh, kept):
            return jnp.where(done, fresh, kept)

        data = nxt.data
        data = data.replace(
            qpos=pick(ep.qpos, data.qpos),
            qvel=pick(ep.qvel, data.qvel),
            time=pick(0.0, data.time),
            qacc_warmstart=pick(jnp.zeros_like(data.qacc_warmstart), data.qacc_warmstart),
        )
        return nxt.replace(
            data=data,
            W_command=pick(ep.W_command, nxt.W_command),
            action_history=pick(jnp.zeros_like(nxt.action_history), nxt.action_history),
            last_qd=pick(jnp.zeros(12), nxt.last_qd),
            params=jax.tree.map(pick, ep.params, nxt.params),
            push_force=pick(jnp.zeros(3), nxt.push_force),
            push_steps_left=pick(0, nxt.push_steps_left),
            terrain_level=pick(new_level, nxt.terrain_level),
            W_start_xy=pick(ep.W_start_xy, nxt.W_start_xy),
            step_count=pick(0, nxt.step_count),
            resample_phase=pick(
                jax.random.randint(
                    jax.random.fold_in(k_episode, 1), (), 0, self._resample_period, jnp.int32
                ),
                nxt.resample_phase,
            ),
        )

    def _sample_episode(self, key, terrain_type, terrain_level) -> _Episode:
        cfg, rc = self.config, self.config.robot
        k_params, k_xy, k_yaw, k_q, k_cmd = jax.random.split(key, 5)
        params = randomization.sample_params(
            k_params,
            cfg.randomization,
            nbody=self.mj_model.nbody,
            robot_bodies=self._robot_bodies,
            sim_dt=cfg.sim_dt,
            default_friction=float(self.mj_model.geom_friction[0, 0]),
        )
        origin = self.grid.tile_origins[terrain_level, terrain_type]
        r = cfg.spawn_xy_range
        xy = origin[:2] + jax.random.uniform(k_xy, (2,), minval=-r, maxval=r)
        ry = cfg.spawn_yaw_range
        yaw = cfg.spawn_yaw + jax.random.uniform(k_yaw, (), minval=-ry, maxval=ry)
        ground = terrain_lib.sample_heights(self.grid, xy)
        pos = jnp.concatenate([xy, (ground + rc.start_height)[None]])
        quat = jnp.array([jnp.cos(yaw / 2), 0.0, 0.0, jnp.sin(yaw / 2)])
        scale_rng = cfg.randomization.init_joint_scale
        scale = (
            jnp.ones(12)
            if scale_rng is None
            else jax.random.uniform(k_q, (12,), minval=scale_rng[0], maxval=scale_rng[1])
        )
        lo, hi = self.index.joint_range[:, 0], self.index.joint_range[:, 1]
        q = jnp.clip(self.q_default * scale, lo, hi)
        qpos = jnp.asarray(self.mj_model.qpos0, jnp.float32)
        qpos = qpos.at[0:3].set(pos).at[3:7].set(quat).at[self.index.qpos_adr].set(q)
        qvel = jnp.zeros(self.mj_model.nv, jnp.float32)
        return _Episode(
            qpos=qpos,
            qvel=qvel,
            W_command=commands.sample_command(k_cmd, cfg.commands),
            params=params,
            terrain_type=jnp.asarray(terrain_type, jnp.int32),
            terrain_level=jnp.asarray(terrain_level, jnp.int32),
            W_start_xy=xy,
        )

    # -------------------------------------------------- 6. observation
    def _observe(self, key, qpos, qvel, W_command, last_action, params, push, contact):
        cfg, s = self.config, self.config.obs_scales
        base = self._measure_base(qpos, qvel, W_command)
        k = jax.random.split(key, 7)
        n = cfg.noise

        def noisy(i, x, scale):
            if n is None:
                return x
            return x + jax.random.uniform(k[i], x.shape, minval=-scale, maxval=scale)

        q_meas = noisy(3, base.q, 0.0 if n is None else n.dof_pos)
        proprio = jnp.concatenate(
            [
                noisy(0, base.B_v, 0.0 if n is None else n.lin_vel) * s.lin_vel,
                noisy(1, base.B_w, 0.0 if n is None else n.ang_vel) * s.ang_vel,
                noisy(2, base.B_g, 0.0 if n is None else n.gravity),
                base.B_command * jnp.asarray(s.command),
                (q_meas - self.q_default) * s.dof_pos,
                noisy(4, base.qd, 0.0 if n is None else n.dof_vel) * s.dof_vel,
                last_action,
            ]
        )
        scan = terrain_lib.height_scan(
            self.grid, base.W_p, base.yaw, self.scan_xy, drift=params.heightmap_drift
        )
        scan = scan.at[..., 2].set(noisy(5, scan[..., 2], 0.0 if n is None else n.height))
        fmap = footmap.foot_map_from_joints(
            q_meas,
            base.quat,
            self._scan_axes,
            weight=cfg.footmap.weight,
            sigma=cfg.footmap.sigma,
        )
        privileged = jnp.concatenate(
            [
                contact,
                params.friction[None],
                params.payload[None] / cfg.privileged_payload_scale_kg,
                push / cfg.privileged_push_scale_n,
                base.B_v,
            ]
        )
        return Observation(proprio=proprio, scan_xyz=scan, footmap=fmap, privileged=privileged)


_ARRAY_FIELDS = ("model", "grid", "_data0", "q_default", "scan_xy", "_scan_axes", "_trunk_corners")


def _flatten_env(env: LocomotionEnv):
    children = tuple(getattr(env, f) for f in _ARRAY_FIELDS)
    static = {k: v for k, v in env.__dict__.items() if k not in _ARRAY_FIELDS}
    # compared by value: two environments of equal configs (and grids of equal shapes) share
    # one compilation of every jitted function that takes them as an argument
    key = tuple((k, _fingerprint(v)) for k, v in sorted(static.items()))
    return children, Static(static, key=key)


def _unflatten_env(static: Static, children) -> LocomotionEnv:
    env = object.__new__(LocomotionEnv)
    env.__dict__.update(static.value)
    env.__dict__.update(zip(_ARRAY_FIELDS, children, strict=True))
    return env


def _fingerprint(value):
    """A hashable value-summary of a static attribute (what the traced code reads from it)."""
    if isinstance(value, np.ndarray):
        return (value.shape, value.dtype.str, value.tobytes())
    if isinstance(value, tuple):  # NamedTuples (RobotIndex) included
        return tuple(_fingerprint(v) for v in value)
    if isinstance(value, mujoco.MjModel):
        # The traced code reads only sizes, qpos0 and the default friction from the MjModel;
        # everything else travels in the mjx.Model leaf.
        return ("MjModel", value.nq, value.nv, value.nbody, value.ngeom, value.nhfield,
                value.qpos0.tobytes(), value.geom_friction.tobytes())
    if isinstance(value, mjx.Model):
        raise TypeError("an mjx.Model must be a leaf of the environment pytree, not static")
    hash(value)  # configs are frozen dataclasses; anything unhashable fails loudly here
    return value


# The environment is a pytree whose leaves are the MJX model and the terrain arrays, so jitted
# functions take it as an argument instead of baking megabytes of heightfield into the compiled
# program as constants; its static part compares by value (``jaxloco._static.Static``).
jax.tree_util.register_pytree_node(LocomotionEnv, _flatten_env, _unflatten_env)


@jax.jit
def _batched_reset(env: LocomotionEnv, keys: jax.Array) -> EnvState:
    return jax.vmap(env.reset)(keys)


@jax.jit
def _batched_step(env: LocomotionEnv, state: EnvState, action: jnp.ndarray) -> EnvState:
    return jax.vmap(env.step)(state, action)


def vmapped(env: LocomotionEnv):
    """Jitted ``(reset, step)`` over a leading robot axis.

    The environment travels as an argument (a pytree), so one compilation serves every
    environment built from equal configurations.

    Args:
      env: the environment.

    Returns:
      ``(reset, step)``: ``reset(keys)`` takes ``(B,)`` PRNG keys and returns an ``EnvState``
      whose leaves have a leading ``(B,)`` axis; ``step(state, action)`` takes that state and
      ``(B, 12)`` actions (joint targets ``q_default + config.robot.action_scale * action``,
      as :meth:`LocomotionEnv.step`) and returns the next state.
    """
    return (
        lambda keys: _batched_reset(env, keys),
        lambda state, action: _batched_step(env, state, action),
    )
