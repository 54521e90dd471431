"""The learner of a run: ``config.network``'s actor-critic trained by PPO with ``config.ppo``.

:func:`make_stage_ppo` is the one place the :class:`~jaxloco.ppo.PPO` of a
:class:`~jaxloco.config.TrainConfig` is built: training, the checkpoint loader and the evaluation
all get theirs here. Equal configurations get the same object (a small cache of the last few), so
every policy of one architecture has the same ``ppo.mode`` and the jitted rollouts that take it
as a static argument compile once for all of them.
"""

from __future__ import annotations

import dataclasses
import functools

from jaxloco.config import NetworkConfig, PPOConfig, TrainConfig
from jaxloco.networks import make_actor_critic
from jaxloco.ppo import PPO, make_ppo

__all__ = ["make_stage_ppo"]


@functools.lru_cache(maxsize=16)
def _make_ppo(network: NetworkConfig, ppo: PPOConfig) -> PPO:
    return make_ppo(make_actor_critic(network), ppo)


def make_stage_ppo(config: TrainConfig, stage: int = 1) -> PPO:
    """PPO of training stage 1 (``config.ppo``) or 2 (entropy ``config.stage2_entropy_coef``).

    Args:
      config: the training configuration (its ``network``, ``ppo``, ``stage2_entropy_coef``).
      stage: 1 or 2.

    Returns:
      The :class:`~jaxloco.ppo.PPO` of ``config.network``'s actor-critic; the same object for
      equal ``(network, stage's PPOConfig)``.

    Raises:
      ValueError: ``stage`` is not 1 or 2, or the network or PPO configuration is invalid (the
        message names the field).
    """
    if stage == 1:
        return _make_ppo(config.network, config.ppo)
    if stage == 2:
        return _make_ppo(config.network,
                         dataclasses.replace(config.ppo, entropy_coef=config.stage2_entropy_coef))
    raise ValueError(f"make_stage_ppo: argument 'stage' must be 1 or 2; got {stage!r}")
