"""The configuration of a run, as plain data: every setting of a training run in frozen dataclasses
with the paper's values as defaults, the named presets, and their JSON.

Importable with jax and numpy alone (no MuJoCo, flax, optax, orbax or tyro), so a run's
``config.json`` is read and written without the training stack (:func:`load_config`,
:func:`save_config`). The components import their configs from here, never the reverse:

* :class:`TrainConfig` (the run: robots, iterations, stages, checkpoints) and :data:`PRESETS`;
* :class:`EnvConfig` (``jaxloco.env``) with :class:`ObsScales`, :class:`NoiseConfig` and
  :class:`RobotConfig` (``jaxloco.robot``); its other parts are the primitives' own settings and
  live with them: ``terrain.TerrainConfig``, ``commands.CommandConfig``,
  ``footmap.FootMapConfig``, ``rewards.RewardWeights``, ``randomization.RandomizationConfig``;
* :class:`NetworkConfig` (``jaxloco.networks``) and :class:`PPOConfig` (``jaxloco.ppo``).

Every string setting is a ``Literal`` listing the values its component accepts. The command
line over these dataclasses (tyro, ``--set dotted.name=value``) is ``jaxloco.cli``.
"""

from __future__ import annotations

from jaxloco._moved import moved
from jaxloco.config._codec import (
    ConfigError,
    ConfigFileError,
    config_changes,
    config_from_dict,
    config_to_dict,
    load_config,
    save_config,
)
from jaxloco.config._env import (
    STABILITY_CRITERIA,
    BaseHeightReference,
    EnvConfig,
    NoiseConfig,
    ObsScales,
    StabilityCriterion,
)
from jaxloco.config._learning import (
    ENCODERS,
    Activation,
    AdvantageNormalization,
    AttentionImpl,
    ComputeDtype,
    ConvImpl,
    Encoder,
    MatmulPrecision,
    NetworkConfig,
    PPOConfig,
    Schedule,
)
from jaxloco.config._robot import (
    DEFAULT_TERRAIN_COLLISION,
    TERRAIN_COLLISION,
    RobotConfig,
    TerrainCollision,
)
from jaxloco.config._train import LOGGERS, PRESETS, TrainConfig

__all__ = [
    # the run
    "TrainConfig",
    "PRESETS",
    "LOGGERS",
    # the environment
    "EnvConfig",
    "ObsScales",
    "NoiseConfig",
    "StabilityCriterion",
    "BaseHeightReference",
    "STABILITY_CRITERIA",
    "RobotConfig",
    "TerrainCollision",
    "TERRAIN_COLLISION",
    "DEFAULT_TERRAIN_COLLISION",
    # the learner
    "NetworkConfig",
    "Encoder",
    "Activation",
    "ConvImpl",
    "AttentionImpl",
    "ComputeDtype",
    "MatmulPrecision",
    "ENCODERS",
    "PPOConfig",
    "Schedule",
    "AdvantageNormalization",
    # JSON and errors
    "ConfigError",
    "ConfigFileError",
    "config_to_dict",
    "config_from_dict",
    "config_changes",
    "save_config",
    "load_config",
]

# The command line moved to jaxloco.cli; the old path still works, with a DeprecationWarning.
__getattr__ = moved(__name__, {"parse_cli": "jaxloco.cli", "apply_overrides": "jaxloco.cli"})
