"""Diagnostics beyond the paper's protocol, on the same masked rollout: how a policy walks in each
command direction, whether it turns to a new target heading, where its reward goes."""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import commands as commands_lib
from jaxloco import frames
from jaxloco import rewards as rewards_lib
from jaxloco import terrain as terrain_lib
from jaxloco.config import EnvConfig
from jaxloco.evaluation._policies import Policy, _resolve
from jaxloco.evaluation._protocol import (
    _accumulate_outcome,
    _first_episode_scan,
    _no_outcome,
    _protocol_commands,
    _robot_keys,
    _walking,
)
from jaxloco.evaluation._setup import EvalConfig, make_eval_env, set_commands

__all__ = [
    "SWEEP_DIRECTIONS_DEG",
    "direction_sweep",
    "HEADING_OFFSETS_DEG",
    "heading_response",
    "reward_breakdown",
]


SWEEP_DIRECTIONS_DEG = (0, 45, 90, 135, 180, 270)
"""Command directions of :func:`direction_sweep`, degrees to the left of the robot's heading."""


def direction_sweep(policy: Policy | Callable[[Any], Policy], base: EnvConfig,
                    directions_deg: Sequence[float] = SWEEP_DIRECTIONS_DEG, *,
                    num_robots: int = 16, duration_s: float = 3.0, velocity: float = 1.0,
                    terrain_name: str = "smooth", level: int = 0,
                    random_heading: bool = False, seed: int = 0) -> list[dict]:
    """How a policy walks when commanded in each direction of its own frame (a diagnostic, not
    the paper's protocol, which commands straight ahead only).

    The robots of :func:`eval_env_config` (nominal robot, no noise) spawn on one tile, facing
    +x or, with ``random_heading``, a uniform heading, and get ``velocity`` m/s at
    ``direction`` to the left of their heading (:func:`set_commands`); every direction uses the
    same robot keys. Episodes that end are not followed past their end.

    Args:
      policy: a :class:`Policy` or a loader ``obs_example -> Policy``.
      base: the run's environment config.
      directions_deg: command directions, degrees counter-clockwise from the heading.
      num_robots: robots per direction.
      duration_s: s simulated.
      velocity: m/s, the command's speed.
      terrain_name, level: the tile.
      random_heading: spawn headings uniform in ``[-pi, pi]`` instead of 0.
      seed: seed of the robots' keys.

    Returns:
      One dict per direction: ``direction_deg``; ``path_m``, the mean path length of the base
      (m); ``speed_along`` (m/s), the mean velocity along the commanded direction over the
      second half; ``base_z`` (m, world), the mean base height over the second half;
      ``max_abs_action``, the mean over steps and robots of the largest ``|action|``;
      ``survival``, the fraction of robots whose episode did not end by failure.
    """
    cfg = EvalConfig(terrains=(terrain_name,), levels=(level,), num_robots=num_robots,
                     duration_s=duration_s, velocity=velocity, sweep_terrain=None,
                     batch_size=num_robots, seed=seed, random_heading=random_heading)
    env, _ = make_eval_env(base, cfg)
    policy = _resolve(policy, env)
    num_steps = env.config.max_episode_steps
    keys = _robot_keys(seed, np.arange(num_robots))
    rows = []
    for deg in directions_deg:
        out = _sweep_rollout(env, policy.params, keys, jnp.float32(np.deg2rad(deg)),
                             jnp.float32(velocity), apply=policy.apply, num_steps=num_steps)
        rows.append({"direction_deg": float(deg), **{k: float(v) for k, v in out.items()}})
    return rows


def _accumulate_sweep(W_unit, half: int, dt: float):
    def accumulate(acc, t, state, action, alive):
        v = state.data.qvel[:, :2]
        walking = _walking(state, alive)
        late = (t >= half) & walking
        out = (jnp.where(walking, jnp.linalg.norm(v, axis=-1) * dt, 0.0),
               jnp.where(late, jnp.sum(v * W_unit, axis=-1), 0.0),
               jnp.where(late, state.data.qpos[:, 2], 0.0), late.astype(jnp.float32),
               jnp.max(jnp.abs(action), axis=-1))
        return acc, (out, alive & (state.termination > 0))

    return accumulate


@functools.partial(jax.jit, static_argnames=("apply", "num_steps"))
def _sweep_rollout(env, params, keys, direction, velocity, *, apply, num_steps) -> dict:
    """:func:`direction_sweep`'s rollout for one direction (rad) and speed (m/s)."""
    n = keys.shape[0]
    state = jax.vmap(env.reset_at)(keys, jnp.zeros(n, jnp.int32), jnp.zeros(n, jnp.int32))
    yaw0 = jax.vmap(frames.yaw_of)(state.data.qpos[:, 3:7])
    state = set_commands(env, state, jnp.full(n, velocity, jnp.float32), direction, yaw0)
    W_unit = state.W_command[:, :2] / velocity
    if env.config.commands.mode == "local":  # the stored command is in the spawn frame
        W_unit = frames.yaw_to_world_xy(W_unit, yaw0)
    accumulate = _accumulate_sweep(W_unit, num_steps // 2, env.config.dt)
    _, ((path, along, z, late, amax), failed) = _first_episode_scan(
        env, apply, params, state, num_steps, accumulate, None)
    count = jnp.maximum(late.sum(), 1.0)
    return dict(path_m=path.sum(0).mean(), speed_along=along.sum() / count,
                base_z=z.sum() / count, max_abs_action=amax.mean(),
                survival=1.0 - failed.any(0).mean())


HEADING_OFFSETS_DEG = (0, 45, 90, 135, 180, -90)
"""Target headings of :func:`heading_response`, degrees to the left of the spawn heading."""


def heading_response(policy: Policy | Callable[[Any], Policy], base: EnvConfig,
                     offsets_deg: Sequence[float] = HEADING_OFFSETS_DEG, *,
                     num_robots: int = 16, duration_s: float = 8.0, velocity: float = 1.0,
                     threshold_deg: float = 15.0, terrain_name: str = "smooth", level: int = 0,
                     random_heading: bool = False, seed: int = 0) -> list[dict]:
    """Whether a policy trained with heading commands turns to a new target heading (a
    diagnostic of the heading habit, RESULTS.md; not the paper's protocol).

    The robots of :func:`eval_env_config` spawn on one tile (facing +x, or a uniform heading
    with ``random_heading``) and get, as after a command resample in training, a target heading
    ``offset`` to the left of their spawn heading and ``velocity`` m/s along it (world frame,
    held): at 180 degrees the command starts straight behind the robot and the heading command
    says turn around. The yaw-rate command is ``clip(heading_gain * error)`` (:func:`jaxloco.
    commands.resolve_heading`; 0.5/s and 1 rad/s in training), so a robot that follows it
    exactly turns through 180 degrees to within 15 in about 5.2 s (1.1 s at the rate's limit,
    then a 2 s time constant). Every offset uses the same robot keys; an episode that ends is
    not followed past its end.

    Args:
      policy: a :class:`Policy` or a loader ``obs_example -> Policy``.
      base: the run's environment config; its commands must have ``heading`` set.
      offsets_deg: target headings, degrees counter-clockwise from the spawn heading.
      num_robots: robots per offset.
      duration_s: s simulated.
      velocity: m/s along the target heading (0: turn on the spot).
      threshold_deg: degrees; a robot has turned once its heading error is at most this.
      terrain_name, level: the tile.
      random_heading: spawn headings uniform in ``[-pi, pi]`` instead of 0.
      seed: seed of the robots' keys.

    Returns:
      One dict per offset: ``offset_deg``; ``final_error_deg``, the mean absolute heading error
      over the last second of the robots still walking (degrees; 0 when none is); ``turned``,
      the fraction of robots whose error was at most ``threshold_deg`` at some step;
      ``time_to_turn_s``, their mean first time to get there (s; ``nan`` when none did);
      ``speed_along``, the mean velocity along the target heading over the last second (m/s);
      ``survival``, the fraction of robots whose episode did not end by failure.

    Raises:
      ValueError: ``base`` has no heading commands, ``duration_s`` is under 1 s, or
        ``velocity`` is negative or not finite.
    """
    if base.commands.heading is None:
        raise ValueError("heading_response: argument 'base' must have heading commands "
                         "(base.commands.heading set); got CommandConfig(heading=None), whose "
                         "policies see a yaw rate and no target heading")
    if not duration_s >= 1.0:
        raise ValueError(f"heading_response: argument 'duration_s' must be >= 1 s (the final "
                         f"error is a mean over the last second); got {duration_s!r}")
    if not (math.isfinite(velocity) and velocity >= 0):
        raise ValueError(f"heading_response: argument 'velocity' must be >= 0 m/s and finite; "
                         f"got {velocity!r}")
    # the environment's own command range is never sampled here (set_commands overwrites the
    # spawn's command), so a standing probe builds it with a nominal 1 m/s
    cfg = EvalConfig(terrains=(terrain_name,), levels=(level,), num_robots=num_robots,
                     duration_s=duration_s, velocity=velocity if velocity > 0 else 1.0,
                     sweep_terrain=None, batch_size=num_robots, seed=seed,
                     random_heading=random_heading)
    env, _ = make_eval_env(base, cfg)
    policy = _resolve(policy, env)
    keys = _robot_keys(seed, np.arange(num_robots))
    rows = []
    for deg in offsets_deg:
        out = _heading_rollout(env, policy.params, keys, jnp.float32(np.deg2rad(deg)),
                               jnp.float32(velocity), jnp.float32(np.deg2rad(threshold_deg)),
                               apply=policy.apply, num_steps=env.config.max_episode_steps)
        rows.append({"offset_deg": float(deg), **{k: float(v) for k, v in out.items()}})
    return rows


@functools.partial(jax.jit, static_argnames=("apply", "num_steps"))
def _heading_rollout(env, params, keys, offset, velocity, threshold, *, apply,
                     num_steps) -> dict:
    """:func:`heading_response`'s rollout for one offset (rad), speed (m/s), threshold (rad)."""
    n = keys.shape[0]
    state = jax.vmap(env.reset_at)(keys, jnp.zeros(n, jnp.int32), jnp.zeros(n, jnp.int32))
    yaw0 = jax.vmap(frames.yaw_of)(state.data.qpos[:, 3:7])
    target = commands_lib.wrap_angle(yaw0 + offset)
    state = set_commands(env, state, jnp.full(n, velocity, jnp.float32), offset, yaw0, target)
    W_unit = jnp.stack([jnp.cos(target), jnp.sin(target)], axis=-1)
    last = num_steps - max(1, round(1.0 / env.config.dt))

    def accumulate(acc, t, state, action, alive):
        del acc, action
        yaw = jax.vmap(frames.yaw_of)(state.data.qpos[:, 3:7])
        error = jnp.abs(commands_lib.wrap_angle(target - yaw))
        along = jnp.sum(state.data.qvel[:, :2] * W_unit, axis=-1)
        walking = _walking(state, alive)
        return None, (error, along, walking, alive & (state.termination > 0), t >= last)

    _, (error, along, walking, failed, late) = _first_episode_scan(
        env, apply, params, state, num_steps, accumulate, None)
    reached = walking & (error <= threshold)  # (T, N)
    turned = reached.any(0)
    first = jnp.argmax(reached, axis=0).astype(jnp.float32) + 1.0  # steps, where turned
    count = jnp.sum(turned)
    end = walking & late[:, None]
    ends = jnp.maximum(end.sum(), 1)
    return dict(
        final_error_deg=jnp.rad2deg(jnp.sum(jnp.where(end, error, 0.0)) / ends),
        turned=turned.mean(),
        time_to_turn_s=jnp.where(count > 0, jnp.sum(jnp.where(turned, first, 0.0))
                                 / jnp.maximum(count, 1) * env.config.dt, jnp.nan),
        speed_along=jnp.sum(jnp.where(end, along, 0.0)) / ends,
        survival=1.0 - failed.any(0).mean(),
    )


def reward_breakdown(policy: Policy | Callable[[Any], Policy], base: EnvConfig,
                     spawn_headings_deg: Sequence[float] = (0.0, 180.0), *,
                     terrain_name: str = "smooth", level: int = 0, num_robots: int = 16,
                     duration_s: float = 10.0, velocity: float = 1.0,
                     seed: int = 0, settle_s: float = 1.0) -> list[dict]:
    """Where the reward goes on one tile of the protocol, walked facing each of several ways, and
    what each foot does there (a diagnostic of why a policy stops, e.g. ahead against backwards;
    not the paper's protocol).

    For each spawn heading the robots of :func:`eval_env_config` (``spawn_heading_deg`` set to
    it) get the protocol's command, ``velocity`` m/s along world +x holding that heading: at 0
    they walk ahead, at 180 backwards, over the same tile. Every heading uses the same robot
    keys; an episode that ends is not followed past its end.

    Args:
      policy: a :class:`Policy` or a loader ``obs_example -> Policy`` (loaded once).
      base: the run's environment config.
      spawn_headings_deg: world headings, degrees counter-clockwise from +x.
      terrain_name, level: the tile.
      num_robots: robots per heading.
      duration_s: s simulated.
      velocity: m/s along +x.
      seed: seed of the robots' keys.
      settle_s: s after the spawn (its drop to the ground) that the foot statistics leave out.

    Returns:
      One dict per heading: ``spawn_heading_deg``; ``distance_m``, the mean distance from the
      spawn when the first episode ended or the time ran out (the protocol's success needs
      4 m); ``tracking_error`` (m/s) and ``power`` (W), means over the steps walked;
      ``survival``, the fraction of robots whose episode did not end by failure; ``reward``,
      the mean reward per step walked; ``terms``, a dict of each weighted reward term's
      mean per step walked (``jaxloco.rewards.RewardTerms`` names, the reward's units: their
      sum is ``reward`` unless the clip at 0 of ``only_positive_rewards`` acts); and ``feet``,
      a dict of ``(4,)`` lists (FR, FL, RR, RL) over the steps walked after ``settle_s``:
      ``air_fraction``, the share of them with the foot out of contact; ``swing_clearance_m``,
      the foot sphere's mean height above the terrain under its centre while out of contact
      (0 for a foot never out of contact); ``peak_clearance_m``, each robot's highest such
      height, averaged over the robots (0 for a robot with no step counted); and
      ``stumble_fraction``, the share of them with the foot's contact force mostly horizontal
      (``jaxloco.rewards.striking_feet``: a foot striking an edge).

    Raises:
      ValueError: ``duration_s`` not above one control step, ``velocity`` not finite and > 0,
        or ``settle_s`` negative or not below ``duration_s``.
    """
    if not (math.isfinite(velocity) and velocity > 0):
        raise ValueError(f"reward_breakdown: argument 'velocity' must be > 0 m/s and finite; "
                         f"got {velocity!r}")
    if not duration_s > base.dt:
        raise ValueError(f"reward_breakdown: argument 'duration_s' must be more than one "
                         f"control step ({base.dt} s); got {duration_s!r}")
    if not 0.0 <= settle_s < duration_s:
        raise ValueError(f"reward_breakdown: argument 'settle_s' must be >= 0 s and below "
                         f"duration_s ({duration_s!r} s); got {settle_s!r}")
    keys = _robot_keys(seed, np.arange(num_robots))
    rows, loaded = [], None
    for deg in spawn_headings_deg:
        cfg = EvalConfig(terrains=(terrain_name,), levels=(level,), num_robots=num_robots,
                         duration_s=duration_s, velocity=velocity, sweep_terrain=None,
                         batch_size=num_robots, seed=seed, spawn_heading_deg=float(deg))
        env, _ = make_eval_env(base, cfg)
        if loaded is None:
            loaded = _resolve(policy, env)
        out = _breakdown_rollout(env, loaded.params, keys, jnp.float32(velocity),
                                 jnp.int32(round(settle_s / env.config.dt)),
                                 apply=loaded.apply, num_steps=env.config.max_episode_steps)
        out = jax.device_get(out)
        terms = {k: float(v) for k, v in out.pop("terms").items()}
        feet = {k: [float(x) for x in v] for k, v in out.pop("feet").items()}
        rows.append({"spawn_heading_deg": float(deg), **{k: float(v) for k, v in out.items()},
                     "terms": terms, "feet": feet})
    return rows


class _FootSums(NamedTuple):
    """Per-robot ``(N,)`` step counts and per-robot, per-foot ``(N, 4)`` sums of
    :func:`reward_breakdown`'s foot statistics."""

    steps: jnp.ndarray
    air: jnp.ndarray
    air_clearance: jnp.ndarray
    peak_clearance: jnp.ndarray
    stumble: jnp.ndarray


def _accumulate_feet(env, sums: _FootSums, state, counted) -> _FootSums:
    """``sums`` plus the step that led to ``state`` for the robots of ``counted (N,)``."""
    m = jax.vmap(env.measure)(state)
    clearance = (m.W_feet[..., 2] - env.foot_radius
                 - terrain_lib.sample_heights(env.grid, m.W_feet[..., :2]))
    w = counted.astype(jnp.float32)[:, None]
    air = w * (~m.in_contact).astype(jnp.float32)
    striking = rewards_lib.striking_feet(m.W_f_feet).astype(jnp.float32)
    return _FootSums(
        steps=sums.steps + w[:, 0],
        air=sums.air + air,
        air_clearance=sums.air_clearance + air * clearance,
        peak_clearance=jnp.where(air > 0, jnp.maximum(sums.peak_clearance, clearance),
                                 sums.peak_clearance),
        stumble=sums.stumble + w * striking,
    )


def _foot_statistics(sums: _FootSums) -> dict:
    """The ``feet`` entry of :func:`reward_breakdown` from the summed :class:`_FootSums`."""
    steps = jnp.maximum(sums.steps.sum(), 1.0)
    robots = jnp.maximum(jnp.sum(sums.steps > 0), 1)
    # a peak is only raised by a counted step in the air: robots with none keep their 0
    return dict(air_fraction=sums.air.sum(0) / steps,
                swing_clearance_m=sums.air_clearance.sum(0) / jnp.maximum(sums.air.sum(0), 1.0),
                peak_clearance_m=sums.peak_clearance.sum(0) / robots,
                stumble_fraction=sums.stumble.sum(0) / steps)


@functools.partial(jax.jit, static_argnames=("apply", "num_steps"))
def _breakdown_rollout(env, params, keys, velocity, settle_steps, *, apply, num_steps) -> dict:
    """:func:`reward_breakdown`'s rollout for one spawn heading (that of ``env``)."""
    n = keys.shape[0]
    state = _protocol_commands(env, jax.vmap(env.reset_at)(keys, jnp.zeros(n, jnp.int32),
                                                           jnp.zeros(n, jnp.int32)),
                               jnp.full(n, velocity, jnp.float32))

    def accumulate(acc, t, state, action, active):
        outcome, terms, reward, feet = acc
        outcome, _ = _accumulate_outcome(outcome, t, state, action, active)
        w = active.astype(jnp.float32)
        terms = jax.tree.map(lambda a, v: a + jnp.sum(w * v), terms, state.metrics.reward_terms)
        # the state after an episode's last step is the next spawn: its feet are not counted
        feet = _accumulate_feet(env, feet, state, _walking(state, active) & (t >= settle_steps))
        return (outcome, terms, reward + jnp.sum(w * state.reward), feet), None

    zero, z4 = jnp.float32(0.0), jnp.zeros((n, 4), jnp.float32)
    acc0 = (_no_outcome(n), jax.tree.map(lambda _: zero, state.metrics.reward_terms), zero,
            _FootSums(jnp.zeros(n, jnp.float32), z4, z4, z4, z4))
    (outcome, terms, reward, feet), _ = _first_episode_scan(env, apply, params, state,
                                                            num_steps, accumulate, acc0)
    steps = jnp.maximum(outcome.steps.sum(), 1).astype(jnp.float32)
    return dict(distance_m=outcome.distance.mean(),
                tracking_error=outcome.tracking_error_sum.sum() / steps,
                power=outcome.power_sum.sum() / steps, survival=1.0 - outcome.terminated.mean(),
                reward=reward / steps, terms={k: v / steps for k, v in terms._asdict().items()},
                feet=_foot_statistics(feet))
