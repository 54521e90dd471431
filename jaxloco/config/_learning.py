"""The learner's configuration as data: the actor-critic's architecture (:class:`NetworkConfig`,
read by ``jaxloco.networks``) and PPO's hyper-parameters (:class:`PPOConfig`, read by
``jaxloco.ppo``); importable without flax or optax.
"""

from __future__ import annotations

import dataclasses
from typing import Literal, get_args

__all__ = [
    "Encoder",
    "Activation",
    "ConvImpl",
    "AttentionImpl",
    "ComputeDtype",
    "MatmulPrecision",
    "ENCODERS",
    "NetworkConfig",
    "Schedule",
    "AdvantageNormalization",
    "PPOConfig",
]

Encoder = Literal["footmap_attention", "attention", "cnn", "mlp", "transformer", "proprio"]
"""An encoder name (``NetworkConfig.encoder``)."""
Activation = Literal["elu", "relu", "tanh"]
"""A hidden-layer activation (``NetworkConfig.activation``)."""
ConvImpl = Literal["auto", "xla", "im2col", "banded"]
"""How the heightmap convolutions are computed (``NetworkConfig.conv_impl``)."""
AttentionImpl = Literal["folded", "flax"]
"""How the single-query attention is computed (``NetworkConfig.attention_impl``)."""
ComputeDtype = Literal["float32", "bfloat16"]
"""The heightmap encoders' computation dtype (``NetworkConfig.compute_dtype``)."""
MatmulPrecision = Literal["default", "tensorfloat32", "float32"]
"""The precision of the heightmap encoders' float32 convolutions and attention products
(``NetworkConfig.matmul_precision``): XLA's default, TensorFloat-32 or full float32."""

ENCODERS: tuple[str, ...] = get_args(Encoder)
"""The encoder names :func:`make_actor_critic` accepts."""


@dataclasses.dataclass(frozen=True)
class NetworkConfig:
    """Architecture of the actor-critic; defaults are the paper's (and rsl_rl's where it is silent).

    Attributes:
      encoder: one of :data:`ENCODERS`.
      action_dim: number of actions (12 joint targets).
      d_model: token / attention width ``d`` (64).
      cnn_channels: channels of the first conv layer of every heightmap CNN (16).
      kernel_size: kernel of the attention encoders' CNN (5, SAME padding keeps 17 x 11).
      num_heads: attention heads of the two attention encoders (16, AME).
      policy_hidden: policy MLP hidden sizes (rsl_rl ``[512, 256, 128]``).
      critic_hidden: value MLP hidden sizes.
      activation: ``"elu"`` (rsl_rl), ``"relu"`` or ``"tanh"``; used in the MLPs and CNNs.
      init_std: initial action standard deviation (1.0).
      critic_privileged: concatenate ``Observation.privileged`` to the critic's input.
      share_encoder: one encoder for actor and critic (default: one each).
      height_offset, height_clip, height_scale: the legged_gym height scaling
        ``clip(-z - offset, -clip, clip) * scale`` of the heights the CNNs and the MLP read.
      transformer_layers, transformer_heads, transformer_mlp_ratio: the LocoFormer-style encoder.
      policy_head_scale: scale of the policy output layer's initial weights.
      conv_impl: how the convolutions are computed: ``"xla"`` (``lax.conv_general_dilated``),
        ``"im2col"`` (patches, then one matrix product), ``"banded"`` (below) or ``"auto"``
        (im2col on the CPU backend, xla elsewhere). Same parameters and results either way.
        XLA:CPU runs convolution gradients inside a ``lax.scan`` (PPO's minibatch loop) 30-300x
        slower than outside one (measured here, jax 0.10.2); the im2col form runs at full speed
        in a scan, but its patches take ``N x 187 x 400`` floats for the 16-channel layer (7.4
        GB at the paper's minibatch of 24,576): XLA:CPU's buffers for the paper preset's update
        at 4096 robots are 25.0 GB with im2col, 12.8 GB banded, 9.4 GB with ``"xla"``
        (``bench/compile_split.py --parts update --num-envs 4096 --set
        network.conv_impl=...``), so on a CPU with less memory set ``"banded"``, ``"xla"`` or
        fewer robots. ``"banded"`` computes each output row as one matrix product: the ``kh``
        input rows under it, flattened (``5 x 11 x cin``), times a block-banded ``(5 x 11 x
        cin, 11 x cout)`` matrix built from the kernel (zero where a tap falls outside the row:
        the SAME padding). That is 2.2x the convolution's multiply-adds on the paper's grid, in
        one large dense product (tensor-core friendly, where cuDNN's kernels for a 17 x 11 grid
        of 16 channels are not). The ``"xla"`` form pads the output channels to a multiple of 8
        with zero weights (the padding is sliced off again), so cuDNN can pick its tensor-core
        kernels for the paper's 57-channel layer; the parameters and the result are unchanged.
      attention_impl: how the single-query attention of the two attention encoders is computed:
        ``"folded"`` (default) or ``"flax"`` (``nn.MultiHeadDotProductAttention``). Same
        parameters (``mha/{query,key,value,out}/{kernel,bias}``, flax's shapes) and the same
        function to float rounding: with one query, ``q_h . (W_k,h t + b_k,h) = (W_k,h q_h) . t
        + const`` and the constant cancels in the softmax, and ``sum_t a_t (W_v,h t + b_v,h) =
        W_v,h (sum_t a_t t) + b_v,h``; the folded form never projects the 187 tokens to keys and
        values (8x fewer multiply-adds, no ``(N, 187, 16, 4)`` intermediates).
      compute_dtype: ``"float32"`` (default) or ``"bfloat16"``: the dtype of the heightmap
        encoders' convolutions and attention (the attention encoders' single-query attention,
        the transformer's self-attention layers; parameters stay float32 and are cast; matrix
        products accumulate in float32 on GPUs; the encoder output is cast back to float32).
        The MLPs, the action distribution and the losses always run in float32.
      matmul_precision: the ``precision=`` of the heightmap encoders' convolutions (all
        encoders, every ``conv_impl`` form) and of the attention products (both
        ``attention_impl`` forms, and the transformer's layers): ``"default"`` (``None``:
        XLA's default, which on recent NVIDIA GPUs may already round float32 inputs to
        TensorFloat-32),
        ``"tensorfloat32"`` (``lax.Precision.HIGH``: TF32 inputs with float32 accumulation on
        NVIDIA GPUs from Ampere on; plain float32 on the CPU) or ``"float32"``
        (``lax.Precision.HIGHEST``: full float32). Same parameters, same function up to
        rounding (TF32 keeps 10 mantissa bits, relative rounding 2^-11); the MLPs, the query
        projection and the losses keep XLA's default. (The ``TF32_TF32_F32`` dot-algorithm
        preset is not used: jax 0.10 lowers it to the default precision for a convolution and
        XLA:CPU refuses it for a matrix product.)
    """

    encoder: Encoder = "footmap_attention"
    action_dim: int = 12
    d_model: int = 64
    cnn_channels: int = 16
    kernel_size: int = 5
    num_heads: int = 16
    policy_hidden: tuple[int, ...] = (512, 256, 128)
    critic_hidden: tuple[int, ...] = (512, 256, 128)
    activation: Activation = "elu"
    init_std: float = 1.0
    critic_privileged: bool = True
    share_encoder: bool = False
    height_offset: float = 0.5
    height_clip: float = 1.0
    height_scale: float = 5.0
    transformer_layers: int = 2
    transformer_heads: int = 4
    transformer_mlp_ratio: int = 2
    policy_head_scale: float = 0.01
    conv_impl: ConvImpl = "auto"
    attention_impl: AttentionImpl = "folded"
    compute_dtype: ComputeDtype = "float32"
    matmul_precision: MatmulPrecision = "default"


Schedule = Literal["adaptive", "fixed"]
"""The learning-rate schedule (``PPOConfig.schedule``): rsl_rl's KL rule or a fixed rate."""
AdvantageNormalization = Literal["batch", "minibatch", "none"]
"""Where the advantages are normalised (``PPOConfig.advantage_normalization``)."""

@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO hyper-parameters; defaults are the paper's table, then rsl_rl's for the rest.

    Attributes:
      clip_param: surrogate and value clip range (0.2).
      entropy_coef: entropy bonus weight (0.005, the paper's stage 1; stage 2's is
        ``TrainConfig.stage2_entropy_coef``).
      gamma: discount (0.99).
      gae_lambda: GAE lambda (0.95).
      desired_kl: adaptive learning rate target (0.01).
      learning_rate: initial learning rate (1e-4, the paper; rsl_rl's default is 1e-3). With
        ``schedule="adaptive"`` it is only the starting value.
      adam_eps: Adam epsilon (1e-8).
      num_epochs, num_minibatches: passes over the rollout and minibatches per pass (5 x 4).
      value_coef: value loss weight (1.0).
      clip_value_loss: use rsl_rl's clipped value loss (else plain squared error).
      max_grad_norm: global gradient norm clip (1.0).
      schedule: ``"adaptive"`` (rsl_rl's KL rule) or ``"fixed"``.
      lr_min, lr_max, lr_factor: bounds and factor of the adaptive rule (1e-5, 1e-2, 1.5).
      advantage_normalization: ``"batch"`` (rsl_rl default), ``"minibatch"`` or ``"none"``.
      normalize_observations: keep running statistics and normalise ``normalized_fields``.
      normalized_fields: vector fields of the observation NamedTuple to normalise (per last axis).
      obs_clip: clip of the normalised fields (10).
      grad_chunks: split each minibatch into this many equal slices whose gradients are
        computed one after another and averaged (1: the whole minibatch at once). The step is the
        same up to float rounding (the gradient of a mean is the mean of the slices' gradients);
        only the memory the backward pass holds shrinks, about ``1 / grad_chunks``: the paper's
        encoder at 4096 robots needs ~25 GB in one piece, more than most CPUs' memory.
    """

    clip_param: float = 0.2
    entropy_coef: float = 0.005
    gamma: float = 0.99
    gae_lambda: float = 0.95
    desired_kl: float = 0.01
    learning_rate: float = 1e-4
    adam_eps: float = 1e-8
    num_epochs: int = 5
    num_minibatches: int = 4
    value_coef: float = 1.0
    clip_value_loss: bool = True
    max_grad_norm: float = 1.0
    schedule: Schedule = "adaptive"
    lr_min: float = 1e-5
    lr_max: float = 1e-2
    lr_factor: float = 1.5
    advantage_normalization: AdvantageNormalization = "batch"
    normalize_observations: bool = True
    normalized_fields: tuple[str, ...] = ("proprio", "privileged")
    obs_clip: float = 10.0
    grad_chunks: int = 1
