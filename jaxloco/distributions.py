"""Diagonal Gaussian helpers for the policy's action distribution (jax only).

The last axis is the action dimension ``A``; every function takes any leading batch axes. Used by
the actor-critic (:mod:`jaxloco.networks`) and the PPO loss (:mod:`jaxloco.ppo`); kept here so
that ``jaxloco.ppo`` needs no flax (brax keeps them apart the same way, in
``brax/training/distribution.py``). ``jaxloco.networks`` re-exports the four names.

Example:
  >>> mean, log_std = jnp.zeros(2), jnp.zeros(2)
  >>> gaussian_log_prob(mean, log_std, jnp.zeros(2))        # -log(2 pi) for a 2-d N(0, I)
  Array(-1.837877, dtype=float32)
  >>> gaussian_entropy(log_std)                             # 1 + log(2 pi)
  Array(2.837877, dtype=float32)
  >>> gaussian_kl(jnp.ones(2), log_std, mean, log_std)      # sum((m_p - m_q)^2) / 2
  Array(1., dtype=float32)
  >>> gaussian_sample(jax.random.key(0), jnp.zeros((8, 2)), log_std).shape
  (8, 2)
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

__all__ = ["gaussian_log_prob", "gaussian_entropy", "gaussian_kl", "gaussian_sample"]

_LOG_2PI = math.log(2.0 * math.pi)


def gaussian_log_prob(mean: jnp.ndarray, log_std: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
    """Log density of ``x`` under ``N(mean, exp(log_std)^2)``, summed over the last axis.

    Args:
      mean, log_std, x: ``(..., A)`` (broadcastable).

    Returns:
      ``(...)`` log probability density (nats).
    """
    z = (x - mean) * jnp.exp(-log_std)
    return jnp.sum(-0.5 * z * z - log_std - 0.5 * _LOG_2PI, axis=-1)


def gaussian_entropy(log_std: jnp.ndarray) -> jnp.ndarray:
    """Differential entropy of a diagonal Gaussian: ``sum(log_std + 0.5 (1 + log 2 pi))``.

    Args:
      log_std: ``(..., A)``.

    Returns:
      ``(...)`` entropy, nats.
    """
    return jnp.sum(log_std + 0.5 * (1.0 + _LOG_2PI), axis=-1)


def gaussian_kl(
    mean_p: jnp.ndarray, log_std_p: jnp.ndarray, mean_q: jnp.ndarray, log_std_q: jnp.ndarray
) -> jnp.ndarray:
    """``KL(p || q)`` of two diagonal Gaussians, summed over the last axis.

    rsl_rl's adaptive learning rate uses ``p`` = the old (behaviour) policy, ``q`` = the new one:
    ``sum(log(s_q / s_p) + (s_p^2 + (m_p - m_q)^2) / (2 s_q^2) - 1/2)``.

    Args:
      mean_p, log_std_p, mean_q, log_std_q: ``(..., A)`` (broadcastable).

    Returns:
      ``(...)`` KL divergence >= 0, nats.
    """
    var_ratio = jnp.exp(2.0 * (log_std_p - log_std_q))
    mahal = jnp.square(mean_p - mean_q) * jnp.exp(-2.0 * log_std_q)
    return jnp.sum(log_std_q - log_std_p + 0.5 * (var_ratio + mahal) - 0.5, axis=-1)


def gaussian_sample(key: jax.Array, mean: jnp.ndarray, log_std: jnp.ndarray) -> jnp.ndarray:
    """A sample of the diagonal Gaussian ``N(mean, exp(log_std)^2)``.

    Args:
      key: PRNG key.
      mean: ``(..., A)`` the distribution's mean.
      log_std: ``(..., A)`` or broadcastable (e.g. ``(A,)``), natural log of the std.

    Returns:
      ``(..., A)`` shaped and typed like ``mean``.
    """
    return mean + jnp.exp(log_std) * jax.random.normal(key, jnp.shape(mean), mean.dtype)
