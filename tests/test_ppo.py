"""Laws of ``jaxloco.ppo`` and ``jaxloco.normalization``, and PPO solving a small task."""

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from jaxloco import config, learner, networks, normalization, ppo
from jaxloco.observation import Observation

# --------------------------------------------------------------------------------------------
# GAE
# --------------------------------------------------------------------------------------------


def test_gae_worked_example():
    # T = 3 steps, B = 1 env, gamma = 0.5, lambda = 0.5.
    #   t   r   V   event                          V(o_3) = last_value = 10 (unused: t=2 ends)
    #   0   1   2   -
    #   1   2   3   time-out, V(final obs) = 4
    #   2   3   1   termination
    # Time-out bootstrap: r'_1 = 2 + 0.5 * 4 = 4; both events end the episode (no V_{t+1}).
    #   delta_2 = 3 - 1 = 2                        A_2 = 2
    #   delta_1 = 4 - 3 = 1                        A_1 = 1 (episode ended: A_2 not carried)
    #   delta_0 = 1 + 0.5 * V_1 - V_0 = 1 + 1.5 - 2 = 0.5
    #                                              A_0 = 0.5 + 0.5 * 0.5 * A_1 = 0.75
    # Returns R = A + V = (2.75, 4, 3).
    col = lambda *v: jnp.array(v, jnp.float32)[:, None]
    adv, ret = ppo.gae(
        reward=col(1, 2, 3),
        value=col(2, 3, 1),
        termination=col(0, 0, 1),
        truncation=col(0, 1, 0),
        truncation_value=col(0, 4, 0),
        last_value=jnp.array([10.0]),
        gamma=0.5,
        lam=0.5,
    )
    np.testing.assert_allclose(adv[:, 0], [0.75, 1.0, 2.0], rtol=1e-6)
    np.testing.assert_allclose(ret[:, 0], [2.75, 4.0, 3.0], rtol=1e-6)


def test_gae_bootstraps_the_last_step_and_termination_beats_truncation():
    # T = 1: A = r + gamma * V(o_1) - V(o_0) = 1 + 0.5 * 10 - 2 = 4 when nothing ends;
    # a step both terminated and truncated is a termination: A = 1 - 2 = -1 (no bootstrap at all).
    one = lambda v: jnp.array([[v]], jnp.float32)
    args = dict(reward=one(1), value=one(2), truncation_value=one(4), last_value=jnp.array([10.0]),
                gamma=0.5, lam=0.5)
    adv, _ = ppo.gae(termination=one(0), truncation=one(0), **args)
    np.testing.assert_allclose(adv, [[4.0]])
    adv, _ = ppo.gae(termination=one(1), truncation=one(1), **args)
    np.testing.assert_allclose(adv, [[-1.0]])


def _gae_loop(r, v, term, trunc, tv, last, gamma, lam):
    """The textbook loop, one environment and one step at a time (float64)."""
    t_len, b_len = r.shape
    adv = np.zeros((t_len, b_len))
    for b in range(b_len):
        acc = 0.0
        for t in reversed(range(t_len)):
            if term[t, b]:
                delta, acc = r[t, b] - v[t, b], 0.0
            elif trunc[t, b]:
                delta, acc = r[t, b] + gamma * tv[t, b] - v[t, b], 0.0
            else:
                v_next = v[t + 1, b] if t + 1 < t_len else last[b]
                delta = r[t, b] + gamma * v_next - v[t, b]
            acc = delta + gamma * lam * acc
            adv[t, b] = acc
    return adv, adv + v


@st.composite
def _gae_case(draw):
    t_len = draw(st.integers(1, 6))
    b_len = draw(st.integers(1, 3))
    floats = st.floats(-5, 5, width=32)
    arr = lambda shape: draw(hnp.arrays(np.float32, shape, elements=floats))
    flags = lambda: draw(hnp.arrays(np.bool_, (t_len, b_len)))
    return (arr((t_len, b_len)), arr((t_len, b_len)), flags(), flags(), arr((t_len, b_len)),
            arr((b_len,)), draw(st.floats(0.0, 1.0)), draw(st.floats(0.0, 1.0)))


@given(_gae_case())
def test_gae_matches_the_python_loop(case):
    r, v, term, trunc, tv, last, gamma, lam = case
    adv, ret = ppo.gae(r, v, term, trunc, tv, last, gamma, lam)
    want_adv, want_ret = _gae_loop(r, v, term, trunc, tv, last, gamma, lam)
    np.testing.assert_allclose(adv, want_adv, rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(ret, want_ret, rtol=1e-4, atol=1e-3)


def test_gae_names_a_mismatching_argument():
    z = jnp.zeros((3, 2))
    with pytest.raises(ValueError, match="'last_value' has shape \\(3,\\); expected \\(2,\\)"):
        ppo.gae(z, z, z, z, z, jnp.zeros(3))


# --------------------------------------------------------------------------------------------
# Surrogate, value loss, learning-rate rule
# --------------------------------------------------------------------------------------------

adv_arrays = hnp.arrays(np.float32, st.integers(1, 16), elements=st.floats(-10, 10, width=32))


@given(adv_arrays, st.floats(-3, 3))
def test_surrogate_at_ratio_one_is_minus_the_mean_advantage(adv, log_prob):
    lp = jnp.full(adv.shape, log_prob, jnp.float32)
    loss, clip_fraction = ppo.surrogate_loss(lp, lp, adv, 0.2)
    np.testing.assert_allclose(loss, -np.mean(adv), rtol=1e-5, atol=1e-5)
    assert float(clip_fraction) == 0.0


@given(adv_arrays, st.floats(-1.0, 1.0))
def test_surrogate_is_a_pessimistic_bound_clipped_at_one_plus_minus_eps(adv, log_ratio):
    eps = 0.2
    old = jnp.zeros(adv.shape)
    new = jnp.full(adv.shape, log_ratio, jnp.float32)
    ratio = float(np.exp(np.float32(log_ratio)))
    loss, clip_fraction = ppo.surrogate_loss(new, old, adv, eps)
    # Never better than the unclipped objective, never better than the clipped one.
    assert float(loss) >= -np.mean(adv * ratio) - 1e-4
    assert float(loss) >= -np.mean(adv * np.clip(ratio, 1 - eps, 1 + eps)) - 1e-4
    # Per sample the objective never exceeds (1 + eps) A for A > 0, nor (1 - eps) A for A < 0.
    bound = np.where(adv > 0, (1 + eps) * adv, (1 - eps) * adv)
    assert float(loss) >= -np.mean(bound) - 1e-4
    assert float(clip_fraction) == float(abs(ratio - 1) > eps)


def test_surrogate_gradient_vanishes_beyond_the_clip():
    eps = 0.2
    grad = jax.grad(lambda lp, a: ppo.surrogate_loss(lp, jnp.zeros(1), a, eps)[0])
    # A > 0 and ratio = e^0.5 > 1.2: clipped, no gradient; ratio = e^0.1 < 1.2: gradient -A r.
    assert float(grad(jnp.array([0.5]), jnp.array([1.0]))[0]) == 0.0
    np.testing.assert_allclose(grad(jnp.array([0.1]), jnp.array([1.0])), [-np.exp(0.1)],
                               rtol=1e-6)
    # A < 0 and ratio = e^-0.5 < 0.8: clipped; A < 0 and ratio > 1 is never clipped.
    assert float(grad(jnp.array([-0.5]), jnp.array([-1.0]))[0]) == 0.0
    np.testing.assert_allclose(grad(jnp.array([0.5]), jnp.array([-1.0])), [np.exp(0.5)],
                               rtol=1e-6)


def test_value_loss_clips_the_value_change():
    # V_old = 0, target R = 1, clip 0.2. V = 0.5 moved past the clip towards R: the clipped
    # prediction 0.2 is worse, (0.2 - 1)^2 = 0.64 > (0.5 - 1)^2 = 0.25, so the loss is 0.64 with
    # zero gradient. V = 0.1 (inside the clip): loss (0.1 - 1)^2 = 0.81, gradient 2 (0.1 - 1).
    f = lambda v: ppo.value_loss(v, jnp.zeros(1), jnp.ones(1), 0.2)
    np.testing.assert_allclose(f(jnp.array([0.5])), 0.64, rtol=1e-6)
    assert float(jax.grad(f)(jnp.array([0.5]))[0]) == 0.0
    np.testing.assert_allclose(f(jnp.array([0.1])), 0.81, rtol=1e-6)
    np.testing.assert_allclose(jax.grad(f)(jnp.array([0.1])), [-1.8], rtol=1e-6)
    unclipped = ppo.value_loss(jnp.array([0.5]), jnp.zeros(1), jnp.ones(1), 0.2, clipped=False)
    np.testing.assert_allclose(unclipped, 0.25, rtol=1e-6)


@pytest.mark.parametrize(
    "lr, kl, want",
    [
        (1e-3, 0.021, 1e-3 / 1.5),  # kl > 2 * 0.01: divide
        (1e-3, 0.020, 1e-3),  # kl == 2 * desired: strict, unchanged
        (1e-3, 0.010, 1e-3),  # in band: unchanged
        (1e-3, 0.005, 1e-3),  # kl == desired / 2: strict, unchanged
        (1e-3, 0.004, 1.5e-3),  # 0 < kl < desired / 2: multiply
        (1e-3, 0.0, 1e-3),  # kl == 0 (first minibatch): unchanged
        (1.2e-5, 0.5, 1e-5),  # floor 1e-5
        (1e-5, 0.5, 1e-5),
        (9e-3, 1e-4, 1e-2),  # ceiling 1e-2
        (1e-2, 1e-4, 1e-2),
    ],
)
def test_learning_rate_rule_steps_exactly_as_rsl_rl(lr, kl, want):
    got = ppo.adaptive_learning_rate(jnp.float32(lr), jnp.float32(kl), 0.01)
    np.testing.assert_allclose(got, want, rtol=1e-6)


def test_one_route_to_the_stage_two_entropy_coefficient():
    # law: stage 2 is config.ppo with entropy_coef = TrainConfig.stage2_entropy_coef (the field
    # the command line sets), everything else equal; no second table or constructor says it.
    cfg = config.TrainConfig(stage2_entropy_coef=0.001, ppo=ppo.PPOConfig(gamma=0.9))
    assert ppo.PPOConfig().entropy_coef == 0.005
    assert config.TrainConfig().stage2_entropy_coef == 0.002
    assert learner.make_stage_ppo(cfg, 1).config == cfg.ppo
    assert learner.make_stage_ppo(cfg, 2).config == dataclasses.replace(cfg.ppo, entropy_coef=0.001)
    assert not hasattr(ppo.PPOConfig, "for_stage")
    assert not hasattr(config, "ENTROPY_COEF_BY_STAGE")
    assert not hasattr(ppo, "ENTROPY_COEF_BY_STAGE")
    with pytest.raises(ValueError, match="'stage' must be 1 or 2; got 3"):
        learner.make_stage_ppo(cfg, 3)


# --------------------------------------------------------------------------------------------
# Running normalisation
# --------------------------------------------------------------------------------------------


@given(
    hnp.arrays(np.float32, st.tuples(st.integers(1, 40), st.just(3)),
               elements=st.floats(-100, 100, width=32)),
    st.lists(st.integers(1, 39), max_size=4),
)
def test_normalizer_merge_equals_statistics_of_all_samples(x, cuts):
    cuts = sorted({c for c in cuts if c < len(x)})
    stats = normalization.init(x[0])
    for chunk in np.split(x, cuts):
        stats = normalization.update(stats, chunk[None])  # any leading axes
    assert float(stats.count) == len(x)
    np.testing.assert_allclose(stats.mean, x.astype(np.float64).mean(0), rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(stats.var, x.astype(np.float64).var(0), rtol=1e-3, atol=1e-2)


def test_normalizer_is_identity_before_data_and_standardises_after():
    stats = normalization.init((np.zeros(2), np.zeros(0)))
    x = (np.array([[3.0, -1.0]]), np.zeros((1, 0)))
    np.testing.assert_allclose(normalization.normalize(stats, x)[0], x[0] / np.sqrt(1 + 1e-4),
                               rtol=1e-6)
    rng = np.random.default_rng(0)
    data = rng.normal(5.0, 3.0, size=(8, 1000, 2)).astype(np.float32)
    stats = normalization.update(stats, (data, np.zeros((8, 1000, 0), np.float32)))
    z = normalization.normalize(stats, (data, np.zeros((8, 1000, 0))))[0]
    np.testing.assert_allclose(z.reshape(-1, 2).mean(0), 0.0, atol=1e-3)
    np.testing.assert_allclose(z.reshape(-1, 2).std(0), 1.0, atol=1e-3)


@given(st.integers(1, 50), st.integers(1, 50), st.integers(1, 30), st.floats(-50, 50))
def test_forgotten_statistics_weigh_a_new_batch_as_keep_samples_would(old, keep, n, shift):
    # The law: forget keeps mean and variance, caps the count at keep, and the next batch of n
    # then weighs n / (min(old, keep) + n): as merging it into min(old, keep) samples would.
    rng = np.random.default_rng(old * 100 + keep)
    x_old = np.full((old, 2), 1.0, np.float32)  # constant: variance 0 (stage 1's friction)
    x_old[:, 1] = rng.normal(size=old)
    x_new = (rng.normal(size=(n, 2)) + shift).astype(np.float32)
    stats = normalization.update(normalization.init(x_old[0]), x_old)
    kept = normalization.forget(stats, keep)
    assert float(kept.count) == min(old, keep)
    np.testing.assert_array_equal(kept.mean, stats.mean)
    np.testing.assert_array_equal(kept.var, stats.var)
    after = normalization.update(kept, x_new)
    m = min(old, keep)
    w = n / (m + n)
    mean = (1 - w) * x_old.mean(0) + w * x_new.mean(0)
    np.testing.assert_allclose(after.mean, mean, rtol=1e-4, atol=1e-4)
    assert float(after.count) == m + n


@pytest.mark.parametrize("keep", [0, -3, float("nan"), "10", True])
def test_forget_names_a_keep_that_is_not_a_positive_count(keep):
    with pytest.raises(ValueError, match="forget: argument 'keep'"):
        normalization.forget(normalization.init(np.zeros(2)), keep)


# --------------------------------------------------------------------------------------------
# The update
# --------------------------------------------------------------------------------------------


def _tiny(obs_dim=6, action_dim=2, **ppo_overrides):
    net = networks.make_actor_critic(networks.NetworkConfig(
        encoder="proprio", action_dim=action_dim, policy_hidden=(32, 32), critic_hidden=(32, 32)))
    return ppo.make_ppo(net, ppo.PPOConfig(**ppo_overrides))


def _obs(proprio, privileged_dim=0):
    empty = np.zeros(proprio.shape[:-1] + (0,), np.float32)
    priv = np.zeros(proprio.shape[:-1] + (privileged_dim,), np.float32)
    return Observation(proprio, empty, empty, priv)


def _random_rollout(algo, state, t_len=8, b_len=4, seed=0):
    rng = np.random.default_rng(seed)
    obs = _obs(rng.normal(2.0, 3.0, size=(t_len, b_len, 6)).astype(np.float32))
    out = algo.act(state, obs, jax.random.key(seed))
    f = lambda: rng.normal(size=(t_len, b_len)).astype(np.float32)
    flag = lambda p: rng.uniform(size=(t_len, b_len)) < p
    return ppo.rollout_from_outputs(obs, out, f(), flag(0.1), flag(0.1), f(),
                                    rng.normal(size=(b_len,)).astype(np.float32))


@pytest.mark.slow
def test_update_is_jittable_and_does_not_recompile():
    algo = _tiny()
    state = algo.init(jax.random.key(0), _obs(np.zeros((4, 6), np.float32)))
    traces = []

    def update(state, rollout, key):
        traces.append(1)
        return algo.update(state, rollout, key)

    update = jax.jit(update)
    new, metrics = update(state, _random_rollout(algo, state, seed=1), jax.random.key(1))
    new, metrics = update(new, _random_rollout(algo, new, seed=2), jax.random.key(2))
    assert len(traces) == 1
    assert int(new.step) == 2
    assert float(new.normalizer.count) == 2 * 8 * 4
    assert all(np.isfinite(np.asarray(m)) for m in metrics)
    assert set(metrics._fields) >= {"policy_loss", "value_loss", "entropy", "kl", "learning_rate",
                                    "clip_fraction", "explained_variance"}
    moved = jax.tree.map(lambda a, b: float(jnp.max(jnp.abs(a - b))), new.params, state.params)
    assert max(jax.tree.leaves(moved)) > 0


def test_first_minibatch_sees_ratio_one_and_zero_kl():
    # With one epoch of one minibatch, the loss is evaluated at the behaviour parameters: the KL is
    # exactly 0 (lr unchanged by the rule), nothing is clipped, and the surrogate is -mean(A) = 0
    # after batch advantage normalisation.
    algo = _tiny(num_epochs=1, num_minibatches=1, learning_rate=3e-4)
    state = algo.init(jax.random.key(0), _obs(np.zeros((4, 6), np.float32)))
    # Give the normaliser statistics first, so that act and update must agree on them.
    state, _ = jax.jit(algo.update)(state, _random_rollout(algo, state, seed=3), jax.random.key(0))
    lr = float(state.learning_rate)
    _, m = jax.jit(algo.update)(state, _random_rollout(algo, state, seed=4), jax.random.key(1))
    assert float(m.kl) < 1e-6
    assert float(m.clip_fraction) == 0.0
    np.testing.assert_allclose(m.policy_loss, 0.0, atol=1e-5)
    np.testing.assert_allclose(m.learning_rate, lr, rtol=1e-6)



def test_the_update_minimises_ppo_loss_of_the_rollouts_batch():
    # law: the update's loss is ppo.ppo_loss itself, on the Batch of the rollout: the normalised
    # observations, the behaviour policy as collected and the GAE targets (advantages normalised
    # over the batch). With one epoch of one minibatch the update's only loss is at the
    # behaviour parameters; its samples are permuted, which a mean does not see beyond round-off.
    algo = _tiny(num_epochs=1, num_minibatches=1)
    state = algo.init(jax.random.key(0), _obs(np.zeros((4, 6), np.float32)))
    state, _ = jax.jit(algo.update)(state, _random_rollout(algo, state, seed=3), jax.random.key(0))
    rollout = _random_rollout(algo, state, seed=5)
    _, m = jax.jit(algo.update)(state, rollout, jax.random.key(1))
    r = rollout
    adv, ret = ppo.gae(r.reward, r.policy.value, r.termination, r.truncation, r.truncation_value,
                       r.last_value, algo.config.gamma, algo.config.gae_lambda)
    adv = (adv - jnp.mean(adv)) / (jnp.std(adv) + 1e-8)
    batch = ppo.Batch(algo.normalize(state, r.obs), r.policy, adv, ret)
    net = networks.make_actor_critic(networks.NetworkConfig(
        encoder="proprio", action_dim=2, policy_hidden=(32, 32), critic_hidden=(32, 32)))
    loss, aux = ppo.ppo_loss(net.apply, state.params, batch, algo.config)
    np.testing.assert_allclose([m.total_loss, m.policy_loss, m.value_loss, m.entropy],
                               [loss, aux.policy_loss, aux.value_loss, aux.entropy],
                               rtol=1e-5, atol=1e-6)
    assert abs(float(loss)) > 1e-3  # a real loss, not two zeros


def test_update_names_the_rollout_field_of_a_wrong_shape():
    algo = _tiny()
    state = algo.init(jax.random.key(0), _obs(np.zeros((4, 6), np.float32)))
    rollout = _random_rollout(algo, state)
    bad = rollout._replace(policy=rollout.policy._replace(value=rollout.policy.value[:, :2]))
    with pytest.raises(ValueError, match=r"'rollout.policy.value' has shape \(8, 2\); "
                                         r"expected \(8, 4\)"):
        algo.update(state, bad, jax.random.key(0))
    with pytest.raises(TypeError, match="'rollout.policy' must be a PolicyOutput; got tuple"):
        algo.update(state, rollout._replace(policy=tuple(rollout.policy)), jax.random.key(0))

class _ShiftNet(NamedTuple):
    """A network-agnostic stand-in: mean = w (2 parameters), log std 0, value 0."""

    def init(self, key, obs):
        return {"w": jnp.zeros(2)}

    def apply(self, params, obs):
        batch = obs.proprio.shape[:-1]
        mean = jnp.broadcast_to(params["w"], (*batch, 2))
        return mean, jnp.zeros((*batch, 2)), jnp.zeros(batch)


@pytest.mark.parametrize("offset, factor", [(0.05, 1.5), (0.2, 1 / 1.5)])
def test_update_steps_the_learning_rate_once_per_minibatch(offset, factor):
    # The behaviour mean is shifted by `offset` in both action dimensions from the network's, so
    # every minibatch sees KL = 0.5 * 2 * offset^2: 0.0025 < desired / 2 (multiply by 1.5) or
    # 0.04 > 2 * desired (divide by 1.5). Adam moves w by about lr per step, far too little to
    # leave either band. 2 epochs x 2 minibatches = 4 steps: lr = 1e-4 * factor^4.
    algo = ppo.make_ppo(_ShiftNet(), ppo.PPOConfig(num_epochs=2, num_minibatches=2,
                                                   learning_rate=1e-4))
    state = algo.init(jax.random.key(0), _obs(np.zeros((4, 6), np.float32)))
    rollout = _random_rollout(algo, state)
    behaviour = rollout.policy._replace(action_mean=rollout.policy.action_mean + offset)
    rollout = rollout._replace(policy=behaviour)
    new, m = jax.jit(algo.update)(state, rollout, jax.random.key(1))
    np.testing.assert_allclose(new.learning_rate, 1e-4 * factor**4, rtol=1e-5)
    np.testing.assert_allclose(m.kl, offset**2, rtol=0.05)


@pytest.mark.slow
@pytest.mark.parametrize("chunks", [2, 4])
@pytest.mark.parametrize("advantage_normalization", ["batch", "minibatch"])
def test_gradient_of_a_mean_is_the_mean_of_its_slices_gradients(chunks, advantage_normalization):
    # Splitting each minibatch into `chunks` slices only bounds the backward pass's memory: the
    # update (parameters, Adam moments, learning rate, every metric) is the unsplit one up to
    # float rounding, also where advantages are normalised per minibatch (over the whole
    # minibatch, not per slice).
    kw = dict(num_epochs=2, num_minibatches=2, advantage_normalization=advantage_normalization)
    whole, split = _tiny(**kw), _tiny(grad_chunks=chunks, **kw)
    state = whole.init(jax.random.key(0), _obs(np.zeros((4, 6), np.float32)))
    rollout = _random_rollout(whole, state, t_len=8, b_len=8, seed=5)
    want, want_m = jax.jit(whole.update)(state, rollout, jax.random.key(2))
    got, got_m = jax.jit(split.update)(state, rollout, jax.random.key(2))
    jax.tree.map(lambda a, b: np.testing.assert_allclose(a, b, rtol=2e-4, atol=1e-6), got, want)
    for name, a, b in zip(want_m._fields, got_m, want_m, strict=True):
        np.testing.assert_allclose(a, b, rtol=2e-4, atol=1e-6, err_msg=name)
    moved = jax.tree.map(lambda a, b: float(jnp.max(jnp.abs(a - b))), got.params, state.params)
    assert max(jax.tree.leaves(moved)) > 1e-5  # the comparison is of a real step


def test_fixed_schedule_keeps_the_learning_rate():
    algo = _tiny(schedule="fixed", learning_rate=3e-4)
    state = algo.init(jax.random.key(0), _obs(np.zeros((4, 6), np.float32)))
    new, m = jax.jit(algo.update)(state, _random_rollout(algo, state), jax.random.key(0))
    np.testing.assert_allclose(new.learning_rate, 3e-4, rtol=1e-6)


def test_update_rejects_a_batch_the_minibatches_do_not_divide():
    algo = _tiny(num_minibatches=3)
    state = algo.init(jax.random.key(0), _obs(np.zeros((4, 6), np.float32)))
    with pytest.raises(ValueError, match="not divisible by config.num_minibatches x "
                                         "config.grad_chunks = 3 x 1"):
        algo.update(state, _random_rollout(algo, state, t_len=8, b_len=4), jax.random.key(0))
    algo = _tiny(num_minibatches=4, grad_chunks=3)
    with pytest.raises(ValueError, match="= 4 x 3"):
        algo.update(state, _random_rollout(algo, state, t_len=8, b_len=4), jax.random.key(0))
    with pytest.raises(ValueError, match="'config.grad_chunks'"):
        _tiny(grad_chunks=0)
    with pytest.raises(ValueError, match="'config.schedule'"):
        _tiny(schedule="linear")


# --------------------------------------------------------------------------------------------
# PPO solves a 2-D point mass reaching a goal (pure JAX, vectorised, auto-reset).
# --------------------------------------------------------------------------------------------

EPISODE_STEPS = 50


class PointMass(NamedTuple):
    pos: jnp.ndarray  # (B, 2) m
    vel: jnp.ndarray  # (B, 2) m/s
    goal: jnp.ndarray  # (B, 2) m
    t: jnp.ndarray  # (B,) steps since reset


def pm_reset(key, n):
    k1, k2 = jax.random.split(key)
    u = lambda k: jax.random.uniform(k, (n, 2), minval=-1.0, maxval=1.0)
    return PointMass(u(k1), jnp.zeros((n, 2)), u(k2), jnp.zeros((n,), jnp.int32))


def pm_obs(s):
    """Proprio (6): position, velocity, goal offset; the maps and privileged part are empty."""
    return _obs(jnp.concatenate([s.pos, s.vel, s.goal - s.pos], axis=-1))


def pm_step(s, action):
    """Force-like action in [-1, 1]^2 (clipped), velocity with a lag, 0.1 s steps.

    Score ``exp(-distance)`` in (0, 1] per step (reward = 0.1 * score, legged_gym-like scale);
    leaving the [-2, 2]^2 arena terminates; 50 steps truncate.
    """
    a = jnp.clip(action, -1.0, 1.0)
    vel = 0.75 * s.vel + 0.5 * a
    pos = s.pos + 0.1 * vel
    score = jnp.exp(-jnp.linalg.norm(s.goal - pos, axis=-1))
    termination = jnp.any(jnp.abs(pos) > 2.0, axis=-1)
    t = s.t + 1
    return PointMass(pos, vel, s.goal, t), score, termination, t >= EPISODE_STEPS


def pm_score(policy, key, n=512):
    """Mean per-step score of ``policy(obs) -> action`` over ``n`` fresh episodes."""

    def body(s, _):
        s, score, _, _ = pm_step(s, policy(pm_obs(s)))
        return s, score

    return jnp.mean(jax.lax.scan(body, pm_reset(key, n), None, EPISODE_STEPS)[1])


@pytest.mark.slow
def test_ppo_solves_point_mass_reaching():
    num_envs, steps, iterations = 128, 32, 40
    algo = _tiny()  # the paper's PPOConfig: lr 1e-4 (adaptive), 5 x 4 minibatches, clip 0.2
    key = jax.random.key(0)
    k_init, k_env, key = jax.random.split(key, 3)
    env = pm_reset(k_env, num_envs)
    state = algo.init(k_init, pm_obs(env))

    @jax.jit
    def iteration(state, env, key):
        def step(env, key):
            k_act, k_reset = jax.random.split(key)
            obs = pm_obs(env)
            out = algo.act(state, obs, k_act)
            env, score, term, trunc = pm_step(env, out.action)
            final_value = algo.value(state, pm_obs(env))  # pre-reset: the time-out bootstrap
            fresh = pm_reset(k_reset, num_envs)
            done = term | trunc
            env = jax.tree.map(lambda f, e: jnp.where(done[:, None] if e.ndim > 1 else done, f, e),
                               fresh, env)
            return env, (obs, out, 0.1 * score, term, trunc, final_value)

        k_roll, k_update = jax.random.split(key)
        env, (obs, out, r, term, trunc, tv) = jax.lax.scan(step, env,
                                                           jax.random.split(k_roll, steps))
        last_value = algo.value(state, pm_obs(env))
        rollout = ppo.rollout_from_outputs(obs, out, r, term, trunc, tv, last_value)
        state, metrics = algo.update(state, rollout, k_update)
        return state, env, metrics

    score = jax.jit(lambda st, k: pm_score(lambda o: algo.mode(st, o), k))
    eval_key = jax.random.key(123)
    random_score = float(pm_score(
        lambda o: jax.random.normal(jax.random.key(7), o.proprio.shape[:-1] + (2,)), eval_key))
    initial_score = float(score(state, eval_key))
    for _ in range(iterations):
        key, k = jax.random.split(key)
        state, env, metrics = iteration(state, env, k)
    final_score = float(score(state, eval_key))
    print(f"\npoint mass score: random {random_score:.3f}, initial mean action "
          f"{initial_score:.3f}, trained {final_score:.3f} (a hand-tuned PD controller: 0.93); "
          f"explained variance {float(metrics.explained_variance):.2f}, "
          f"lr {float(metrics.learning_rate):.1e}")
    assert random_score < 0.3 and initial_score < 0.5
    assert final_score > 0.8
    assert float(metrics.explained_variance) > 0.3


def test_ppo_loss_is_the_surrogate_plus_the_value_loss_minus_the_entropy_bonus():
    # law: ppo_loss is rsl_rl's sum of its named terms, each computed by the module's own
    # functions on the network's outputs, and its KL is the behaviour-to-current Gaussian KL.
    rng = np.random.default_rng(3)
    n, a = 64, 3
    f = lambda *shape: jnp.asarray(rng.normal(size=shape), jnp.float32)
    mean, log_std, value = f(n, a), 0.1 * f(n, a), f(n)
    apply = lambda params, obs: (mean * params, log_std, value * params)
    behaviour = ppo.PolicyOutput(f(n, a), f(n), f(n, a), 0.1 * f(n, a), f(n))
    batch = ppo.Batch(None, behaviour, f(n), f(n))
    old = batch.policy
    cfg = ppo.PPOConfig(entropy_coef=0.01, value_coef=0.5)
    loss, aux = ppo.ppo_loss(apply, 1.0, batch, cfg)
    logp = networks.gaussian_log_prob(mean, log_std, old.action)
    pg, clip = ppo.surrogate_loss(logp, old.log_prob, batch.advantage, cfg.clip_param)
    vl = ppo.value_loss(value, old.value, batch.returns, cfg.clip_param)
    ent = jnp.mean(networks.gaussian_entropy(log_std))
    np.testing.assert_allclose(loss, pg + 0.5 * vl - 0.01 * ent, rtol=1e-6)
    np.testing.assert_allclose([aux.policy_loss, aux.value_loss, aux.entropy, aux.clip_fraction],
                               [pg, vl, ent, clip], rtol=1e-6)
    kl = networks.gaussian_kl(old.action_mean, old.action_log_std, mean, log_std)
    np.testing.assert_allclose(aux.kl, jnp.mean(kl), rtol=1e-6)
    # the gradient flows through the surrogate and value terms only (the KL is a measurement)
    g = jax.grad(lambda p: ppo.ppo_loss(apply, p, batch, cfg)[0])(1.0)
    g_ref = jax.grad(lambda p: ppo.surrogate_loss(networks.gaussian_log_prob(
        mean * p, log_std, old.action), old.log_prob, batch.advantage)[0]
        + 0.5 * ppo.value_loss(value * p, old.value, batch.returns))(1.0)
    np.testing.assert_allclose(g, g_ref, rtol=1e-5)
