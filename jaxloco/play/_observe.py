"""The observation in numpy, from ``MjData``, as ``jaxloco.env`` builds it in MJX: frames, the legs'
forward kinematics, the foot position map, the height scan from the heightfield's nodes (no JAX)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from jaxloco.play._spec import PolicySpec
from jaxloco.play._world import WorldIndex

__all__ = ["quat_to_matrix", "yaw_of", "foot_positions", "foot_position_map", "terrain_heights",
           "observe"]


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices of unit quaternions (``jaxloco.frames.quat_to_rotation`` in numpy).

    Args:
      quat: ``(..., 4)`` unit quaternions ``(w, x, y, z)``, base to world.

    Returns:
      ``(..., 3, 3)`` float64 ``R`` with ``W_v = R B_v``.
    """
    w, x, y, z = np.moveaxis(np.asarray(quat, np.float64), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def yaw_of(quat: np.ndarray) -> np.ndarray:
    """Heading of the base's x axis in the world xy plane (``jaxloco.frames.yaw_of``).

    Args:
      quat: ``(..., 4)`` unit quaternions ``(w, x, y, z)``.

    Returns:
      ``(...)`` rad in ``(-pi, pi]``.
    """
    w, x, y, z = np.moveaxis(np.asarray(quat, np.float64), -1, 0)
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def foot_positions(q: np.ndarray, spec: PolicySpec) -> np.ndarray:
    """Forward kinematics of the legs (the chain of ``jaxloco.kinematics``, in numpy).

    Args:
      q: ``(..., 12)`` rad, joint angles FR, FL, RR, RL x (hip abduction, thigh, calf).
      spec: supplies the legs' geometry (hips, offsets, lengths), m.

    Returns:
      ``(..., 4, 3)`` m, ``B_p_feet``: foot sphere centres in the base frame, FR, FL, RR, RL.
    """
    q = np.asarray(q, np.float64).reshape(np.shape(q)[:-1] + (4, 3))
    a, t, c = q[..., 0], q[..., 1], q[..., 2]
    l1, l2 = spec.thigh_length, spec.calf_length
    x = -l1 * np.sin(t) - l2 * np.sin(t + c)
    y = np.broadcast_to(spec.thigh_offset * spec.sides, x.shape)
    z = -l1 * np.cos(t) - l2 * np.cos(t + c)
    ca, sa = np.cos(a), np.sin(a)
    return np.stack([x, ca * y - sa * z, sa * y + ca * z], -1) + spec.hips


def foot_position_map(Y_feet_xy: np.ndarray, spec: PolicySpec) -> np.ndarray:
    """The foot position map ``w exp(-|x_ij - foot|^2 / (2 sigma^2))`` on the scan grid.

    Args:
      Y_feet_xy: ``(..., 4, 2)`` m, feet FR, FL, RR, RL in the yaw frame.
      spec: supplies the grid axes ``xs``, ``ys`` and ``w``, ``sigma``.

    Returns:
      ``(..., 17, 11, 4)`` values in ``[0, w]``.
    """
    k = -0.5 / spec.footmap_sigma**2
    dx = spec.xs[:, None] - Y_feet_xy[..., None, :, 0]  # (..., 17, 4)
    dy = spec.ys[:, None] - Y_feet_xy[..., None, :, 1]  # (..., 11, 4)
    return spec.footmap_weight * np.exp(k * dx * dx)[..., :, None, :] * np.exp(
        k * dy * dy)[..., None, :, :]


def terrain_heights(
    model: mujoco.MjModel, data: mujoco.MjData, index: WorldIndex, W_xy: np.ndarray,
    method: str = "bilinear",
) -> np.ndarray:
    """Terrain height under world points: the environment's sampling, or vertical ray casts.

    ``"bilinear"`` (default) interpolates the heightfield's nodes bilinearly, clamped to its edge,
    as ``jaxloco.terrain.sample_heights`` reads the environment's height array: the height scan
    and the base-contact test then equal the environment's. ``"rays"`` casts ``mujoco.mj_ray``
    down from ``index.ray_top`` against the terrain's geom group only (the robot is invisible to
    it): MuJoCo's triangulated surface, what C MuJoCo collides with. The two agree at the nodes,
    along cell edges and on every plane; they differ inside a cell whose four corners are not
    coplanar (a stone's or an obstacle's corner: up to the height of the step).

    Args:
      model, data: the world (``data``'s geom poses are read by the rays: call after a step or
        forward).
      index: the world's :class:`WorldIndex`.
      W_xy: ``(N, 2)`` m, world frame.
      method: ``"bilinear"`` or ``"rays"``.

    Returns:
      ``(N,)`` m, world heights; with rays, a ray that misses the terrain (off the heightfield)
      reads 0, the border's height.

    Raises:
      ValueError: an unknown ``method``.
    """
    W_xy = np.asarray(W_xy, np.float64).reshape(-1, 2)
    if method == "bilinear":
        return _bilinear(index, W_xy)
    if method != "rays":
        raise ValueError(f"terrain_heights: argument 'method' is {method!r}; expected "
                         "'bilinear' or 'rays'")
    out = np.zeros(W_xy.shape[0])
    down = np.array([0.0, 0.0, -1.0])
    group = index.geomgroup
    geomid = np.zeros(1, np.int32)
    top = index.ray_top
    for i, (x, y) in enumerate(W_xy):
        d = mujoco.mj_ray(model, data, np.array([x, y, top]), down, group, 1, -1, geomid)
        out[i] = top - d if d >= 0 else 0.0
    return out


def _bilinear(index: WorldIndex, W_xy: np.ndarray) -> np.ndarray:
    """``jaxloco.terrain.sample_heights``' bilinear interpolation on the world's nodes, numpy."""
    h = index.terrain_z
    nx, ny = h.shape
    if nx < 2 or ny < 2:
        return np.full(W_xy.shape[0], h[0, 0])
    f = (W_xy - index.terrain_origin) / index.terrain_spacing
    fx = np.clip(f[:, 0], 0.0, nx - 1)
    fy = np.clip(f[:, 1], 0.0, ny - 1)
    i0 = np.clip(np.floor(fx).astype(np.int64), 0, nx - 2)
    j0 = np.clip(np.floor(fy).astype(np.int64), 0, ny - 2)
    tx, ty = fx - i0, fy - j0
    return ((1 - tx) * (1 - ty) * h[i0, j0] + tx * (1 - ty) * h[i0 + 1, j0]
            + (1 - tx) * ty * h[i0, j0 + 1] + tx * ty * h[i0 + 1, j0 + 1])


def _command_obs(spec: PolicySpec, W_command: np.ndarray, yaw: float) -> np.ndarray:
    cmd = np.asarray(W_command, np.float64).copy()
    if spec.heading is not None:
        err = (cmd[2] - yaw + math.pi) % (2 * math.pi) - math.pi
        cmd[2] = np.clip(spec.heading_gain * err, *spec.yaw_rate)
    if spec.command_mode == "global":
        c, s = math.cos(yaw), math.sin(yaw)
        cmd[:2] = [c * cmd[0] + s * cmd[1], -s * cmd[0] + c * cmd[1]]
    return cmd


def observe(
    spec: PolicySpec,
    index: WorldIndex,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    W_command: np.ndarray,
    last_action: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One robot's observation as ``jaxloco.env`` builds it (no noise), from ``MjData``.

    Args:
      spec, index: the policy's settings and the world's ids.
      model, data: the world, after ``mj_step`` or ``mj_forward``.
      W_command: ``(3,)`` the stored command (world-frame ``vx, vy`` m/s and yaw rate rad/s in
        global mode; base frame in local mode; third entry a heading, rad, with heading commands).
      last_action: ``(12,)`` the previous (clipped) action.

    Returns:
      ``proprio (48,)``, ``scan_xyz (17, 11, 3)`` m (yaw frame, z = terrain - base height),
      ``footmap (17, 11, 4)``, float32.
    """
    qpos, qvel = data.qpos, data.qvel
    quat = qpos[3:7]
    R = quat_to_matrix(quat)
    yaw = float(yaw_of(quat))
    B_v = R.T @ qvel[0:3]
    B_w = qvel[3:6]
    B_g = R.T @ np.array([0.0, 0.0, -1.0])
    q, qd = qpos[index.qpos_adr], qvel[index.qvel_adr]
    lin, ang, dof_pos, dof_vel = spec.scales
    proprio = np.concatenate([
        B_v * lin, B_w * ang, B_g, _command_obs(spec, W_command, yaw) * spec.command_scale,
        (q - spec.q_default) * dof_pos, qd * dof_vel, np.asarray(last_action, np.float64),
    ])
    c, s = math.cos(yaw), math.sin(yaw)
    gx, gy = np.meshgrid(spec.xs, spec.ys, indexing="ij")  # (17, 11) yaw frame
    W_xy = np.stack([qpos[0] + c * gx - s * gy, qpos[1] + s * gx + c * gy], -1)
    z = terrain_heights(model, data, index, W_xy.reshape(-1, 2)).reshape(gx.shape) - qpos[2]
    scan = np.stack([gx, gy, z], -1)
    W_feet = foot_positions(q, spec) @ R.T  # (4, 3) relative to the base, world axes
    Y_feet_xy = np.stack([c * W_feet[:, 0] + s * W_feet[:, 1],
                          -s * W_feet[:, 0] + c * W_feet[:, 1]], -1)
    fmap = foot_position_map(Y_feet_xy, spec)
    return proprio.astype(np.float32), scan.astype(np.float32), fmap.astype(np.float32)
