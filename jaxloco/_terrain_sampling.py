"""Height sampling of ``jaxloco.terrain``: terrain heights under world points and the policy's
height scan in the yaw frame, gathered from a ``TerrainGrid``'s array (traceable, batched).

It reads a grid and never builds one. Import the names from ``jaxloco.terrain``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxloco import _validate
from jaxloco._terrain_grid import TerrainGrid
from jaxloco.frames import yaw_to_world_xy


def sample_heights(grid: TerrainGrid, W_points_xy: jax.Array, *, method: str = "bilinear"):
    """Terrain height under world points, from the grid array (gathers; no ray casting).

    Outside the grid, points are clamped to its edge: the height of the nearest edge point (the
    flat border's height, 0, for a built grid).

    Args:
      grid: the terrain grid (at least 2 x 2 nodes).
      W_points_xy: ``(..., 2)`` world xy, m.
      method: ``"bilinear"`` (exact at nodes, linear along cell edges, within the cell's corner
        min/max) or ``"triangle"``: MuJoCo's own surface, which splits each cell along the
        diagonal from node ``(i, j)`` to ``(i + 1, j + 1)`` and is linear on each triangle.

    Returns:
      ``(...)`` heights, m.

    Example:
      >>> from jaxloco.terrain import TEST, build_grid
      >>> grid = build_grid(jax.random.key(0), TEST)
      >>> sample_heights(grid, grid.tile_origins[..., :2]).shape
      (3, 6)
    """
    p = _validate.trailing("sample_heights", "W_points_xy", W_points_xy, (2,))
    h = grid.heights
    nx, ny = h.shape
    if nx < 2 or ny < 2:
        raise ValueError(f"sample_heights: grid heights {h.shape} must be at least (2, 2)")
    if method not in ("bilinear", "triangle"):
        raise ValueError(
            f"sample_heights: 'method' must be 'bilinear' or 'triangle'; got {method!r}"
        )
    s = grid.horizontal_scale
    fx = jnp.clip((p[..., 0] - grid.origin_xy[0]) / s, 0.0, nx - 1)
    fy = jnp.clip((p[..., 1] - grid.origin_xy[1]) / s, 0.0, ny - 1)
    i0 = jnp.clip(jnp.floor(fx).astype(jnp.int32), 0, nx - 2)
    j0 = jnp.clip(jnp.floor(fy).astype(jnp.int32), 0, ny - 2)
    tx, ty = fx - i0, fy - j0
    flat_h = h.reshape(-1)
    base = i0 * ny + j0
    h00, h01 = flat_h[base], flat_h[base + 1]
    h10, h11 = flat_h[base + ny], flat_h[base + ny + 1]
    if method == "bilinear":
        return (1 - tx) * (1 - ty) * h00 + tx * (1 - ty) * h10 + (1 - tx) * ty * h01 + tx * ty * h11
    lower = tx >= ty  # triangle (00, 10, 11), else (00, 01, 11)
    return jnp.where(
        lower,
        (1 - tx) * h00 + (tx - ty) * h10 + ty * h11,
        (1 - ty) * h00 + (ty - tx) * h01 + tx * h11,
    )


def height_scan(
    grid: TerrainGrid,
    W_base_pos: jax.Array,
    yaw: jax.Array,
    scan_xy: jax.Array,
    *,
    drift: jax.Array | None = None,
    z_noise: jax.Array | None = None,
    method: str = "bilinear",
) -> jax.Array:
    """The heightmap around a base: scan points rotated by the yaw, sampled, relative to the base.

    A scan point ``Y_q`` (yaw frame) samples the terrain at ``W = W_base_xy + Rz(yaw) (Y_q +
    drift_xy)`` and reports ``(Y_q, h(W) - W_base_z + drift_z + z_noise)``: a drift misregisters
    the whole map by ``(-drift_xy, drift_z)`` (the paper's heightmap-drift randomisation,
    ``[-0.05, 0.05]^3`` m, drawn per episode), the noise perturbs each point.

    Args:
      grid: the terrain grid.
      W_base_pos: ``(..., 3)`` base position, m, world frame.
      yaw: ``(...)`` base heading, rad (``frames.yaw_of(quat)``).
      scan_xy: ``(H, W, 2)`` scan points, m, ``Y_`` frame (``footmap.scan_grid()``).
      drift: optional ``(..., 3)`` m, yaw frame.
      z_noise: optional ``(..., H, W)`` m added to each point's height.
      method: ``sample_heights``' interpolation.

    Returns:
      ``(..., H, W, 3)`` ``Y_scan_xyz``, m: xy the scan points, z terrain height minus base height
      (negative below the base).
    """
    fn = "height_scan"
    pos = _validate.trailing(fn, "W_base_pos", W_base_pos, (3,))
    yaw = jnp.asarray(yaw)
    scan = _validate.trailing(fn, "scan_xy", scan_xy, (None, None, 2))
    if scan.ndim != 3:
        raise ValueError(f"{fn}: argument 'scan_xy' has shape {scan.shape}; expected (H, W, 2)")
    named = {"W_base_pos": (pos, 1), "yaw": (yaw, 0)}
    if drift is not None:
        drift = _validate.trailing(fn, "drift", drift, (3,))
        named["drift"] = (drift, 1)
    batch = _validate.broadcast_batch(fn, **named)
    q = scan
    if drift is not None:
        q = q + drift[..., None, None, :2]
    W_xy = pos[..., None, None, :2] + yaw_to_world_xy(q, yaw[..., None, None])
    z = sample_heights(grid, W_xy, method=method) - pos[..., None, None, 2]
    if drift is not None:
        z = z + drift[..., None, None, 2]
    if z_noise is not None:
        z = z + _validate.trailing(fn, "z_noise", z_noise, scan.shape[:2])
    shape = jnp.broadcast_shapes(batch, z.shape[:-2]) + scan.shape[:2]
    return jnp.concatenate(
        [jnp.broadcast_to(scan, shape + (2,)), jnp.broadcast_to(z, shape)[..., None]], axis=-1
    )
