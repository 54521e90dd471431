"""PPO as rsl_rl runs it (the paper's trainer), as pure functions on pytrees.

:func:`make_ppo` closes over a network (anything with ``init(key, obs) -> params`` and
``apply(params, obs) -> (action_mean, log_std, value)``, e.g. :func:`jaxloco.networks.
make_actor_critic`) and a :class:`PPOConfig`, and returns a :class:`PPO` NamedTuple of pure
functions: ``init``, ``act``, ``value``, ``mode``, ``normalize`` and the jit-able
``update(train_state, rollout, key) -> (train_state, metrics)``. The host loop (collection,
logging, checkpoints) lives elsewhere.

Axes: ``T`` = steps per environment in one rollout (24), ``B`` = environments (4096).

What ``update`` does, in order (rsl_rl ``PPO.update`` unless stated):

1. Observation normalisation. The fields ``config.normalized_fields`` (``proprio`` and
   ``privileged``) of ``rollout.obs`` are normalised with the running statistics in
   ``train_state.normalizer``, the same statistics ``act`` used while collecting, so the first
   minibatch's probability ratio is exactly 1. The statistics are updated with the rollout's raw
   observations at the *end* of ``update`` (the next rollout uses them). The heightmap and foot
   map are not normalised: their scale is physical and their x / y channels are constants per
   cell.
2. GAE (:func:`gae`), a reverse ``lax.scan`` over ``T``. Terminations and time-outs are kept
   apart: a time-out (``truncation`` and not ``termination``) adds ``gamma *
   truncation_value`` to its reward, and both end the episode for the recursion, which is
   rsl_rl's ``rewards += gamma * values * time_outs`` with ``dones = terminated | time_out``.
   rsl_rl bootstraps with ``V(o_t)`` of the state the last action was taken in; pass the value of
   the true final (pre-reset) observation as ``truncation_value`` for the exact target, or
   ``rollout.value`` to reproduce rsl_rl.
3. Advantage normalisation over the whole batch (rsl_rl's default;
   ``advantage_normalization="minibatch"`` normalises each minibatch, ``"none"`` neither).
4. ``num_epochs`` (5) epochs, each a fresh random permutation split into ``num_minibatches`` (4)
   minibatches (rsl_rl draws one permutation for all epochs; we reshuffle every epoch). Each
   minibatch: one forward pass; the loss ``surrogate + value_coef * value_loss - entropy_coef *
   entropy``; the KL between the behaviour policy (``rollout.action_mean / action_log_std``) and
   the current one (batch mean, before this step); the adaptive learning rate
   (:func:`adaptive_learning_rate`), which applies to this minibatch's step, as in rsl_rl; global
   grad-norm clipping (1.0); an Adam step (eps 1e-8) scaled by the learning rate kept in the
   train state (``clip_by_global_norm -> scale_by_adam``, then ``-lr *``: ``optax.adam`` with
   an injected learning rate, without a hyper-parameter entry in the optimiser state).

Example::

    net = make_actor_critic(NetworkConfig())
    ppo = make_ppo(net, PPOConfig())
    state = ppo.init(jax.random.key(0), obs)
    out = ppo.act(state, obs, key)                      # PolicyOutput, per environment
    ...                                                 # collect a Rollout [T, B]
    state, metrics = jax.jit(ppo.update)(state, rollout, key)

Stages: the paper trains with entropy coefficient 0.005 (stage 1) and fine-tunes with 0.002
(stage 2): ``make_ppo(net, PPOConfig.for_stage(2))`` takes the same :class:`TrainState` (one
recompilation).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple, get_args

import jax
import jax.numpy as jnp
import optax

from jaxloco import _validate
from jaxloco import normalization as norm
from jaxloco.config import (  # the settings are data; ENTROPY_COEF_BY_STAGE keeps its path here
    ENTROPY_COEF_BY_STAGE,  # noqa: F401
    AdvantageNormalization,
    PPOConfig,
    Schedule,
)
from jaxloco.distributions import gaussian_entropy, gaussian_kl, gaussian_log_prob, gaussian_sample
from jaxloco.observation import Observation

__all__ = [
    "TrainState",
    "Rollout",
    "PolicyOutput",
    "PPOMetrics",
    "PPO",
    "make_ppo",
    "gae",
    "Batch",
    "LossAux",
    "ppo_loss",
    "surrogate_loss",
    "value_loss",
    "adaptive_learning_rate",
    "explained_variance",
    "rollout_from_outputs",
]

Params = Any

class TrainState(NamedTuple):
    """Everything ``update`` changes.

    Attributes:
      params: network parameters.
      opt_state: state of ``clip_by_global_norm -> scale_by_adam``.
      normalizer: :class:`jaxloco.normalization.RunningStats` over ``normalized_fields``.
      learning_rate: ``()`` float32, the adaptive learning rate.
      step: ``()`` int32, number of ``update`` calls so far.
    """

    params: Params
    opt_state: optax.OptState
    normalizer: norm.RunningStats
    learning_rate: jnp.ndarray
    step: jnp.ndarray


class PolicyOutput(NamedTuple):
    """What :attr:`PPO.act` returns for a batch of observations ``(...)``.

    Attributes:
      action: ``(..., A)`` sampled action (unsquashed).
      log_prob: ``(...)`` its log density under the behaviour policy.
      action_mean, action_log_std: ``(..., A)`` the behaviour policy (stored for the KL).
      value: ``(...)`` the critic's value of the observation.
    """

    action: jnp.ndarray
    log_prob: jnp.ndarray
    action_mean: jnp.ndarray
    action_log_std: jnp.ndarray
    value: jnp.ndarray


class Rollout(NamedTuple):
    """One rollout, time-major: every field is ``[T, B, ...]`` unless stated.

    Step ``t`` holds the observation ``o_t`` the action was taken in (raw, not normalised), what
    :attr:`PPO.act` returned there, and the outcome of the environment step.

    Attributes:
      obs: observation pytree (an :class:`~jaxloco.observation.Observation`), ``[T, B, ...]``.
      action: ``[T, B, A]``.
      log_prob: ``[T, B]`` behaviour log density of ``action``.
      action_mean, action_log_std: ``[T, B, A]`` behaviour policy.
      value: ``[T, B]`` ``V(o_t)`` at collection.
      reward: ``[T, B]`` reward of the step.
      termination: ``[T, B]`` bool or 0/1: the step ended the episode in a terminal state (no
        bootstrap).
      truncation: ``[T, B]`` bool or 0/1: the step ended the episode by a time limit (bootstrap
        with ``truncation_value``). A step with both counts as a termination.
      truncation_value: ``[T, B]`` value of the final (pre-reset) observation where
        ``truncation`` is set; ignored elsewhere (``rollout.value`` reproduces rsl_rl).
      last_value: ``[B]`` ``V(o_T)``, the observation after the last step (bootstraps step
        ``T - 1`` unless it ended the episode).
    """

    obs: Any
    action: jnp.ndarray
    log_prob: jnp.ndarray
    action_mean: jnp.ndarray
    action_log_std: jnp.ndarray
    value: jnp.ndarray
    reward: jnp.ndarray
    termination: jnp.ndarray
    truncation: jnp.ndarray
    truncation_value: jnp.ndarray
    last_value: jnp.ndarray


class PPOMetrics(NamedTuple):
    """Scalars of one ``update``: means over all minibatch steps unless stated.

    Attributes:
      total_loss, policy_loss, value_loss: the loss and its terms.
      entropy: mean policy entropy, nats.
      kl: mean ``KL(behaviour || current)`` measured before each minibatch step.
      clip_fraction: fraction of samples with ``|ratio - 1| > clip_param``.
      learning_rate: the learning rate after the update.
      grad_norm: global gradient norm before clipping.
      explained_variance: ``1 - Var(returns - V) / Var(returns)`` of the rollout's values.
      mean_return: mean GAE return target.
    """

    total_loss: jnp.ndarray
    policy_loss: jnp.ndarray
    value_loss: jnp.ndarray
    entropy: jnp.ndarray
    kl: jnp.ndarray
    clip_fraction: jnp.ndarray
    learning_rate: jnp.ndarray
    grad_norm: jnp.ndarray
    explained_variance: jnp.ndarray
    mean_return: jnp.ndarray


class PPO(NamedTuple):
    """Pure functions of PPO for one network and config (see :func:`make_ppo`).

    Attributes:
      config: the :class:`PPOConfig`.
      init: ``init(key, obs_example) -> TrainState``.
      act: ``act(state, obs, key) -> PolicyOutput``: normalise, then sample (any batch axes).
      value: ``value(state, obs) -> (...)``: the critic on a raw observation.
      mode: ``mode(state, obs) -> (..., A)``: the deterministic (mean) action.
      normalize: ``normalize(state, obs) -> obs``: the observation the network sees.
      update: ``update(state, rollout, key) -> (state, PPOMetrics)``; jit it.
    """

    config: PPOConfig
    init: Callable[[jax.Array, Any], TrainState]
    act: Callable[[TrainState, Any, jax.Array], PolicyOutput]
    value: Callable[[TrainState, Any], jnp.ndarray]
    mode: Callable[[TrainState, Any], jnp.ndarray]
    normalize: Callable[[TrainState, Any], Any]
    update: Callable[[TrainState, Rollout, jax.Array], tuple[TrainState, PPOMetrics]]


# --------------------------------------------------------------------------------------------
# Loss pieces (pure, any shapes).
# --------------------------------------------------------------------------------------------


def gae(
    reward: jnp.ndarray,
    value: jnp.ndarray,
    termination: jnp.ndarray,
    truncation: jnp.ndarray,
    truncation_value: jnp.ndarray,
    last_value: jnp.ndarray,
    gamma: float = 0.99,
    lam: float = 0.95,
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Generalised advantage estimates with terminations and time-outs kept apart.

    With ``term_t`` = termination, ``trunc_t`` = truncation and not termination,
    ``done_t = term_t or trunc_t``, ``V_T = last_value``::

        r'_t    = r_t + gamma * trunc_t * truncation_value_t     # time-out bootstrap (rsl_rl)
        delta_t = r'_t + gamma * (1 - done_t) * V_{t+1} - V_t
        A_t     = delta_t + gamma * lam * (1 - done_t) * A_{t+1}  # A_T = 0, reverse lax.scan
        R_t     = A_t + V_t

    Args:
      reward, value, termination, truncation, truncation_value: ``[T, B]``.
      last_value: ``[B]``.
      gamma: discount.
      lam: GAE lambda.

    Returns:
      ``(advantage, returns)``, both ``[T, B]`` float32.

    Example (``T = 2`` steps of ``B = 1`` robot, reward 1, value 0, ``gamma`` 0.5, ``lam`` 1):

      >>> r, v, no = jnp.ones((2, 1)), jnp.zeros((2, 1)), jnp.zeros((2, 1))
      >>> gae(r, v, no, no, v, jnp.zeros(1), gamma=0.5, lam=1.0)[1][:, 0]  # R_0 = 1 + 0.5 R_1
      Array([1.5, 1. ], dtype=float32)
      >>> timeout = jnp.array([[1.0], [0.0]])      # a time-out at t = 0, V(o_1) = 2 bootstraps:
      >>> gae(r, v, no, timeout, 2 * r, jnp.zeros(1), gamma=0.5, lam=1.0)[1][:, 0]  # 1 + 0.5 * 2
      Array([2., 1.], dtype=float32)
    """
    reward = _validate.trailing("gae", "reward", reward, (None, None))
    shape = reward.shape
    for name, x in (("value", value), ("termination", termination), ("truncation", truncation),
                    ("truncation_value", truncation_value)):
        if jnp.shape(x) != shape:
            raise ValueError(f"gae: argument '{name}' has shape {jnp.shape(x)}; expected {shape}")
    if jnp.shape(last_value) != shape[1:]:
        raise ValueError(
            f"gae: argument 'last_value' has shape {jnp.shape(last_value)}; expected {shape[1:]}"
        )
    f32 = jnp.float32
    term = jnp.asarray(termination).astype(f32)
    trunc = jnp.asarray(truncation).astype(f32) * (1.0 - term)
    not_done = (1.0 - term) * (1.0 - trunc)
    value = jnp.asarray(value, f32)
    reward = reward.astype(f32) + gamma * trunc * jnp.asarray(truncation_value, f32)
    next_value = jnp.concatenate([value[1:], jnp.asarray(last_value, f32)[None]], axis=0)
    delta = reward + gamma * not_done * next_value - value

    def step(acc, x):
        delta_t, not_done_t = x
        acc = delta_t + gamma * lam * not_done_t * acc
        return acc, acc

    _, advantage = jax.lax.scan(step, jnp.zeros(shape[1:], f32), (delta, not_done), reverse=True)
    return advantage, advantage + value


def surrogate_loss(
    log_prob: jnp.ndarray, old_log_prob: jnp.ndarray, advantage: jnp.ndarray, clip: float = 0.2
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """PPO's clipped surrogate, as a loss to minimise.

    ``mean(max(-A * ratio, -A * clip(ratio, 1 - clip, 1 + clip)))``, ``ratio = exp(log_prob -
    old_log_prob)``. At ratio 1 it is ``-mean(A)``.

    Args:
      log_prob, old_log_prob, advantage: same shape ``(...)``.
      clip: clip range epsilon.

    Returns:
      ``(loss, clip_fraction)``: scalar loss and the fraction with ``|ratio - 1| > clip``.
    """
    ratio = jnp.exp(log_prob - old_log_prob)
    unclipped = -advantage * ratio
    clipped = -advantage * jnp.clip(ratio, 1.0 - clip, 1.0 + clip)
    clip_fraction = jnp.mean((jnp.abs(ratio - 1.0) > clip).astype(jnp.float32))
    return jnp.mean(jnp.maximum(unclipped, clipped)), clip_fraction


def value_loss(
    value: jnp.ndarray,
    old_value: jnp.ndarray,
    returns: jnp.ndarray,
    clip: float = 0.2,
    clipped: bool = True,
) -> jnp.ndarray:
    """rsl_rl's value loss: ``mean(max((V - R)^2, (V_old + clip(V - V_old, +-clip) - R)^2))``.

    Args:
      value: ``(...)`` current value.
      old_value: ``(...)`` value at collection.
      returns: ``(...)`` GAE return targets.
      clip: clip range of the value change.
      clipped: if False, ``mean((V - R)^2)``.

    Returns:
      Scalar loss (no 1/2 factor, as rsl_rl).
    """
    err = jnp.square(value - returns)
    if not clipped:
        return jnp.mean(err)
    v_clipped = old_value + jnp.clip(value - old_value, -clip, clip)
    return jnp.mean(jnp.maximum(err, jnp.square(v_clipped - returns)))


def adaptive_learning_rate(
    learning_rate: jnp.ndarray,
    kl: jnp.ndarray,
    desired_kl: float = 0.01,
    factor: float = 1.5,
    lr_min: float = 1e-5,
    lr_max: float = 1e-2,
) -> jnp.ndarray:
    """rsl_rl's KL rule for one minibatch.

    If ``kl > 2 desired``: ``lr = max(lr_min, lr / factor)``; elif ``0 < kl < desired / 2``:
    ``lr = min(lr_max, lr * factor)``; else unchanged.

    Args:
      learning_rate: ``()`` current learning rate.
      kl: ``()`` mean KL(old || new) of the minibatch.
      desired_kl, factor, lr_min, lr_max: the rule's constants.

    Returns:
      ``()`` the new learning rate.
    """
    down = jnp.maximum(lr_min, learning_rate / factor)
    up = jnp.minimum(lr_max, learning_rate * factor)
    return jnp.where(
        kl > 2.0 * desired_kl,
        down,
        jnp.where((kl > 0.0) & (kl < 0.5 * desired_kl), up, learning_rate),
    )


def explained_variance(prediction: jnp.ndarray, target: jnp.ndarray) -> jnp.ndarray:
    """``1 - Var(target - prediction) / Var(target)``; 0 where ``Var(target)`` is 0.

    The variances are taken over all elements (e.g. the rollout's ``(T, B)``).

    Args:
      prediction: value predictions, any shape.
      target: the regression targets (returns), shaped like ``prediction``.

    Returns:
      A scalar: 1 for a perfect fit, 0 for predicting the mean, negative for worse.
    """
    var_t = jnp.var(target)
    safe = jnp.where(var_t > 0, var_t, 1.0)
    return jnp.where(var_t > 0, 1.0 - jnp.var(target - prediction) / safe, 0.0)


# --------------------------------------------------------------------------------------------
# The update.
# --------------------------------------------------------------------------------------------


class Batch(NamedTuple):
    """The samples one loss evaluation reads: a rollout's ``[T, B]`` flattened to ``[N]``
    (``N`` = the minibatch), with the GAE targets. Every field ``[N, ...]``.

    Attributes:
      obs: the observations, normalised as the network reads them.
      action, action_mean, action_log_std: ``[N, A]`` the action taken and the behaviour policy.
      log_prob: ``[N]`` the behaviour log density of ``action``.
      value: ``[N]`` ``V(o)`` at collection (the value clip's centre).
      advantage: ``[N]`` GAE advantages (normalised as ``advantage_normalization`` says).
      returns: ``[N]`` GAE return targets.
    """

    obs: Any
    action: jnp.ndarray
    log_prob: jnp.ndarray
    action_mean: jnp.ndarray
    action_log_std: jnp.ndarray
    value: jnp.ndarray
    advantage: jnp.ndarray
    returns: jnp.ndarray


class LossAux(NamedTuple):
    """The terms of :func:`ppo_loss` (scalars).

    Attributes:
      policy_loss: the clipped surrogate (:func:`surrogate_loss`).
      value_loss: the (clipped) value loss (:func:`value_loss`).
      entropy: mean policy entropy, nats.
      kl: mean ``KL(behaviour || current)`` (no gradient flows through it).
      clip_fraction: share of samples with ``|ratio - 1| > clip_param``.
    """

    policy_loss: jnp.ndarray
    value_loss: jnp.ndarray
    entropy: jnp.ndarray
    kl: jnp.ndarray
    clip_fraction: jnp.ndarray


def ppo_loss(apply: Callable, params: Params, batch: Batch,
             config: PPOConfig | None = None) -> tuple[jnp.ndarray, LossAux]:
    """PPO's loss on one batch (rsl_rl's): ``surrogate + value_coef * value_loss -
    entropy_coef * entropy``.

    Args:
      apply: ``apply(params, obs) -> (action_mean [N, A], log_std [N, A], value [N])``, e.g.
        ``make_actor_critic(...).apply``.
      params: the network's parameters (what the gradient is taken with respect to).
      batch: the samples (:class:`Batch`).
      config: ``clip_param``, ``clip_value_loss``, ``value_coef``, ``entropy_coef`` (default
        :class:`PPOConfig`).

    Returns:
      ``(loss, LossAux)``: the scalar to minimise and its terms.

    Example (one sample, the current policy the behaviour policy, advantage 1, value on
    target): ratio 1, so the surrogate is ``-A = -1``; the value loss 0; the entropy of a unit
    Gaussian in one dimension ``0.5 log(2 pi e) = 1.419``, so the loss is ``-1 - 0.005 x
    1.419``::

      >>> apply = lambda p, obs: (jnp.zeros((1, 1)), jnp.zeros((1, 1)), jnp.zeros(1))
      >>> one, zero = jnp.ones(1), jnp.zeros(1)
      >>> b = Batch(None, jnp.zeros((1, 1)), gaussian_log_prob(jnp.zeros((1, 1)),
      ...           jnp.zeros((1, 1)), jnp.zeros((1, 1))), jnp.zeros((1, 1)), jnp.zeros((1, 1)),
      ...           zero, one, zero)
      >>> loss, aux = ppo_loss(apply, None, b)
      >>> round(float(loss), 4), float(aux.policy_loss), float(aux.value_loss)
      (-1.0071, -1.0, 0.0)
    """
    cfg = PPOConfig() if config is None else config
    mean, log_std, value = apply(params, batch.obs)
    log_prob = gaussian_log_prob(mean, log_std, batch.action)
    pg_loss, clip_fraction = surrogate_loss(log_prob, batch.log_prob, batch.advantage,
                                            cfg.clip_param)
    v_loss = value_loss(value, batch.value, batch.returns, cfg.clip_param, cfg.clip_value_loss)
    entropy = jnp.mean(gaussian_entropy(log_std))
    loss = pg_loss + cfg.value_coef * v_loss - cfg.entropy_coef * entropy
    kl = jnp.mean(gaussian_kl(batch.action_mean, batch.action_log_std,
                              jax.lax.stop_gradient(mean), jax.lax.stop_gradient(log_std)))
    return loss, LossAux(pg_loss, v_loss, entropy, kl, clip_fraction)


def _check_config(cfg: PPOConfig) -> None:
    fn = "make_ppo"
    if cfg.schedule not in get_args(Schedule):
        raise ValueError(
            f"{fn}: argument 'config.schedule' is {cfg.schedule!r}; expected 'adaptive' or 'fixed'"
        )
    if cfg.advantage_normalization not in get_args(AdvantageNormalization):
        raise ValueError(
            f"{fn}: argument 'config.advantage_normalization' is "
            f"{cfg.advantage_normalization!r}; expected 'batch', 'minibatch' or 'none'"
        )
    for name in ("learning_rate", "adam_eps", "num_epochs", "num_minibatches", "max_grad_norm",
                 "lr_min", "lr_max", "lr_factor", "desired_kl", "clip_param", "obs_clip",
                 "grad_chunks"):
        _validate.positive(fn, f"config.{name}", getattr(cfg, name))


def _check_rollout(rollout: Rollout) -> tuple[int, int]:
    fn = "PPO.update"
    if not isinstance(rollout, Rollout):
        raise TypeError(f"{fn}: argument 'rollout' must be a Rollout; got {type(rollout).__name__}")
    tb = jnp.shape(rollout.reward)
    if len(tb) != 2:
        raise ValueError(f"{fn}: argument 'rollout.reward' has shape {tb}; expected (T, B)")
    for name in ("log_prob", "value", "termination", "truncation", "truncation_value"):
        got = jnp.shape(getattr(rollout, name))
        if got != tb:
            raise ValueError(f"{fn}: argument 'rollout.{name}' has shape {got}; expected {tb}")
    for name in ("action", "action_mean", "action_log_std"):
        got = jnp.shape(getattr(rollout, name))
        if got[:2] != tb or len(got) != 3:
            raise ValueError(f"{fn}: argument 'rollout.{name}' has shape {got}; expected "
                             f"{(*tb, 'A')}")
    if jnp.shape(rollout.last_value) != tb[1:]:
        raise ValueError(f"{fn}: argument 'rollout.last_value' has shape "
                         f"{jnp.shape(rollout.last_value)}; expected {tb[1:]}")
    for path, leaf in jax.tree_util.tree_leaves_with_path(rollout.obs):
        if jnp.shape(leaf)[:2] != tb:
            raise ValueError(f"{fn}: argument 'rollout.obs{jax.tree_util.keystr(path)}' has shape "
                             f"{jnp.shape(leaf)}; expected {(*tb, '...')}")
    return tb


def _normalize_adv(a: jnp.ndarray) -> jnp.ndarray:
    return (a - jnp.mean(a)) / (jnp.std(a) + 1e-8)


def make_ppo(network: Any, config: PPOConfig | None = None) -> PPO:
    """Build PPO's pure functions for ``network`` and ``config``.

    Args:
      network: an object with ``init(key, obs) -> params`` and ``apply(params, obs) ->
        (action_mean (..., A), log_std (..., A), value (...))``, such as
        :func:`jaxloco.networks.make_actor_critic`'s result. ``obs`` is a NamedTuple observation
        (an :class:`~jaxloco.observation.Observation`) with the ``normalized_fields``.
      config: hyper-parameters (default :class:`PPOConfig`, the paper's stage 1).

    Returns:
      A :class:`PPO`.

    Raises:
      ValueError: an unknown schedule or advantage normalisation, or a non-positive constant.
    """
    cfg = PPOConfig() if config is None else config
    _check_config(cfg)
    tx = optax.chain(
        optax.clip_by_global_norm(cfg.max_grad_norm),
        optax.scale_by_adam(eps=cfg.adam_eps),
    )

    def fields(obs) -> tuple:
        for f in cfg.normalized_fields:
            if not hasattr(obs, f):
                raise ValueError(
                    f"PPO: argument 'obs' ({type(obs).__name__}) has no field {f!r} named in "
                    "config.normalized_fields"
                )
        return tuple(getattr(obs, f) for f in cfg.normalized_fields)

    def normalize(state: TrainState, obs):
        if not cfg.normalize_observations:
            return obs
        values = norm.normalize(state.normalizer, fields(obs), clip=cfg.obs_clip)
        return obs._replace(**dict(zip(cfg.normalized_fields, values, strict=True)))

    def init(key: jax.Array, obs_example) -> TrainState:
        params = network.init(key, obs_example)
        return TrainState(
            params=params,
            opt_state=tx.init(params),
            normalizer=norm.init(fields(obs_example)),
            learning_rate=jnp.asarray(cfg.learning_rate, jnp.float32),
            step=jnp.zeros((), jnp.int32),
        )

    def act(state: TrainState, obs, key: jax.Array) -> PolicyOutput:
        mean, log_std, value = network.apply(state.params, normalize(state, obs))
        action = gaussian_sample(key, mean, log_std)
        return PolicyOutput(action, gaussian_log_prob(mean, log_std, action), mean, log_std, value)

    def value_fn(state: TrainState, obs) -> jnp.ndarray:
        return network.apply(state.params, normalize(state, obs))[2]

    def mode(state: TrainState, obs) -> jnp.ndarray:
        return network.apply(state.params, normalize(state, obs))[0]

    grad_fn = jax.value_and_grad(lambda params, mb: ppo_loss(network.apply, params, mb, cfg),
                                 has_aux=True)

    def chunked_grad(params, mb: Batch):
        """``grad_fn`` over ``cfg.grad_chunks`` equal slices of ``mb``, averaged."""
        k = cfg.grad_chunks
        if k == 1:
            return grad_fn(params, mb)
        chunks = jax.tree.map(lambda x: x.reshape(k, x.shape[0] // k, *x.shape[1:]), mb)

        def add(acc, chunk):
            out = grad_fn(params, chunk)
            return jax.tree.map(jnp.add, acc, out), None

        shapes = jax.eval_shape(grad_fn, params, jax.tree.map(lambda x: x[0], chunks))
        zero = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)
        total, _ = jax.lax.scan(add, zero, chunks)
        return jax.tree.map(lambda x: x / k, total)

    def minibatch_step(carry, mb: Batch):
        params, opt_state, lr = carry
        if cfg.advantage_normalization == "minibatch":  # over the whole minibatch, not a slice
            mb = mb._replace(advantage=_normalize_adv(mb.advantage))
        (loss, aux), grads = chunked_grad(params, mb)
        if cfg.schedule == "adaptive":
            lr = adaptive_learning_rate(lr, aux.kl, cfg.desired_kl, cfg.lr_factor, cfg.lr_min,
                                        cfg.lr_max)
        grad_norm = optax.tree_utils.tree_norm(grads)
        updates, opt_state = tx.update(grads, opt_state, params)
        params = jax.tree.map(lambda p, u: p - lr * u, params, updates)
        return (params, opt_state, lr), (loss, aux, grad_norm)

    def update(state: TrainState, rollout: Rollout, key: jax.Array):
        t, b = _check_rollout(rollout)
        n = t * b
        m = cfg.num_minibatches
        if n % (m * cfg.grad_chunks):
            raise ValueError(
                f"PPO.update: argument 'rollout' holds T x B = {t} x {b} = {n} samples, not "
                f"divisible by config.num_minibatches x config.grad_chunks = {m} x "
                f"{cfg.grad_chunks}"
            )
        obs = normalize(state, rollout.obs)
        advantage, returns = gae(rollout.reward, rollout.value, rollout.termination,
                                 rollout.truncation, rollout.truncation_value, rollout.last_value,
                                 cfg.gamma, cfg.gae_lambda)
        if cfg.advantage_normalization == "batch":
            advantage = _normalize_adv(advantage)
        batch = Batch(obs, rollout.action, rollout.log_prob, rollout.action_mean,
                       rollout.action_log_std, rollout.value, advantage, returns)
        batch = jax.tree.map(lambda x: x.reshape(n, *x.shape[2:]), batch)

        def epoch(carry, key):
            perm = jax.random.permutation(key, n)
            mbs = jax.tree.map(lambda x: x[perm].reshape(m, n // m, *x.shape[1:]), batch)
            return jax.lax.scan(minibatch_step, carry, mbs)

        carry = (state.params, state.opt_state, state.learning_rate)
        (params, opt_state, lr), (loss, aux, grad_norm) = jax.lax.scan(
            epoch, carry, jax.random.split(key, cfg.num_epochs)
        )
        normalizer = state.normalizer
        if cfg.normalize_observations:
            normalizer = norm.update(normalizer, fields(rollout.obs))
        new_state = TrainState(params, opt_state, normalizer, lr, state.step + 1)
        metrics = PPOMetrics(
            total_loss=jnp.mean(loss),
            policy_loss=jnp.mean(aux.policy_loss),
            value_loss=jnp.mean(aux.value_loss),
            entropy=jnp.mean(aux.entropy),
            kl=jnp.mean(aux.kl),
            clip_fraction=jnp.mean(aux.clip_fraction),
            learning_rate=lr,
            grad_norm=jnp.mean(grad_norm),
            explained_variance=explained_variance(rollout.value, returns),
            mean_return=jnp.mean(returns),
        )
        return new_state, metrics

    return PPO(cfg, init, act, value_fn, mode, normalize, update)


def rollout_from_outputs(
    obs: Observation,
    out: PolicyOutput,
    reward: jnp.ndarray,
    termination: jnp.ndarray,
    truncation: jnp.ndarray,
    truncation_value: jnp.ndarray,
    last_value: jnp.ndarray,
) -> Rollout:
    """Assemble a :class:`Rollout` from ``[T, B]``-stacked policy outputs and step results.

    Args:
      obs: ``[T, B, ...]`` observations the actions were taken in.
      out: ``[T, B, ...]`` stacked :class:`PolicyOutput`.
      reward, termination, truncation, truncation_value: ``[T, B]``.
      last_value: ``[B]``.

    Returns:
      The :class:`Rollout`.
    """
    return Rollout(obs, out.action, out.log_prob, out.action_mean, out.action_log_std, out.value,
                   reward, termination, truncation, truncation_value, last_value)
