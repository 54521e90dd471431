"""The paper's reward terms (its Table "Definition of rewards"), one small function each.

Every term is a pure function of arrays with any leading batch axes, returning the *unweighted*
value (penalties are returned as non-negative magnitudes and enter with a negative weight).
``RewardWeights`` holds the paper's weights; ``total_reward`` scales each term by its weight and by
the control period ``dt`` (legged_gym multiplies every scale by ``dt``, so the paper's weights,
which come from a legged_gym configuration, are per second), sums them, and returns the terms by
name for logging as ``reward/<name>``.

Frames: velocities named ``B_`` are in the base frame; ``W_`` in the world frame. Units SI.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax.numpy as jnp

__all__ = [
    "TRACKING_SIGMA",
    "RewardWeights",
    "RewardTerms",
    "tracking_kernel",
    "lin_vel_tracking",
    "ang_vel_tracking",
    "lin_vel_z",
    "ang_vel_xy",
    "torques",
    "joint_acc",
    "base_height",
    "action_rate",
    "collisions",
    "stumble",
    "striking_feet",
    "joint_error",
    "total_reward",
]


TRACKING_SIGMA = 0.5
"""The paper's tracking kernel width: ``phi(x) = exp(-|x|^2 / 0.5)`` (the one default of
``RewardWeights.tracking_sigma`` and of the tracking functions' ``sigma``)."""


@dataclasses.dataclass(frozen=True)
class RewardWeights:
    """Weights of the reward terms, the paper's values (Table "Definition of rewards").

    Penalty weights are negative here (the paper lists magnitudes and minus signs in the
    definitions). ``tracking_sigma`` is the 0.5 of ``phi(x) = exp(-|x|^2 / 0.5)``.
    ``only_positive_rewards`` clips the step's total at 0 as legged_gym does by default (the paper
    trains with legged_gym and does not say otherwise).
    """

    lin_vel_tracking: float = 1.5
    ang_vel_tracking: float = 0.5
    lin_vel_z: float = -1.0
    ang_vel_xy: float = -0.05
    torques: float = -1e-4
    joint_acc: float = -2.5e-7
    base_height: float = -1.0
    action_rate: float = -0.03
    collisions: float = -1.0
    stumble: float = -0.1
    joint_error: float = -0.04
    stability: float = 1.0
    tracking_sigma: float = TRACKING_SIGMA
    only_positive_rewards: bool = True


class RewardTerms(NamedTuple):
    """The unweighted value of every term at one step, each ``(...)``."""

    lin_vel_tracking: jnp.ndarray
    ang_vel_tracking: jnp.ndarray
    lin_vel_z: jnp.ndarray
    ang_vel_xy: jnp.ndarray
    torques: jnp.ndarray
    joint_acc: jnp.ndarray
    base_height: jnp.ndarray
    action_rate: jnp.ndarray
    collisions: jnp.ndarray
    stumble: jnp.ndarray
    joint_error: jnp.ndarray
    stability: jnp.ndarray


def tracking_kernel(error: jnp.ndarray, sigma: float = TRACKING_SIGMA) -> jnp.ndarray:
    """``phi(x) = exp(-|x|^2 / sigma)`` over the last axis.

    Args:
      error: ``(..., k)`` tracking error.
      sigma: the kernel width (0.5 in the paper), in the squared units of ``error``.

    Returns:
      ``(...)`` in (0, 1], 1 at zero error.
    """
    return jnp.exp(-jnp.sum(jnp.square(error), axis=-1) / sigma)


def lin_vel_tracking(
    B_cmd_xy: jnp.ndarray, B_v_xy: jnp.ndarray, sigma: float = TRACKING_SIGMA
) -> jnp.ndarray:
    """``phi(v_cmd_local - v_local)``, the linear velocity tracking reward.

    Args:
      B_cmd_xy: ``(..., 2)`` m/s, commanded planar velocity, base frame.
      B_v_xy: ``(..., 2)`` m/s, planar base velocity, base frame.
      sigma: kernel width, (m/s)^2 (see ``tracking_kernel``).

    Returns:
      ``(...)`` in (0, 1].
    """
    return tracking_kernel(B_cmd_xy - B_v_xy, sigma)


def ang_vel_tracking(
    yaw_rate_cmd: jnp.ndarray, B_w_z: jnp.ndarray, sigma: float = TRACKING_SIGMA
) -> jnp.ndarray:
    """``phi(w_cmd - w_yaw)``, the yaw-rate tracking reward.

    Args:
      yaw_rate_cmd: ``(...)`` rad/s, commanded yaw rate.
      B_w_z: ``(...)`` rad/s, base yaw rate (base frame z).
      sigma: kernel width, (rad/s)^2 (see ``tracking_kernel``).

    Returns:
      ``(...)`` in (0, 1].
    """
    return tracking_kernel((yaw_rate_cmd - B_w_z)[..., None], sigma)


def lin_vel_z(B_v: jnp.ndarray) -> jnp.ndarray:
    """``v_z^2``, the vertical base velocity penalty.

    Args:
      B_v: ``(..., 3)`` m/s, base linear velocity, base frame.

    Returns:
      ``(...)`` m^2/s^2.
    """
    return jnp.square(B_v[..., 2])


def ang_vel_xy(B_w: jnp.ndarray) -> jnp.ndarray:
    """``|w_xy|^2``, the roll and pitch rate penalty.

    The paper writes ``|w|^2``; its framework (legged_gym) penalises roll and pitch rates only,
    since the yaw rate is commanded. We follow legged_gym.

    Args:
      B_w: ``(..., 3)`` rad/s, base angular velocity, base frame.

    Returns:
      ``(...)`` rad^2/s^2.
    """
    return jnp.sum(jnp.square(B_w[..., :2]), axis=-1)


def torques(tau: jnp.ndarray) -> jnp.ndarray:
    """``|tau|^2``, the joint torque penalty.

    Args:
      tau: ``(..., 12)`` N m, joint torques.

    Returns:
      ``(...)`` N^2 m^2.
    """
    return jnp.sum(jnp.square(tau), axis=-1)


def joint_acc(qd: jnp.ndarray, last_qd: jnp.ndarray, dt: float) -> jnp.ndarray:
    """``|(qd - last_qd) / dt|^2``, the joint acceleration penalty.

    Args:
      qd: ``(..., 12)`` rad/s, joint velocities at this control step.
      last_qd: ``(..., 12)`` rad/s, joint velocities at the previous control step.
      dt: control period, s.

    Returns:
      ``(...)`` rad^2/s^4.
    """
    return jnp.sum(jnp.square((qd - last_qd) / dt), axis=-1)


def base_height(base_z_above_terrain: jnp.ndarray, target: float) -> jnp.ndarray:
    """``(z_target - z)^2``, the base height penalty.

    Args:
      base_z_above_terrain: ``(...)`` m, base height above the terrain under it.
      target: m, the target base height.

    Returns:
      ``(...)`` m^2.
    """
    return jnp.square(target - base_z_above_terrain)


def action_rate(action: jnp.ndarray, last_action: jnp.ndarray) -> jnp.ndarray:
    """``|a_t - a_{t-1}|^2``, the action rate penalty.

    Args:
      action: ``(..., 12)`` this step's action (policy output units).
      last_action: ``(..., 12)`` the previous step's action.

    Returns:
      ``(...)`` in squared action units.
    """
    return jnp.sum(jnp.square(action - last_action), axis=-1)


def collisions(n_collisions: jnp.ndarray) -> jnp.ndarray:
    """The number of thigh and calf contacts with the terrain, as a float penalty.

    Args:
      n_collisions: ``(...)`` count of thigh and calf contacts (any numeric dtype).

    Returns:
      ``(...)`` float32 count.
    """
    return jnp.asarray(n_collisions, jnp.float32)


def striking_feet(W_f_feet: jnp.ndarray) -> jnp.ndarray:
    """Which feet have a contact force that is mostly horizontal, ``|f_xy| > 5 |f_z|`` (a foot
    striking an edge or a riser).

    Args:
      W_f_feet: ``(..., 4, 3)`` N, contact force on each foot.

    Returns:
      ``(..., 4)`` bool (False for a foot with no contact force).
    """
    f_xy = jnp.sqrt(jnp.sum(jnp.square(W_f_feet[..., :2]), axis=-1) + 1e-12)
    return f_xy > 5.0 * jnp.abs(W_f_feet[..., 2]) + 1e-6


def stumble(W_f_feet: jnp.ndarray) -> jnp.ndarray:
    """The number of feet whose contact force is mostly horizontal (:func:`striking_feet`).

    Args:
      W_f_feet: ``(..., 4, 3)`` N, contact force on each foot.

    Returns:
      ``(...)`` count in 0..4 (a foot with no contact force counts 0).
    """
    return jnp.sum(striking_feet(W_f_feet), axis=-1).astype(jnp.float32)


def joint_error(q: jnp.ndarray, q_default: jnp.ndarray) -> jnp.ndarray:
    """``|q_default - q|^2``, the deviation from the default joint positions.

    Args:
      q: ``(..., 12)`` rad, joint positions.
      q_default: ``(..., 12)`` rad (or broadcastable, e.g. ``(12,)``), default joint positions.

    Returns:
      ``(...)`` rad^2.
    """
    return jnp.sum(jnp.square(q_default - q), axis=-1)


def total_reward(
    terms: RewardTerms, weights: RewardWeights, dt: float
) -> tuple[jnp.ndarray, RewardTerms]:
    """Weighted sum of the terms, scaled by the control period.

    Args:
      terms: unweighted values, each ``(...)``.
      weights: the weights (penalties negative).
      dt: control period, s (0.02 at 50 Hz).

    Returns:
      ``(total (...), weighted_terms)``: the step's reward (clipped at 0 when
      ``weights.only_positive_rewards``) and each term times ``weight * dt``, for logging.
    """
    weighted = RewardTerms(
        *(getattr(weights, name) * dt * v for name, v in zip(terms._fields, terms, strict=True))
    )
    total = sum(weighted)
    if weights.only_positive_rewards:
        total = jnp.maximum(total, 0.0)
    return total, weighted
