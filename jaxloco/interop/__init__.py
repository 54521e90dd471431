"""jaxloco inside other people's code: MuJoCo Playground's Go1 and brax's PPO trainer.

Two adapters, each in its own module, each importing its third-party package only there (install
them with ``pip install -e ".[interop]"``); ``import jaxloco`` and the primitives never need them:

* :mod:`jaxloco.interop.playground`: a wrapper for Playground's Go1 joystick environments whose
  reward gains the paper's CoP stability term (``jaxloco.stability``) from the Go1's own foot
  positions and contact forces, and whose observation can carry the foot position map
  (``jaxloco.footmap``) with the Go1's leg geometry (``jaxloco.kinematics.LegGeometry``).
* :mod:`jaxloco.interop.brax`: :class:`~jaxloco.env.LocomotionEnv` behind brax's ``Env``
  interface, so that ``brax.training.agents.ppo.train`` trains on jaxloco's terrain curriculum.

``docs/interop.md`` shows both in use and gives the pins that install together. Import the
submodule you need (``from jaxloco.interop import brax``): the package import loads neither.
"""

__all__: list[str] = []
