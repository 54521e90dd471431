"""jaxloco's environment behind brax's ``Env`` interface, for ``brax.training.agents.ppo.train``.

:class:`BraxLocomotionEnv` gives one :class:`~jaxloco.env.LocomotionEnv` robot brax's interface
(``reset(rng)``, ``step(state, action)``, ``observation_size``, ``action_size``, ``backend``);
:func:`wrap_for_training` is the ``wrap_env_fn`` that batches it for brax's trainer. Everything
the robot carries (MJX data, command, curriculum tile, randomized parameters) travels in the brax
state's ``pipeline_state`` as the environment's own ``EnvState``.

What changes and what does not:

* Episodes end and restart inside ``LocomotionEnv.step`` (its auto-reset moves the robot's
  curriculum level, then respawns it on its terrain type), so :func:`wrap_for_training` only
  batches and keeps brax's episode statistics: brax's own ``AutoResetWrapper`` would put every
  robot back on the tile of its first reset and undo the curriculum.
* The observation is flat, for brax's MLPs, with ``NetworkConfig.encoder`` ``"mlp"`` semantics:
  ``"state"`` is ``[proprio (48), heights (187)]`` with the heights scaled as
  ``jaxloco.networks.heights_from_scan`` scales them (235 values; ``"proprio"``: the 48 alone,
  a blind policy), ``"privileged_state"`` is ``"state"`` followed by the 12 privileged critic
  inputs (``jaxloco.env.PRIVILEGED_SLICES``). Give the policy ``"state"`` and the critic
  ``"privileged_state"`` (brax's ``policy_obs_key`` / ``value_obs_key``), as jaxloco's
  asymmetric actor-critic does.
* ``done`` is termination or time-out; ``info["truncation"]`` (and ``info["time_out"]``, for
  brax's ``bootstrap_on_timeout``) is the time-out alone, so brax's GAE does not treat a time-out
  as a failure. The observation after a ``done`` step is the next episode's first, as with
  brax's own auto-reset.
* ``metrics`` holds every ``EnvMetrics`` field of the step: the weighted reward terms as
  ``reward/<term>`` and the rest as ``env/<field>`` (terrain level, stability margin, tracking
  error, ...); brax sums them over episodes into its ``episode/`` and ``eval/episode_`` logs.

brax 0.14.2 calls ``jax.device_put_replicated``, which jax 0.10 removed; :func:`patch_jax_for_brax`
puts back a drop-in (jax's own migration-guide replacement) and :func:`train` calls it.

This module imports brax only inside the functions that need it, so it imports (and its
docstrings run) without the ``interop`` extra.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco.config import NetworkConfig, TrainConfig
from jaxloco.env import EnvState, LocomotionEnv
from jaxloco.networks import heights_from_scan
from jaxloco.observation import Observation

__all__ = [
    "OBS_ENCODERS",
    "POLICY_OBS_KEY",
    "VALUE_OBS_KEY",
    "flat_observation",
    "BraxLocomotionEnv",
    "wrap_for_training",
    "ppo_kwargs",
    "patch_jax_for_brax",
    "train",
]

OBS_ENCODERS = ("mlp", "proprio")
"""The ``NetworkConfig.encoder`` values whose observation a flat vector expresses: ``"mlp"``
(proprio + scaled heights) and ``"proprio"`` (blind). The attention and CNN encoders read the
heightmap as a grid and the foot map; brax's MLP networks cannot."""

POLICY_OBS_KEY = "state"
"""The observation entry the policy reads (brax's and Playground's name)."""

VALUE_OBS_KEY = "privileged_state"
"""The observation entry the critic reads: the policy's entry and the privileged inputs."""


def flat_observation(obs: Observation, network: NetworkConfig) -> dict[str, jnp.ndarray]:
    """jaxloco's structured observation as brax's flat ``{"state", "privileged_state"}``.

    Args:
      obs: an :class:`~jaxloco.observation.Observation` with any leading batch axes ``(...)``.
      network: its ``encoder`` (one of :data:`OBS_ENCODERS`) says whether the heights enter;
        its ``height_offset``, ``height_clip`` and ``height_scale`` scale them.

    Returns:
      ``{"state": (..., S), "privileged_state": (..., S + P)}``: ``S = 48 + 187`` for ``"mlp"``,
      ``48`` for ``"proprio"``; ``P`` the privileged inputs (12 in ``LocomotionEnv``).

    Raises:
      ValueError: an encoder outside :data:`OBS_ENCODERS`.
    """
    _check_encoder("flat_observation", network)
    parts = [obs.proprio]
    if network.encoder == "mlp":
        heights = heights_from_scan(obs.scan_xyz, network)
        parts.append(heights.reshape(heights.shape[:-2] + (-1,)))
    state = jnp.concatenate(parts, axis=-1)
    return {
        POLICY_OBS_KEY: state,
        VALUE_OBS_KEY: jnp.concatenate([state, obs.privileged], axis=-1),
    }


def _check_encoder(fn: str, network: NetworkConfig) -> None:
    if network.encoder not in OBS_ENCODERS:
        raise ValueError(
            f"{fn}: argument 'network.encoder' is {network.encoder!r}; brax's MLP networks read "
            f"a flat observation, one of {OBS_ENCODERS}"
        )


def _flat_metrics(metrics: Any) -> dict[str, jnp.ndarray]:
    """``EnvMetrics`` as brax's flat metrics dict: ``reward/<term>`` and ``env/<field>``."""
    out = {}
    for name, value in metrics._asdict().items():
        if name == "reward_terms":
            out.update({f"reward/{k}": v for k, v in value._asdict().items()})
        else:
            out[f"env/{name}"] = jnp.asarray(value, jnp.float32)
    return out


class BraxLocomotionEnv:
    """One :class:`~jaxloco.env.LocomotionEnv` robot with brax's ``Env`` interface.

    brax's trainers call only ``reset``, ``step``, ``observation_size``, ``action_size`` and
    ``backend`` (its wrappers delegate everything else to ``unwrapped``); :func:`wrap_for_training`
    batches it. The states are ``brax.envs.base.State`` with ``pipeline_state`` the robot's
    :class:`~jaxloco.env.EnvState`.

    Args:
      env: the jaxloco environment (its terrain curriculum, rewards and randomization as built).
      network: supplies the observation's encoder semantics and height scaling
        (:func:`flat_observation`); the default is the ``"mlp"`` baseline's.

    Raises:
      ValueError: ``network.encoder`` outside :data:`OBS_ENCODERS`.

    Example::

        benv = BraxLocomotionEnv(LocomotionEnv(EnvConfig(terrain=terrain.FLAT)))
        state = benv.reset(jax.random.PRNGKey(0))
        state = benv.step(state, jnp.zeros(benv.action_size))
    """

    def __init__(self, env: LocomotionEnv, network: NetworkConfig | None = None):
        network = NetworkConfig(encoder="mlp") if network is None else network
        _check_encoder("BraxLocomotionEnv", network)
        self.env = env
        self.network = network

    def _state(self, s: EnvState):
        from brax.envs.base import State

        done = jnp.maximum(s.termination, s.truncation)
        return State(
            pipeline_state=s,
            obs=flat_observation(s.obs, self.network),
            reward=s.reward,
            done=done,
            metrics=_flat_metrics(s.metrics),
            info={"truncation": s.truncation, "time_out": s.truncation},
        )

    def reset(self, rng: jax.Array):
        """A new episode (``LocomotionEnv.reset``) as a brax state.

        Args:
          rng: a PRNG key (``jax.random.PRNGKey``); vmap for a batch.

        Returns:
          ``brax.envs.base.State``: ``obs`` as :func:`flat_observation`, reward and done 0.
        """
        return self._state(self.env.reset(rng))

    def step(self, state, action: jax.Array):
        """One control step (``LocomotionEnv.step``, auto-reset included) as a brax state.

        Args:
          state: the brax state from ``reset`` or ``step``.
          action: ``(12,)`` joint-target offsets (``q_default + action_scale * action``).

        Returns:
          The next ``brax.envs.base.State``; ``reward``, ``done`` and ``info["truncation"]``
          belong to the step taken, ``obs`` to the next episode's start where it ended.
        """
        return self._state(self.env.step(state.pipeline_state, action))

    @property
    def observation_size(self) -> dict[str, tuple[int, ...]]:
        """``{"state": (S,), "privileged_state": (S + P,)}`` (see :func:`flat_observation`)."""
        obs = jax.eval_shape(self.reset, jax.random.PRNGKey(0)).obs
        return {k: v.shape for k, v in obs.items()}

    @property
    def action_size(self) -> int:
        """12 joint targets."""
        return int(self.env.q_default.shape[0])

    @property
    def backend(self) -> str:
        """``"mjx"``: the physics is MuJoCo MJX."""
        return "mjx"

    @property
    def dt(self) -> float:
        """s, the control period (``EnvConfig.dt``)."""
        return self.env.config.dt

    @property
    def unwrapped(self) -> BraxLocomotionEnv:
        """This adapter (brax's wrappers reach the base environment through it)."""
        return self


class _Batched:
    """``jax.vmap`` of an adapter plus brax's episode bookkeeping, without a reset (see
    :func:`wrap_for_training`)."""

    def __init__(self, env: BraxLocomotionEnv):
        self.env = env

    def reset(self, rng: jax.Array):
        state = jax.vmap(self.env.reset)(rng)
        zeros = jnp.zeros_like(state.reward)
        info = dict(state.info)
        info["steps"] = zeros
        info["episode_done"] = zeros
        info["episode_metrics"] = {"sum_reward": zeros, "length": zeros,
                                   **{k: zeros for k in state.metrics}}
        return state.replace(info=info)

    def step(self, state, action: jax.Array):
        nstate = jax.vmap(self.env.step)(state, action)
        # as brax's EpisodeWrapper: the sums restart after a done step
        keep = 1.0 - state.info["episode_done"]
        sums = state.info["episode_metrics"]
        info = dict(nstate.info)
        info["steps"] = state.info["steps"] * keep + 1.0
        info["episode_done"] = nstate.done
        info["episode_metrics"] = {
            "sum_reward": sums["sum_reward"] * keep + nstate.reward,
            "length": sums["length"] * keep + 1.0,
            **{k: sums[k] * keep + v for k, v in nstate.metrics.items()},
        }
        return nstate.replace(info=info)

    @property
    def observation_size(self):
        return self.env.observation_size

    @property
    def action_size(self) -> int:
        return self.env.action_size

    @property
    def backend(self) -> str:
        return self.env.backend

    @property
    def unwrapped(self) -> BraxLocomotionEnv:
        return self.env

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.env, name)


def wrap_for_training(
    env: BraxLocomotionEnv,
    episode_length: int,
    action_repeat: int = 1,
    randomization_fn: Callable | None = None,
):
    """brax's ``wrap_env_fn`` for a :class:`BraxLocomotionEnv`: batch it, keep episode statistics.

    brax's default wrapper (``brax.envs.training.wrap``) adds an episode clock and an auto-reset
    to a cached first state; jaxloco's environment has both inside its ``step`` (the time-out of
    ``EnvConfig.episode_length_s`` and a respawn that moves the curriculum), so this wrapper only
    vmaps the adapter and fills what brax's PPO reads from ``info``: ``truncation``,
    ``episode_done``, ``episode_metrics`` (sums since the episode began: ``sum_reward``,
    ``length`` and every metric) and ``steps`` (the evaluator's episode length).

    Args:
      env: the adapter.
      episode_length: brax's ``episode_length`` argument, which sets the evaluator's unroll; it
        must equal the environment's own ``EnvConfig.max_episode_steps``, so that one setting
        says how long an episode is.
      action_repeat: must be 1 (the environment's ``EnvConfig.substeps`` sets the physics steps
        per action).
      randomization_fn: must be ``None``: the environment randomizes each robot itself
        (``EnvConfig.randomization``).

    Returns:
      The batched environment: ``reset`` takes ``(B, 2)`` keys, ``step`` ``(B, 12)`` actions.

    Raises:
      ValueError: ``episode_length``, ``action_repeat`` or ``randomization_fn`` as above.
    """
    steps = env.env.config.max_episode_steps
    if episode_length != steps:
        raise ValueError(
            f"wrap_for_training: argument 'episode_length' is {episode_length}; the environment's "
            f"episodes last {steps} steps (EnvConfig.episode_length_s / dt): pass that, or build "
            "the environment with another episode_length_s"
        )
    if action_repeat != 1:
        raise ValueError(f"wrap_for_training: argument 'action_repeat' must be 1; got "
                         f"{action_repeat} (EnvConfig.substeps sets the physics steps per action)")
    if randomization_fn is not None:
        raise ValueError("wrap_for_training: argument 'randomization_fn' must be None; the "
                         "environment randomizes its robots itself (EnvConfig.randomization)")
    return _Batched(env)


def ppo_kwargs(config: TrainConfig) -> dict[str, Any]:
    """brax ``ppo.train`` keyword arguments that match jaxloco's PPO of ``config`` (stage 1).

    One brax training step is one jaxloco iteration: ``num_envs`` robots unrolled for
    ``rollout_steps`` steps (``batch_size * num_minibatches = num_envs``), then
    ``num_epochs`` passes of ``num_minibatches`` minibatches. The same learning rate and its
    adaptive KL rule (brax's ``ADAPTIVE_KL``: the same factor 1.5 and thresholds), entropy
    coefficient, discount, GAE lambda, clip range (the value loss clipped as rsl_rl's),
    gradient-norm clip, value-loss weight (brax halves its squared error: ``2 * value_coef``),
    time-outs bootstrapped with ``V(o_t)`` (rsl_rl's rule, jaxloco's too), and the actor-critic's
    MLP sizes, activation, unsquashed Gaussian with a state-independent learned log-std and its
    initial std. Left different: brax normalises the whole observation (jaxloco ``proprio`` and
    ``privileged`` only) and its advantages per minibatch (jaxloco per batch by default).

    Args:
      config: the training configuration (``num_envs``, ``rollout_steps``, ``seed``, ``ppo``,
        ``network``).

    Returns:
      A dict for ``ppo.train(**kwargs)``; add ``environment``, ``num_timesteps`` and the
      evaluation settings (``num_evals``, ``num_eval_envs``, ``run_evals``).

    Raises:
      ValueError: ``config.num_envs`` not divisible by ``config.ppo.num_minibatches``, or
        ``config.ppo.advantage_normalization == "none"`` (brax always normalises).
    """
    p, net = config.ppo, config.network
    if config.num_envs % p.num_minibatches:
        raise ValueError(f"ppo_kwargs: config.num_envs = {config.num_envs} is not divisible by "
                         f"config.ppo.num_minibatches = {p.num_minibatches}")
    if p.advantage_normalization == "none":
        raise ValueError("ppo_kwargs: config.ppo.advantage_normalization = 'none' has no brax "
                         "equivalent (brax normalises advantages)")
    adaptive = p.schedule == "adaptive"
    return {
        "num_envs": config.num_envs,
        "unroll_length": config.rollout_steps,
        "batch_size": config.num_envs // p.num_minibatches,
        "num_minibatches": p.num_minibatches,
        "num_updates_per_batch": p.num_epochs,
        "learning_rate": p.learning_rate,
        "learning_rate_schedule": "ADAPTIVE_KL" if adaptive else None,
        "desired_kl": p.desired_kl,
        "learning_rate_schedule_min_lr": p.lr_min,
        "learning_rate_schedule_max_lr": p.lr_max,
        "entropy_cost": p.entropy_coef,
        "discounting": p.gamma,
        "gae_lambda": p.gae_lambda,
        "clipping_epsilon": p.clip_param,
        "clipping_epsilon_value": p.clip_param if p.clip_value_loss else None,
        "max_grad_norm": p.max_grad_norm,
        "vf_loss_coefficient": 2.0 * p.value_coef,
        "normalize_observations": p.normalize_observations,
        "normalize_advantage": True,
        "bootstrap_on_timeout": True,
        "reward_scaling": 1.0,
        "seed": config.seed,
        "network_factory": functools.partial(_make_networks, network=net),
    }


def _make_networks(observation_size, action_size, preprocess_observations_fn, *,
                   network: NetworkConfig):
    from brax.training.agents.ppo import networks as ppo_networks
    from flax import linen

    activation = {"elu": linen.elu, "relu": linen.relu, "tanh": linen.tanh}[network.activation]
    return ppo_networks.make_ppo_networks(
        observation_size,
        action_size,
        preprocess_observations_fn=preprocess_observations_fn,
        policy_hidden_layer_sizes=tuple(network.policy_hidden),
        value_hidden_layer_sizes=tuple(network.critic_hidden),
        activation=activation,
        policy_obs_key=POLICY_OBS_KEY,
        value_obs_key=VALUE_OBS_KEY if network.critic_privileged else POLICY_OBS_KEY,
        distribution_type="normal",
        noise_std_type="log",
        init_noise_std=network.init_std,
    )


_BRAX_PMAP_AXIS = "i"  # the axis name brax's PPO pmaps over (``train._PMAP_AXIS_NAME``)


def _device_put_replicated(x: Any, devices) -> Any:
    """``x`` stacked along a new leading axis, one slice on each of ``devices``."""
    devices = list(devices)
    mesh = jax.sharding.Mesh(np.array(devices), (_BRAX_PMAP_AXIS,))
    sharding = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec(_BRAX_PMAP_AXIS))
    return jax.tree.map(
        lambda a: jax.device_put(jnp.stack([jnp.asarray(a)] * len(devices)), sharding), x
    )


def patch_jax_for_brax() -> bool:
    """Give jax back ``jax.device_put_replicated`` if it lacks it (brax 0.14.2 calls it).

    jax 0.10 removed the function; brax's PPO calls it once to place its training state. The
    drop-in is the one jax's pmap migration guide gives, the value stacked ``len(devices)``
    times and sharded over the devices along that axis, with the mesh axis named as brax's
    ``pmap`` axis (``"i"``): the training state then has the sharding brax's jitted epoch
    returns, so the first epoch and the later ones share one compiled program (under another
    axis name jax compiles the epoch twice, about 25 to 75 s each for a small environment on a
    2-core CPU). Nothing changes where jax has the function.

    Returns:
      True if the function was added, False if jax already had it.
    """
    try:
        jax.device_put_replicated  # noqa: B018 - the probe is the attribute access
        return False
    except AttributeError:
        jax.device_put_replicated = _device_put_replicated
        return True


def train(
    env: LocomotionEnv,
    config: TrainConfig,
    num_timesteps: int,
    **overrides: Any,
):
    """brax's PPO (``brax.training.agents.ppo.train``) on a jaxloco environment.

    Args:
      env: the environment (e.g. ``LocomotionEnv(config.env, terrain_key=config.terrain_seed)``).
      config: the PPO and network settings (:func:`ppo_kwargs`).
      num_timesteps: environment steps (robot control steps) to train for; brax rounds up to
        whole training steps of ``num_envs * rollout_steps``.
      **overrides: further ``ppo.train`` arguments or replacements (``num_evals``,
        ``num_eval_envs``, ``run_evals``, ``progress_fn``, ``log_training_metrics``, ...).

    Returns:
      brax's ``(make_policy, params, metrics)``: ``make_policy(params, deterministic)`` maps
      :func:`flat_observation` dicts to actions.
    """
    patch_jax_for_brax()
    from brax.training.agents.ppo import train as brax_ppo

    kwargs = ppo_kwargs(config)
    kwargs.update(
        environment=BraxLocomotionEnv(env, config.network),
        num_timesteps=num_timesteps,
        episode_length=env.config.max_episode_steps,
        wrap_env_fn=wrap_for_training,
    )
    kwargs.update(overrides)
    return brax_ppo.train(**kwargs)
