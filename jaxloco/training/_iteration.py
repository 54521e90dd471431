"""The jitted training iteration: the carry, its sharding over the devices, the first carry, and
``(carry, key) -> (carry, metrics)`` (a scan of vmapped environment steps, then ``ppo.update``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

from jaxloco import curriculum
from jaxloco._static import as_argument, unwrap
from jaxloco.env import LocomotionEnv
from jaxloco.ppo import PPO, TrainState, rollout_from_outputs

if TYPE_CHECKING:
    from jaxloco.config import TrainConfig

__all__ = [
    "DATA_AXIS",
    "TrainCarry",
    "make_mesh",
    "carry_sharding",
    "make_env",
    "stage_env",
    "init_carry",
    "curriculum_of",
    "make_train_iteration",
    "flatten_metrics",
]

DATA_AXIS = "data"
"""Name of the mesh axis the robots are split over."""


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


def _init_fn(ppo: PPO, config: TrainConfig) -> Callable[..., TrainCarry]:
    def init(env, key: jax.Array, tiles=None) -> TrainCarry:
        env = unwrap(env)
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
    env = as_argument(env)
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


def _curriculum_metrics(env, terrain_type, metrics) -> dict[str, jnp.ndarray]:
    """The curriculum per terrain type, by name: ``env/terrain_level/<type>`` (mean level of the
    type's robot-steps), ``env/promoted/<type>`` and ``env/demoted/<type>`` (share of the type's
    resets whose verdict was up / down), and ``env/promoted`` / ``env/demoted`` over all types.

    The columns of one name are pooled (``curriculum.type_groups``); the reduction is
    ``curriculum.stats_by_type`` over the whole ``[T, B]`` rollout. A type with no robot-step
    has a NaN level, one with no reset NaN shares (so does the overall share, when no episode
    ended); the host loop leaves NaN entries out of its records.

    Args:
      env: the environment; without ``grid.type_names`` (a toy) there is nothing to report.
      terrain_type: ``[T, B]`` int grid column of each robot-step, or ``None``.
      metrics: the stacked step metrics, ``[T, B]`` leaves (``terrain_level``; ``episode_done``,
        ``promoted`` and ``demoted`` for the shares), or ``None``.

    Returns:
      ``{name: () float32}``; ``{}`` for an environment without terrain types.
    """
    names = getattr(getattr(env, "grid", None), "type_names", None)
    if not names or terrain_type is None or not hasattr(metrics, "terrain_level"):
        return {}
    kinds, group = curriculum.type_groups(names)
    fields = metrics._asdict()
    moves = all(f in fields for f in ("episode_done", "promoted", "demoted"))
    zero = jnp.zeros_like(metrics.terrain_level)
    ended, up, down = ((fields["episode_done"], fields["promoted"], fields["demoted"]) if moves
                       else (zero, zero, zero))
    stats = curriculum.stats_by_type(terrain_type, metrics.terrain_level, ended, up, down, group,
                                     len(kinds))
    out = {f"env/terrain_level/{k}": stats.level[i] for i, k in enumerate(kinds)}
    if moves:
        resets = jnp.sum(ended.astype(jnp.float32))
        for name, verdict, share in (("promoted", up, stats.promoted),
                                     ("demoted", down, stats.demoted)):
            out.update({f"env/{name}/{k}": share[i] for i, k in enumerate(kinds)})
            moved = jnp.sum((ended * verdict).astype(jnp.float32))
            out[f"env/{name}"] = jnp.where(resets > 0, moved / jnp.maximum(resets, 1.0), jnp.nan)
    return out


class _Step(NamedTuple):
    """What the rollout scan stacks per step (leaves ``[T, B, ...]`` or ``[T]``)."""

    obs: Any
    terrain_type: Any  # [B] int grid column of each robot (None: an environment without one)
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
        env = unwrap(env)
        step_batch = jax.vmap(env.step)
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
                terrain_type=getattr(env_state, "terrain_type", None),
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
        # per terrain type; env/promoted and env/demoted become shares of the resets
        metrics.update(_curriculum_metrics(env, traj.terrain_type, traj.metrics))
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
    ``[T, B]`` (time-outs bootstrapped with ``rollout.policy.value``, rsl_rl's rule);
    ``ppo.update``.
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
      environment metrics: terrain level, tracking error, power, ...), for an environment with a
      terrain grid ``env/terrain_level/<type>`` (mean level of the robots on each terrain type,
      the grid's columns of one name pooled), ``env/promoted/<type>`` and ``env/demoted/<type>``
      (share of the type's resets in this iteration that the curriculum moved up / down) and
      ``env/promoted`` / ``env/demoted`` (the same over all types; NaN where a type had no robot
      or no reset, or no episode ended), ``episode/count``,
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
    env = as_argument(env)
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
