"""Running mean / variance of feature vectors, as pure functions on pytrees.

The statistics are kept per feature (the last axis of every leaf); every other axis of a batch
is a sample axis. Batches are merged with the parallel form of Welford's algorithm (Chan et al.
1979), so the result equals the mean and the (population) variance of all samples seen, whatever
the batch sizes, and no per-sample loop is needed.

``jaxloco.ppo`` keeps one :class:`RunningStats` over ``(Observation.proprio,
Observation.privileged)``; any pytree of ``(..., F)`` arrays works.

Example (two features, a batch of ``T x B = 2 x 2`` samples; any leading axes):

  >>> stats = init((jnp.zeros(2),))                           # one leaf, feature shape (2,)
  >>> x = jnp.array([[[1.0, 10.0], [3.0, 10.0]], [[5.0, 10.0], [7.0, 10.0]]])   # (2, 2, 2)
  >>> stats = update(stats, (x,))
  >>> stats.count, stats.mean[0], stats.var[0]                # 4 samples; var of 1, 3, 5, 7 = 5
  (Array(4., dtype=float32), Array([ 4., 10.], dtype=float32), Array([5., 0.], dtype=float32))
  >>> normalize(stats, (jnp.array([9.0, 10.0]),))[0]          # (9 - 4) / sqrt(5 + 1e-4); 0 / ...
  Array([2.236046, 0.      ], dtype=float32)
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

__all__ = ["RunningStats", "init", "update", "forget", "normalize", "denormalize"]

PyTree = Any


class RunningStats(NamedTuple):
    """Statistics of every sample seen so far.

    Attributes:
      count: ``()`` float32 number of samples merged (0 at init). float32 keeps ratios exact
        enough for ~1e9 samples; the mean and variance are unbiased by its rounding.
      mean: pytree like the features, ``(F,)`` leaves.
      var: pytree like the features, ``(F,)`` population variance (1 at init).
    """

    count: jnp.ndarray
    mean: PyTree
    var: PyTree


def init(example: PyTree) -> RunningStats:
    """Empty statistics for features shaped like ``example``'s last axes.

    Args:
      example: pytree of arrays ``(..., F)``; only the last axis's size is used.

    Returns:
      ``RunningStats`` with count 0, mean 0 and variance 1 (so :func:`normalize` is the identity
      before the first :func:`update`).
    """
    mean = jax.tree.map(lambda x: jnp.zeros(jnp.shape(x)[-1:], jnp.float32), example)
    var = jax.tree.map(lambda x: jnp.ones(jnp.shape(x)[-1:], jnp.float32), example)
    return RunningStats(jnp.zeros((), jnp.float32), mean, var)


def update(stats: RunningStats, batch: PyTree) -> RunningStats:
    """Merge a batch of samples into the statistics (parallel Welford / Chan update).

    Args:
      stats: the current statistics.
      batch: pytree like ``stats.mean`` with leaves ``(..., F)``; all leaves must have the same
        number of samples (product of the leading axes).

    Returns:
      The statistics of the old samples together with the batch's.
    """
    treedef = jax.tree.structure(stats.mean)
    means = treedef.flatten_up_to(stats.mean)
    variances = treedef.flatten_up_to(stats.var)
    xs = [jnp.asarray(x) for x in treedef.flatten_up_to(batch)]
    if not xs:
        return stats
    counts = {math.prod(x.shape[:-1]) for x in xs}
    if len(counts) != 1:
        shapes = [tuple(x.shape) for x in xs]
        raise ValueError(f"update: argument 'batch' leaves hold different sample counts: {shapes}")
    n = counts.pop()
    if n == 0:
        return stats
    total = stats.count + n
    w = n / total
    new_mean, new_var = [], []
    for mean, var, x in zip(means, variances, xs, strict=True):
        x = x.reshape(n, x.shape[-1]).astype(jnp.float32)
        b_mean = jnp.mean(x, axis=0)
        b_var = jnp.mean(jnp.square(x - b_mean), axis=0)
        delta = b_mean - mean
        new_mean.append(mean + delta * w)
        new_var.append(var * (1.0 - w) + b_var * w + jnp.square(delta) * w * (1.0 - w))
    new_mean = treedef.unflatten(new_mean)
    new_var = treedef.unflatten(new_var)
    return RunningStats(total, new_mean, new_var)


def forget(stats: RunningStats, keep: float) -> RunningStats:
    """The same mean and variance, weighted as if at most ``keep`` samples had been seen.

    For when the distribution of the samples changes (training's stage 2 turns on observation
    noise and domain randomization): later batches then move the statistics as fast as they did
    after ``keep`` samples, instead of by ``n / count`` of a count of ~1e9. A feature that was
    constant (variance 0, a gain of ``1 / sqrt(eps)`` in :func:`normalize`) reaches the new
    variance's share ``n / (keep + n)`` after one batch of ``n``.

    Args:
      stats: the statistics.
      keep: samples, ``> 0``; statistics of fewer samples are returned unchanged.

    Returns:
      ``stats`` with ``count = min(count, keep)``.

    Raises:
      ValueError: ``keep`` is not a positive number.
    """
    if not isinstance(keep, int | float) or isinstance(keep, bool) or not keep > 0:
        raise ValueError(f"forget: argument 'keep' must be a positive number of samples; "
                         f"got {keep!r}")
    count = jnp.minimum(stats.count, jnp.asarray(keep, stats.count.dtype))
    return stats._replace(count=count)


def normalize(stats: RunningStats, x: PyTree, clip: float = 10.0, eps: float = 1e-4) -> PyTree:
    """``clip((x - mean) / sqrt(var + eps), -clip, clip)`` leaf by leaf.

    Args:
      stats: the statistics.
      x: pytree like ``stats.mean`` with leaves ``(..., F)``.
      clip: bound of the normalised values (10, as Stable-Baselines' VecNormalize).
      eps: added to the variance; a constant feature (variance 0) maps to 0, and the largest gain
        is ``1 / sqrt(eps)`` = 100.

    Returns:
      Pytree like ``x``, float32.
    """
    return jax.tree.map(
        lambda v, m, s: jnp.clip((v - m) * jax.lax.rsqrt(s + eps), -clip, clip),
        x, stats.mean, stats.var,
    )


def denormalize(stats: RunningStats, x: PyTree, eps: float = 1e-4) -> PyTree:
    """Inverse of :func:`normalize` (for unclipped values): ``x * sqrt(var + eps) + mean``.

    Args:
      stats: running mean and variance, a pytree matching ``x``.
      x: normalized values, a pytree with the structure and leaf shapes of ``stats.mean``
        (leading batch axes allowed).
      eps: added to the variance, as in :func:`normalize`.

    Returns:
      ``x`` in the original units, same structure and shapes.
    """
    return jax.tree.map(lambda v, m, s: v * jnp.sqrt(s + eps) + m, x, stats.mean, stats.var)
