"""jaxloco: pure-JAX locomotion primitives for quadrupeds and an MJX training loop.

The core install (jax and numpy) covers the jax-only modules: ``frames``, ``stability``,
``commands``, ``kinematics``, ``footmap``, ``terrain``, ``curriculum``, ``observation``,
``rewards``, ``randomization``, ``distributions``, ``normalization`` and ``config``; import them
directly, e.g. ``from jaxloco.stability import cop_margin``. ``deployment`` (an exported
policy's format) and ``policy`` (the policy type and loader) import numpy alone: an export loads
without JAX (with onnxruntime), a checkpoint with the ``train`` extra. A run's configuration
(``jaxloco.config``) is plain data. The other modules need an extra of ``pyproject.toml``, and
say which one when it is missing. ``docs/architecture.md`` draws the layers; ``import jaxloco``
imports nothing and changes nothing in the interpreter.
"""

__all__ = [
    "checkpoint",
    "cli",
    "commands",
    "config",
    "curriculum",
    "deployment",
    "distributions",
    "env",
    "evaluation",
    "export",
    "footmap",
    "frames",
    "kinematics",
    "learner",
    "networks",
    "normalization",
    "observation",
    "play",
    "policy",
    "ppo",
    "randomization",
    "rewards",
    "robot",
    "stability",
    "terrain",
    "training",
]
"""The public submodules. ``import jaxloco`` imports none of them (the package import stays
light); import the ones you need, e.g. ``import jaxloco.training``. ``from jaxloco import *``
imports them all, MuJoCo, flax and orbax with them."""

__version__ = "0.1.0"
