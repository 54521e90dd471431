"""The continuous ground: ``flat``, ``smooth``, ``rough``, ``stairs_up``, ``stairs_down`` and
``discrete`` (no pits; the shared arguments in ``_signature``)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxloco._terrain_generators._geometry import (
    _axis,
    _draw,
    _lerp,
    _noise,
    _noise_shape,
    _platform_mask,
    _pyramid_slope,
    _randint,
    _random_sign,
    _stairs_index,
    _with_platform,
)
from jaxloco._terrain_generators._signature import _Context, _generator
from jaxloco._terrain_generators._tile import Ramp


@_generator(unused=("key", "difficulty", "pit_depth"))
def flat(c: _Context) -> jax.Array:
    """Zero height everywhere.

    Returns:
      ``(n, n)`` zeros, m.

    Example:
      >>> from jaxloco.terrain import TileSpec
      >>> flat(jax.random.key(0), 0.0, TileSpec(1.0, 0.5, platform_size=0.5)).shape
      (2, 2)
    """
    return jnp.zeros((c.t.n, c.t.n), jnp.float32)


@_generator(unused=("pit_depth",))
def smooth(c: _Context, *, slope: Ramp = (0.0, 0.4)) -> jax.Array:
    """A pyramid slope: 0 at the tile's edge, rising (hill) or falling (valley, the key's coin)
    ``slope`` m per m to the flat platform (0 -> 0.4 from level 0 to 9). legged_gym's
    ``pyramid_sloped_terrain`` with a true constant slope.

    Args:
      slope: m per m, the pyramid's slope magnitude.
    """
    (u,) = _draw(c.key, ())
    return _pyramid_slope(c.t, _lerp(slope, c.d), _random_sign(u)).astype(jnp.float32)


@_generator(unused=("pit_depth",))
def rough(
    c: _Context,
    *,
    slope: Ramp = (0.0, 0.4),
    amplitude: Ramp = (0.025, 0.075),
    lattice: float = 0.2,
    step: float = 0.005,
) -> jax.Array:
    """legged_gym's rough slope: ``smooth`` plus uniform noise in ``[-amplitude, amplitude]`` m
    drawn on a ``lattice``-spaced grid in multiples of ``step`` and bilinear between; none on
    the platform. The half-range grows 0.025 -> 0.075 m from level 0 to 9 (legged_gym: 0.05).

    Args:
      slope: m per m, the pyramid's slope magnitude (as ``smooth``).
      amplitude: m, half-range of the noise.
      lattice: m, spacing of the noise's nodes.
      step: m, the noise is a multiple of it.
    """
    t = c.t
    u_sign, u_noise = _draw(c.key, (), _noise_shape(t, lattice))
    base = _pyramid_slope(t, _lerp(slope, c.d), _random_sign(u_sign))
    noise = _noise(u_noise, t, _lerp(amplitude, c.d), lattice, step)
    return base + jnp.where(_platform_mask(t), 0.0, noise).astype(jnp.float32)


def _stairs(c: _Context, sign: float, step_width: float, height: Ramp) -> jax.Array:
    k = _stairs_index(c.t, step_width)
    return (sign * _lerp(height, c.d) * k).astype(jnp.float32)


@_generator(unused=("key", "pit_depth"))
def stairs_up(
    c: _Context, *, step_width: float = 0.31, step_height: Ramp = (0.05, 0.23)
) -> jax.Array:
    """Pyramid stairs climbing from the platform (lowest) to the tile's edge (height 0).

    Steps are ``step_width`` rounded to whole cells wide and ``step_height`` high
    (0.05 + 0.18 d m at difficulty d); as many as fit outside the platform (legged_gym's
    ``pyramid_stairs_terrain`` with a negative step).

    Args:
      step_width: m, tread width (rounded to whole cells).
      step_height: m, riser height.

    Returns:
      ``(n, n)`` heights, m (``<= 0``).
    """
    return _stairs(c, -1.0, step_width, step_height)


@_generator(unused=("key", "pit_depth"))
def stairs_down(
    c: _Context, *, step_width: float = 0.31, step_height: Ramp = (0.05, 0.23)
) -> jax.Array:
    """Pyramid stairs descending from the platform (highest) to the tile's edge (height 0), as
    ``stairs_up`` mirrored.

    Args:
      step_width: m, tread width (rounded to whole cells).
      step_height: m, riser height.

    Returns:
      ``(n, n)`` heights, m (``>= 0``).
    """
    return _stairs(c, 1.0, step_width, step_height)


@_generator(unused=("pit_depth",))
def discrete(
    c: _Context,
    *,
    height: Ramp = (0.05, 0.25),
    num_rects: int = 20,
    rect_size_range: tuple[float, float] = (1.0, 2.0),
) -> jax.Array:
    """legged_gym's discrete obstacles: ``num_rects`` axis-aligned rectangles with sides uniform
    in ``rect_size_range`` m, heights drawn from ``{-h, -h/2, h/2, h}`` (``h`` = 0.05 + 0.2 d m
    at difficulty d), later ones painted over earlier ones, on ground at 0.

    Args:
      height: m, the obstacle height ``h``.
      num_rects: number of rectangles.
      rect_size_range: ``(min, max)`` m, side lengths (rounded to whole cells).

    Returns:
      ``(n, n)`` heights, m, within ``[-h, h]``.
    """
    t = c.t
    h = _lerp(height, c.d)
    u_size, u_pos, u_h = _draw(c.key, (num_rects, 2), (num_rects, 2), (num_rects,))
    lo, hi = (min(t.n, max(1, round(v / t.s))) for v in rect_size_range)
    sizes = _randint(u_size, lo, max(lo, hi))
    starts = _randint(u_pos, 0, t.n - sizes)
    levels = jnp.array([-1.0, -0.5, 0.5, 1.0]) * h
    rect_h = levels[_randint(u_h, 0, 3)]
    i = _axis(t.n)
    in_x = (i[None, :] >= starts[:, :1]) & (i[None, :] < starts[:, :1] + sizes[:, :1])
    in_y = (i[None, :] >= starts[:, 1:]) & (i[None, :] < starts[:, 1:] + sizes[:, 1:])
    inside = in_x[:, :, None] & in_y[:, None, :]  # (R, n, n)
    last = jnp.max(jnp.where(inside, jnp.arange(num_rects)[:, None, None], -1), axis=0)
    out = jnp.where(last >= 0, rect_h[jnp.maximum(last, 0)], 0.0)
    return _with_platform(t, out)
