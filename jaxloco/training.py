"""Training: the config and its presets, the jitted PPO iteration, and the host loop around it.

Three layers, kept apart (STYLE.md, habit 8):

* :class:`TrainConfig` and :data:`PRESETS` (``"cpu"``, ``"flat"``, ``"paper"``) are the one source
  of truth for an experiment; :func:`apply_overrides` changes fields by dotted name
  (``"env.stability=com"``), :func:`config_to_dict` / :func:`config_from_dict` write and read it
  as JSON.
* :func:`make_train_iteration` builds ONE jitted function ``(carry, key) -> (carry, metrics)``:
  a ``lax.scan`` of ``rollout_steps`` vmapped environment steps for every robot, the
  :class:`~jaxloco.ppo.Rollout`, then ``ppo.update``. It is generic over the environment: anything
  with ``reset(key) -> state`` and ``step(state, action) -> state`` for ONE robot, whose state has
  ``obs``, ``reward``, ``termination``, ``truncation`` (``()`` per robot, the step just taken,
  auto-reset inside ``step``) and ``metrics`` (a NamedTuple of ``()`` values, possibly with a
  nested ``reward_terms`` NamedTuple), such as :class:`jaxloco.env.LocomotionEnv`.
* :func:`train` is the host loop: progress bar, ``metrics.jsonl``, TensorBoard, ``config.json``,
  orbax checkpoints, resume, the NaN guard, the learning curve and the final summary.

Data parallelism. Robots are split across all devices of a :func:`make_mesh` mesh (one axis,
``"data"``): every leaf of the environment state has the robot axis first and is placed with
``NamedSharding(mesh, PartitionSpec("data"))``; the :class:`~jaxloco.ppo.TrainState` is
replicated (``PartitionSpec()``). The iteration is one ``jax.jit`` program with these in/out
shardings, so XLA's SPMD partitioner splits the environment steps across devices and inserts the
collectives the update needs. Why the update equals the single-device update: ``jit`` keeps the
semantics of the unsharded program whatever the shardings are. The loss of each minibatch is a
mean over its samples drawn from the whole ``T x B`` batch, so its gradient is the global mean
(an all-reduce over devices), not a per-device mean; the minibatch permutation comes from the
same replicated key on every device (``jax.random.permutation`` of ``T * B``), and the sampled
actions come from one key over the whole batch with JAX's partitionable threefry
(``jax_threefry_partitionable``, on by default), so they do not depend on the device count either.
Only the summation order of reductions differs, i.e. results agree to float rounding
(``tests/test_training.py::test_two_devices_give_the_single_device_update``).

Multi-host. ``train(..., distributed=True)`` (``examples/train.py --distributed``) calls
``jax.distributed.initialize()`` first (coordinator, process count and id from its arguments or
the cluster's environment, e.g. SLURM); the mesh then spans every process's devices, every process
runs the same program with the same seed (the initial carry is created inside ``jit`` with its
output sharding, so no host data has to be scattered), orbax writes the checkpoint cooperatively,
and only process 0 writes logs. Not testable on one machine.

Checkpoints (orbax ``CheckpointManager`` under ``run_dir/checkpoints``; it writes each step to a
temporary directory and renames it, so a checkpoint is either complete or absent; the last
``keep_checkpoints`` are kept). A checkpoint holds the whole :class:`TrainCarry` (train state,
every robot's environment state and running episode statistics) and the number of iterations
done; the key of iteration ``i`` is ``fold_in(PRNGKey(seed), i)``, so ``resume=True`` continues
exactly as an uninterrupted run would (``test_resume_gives_the_same_next_iteration``).
"""

from __future__ import annotations

import ast
import dataclasses
import json
import math
import time
import types
import typing
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxloco import commands as commands_lib
from jaxloco import randomization as randomization_lib
from jaxloco import terrain as terrain_lib
from jaxloco.env import EnvConfig, LocomotionEnv
from jaxloco.networks import NetworkConfig, make_actor_critic
from jaxloco.ppo import (
    ENTROPY_COEF_BY_STAGE,
    PPO,
    PPOConfig,
    TrainState,
    make_ppo,
    rollout_from_outputs,
)

__all__ = [
    "TrainConfig",
    "PRESETS",
    "TrainCarry",
    "TrainResult",
    "apply_overrides",
    "config_to_dict",
    "config_from_dict",
    "save_config",
    "load_config",
    "make_mesh",
    "carry_sharding",
    "make_env",
    "make_stage_ppo",
    "stage_env",
    "init_carry",
    "make_train_iteration",
    "flatten_metrics",
    "checkpoint_manager",
    "restore_train_state",
    "train",
]

DATA_AXIS = "data"
"""Name of the mesh axis the robots are split over."""


# --------------------------------------------------------------------------------------------
# Config and presets
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """One training run; defaults are the paper's (4096 robots, 24 steps, its PPO table).

    Attributes:
      num_envs: robots simulated in parallel (B); divisible by the device count.
      rollout_steps: control steps per robot per iteration (T, 24).
      iterations: PPO iterations (rollout + update) in the run.
      seed: seed of the network initialisation, the robots and the iteration keys.
      terrain_seed: seed of the terrain grid (evaluation uses another one by default).
      env: the environment.
      network: the actor-critic.
      ppo: PPO hyper-parameters of stage 1.
      stage2_iteration: iteration at which the paper's stage 2 starts (entropy coefficient
        ``stage2_entropy_coef``, everything else unchanged); ``None``: no stage 2.
      stage2_entropy_coef: the stage-2 entropy coefficient (0.002, the paper).
      checkpoint_every: iterations between checkpoints (and one at the end).
      keep_checkpoints: checkpoints kept on disk (the newest).
      log_every: iterations between console summaries and progress-bar updates (metrics are
        written to ``metrics.jsonl`` and TensorBoard every iteration).
      randomize_from_stage: domain randomization (``env.randomization``) and observation noise
        (``env.noise``) are on from this stage; before it the robot is nominal and its
        observations exact. 2 (default): the paper adds noise and randomization "during the
        fine-tuning stage"; 1: from the first iteration.
      random_episode_start: start each robot's first episode at a random step count in
        ``[0, episode length)`` (legged_gym's ``init_at_random_ep_len``), so that time-outs,
        command resampling and curriculum moves do not happen to every robot at once.
    """

    num_envs: int = 4096
    rollout_steps: int = 24
    iterations: int = 15000
    seed: int = 0
    terrain_seed: int = 0
    env: EnvConfig = EnvConfig()
    network: NetworkConfig = NetworkConfig()
    ppo: PPOConfig = PPOConfig()
    stage2_iteration: int | None = None
    stage2_entropy_coef: float = ENTROPY_COEF_BY_STAGE[2]
    checkpoint_every: int = 500
    keep_checkpoints: int = 3
    log_every: int = 1
    randomize_from_stage: int = 2
    random_episode_start: bool = True

    def __post_init__(self) -> None:
        for name in ("num_envs", "rollout_steps", "iterations", "checkpoint_every",
                     "keep_checkpoints", "log_every"):
            value = getattr(self, name)
            if not (isinstance(value, int) and value > 0):
                raise ValueError(
                    f"TrainConfig: argument '{name}' must be an int > 0; got {value!r}"
                )
        if self.randomize_from_stage not in (1, 2):
            raise ValueError(
                f"TrainConfig: argument 'randomize_from_stage' must be 1 or 2; "
                f"got {self.randomize_from_stage!r}"
            )
        if self.stage2_iteration is not None and self.stage2_iteration < 0:
            raise ValueError(
                f"TrainConfig: argument 'stage2_iteration' must be >= 0 or None; "
                f"got {self.stage2_iteration!r}"
            )
        if (self.num_envs * self.rollout_steps) % self.ppo.num_minibatches:
            raise ValueError(
                f"TrainConfig: num_envs x rollout_steps = {self.num_envs} x {self.rollout_steps} "
                f"is not divisible by ppo.num_minibatches = {self.ppo.num_minibatches}"
            )

    @property
    def steps_per_iteration(self) -> int:
        """Environment steps (robot control steps) per iteration, ``T * B``."""
        return self.num_envs * self.rollout_steps


_CPU_TERRAIN = terrain_lib.FLAT

PRESETS: dict[str, TrainConfig] = {
    # The README's main command: a few minutes on 2 CPU cores. 64 robots on one flat tile, only
    # the feet collide with the ground (10x faster MJX contacts on a CPU than feet+legs), no
    # domain randomization and no observation noise, the paper's MLP baseline encoder (flattened
    # heightmap; the footmap_attention encoder even at d = 16 makes an iteration 3.5x slower
    # here) with [128, 64] MLPs, learning rate 1e-3 (rsl_rl's default; the paper's 1e-4 moves
    # too little in a few hundred iterations). Shows the reward rising, not a finished gait.
    "cpu": TrainConfig(
        num_envs=64,
        iterations=300,
        env=EnvConfig(
            terrain=_CPU_TERRAIN,
            terrain_collision="feet",
            randomization=randomization_lib.NO_RANDOMIZATION,
            noise=None,
        ),
        network=NetworkConfig(encoder="mlp", policy_hidden=(128, 64), critic_hidden=(128, 64)),
        ppo=PPOConfig(learning_rate=1e-3),
        checkpoint_every=50,
        log_every=10,
    ),
    # Walking on flat ground (a GPU, 4096 robots): legged_gym learns this in minutes.
    "flat": TrainConfig(
        num_envs=4096,
        iterations=300,
        env=EnvConfig(terrain=terrain_lib.FLAT),
        checkpoint_every=50,
        randomize_from_stage=1,
    ),
    # The paper: 4096 robots, the six-terrain curriculum, its PPO table, two entropy stages.
    # The paper gives no iteration counts (25 h on an RTX 4090); 15000 + the switch at 10000 are
    # ours.
    "paper": TrainConfig(
        num_envs=4096,
        iterations=15000,
        env=EnvConfig(terrain=terrain_lib.TRAINING),
        ppo=PPOConfig.for_stage(1),
        stage2_iteration=10000,
        stage2_entropy_coef=ENTROPY_COEF_BY_STAGE[2],
        checkpoint_every=500,
    ),
}
"""Named experiments; start from one and override fields (:func:`apply_overrides`)."""


# -- overrides --------------------------------------------------------------------------------

# Modules whose upper-case constants may be named as the value of a config section, e.g.
# ``env.terrain=TEST`` or ``env.randomization=NO_RANDOMIZATION``.
_PRESET_MODULES = (terrain_lib, randomization_lib, commands_lib)


def _field_names(obj) -> list[str]:
    return [f.name for f in dataclasses.fields(obj)]


def _parse_literal(text: str):
    low = text.strip().lower()
    if low in ("none", "null"):
        return None
    if low in ("true", "false"):
        return low == "true"
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def _as_tuple(value):
    if isinstance(value, list | tuple):
        return tuple(_as_tuple(v) for v in value)
    return value


def _coerce(current, value, key: str):
    """``value`` converted to the type of ``current`` (the field's present value)."""
    bad = ValueError(
        f"config override '{key}': got {value!r}, expected a {type(current).__name__} like "
        f"{current!r}"
    )
    if value is None or current is None:
        return _as_tuple(value)
    if isinstance(current, bool):
        if not isinstance(value, bool):
            raise bad
        return value
    if isinstance(current, int):
        if isinstance(value, bool) or not isinstance(value, int | float) or value != int(value):
            raise bad
        return int(value)
    if isinstance(current, float):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise bad
        return float(value)
    if isinstance(current, str):
        return value if isinstance(value, str) else str(value)
    if isinstance(current, tuple):
        return _as_tuple(value) if isinstance(value, list | tuple) else (value,)
    return value


def _section_preset(current, text: str, key: str):
    for module in _PRESET_MODULES:
        obj = getattr(module, text, None)
        if isinstance(obj, type(current)):
            return obj
    raise ValueError(
        f"config override '{key}': {text!r} is not a preset of {type(current).__name__} "
        f"(name a constant such as terrain.TEST or randomization.NO_RANDOMIZATION, or set its "
        f"fields: {key}.<field>=...; fields: {_field_names(current)})"
    )


def _set_path(obj, path: list[str], text: str, key: str):
    if not dataclasses.is_dataclass(obj):
        raise ValueError(f"config override '{key}': {type(obj).__name__} is not a config section")
    name = path[0]
    names = _field_names(obj)
    if name not in names:
        raise ValueError(
            f"config override '{key}': unknown field {name!r} of {type(obj).__name__}; "
            f"its fields are {names}"
        )
    current = getattr(obj, name)
    if len(path) > 1:
        if current is None:
            raise ValueError(f"config override '{key}': {name!r} is None; set it as a whole")
        return dataclasses.replace(obj, **{name: _set_path(current, path[1:], text, key)})
    if dataclasses.is_dataclass(current):
        value = None if _parse_literal(text) is None else _section_preset(current, text, key)
    else:
        value = _coerce(current, _parse_literal(text), key)
    return dataclasses.replace(obj, **{name: value})


def apply_overrides(config: TrainConfig, overrides: Sequence[str]) -> TrainConfig:
    """``config`` with fields set by dotted name, e.g. ``["num_envs=256", "env.stability=com"]``.

    Values are Python literals (``[128, 64]``, ``1e-3``, ``True``/``true``, ``None``/``none``) or
    bare strings (``cop``); each is converted to the type of the field's current value (lists to
    tuples). A config section (a nested dataclass) takes the name of a preset constant of
    ``jaxloco.terrain``, ``jaxloco.randomization`` or ``jaxloco.commands``
    (``env.terrain=TEST``, ``env.randomization=NO_RANDOMIZATION``) or ``None``.

    Args:
      config: the starting config (e.g. a :data:`PRESETS` entry).
      overrides: ``"dotted.name=value"`` strings, applied in order.

    Returns:
      The new (validated) config.

    Raises:
      ValueError: a malformed item, an unknown field (the message names it and lists the
        section's fields), a value of the wrong type, or a value the config's checks reject.

    Example::

        cfg = apply_overrides(PRESETS["paper"], ["num_envs=256", "network.encoder=mlp"])
    """
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"config override {item!r} is not of the form dotted.name=value")
        key, text = item.split("=", 1)
        key = key.strip()
        if not key or any(not part for part in key.split(".")):
            raise ValueError(f"config override {item!r} has an empty field name")
        config = _set_path(config, key.split("."), text.strip(), key)
    return config


# -- JSON --------------------------------------------------------------------------------------


def config_to_dict(config) -> dict:
    """A config dataclass (nested) as JSON-ready dicts and lists.

    Args:
      config: a (possibly nested) config dataclass instance, e.g. a :class:`TrainConfig`.

    Returns:
      A dict of its fields; nested dataclasses become dicts, tuples become lists.
    """
    return json.loads(json.dumps(dataclasses.asdict(config)))


def _dataclass_in_hint(hint) -> type | None:
    if dataclasses.is_dataclass(hint):
        return hint
    if isinstance(hint, types.UnionType) or typing.get_origin(hint) is typing.Union:
        for arg in typing.get_args(hint):
            if dataclasses.is_dataclass(arg):
                return arg
    return None


def _from_json(cls: type, data: dict, where: str):
    hints = typing.get_type_hints(cls)
    default = cls()
    unknown = sorted(set(data) - set(_field_names(default)))
    if unknown:
        raise ValueError(f"config_from_dict: unknown fields {unknown} in {where or cls.__name__}")
    kwargs = {}
    for name, value in data.items():
        current = getattr(default, name)
        sub = _dataclass_in_hint(hints.get(name))
        if isinstance(value, dict) and sub is not None:
            kwargs[name] = _from_json(sub, value, f"{where}.{name}" if where else name)
        else:
            kwargs[name] = _as_tuple(value) if isinstance(current, tuple) or value is None \
                or isinstance(value, list) else value
    return cls(**kwargs)


def config_from_dict(data: dict) -> TrainConfig:
    """Inverse of :func:`config_to_dict` for a :class:`TrainConfig`.

    Args:
      data: a dict as written by :func:`config_to_dict` (fields left out keep their defaults).

    Returns:
      The :class:`TrainConfig`.

    Raises:
      ValueError: a field the current :class:`TrainConfig` does not have (named).
    """
    return _from_json(TrainConfig, data, "")


def save_config(config: TrainConfig, path: str | Path) -> None:
    """Write ``config`` as indented JSON to ``path``.

    Args:
      config: the training configuration.
      path: the JSON file to write (overwritten).
    """
    Path(path).write_text(json.dumps(config_to_dict(config), indent=2) + "\n")


def load_config(path: str | Path) -> TrainConfig:
    """Read a :class:`TrainConfig` from a JSON file or from a run directory's ``config.json``.

    Args:
      path: a JSON file (from :func:`save_config`) or a run directory.

    Returns:
      The :class:`TrainConfig` (see :func:`config_from_dict`).
    """
    path = Path(path)
    if path.is_dir():
        path = path / "config.json"
    return config_from_dict(json.loads(path.read_text()))


# --------------------------------------------------------------------------------------------
# The jitted iteration
# --------------------------------------------------------------------------------------------


class TrainCarry(NamedTuple):
    """What one iteration hands to the next.

    Attributes:
      train_state: the :class:`~jaxloco.ppo.TrainState` (replicated over devices).
      env_state: every robot's environment state, leaves ``(B, ...)`` (split over devices).
      episode_return: ``(B,)`` float32, reward summed since the robot's episode began.
      episode_length: ``(B,)`` int32, control steps since the robot's episode began.
    """

    train_state: TrainState
    env_state: Any
    episode_return: jnp.ndarray
    episode_length: jnp.ndarray


def make_mesh(devices: Sequence[jax.Device] | None = None) -> Mesh:
    """A one-axis (``"data"``) mesh over ``devices`` (default: all devices of all processes).

    Args:
      devices: the devices to shard the environments over (``None``: ``jax.devices()``).

    Returns:
      A ``jax.sharding.Mesh`` with the single axis ``DATA_AXIS``.
    """
    devices = jax.devices() if devices is None else list(devices)
    return Mesh(np.asarray(devices), (DATA_AXIS,))


def carry_sharding(carry_like: TrainCarry, mesh: Mesh) -> TrainCarry:
    """Shardings for a :class:`TrainCarry`: train state replicated, robot axis split.

    Args:
      carry_like: a carry or its ``jax.eval_shape`` (only the tree structure is used).
      mesh: from :func:`make_mesh`.

    Returns:
      A :class:`TrainCarry` of ``NamedSharding`` leaves.
    """
    rep = NamedSharding(mesh, P())
    data = NamedSharding(mesh, P(DATA_AXIS))
    return TrainCarry(
        train_state=jax.tree.map(lambda _: rep, carry_like.train_state),
        env_state=jax.tree.map(lambda _: data, carry_like.env_state),
        episode_return=data,
        episode_length=data,
    )


def make_env(config: TrainConfig) -> LocomotionEnv:
    """The training environment of ``config`` (terrain grid from ``config.terrain_seed``).

    Args:
      config: the training configuration (its ``env`` and ``terrain_seed``).

    Returns:
      The :class:`~jaxloco.env.LocomotionEnv`.
    """
    return LocomotionEnv(config.env, terrain_key=config.terrain_seed)


def stage_env(env, config: TrainConfig, stage: int):
    """The environment of training ``stage``: ``env`` without domain randomization and noise
    before ``config.randomize_from_stage`` (same terrain and model), else ``env`` itself.

    Args:
      env: the full environment (:func:`make_env`); one without ``without_randomization``
        (a test's toy environment) is used as it is in every stage.
      config: supplies ``randomize_from_stage``.
      stage: 1 or 2.

    Returns:
      The environment to train ``stage`` in.
    """
    if stage >= config.randomize_from_stage or not hasattr(env, "without_randomization"):
        return env
    return env.without_randomization()


def make_stage_ppo(config: TrainConfig, stage: int = 1) -> PPO:
    """PPO of training stage 1 (``config.ppo``) or 2 (entropy ``config.stage2_entropy_coef``).

    Args:
      config: the training configuration (its ``network``, ``ppo``, ``stage2_entropy_coef``).
      stage: 1 or 2.

    Returns:
      The :class:`~jaxloco.ppo.PPO` of ``config.network``'s actor-critic.

    Raises:
      ValueError: ``stage`` is not 1 or 2.
    """
    net = make_actor_critic(config.network)
    if stage == 1:
        return make_ppo(net, config.ppo)
    if stage == 2:
        return make_ppo(net, dataclasses.replace(config.ppo,
                                                 entropy_coef=config.stage2_entropy_coef))
    raise ValueError(f"make_stage_ppo: argument 'stage' must be 1 or 2; got {stage!r}")


def _check_devices(config: TrainConfig, mesh: Mesh) -> None:
    if config.num_envs % mesh.size:
        raise ValueError(
            f"TrainConfig: num_envs = {config.num_envs} is not divisible by the {mesh.size} "
            f"devices of the mesh"
        )


class _Opaque:
    """Wraps an environment that is not a pytree of arrays: a pytree with no leaves whose static
    part is the environment itself (so jitted code closes over it, compared by identity)."""

    def __init__(self, env):
        self.env = env

    def __eq__(self, other):
        return isinstance(other, _Opaque) and other.env is self.env

    def __hash__(self):
        return id(self.env)


jax.tree_util.register_pytree_node(_Opaque, lambda o: ((), o.env), lambda env, _: _Opaque(env))


def _unwrap(env):
    return env.env if isinstance(env, _Opaque) else env


def _as_argument(env):
    """``env`` itself if it is a pytree of arrays (``LocomotionEnv``), else an ``_Opaque``."""
    leaves = jax.tree.leaves(env)
    if leaves and all(isinstance(x, (jax.Array, np.ndarray)) for x in leaves):
        return env
    return _Opaque(env)


def _init_fn(ppo: PPO, config: TrainConfig) -> Callable[[Any, jax.Array], TrainCarry]:
    def init(env, key: jax.Array) -> TrainCarry:
        env = _unwrap(env)
        k_net, k_env = jax.random.split(key)
        env_state = jax.vmap(env.reset)(jax.random.split(k_env, config.num_envs))
        if config.random_episode_start and hasattr(env, "random_episode_start"):
            env_state = env.random_episode_start(jax.random.fold_in(k_env, 1), env_state)
        obs_example = jax.tree.map(lambda x: x[0], env_state.obs)
        return TrainCarry(
            train_state=ppo.init(k_net, obs_example),
            env_state=env_state,
            episode_return=jnp.zeros(config.num_envs, jnp.float32),
            episode_length=jnp.zeros(config.num_envs, jnp.int32),
        )

    return init


def init_carry(env, ppo: PPO, config: TrainConfig, key: jax.Array, mesh: Mesh | None = None):
    """The first carry: network initialised, every robot reset, placed on ``mesh``.

    Created inside ``jit`` with the carry's output sharding, so each device (each process, in a
    multi-host run) computes only its own robots and no host data is scattered.

    Args:
      env: the environment (``reset(key)`` for one robot).
      ppo: from :func:`make_stage_ppo` / :func:`jaxloco.ppo.make_ppo`.
      config: supplies ``num_envs``.
      key: PRNG key (``jax.random.PRNGKey``).
      mesh: device mesh (default :func:`make_mesh`).

    Returns:
      A :class:`TrainCarry` with ``B = config.num_envs`` robots.
    """
    mesh = make_mesh() if mesh is None else mesh
    _check_devices(config, mesh)
    init = _init_fn(ppo, config)
    env = _as_argument(env)
    shardings = carry_sharding(jax.eval_shape(init, env, key), mesh)
    replicated = NamedSharding(mesh, P())
    return jax.jit(init, in_shardings=(replicated, replicated), out_shardings=shardings)(env, key)


def flatten_metrics(metrics: Any, prefix: str = "env") -> dict[str, jnp.ndarray]:
    """Mean of every field of an environment-metrics NamedTuple, by name.

    A nested ``reward_terms`` NamedTuple becomes ``reward/<term>``; other nested NamedTuples
    ``<prefix>/<field>/<sub>``; plain fields ``<prefix>/<field>``.

    Args:
      metrics: NamedTuple of arrays of any (equal) shape, e.g. ``[T, B]`` stacked
        :class:`~jaxloco.env.EnvMetrics`; ``None`` gives ``{}``.
      prefix: name prefix of the plain fields.

    Returns:
      ``{name: () float32 mean}``.
    """
    if metrics is None:
        return {}
    out: dict[str, jnp.ndarray] = {}
    for name, value in metrics._asdict().items():
        if hasattr(value, "_asdict"):
            sub = "reward" if name == "reward_terms" else f"{prefix}/{name}"
            out.update({f"{sub}/{k}": jnp.mean(v.astype(jnp.float32))
                        for k, v in value._asdict().items()})
        else:
            out[f"{prefix}/{name}"] = jnp.mean(jnp.asarray(value).astype(jnp.float32))
    return out


class _Step(NamedTuple):
    """What the rollout scan stacks per step (leaves ``[T, B, ...]`` or ``[T]``)."""

    obs: Any
    policy: Any
    reward: jnp.ndarray
    termination: jnp.ndarray
    truncation: jnp.ndarray
    metrics: Any
    done_count: jnp.ndarray
    done_return: jnp.ndarray
    done_length: jnp.ndarray


def _all_finite(tree) -> jnp.ndarray:
    leaves = [jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(tree)
              if jnp.issubdtype(x.dtype, jnp.floating)]
    return jnp.all(jnp.stack(leaves)) if leaves else jnp.bool_(True)


def _iteration_fn(ppo: PPO, config: TrainConfig):
    steps = config.rollout_steps

    def iteration(env, carry: TrainCarry, key: jax.Array):
        step_batch = jax.vmap(_unwrap(env).step)
        k_rollout, k_update = jax.random.split(key)
        ts = carry.train_state

        def env_step(c, k):
            env_state, ep_return, ep_length = c
            out = ppo.act(ts, env_state.obs, k)  # batched over B
            nxt = step_batch(env_state, out.action)
            done = (nxt.termination > 0) | (nxt.truncation > 0)
            ep_return = ep_return + nxt.reward
            ep_length = ep_length + 1
            record = _Step(
                obs=env_state.obs,
                policy=out,
                reward=nxt.reward,
                termination=nxt.termination,
                truncation=nxt.truncation,
                metrics=nxt.metrics,
                done_count=jnp.sum(done.astype(jnp.float32)),
                done_return=jnp.sum(jnp.where(done, ep_return, 0.0)),
                done_length=jnp.sum(jnp.where(done, ep_length, 0).astype(jnp.float32)),
            )
            ep_return = jnp.where(done, 0.0, ep_return)
            ep_length = jnp.where(done, 0, ep_length)
            return (nxt, ep_return, ep_length), record

        (env_state, ep_return, ep_length), traj = jax.lax.scan(
            env_step,
            (carry.env_state, carry.episode_return, carry.episode_length),
            jax.random.split(k_rollout, steps),
        )
        # Time-outs bootstrap with V(o_t) of the state the last action was taken in (rsl_rl's
        # rule): the environment auto-resets inside step, so the true final observation is gone.
        rollout = rollout_from_outputs(
            traj.obs, traj.policy, traj.reward, traj.termination, traj.truncation,
            truncation_value=traj.policy.value,
            last_value=ppo.value(ts, env_state.obs),
        )
        ts, ppo_metrics = ppo.update(ts, rollout, k_update)

        count = jnp.sum(traj.done_count)
        metrics = {f"ppo/{k}": v for k, v in ppo_metrics._asdict().items()}
        metrics["ppo/action_std"] = jnp.mean(jnp.exp(traj.policy.action_log_std))
        metrics["reward/total"] = jnp.mean(traj.reward)
        metrics.update(flatten_metrics(traj.metrics))
        metrics["episode/count"] = count
        metrics["episode/return"] = jnp.sum(traj.done_return) / jnp.maximum(count, 1.0)
        metrics["episode/length"] = jnp.sum(traj.done_length) / jnp.maximum(count, 1.0)
        metrics["episode/done_fraction"] = count / traj.reward.size
        metrics["nonfinite"] = ~(_all_finite(ts.params) & jnp.isfinite(ppo_metrics.total_loss))
        return TrainCarry(ts, env_state, ep_return, ep_length), metrics

    return iteration


def make_train_iteration(env, ppo: PPO, config: TrainConfig, mesh: Mesh | None = None):
    """ONE jitted training iteration ``(carry, key) -> (carry, metrics)``.

    A ``lax.scan`` of ``config.rollout_steps`` (T) steps of ``jax.vmap(env.step)`` over the
    ``B = config.num_envs`` robots, actions from ``ppo.act``; the :class:`~jaxloco.ppo.Rollout`
    ``[T, B]`` (time-outs bootstrapped with ``rollout.value``, rsl_rl's rule); ``ppo.update``.
    Running episode returns are kept in the carry and the completed ones averaged.

    Args:
      env: any environment with ``step(state, action)`` for one robot (see the module docstring).
      ppo: the PPO functions (the stage's config is closed over).
      config: supplies ``rollout_steps`` and ``num_envs``.
      mesh: device mesh (default :func:`make_mesh`); the carry must be placed with
        :func:`carry_sharding` (as :func:`init_carry` does).

    Returns:
      The jitted function. ``metrics`` is a dict of ``()`` float32 scalars: ``ppo/<name>`` (every
      :class:`~jaxloco.ppo.PPOMetrics` field and ``ppo/action_std``), ``reward/total`` (mean reward
      per step), ``reward/<term>`` (mean weighted reward terms), ``env/<field>`` (means of the other
      environment metrics: terrain level, tracking error, power, ...), ``episode/count``,
      ``episode/return`` and ``episode/length`` (means over the episodes completed in this
      iteration; 0 when none), ``episode/done_fraction`` (ended episodes per robot step) and
      ``nonfinite`` (True if the new parameters or the loss are not finite).

    Example::

        ppo = make_stage_ppo(config)
        carry = init_carry(env, ppo, config, jax.random.PRNGKey(0))
        iteration = make_train_iteration(env, ppo, config)
        carry, metrics = iteration(carry, jax.random.PRNGKey(1))
    """
    mesh = make_mesh() if mesh is None else mesh
    _check_devices(config, mesh)
    env = _as_argument(env)
    abstract = jax.eval_shape(_init_fn(ppo, config), env, jax.random.PRNGKey(0))
    shardings = carry_sharding(abstract, mesh)
    replicated = NamedSharding(mesh, P())
    # The shardings only place the computation: jit keeps the single-device semantics, so the
    # minibatch losses stay means over samples of the whole batch (their gradients all-reduced),
    # and the permutation and action noise come from replicated keys (module docstring).
    # The environment (MJX model, terrain arrays) is an argument, not a constant of the program.
    jitted = jax.jit(
        _iteration_fn(ppo, config),
        in_shardings=(replicated, shardings, replicated),
        out_shardings=(shardings, replicated),
    )
    return _EnvBound(jitted, env)


class _EnvBound:
    """A jitted ``f(env, *args)`` with its environment bound: call it as ``f(*args)``."""

    def __init__(self, fn, env):
        self._fn, self._env = fn, env

    def __call__(self, *args):
        return self._fn(self._env, *args)

    def _cache_size(self) -> int:
        return self._fn._cache_size()

    def lower(self, *args):
        """``jax.jit``'s ``lower``; ``.compile()`` of the result is bound to the environment."""
        lowered = self._fn.lower(self._env, *args)
        env = self._env

        class _Lowered:
            def compile(self):
                compiled = lowered.compile()
                return lambda *a: compiled(env, *a)

        return _Lowered()


# --------------------------------------------------------------------------------------------
# Checkpoints
# --------------------------------------------------------------------------------------------


def _is_key(x) -> bool:
    return jnp.issubdtype(x.dtype, jax.dtypes.prng_key)


def _leaf_name(i: int) -> str:
    return f"leaf_{i:05d}"


def _to_savable(tree) -> dict[str, jax.Array]:
    """The non-empty leaves of ``tree`` by flat index (typed PRNG keys as their raw data).

    orbax refuses zero-size arrays (``mjx.Data`` has several) and stores plain arrays only; the
    tree structure comes back from the abstract tree at restore time.
    """
    leaves = jax.tree.leaves(tree)
    return {_leaf_name(i): (jax.random.key_data(x) if _is_key(x) else x)
            for i, x in enumerate(leaves) if math.prod(x.shape) > 0}


def _savable_target(abstract, shardings) -> dict[str, jax.ShapeDtypeStruct]:
    leaves, sh = jax.tree.leaves(abstract), jax.tree.leaves(shardings)
    out = {}
    for i, (x, s) in enumerate(zip(leaves, sh, strict=True)):
        if math.prod(x.shape) > 0:
            raw = jax.eval_shape(jax.random.key_data, x) if _is_key(x) else x
            out[_leaf_name(i)] = jax.ShapeDtypeStruct(raw.shape, raw.dtype, sharding=s)
    return out


def _from_savable(saved: dict, abstract, shardings):
    leaves, treedef = jax.tree.flatten(abstract)
    sh = jax.tree.leaves(shardings)
    out = []
    for i, (x, s) in enumerate(zip(leaves, sh, strict=True)):
        if math.prod(x.shape) == 0:
            out.append(jax.device_put(jnp.zeros(x.shape, x.dtype), s))
        elif _is_key(x):
            out.append(jax.random.wrap_key_data(saved[_leaf_name(i)],
                                                impl=jax.random.key_impl(x)))
        else:
            out.append(saved[_leaf_name(i)])
    return jax.tree.unflatten(treedef, out)


def checkpoint_manager(run_dir: str | Path, keep: int = 3, read_only: bool = False):
    """The orbax ``CheckpointManager`` of ``run_dir/checkpoints`` (steps = iterations done).

    Args:
      run_dir: the run directory.
      keep: the most checkpoints kept (older ones are deleted).
      read_only: open for restoring only (no directory is created, nothing deleted).

    Returns:
      An ``orbax.checkpoint.CheckpointManager`` (synchronous saves).
    """
    import orbax.checkpoint as ocp

    options = ocp.CheckpointManagerOptions(
        max_to_keep=keep, create=not read_only, read_only=read_only,
        enable_async_checkpointing=False,
    )
    return ocp.CheckpointManager(Path(run_dir).absolute() / "checkpoints", options=options)


def _save(manager, step: int, carry: TrainCarry, meta: dict) -> None:
    import orbax.checkpoint as ocp

    meta = {**meta, "num_leaves": len(jax.tree.leaves(carry))}
    manager.save(
        step,
        args=ocp.args.Composite(
            train_state=ocp.args.StandardSave(_to_savable(carry.train_state)),
            robots=ocp.args.StandardSave(_to_savable(carry._replace(train_state=()))),
            meta=ocp.args.JsonSave(meta),
        ),
    )
    manager.wait_until_finished()


def _restore(manager, step: int, abstract: TrainCarry, mesh: Mesh) -> tuple[TrainCarry, dict]:
    import orbax.checkpoint as ocp

    shardings = carry_sharding(abstract, mesh)
    rest, rest_sh = abstract._replace(train_state=()), shardings._replace(train_state=())
    meta = manager.restore(step, args=ocp.args.Composite(meta=ocp.args.JsonRestore())).meta
    if meta.get("num_leaves") != len(jax.tree.leaves(abstract)):
        raise ValueError(
            f"train: checkpoint {step} holds a carry of {meta.get('num_leaves')} arrays; this "
            f"config's has {len(jax.tree.leaves(abstract))} (different environment or network?)"
        )
    restored = manager.restore(
        step,
        args=ocp.args.Composite(
            train_state=ocp.args.StandardRestore(
                _savable_target(abstract.train_state, shardings.train_state)),
            robots=ocp.args.StandardRestore(_savable_target(rest, rest_sh)),
        ),
    )
    ts = _from_savable(restored.train_state, abstract.train_state, shardings.train_state)
    carry = _from_savable(restored.robots, rest, rest_sh)._replace(train_state=ts)
    return carry, dict(meta)


def restore_train_state(
    run_dir: str | Path, ppo: PPO, obs_example, step: int | None = None
) -> tuple[TrainState, int]:
    """Load only the :class:`~jaxloco.ppo.TrainState` of a run (for evaluation).

    Args:
      run_dir: a :func:`train` run directory.
      ppo: PPO functions of the run's network (e.g. ``make_stage_ppo(load_config(run_dir))``).
      obs_example: one observation (fixes the parameter shapes).
      step: checkpoint step (iterations done); default the latest.

    Returns:
      ``(train_state, step)``, on the default device.

    Raises:
      FileNotFoundError: no checkpoint in ``run_dir``.
    """
    import orbax.checkpoint as ocp

    manager = checkpoint_manager(run_dir, read_only=True)
    step = manager.latest_step() if step is None else step
    if step is None:
        raise FileNotFoundError(f"restore_train_state: no checkpoint under {run_dir}/checkpoints")
    abstract = jax.eval_shape(ppo.init, jax.random.PRNGKey(0), obs_example)
    device = jax.sharding.SingleDeviceSharding(jax.local_devices()[0])
    shardings = jax.tree.map(lambda _: device, abstract)
    restored = manager.restore(
        step,
        args=ocp.args.Composite(
            train_state=ocp.args.StandardRestore(_savable_target(abstract, shardings))
        ),
    )
    return _from_savable(restored.train_state, abstract, shardings), int(step)


# --------------------------------------------------------------------------------------------
# The host loop
# --------------------------------------------------------------------------------------------


class TrainResult(NamedTuple):
    """What :func:`train` returns.

    Attributes:
      carry: the last good :class:`TrainCarry`.
      iterations: iterations done in total (including those before a resume).
      stopped: ``None`` if the run finished, else why it stopped (the NaN guard's message).
      history: the metrics of every iteration of this call (dicts of floats).
      compile_s: seconds spent compiling the iteration (all stages).
      steps_per_s: environment steps per second over this call's iterations, compile excluded.
      last_checkpoint: step of the newest checkpoint on disk (``None`` if none).
    """

    carry: TrainCarry
    iterations: int
    stopped: str | None
    history: list[dict[str, float]]
    compile_s: float
    steps_per_s: float
    last_checkpoint: int | None


class _Logger:
    """metrics.jsonl + TensorBoard, written by process 0 only."""

    def __init__(self, run_dir: Path, start: int, enabled: bool):
        self.enabled = enabled
        self.path = run_dir / "metrics.jsonl"
        self.tb = None
        if not enabled:
            return
        if self.path.exists():  # drop records of iterations after the checkpoint resumed from
            kept = [ln for ln in self.path.read_text().splitlines()
                    if ln.strip() and json.loads(ln)["iteration"] < start]
            self.path.write_text("".join(ln + "\n" for ln in kept))
        from tensorboardX import SummaryWriter

        self.tb = SummaryWriter(str(run_dir / "tb"))

    def write(self, record: dict) -> None:
        if not self.enabled:
            return
        with self.path.open("a") as f:
            f.write(json.dumps(record) + "\n")
        step = record["env_steps"]
        for k, v in record.items():
            if k not in ("iteration", "env_steps") and isinstance(v, float) and math.isfinite(v):
                self.tb.add_scalar(k, v, step)

    def close(self) -> None:
        if self.tb is not None:
            self.tb.flush()
            self.tb.close()


def _plot_learning_curve(metrics_path: Path, out: Path) -> None:
    """``learning_curve.png`` vs env steps: mean reward per step, mean length of the episodes that
    ended (steps), and the mean terrain level where it changes (a one-level terrain has none).

    Builds a ``matplotlib.figure.Figure`` directly: no pyplot, so the caller's backend and
    figures are left alone.
    """
    from matplotlib.figure import Figure

    rows = [json.loads(ln) for ln in metrics_path.read_text().splitlines() if ln.strip()]
    if not rows:
        return
    x = np.asarray([r["env_steps"] for r in rows], np.float64)
    panels = [("reward/total", "mean reward per step"),
              ("episode/length", "mean episode length (steps)")]
    levels = [r.get("env/terrain_level", np.nan) for r in rows]
    if np.nanmax(levels, initial=0.0) != np.nanmin(levels, initial=0.0):
        panels.append(("env/terrain_level", "mean terrain level"))
    fig = Figure(figsize=(4.5 * len(panels), 3.2), layout="constrained")
    axes = fig.subplots(1, len(panels))
    for ax, (key, label) in zip(axes, panels, strict=True):
        ax.plot(x, [r.get(key, np.nan) for r in rows])
        ax.set_ylabel(label)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    fig.savefig(out, dpi=100)


def _to_host(x: jax.Array) -> float:
    """A replicated scalar as a float (in a multi-host run, from this process's own copy)."""
    return float(np.asarray(x if x.is_fully_addressable else x.addressable_data(0)))


def _host_metrics(metrics: dict) -> dict[str, float]:
    host = {k: _to_host(v) for k, v in metrics.items()}
    if host.get("episode/count", 0.0) == 0.0:  # no episode ended: no return to report
        for k in ("episode/return", "episode/length"):
            host.pop(k, None)
    return host


def _stage_of(config: TrainConfig, iteration: int) -> int:
    s2 = config.stage2_iteration
    return 2 if s2 is not None and iteration >= s2 else 1


def train(
    config: TrainConfig,
    run_dir: str | Path,
    resume: bool = False,
    progress: bool = True,
    *,
    env=None,
    mesh: Mesh | None = None,
    distributed: bool = False,
    distributed_args: dict | None = None,
    time_limit_s: float | None = None,
) -> TrainResult:
    """Train ``config`` into ``run_dir``: the host loop around :func:`make_train_iteration`.

    Writes ``config.json``, ``metrics.jsonl`` (one JSON record per iteration: ``iteration``,
    ``env_steps``, ``time_s``, ``stage`` and the metrics), TensorBoard events under ``tb/``,
    orbax checkpoints under ``checkpoints/`` every ``checkpoint_every`` iterations and at the end,
    and ``learning_curve.png``. Prints a summary (steps/s excluding compilation, compile time).

    NaN guard: when an iteration's parameters or loss are not finite, the run stops without
    using that iteration; the carry before it is checkpointed (if not already) so the newest
    checkpoint is the last good state, and ``TrainResult.stopped`` says so.

    Args:
      config: the run.
      run_dir: output directory (created).
      resume: continue from the newest checkpoint in ``run_dir`` (train state, environment
        states, episode statistics and iteration count; iteration keys are
        ``fold_in(PRNGKey(seed), i)``, so the continuation equals an uninterrupted run). Starts
        fresh if there is none.
      progress: show a tqdm progress bar (else print a line every ``log_every`` iterations).
      env: an environment to use instead of :func:`make_env` (tests use a tiny one).
      mesh: device mesh (default :func:`make_mesh` over all devices).
      distributed: call ``jax.distributed.initialize(**distributed_args)`` first (multi-host).
      distributed_args: keyword arguments of ``jax.distributed.initialize``.
      time_limit_s: wall-clock budget of this call, s (compilation included): the run stops
        after the iteration that crosses it, checkpointed, and ``--resume`` continues it.

    Returns:
      A :class:`TrainResult`.
    """
    wall0 = time.perf_counter()
    if distributed:
        jax.distributed.initialize(**(distributed_args or {}))
    run_dir = Path(run_dir)
    lead = jax.process_index() == 0
    if lead:
        run_dir.mkdir(parents=True, exist_ok=True)
        save_config(config, run_dir / "config.json")
    mesh = make_mesh() if mesh is None else mesh
    env = make_env(config) if env is None else env
    ppos = {1: make_stage_ppo(config, 1)}
    if config.stage2_iteration is not None:
        ppos[2] = make_stage_ppo(config, 2)
    run_key = jax.random.PRNGKey(config.seed)
    manager = checkpoint_manager(run_dir, keep=config.keep_checkpoints)

    abstract = jax.eval_shape(_init_fn(ppos[1], config), _as_argument(env), run_key)
    if not resume and manager.latest_step() is not None:
        raise ValueError(
            f"train: {run_dir} already has checkpoints; pass resume=True (--resume) to continue "
            f"it or choose a new run directory"
        )
    start = 0
    if resume and manager.latest_step() is not None:
        start = int(manager.latest_step())
        if (run_dir / "checkpoints" / str(start) / "robots").exists():
            carry, _ = _restore(manager, start, abstract, mesh)
            _say(lead, f"resumed {run_dir} from checkpoint {start}")
        else:
            # a policy-only checkpoint (parameters, optimiser, normaliser; what a committed run
            # keeps): fresh robots, the training state as saved
            carry = init_carry(stage_env(env, config, _stage_of(config, start)), ppos[1], config,
                               jax.random.fold_in(run_key, start), mesh)
            ts, _ = restore_train_state(run_dir, ppos[1], jax.tree.map(
                lambda x: x[0], carry.env_state.obs), start)
            carry = carry._replace(train_state=jax.device_put(
                ts, carry_sharding(abstract, mesh).train_state))
            _say(lead, f"resumed {run_dir} from the policy-only checkpoint {start} "
                       f"(training state restored, robots reset)")
    else:
        carry = init_carry(stage_env(env, config, 1), ppos[1], config, run_key, mesh)

    compile_s = 0.0
    compiled: dict[int, Any] = {}

    def compiled_stage(stage: int):
        nonlocal compile_s
        if stage not in compiled:
            t0 = time.perf_counter()
            fn = make_train_iteration(stage_env(env, config, stage), ppos[stage], config, mesh)
            compiled[stage] = fn.lower(carry, run_key).compile()
            compile_s += time.perf_counter() - t0
        return compiled[stage]

    if start < config.iterations:  # compile before the progress bar starts its clock
        compiled_stage(_stage_of(config, start))
    logger = _Logger(run_dir, start, lead)
    bar = None
    if progress and lead:
        from tqdm import tqdm

        bar = tqdm(total=config.iterations, initial=start, unit="it", dynamic_ncols=True)
    history: list[dict[str, float]] = []
    run_s, stopped, done = 0.0, None, start
    saved = manager.latest_step()
    try:
        for it in range(start, config.iterations):
            if time_limit_s is not None and time.perf_counter() - wall0 > time_limit_s:
                if saved != it:
                    _save(manager, it, carry, {"iteration": it})
                    saved = it
                stopped = (f"time limit: stopped after {it} iterations "
                           f"({time_limit_s:.0f} s); --resume continues from checkpoint {saved}")
                break
            stage = _stage_of(config, it)
            fn = compiled_stage(stage)
            t0 = time.perf_counter()
            new_carry, metrics = fn(carry, jax.random.fold_in(run_key, it))
            host = _host_metrics(metrics)
            dt = time.perf_counter() - t0
            if host.pop("nonfinite"):
                if saved != it:
                    _save(manager, it, carry, {"iteration": it})
                    saved = it
                stopped = (f"NaN guard: iteration {it} produced non-finite parameters or loss; "
                           f"stopped, the last good state is checkpoint {saved} in "
                           f"{run_dir / 'checkpoints'}")
                break
            carry, done, run_s = new_carry, it + 1, run_s + dt
            record = {"iteration": it, "env_steps": done * config.steps_per_iteration,
                      "time_s": dt, "stage": stage, **host}
            history.append(record)
            logger.write(record)
            if done % config.checkpoint_every == 0 or done == config.iterations:
                _save(manager, done, carry, {"iteration": done})
                saved = done
            if (it - start) % config.log_every == 0 or done == config.iterations:
                sps = config.steps_per_iteration / dt
                if bar is not None:
                    bar.set_postfix({"steps/s": f"{sps:,.0f}",
                                     "reward": f"{host['reward/total']:.4f}"})
                elif lead:
                    print(f"it {it}: reward/step {host['reward/total']:.4f}  "
                          f"level {host.get('env/terrain_level', float('nan')):.2f}  "
                          f"{sps:,.0f} steps/s", flush=True)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        logger.close()
    n_run = done - start
    sps = n_run * config.steps_per_iteration / run_s if run_s > 0 else 0.0
    if lead and (run_dir / "metrics.jsonl").exists():
        _plot_learning_curve(run_dir / "metrics.jsonl", run_dir / "learning_curve.png")
    if stopped:
        _say(lead, stopped)
    _say(lead, _summary(config, history, done, n_run, compile_s, sps, saved, run_dir))
    return TrainResult(carry, done, stopped, history, compile_s, sps, saved)


def _say(lead: bool, text: str) -> None:
    if lead:
        print(text, flush=True)


def _summary(config, history, done, n_run, compile_s, sps, saved, run_dir) -> str:
    first = history[0]["reward/total"] if history else float("nan")
    last = history[-1]["reward/total"] if history else float("nan")
    return (
        f"done {done}/{config.iterations} iterations ({n_run} in this call, "
        f"{n_run * config.steps_per_iteration:,} env steps); compile {compile_s:.1f} s; "
        f"{sps:,.0f} env steps/s excluding compile; reward/step {first:.4f} -> {last:.4f}; "
        f"last checkpoint {saved}; run dir {run_dir}"
    )
