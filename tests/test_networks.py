"""Laws of the encoders and the Gaussian actor-critic in ``jaxloco.networks``."""

import functools
import math
import re
from typing import get_args

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from jaxloco import networks
from jaxloco.networks import NetworkConfig, make_actor_critic, param_count
from jaxloco.observation import Observation

PRIVILEGED_DIM = 5
PAPER_ENCODERS = ("footmap_attention", "attention", "cnn", "mlp", "transformer")


def _obs(batch, seed=0, privileged_dim=PRIVILEGED_DIM):
    """A random Observation; numpy draws it (eager jax.random compiles a kernel per shape)."""
    rng = np.random.default_rng(seed)
    scan = 0.3 * rng.normal(size=(*batch, 17, 11, 3)) - np.array([0.0, 0.0, 0.3])
    obs = Observation(
        proprio=rng.normal(size=(*batch, 48)),
        scan_xyz=scan,
        footmap=10.0 * rng.uniform(size=(*batch, 17, 11, 4)),
        privileged=rng.normal(size=(*batch, privileged_dim)),
    )
    return jax.tree.map(lambda x: x.astype(np.float32), obs)


@functools.cache
def _built(encoder, **overrides):
    """``(net, params, jitted apply)``, built once per module run (compiles are the cost here)."""
    net = make_actor_critic(NetworkConfig(encoder=encoder, **overrides))
    params = jax.jit(net.init)(jax.random.key(0), _obs((1,)))
    return net, params, jax.jit(net.apply)


@pytest.mark.slow
@pytest.mark.parametrize("encoder", networks.ENCODERS)
def test_output_shapes_for_any_batch_axes(encoder):
    net, params, apply = _built(encoder)
    for batch in [(), (2, 3)]:
        mean, log_std, value = apply(params, _obs(batch))
        assert mean.shape == (*batch, 12)
        assert log_std.shape == (*batch, 12)
        assert value.shape == batch
        for x in (mean, log_std, value):
            assert np.all(np.isfinite(x))
    # Batch axes are only flattened: a batch gives what each of its samples gives alone.
    obs = _obs((2, 3))
    mean, _, value = apply(params, obs)
    for i, j in ((0, 0), (1, 2)):
        m_ij, _, v_ij = apply(params, jax.tree.map(lambda x, i=i, j=j: x[i, j], obs))
        np.testing.assert_allclose(m_ij, mean[i, j], rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(v_ij, value[i, j], rtol=1e-4, atol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("encoder", networks.ENCODERS)
def test_initial_policy_is_unit_gaussian_around_a_small_mean(encoder):
    _, params, apply = _built(encoder)
    mean, log_std, _ = apply(params, _obs((2, 3), seed=4))
    np.testing.assert_allclose(log_std, 0.0)  # init std 1.0
    assert float(jnp.max(jnp.abs(mean))) < 0.5  # policy head scaled by 0.01


@pytest.mark.slow
@pytest.mark.parametrize("encoder", ["footmap_attention", "cnn", "transformer"])
def test_convolution_implementations_agree(encoder):
    # im2col (the CPU default), the banded form and XLA's convolution share parameters and give
    # the same result; the three encoders cover 5x5 stride 1, 5x5 stride 2 and 3x3 stride 2.
    obs = _obs((2, 3))
    _, params, apply_xla = _built(encoder, conv_impl="xla")
    for impl in ("im2col", "banded"):
        _, _, apply = _built(encoder, conv_impl=impl)
        for a, b in zip(apply(params, obs), apply_xla(params, obs), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5, err_msg=impl)


@pytest.mark.slow
@given(h=st.integers(1, 9), w=st.integers(1, 9), cin=st.integers(1, 3), cout=st.integers(1, 4),
       k=st.sampled_from([1, 3, 5]), stride=st.integers(1, 3), seed=st.integers(0, 2**16))
def test_banded_convolution_is_xlas_convolution(h, w, cin, cout, k, stride, seed):
    # law: the banded form (one product per output row with a block-banded matrix of the kernel)
    # is the SAME convolution: value and gradients equal lax.conv's to float rounding, for any
    # grid, channels, kernel size and stride (including kernels wider than the grid).
    x = jnp.asarray(np.random.default_rng(seed).normal(size=(2, h, w, cin)), jnp.float32)
    convs = {impl: networks._Conv(cout, (k, k), stride, impl=impl) for impl in ("xla", "banded")}
    params = convs["xla"].init(jax.random.key(seed), x)

    def value_and_grads(impl):  # one compiled program per form (eager would compile each op)
        f = lambda p, x: jnp.sum(jnp.sin(convs[impl].apply(p, x)))
        return jax.jit(lambda p, x: (convs[impl].apply(p, x), jax.grad(f, (0, 1))(p, x)))(
            params, x)

    (y_ref, g_ref), (y, g) = value_and_grads("xla"), value_and_grads("banded")
    assert y.shape == y_ref.shape
    np.testing.assert_allclose(y, y_ref, rtol=1e-5, atol=1e-5)
    for a, b in zip(jax.tree.leaves(g), jax.tree.leaves(g_ref), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-4)


def test_foot_map_moves_only_the_footmap_encoder():
    obs = _obs((2, 3))
    moved = obs._replace(footmap=np.roll(obs.footmap, 3, axis=-2) * 0.5)
    changes = {}
    for name in ("footmap_attention", "attention"):
        _, params, apply = _built(name)
        m0, _, v0 = apply(params, obs)
        m1, _, v1 = apply(params, moved)
        changes[name] = (float(jnp.max(jnp.abs(m1 - m0))), float(jnp.max(jnp.abs(v1 - v0))))
    assert changes["footmap_attention"][0] > 1e-6 and changes["footmap_attention"][1] > 1e-6
    assert changes["attention"] == (0.0, 0.0)


@pytest.mark.parametrize("encoder", ["footmap_attention", "mlp"])
def test_privileged_input_changes_only_the_value(encoder):
    obs = _obs((2, 3))
    _, params, apply = _built(encoder)
    m0, s0, v0 = apply(params, obs)
    m1, s1, v1 = apply(params, obs._replace(privileged=obs.privileged + 1.0))
    np.testing.assert_array_equal(m0, m1)
    np.testing.assert_array_equal(s0, s1)
    assert float(jnp.max(jnp.abs(v1 - v0))) > 1e-6


def test_critic_without_privileged_ignores_it():
    _, params, apply = _built("mlp", critic_privileged=False)
    obs = _obs((2, 3))
    _, _, v0 = apply(params, obs)
    _, _, v1 = apply(params, obs._replace(privileged=obs.privileged + 1.0))
    np.testing.assert_array_equal(v0, v1)


def _split_counts(params):
    p = params["params"]
    parts = {k: param_count(p.get(k, {})) for k in ("actor_encoder", "critic_encoder", "policy",
                                                   "value", "log_std")}
    parts["total"] = param_count(params)
    return parts


def test_parameter_counts_are_in_a_sane_range(capsys):
    rows = {name: _split_counts(_built(name)[1]) for name in networks.ENCODERS}
    with capsys.disabled():
        print(f"\nparameters (privileged dim {PRIVILEGED_DIM}):")
        for name, c in rows.items():
            print(f"  {name:18s} " + " ".join(f"{k}={v}" for k, v in c.items()))
    # The paper's encoder: CNN 1*25*16+16 + 16*25*57+57, query 48*64+64, MHA 4 * (64*64+64).
    assert rows["footmap_attention"]["actor_encoder"] == 416 + 22857 + 3136 + 16640
    # AME: the CNN's last layer is 61 wide instead of 57: 4 more filters of 16*25 + 1.
    ours = rows["footmap_attention"]
    assert rows["attention"]["actor_encoder"] == ours["actor_encoder"] + 4 * 401
    # Policy MLP [112 -> 512 -> 256 -> 128 -> 12].
    assert rows["footmap_attention"]["policy"] == 112 * 512 + 512 + 131328 + 32896 + 128 * 12 + 12
    assert rows["mlp"]["actor_encoder"] == 0
    assert rows["mlp"]["policy"] == 235 * 512 + 512 + 131328 + 32896 + 1548
    for name in PAPER_ENCODERS:
        assert 3e5 < rows[name]["total"] < 1.5e6, name
        assert rows[name]["log_std"] == 12
    shared = make_actor_critic(NetworkConfig(share_encoder=True))
    n_shared = param_count(jax.eval_shape(shared.init, jax.random.key(0), _obs((1,))))
    assert n_shared == ours["total"] - ours["actor_encoder"]


def test_second_call_does_not_recompile():
    net, params, _ = _built("footmap_attention")
    traces = []

    def f(params, obs, key):
        traces.append(1)
        return net.sample_action(params, obs, key)

    g = jax.jit(f)
    jax.block_until_ready(g(params, _obs((2, 3), seed=1), jax.random.key(0)))
    jax.block_until_ready(g(params, _obs((2, 3), seed=2), jax.random.key(1)))
    assert len(traces) == 1


def test_log_prob_entropy_and_samples_agree_with_the_gaussian():
    net, params, _ = _built("mlp")
    obs = _obs((4096,))
    action, log_prob = jax.jit(net.sample_action)(params, obs, jax.random.key(1))
    np.testing.assert_allclose(jax.jit(net.log_prob)(params, obs, action), log_prob, rtol=1e-5,
                               atol=1e-5)
    resid = action - jax.jit(net.mode)(params, obs)
    np.testing.assert_allclose(jnp.std(resid, axis=0), 1.0, atol=0.05)  # init std 1.0
    want = 12 * (0.5 + 0.5 * math.log(2 * math.pi))
    np.testing.assert_allclose(jax.jit(net.entropy)(params, obs), want, rtol=1e-6)


def test_unknown_encoder_names_the_argument():
    with pytest.raises(ValueError, match="'config.encoder' is 'resnet'.*footmap_attention"):
        make_actor_critic(NetworkConfig(encoder="resnet"))


def test_bad_shapes_name_the_argument():
    net, params, _ = _built("footmap_attention")
    obs = _obs((2,))
    bad = obs._replace(footmap=obs.footmap[..., :3])
    want = r"'obs.footmap' has shape \(2, 17, 11, 3\); expected \(\.\.\., 17, 11, 4\)"
    with pytest.raises(ValueError, match=want):
        net.apply(params, bad)
    with pytest.raises(ValueError, match="'obs.scan_xyz' has batch axes"):
        net.apply(params, obs._replace(scan_xyz=obs.scan_xyz[:1]))
    with pytest.raises(ValueError, match="'config.num_heads'"):
        make_actor_critic(NetworkConfig(num_heads=5))


def test_proprio_encoder_ignores_the_maps():
    net = make_actor_critic(NetworkConfig(encoder="proprio", action_dim=2, policy_hidden=(8,),
                                          critic_hidden=(8,)))
    z = np.zeros((3, 0), np.float32)
    obs = Observation(np.ones((3, 6), np.float32), z, z, z)
    params = jax.jit(net.init)(jax.random.key(0), obs)
    mean, log_std, value = jax.jit(net.apply)(params, obs)
    assert mean.shape == (3, 2) and log_std.shape == (3, 2) and value.shape == (3,)


def test_heights_are_legged_gyms_scan_observation():
    # Base 0.30 m above flat ground: z = -0.30, legged_gym clip(0.30 - 0.5 - 0, -1, 1) * 5 = -1.0.
    # A 0.6 m deep pit: z = -0.90 -> clip(0.90 - 0.5) * 5 = 2.0. A 0.2 m step up: z = -0.10 ->
    # clip(-0.4) * 5 = -2.0. A wall: z = +1.0 -> clip(-1.5) * 5 = -5.0.
    scan = np.zeros((4, 17, 11, 3), np.float32)
    scan[..., 2] = np.array([-0.30, -0.90, -0.10, 1.0])[:, None, None]
    h = networks.heights_from_scan(scan)
    want = np.broadcast_to(np.array([-1.0, 2.0, -2.0, -5.0])[:, None, None], h.shape)
    np.testing.assert_allclose(h, want, rtol=1e-5)


vecs = hnp.arrays(np.float32, (3, 4), elements=st.floats(-2, 2, width=32))


@given(vecs, vecs, vecs, vecs)
def test_gaussian_kl_is_nonnegative_and_zero_on_the_diagonal(m0, s0, m1, s1):
    kl = networks.gaussian_kl(m0, s0, m1, s1)
    assert bool(jnp.all(kl >= -1e-4))
    np.testing.assert_allclose(networks.gaussian_kl(m0, s0, m0, s0), 0.0, atol=1e-5)
    # Against the closed form of one dimension, summed.
    v0, v1 = np.exp(2 * s0.astype(np.float64)), np.exp(2 * s1.astype(np.float64))
    want = np.sum(0.5 * (np.log(v1 / v0) + (v0 + (m0 - m1) ** 2) / v1 - 1.0), axis=-1)
    np.testing.assert_allclose(kl, want, rtol=1e-3, atol=1e-3)


# -- the fast paths (issue 12): same parameters, same loss and gradients ----------------------


def _ppo_loss_and_grads(encoder, obs, **overrides):
    """A PPO-shaped scalar of the actor-critic (Gaussian log-likelihood of fixed actions times
    fixed advantages, plus a value regression) and its gradient, at the shared parameters."""
    net = make_actor_critic(NetworkConfig(encoder=encoder, **overrides))
    params = _built(encoder)[1]
    rng = np.random.default_rng(7)
    actions = jnp.asarray(rng.normal(size=(*obs.proprio.shape[:-1], 12)), jnp.float32)
    adv = jnp.asarray(rng.normal(size=obs.proprio.shape[:-1]), jnp.float32)
    ret = jnp.asarray(rng.normal(size=obs.proprio.shape[:-1]), jnp.float32)

    def loss(p):
        mean, log_std, value = net.apply(p, obs)
        logp = networks.gaussian_log_prob(mean, log_std, actions)
        return -jnp.mean(adv * logp) + jnp.mean(jnp.square(value - ret))

    return jax.jit(jax.value_and_grad(loss))(params)


def _rel(a, b) -> float:
    return float(jnp.linalg.norm(a - b) / jnp.maximum(jnp.linalg.norm(b), 1e-12))


@pytest.mark.slow
@pytest.mark.parametrize("encoder", ["footmap_attention", "attention"])
def test_folded_attention_has_flax_mhas_parameters_and_gradients(encoder):
    # law: the folded single-query attention is flax's MHA rewritten, on the same parameter
    # tree (initialised identically from the same key), to float32 rounding: relative error of
    # the loss and of every gradient leaf below 1e-5.
    obs = _obs((16,), seed=3)
    flax_net = make_actor_critic(NetworkConfig(encoder=encoder, attention_impl="flax"))
    flax_params = jax.jit(flax_net.init)(jax.random.key(0), _obs((1,)))
    folded_params = _built(encoder)[1]
    assert jax.tree.structure(flax_params) == jax.tree.structure(folded_params)
    for a, b in zip(jax.tree.leaves(flax_params), jax.tree.leaves(folded_params), strict=True):
        np.testing.assert_array_equal(a, b)
    ref_loss, ref_grads = _ppo_loss_and_grads(encoder, obs, attention_impl="flax")
    loss, grads = _ppo_loss_and_grads(encoder, obs)
    assert abs(float(loss - ref_loss)) <= 1e-5 * abs(float(ref_loss))
    for path, g, r in zip(jax.tree_util.tree_leaves_with_path(grads),
                          jax.tree.leaves(grads), jax.tree.leaves(ref_grads), strict=True):
        if "key" in jax.tree_util.keystr(path[0]) and "bias" in jax.tree_util.keystr(path[0]):
            # the key bias cancels in the softmax: zero gradient in both forms
            assert float(jnp.max(jnp.abs(g))) == 0.0 and float(jnp.max(jnp.abs(r))) < 1e-5
            continue
        assert _rel(g, r) < 1e-5, (jax.tree_util.keystr(path[0]), _rel(g, r))


@pytest.mark.slow
def test_banded_convolutions_give_the_losses_and_gradients_of_im2col():
    # law: the banded form computes the paper encoder's function with the same parameters: the
    # PPO loss and every gradient leaf within 1e-5 relative of the im2col form (float32).
    obs = _obs((16,), seed=9)
    ref_loss, ref_grads = _ppo_loss_and_grads("footmap_attention", obs, conv_impl="im2col")
    loss, grads = _ppo_loss_and_grads("footmap_attention", obs, conv_impl="banded")
    assert abs(float(loss - ref_loss)) <= 1e-5 * abs(float(ref_loss))
    for path, g, r in zip(jax.tree_util.tree_leaves_with_path(grads),
                          jax.tree.leaves(grads), jax.tree.leaves(ref_grads), strict=True):
        if float(jnp.max(jnp.abs(r))) < 1e-6:  # the key bias: no gradient in either form
            assert float(jnp.max(jnp.abs(g))) < 1e-6
            continue
        assert _rel(g, r) < 1e-5, (jax.tree_util.keystr(path[0]), _rel(g, r))


@pytest.mark.slow
@pytest.mark.parametrize("encoder", ["footmap_attention", "cnn", "transformer"])
def test_bfloat16_encoders_stay_within_bfloat16_rounding_of_float32(encoder):
    # bfloat16 has an 8-bit mantissa (relative rounding 2^-8 = 0.4 %): the loss within 1 %, the
    # whole gradient within 5 % of the float32 reference (norm-wise). Every heightmap encoder
    # honours the setting: its loss differs from float32's.
    obs = _obs((16,), seed=5)
    ref_loss, ref_grads = _ppo_loss_and_grads(encoder, obs)
    loss, grads = _ppo_loss_and_grads(encoder, obs, compute_dtype="bfloat16")
    assert float(loss) != float(ref_loss)  # the encoders really ran in bfloat16
    assert abs(float(loss - ref_loss)) <= 1e-2 * abs(float(ref_loss))
    flat = lambda t: jnp.concatenate([x.ravel() for x in jax.tree.leaves(t)])
    assert _rel(flat(grads), flat(ref_grads)) < 5e-2


def test_unknown_attention_impl_and_dtype_name_the_argument():
    with pytest.raises(ValueError, match="config.attention_impl"):
        make_actor_critic(NetworkConfig(attention_impl="fast"))
    with pytest.raises(ValueError, match="config.compute_dtype"):
        make_actor_critic(NetworkConfig(compute_dtype="float16"))


_PRECISION_NAMES = {"default": "DEFAULT", "tensorfloat32": "HIGH", "float32": "HIGHEST"}


def _op_precisions(net, params, obs) -> list[str]:
    """The lhs precision of every convolution and dot_general in ``net.apply``'s StableHLO."""
    text = jax.jit(net.apply).lower(params, obs).as_text()
    return re.findall(r"precision(?:_config)? = \[(?:#stablehlo<precision )?(\w+)", text)


def _outputs_loss_and_grads(obs, **overrides):
    """``((mean, log_std, value), loss, grads)`` of :func:`_ppo_loss_and_grads`'s loss of the
    footmap-attention actor-critic, at the shared parameters, in one compiled call."""
    net = make_actor_critic(NetworkConfig(**overrides))
    rng = np.random.default_rng(7)
    actions = jnp.asarray(rng.normal(size=(*obs.proprio.shape[:-1], 12)), jnp.float32)
    adv = jnp.asarray(rng.normal(size=obs.proprio.shape[:-1]), jnp.float32)

    def loss(p):
        mean, log_std, value = net.apply(p, obs)
        logp = networks.gaussian_log_prob(mean, log_std, actions)
        return -jnp.mean(adv * logp) + jnp.mean(jnp.square(value)), (mean, log_std, value)

    (value, outputs), grads = jax.jit(jax.value_and_grad(loss, has_aux=True))(
        _built("footmap_attention")[1])
    return outputs, value, grads


@pytest.mark.parametrize("encoder", ["footmap_attention", "attention", "cnn", "transformer"])
@pytest.mark.parametrize("precision", get_args(networks.MatmulPrecision))
def test_matmul_precision_keeps_the_parameter_tree(encoder, precision):
    # law: the precision changes how the products are computed, never the parameters: the same
    # tree, shapes and dtypes as the default.
    shapes = lambda cfg: jax.eval_shape(make_actor_critic(cfg).init, jax.random.key(0),
                                        _obs((1,)))
    ref = shapes(NetworkConfig(encoder=encoder))
    params = shapes(NetworkConfig(encoder=encoder, matmul_precision=precision))
    assert jax.tree.structure(params) == jax.tree.structure(ref)
    assert jax.tree.leaves(params) == jax.tree.leaves(ref)  # ShapeDtypeStructs


@pytest.mark.parametrize(("conv_impl", "attention_impl"),
                         [("im2col", "folded"), ("xla", "flax"), ("banded", "folded")])
@pytest.mark.parametrize("precision", get_args(networks.MatmulPrecision))
def test_matmul_precision_reaches_every_encoder_product(precision, conv_impl, attention_impl):
    # law: each attention encoder's 2 convolutions and 6 attention products (folded: 6 einsums;
    # flax: Q/K/V/out projections and 2 attention einsums) carry the precision; the other
    # products (query projection, MLPs) keep the default.
    obs = _obs((8,), seed=11)
    net = make_actor_critic(NetworkConfig(matmul_precision=precision, conv_impl=conv_impl,
                                          attention_impl=attention_impl))
    ops = _op_precisions(net, _built("footmap_attention")[1], obs)
    name = _PRECISION_NAMES[precision]
    if precision == "default":
        assert set(ops) == {"DEFAULT"}, ops
    else:
        assert ops.count(name) == 2 * 8 and set(ops) == {"DEFAULT", name}, ops


@pytest.mark.slow
@pytest.mark.parametrize(("conv_impl", "attention_impl"), [("im2col", "folded"), ("xla", "flax")])
def test_matmul_precisions_agree_with_float32(conv_impl, attention_impl):
    # law: every precision computes the same function as full float32 up to rounding: the
    # outputs, the loss and the whole gradient within 1e-4 relative (TF32 rounds each product's
    # inputs to 2^-11 relative; on the CPU every setting computes float32).
    obs = _obs((8,), seed=13)
    kw = dict(conv_impl=conv_impl, attention_impl=attention_impl)
    ref_out, ref_loss, ref_grads = _outputs_loss_and_grads(obs, matmul_precision="float32", **kw)
    flat = lambda t: jnp.concatenate([x.ravel() for x in jax.tree.leaves(t)])
    for precision in ("default", "tensorfloat32"):
        out, loss, grads = _outputs_loss_and_grads(obs, matmul_precision=precision, **kw)
        assert abs(float(loss - ref_loss)) <= 1e-4 * abs(float(ref_loss)), precision
        assert _rel(flat(grads), flat(ref_grads)) < 1e-4, precision
        for a, b in zip(out, ref_out, strict=True):
            assert _rel(a, b) < 1e-4, precision


def test_unknown_matmul_precision_names_the_argument():
    with pytest.raises(ValueError, match=r"config\.matmul_precision.*'tf32'.*tensorfloat32"):
        make_actor_critic(NetworkConfig(matmul_precision="tf32"))
