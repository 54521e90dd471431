"""jaxloco: pure-JAX locomotion primitives for quadrupeds and an MJX training loop.

The primitive modules (``frames``, ``stability``, ``commands``, ``kinematics``, ``footmap``,
``terrain``) need only jax; import them directly, e.g. ``from jaxloco.stability import cop_margin``.
"""

__version__ = "0.1.0"
