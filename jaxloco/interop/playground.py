"""The paper's CoP stability term (and optionally the foot position map) in MuJoCo Playground's Go1.

Playground's Go1 joystick environments (``Go1JoystickFlatTerrain``, ``Go1JoystickRoughTerrain``)
are blind and have no stability term. :class:`StabilityWrapper` adds both from jaxloco's public
primitives, reading everything from the Go1's own simulation state:

* foot positions: the Go1's foot sites (``FR``, ``FL``, ``RR``, ``RL``: the foot spheres' centres,
  jaxloco's foot order), world frame, minus the trunk's position, so that the numbers stay small
  (``jaxloco.stability`` is invariant under translating and rotating the frame);
* foot normal forces: the vertical component of the terrain's contact force on each foot sphere
  (MJX's contact solution, ``jaxloco.robot.geom_contact_forces``: normal and friction, the
  foot-floor contacts having ``condim=3``; on flat ground the vertical part is the normal force);
* the margin: ``jaxloco.stability.cop_margin`` of those, a foot counting as in contact above
  ``StabilityConfig.min_force``; the reward term ``weight * stability_reward(margin)``.

Playground sums its scaled reward terms, multiplies by the control period and clips the total at
0; the stability term is added after that clip, also times the control period
(``reward + weight * r_stability * dt``), so that the clip cannot hide it. It is logged as
``metrics["reward/stability"]`` (weighted, before ``dt``, as Playground logs its terms) beside
``metrics["stability/margin"]`` (m).

The foot position map (``StabilityConfig.footmap``, off by default) comes from forward kinematics
of the Go1's joint angles with the Go1's leg geometry read from its model
(:func:`go1_leg_geometry`: ``jaxloco.kinematics`` takes any three-joint leg), in the yaw frame
(``jaxloco.footmap.foot_map_from_joints``), flattened and appended to both observation entries
(``"state"`` and ``"privileged_state"``).

Playground's JAX environments are frozen at release 0.2.0; this module is written against it
(``pip install -e ".[interop]"``). It imports ``mujoco_playground`` only inside the functions
that need it. The Go1's visual meshes are not in Playground's wheel; :func:`ensure_go1_meshes`
writes tiny placeholders where Playground looks for them (visual geoms do not collide and every
Go1 body has an explicit inertial, so the physics is unchanged).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import footmap, kinematics, stability
from jaxloco.robot import geom_contact_forces

__all__ = [
    "GO1_FEET",
    "GO1_JOINTS",
    "GO1_MESHES",
    "GO1_ENVS",
    "StabilityConfig",
    "FootState",
    "ensure_go1_meshes",
    "go1_leg_geometry",
    "StabilityWrapper",
    "load_go1",
    "ppo_params",
    "train_go1",
]

GO1_FEET = ("FR", "FL", "RR", "RL")
"""The Go1's foot site and foot geom names, in jaxloco's foot order."""

GO1_JOINTS = tuple(f"{leg}_{part}_joint" for leg in GO1_FEET for part in ("hip", "thigh", "calf"))
"""The Go1's 12 joint names in jaxloco's order: FR, FL, RR, RL x (hip abduction, thigh, calf)."""

GO1_MESHES = ("trunk", "hip", "thigh_mirror", "calf", "thigh")
"""The Go1's visual mesh files (``<name>.stl``) Playground's model refers to."""

GO1_ENVS = ("Go1JoystickFlatTerrain", "Go1JoystickRoughTerrain")
"""The Playground environments :func:`load_go1` builds (the joystick task, flat or rough)."""


@dataclasses.dataclass(frozen=True)
class StabilityConfig:
    """The stability term and the optional foot-map observation added to a Go1 environment.

    Attributes:
      weight: the stability reward's weight (the paper's: 1.0); 0 logs the margin and changes
        nothing else.
      min_force: N, a foot pushing harder than this is in contact (``cop_margin``'s
        ``min_force``; legged_gym's 1 N).
      outside_penalty, outside_slope: ``stability_reward``'s bound and slope outside the support
        polygon (jaxloco's defaults).
      footmap: the foot position map appended to the observation, or ``None`` (default) for the
        Go1's own observation.

    ``weight``, ``min_force`` and ``outside_penalty`` must be finite and >= 0, ``outside_slope``
    finite and > 0; construction raises ``ValueError`` naming the field otherwise.
    """

    weight: float = 1.0
    min_force: float = stability.MIN_CONTACT_FORCE
    outside_penalty: float = stability.OUTSIDE_PENALTY
    outside_slope: float = stability.OUTSIDE_SLOPE
    footmap: footmap.FootMapConfig | None = None

    def __post_init__(self) -> None:
        for name in ("weight", "min_force", "outside_penalty", "outside_slope"):
            value = getattr(self, name)
            strict = name == "outside_slope"
            ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(
                value) and (value > 0 if strict else value >= 0)
            if not ok:
                raise ValueError(f"StabilityConfig: argument '{name}' must be a finite number "
                                 f"{'>' if strict else '>='} 0; got {value!r}")


class FootState(NamedTuple):
    """What the stability term reads of one Go1 at one instant.

    Attributes:
      feet_xy: ``(4, 2)`` m, foot sphere centres (FR, FL, RR, RL) minus the trunk's position,
        world axes.
      normal_forces: ``(4,)`` N, the vertical component of the terrain's contact force on each
        foot (0 in the air).
    """

    feet_xy: jnp.ndarray
    normal_forces: jnp.ndarray


def _playground_mjx_env():
    from mujoco_playground._src import mjx_env  # MENAGERIE_PATH has no public alias in 0.2.0

    return mjx_env


def _placeholder_stl() -> bytes:
    """A binary STL of one 1 cm tetrahedron."""
    a, b, c, d = (0, 0, 0), (0.01, 0, 0), (0, 0.01, 0), (0, 0, 0.01)
    faces = ((a, b, c), (a, c, d), (a, d, b), (b, c, d))
    out = b"\0" * 80 + struct.pack("<I", len(faces))
    for face in faces:
        out += struct.pack("<3f", 0.0, 0.0, 0.0)
        for vertex in face:
            out += struct.pack("<3f", *vertex)
        out += b"\0\0"
    return out


def ensure_go1_meshes(folder: Path | None = None) -> list[Path]:
    """Write placeholder visual meshes for the Go1 where Playground looks for them, if absent.

    Playground 0.2.0 loads the Go1's meshes from its ``external_deps/mujoco_menagerie`` folder,
    which its wheel does not ship (it clones MuJoCo Menagerie there on first use, which needs the
    network). Each missing ``GO1_MESHES`` file is written as a 1 cm tetrahedron; files that exist
    (a real Menagerie checkout) are left alone. Only visual geoms use the meshes: they do not
    collide, and every Go1 body has an explicit inertial, so masses and contacts are unchanged.
    Once the folder exists Playground no longer tries to clone Menagerie, so its other robots
    need their own assets there.

    Args:
      folder: where to write; default Playground's ``mujoco_menagerie/unitree_go1/assets``.

    Returns:
      The mesh files written (empty if all were there).
    """
    if folder is None:
        folder = Path(str(_playground_mjx_env().MENAGERIE_PATH)) / "unitree_go1" / "assets"
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for name in GO1_MESHES:
        path = folder / f"{name}.stl"
        if not path.exists():
            path.write_bytes(_placeholder_stl())
            written.append(path)
    return written


def go1_leg_geometry(mj_model) -> kinematics.LegGeometry:
    """The Go1's leg dimensions read from its MuJoCo model, for ``jaxloco.kinematics``.

    The Go1's legs have the A1's structure (hip abduction about x at the hip body, thigh and knee
    about y, the foot sphere below the calf), only other lengths: Playground's model gives hips
    at (+-0.1881, +-0.04675, 0) m, a 0.08 m thigh offset, 0.213 m thigh and calf and a 0.023 m
    foot sphere.

    Args:
      mj_model: the Go1's ``mujoco.MjModel`` (a Playground Go1 environment's ``mj_model``).

    Returns:
      The ``LegGeometry``: ``kinematics.foot_positions(q, geometry)`` are the foot sites'
      positions in the trunk frame.

    Raises:
      ValueError: a model without the Go1's bodies, sites or geoms (named in the message).
    """
    import mujoco

    def ident(obj, name):
        i = mujoco.mj_name2id(mj_model, obj, name)
        if i < 0:
            raise ValueError(f"go1_leg_geometry: the model has no {obj.name[6:].lower()} "
                             f"named {name!r}")
        return i

    body, site, geom = mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_SITE, mujoco.mjtObj.mjOBJ_GEOM
    hips = tuple(tuple(float(c) for c in mj_model.body_pos[ident(body, f"{leg}_hip")])
                 for leg in GO1_FEET)
    thigh = mj_model.body_pos[ident(body, "FR_thigh")]
    calf = mj_model.body_pos[ident(body, "FR_calf")]
    foot = mj_model.site_pos[ident(site, "FR")]
    return kinematics.LegGeometry(
        hip_positions=hips,
        thigh_offset=float(abs(thigh[1])),
        thigh_length=float(-calf[2]),
        calf_length=float(-foot[2]),
        foot_radius=float(mj_model.geom_size[ident(geom, "FR"), 0]),
    )


class StabilityWrapper:
    """A Playground Go1 environment whose reward gains the paper's CoP stability term.

    It behaves as the Playground ``MjxEnv`` it wraps (``reset``, ``step``, ``observation_size``,
    ``action_size``, ``dt``, ``mj_model``, ``mjx_model``; everything else is delegated), so
    Playground's ``wrapper.wrap_for_brax_training`` and brax's PPO take it as they take the Go1.
    ``unwrapped`` is the wrapper itself, and its ``_mjx_model`` reads and writes the Go1's:
    Playground's domain-randomization wrapper swaps ``unwrapped._mjx_model`` per robot and then
    calls ``unwrapped.step``, which would otherwise skip this wrapper.

    Args:
      env: a Playground Go1 joystick environment with ``impl="jax"`` (the contact forces come
        from MJX's JAX implementation); :func:`load_go1` builds one.
      config: the stability term's settings.

    Raises:
      ValueError: an environment whose model lacks the Go1's feet or joints.

    Example::

        env = load_go1("Go1JoystickFlatTerrain")            # wrapped, weight 1.0
        state = jax.jit(env.reset)(jax.random.PRNGKey(0))
        state = jax.jit(env.step)(state, jnp.zeros(env.action_size))
        state.metrics["stability/margin"]                    # m, cop_margin of the Go1's feet
    """

    def __init__(self, env, config: StabilityConfig = StabilityConfig()):
        import mujoco

        self.env = env
        self.config = config
        m = env.mj_model

        def ids(obj, names):
            out = [mujoco.mj_name2id(m, obj, n) for n in names]
            missing = [n for n, i in zip(names, out, strict=True) if i < 0]
            if missing:
                raise ValueError(f"StabilityWrapper: the environment's model has no "
                                 f"{obj.name[6:].lower()} named {missing}")
            return np.asarray(out, np.int32)

        self._foot_sites = ids(mujoco.mjtObj.mjOBJ_SITE, GO1_FEET)
        self._foot_geoms = ids(mujoco.mjtObj.mjOBJ_GEOM, GO1_FEET)
        self._trunk = int(ids(mujoco.mjtObj.mjOBJ_BODY, ("trunk",))[0])
        joints = ids(mujoco.mjtObj.mjOBJ_JOINT, GO1_JOINTS)
        self._joint_qpos = np.asarray(m.jnt_qposadr[joints], np.int32)
        self._base_qpos = int(m.jnt_qposadr[m.body_jntadr[self._trunk]])
        self.geometry = go1_leg_geometry(m)
        self._scan_axes = None if config.footmap is None else config.footmap.axes()

    # ---------------------------------------------------------------- what the term reads
    def foot_state(self, data) -> FootState:
        """The Go1's foot positions and normal forces in one ``mjx.Data`` (unbatched).

        Args:
          data: one robot's ``mjx.Data`` after ``mjx.step`` or ``mjx.forward``.

        Returns:
          The :class:`FootState`.
        """
        W_feet = data.site_xpos[self._foot_sites]
        W_f = geom_contact_forces(self.env.mjx_model, data, self._foot_geoms)
        return FootState(W_feet[:, :2] - data.xpos[self._trunk, :2], W_f[:, 2])

    def margin(self, data) -> jnp.ndarray:
        """``()`` m, ``cop_margin`` of :meth:`foot_state` (``config.min_force``).

        Args:
          data: one robot's ``mjx.Data``.

        Returns:
          ``()`` m, the signed distance of the CoP to the support polygon (``jaxloco.stability``).
        """
        s = self.foot_state(data)
        return stability.cop_margin(s.feet_xy, s.normal_forces, min_force=self.config.min_force)

    def foot_map(self, data) -> jnp.ndarray:
        """``(H, W, 4)`` the foot position map from the Go1's joint angles (yaw frame).

        Args:
          data: one robot's ``mjx.Data``.

        Returns:
          ``(H, W, 4)`` (17 x 11 x 4 with the paper's map), values in ``[0, weight]``.

        Raises:
          ValueError: the config has no ``footmap``.
        """
        cfg = self.config.footmap
        if cfg is None:
            raise ValueError("StabilityWrapper.foot_map: config.footmap is None")
        q = data.qpos[self._joint_qpos]
        quat = data.qpos[self._base_qpos + 3:self._base_qpos + 7]
        return footmap.foot_map_from_joints(q, quat, self._scan_axes, self.geometry,
                                            weight=cfg.weight, sigma=cfg.sigma)

    # ---------------------------------------------------------------- the MjxEnv interface
    def _observe(self, obs, data):
        if self.config.footmap is None:
            return obs
        extra = self.foot_map(data).reshape(-1)
        return {k: jnp.concatenate([v, extra.astype(v.dtype)]) for k, v in obs.items()}

    def reset(self, rng: jax.Array):
        """The Go1's reset, with the stability metrics (and the foot map) added.

        Args:
          rng: a PRNG key.

        Returns:
          Playground's ``State``; ``metrics["reward/stability"]`` 0, ``metrics["stability/
          margin"]`` the margin of the spawn pose.
        """
        state = self.env.reset(rng)
        metrics = dict(state.metrics)
        metrics["reward/stability"] = jnp.zeros(())
        metrics["stability/margin"] = self.margin(state.data)
        return state.replace(obs=self._observe(state.obs, state.data), metrics=metrics)

    def step(self, state, action: jax.Array):
        """The Go1's step, its reward plus ``weight * stability_reward(margin) * dt``.

        Args:
          state: Playground's ``State`` of one robot.
          action: ``(12,)`` the Go1's actions.

        Returns:
          The next ``State``.
        """
        inner = state.replace(obs=self._inner_obs(state.obs))
        nstate = self.env.step(inner, action)
        cfg = self.config
        margin = self.margin(nstate.data)
        term = cfg.weight * stability.stability_reward(
            margin, outside_penalty=cfg.outside_penalty, outside_slope=cfg.outside_slope)
        metrics = dict(nstate.metrics)
        metrics["reward/stability"] = term
        metrics["stability/margin"] = margin
        return nstate.replace(
            obs=self._observe(nstate.obs, nstate.data),
            reward=nstate.reward + term * self.env.dt,
            metrics=metrics,
        )

    def _inner_obs(self, obs):
        """The wrapped environment's own observation (the foot map cut off again)."""
        if self.config.footmap is None:
            return obs
        n = int(np.prod(self.config.footmap.shape)) * 4
        return {k: v[..., :-n] for k, v in obs.items()}

    @property
    def observation_size(self) -> dict[str, tuple[int, ...]]:
        """The observation entries' shapes (the Go1's, plus the flattened foot map if on)."""
        obs = jax.eval_shape(self.reset, jax.random.PRNGKey(0)).obs
        return {k: v.shape for k, v in obs.items()}

    @property
    def action_size(self) -> int:
        """12 joint targets."""
        return self.env.action_size

    @property
    def mj_model(self):
        """The Go1's ``mujoco.MjModel``."""
        return self.env.mj_model

    @property
    def mjx_model(self):
        """The Go1's ``mjx.Model`` (the one domain randomization swapped in, where it did)."""
        return self.env.mjx_model

    @property
    def _mjx_model(self):
        return self.env.unwrapped._mjx_model

    @_mjx_model.setter
    def _mjx_model(self, value):
        self.env.unwrapped._mjx_model = value

    @property
    def unwrapped(self) -> StabilityWrapper:
        """This wrapper (see the class docstring: domain randomization must reach it)."""
        return self

    def __getattr__(self, name: str):
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.env, name)


def load_go1(
    env_name: str = "Go1JoystickFlatTerrain",
    stability_config: StabilityConfig | None = StabilityConfig(),
    config_overrides: dict[str, Any] | None = None,
):
    """A Playground Go1 joystick environment on MJX's JAX implementation, optionally wrapped.

    Writes the placeholder meshes first (:func:`ensure_go1_meshes`), then
    ``registry.load(env_name)`` with Playground's default config and ``impl="jax"``.

    Args:
      env_name: one of :data:`GO1_ENVS`.
      stability_config: the stability term (:class:`StabilityWrapper`), or ``None`` for
        Playground's environment unchanged.
      config_overrides: Playground config fields to change (its ``config_overrides``, e.g.
        ``{"episode_length": 100}``).

    Returns:
      The environment (a :class:`StabilityWrapper` unless ``stability_config`` is ``None``).

    Raises:
      ValueError: an ``env_name`` outside :data:`GO1_ENVS`.
    """
    if env_name not in GO1_ENVS:
        raise ValueError(f"load_go1: argument 'env_name' is {env_name!r}; expected one of "
                         f"{GO1_ENVS}")
    ensure_go1_meshes()
    from mujoco_playground import registry

    cfg = registry.get_default_config(env_name)
    cfg.impl = "jax"
    env = registry.load(env_name, config=cfg, config_overrides=config_overrides)
    return env if stability_config is None else StabilityWrapper(env, stability_config)


def ppo_params(env_name: str = "Go1JoystickFlatTerrain", **overrides: Any) -> dict[str, Any]:
    """Playground's tuned brax PPO settings for a Go1 environment, as ``ppo.train`` arguments.

    ``mujoco_playground.config.locomotion_params.brax_ppo_config(env_name)`` (8192 robots, 200 M
    steps, its network sizes and observation keys), with ``overrides`` applied and the network
    settings turned into brax's ``network_factory``.

    Args:
      env_name: one of :data:`GO1_ENVS`.
      **overrides: ``ppo.train`` arguments to set or replace (``num_timesteps``, ``num_envs``,
        ``batch_size``, ``num_minibatches``, ``num_evals``, ``seed``, ...; brax rejects a name
        it does not take).

    Returns:
      ``ppo.train`` keyword arguments without ``environment``.
    """
    from brax.training.agents.ppo import networks as ppo_networks
    from mujoco_playground.config import locomotion_params

    kwargs = dict(locomotion_params.brax_ppo_config(env_name))
    kwargs.update(overrides)
    net = dict(kwargs.pop("network_factory", {}) or {})
    kwargs["network_factory"] = functools.partial(ppo_networks.make_ppo_networks, **net)
    return kwargs


def train_go1(
    env_name: str = "Go1JoystickFlatTerrain",
    stability_config: StabilityConfig | None = StabilityConfig(),
    *,
    randomize: bool = True,
    config_overrides: dict[str, Any] | None = None,
    progress_fn: Callable[[int, dict], None] | None = None,
    **ppo_overrides: Any,
):
    """Train a Go1 with brax PPO the way Playground's own training script does.

    Playground's tuned settings (:func:`ppo_params`), its ``wrapper.wrap_for_brax_training``, its
    Go1 domain randomizer (``registry.get_domain_randomizer``, unless ``randomize`` is False)
    and ``brax.training.agents.ppo.train``; the evaluation environment is a second copy of the
    training one.

    Args:
      env_name: one of :data:`GO1_ENVS`.
      stability_config: the stability term, or ``None`` for the unwrapped Go1 (the baseline).
      randomize: use Playground's Go1 domain randomization (its training script does).
      config_overrides: Playground environment config fields to change (:func:`load_go1`).
      progress_fn: brax's ``progress_fn(step, metrics)``.
      **ppo_overrides: :func:`ppo_params` overrides (``num_timesteps``, ``num_envs``, ``seed``,
        ...).

    Returns:
      brax's ``(make_policy, params, metrics)``.
    """
    from brax.training.agents.ppo import train as brax_ppo
    from mujoco_playground import registry, wrapper

    from jaxloco.interop.brax import patch_jax_for_brax

    patch_jax_for_brax()
    env = load_go1(env_name, stability_config, config_overrides)
    eval_env = load_go1(env_name, stability_config, config_overrides)
    kwargs = ppo_params(env_name, **ppo_overrides)
    kwargs["randomization_fn"] = registry.get_domain_randomizer(env_name) if randomize else None
    return brax_ppo.train(
        environment=env,
        eval_env=eval_env,
        wrap_env_fn=wrapper.wrap_for_brax_training,
        progress_fn=progress_fn or (lambda *_: None),
        **kwargs,
    )
