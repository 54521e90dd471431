"""A 2-D SAME convolution of small maps as a sum of shifted matrix products, in Pallas kernels.

The heightmap CNN of the attention encoders convolves a 17 x 11 map of 16 channels into 57 with a
5 x 5 kernel. cuDNN's kernels are slow at that shape on Hopper GPUs (its input-gradient kernel
alone took 21 % of a PPO update, measured in ``bench/profile_update.py``), so this module writes
the convolution as the sum over the ``kh x kw`` taps of one matrix product each:

* pad the map by the SAME margins and flatten each sample's padded rows, row stride ``Wp = W +
  kw - 1``: padded cell ``(Y, X)`` is row ``p = Y Wp + X``;
* output cell ``(y, x)`` is row ``o = y Wp + x`` of an output with the same row stride, and tap
  ``(i, j)`` reads input row ``o + s`` with ``s = i Wp + j``: a contiguous block of rows per tap,
  so ``y[o] = sum_t x[o + s_t] @ kernel[t]`` (``(R, cin) @ (cin, cout)`` per tap, float32
  accumulation). The ``kw - 1`` extra columns of each output row (``x >= W``) read across the row
  end; they are computed and dropped.

One kernel (:func:`_taps`) does the forward pass and the input gradient (the same sum with the
transposed taps at mirrored offsets); a second (:func:`_taps_wgrad`) the kernel gradient, each
program summing one tap over a block of samples, the blocks summed after. Both run through
``jax.experimental.pallas``: Triton on GPUs, the interpreter elsewhere (slow: for tests).

Shapes: ``R = next_pow2(H Wp)`` output rows and ``R_in >= R + s_max`` input rows per sample;
channels are zero-padded to powers of two (at least 16, the matrix units' depth). Only stride 1
and odd kernels (SAME = ``(k - 1) / 2`` each side).
"""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
from jax.experimental import pallas as pl

__all__ = ["conv_same_taps"]


def _pow2(n: int, least: int = 16) -> int:
    return max(least, 1 << (max(n, 1) - 1).bit_length())


class _Geometry:
    """Row layout of one map size and kernel (all static; equal for equal sizes)."""

    def __init__(self, h: int, w: int, kh: int, kw: int):
        self.key = (h, w, kh, kw)
        self.h, self.w, self.kh, self.kw = h, w, kh, kw
        self.lo_h, self.lo_w = (kh - 1) // 2, (kw - 1) // 2
        self.wp = w + kw - 1                       # padded row stride
        self.hp = h + kh - 1
        self.offsets = tuple(i * self.wp + j for i in range(kh) for j in range(kw))
        self.s_max = self.offsets[-1]
        self.r_out = _pow2(h * self.wp)            # output rows (o-layout), a power of two
        self.r_in = -(-max(self.hp * self.wp, self.r_out + self.s_max) // 8) * 8
        self.c0 = self.lo_h * self.wp + self.lo_w  # padded row of output cell (0, 0)

    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return isinstance(other, _Geometry) and other.key == self.key


def _compiler_params(acc_elements: int):
    """Triton's launch settings: 8 warps where a program's float32 accumulator holds 16 K
    elements or more (64 KB: 128 registers a thread at 4 warps), else 4."""
    if jax.default_backend() != "gpu":
        return None
    from jax.experimental.pallas import triton as plt

    return plt.CompilerParams(num_warps=8 if acc_elements >= 16384 else 4, num_stages=1)


def _interpret() -> bool:
    return jax.default_backend() != "gpu"


def _taps(x_flat: jax.Array, w: jax.Array, offsets: tuple[int, ...], r_in: int,
          r_out: int) -> jax.Array:
    """``y[n, o] = sum_t x[n, o + offsets[t]] @ w[t]`` for ``o < r_out``.

    ``x_flat``: ``(N * r_in, cin)``; ``w``: ``(T, cin, cout)``; returns ``(N * r_out, cout)`` in
    ``x_flat.dtype`` (float32 accumulation).
    """
    n = x_flat.shape[0] // r_in
    cout = w.shape[-1]

    def kernel(x_ref, w_ref, o_ref):
        base = pl.program_id(0) * r_in
        acc = jnp.zeros((r_out, cout), jnp.float32)
        for t, s in enumerate(offsets):
            a = x_ref[pl.ds(base + s, r_out), :]
            acc += jnp.dot(a, w_ref[t], preferred_element_type=jnp.float32)
        o_ref[pl.ds(pl.program_id(0) * r_out, r_out), :] = acc.astype(o_ref.dtype)

    return pl.pallas_call(
        kernel,
        out_shape=jax.ShapeDtypeStruct((n * r_out, cout), x_flat.dtype),
        grid=(n,),
        interpret=_interpret(),
        compiler_params=_compiler_params(r_out * cout),
        name="conv_taps",
    )(x_flat, w)


def _taps_wgrad(x_flat: jax.Array, dy_flat: jax.Array, kh: int, kw: int, wp: int, r_in: int,
                r_out: int, block: int) -> jax.Array:
    """``dw[t] = sum_n x[n, o + s_t]^T dy[n, o]`` summed over ``o < r_out``, ``s_t = i wp + j``
    for tap ``t = (i, j)``: ``(kh kw, cin, cout)`` float32. Program ``(i, b)`` sums the ``kw``
    taps of kernel row ``i`` over the ``block`` samples of block ``b`` (each sample's ``dy`` read
    once per row); the blocks are summed after."""
    n = x_flat.shape[0] // r_in
    cin, cout = x_flat.shape[-1], dy_flat.shape[-1]
    nblk = n // block

    def kernel(x_ref, dy_ref, o_ref):
        i, j = pl.program_id(0), pl.program_id(1)

        def body(b, accs):
            m = j * block + b
            g = dy_ref[pl.ds(m * r_out, r_out), :]
            base = m * r_in + i * wp
            return tuple(
                acc + jnp.dot(x_ref[pl.ds(base + jx, r_out), :].T, g,
                              preferred_element_type=jnp.float32)
                for jx, acc in enumerate(accs))

        zero = jnp.zeros((cin, cout), jnp.float32)
        accs = jax.lax.fori_loop(0, block, body, (zero,) * kw)
        for jx, acc in enumerate(accs):
            o_ref[pl.ds(((j * kh + i) * kw + jx) * cin, cin), :] = acc

    parts = pl.pallas_call(
        kernel,
        out_shape=jax.ShapeDtypeStruct((nblk * kh * kw * cin, cout), jnp.float32),
        grid=(kh, nblk),
        interpret=_interpret(),
        compiler_params=_compiler_params(kw * cin * cout),
        name="conv_taps_wgrad",
    )(x_flat, dy_flat)
    return parts.reshape(nblk, kh * kw, cin, cout).sum(axis=0)


def _wgrad_block(n: int) -> int:
    for b in (64, 32, 16, 8, 4, 2):
        if n % b == 0 and n // b >= 1:
            return b
    return 1


@functools.partial(jax.custom_vjp, nondiff_argnums=(2,))
def _conv_core(x: jax.Array, kernel: jax.Array, geom: _Geometry) -> jax.Array:
    return _conv_fwd(x, kernel, geom)[0]


def _to_rows(x, geom: _Geometry, cin_p: int):
    """``(N, H, W, cin)`` -> the padded flat rows ``(N * r_in, cin_p)``."""
    n, _, _, cin = x.shape
    g = geom
    xp = jnp.pad(x, ((0, 0), (g.lo_h, g.kh - 1 - g.lo_h), (g.lo_w, g.kw - 1 - g.lo_w),
                     (0, cin_p - cin)))
    xp = xp.reshape(n, g.hp * g.wp, cin_p)
    xp = jnp.pad(xp, ((0, 0), (0, g.r_in - g.hp * g.wp), (0, 0)))
    return xp.reshape(n * g.r_in, cin_p)


def _from_rows(y_flat, geom: _Geometry, n: int, c: int):
    """o-layout rows ``(N * r_out, c_p)`` -> ``(N, H, W, c)`` (the extra columns dropped)."""
    g = geom
    y = y_flat.reshape(n, g.r_out, -1)[:, : g.h * g.wp]
    return y.reshape(n, g.h, g.wp, -1)[:, :, : g.w, :c]


def _taps_of(kernel, cin_p: int, cout_p: int, dtype):
    kh, kw, cin, cout = kernel.shape
    k = jnp.pad(kernel, ((0, 0), (0, 0), (0, cin_p - cin), (0, cout_p - cout)))
    return k.reshape(kh * kw, cin_p, cout_p).astype(dtype)


def _conv_fwd(x, kernel, geom: _Geometry):
    n, _, _, cin = x.shape
    cout = kernel.shape[-1]
    cin_p, cout_p = _pow2(cin), _pow2(cout)
    x_flat = _to_rows(x, geom, cin_p)
    y = _taps(x_flat, _taps_of(kernel, cin_p, cout_p, x.dtype), geom.offsets, geom.r_in,
              geom.r_out)
    return _from_rows(y, geom, n, cout), (x_flat, kernel)


def _conv_bwd(geom: _Geometry, res, dy):
    x_flat, kernel = res
    g = geom
    kh, kw, cin, cout = kernel.shape
    n = dy.shape[0]
    cin_p, cout_p = x_flat.shape[-1], _pow2(cout)
    # dy in the o-layout, zero on the dropped columns and past the map
    dy_o = jnp.pad(dy.astype(x_flat.dtype), ((0, 0), (0, 0), (0, g.wp - g.w), (0, cout_p - cout)))
    dy_o = dy_o.reshape(n, g.h * g.wp, cout_p)
    # input gradient at the map's cells (padded row o' + c0): dx[o'] = sum_t dy[o' + c0 - s_t]
    # w_t^T, read from dy shifted down by P = s_max - c0 rows, at offsets s_max - s_t
    pad_top = g.s_max - g.c0
    rows = jnp.pad(dy_o, ((0, 0), (pad_top, g.r_in - pad_top - g.h * g.wp), (0, 0)))
    w_t = jnp.swapaxes(_taps_of(kernel, cin_p, cout_p, x_flat.dtype), 1, 2)
    dx = _taps(rows.reshape(n * g.r_in, cout_p), w_t, tuple(g.s_max - s for s in g.offsets),
               g.r_in, g.r_out)
    dx = _from_rows(dx, g, n, cin)
    dy_rows = jnp.pad(dy_o, ((0, 0), (0, g.r_out - g.h * g.wp), (0, 0))).reshape(n * g.r_out,
                                                                                 cout_p)
    dw = _taps_wgrad(x_flat, dy_rows, g.kh, g.kw, g.wp, g.r_in, g.r_out, _wgrad_block(n))
    dw = dw.reshape(kh, kw, cin_p, cout_p)[:, :, :cin, :cout].astype(kernel.dtype)
    return dx, dw


_conv_core.defvjp(_conv_fwd, _conv_bwd)


def conv_same_taps(x: jax.Array, kernel: jax.Array) -> jax.Array:
    """A stride-1 SAME 2-D convolution (cross-correlation, as ``lax.conv``) by shifted products.

    Args:
      x: ``(N, H, W, cin)`` NHWC; its dtype is the computation dtype (bfloat16 or float32).
      kernel: ``(kh, kw, cin, cout)`` HWIO, odd ``kh`` and ``kw``; cast to ``x.dtype``.

    Returns:
      ``(N, H, W, cout)`` in ``x.dtype``, accumulated in float32; no bias. Differentiable in
      both arguments (the kernel's gradient in ``kernel.dtype``).

    Raises:
      ValueError: ``x`` not 4-D, channel counts that differ, or an even kernel side.
    """
    if x.ndim != 4:
        raise ValueError(f"conv_same_taps: argument 'x' has shape {x.shape}; expected (N, H, W, C)")
    kh, kw, cin, _ = kernel.shape
    if cin != x.shape[-1]:
        raise ValueError(f"conv_same_taps: argument 'kernel' has {cin} input channels; 'x' has "
                         f"{x.shape[-1]}")
    if kh % 2 == 0 or kw % 2 == 0:
        raise ValueError(f"conv_same_taps: argument 'kernel' is {kh} x {kw}; expected odd sides")
    geom = _Geometry(x.shape[1], x.shape[2], kh, kw)
    return _conv_core(x, kernel, geom)


def flops(n: int, h: int, w: int, kh: int, kw: int, cin: int, cout: int) -> int:
    """Multiply-adds of the direct convolution (for benchmarks): ``n h w kh kw cin cout``."""
    return math.prod((n, h, w, kh, kw, cin, cout))
