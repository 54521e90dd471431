"""jaxloco: pure-JAX locomotion primitives for quadrupeds and an MJX training loop.

The primitive modules (``frames``, ``stability``, ``commands``, ``kinematics``, ``footmap``,
``terrain``) and ``distributions`` need only jax; import them directly, e.g.
``from jaxloco.stability import cop_margin``.
"""

from jaxloco import _quiet_mjx  # stdlib only: keeps mjx's "no warp installed" notice quiet

_quiet_mjx.install()

__all__ = [
    "commands",
    "curriculum",
    "distributions",
    "env",
    "evaluation",
    "footmap",
    "frames",
    "kinematics",
    "networks",
    "normalization",
    "observation",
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
