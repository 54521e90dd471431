"""jaxloco: pure-JAX locomotion primitives for quadrupeds and an MJX training loop.

The primitive modules (``frames``, ``stability``, ``commands``, ``kinematics``, ``footmap``,
``terrain``, ``rewards``, ``randomization``) and ``distributions`` need only jax; import them
directly, e.g. ``from jaxloco.stability import cop_margin``. A run's configuration
(``jaxloco.config``) is plain data that needs jax and numpy alone. ``docs/architecture.md`` draws
the layers; ``import jaxloco`` imports nothing and changes nothing in the interpreter.
"""

__all__ = [
    "checkpoint",
    "cli",
    "commands",
    "config",
    "curriculum",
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
