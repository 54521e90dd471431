"""The array formulas of PPO, no PPO type in them: GAE with terminations and time-outs kept
apart, the advantages' normalisation, the clipped surrogate and value losses, rsl_rl's adaptive
learning rate and the explained variance. Their public path is :mod:`jaxloco.ppo`, which builds
the loss and the update from them.

Axes: ``T`` = steps per environment in one rollout, ``B`` = environments.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxloco import _validate

__all__ = ["gae", "normalize_advantage", "surrogate_loss", "value_loss",
           "adaptive_learning_rate", "explained_variance"]


def gae(
    reward: jnp.ndarray,
    value: jnp.ndarray,
    termination: jnp.ndarray,
    truncation: jnp.ndarray,
    truncation_value: jnp.ndarray,
    last_value: jnp.ndarray,
    gamma: float = 0.99,
    lam: float = 0.95,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Generalised advantage estimates with terminations and time-outs kept apart.

    With ``term_t`` = termination, ``trunc_t`` = truncation and not termination,
    ``done_t = term_t or trunc_t``, ``V_T = last_value``::

        r'_t    = r_t + gamma * trunc_t * truncation_value_t     # time-out bootstrap (rsl_rl)
        delta_t = r'_t + gamma * (1 - done_t) * V_{t+1} - V_t
        A_t     = delta_t + gamma * lam * (1 - done_t) * A_{t+1}  # A_T = 0, reverse lax.scan
        R_t     = A_t + V_t

    Args:
      reward, value, termination, truncation, truncation_value: ``[T, B]``.
      last_value: ``[B]``.
      gamma: discount.
      lam: GAE lambda.

    Returns:
      ``(advantage, returns)``, both ``[T, B]`` float32.

    Example (``T = 2`` steps of ``B = 1`` robot, reward 1, value 0, ``gamma`` 0.5, ``lam`` 1):

      >>> r, v, no = jnp.ones((2, 1)), jnp.zeros((2, 1)), jnp.zeros((2, 1))
      >>> gae(r, v, no, no, v, jnp.zeros(1), gamma=0.5, lam=1.0)[1][:, 0]  # R_0 = 1 + 0.5 R_1
      Array([1.5, 1. ], dtype=float32)
      >>> timeout = jnp.array([[1.0], [0.0]])      # a time-out at t = 0, V(o_1) = 2 bootstraps:
      >>> gae(r, v, no, timeout, 2 * r, jnp.zeros(1), gamma=0.5, lam=1.0)[1][:, 0]  # 1 + 0.5 * 2
      Array([2., 1.], dtype=float32)
    """
    reward = _validate.trailing("gae", "reward", reward, (None, None))
    shape = reward.shape
    for name, x in (("value", value), ("termination", termination), ("truncation", truncation),
                    ("truncation_value", truncation_value)):
        if jnp.shape(x) != shape:
            raise ValueError(f"gae: argument '{name}' has shape {jnp.shape(x)}; expected {shape}")
    if jnp.shape(last_value) != shape[1:]:
        raise ValueError(
            f"gae: argument 'last_value' has shape {jnp.shape(last_value)}; expected {shape[1:]}"
        )
    f32 = jnp.float32
    term = jnp.asarray(termination).astype(f32)
    trunc = jnp.asarray(truncation).astype(f32) * (1.0 - term)
    not_done = (1.0 - term) * (1.0 - trunc)
    value = jnp.asarray(value, f32)
    reward = reward.astype(f32) + gamma * trunc * jnp.asarray(truncation_value, f32)
    next_value = jnp.concatenate([value[1:], jnp.asarray(last_value, f32)[None]], axis=0)
    delta = reward + gamma * not_done * next_value - value

    def step(acc, x):
        delta_t, not_done_t = x
        acc = delta_t + gamma * lam * not_done_t * acc
        return acc, acc

    _, advantage = jax.lax.scan(step, jnp.zeros(shape[1:], f32), (delta, not_done), reverse=True)
    return advantage, advantage + value


def normalize_advantage(advantage: jnp.ndarray) -> jnp.ndarray:
    """``(A - mean(A)) / (std(A) + 1e-8)`` over all elements (rsl_rl's normalisation).

    Args:
      advantage: advantages, any shape (``[T, B]`` for the batch, ``[N]`` for a minibatch).

    Returns:
      The normalised advantages, shaped like ``advantage``: mean 0, standard deviation 1 (0
      where every advantage is equal).
    """
    return (advantage - jnp.mean(advantage)) / (jnp.std(advantage) + 1e-8)


def surrogate_loss(
    log_prob: jnp.ndarray, old_log_prob: jnp.ndarray, advantage: jnp.ndarray, clip: float = 0.2
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """PPO's clipped surrogate, as a loss to minimise.

    ``mean(max(-A * ratio, -A * clip(ratio, 1 - clip, 1 + clip)))``, ``ratio = exp(log_prob -
    old_log_prob)``. At ratio 1 it is ``-mean(A)``.

    Args:
      log_prob, old_log_prob, advantage: same shape ``(...)``.
      clip: clip range epsilon.

    Returns:
      ``(loss, clip_fraction)``: scalar loss and the fraction with ``|ratio - 1| > clip``.
    """
    ratio = jnp.exp(log_prob - old_log_prob)
    unclipped = -advantage * ratio
    clipped = -advantage * jnp.clip(ratio, 1.0 - clip, 1.0 + clip)
    clip_fraction = jnp.mean((jnp.abs(ratio - 1.0) > clip).astype(jnp.float32))
    return jnp.mean(jnp.maximum(unclipped, clipped)), clip_fraction


def value_loss(
    value: jnp.ndarray,
    old_value: jnp.ndarray,
    returns: jnp.ndarray,
    clip: float = 0.2,
    clipped: bool = True,
) -> jnp.ndarray:
    """rsl_rl's value loss: ``mean(max((V - R)^2, (V_old + clip(V - V_old, +-clip) - R)^2))``.

    Args:
      value: ``(...)`` current value.
      old_value: ``(...)`` value at collection.
      returns: ``(...)`` GAE return targets.
      clip: clip range of the value change.
      clipped: if False, ``mean((V - R)^2)``.

    Returns:
      Scalar loss (no 1/2 factor, as rsl_rl).
    """
    err = jnp.square(value - returns)
    if not clipped:
        return jnp.mean(err)
    v_clipped = old_value + jnp.clip(value - old_value, -clip, clip)
    return jnp.mean(jnp.maximum(err, jnp.square(v_clipped - returns)))


def adaptive_learning_rate(
    learning_rate: jnp.ndarray,
    kl: jnp.ndarray,
    desired_kl: float = 0.01,
    factor: float = 1.5,
    lr_min: float = 1e-5,
    lr_max: float = 1e-2,
) -> jnp.ndarray:
    """rsl_rl's KL rule for one minibatch.

    If ``kl > 2 desired``: ``lr = max(lr_min, lr / factor)``; elif ``0 < kl < desired / 2``:
    ``lr = min(lr_max, lr * factor)``; else unchanged.

    Args:
      learning_rate: ``()`` current learning rate.
      kl: ``()`` mean KL(old || new) of the minibatch.
      desired_kl, factor, lr_min, lr_max: the rule's constants.

    Returns:
      ``()`` the new learning rate.
    """
    down = jnp.maximum(lr_min, learning_rate / factor)
    up = jnp.minimum(lr_max, learning_rate * factor)
    return jnp.where(
        kl > 2.0 * desired_kl,
        down,
        jnp.where((kl > 0.0) & (kl < 0.5 * desired_kl), up, learning_rate),
    )


def explained_variance(prediction: jnp.ndarray, target: jnp.ndarray) -> jnp.ndarray:
    """``1 - Var(target - prediction) / Var(target)``; 0 where ``Var(target)`` is 0.

    The variances are taken over all elements (e.g. the rollout's ``(T, B)``).

    Args:
      prediction: value predictions, any shape.
      target: the regression targets (returns), shaped like ``prediction``.

    Returns:
      A scalar: 1 for a perfect fit, 0 for predicting the mean, negative for worse.
    """
    var_t = jnp.var(target)
    safe = jnp.where(var_t > 0, var_t, 1.0)
    return jnp.where(var_t > 0, 1.0 - jnp.var(target - prediction) / safe, 0.0)
