"""Training: the jitted PPO iteration and the host loop around it (STYLE.md, habit 8).

A run is configured by a :class:`~jaxloco.config.TrainConfig` (``jaxloco.config``: presets, JSON;
``jaxloco.cli``: the command line), learns with the PPO of :func:`jaxloco.learner.make_stage_ppo`
and saves its carry with ``jaxloco.checkpoint``.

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

Checkpoints (:mod:`jaxloco.checkpoint`: orbax under ``run_dir/checkpoints``, each step written
to a temporary directory and renamed, so a checkpoint is either complete or absent; the last
``keep_checkpoints`` are kept). A checkpoint holds the whole :class:`TrainCarry` (train state,
every robot's environment state and running episode statistics) and the number of iterations
done; the key of iteration ``i`` is ``fold_in(PRNGKey(seed), i)``, so ``resume=True`` continues
exactly as an uninterrupted run would (``test_resume_gives_the_same_next_iteration``). A damaged
newest checkpoint is skipped for the newest intact one (one line says which and why).
"""

from __future__ import annotations

import json
import math
import os
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxloco import checkpoint as ckpt
from jaxloco import config as config_lib
from jaxloco import learner
from jaxloco import normalization as norm
from jaxloco._moved import moved
from jaxloco.env import LocomotionEnv
from jaxloco.ppo import PPO, TrainState, rollout_from_outputs

if TYPE_CHECKING:
    from jaxloco.config import TrainConfig

__all__ = [
    "TrainCarry",
    "TrainResult",
    "make_mesh",
    "carry_sharding",
    "make_env",
    "stage_env",
    "init_carry",
    "curriculum_of",
    "make_train_iteration",
    "flatten_metrics",
    "train",
]

# Names this module used to re-export; each has one home now, and the old path warns.
_MOVED_TO = {
    **{name: "jaxloco.config" for name in (
        "TrainConfig", "PRESETS", "ConfigError", "ConfigFileError", "config_to_dict",
        "config_from_dict", "config_changes", "save_config", "load_config")},
    **{name: "jaxloco.cli" for name in ("parse_cli", "apply_overrides")},
    **{name: "jaxloco.checkpoint" for name in (
        "CheckpointError", "checkpoint_manager", "checkpoint_steps", "observation_spec",
        "save_carry", "restore_carry", "save_policy", "restore_train_state", "_to_savable")},
    "make_stage_ppo": "jaxloco.learner",
}
__getattr__ = moved(__name__, _MOVED_TO)

DATA_AXIS = "data"
"""Name of the mesh axis the robots are split over."""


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


def _init_fn(ppo: PPO, config: TrainConfig) -> Callable[..., TrainCarry]:
    def init(env, key: jax.Array, tiles=None) -> TrainCarry:
        env = _unwrap(env)
        k_net, k_env = jax.random.split(key)
        keys = jax.random.split(k_env, config.num_envs)
        if tiles is None:
            env_state = jax.vmap(env.reset)(keys)
        else:  # the curriculum as saved: each robot on its terrain type and level
            env_state = jax.vmap(env.reset_at)(keys, tiles[0], tiles[1])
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


def init_carry(
    env,
    ppo: PPO,
    config: TrainConfig,
    key: jax.Array,
    mesh: Mesh | None = None,
    tiles: tuple[np.ndarray, np.ndarray] | None = None,
):
    """The first carry: network initialised, every robot reset, placed on ``mesh``.

    Created inside ``jit`` with the carry's output sharding, so each device (each process, in a
    multi-host run) computes only its own robots and no host data is scattered.

    Args:
      env: the environment (``reset(key)`` for one robot).
      ppo: from :func:`jaxloco.learner.make_stage_ppo` / :func:`jaxloco.ppo.make_ppo`.
      config: supplies ``num_envs``.
      key: PRNG key (``jax.random.PRNGKey``).
      mesh: device mesh (default :func:`make_mesh`).
      tiles: ``(terrain_type, terrain_level)``, int ``(B,)`` each: start robot ``i`` on that tile
        (the curriculum a resumed run had, :func:`curriculum_of`); ``None``: ``env.reset``'s
        draw (levels ``0..max_init_level``).

    Returns:
      A :class:`TrainCarry` with ``B = config.num_envs`` robots.

    Raises:
      ValueError: ``tiles`` are not two ``(B,)`` arrays.
    """
    mesh = make_mesh() if mesh is None else mesh
    _check_devices(config, mesh)
    init = _init_fn(ppo, config)
    env = _as_argument(env)
    args = (env, key)
    if tiles is not None:
        tiles = tuple(np.asarray(t, np.int32) for t in tiles)
        if len(tiles) != 2 or any(t.shape != (config.num_envs,) for t in tiles):
            raise ValueError(f"init_carry: argument 'tiles' must be two ({config.num_envs},) int "
                             f"arrays (terrain type, level); got shapes {[t.shape for t in tiles]}")
        args = (env, key, tiles)
    shardings = carry_sharding(jax.eval_shape(init, *args), mesh)
    replicated = NamedSharding(mesh, P())
    return jax.jit(init, in_shardings=(replicated,) * len(args), out_shardings=shardings)(*args)


def curriculum_of(carry: TrainCarry) -> dict[str, list[int]] | None:
    """Every robot's terrain type and level, as JSON (what a resumed run starts its robots on).

    A checkpoint's meta and an exported policy keep this (2 x ``B`` ints), so that a run resumed
    without its robots (a policy-only checkpoint) goes on from the levels it had reached rather
    than from ``0..max_init_level`` again.

    Args:
      carry: a :class:`TrainCarry`.

    Returns:
      ``{"terrain_type": [B ints], "terrain_level": [B ints]}``, or ``None`` for an
      environment state without tiles or robots not all on this process (multi-host).
    """
    state = carry.env_state
    tiles = [getattr(state, name, None) for name in ("terrain_type", "terrain_level")]
    if any(t is None or not getattr(t, "is_fully_addressable", True) for t in tiles):
        return None  # an environment without a curriculum, or robots on other processes
    types, levels = (np.asarray(t).astype(int).tolist() for t in tiles)
    return {"terrain_type": types, "terrain_level": levels}


def _saved_tiles(meta: dict, config: TrainConfig, num_levels: int, num_types: int):
    """The ``tiles`` of :func:`init_carry` from a checkpoint's meta, or ``None`` (none saved, or
    for another number of robots or a grid of other ``(num_levels, num_types)`` tiles)."""
    saved = (meta or {}).get("curriculum")
    if not saved:
        return None
    types = np.asarray(saved.get("terrain_type", []), np.int64)
    levels = np.asarray(saved.get("terrain_level", []), np.int64)
    n = config.num_envs
    if types.shape != (n,) or levels.shape != (n,):
        return None
    if not (np.all((types >= 0) & (types < num_types)) and
            np.all((levels >= 0) & (levels < num_levels))):
        return None
    return types.astype(np.int32), levels.astype(np.int32)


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

        ppo = learner.make_stage_ppo(config)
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

    def memory_analysis(self):
        """The compiled program's buffer sizes (of ``lower(...).compile()``'s result)."""
        return self._fn.memory_analysis()

    def lower(self, *args):
        """``jax.jit``'s ``lower``; ``.compile()`` of the result is bound to the environment."""
        lowered = self._fn.lower(self._env, *args)
        env = self._env

        class _Lowered:
            def compile(self):
                return _EnvBound(lowered.compile(), env)

        return _Lowered()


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
            records, bad = _read_metrics(self.path)
            kept = [r for r in records if r["iteration"] < start]
            if bad:
                print(f"{self.path}: dropped {bad} incomplete or invalid line(s) (a partial "
                      f"last record?); kept the {len(kept)} records before iteration {start}",
                      flush=True)
            tmp = self.path.with_name(self.path.name + ".tmp")
            tmp.write_text("".join(json.dumps(r) + "\n" for r in kept))
            tmp.replace(self.path)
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


def _read_metrics(path: Path) -> tuple[list[dict], int]:
    """The complete records of a ``metrics.jsonl`` and the number of lines that are not one."""
    records, bad = [], 0
    for line in path.read_text(errors="replace").splitlines():
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            bad += 1
            continue
        if isinstance(record, dict) and isinstance(record.get("iteration"), int) \
                and "env_steps" in record:
            records.append(record)
        else:
            bad += 1
    return records, bad


def _plot_learning_curve(metrics_path: Path, out: Path) -> None:
    """``learning_curve.png`` vs env steps: mean reward per step, mean length of the episodes that
    ended (steps), the mean terrain level where it changes (a one-level terrain has none), and
    with heading commands the mean heading error (degrees; about 90 for robots that ignore
    their target headings, 0 for robots that hold them).

    Builds a ``matplotlib.figure.Figure`` directly: no pyplot, so the caller's backend and
    figures are left alone.
    """
    from matplotlib.figure import Figure

    rows, _ = _read_metrics(metrics_path)
    if not rows:
        return
    x = np.asarray([r["env_steps"] for r in rows], np.float64)
    panels = [("reward/total", "mean reward per step"),
              ("episode/length", "mean episode length (steps)")]
    levels = [r.get("env/terrain_level", np.nan) for r in rows]
    if np.nanmax(levels, initial=0.0) != np.nanmin(levels, initial=0.0):
        panels.append(("env/terrain_level", "mean terrain level"))
    if np.nanmax([r.get("env/heading_error", np.nan) for r in rows], initial=0.0) > 0:
        panels.append(("env/heading_error", "mean heading error (deg)"))
    fig = Figure(figsize=(4.5 * len(panels), 3.2), layout="constrained")
    axes = fig.subplots(1, len(panels))
    for ax, (key, label) in zip(axes, panels, strict=True):
        scale = np.rad2deg(1.0) if key == "env/heading_error" else 1.0
        ax.plot(x, [r.get(key, np.nan) * scale for r in rows])
        ax.set_ylabel(label)
        ax.set_xlabel("environment steps")
        ax.grid(alpha=0.3)
    fig.savefig(out, dpi=100)


def _host_metrics(metrics: dict) -> dict[str, float]:
    """The iteration's replicated scalar metrics as floats, in one device-to-host transfer (in
    a multi-host run, from this process's own copies)."""
    local = {k: v if v.is_fully_addressable else v.addressable_data(0)
             for k, v in metrics.items()}
    host = {k: float(v) for k, v in jax.device_get(local).items()}  # one transfer for all
    if host.get("episode/count", 0.0) == 0.0:  # no episode ended: no return to report
        for k in ("episode/return", "episode/length"):
            host.pop(k, None)
    return host


def _forget_statistics(carry: TrainCarry, keep: int) -> TrainCarry:
    """``carry`` with its normaliser weighted as ``keep`` samples (``normalization.forget``).

    At the switch to stage 2: stage 1's exact observations and nominal robot leave features of
    variance 0 (the privileged friction, payload), which the cumulative statistics of ~1e9
    samples would otherwise keep normalising with the largest gain, clipped, for hundreds of
    iterations once they vary.
    """
    ts = carry.train_state
    stats = norm.forget(ts.normalizer, keep)
    count = jax.device_put(stats.count, ts.normalizer.count.sharding)
    return carry._replace(train_state=ts._replace(normalizer=stats._replace(count=count)))


def _stage_of(config: TrainConfig, iteration: int) -> int:
    s2 = config.stage2_iteration
    return 2 if s2 is not None and iteration >= s2 else 1


def _check_run_dir(run_dir: Path) -> None:
    """A one-line error if ``run_dir`` cannot be a run directory (a file, or under one)."""
    if run_dir.exists() and not run_dir.is_dir():
        raise config_lib.ConfigError(f"train: run directory {run_dir} is a file, not a directory")
    for parent in run_dir.parents:
        if parent.exists():
            if not parent.is_dir():
                raise config_lib.ConfigError(
                    f"train: run directory {run_dir} is under {parent}, a file")
            break


# Fields that act only when the robots are created: with a whole carry restored they do nothing.
_FRESH_START_ONLY = ("num_envs", "random_episode_start")


def _resume_changes(saved: TrainConfig | None, config: TrainConfig, robots_restored: bool,
                    step: int, run_dir: Path) -> dict[str, tuple[Any, Any]]:
    """The changes against the run's config.json; refuses those a resume cannot apply."""
    if saved is None:
        return {}
    changes = config_lib.config_changes(saved, config)
    if robots_restored:
        for name in _FRESH_START_ONLY:
            if name in changes:
                old, new = changes[name]
                raise config_lib.ConfigError(
                    f"train: {name} = {new!r} cannot apply on resume: checkpoint {step} of "
                    f"{run_dir} holds the robots of {name} = {old!r} (start a new run directory "
                    f"to change it)"
                )
    return changes


def _move_aside(run_dir: Path, steps: list[int], why: str, lead: bool) -> None:
    """Move checkpoints out of ``checkpoints/`` (kept under ``checkpoints_skipped/``), so that
    the run's next saves do not collide with them."""
    if not lead:
        return
    for s in steps:
        src = run_dir / "checkpoints" / str(s)
        dst = run_dir / "checkpoints_skipped" / str(s)
        n = 1
        while dst.exists():
            dst, n = run_dir / "checkpoints_skipped" / f"{s}.{n}", n + 1
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(src), str(dst))
        _say(lead, f"moved checkpoint {s} to {dst} ({why})")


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
    resume_from: int | None = None,
) -> TrainResult:
    """Train ``config`` into ``run_dir``: the host loop around :func:`make_train_iteration`.

    Writes ``config.json``, ``metrics.jsonl`` (one JSON record per iteration: ``iteration``,
    ``env_steps``, ``time_s``, ``stage`` and the metrics), TensorBoard events under ``tb/``,
    orbax checkpoints under ``checkpoints/`` every ``checkpoint_every`` iterations and at the end,
    and ``learning_curve.png``. Prints a summary (steps/s excluding compilation, compile time).
    Every check that can refuse the run (the config, the run directory, the checkpoint to resume)
    comes before anything is written.

    NaN guard: when an iteration's parameters or loss are not finite, the run stops without
    using that iteration; the carry before it is checkpointed (if not already) so the newest
    checkpoint is the last good state, and ``TrainResult.stopped`` says so.

    Resume: from the newest intact checkpoint (a damaged one is skipped with one line saying
    why) or from ``resume_from``; checkpoints newer than the one resumed from are moved to
    ``checkpoints_skipped/``. ``config`` may differ from the run's ``config.json``: a new
    ``ppo.learning_rate`` replaces the checkpoint's (adaptive) learning rate; ``num_envs`` and
    ``random_episode_start`` act only on fresh robots and are refused when the checkpoint holds
    the robots; a network or environment of another shape is refused by the checkpoint's layout.
    ``config.json`` is rewritten only once the resume is known to work.

    Args:
      config: the run.
      run_dir: output directory (created).
      resume: continue from the newest intact checkpoint in ``run_dir`` (train state,
        environment states, episode statistics and iteration count; iteration keys are
        ``fold_in(PRNGKey(seed), i)``, so the continuation equals an uninterrupted run). Starts
        fresh if there is none. A policy-only checkpoint (no robots) resumes with fresh robots,
        each on the terrain tile it had (the meta's ``"curriculum"``, :func:`curriculum_of`,
        where it has one for ``num_envs`` robots; else levels ``0..max_init_level``).
      progress: show a tqdm progress bar (else print a line every ``log_every`` iterations).
      env: an environment to use instead of :func:`make_env` (tests use a tiny one).
      mesh: device mesh (default :func:`make_mesh` over all devices).
      distributed: call ``jax.distributed.initialize(**distributed_args)`` first (multi-host).
      distributed_args: keyword arguments of ``jax.distributed.initialize``.
      time_limit_s: wall-clock budget of this call, s (compilation included): the run stops
        after the iteration that crosses it, checkpointed, and ``--resume`` continues it.
      resume_from: resume from this checkpoint step (implies ``resume``); it must be intact.

    Returns:
      A :class:`TrainResult`.

    Raises:
      ConfigError: the config is invalid, ``run_dir`` is a file or under one, it has checkpoints
        and ``resume`` is off, or a change on resume cannot apply (one-line messages).
      CheckpointError: ``resume_from`` is absent or damaged, no checkpoint is intact, or the
        checkpoint is of another configuration.
    """
    wall0 = time.perf_counter()
    if distributed:
        jax.distributed.initialize(**(distributed_args or {}))
    run_dir = Path(run_dir)
    resume = resume or resume_from is not None
    lead = jax.process_index() == 0
    _check_run_dir(run_dir)
    try:
        ppos = {1: learner.make_stage_ppo(config, 1)}
        if config.stage2_iteration is not None:
            ppos[2] = learner.make_stage_ppo(config, 2)
    except ValueError as e:
        raise config_lib.ConfigError(str(e)) from None
    steps = ckpt.checkpoint_steps(run_dir)
    if not resume and steps:
        raise config_lib.ConfigError(
            f"train: {run_dir} already has checkpoints {steps}; pass resume=True (--resume) to "
            f"continue it or choose a new run directory"
        )
    if resume_from is not None and resume_from not in steps:
        raise ckpt.CheckpointError(f"train: {run_dir / 'checkpoints'} has no checkpoint "
                              f"{resume_from}; it has {steps}")
    saved_config = None
    if resume and steps and (run_dir / "config.json").exists():
        saved_config = config_lib.load_config(run_dir)
    mesh = make_mesh() if mesh is None else mesh
    env = make_env(config) if env is None else env
    run_key = jax.random.PRNGKey(config.seed)
    abstract = jax.eval_shape(_init_fn(ppos[1], config), _as_argument(env), run_key)
    shardings = carry_sharding(abstract, mesh)
    obs_spec = ckpt.observation_spec(abstract.env_state.obs, batch_dims=1)

    start = 0
    if resume and steps:
        ts, robots, start, meta = ckpt.restore_carry(
            run_dir, abstract, shardings, resume_from,
            on_skip=lambda d, s, why: _say(lead, f"skipped checkpoint {s} of {d}: {why}"))
        changes = _resume_changes(saved_config, config, robots is not None, start, run_dir)
        if "ppo.learning_rate" in changes:
            old, new = changes["ppo.learning_rate"]
            _say(lead, f"ppo.learning_rate: {new:g} replaces the checkpoint's learning rate "
                       f"{float(np.asarray(ts.learning_rate)):g} (config.json had {old:g})")
            ts = ts._replace(learning_rate=jax.device_put(
                jnp.asarray(new, jnp.float32), shardings.train_state.learning_rate))
        if robots is not None:
            carry = robots._replace(train_state=ts)
            _say(lead, f"resumed {run_dir} from checkpoint {start}")
        else:
            # a policy-only checkpoint (parameters, optimiser, normaliser; what a committed run
            # keeps): the training state as saved, fresh robots, each on the tile it had where
            # the checkpoint recorded the curriculum
            fresh_env = stage_env(env, config, _stage_of(config, start))
            tiles = None
            if hasattr(fresh_env, "reset_at") and hasattr(fresh_env, "grid"):
                tiles = _saved_tiles(meta, config, *fresh_env.grid.tile_origins.shape[:2])
            carry = init_carry(fresh_env, ppos[1], config, jax.random.fold_in(run_key, start),
                               mesh, tiles=tiles)._replace(train_state=ts)
            where = ("on the curriculum's saved levels, mean "
                     f"{float(np.mean(tiles[1])):.2f}" if tiles is not None else
                     f"on levels 0..{config.env.terrain.max_init_level}")
            _say(lead, f"resumed {run_dir} from the policy-only checkpoint {start} "
                       f"(training state restored, robots reset {where})")
        newer = [s for s in steps if s > start]
        if newer:
            _move_aside(run_dir, newer, f"resuming from {start}", lead)
    else:
        carry = init_carry(stage_env(env, config, 1), ppos[1], config, run_key, mesh)

    if lead:
        run_dir.mkdir(parents=True, exist_ok=True)
        config_lib.save_config(config, run_dir / "config.json")
    manager = ckpt.checkpoint_manager(run_dir, keep=config.keep_checkpoints)

    def save(step: int, c: TrainCarry) -> None:
        meta = {"iteration": step, "observation": obs_spec}
        curriculum = curriculum_of(c)
        if curriculum is not None:
            meta["curriculum"] = curriculum
        ckpt.save_carry(manager, step, c, meta)

    compile_s = 0.0
    compiled: dict[int, Any] = {}

    def compiled_stage(stage: int):
        nonlocal compile_s
        if stage not in compiled:
            t0 = time.perf_counter()
            fn = make_train_iteration(stage_env(env, config, stage), ppos[stage], config, mesh)
            lowered = fn.lower(carry, run_key)
            t1 = time.perf_counter()
            compiled[stage] = lowered.compile()
            t2 = time.perf_counter()
            check_memory(compiled[stage].memory_analysis(), jax.local_devices()[0])
            compile_s += t2 - t0
            # where compile time goes: tracing + lowering to StableHLO (Python, JAX) vs XLA
            _say(lead, f"compiled stage {stage}: trace + lower {t1 - t0:.1f} s, "
                       f"XLA {t2 - t1:.1f} s")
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
                    save(it, carry)
                    saved = it
                stopped = (f"time limit: stopped after {it} iterations "
                           f"({time_limit_s:.0f} s); --resume continues from checkpoint {saved}")
                break
            stage = _stage_of(config, it)
            if it == config.stage2_iteration and it > 0 and config.randomize_from_stage == 2:
                # noise and randomization start: let the statistics follow the new observations
                carry = _forget_statistics(carry, config.steps_per_iteration)
                _say(lead, f"stage 2 from iteration {it}: observation statistics now weigh as "
                           f"one iteration's {config.steps_per_iteration:,} samples")
            fn = compiled_stage(stage)
            t0 = time.perf_counter()
            new_carry, metrics = fn(carry, jax.random.fold_in(run_key, it))
            host = _host_metrics(metrics)
            dt = time.perf_counter() - t0
            if host.pop("nonfinite"):
                if saved != it:
                    save(it, carry)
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
                save(done, carry)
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


def device_memory_bytes(device: jax.Device) -> int | None:
    """What ``device`` can hold, bytes: a GPU's allocator limit, a CPU's physical memory, or
    ``None`` where neither is known."""
    stats = device.memory_stats() if hasattr(device, "memory_stats") else None
    if stats and "bytes_limit" in stats:
        return int(stats["bytes_limit"])
    if device.platform == "cpu":
        try:
            return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        except (ValueError, OSError, AttributeError):
            return None
    return None


def check_memory(analysis: Any, device: jax.Device) -> None:
    """Fail before the first iteration if the compiled iteration cannot fit ``device``.

    Args:
      analysis: the compiled program's ``memory_analysis()`` (``None``: nothing is checked).
      device: where it runs.

    Raises:
      MemoryError: its temporary buffers alone exceed what the device holds, naming the two
        settings that shrink them (XLA would otherwise fail at the first allocation, or the
        operating system would kill the process).
    """
    limit = device_memory_bytes(device)
    need = getattr(analysis, "temp_size_in_bytes", None)
    if limit is None or need is None or need <= limit:
        return
    chunks = 2 ** math.ceil(math.log2(need / limit * 1.25))
    raise MemoryError(
        f"train: the compiled training iteration needs {need / 1e9:.1f} GB of temporary buffers, "
        f"more than the {limit / 1e9:.1f} GB of {device.platform} memory; split each minibatch's "
        f"backward pass (e.g. --set ppo.grad_chunks={chunks}, the same update in less memory) "
        "or simulate fewer robots (num_envs)"
    )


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
