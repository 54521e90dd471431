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
   ``rollout.policy.value`` to reproduce rsl_rl.
3. Advantage normalisation over the whole batch (rsl_rl's default;
   ``advantage_normalization="minibatch"`` normalises each minibatch, ``"none"`` neither).
4. ``num_epochs`` (5) epochs, each a fresh random permutation split into ``num_minibatches`` (4)
   minibatches (rsl_rl draws one permutation for all epochs; we reshuffle every epoch). Each
   minibatch: one forward pass; the loss ``surrogate + value_coef * value_loss - entropy_coef *
   entropy``; the KL between the behaviour policy (``rollout.policy``'s mean and log std) and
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

Stages: the paper trains with entropy coefficient 0.005 (stage 1, ``PPOConfig.entropy_coef``)
and fine-tunes with 0.002 (stage 2, ``TrainConfig.stage2_entropy_coef``): the stage-2 PPO is
``make_ppo`` of ``config.ppo`` with that ``entropy_coef`` (:func:`jaxloco.learner.make_stage_ppo`
builds both) and takes the same :class:`TrainState` (one recompilation).

The pieces ``update`` is made of are named functions below (shapes in their docstrings): the
batch of a rollout (:class:`Batch`, :func:`_batch_from_rollout`), its minibatches, the gradient
of :func:`ppo_loss` (in ``grad_chunks`` slices), one optimiser step and the metrics. The array
formulas (:func:`gae`, :func:`surrogate_loss`, :func:`value_loss`, :func:`adaptive_learning_rate`,
:func:`explained_variance`) live in ``jaxloco._ppo_math`` and are exported here.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, NamedTuple, get_args

import jax
import jax.numpy as jnp
import optax

from jaxloco import _validate
from jaxloco import normalization as norm
from jaxloco._ppo_math import (
    adaptive_learning_rate,
    explained_variance,
    gae,
    normalize_advantage,
    surrogate_loss,
    value_loss,
)
from jaxloco.config import AdvantageNormalization, PPOConfig, Schedule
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
      policy: the :class:`PolicyOutput` of ``o_t``, ``[T, B, ...]``: the action ``[T, B, A]``,
        its behaviour log density ``[T, B]``, the behaviour policy ``[T, B, A]`` and ``V(o_t)``
        ``[T, B]`` at collection.
      reward: ``[T, B]`` reward of the step.
      termination: ``[T, B]`` bool or 0/1: the step ended the episode in a terminal state (no
        bootstrap).
      truncation: ``[T, B]`` bool or 0/1: the step ended the episode by a time limit (bootstrap
        with ``truncation_value``). A step with both counts as a termination.
      truncation_value: ``[T, B]`` value of the final (pre-reset) observation where
        ``truncation`` is set; ignored elsewhere (``policy.value`` reproduces rsl_rl).
      last_value: ``[B]`` ``V(o_T)``, the observation after the last step (bootstraps step
        ``T - 1`` unless it ended the episode).
    """

    obs: Any
    policy: PolicyOutput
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
# The loss of one batch (the formulas: jaxloco._ppo_math).
# --------------------------------------------------------------------------------------------


class Batch(NamedTuple):
    """The samples one loss evaluation reads: a rollout's observations and behaviour policy with
    their GAE targets. Every field has the same leading axes ``(*N)``: ``[T, B]`` as
    :func:`_batch_from_rollout` builds it, ``[N]`` for a minibatch (``N`` samples).

    Attributes:
      obs: the observations, normalised as the network reads them, ``(*N, ...)``.
      policy: the :class:`PolicyOutput` at collection: ``action``, ``action_mean``,
        ``action_log_std`` ``(*N, A)``, ``log_prob`` ``(*N)`` and ``value`` ``(*N)`` (the value
        clip's centre).
      advantage: ``(*N)`` GAE advantages (normalised as ``advantage_normalization`` says).
      returns: ``(*N)`` GAE return targets.
    """

    obs: Any
    policy: PolicyOutput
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
      apply: ``apply(params, obs) -> (action_mean (*N, A), log_std (*N, A), value (*N))``, e.g.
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
      >>> a, one, zero = jnp.zeros((1, 1)), jnp.ones(1), jnp.zeros(1)
      >>> behaviour = PolicyOutput(a, gaussian_log_prob(a, a, a), a, a, zero)
      >>> b = Batch(None, behaviour, advantage=one, returns=zero)
      >>> loss, aux = ppo_loss(apply, None, b)
      >>> round(float(loss), 4), float(aux.policy_loss), float(aux.value_loss)
      (-1.0071, -1.0, 0.0)
    """
    cfg = PPOConfig() if config is None else config
    old = batch.policy
    mean, log_std, value = apply(params, batch.obs)
    log_prob = gaussian_log_prob(mean, log_std, old.action)
    pg_loss, clip_fraction = surrogate_loss(log_prob, old.log_prob, batch.advantage,
                                            cfg.clip_param)
    v_loss = value_loss(value, old.value, batch.returns, cfg.clip_param, cfg.clip_value_loss)
    entropy = jnp.mean(gaussian_entropy(log_std))
    loss = pg_loss + cfg.value_coef * v_loss - cfg.entropy_coef * entropy
    kl = jnp.mean(gaussian_kl(old.action_mean, old.action_log_std,
                              jax.lax.stop_gradient(mean), jax.lax.stop_gradient(log_std)))
    return loss, LossAux(pg_loss, v_loss, entropy, kl, clip_fraction)


# --------------------------------------------------------------------------------------------
# The update, piece by piece.
# --------------------------------------------------------------------------------------------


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
    """``(T, B)`` of ``rollout``, after checking every field's shape against them."""
    fn = "PPO.update"
    if not isinstance(rollout, Rollout):
        raise TypeError(f"{fn}: argument 'rollout' must be a Rollout; got {type(rollout).__name__}")
    if not isinstance(rollout.policy, PolicyOutput):
        raise TypeError(f"{fn}: argument 'rollout.policy' must be a PolicyOutput; got "
                        f"{type(rollout.policy).__name__}")
    tb = jnp.shape(rollout.reward)
    if len(tb) != 2:
        raise ValueError(f"{fn}: argument 'rollout.reward' has shape {tb}; expected (T, B)")
    for name, x in (("policy.log_prob", rollout.policy.log_prob),
                    ("policy.value", rollout.policy.value), ("termination", rollout.termination),
                    ("truncation", rollout.truncation),
                    ("truncation_value", rollout.truncation_value)):
        if jnp.shape(x) != tb:
            raise ValueError(f"{fn}: argument 'rollout.{name}' has shape {jnp.shape(x)}; "
                             f"expected {tb}")
    for name in ("action", "action_mean", "action_log_std"):
        got = jnp.shape(getattr(rollout.policy, name))
        if got[:2] != tb or len(got) != 3:
            raise ValueError(f"{fn}: argument 'rollout.policy.{name}' has shape {got}; expected "
                             f"{(*tb, 'A')}")
    if jnp.shape(rollout.last_value) != tb[1:]:
        raise ValueError(f"{fn}: argument 'rollout.last_value' has shape "
                         f"{jnp.shape(rollout.last_value)}; expected {tb[1:]}")
    for path, leaf in jax.tree_util.tree_leaves_with_path(rollout.obs):
        if jnp.shape(leaf)[:2] != tb:
            raise ValueError(f"{fn}: argument 'rollout.obs{jax.tree_util.keystr(path)}' has shape "
                             f"{jnp.shape(leaf)}; expected {(*tb, '...')}")
    return tb


def _optimizer(cfg: PPOConfig) -> optax.GradientTransformation:
    """``clip_by_global_norm -> scale_by_adam``; the step scales it by ``-learning_rate``."""
    return optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm),
                       optax.scale_by_adam(eps=cfg.adam_eps))


def _fields(cfg: PPOConfig, obs) -> tuple:
    """The ``cfg.normalized_fields`` of the observation NamedTuple ``obs``, each ``(..., D)``."""
    for f in cfg.normalized_fields:
        if not hasattr(obs, f):
            raise ValueError(
                f"PPO: argument 'obs' ({type(obs).__name__}) has no field {f!r} named in "
                "config.normalized_fields"
            )
    return tuple(getattr(obs, f) for f in cfg.normalized_fields)


def _normalize(cfg: PPOConfig, state: TrainState, obs):
    """``obs`` (any batch axes) with its normalised fields as ``state.normalizer`` maps them."""
    if not cfg.normalize_observations:
        return obs
    values = norm.normalize(state.normalizer, _fields(cfg, obs), clip=cfg.obs_clip)
    return obs._replace(**dict(zip(cfg.normalized_fields, values, strict=True)))


def _init(network: Any, cfg: PPOConfig, key: jax.Array, obs_example) -> TrainState:
    """The first :class:`TrainState`: fresh parameters, Adam moments and statistics."""
    params = network.init(key, obs_example)
    return TrainState(
        params=params,
        opt_state=_optimizer(cfg).init(params),
        normalizer=norm.init(_fields(cfg, obs_example)),
        learning_rate=jnp.asarray(cfg.learning_rate, jnp.float32),
        step=jnp.zeros((), jnp.int32),
    )


def _act(network: Any, cfg: PPOConfig, state: TrainState, obs, key: jax.Array) -> PolicyOutput:
    """Sample the behaviour policy on a raw observation ``(...)``: a :class:`PolicyOutput`."""
    mean, log_std, value = network.apply(state.params, _normalize(cfg, state, obs))
    action = gaussian_sample(key, mean, log_std)
    return PolicyOutput(action, gaussian_log_prob(mean, log_std, action), mean, log_std, value)


def _value(network: Any, cfg: PPOConfig, state: TrainState, obs) -> jnp.ndarray:
    """``(...)`` the critic's value of a raw observation."""
    return network.apply(state.params, _normalize(cfg, state, obs))[2]


def _mode(network: Any, cfg: PPOConfig, state: TrainState, obs) -> jnp.ndarray:
    """``(..., A)`` the deterministic (mean) action of a raw observation."""
    return network.apply(state.params, _normalize(cfg, state, obs))[0]


def _batch_from_rollout(cfg: PPOConfig, rollout: Rollout, obs) -> Batch:
    """The ``[T, B]`` :class:`Batch` of ``rollout``: GAE targets, advantages normalised over the
    whole batch when ``advantage_normalization == "batch"``; ``obs`` is ``rollout.obs`` as the
    network reads it (normalised)."""
    p = rollout.policy
    advantage, returns = gae(rollout.reward, p.value, rollout.termination, rollout.truncation,
                             rollout.truncation_value, rollout.last_value, cfg.gamma,
                             cfg.gae_lambda)
    if cfg.advantage_normalization == "batch":
        advantage = normalize_advantage(advantage)
    return Batch(obs, p, advantage, returns)


def _minibatches(batch: Batch, key: jax.Array, num_minibatches: int) -> Batch:
    """``[N]`` samples -> ``[M, N / M]``: one random permutation, cut into ``M`` minibatches."""
    n = batch.advantage.shape[0]
    perm = jax.random.permutation(key, n)
    m = num_minibatches
    return jax.tree.map(lambda x: x[perm].reshape(m, n // m, *x.shape[1:]), batch)


_loss_value_and_grad = jax.value_and_grad(ppo_loss, argnums=1, has_aux=True)
"""``_loss_value_and_grad(apply, params, batch, config) -> ((loss, LossAux), grads)``."""


def _loss_and_grad(apply: Callable, cfg: PPOConfig, params: Params, mb: Batch):
    """``((loss, LossAux), grads)`` of :func:`ppo_loss` on the minibatch ``mb`` ``[N]``: in one
    piece, or averaged over ``cfg.grad_chunks`` equal slices computed one after another."""
    grad = functools.partial(_loss_value_and_grad, apply, config=cfg)
    k = cfg.grad_chunks
    if k == 1:
        return grad(params, mb)
    chunks = jax.tree.map(lambda x: x.reshape(k, x.shape[0] // k, *x.shape[1:]), mb)

    def add(acc, chunk):
        return jax.tree.map(jnp.add, acc, grad(params, chunk)), None

    shapes = jax.eval_shape(grad, params, jax.tree.map(lambda x: x[0], chunks))
    zero = jax.tree.map(lambda s: jnp.zeros(s.shape, s.dtype), shapes)
    total, _ = jax.lax.scan(add, zero, chunks)
    return jax.tree.map(lambda x: x / k, total)


def _minibatch_step(apply: Callable, cfg: PPOConfig, carry: tuple, mb: Batch):
    """One optimiser step on the minibatch ``mb`` ``[N]``.

    ``carry = (params, opt_state, learning_rate ())``; returns ``(carry, (loss (), LossAux,
    grad_norm ()))``: the learning rate adapted to this minibatch's KL (it scales this step),
    the gradient clipped to ``max_grad_norm``, an Adam step.
    """
    params, opt_state, lr = carry
    if cfg.advantage_normalization == "minibatch":  # over the whole minibatch, not a slice
        mb = mb._replace(advantage=normalize_advantage(mb.advantage))
    (loss, aux), grads = _loss_and_grad(apply, cfg, params, mb)
    if cfg.schedule == "adaptive":
        lr = adaptive_learning_rate(lr, aux.kl, cfg.desired_kl, cfg.lr_factor, cfg.lr_min,
                                    cfg.lr_max)
    grad_norm = optax.tree_utils.tree_norm(grads)
    updates, opt_state = _optimizer(cfg).update(grads, opt_state, params)
    params = jax.tree.map(lambda p, u: p - lr * u, params, updates)
    return (params, opt_state, lr), (loss, aux, grad_norm)


def _epoch(apply: Callable, cfg: PPOConfig, batch: Batch, carry: tuple, key: jax.Array):
    """One pass over ``batch`` ``[N]``: ``num_minibatches`` steps of :func:`_minibatch_step`;
    the outputs are stacked ``[M]``."""
    step = functools.partial(_minibatch_step, apply, cfg)
    return jax.lax.scan(step, carry, _minibatches(batch, key, cfg.num_minibatches))


def _metrics(loss, aux: LossAux, grad_norm, learning_rate, value, returns) -> PPOMetrics:
    """:class:`PPOMetrics` from the ``[E, M]`` stacked step outputs and the ``[T, B]`` values
    at collection and return targets."""
    return PPOMetrics(
        total_loss=jnp.mean(loss),
        policy_loss=jnp.mean(aux.policy_loss),
        value_loss=jnp.mean(aux.value_loss),
        entropy=jnp.mean(aux.entropy),
        kl=jnp.mean(aux.kl),
        clip_fraction=jnp.mean(aux.clip_fraction),
        learning_rate=learning_rate,
        grad_norm=jnp.mean(grad_norm),
        explained_variance=explained_variance(value, returns),
        mean_return=jnp.mean(returns),
    )


def _update(network: Any, cfg: PPOConfig, state: TrainState, rollout: Rollout,
            key: jax.Array) -> tuple[TrainState, PPOMetrics]:
    """``PPO.update``: the rollout ``[T, B]`` -> its batch ``[T x B]`` -> ``num_epochs`` epochs
    of minibatch steps -> the next :class:`TrainState` (statistics updated last) and metrics."""
    t, b = _check_rollout(rollout)
    n = t * b
    m = cfg.num_minibatches
    if n % (m * cfg.grad_chunks):
        raise ValueError(
            f"PPO.update: argument 'rollout' holds T x B = {t} x {b} = {n} samples, not "
            f"divisible by config.num_minibatches x config.grad_chunks = {m} x "
            f"{cfg.grad_chunks}"
        )
    batch = _batch_from_rollout(cfg, rollout, _normalize(cfg, state, rollout.obs))
    flat = jax.tree.map(lambda x: x.reshape(n, *x.shape[2:]), batch)
    epoch = functools.partial(_epoch, network.apply, cfg, flat)
    carry = (state.params, state.opt_state, state.learning_rate)
    (params, opt_state, lr), (loss, aux, grad_norm) = jax.lax.scan(
        epoch, carry, jax.random.split(key, cfg.num_epochs)
    )
    normalizer = state.normalizer
    if cfg.normalize_observations:
        normalizer = norm.update(normalizer, _fields(cfg, rollout.obs))
    new_state = TrainState(params, opt_state, normalizer, lr, state.step + 1)
    return new_state, _metrics(loss, aux, grad_norm, lr, rollout.policy.value, batch.returns)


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
    bound = lambda f: functools.partial(f, network, cfg)  # noqa: E731
    return PPO(cfg, bound(_init), bound(_act), bound(_value), bound(_mode),
               functools.partial(_normalize, cfg), bound(_update))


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
      The :class:`Rollout` (``Rollout(obs, out, ...)``).
    """
    return Rollout(obs, out, reward, termination, truncation, truncation_value, last_value)
