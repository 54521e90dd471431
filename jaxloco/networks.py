"""Heightmap encoders and the Gaussian actor-critic the PPO loop trains.

One factory, :func:`make_actor_critic`, builds an :class:`ActorCritic` (a NamedTuple of pure
functions ``init``, ``apply``, ``sample_action``, ``log_prob``, ``entropy``, ``mode``) for one of
the encoders of the paper's comparison, selected by ``NetworkConfig.encoder``:

``"footmap_attention"`` (the paper's encoder, "Ours")
  1. heights ``h = clip(-z - height_offset, -height_clip, height_clip) * height_scale`` from the
     ``z`` channel of ``scan_xyz`` (``(..., 17, 11)``): legged_gym's height-scan observation
     ``clip(base_z - 0.5 - terrain_h, -1, 1) * 5`` exactly, since our ``z = terrain_h - base_z``.
  2. a per-cell CNN: ``Conv(16, 5x5, SAME)`` -> ELU -> ``Conv(d - 7, 5x5, SAME)`` (no activation
     after the last layer), which keeps the 17 x 11 grid. The paper says "stride of 5"; a stride
     cannot keep the grid the concatenation below needs, so we read it as kernel 5 (AME's choice).
  3. tokens: per cell ``[xyz (3, m, raw), CNN features (d - 7), foot map (4)]`` = ``d`` = 64; 187
     tokens.
  4. query ``z_prop = Linear(proprio 48 -> d)`` (no activation, as the paper writes it).
  5. ``z = MHA(Q = z_prop, K = V = tokens)`` with 16 heads (AME's count, head width 4), with
     the parameters of flax's ``MultiHeadDotProductAttention`` (Q/K/V projections d -> d and an
     output projection d -> d), computed in the folded single-query form by default
     (``NetworkConfig.attention_impl``: the same function, 8x fewer multiply-adds).
  6. the policy MLP reads ``[proprio (48), z (64)]`` = 112 and outputs the 12 action means.

``"attention"`` (AME, He et al. 2025, the paper's "Attention" baseline)
  The same without the foot map. ``d`` is kept at 64 by widening the CNN's last layer to
  ``d - 3`` = 61 channels, as AME itself does: tokens ``[xyz (3), CNN (d - 3)]``. Everything else
  (query, heads, policy MLP input 112) is identical, so the two differ only in the foot map.

``"cnn"``
  ``Conv(16, 5x5, SAME)`` -> ELU -> ``Conv(32, 5x5, stride 2, SAME)`` -> ELU -> flatten
  ``(9 x 6 x 32)`` -> ``Linear(d)``: "2 convolutional layers and a final linear layer" (the paper
  gives no sizes; the stride-2 second layer keeps the linear layer small).

``"mlp"``
  The flattened heights (187, scaled as in step 1) concatenated to the proprioception: the
  policy MLP reads 48 + 187 = 235 (legged_gym's standard perceptive policy). No encoder weights.

``"transformer"`` (LocoFormer-style, Yang et al. 2022, with a heightmap for the depth image)
  ``Conv(16, 5x5, SAME)`` -> ELU -> ``Conv(d, 3x3, stride 2, SAME)`` turns the heightmap into
  9 x 6 = 54 spatial tokens (LocoFormer tokenises a ConvNet feature map the same way); a
  proprio token ``Linear(48 -> d)`` is prepended; learned position embeddings are added; two
  pre-LayerNorm transformer layers (4 heads, MLP 2d with ELU) follow; ``z`` is the final
  LayerNorm's output at the proprio token.

``"proprio"`` (not a paper baseline)
  A blind policy: ``z`` is empty and the scan and foot-map fields are not read (they may have any
  shape, e.g. size 0). Used for small tests and for blind training.

Actor and critic: each has its own encoder of the selected kind (rsl_rl keeps actor and critic
apart; ``share_encoder=True`` shares one, trained by both losses) and its own MLP (hidden sizes
``[512, 256, 128]``, ELU, as rsl_rl). The critic reads ``[proprio, z_critic, privileged]``
(``critic_privileged=True``, an asymmetric actor-critic) and the policy never sees
``privileged``. The action distribution is a diagonal Gaussian with a learned state-independent
``log_std`` (initial std ``init_std`` = 1.0, rsl_rl's ``init_noise_std``); actions are not
squashed (rsl_rl; the environment clips).

Initialisation: flax defaults (LeCun normal weights, zero biases) except the policy's output
layer, whose weights are scaled by ``policy_head_scale`` = 0.01 so that the initial action means
are near 0 and the initial policy is the ``N(0, init_std^2)`` exploration noise. rsl_rl uses
PyTorch's default initialisation everywhere.

Choices the paper leaves open: the activation between the CNN layers (ELU, as the MLPs), none
after the last CNN layer, the query projection or the attention output; xyz enters the tokens
raw (m) and the foot map as the environment gives it (peak ``w`` = 10).

Convolutions: ``conv_impl="auto"`` computes them as im2col + one matrix product on the CPU
backend and with XLA's convolution elsewhere (same parameters, same results to float rounding);
``"banded"`` is a third form, one product per output row with a block-banded matrix of the
kernel.
XLA:CPU runs convolution gradients inside a ``lax.scan`` (PPO's minibatch loop) 30-300x slower
than outside one (measured here with jax 0.10.2); the im2col form keeps full speed there.

Shapes: every function takes an :class:`~jaxloco.observation.Observation` with any leading batch
axes ``(...)`` (the same on every field); the networks flatten them to one axis and restore them.
The networks read observations as given: normalise proprio and privileged before (``jaxloco.ppo``
does).

Example::

    net = make_actor_critic(NetworkConfig())
    params = net.init(jax.random.key(0), obs)            # obs: Observation, any batch axes
    mean, log_std, value = net.apply(params, obs)        # (..., 12), (..., 12), (...)
    action, log_prob = net.sample_action(params, obs, jax.random.key(1))
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple, get_args

import flax.linen as nn
import jax
import jax.numpy as jnp

from jaxloco import _validate
from jaxloco.config import (  # the architecture is data (jaxloco.config), read here
    ENCODERS,
    Activation,
    AttentionImpl,
    ComputeDtype,
    ConvImpl,
    Encoder,  # noqa: F401 - its old path, jaxloco.networks.Encoder, still works
    MatmulPrecision,
    NetworkConfig,
)
from jaxloco.distributions import (  # re-exported: jaxloco.networks.gaussian_* still work
    gaussian_entropy,
    gaussian_kl,
    gaussian_log_prob,
    gaussian_sample,
)
from jaxloco.observation import NUM_FEET, SCAN_SHAPE, Observation

__all__ = [
    "ActorCritic",
    "make_actor_critic",
    "heights_from_scan",
    "param_count",
    "gaussian_log_prob",
    "gaussian_entropy",
    "gaussian_kl",
    "gaussian_sample",
]

_USES_SCAN = frozenset({"footmap_attention", "attention", "cnn", "mlp", "transformer"})
_USES_FOOTMAP = frozenset({"footmap_attention"})

Params = Any


_DTYPES: dict[ComputeDtype, Any] = {"float32": None, "bfloat16": jnp.bfloat16}
_PRECISIONS: dict[MatmulPrecision, jax.lax.Precision | None] = {
    "default": None,
    "tensorfloat32": jax.lax.Precision.HIGH,
    "float32": jax.lax.Precision.HIGHEST,
}

_ACTIVATIONS: dict[Activation, Callable[[jnp.ndarray], jnp.ndarray]] = {
    "elu": nn.elu,
    "relu": nn.relu,
    "tanh": jnp.tanh,
}


# --------------------------------------------------------------------------------------------
# Building blocks.
# --------------------------------------------------------------------------------------------


def heights_from_scan(scan_xyz: jnp.ndarray, config: NetworkConfig | None = None) -> jnp.ndarray:
    """The scaled heights the heightmap CNNs and the MLP baseline read (legged_gym's scan obs).

    ``h = clip(-z - height_offset, -height_clip, height_clip) * height_scale``, with ``z`` the
    terrain height relative to the base (negative below it), so ``-z`` is the base's height above
    the terrain: with the defaults, legged_gym's ``clip(base_z - 0.5 - h, -1, 1) * 5``.

    Args:
      scan_xyz: ``(..., 17, 11, 3)`` m, ``Y_`` frame, relative to the base.
      config: supplies the offset (m), clip (m) and scale (1/m).

    Returns:
      ``(..., 17, 11)`` dimensionless, in ``[-height_clip, height_clip] * height_scale``.
    """
    config = NetworkConfig() if config is None else config
    scan_xyz = _validate.trailing("heights_from_scan", "scan_xyz", scan_xyz, (*SCAN_SHAPE, 3))
    c = config.height_clip
    return jnp.clip(-scan_xyz[..., 2] - config.height_offset, -c, c) * config.height_scale


def _same_pads(size: int, k: int, stride: int) -> tuple[int, int, int]:
    """Output size and (low, high) padding of a SAME convolution (lax's convention)."""
    out = -(-size // stride)
    total = max((out - 1) * stride + k - size, 0)
    return out, total // 2, total - total // 2


class _Conv(nn.Module):
    """A 2-D SAME convolution with ``nn.Conv``'s parameters (``kernel (kh, kw, cin, cout)``,
    ``bias (cout,)``), computed by XLA's convolution or by im2col + one matrix product.

    ``dtype``: the computation dtype (inputs and parameters are cast to it; ``None``: float32).
    ``precision``: the ``precision=`` of the convolution or of the im2col matrix product
    (``None``: XLA's default).
    """

    features: int
    kernel_size: tuple[int, int]
    strides: int = 1
    impl: ConvImpl = "auto"
    dtype: Any = None
    precision: jax.lax.Precision | None = None

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> jnp.ndarray:  # (N, H, W, C) -> (N, H', W', features)
        kh, kw = self.kernel_size
        cin = x.shape[-1]
        kernel = self.param("kernel", nn.initializers.lecun_normal(), (kh, kw, cin, self.features))
        bias = self.param("bias", nn.initializers.zeros, (self.features,))
        if self.dtype is not None:
            x, kernel, bias = (a.astype(self.dtype) for a in (x, kernel, bias))
        impl = self.impl
        if impl == "auto":
            impl = "im2col" if jax.default_backend() == "cpu" else "xla"
        s = self.strides
        if impl == "xla":
            # zero output channels up to a multiple of 8 (tensor-core friendly), sliced off below
            pad = -self.features % 8
            k = jnp.pad(kernel, ((0, 0), (0, 0), (0, 0), (0, pad))) if pad else kernel
            y = jax.lax.conv_general_dilated(
                x, k, (s, s), "SAME", dimension_numbers=("NHWC", "HWIO", "NHWC"),
                precision=self.precision,
            )
            return (y[..., : self.features] if pad else y) + bias
        (oh, lo_h, hi_h), (ow, lo_w, hi_w) = (_same_pads(x.shape[1], kh, s),
                                               _same_pads(x.shape[2], kw, s))
        if impl == "banded":
            return _banded_conv(x, kernel, s, (oh, lo_h, hi_h), (ow, lo_w), self.precision) + bias
        xp = jnp.pad(x, ((0, 0), (lo_h, hi_h), (lo_w, hi_w), (0, 0)))
        cols = jnp.concatenate(
            [xp[:, i : i + (oh - 1) * s + 1 : s, j : j + (ow - 1) * s + 1 : s, :]
             for i in range(kh) for j in range(kw)],
            axis=-1,
        )  # (N, oh, ow, kh * kw * cin), ordered like kernel.reshape(-1, features)
        w = kernel.reshape(kh * kw * cin, self.features)
        return jnp.matmul(cols, w, precision=self.precision) + bias


def _banded_kernel(kernel: jnp.ndarray, w_in: int, w_out: int, stride: int,
                   lo: int) -> jnp.ndarray:
    """The ``(kh * w_in * cin, w_out * cout)`` matrix that applies ``kernel (kh, kw, cin,
    cout)`` to ``kh`` stacked input rows of ``w_in`` cells (SAME zero padding ``lo`` on the
    left, ``stride`` along the row): block ``(i, x', x)`` is ``kernel[i, x' - x * stride + lo]``
    where that tap exists, zero elsewhere."""
    kh, kw, cin, cout = kernel.shape
    zero = jnp.zeros((kh, cin, cout), kernel.dtype)
    # static slices (the taps are known at trace time): the gradient is sums of slices, exact
    # and deterministic (a gather's would be a scatter-add, with atomics on GPUs)
    blocks = jnp.stack([
        jnp.stack([kernel[:, a - (b * stride - lo)] if 0 <= a - (b * stride - lo) < kw else zero
                   for b in range(w_out)], axis=-2)  # (kh, cin, w_out, cout)
        for a in range(w_in)
    ], axis=1)  # (kh, w_in, cin, w_out, cout)
    return blocks.reshape(kh * w_in * cin, w_out * cout)


def _banded_conv(x, kernel, stride, rows, cols, precision):
    """A SAME convolution as one matrix product per output row: the ``kh`` input rows under
    it, flattened (``kh * W * cin``), times :func:`_banded_kernel` (``W' * cout`` outputs).
    ``rows``: ``(H', low pad, high pad)``; ``cols``: ``(W', low pad)``. No bias."""
    n, _, w_in, cin = x.shape
    kh, _, _, cout = kernel.shape
    oh, lo_h, hi_h = rows
    ow, lo_w = cols
    xp = jnp.pad(x, ((0, 0), (lo_h, hi_h), (0, 0), (0, 0))).reshape(n, -1, w_in * cin)
    stacked = jnp.concatenate(
        [xp[:, i : i + (oh - 1) * stride + 1 : stride] for i in range(kh)], axis=-1
    )  # (N, H', kh * W * cin)
    y = jnp.matmul(stacked, _banded_kernel(kernel, w_in, ow, stride, lo_w), precision=precision)
    return y.reshape(n, oh, ow, cout)


def _dense_general_init(shape: tuple[int, ...], n_in: int):
    """flax ``DenseGeneral``'s kernel initialiser (LeCun normal on the flattened kernel)."""

    def init(key, _shape=None, dtype=jnp.float32):
        flat = (math.prod(shape[:n_in]), math.prod(shape[n_in:]))
        return nn.initializers.lecun_normal()(key, flat, dtype).reshape(shape)

    return init


class _Projection(nn.Module):
    """The parameters of one flax ``DenseGeneral`` projection, returned unapplied."""

    kernel_shape: tuple[int, ...]
    n_in: int

    @nn.compact
    def __call__(self) -> tuple[jnp.ndarray, jnp.ndarray]:
        kernel = self.param("kernel", _dense_general_init(self.kernel_shape, self.n_in),
                            self.kernel_shape)
        bias = self.param("bias", nn.initializers.zeros, self.kernel_shape[self.n_in:])
        return kernel, bias


class _SingleQueryAttention(nn.Module):
    """Multi-head attention of ONE query over ``T`` tokens, with flax MHA's parameters.

    ``q_h = W_q,h x + b_q,h`` (head width ``D``), ``a_h = softmax_t(q_h . k_h,t / sqrt(D))`` with
    ``k_h,t = W_k,h tok_t + b_k,h``, ``o_h = sum_t a_h,t (W_v,h tok_t + b_v,h)``, output ``sum_h
    W_o,h o_h + b_o``; computed as ``u_h = W_k,h^T q_h / sqrt(D)``, ``a_h = softmax_t(u_h .
    tok_t)`` (``q_h . b_k,h`` is the same for every token and cancels), ``o_h = W_v,h^T (sum_t
    a_h,t tok_t) + b_v,h`` (the weights sum to 1). Parameter names and shapes are those of
    ``nn.MultiHeadDotProductAttention(num_heads, qkv_features=d, out_features=d)``, so the two
    forms are interchangeable on the same parameters. ``precision``: the ``precision=`` of every
    product (``None``: XLA's default).
    """

    num_heads: int
    dtype: Any = None
    precision: jax.lax.Precision | None = None

    @nn.compact
    def __call__(self, x: jnp.ndarray, tokens: jnp.ndarray) -> jnp.ndarray:
        # x: (N, d) query input; tokens: (N, T, d); returns (N, d)
        d = x.shape[-1]
        h, hd = self.num_heads, d // self.num_heads
        wq, bq = _Projection((d, h, hd), 1, name="query")()
        wk, _ = _Projection((d, h, hd), 1, name="key")()  # b_k cancels in the softmax
        wv, bv = _Projection((d, h, hd), 1, name="value")()
        wo, bo = _Projection((h, hd, d), 2, name="out")()
        dt = self.dtype or jnp.float32
        x, tokens, wq, bq, wk, wv, bv, wo, bo = (
            a.astype(dt) for a in (x, tokens, wq, bq, wk, wv, bv, wo, bo))
        ein = functools.partial(jnp.einsum, precision=self.precision)
        q = ein("nc,chd->nhd", x, wq) + bq                              # (N, H, D)
        u = ein("nhd,chd->nhc", q, wk) / jnp.sqrt(jnp.asarray(hd, dt))  # (N, H, d)
        logits = ein("ntc,nhc->nht", tokens, u)                         # (N, H, T)
        weights = jax.nn.softmax(logits.astype(jnp.float32), axis=-1).astype(dt)
        ctx = ein("nht,ntc->nhc", weights, tokens)                      # (N, H, d)
        o = ein("nhc,chd->nhd", ctx, wv) + bv                           # (N, H, D)
        return ein("nhd,hdo->no", o, wo) + bo                           # (N, d)


class _MLP(nn.Module):
    hidden: Sequence[int]
    out: int
    activation: Activation
    out_scale: float = 1.0

    @nn.compact
    def __call__(self, x):
        act = _ACTIVATIONS[self.activation]
        for i, h in enumerate(self.hidden):
            x = act(nn.Dense(h, name=f"hidden_{i}")(x))
        init = nn.initializers.variance_scaling(self.out_scale**2, "fan_in", "truncated_normal")
        return nn.Dense(self.out, kernel_init=init, name="out")(x)


class _AttentionEncoder(nn.Module):
    """AME tokens (optionally with the foot map) attended by a linear proprio query."""

    config: NetworkConfig
    use_footmap: bool

    @nn.compact
    def __call__(self, obs: Observation) -> jnp.ndarray:
        cfg = self.config
        act = _ACTIVATIONS[cfg.activation]
        dt = _DTYPES[cfg.compute_dtype]
        prec = _PRECISIONS[cfg.matmul_precision]
        d = cfg.d_model
        n_extra = 3 + (NUM_FEET if self.use_footmap else 0)
        k = (cfg.kernel_size, cfg.kernel_size)
        conv = functools.partial(_Conv, kernel_size=k, impl=cfg.conv_impl, dtype=dt,
                                 precision=prec)
        h = heights_from_scan(obs.scan_xyz, cfg)[..., None]  # (N, 17, 11, 1)
        f = act(conv(cfg.cnn_channels, name="conv_0")(h))
        f = conv(d - n_extra, name="conv_1")(f)  # (N, 17, 11, d - n_extra)
        parts = [obs.scan_xyz, f] + ([obs.footmap] if self.use_footmap else [])
        tokens = jnp.concatenate([p.astype(f.dtype) for p in parts], axis=-1)
        tokens = tokens.reshape(tokens.shape[0], -1, d)  # (N, 187, d)
        query = nn.Dense(d, name="query")(obs.proprio)  # (N, d), float32
        if cfg.attention_impl == "folded":
            z = _SingleQueryAttention(cfg.num_heads, dtype=dt, precision=prec, name="mha")(
                query, tokens)
        else:
            z = nn.MultiHeadDotProductAttention(
                num_heads=cfg.num_heads, qkv_features=d, out_features=d, dtype=dt,
                precision=prec, name="mha",
            )(query[:, None, :], tokens, tokens)[:, 0, :]
        return z.astype(jnp.float32)  # (N, d)


class _CNNEncoder(nn.Module):
    config: NetworkConfig

    @nn.compact
    def __call__(self, obs: Observation) -> jnp.ndarray:
        cfg = self.config
        act = _ACTIVATIONS[cfg.activation]
        dt = _DTYPES[cfg.compute_dtype]
        prec = _PRECISIONS[cfg.matmul_precision]
        h = heights_from_scan(obs.scan_xyz, cfg)[..., None]
        f = act(_Conv(cfg.cnn_channels, (5, 5), 1, cfg.conv_impl, dt, prec, name="conv_0")(h))
        f = act(_Conv(2 * cfg.cnn_channels, (5, 5), 2, cfg.conv_impl, dt, prec, name="conv_1")(f))
        f = f.reshape(f.shape[0], -1).astype(jnp.float32)
        return nn.Dense(cfg.d_model, name="linear")(f)


class _MLPEncoder(nn.Module):
    config: NetworkConfig

    def __call__(self, obs: Observation) -> jnp.ndarray:
        h = heights_from_scan(obs.scan_xyz, self.config)
        return h.reshape(h.shape[0], -1)  # (N, 187)


class _TransformerEncoder(nn.Module):
    config: NetworkConfig

    @nn.compact
    def __call__(self, obs: Observation) -> jnp.ndarray:
        cfg = self.config
        act = _ACTIVATIONS[cfg.activation]
        d = cfg.d_model
        dt = _DTYPES[cfg.compute_dtype]
        prec = _PRECISIONS[cfg.matmul_precision]
        h = heights_from_scan(obs.scan_xyz, cfg)[..., None]
        f = act(_Conv(cfg.cnn_channels, (5, 5), 1, cfg.conv_impl, dt, prec, name="conv_0")(h))
        f = _Conv(d, (3, 3), 2, cfg.conv_impl, dt, prec, name="conv_1")(f)  # (N, 9, 6, d)
        f = f.astype(jnp.float32)  # the tokens, their sums and the layer norms in float32
        n = f.shape[0]
        prop = nn.Dense(d, name="proprio_token")(obs.proprio)[:, None, :]
        x = jnp.concatenate([prop, f.reshape(n, -1, d)], axis=1)  # (N, 1 + 54, d)
        pos = self.param("pos_embedding", nn.initializers.normal(0.02), x.shape[1:])
        x = x + pos
        for i in range(cfg.transformer_layers):
            y = nn.LayerNorm(name=f"ln_attn_{i}")(x)
            x = x + nn.MultiHeadDotProductAttention(
                num_heads=cfg.transformer_heads, qkv_features=d, out_features=d, dtype=dt,
                precision=prec, name=f"mha_{i}"
            )(y, y, y).astype(jnp.float32)
            y = nn.LayerNorm(name=f"ln_mlp_{i}")(x)
            y = act(nn.Dense(cfg.transformer_mlp_ratio * d, name=f"mlp_in_{i}")(y))
            x = x + nn.Dense(d, name=f"mlp_out_{i}")(y)
        return nn.LayerNorm(name="ln_out")(x)[:, 0, :]


class _ProprioEncoder(nn.Module):
    def __call__(self, obs: Observation) -> jnp.ndarray:
        return jnp.zeros((obs.proprio.shape[0], 0), obs.proprio.dtype)


def _make_encoder(cfg: NetworkConfig, name: str) -> nn.Module:
    if cfg.encoder == "footmap_attention":
        return _AttentionEncoder(cfg, use_footmap=True, name=name)
    if cfg.encoder == "attention":
        return _AttentionEncoder(cfg, use_footmap=False, name=name)
    if cfg.encoder == "cnn":
        return _CNNEncoder(cfg, name=name)
    if cfg.encoder == "mlp":
        return _MLPEncoder(cfg, name=name)
    if cfg.encoder == "transformer":
        return _TransformerEncoder(cfg, name=name)
    return _ProprioEncoder(name=name)


class _ActorCriticModule(nn.Module):
    config: NetworkConfig

    def setup(self):
        cfg = self.config
        self.actor_encoder = _make_encoder(cfg, "actor_encoder")
        self.critic_encoder = (
            self.actor_encoder if cfg.share_encoder else _make_encoder(cfg, "critic_encoder")
        )
        self.policy = _MLP(cfg.policy_hidden, cfg.action_dim, cfg.activation,
                           cfg.policy_head_scale)
        self.value = _MLP(cfg.critic_hidden, 1, cfg.activation)
        self.log_std = self.param(
            "log_std", nn.initializers.constant(math.log(cfg.init_std)), (cfg.action_dim,)
        )

    def __call__(self, obs: Observation):
        z_actor = self.actor_encoder(obs)
        mean = self.policy(jnp.concatenate([obs.proprio, z_actor], axis=-1))
        z_critic = self.critic_encoder(obs)
        critic_in = [obs.proprio, z_critic]
        if self.config.critic_privileged:
            critic_in.append(obs.privileged)
        value = self.value(jnp.concatenate(critic_in, axis=-1))[:, 0]
        log_std = jnp.broadcast_to(self.log_std, mean.shape)
        return mean, log_std, value


# --------------------------------------------------------------------------------------------
# The factory.
# --------------------------------------------------------------------------------------------


class ActorCritic(NamedTuple):
    """Pure functions of one actor-critic architecture (closed over its config).

    Attributes:
      config: the :class:`NetworkConfig` it was built from.
      init: ``init(key, obs) -> params``; ``obs`` is an example Observation (any batch axes; only
        the trailing shapes matter).
      apply: ``apply(params, obs) -> (action_mean (..., A), log_std (..., A), value (...))``.
      sample_action: ``sample_action(params, obs, key) -> (action (..., A), log_prob (...))``.
      log_prob: ``log_prob(params, obs, action (..., A)) -> (...)``.
      entropy: ``entropy(params, obs) -> (...)`` nats.
      mode: ``mode(params, obs) -> action_mean (..., A)``: the deterministic action.
    """

    config: NetworkConfig
    init: Callable[[jax.Array, Observation], Params]
    apply: Callable[[Params, Observation], tuple[jnp.ndarray, jnp.ndarray, jnp.ndarray]]
    sample_action: Callable[[Params, Observation, jax.Array], tuple[jnp.ndarray, jnp.ndarray]]
    log_prob: Callable[[Params, Observation, jnp.ndarray], jnp.ndarray]
    entropy: Callable[[Params, Observation], jnp.ndarray]
    mode: Callable[[Params, Observation], jnp.ndarray]


def _check_config(cfg: NetworkConfig) -> None:
    fn = "make_actor_critic"
    if cfg.encoder not in ENCODERS:
        raise ValueError(
            f"{fn}: argument 'config.encoder' is {cfg.encoder!r}; expected one of {ENCODERS}"
        )
    for name, allowed in (("conv_impl", get_args(ConvImpl)),
                          ("attention_impl", get_args(AttentionImpl)),
                          ("compute_dtype", get_args(ComputeDtype)),
                          ("matmul_precision", get_args(MatmulPrecision))):
        if getattr(cfg, name) not in allowed:
            raise ValueError(
                f"{fn}: argument 'config.{name}' is {getattr(cfg, name)!r}; "
                f"expected one of {allowed}"
            )
    if cfg.activation not in _ACTIVATIONS:
        raise ValueError(
            f"{fn}: argument 'config.activation' is {cfg.activation!r}; "
            f"expected one of {tuple(_ACTIVATIONS)}"
        )
    for name in ("action_dim", "d_model", "cnn_channels", "kernel_size", "init_std"):
        _validate.positive(fn, f"config.{name}", getattr(cfg, name))
    if cfg.encoder in ("footmap_attention", "attention"):
        if cfg.d_model <= 3 + NUM_FEET:
            raise ValueError(f"{fn}: argument 'config.d_model' must be > 7; got {cfg.d_model}")
        if cfg.d_model % cfg.num_heads:
            raise ValueError(
                f"{fn}: argument 'config.num_heads' = {cfg.num_heads} must divide "
                f"config.d_model = {cfg.d_model}"
            )
    if cfg.encoder == "transformer" and cfg.d_model % cfg.transformer_heads:
        raise ValueError(
            f"{fn}: argument 'config.transformer_heads' = {cfg.transformer_heads} must divide "
            f"config.d_model = {cfg.d_model}"
        )


def _flatten_obs(fn: str, cfg: NetworkConfig, obs: Observation):
    """Check the trailing shapes and flatten the batch axes to one: ``(obs_flat, batch_shape)``."""
    if not isinstance(obs, Observation):
        raise TypeError(f"{fn}: argument 'obs' must be an Observation; got {type(obs).__name__}")
    proprio = _validate.trailing(fn, "obs.proprio", obs.proprio, (None,))
    batch = proprio.shape[:-1]
    tails: dict[str, tuple[int, ...]] = {
        "proprio": proprio.shape[-1:],
        "privileged": _validate.trailing(fn, "obs.privileged", obs.privileged, (None,)).shape[-1:],
    }
    if cfg.encoder in _USES_SCAN:
        tails["scan_xyz"] = (*SCAN_SHAPE, 3)
    if cfg.encoder in _USES_FOOTMAP:
        tails["footmap"] = (*SCAN_SHAPE, NUM_FEET)
    n = math.prod(batch)
    flat = {}
    for name, tail in tails.items():
        x = _validate.trailing(fn, f"obs.{name}", getattr(obs, name), tail)
        if x.shape[: x.ndim - len(tail)] != batch:
            raise ValueError(
                f"{fn}: argument 'obs.{name}' has batch axes {x.shape[: x.ndim - len(tail)]}; "
                f"expected those of obs.proprio, {batch}"
            )
        flat[name] = x.reshape((n, *tail))
    unused = {f: None for f in Observation._fields if f not in flat}
    return Observation(**flat, **unused), batch


def make_actor_critic(config: NetworkConfig | None = None) -> ActorCritic:
    """Build the actor-critic for ``config.encoder`` (see the module docstring for each).

    Args:
      config: the architecture (default :class:`NetworkConfig`, the paper's encoder);
        ``config.encoder`` one of :data:`ENCODERS`.

    Returns:
      An :class:`ActorCritic` of pure, jit-able functions.

    Raises:
      ValueError: an unknown ``config.encoder``, ``config.activation``, ``config.conv_impl``,
        ``config.attention_impl``, ``config.compute_dtype`` or ``config.matmul_precision`` (the
        message names the argument and lists the accepted names), or inconsistent widths /
        head counts.

    Example::

        net = make_actor_critic(NetworkConfig(encoder="attention"))
        params = net.init(jax.random.key(0), obs)
        action, log_prob = net.sample_action(params, obs, jax.random.key(1))
    """
    config = NetworkConfig() if config is None else config
    _check_config(config)
    module = _ActorCriticModule(config)

    def init(key: jax.Array, obs: Observation) -> Params:
        flat, _ = _flatten_obs("ActorCritic.init", config, obs)
        flat = jax.tree.map(lambda x: x[:1], flat)
        return module.init(key, flat)

    def apply(params: Params, obs: Observation):
        flat, batch = _flatten_obs("ActorCritic.apply", config, obs)
        mean, log_std, value = module.apply(params, flat)
        a = config.action_dim
        return (mean.reshape(*batch, a), log_std.reshape(*batch, a), value.reshape(batch))

    def sample_action(params: Params, obs: Observation, key: jax.Array):
        mean, log_std, _ = apply(params, obs)
        action = gaussian_sample(key, mean, log_std)
        return action, gaussian_log_prob(mean, log_std, action)

    def log_prob(params: Params, obs: Observation, action: jnp.ndarray) -> jnp.ndarray:
        mean, log_std, _ = apply(params, obs)
        action = _validate.trailing("ActorCritic.log_prob", "action", action, (config.action_dim,))
        return gaussian_log_prob(mean, log_std, action)

    def entropy(params: Params, obs: Observation) -> jnp.ndarray:
        _, log_std, _ = apply(params, obs)
        return gaussian_entropy(log_std)

    def mode(params: Params, obs: Observation) -> jnp.ndarray:
        return apply(params, obs)[0]

    return ActorCritic(config, init, apply, sample_action, log_prob, entropy, mode)


def param_count(params: Params) -> int:
    """Total number of scalar parameters in a pytree.

    Args:
      params: a parameter pytree (e.g. from a network's ``init``).

    Returns:
      The sum of the sizes of its array leaves.
    """
    return int(sum(x.size for x in jax.tree.leaves(params)))
