"""Domain randomization: every row of the paper's table, each with an on/off and its range.

``sample_params(key, config, ...)`` draws one robot's ``RobotParams``; ``apply_to_model`` turns
them into that robot's ``mjx.Model`` (call it inside the vmapped step: only the handful of
randomized fields become per-robot arrays, the rest of the model stays shared). The other rows
(motor strength, Kp, Kd, initial joints, action delay, pushes, heightmap drift) are applied by the
environment where they act. A range set to ``None`` turns its row off (the nominal value is used).

| row             | paper range            | where it acts                                     |
|-----------------|------------------------|---------------------------------------------------|
| friction        | [0.5, 1.25]            | every geom (MuJoCo takes the max of a pair)       |
| restitution     | [0, 0.8]               | contact damping ratio (restitution_to_damping_ratio) |
| link mass       | x[0.9, 1.1]            | every robot body's mass and inertia               |
| payload         | [-1, 2] kg             | added to the trunk                                |
| CoM shift       | [-0.05, 0.05]^3 m      | trunk centre of mass                              |
| motor strength  | x[0.9, 1.1]            | per joint, multiplies the PD torque               |
| Kp, Kd          | x[0.9, 1.1] of 40, 1.0 | per robot                                         |
| initial joints  | x[0.5, 1.5] of default | per joint, at reset                               |
| action delay    | [0, 40] ms             | 0..8 whole 5 ms substeps, each equally likely     |
| external force  | [-30, 30]^3 N          | optional (``push_force_n``); by default pushes are |
|                 |                        | legged_gym's velocity kicks (``push_velocity_mps``)|
| heightmap drift | [-0.05, 0.05]^3 m      | every height-scan point, per episode              |

MuJoCo has no restitution coefficient: a contact is a damped spring whose damping ratio ``zeta``
(``solref[1]``) sets how much it bounces. For a damped oscillator the coefficient of restitution is
``e = exp(-zeta pi / sqrt(1 - zeta^2))``, so ``zeta = -ln e / sqrt(pi^2 + ln^2 e)``: ``e = 0`` maps
to MuJoCo's default critical damping ``zeta = 1``, ``e = 0.8`` to ``zeta = 0.071``.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "RandomizationConfig",
    "PAPER_PUSH_FORCE_N",
    "NO_RANDOMIZATION",
    "RobotParams",
    "restitution_to_damping_ratio",
    "nominal_params",
    "sample_params",
    "apply_to_model",
    "delay_substeps",
]

Range = tuple[float, float] | None

PAPER_PUSH_FORCE_N = 30.0
"""N, the paper's external force range ``[-30, 30]^3`` (the value for ``push_force_n``, and the
scale of the push in the environment's privileged observation)."""


@dataclasses.dataclass(frozen=True)
class RandomizationConfig:
    """Ranges of the paper's domain randomization table (``None`` turns a row off).

    Pushes (legged_gym's by default): a push starts at a control step with probability
    ``dt / push_interval_s`` (one every 15 s on average, legged_gym's interval). With
    ``push_velocity_mps`` set (default 1.0 m/s, legged_gym's ``max_push_vel_xy``) it sets the
    base's horizontal velocity to a draw from ``[-v, v]^2`` m/s, an impulse. With
    ``push_force_n`` set instead (the paper's table reads "external force [-30, 30]^3 N"; its
    duration and rate are not given) it holds a force drawn from ``[-f, f]^3`` N on the trunk for
    ``push_duration_s``: at 30 N for 1 s every 8 s this is far harsher than legged_gym's pushes
    (up to 42 N horizontal on a 12.45 kg robot about 11 % of the time), so it is off by default.
    When ``push_force_n`` is set it replaces the velocity pushes (runs saved before the velocity
    pushes existed load with their force pushes).
    """

    friction: Range = (0.5, 1.25)
    restitution: Range = (0.0, 0.8)
    link_mass_scale: Range = (0.9, 1.1)
    payload_kg: Range = (-1.0, 2.0)
    com_shift_m: float | None = 0.05
    motor_strength: Range = (0.9, 1.1)
    kp_scale: Range = (0.9, 1.1)
    kd_scale: Range = (0.9, 1.1)
    init_joint_scale: Range = (0.5, 1.5)
    action_delay_s: Range = (0.0, 0.040)
    push_velocity_mps: float | None = 1.0
    push_force_n: float | None = None
    push_interval_s: float = 15.0
    push_duration_s: float = 1.0
    heightmap_drift_m: float | None = 0.05


NO_RANDOMIZATION = RandomizationConfig(
    friction=None,
    restitution=None,
    link_mass_scale=None,
    payload_kg=None,
    com_shift_m=None,
    motor_strength=None,
    kp_scale=None,
    kd_scale=None,
    init_joint_scale=None,
    action_delay_s=None,
    push_velocity_mps=None,
    push_force_n=None,
    heightmap_drift_m=None,
)
"""Every row off: the nominal robot, for tests and flat-ground sanity runs."""


class RobotParams(NamedTuple):
    """One robot's randomized physical parameters (add a leading axis for a batch).

    Attributes:
      friction: ``()`` sliding friction coefficient.
      damping_ratio: ``()`` contact damping ratio (from the sampled restitution).
      mass_scale: ``(nbody,)`` multiplier of every body's mass and inertia (1 for the world).
      payload: ``()`` kg added to the trunk.
      com_shift: ``(3,)`` m, trunk centre-of-mass offset in the trunk frame.
      motor_strength: ``(12,)`` torque multiplier per joint.
      kp_scale, kd_scale: ``()`` multipliers of the PD gains.
      delay: ``()`` int32, action delay in physics substeps.
      heightmap_drift: ``(3,)`` m, added to every height-scan point for the episode.
    """

    friction: jnp.ndarray
    damping_ratio: jnp.ndarray
    mass_scale: jnp.ndarray
    payload: jnp.ndarray
    com_shift: jnp.ndarray
    motor_strength: jnp.ndarray
    kp_scale: jnp.ndarray
    kd_scale: jnp.ndarray
    delay: jnp.ndarray
    heightmap_drift: jnp.ndarray


def restitution_to_damping_ratio(e: jnp.ndarray) -> jnp.ndarray:
    """Contact damping ratio that gives restitution ``e`` (see the module docstring).

    Args:
      e: ``(...)`` coefficient of restitution in [0, 1).

    Returns:
      ``(...)`` damping ratio in (0, 1]; exactly 1 at ``e = 0``.
    """
    log_e = jnp.log(jnp.clip(e, 1e-6, 0.999))
    return jnp.where(e <= 1e-6, 1.0, -log_e / jnp.sqrt(jnp.pi**2 + log_e**2))


def delay_substeps(delay_s: jnp.ndarray, sim_dt: float) -> jnp.ndarray:
    """A delay in seconds as a whole number of physics substeps (rounded).

    Args:
      delay_s: the delay, s, any shape.
      sim_dt: the physics timestep, s.

    Returns:
      int32, shaped like ``delay_s``: ``round(delay_s / sim_dt)``.
    """
    return jnp.round(delay_s / sim_dt).astype(jnp.int32)


def _uniform_substeps(key, rng: Range, sim_dt: float) -> jnp.ndarray:
    # Every whole number of substeps in the range is equally likely. Rounding a uniform delay
    # would give the two ends half the weight of the others, and the end 0 (no delay) is the one
    # a policy meets in plain simulation: a flat-ground policy trained that way fell at 0 ms and
    # walked at 5..40 ms (RESULTS.md).
    if rng is None:
        return jnp.int32(0)
    lo, hi = delay_substeps(jnp.asarray(rng, jnp.float32), sim_dt)
    return jax.random.randint(key, (), lo, hi + 1, jnp.int32)


def nominal_params(nbody: int, default_friction: float = 1.0) -> RobotParams:
    """Parameters that leave the model as it is (every row off).

    Args:
      nbody: number of bodies in the model (world included), the length of ``mass_scale``.
      default_friction: the sliding friction coefficient (the env passes the model's own).

    Returns:
      ``RobotParams`` with unit scales, zero payload, CoM shift, delay and heightmap drift.
    """
    return RobotParams(
        friction=jnp.float32(default_friction),
        damping_ratio=jnp.float32(1.0),
        mass_scale=jnp.ones((nbody,), jnp.float32),
        payload=jnp.float32(0.0),
        com_shift=jnp.zeros((3,), jnp.float32),
        motor_strength=jnp.ones((12,), jnp.float32),
        kp_scale=jnp.float32(1.0),
        kd_scale=jnp.float32(1.0),
        delay=jnp.int32(0),
        heightmap_drift=jnp.zeros((3,), jnp.float32),
    )


def _uniform(key, rng: Range, shape=(), default=0.0):
    if rng is None:
        return jnp.full(shape, default, jnp.float32)
    lo, hi = rng
    if hi < lo:
        raise ValueError(f"randomization range {rng} has high < low")
    return jax.random.uniform(key, shape, jnp.float32, lo, hi)


def sample_params(
    key: jax.Array,
    config: RandomizationConfig,
    *,
    nbody: int,
    robot_bodies: np.ndarray,
    sim_dt: float,
    default_friction: float = 1.0,
) -> RobotParams:
    """Draw one robot's parameters.

    Args:
      key: PRNG key.
      config: the ranges.
      nbody: number of bodies in the model (world included).
      robot_bodies: ``(nbody,)`` bool, the bodies whose mass is randomized (the robot's links).
      sim_dt: physics step, s (for the delay in substeps).
      default_friction: friction used when the friction row is off.

    Returns:
      ``RobotParams`` without a batch axis (``jax.vmap`` over keys for a batch).
    """
    k = jax.random.split(key, 10)
    mass_scale = _uniform(k[2], config.link_mass_scale, (nbody,), 1.0)
    mass_scale = jnp.where(jnp.asarray(robot_bodies), mass_scale, 1.0)
    c = config.com_shift_m
    com = _uniform(k[4], None if c is None else (-c, c), (3,))
    d = config.heightmap_drift_m
    delay = config.action_delay_s
    return RobotParams(
        friction=_uniform(k[0], config.friction, (), default_friction),
        damping_ratio=restitution_to_damping_ratio(_uniform(k[1], config.restitution, ())),
        mass_scale=mass_scale,
        payload=_uniform(k[3], config.payload_kg, ()),
        com_shift=com,
        motor_strength=_uniform(k[5], config.motor_strength, (12,), 1.0),
        kp_scale=_uniform(k[6], config.kp_scale, (), 1.0),
        kd_scale=_uniform(k[7], config.kd_scale, (), 1.0),
        delay=_uniform_substeps(k[8], delay, sim_dt),
        heightmap_drift=_uniform(k[9], None if d is None else (-d, d), (3,)),
    )


def apply_to_model(model, params: RobotParams, trunk_body: int):
    """The robot's own ``mjx.Model``: the nominal model with the randomized fields replaced.

    Args:
      model: the nominal ``mjx.Model`` (shared by all robots).
      params: one robot's parameters (inside ``jax.vmap`` for a batch).
      trunk_body: body id of the trunk (payload and CoM shift act there).

    Returns:
      An ``mjx.Model`` whose friction, contact damping, body masses, inertias and trunk CoM are
      this robot's.
    """
    mass = model.body_mass * params.mass_scale
    mass = mass.at[trunk_body].add(params.payload)
    # inertia scales with the link's mass; the payload is taken as spread like the trunk itself
    inertia_scale = mass / jnp.maximum(model.body_mass, 1e-9)
    return model.replace(
        geom_friction=model.geom_friction.at[:, 0].set(params.friction),
        geom_solref=model.geom_solref.at[:, 1].set(params.damping_ratio),
        body_mass=mass,
        body_inertia=model.body_inertia * inertia_scale[:, None],
        body_ipos=model.body_ipos.at[trunk_body].add(params.com_shift),
    )
