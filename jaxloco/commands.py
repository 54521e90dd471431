"""Velocity commands: sampling, and the paper's global velocity tracking.

A command is ``[vx, vy, yaw_rate]`` (m/s, m/s, rad/s). Two modes:

* ``"global"`` (the paper, section "Global Velocity Tracking"): the linear velocity is sampled
  in the world frame and held; each step the policy sees it in the robot's heading frame,
  ``c_t = [R(yaw)^T W_v_cmd ; w_cmd]``. Turning away from the commanded direction changes the
  base-frame command, so the robot cannot collect the tracking reward by walking around
  difficult terrain.
* ``"local"`` (legged_gym's default): the sampled command is already base-frame and is observed
  as is.

The rotation is the heading (yaw) only, not the full base orientation: commands are horizontal,
and roll or pitch of the trunk should not shrink them. The yaw rate is about the world z axis
and is the same in both frames.

Heading commands (legged_gym's ``heading_command``; off in ``CommandConfig()``, on in
``EnvConfig()``'s default and so in training): the third component is then a target heading (rad,
world frame) instead of a yaw rate, and the yaw rate the policy sees and is rewarded for is
``clip(heading_gain * wrap(heading - yaw))`` (:func:`resolve_heading`). With directly sampled yaw
rates and world-frame velocities the robot chooses its own heading; our flat and curriculum runs
settled on facing away from the command (the running mean of the observed forward command was -0.48
m/s, RESULTS.md). A commanded heading keeps the command's direction in the robot's frame as uniform
as it was sampled.
"""

from __future__ import annotations

import dataclasses
import math
import operator
from typing import Literal, get_args

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import _validate, frames

__all__ = [
    "CommandMode",
    "MODES",
    "CommandConfig",
    "PAPER_COMMANDS",
    "sample_command",
    "resample_where",
    "world_to_local_command",
    "local_to_world_command",
    "command_observation",
    "wrap_angle",
    "resolve_heading",
    "command_direction_flags",
]

CommandMode = Literal["global", "local"]
"""A command mode: ``"global"`` (world-frame command, the paper) or ``"local"`` (base frame)."""

MODES: tuple[str, ...] = get_args(CommandMode)
"""The command modes: ``"global"`` (world-frame command, the paper) or ``"local"`` (base frame)."""


def _check_mode(fn: str, mode: str) -> str:
    if mode not in MODES:
        raise ValueError(f"{fn}: argument 'mode' must be one of {MODES}; got {mode!r}")
    return mode


@dataclasses.dataclass(frozen=True)
class CommandConfig:
    """How commands are sampled and read (hashable: usable as a static argument of ``jit``).

    Defaults follow legged_gym's ``LeggedRobotCfg.commands`` (ranges ``lin_vel_x = lin_vel_y =
    [-1, 1]`` m/s, ``ang_vel_yaw = [-1, 1]`` rad/s, ``resampling_time = 10`` s, and
    ``_resample_commands`` zeroing linear commands of norm ``<= 0.2`` m/s), the framework the paper
    trains in; the paper does not list its ranges. By default the yaw rate is sampled directly,
    as legged_gym does with ``heading_command = False``; ``heading`` turns on its heading mode
    (legged_gym's default), where the yaw rate follows a sampled target heading.

    Every range must be two finite numbers with ``low <= high`` and every number finite;
    otherwise construction raises ``ValueError`` (``TypeError`` for a scalar that is not a number)
    naming the field, so a sampled command is always finite.

    Attributes:
      lin_vel_x: ``(low, high)`` m/s, forward velocity (world x in global mode, base x in local).
      lin_vel_y: ``(low, high)`` m/s, lateral velocity.
      yaw_rate: ``(low, high)`` rad/s, turning rate about the vertical axis.
      mode: ``"global"`` (the paper) or ``"local"``.
      resampling_time: s, how long a command is held before the environment draws a new one.
      zero_below: m/s; a sampled linear command with ``|(vx, vy)| <= zero_below`` is set to
        ``(0, 0)`` so that the robot also learns to stand (legged_gym: 0.2). ``0`` disables it. The
        yaw rate is never zeroed.
      heading: ``(low, high)`` rad, or ``None`` (default). When set, the command's third
        component is a target heading sampled in this range (legged_gym: ``(-pi, pi)``) and the
        yaw-rate command follows from it (:func:`resolve_heading`), clipped to ``yaw_rate``.
      heading_gain: 1/s, yaw-rate command per radian of heading error (legged_gym: 0.5).
      heading_along_velocity: with heading commands in ``"global"`` mode, the probability
        (``0..1``) that a sampled command's target heading is the direction of its own linear
        velocity, ``atan2(vy, vx)`` in the world frame, so that the robot is asked to walk
        forward (the evaluation protocol's case); otherwise, and for a zeroed linear command,
        the heading is drawn from ``heading``. ``0`` (default) draws every heading independently
        of the velocity (legged_gym).
    """

    lin_vel_x: tuple[float, float] = (-1.0, 1.0)
    lin_vel_y: tuple[float, float] = (-1.0, 1.0)
    yaw_rate: tuple[float, float] = (-1.0, 1.0)
    mode: CommandMode = "global"
    resampling_time: float = 10.0
    zero_below: float = 0.2
    heading: tuple[float, float] | None = None
    heading_gain: float = 0.5
    heading_along_velocity: float = 0.0

    def __post_init__(self) -> None:
        fn = "CommandConfig"
        names = ("lin_vel_x", "lin_vel_y", "yaw_rate")
        names += ("heading",) if self.heading is not None else ()
        for name in names:
            # finite bounds: an infinite one would be sampled as inf (or NaN), silently
            rng = _validate.finite_range(fn, name, getattr(self, name))
            with np.errstate(over="ignore", invalid="ignore"):
                span = np.float32(rng[1]) - np.float32(rng[0])
            if not np.isfinite(span):
                raise ValueError(
                    f"{fn}: argument '{name}' must be (low, high) with high - low finite in "
                    f"float32, in which commands are sampled; got {getattr(self, name)!r}"
                )
            object.__setattr__(self, name, rng)
        _check_mode(fn, self.mode)
        for name in ("resampling_time", "heading_gain"):
            object.__setattr__(self, name, _validate.finite_positive(fn, name, getattr(self, name)))
        zero_below = _validate.real(fn, "zero_below", self.zero_below)
        if not (zero_below >= 0 and math.isfinite(zero_below)):
            raise ValueError(
                f"{fn}: argument 'zero_below' must be >= 0 and finite; got {self.zero_below!r}"
            )
        object.__setattr__(self, "zero_below", zero_below)
        share = _validate.real(fn, "heading_along_velocity", self.heading_along_velocity)
        if not 0.0 <= share <= 1.0:
            raise ValueError(
                f"{fn}: argument 'heading_along_velocity' must be in [0, 1]; got "
                f"{self.heading_along_velocity!r}"
            )
        if share > 0 and (self.heading is None or self.mode != "global"):
            raise ValueError(
                f"{fn}: argument 'heading_along_velocity' = {share} needs heading commands "
                f"(heading=(low, high)) in 'global' mode; got heading={self.heading!r}, "
                f"mode={self.mode!r}"
            )
        object.__setattr__(self, "heading_along_velocity", share)

    @property
    def low(self) -> tuple[float, float, float]:
        """Lower bounds of the sampled ``(vx, vy, yaw_rate or heading)``."""
        third = self.heading if self.heading else self.yaw_rate
        return (self.lin_vel_x[0], self.lin_vel_y[0], third[0])

    @property
    def high(self) -> tuple[float, float, float]:
        """Upper bounds of the sampled ``(vx, vy, yaw_rate or heading)``."""
        third = self.heading if self.heading else self.yaw_rate
        return (self.lin_vel_x[1], self.lin_vel_y[1], third[1])


PAPER_COMMANDS = CommandConfig()
"""Global velocity tracking with legged_gym's ranges and directly sampled yaw rates (the paper's
commands; training adds heading commands, ``EnvConfig.commands``)."""


def _batch_shape(fn: str, shape) -> tuple[int, ...]:
    """``shape`` (an int or a sequence of ints, each >= 0) as a tuple, checked before tracing."""
    try:
        dims = (operator.index(shape),) if not hasattr(shape, "__iter__") else tuple(
            operator.index(d) for d in shape
        )
    except TypeError:
        dims = None
    if dims is None or any(d < 0 for d in dims):
        raise ValueError(
            f"{fn}: argument 'shape' must be an int >= 0 or a tuple of them; got {shape!r}"
        )
    return dims


def sample_command(
    key: jax.Array, config: CommandConfig = PAPER_COMMANDS, shape: int | tuple[int, ...] = ()
) -> jnp.ndarray:
    """Draw commands uniformly from the configured ranges.

    Each component is independent and uniform on ``[low, high]`` (``low == high`` gives that
    constant). Then the linear part is zeroed where ``|(vx, vy)| <= config.zero_below``; the
    zeroed command may lie outside the ranges if they exclude 0. The distribution is the same
    in both modes; the mode only says which frame the result is in.

    Example::

      >>> sample_command(jax.random.key(0), shape=(4096,)).shape   # world frame
      (4096, 3)

    Args:
      key: a PRNG key; the same key gives the same commands.
      config: ranges, mode and zeroing threshold (a Python constant; its ranges are finite,
        ``CommandConfig`` checks them, so the samples are always finite).
      shape: batch shape of the result (an int ``n`` means ``(n,)``; every size >= 0); static
        under ``jit``.

    Returns:
      ``(*shape, 3)`` float32 ``[vx, vy, yaw_rate]`` (m/s, m/s, rad/s): world frame in
      ``"global"`` mode (``W_cmd``), base frame in ``"local"`` mode (``B_cmd``). With heading
      commands the third component is the target heading (rad, world frame) instead.

    Raises:
      ValueError: a negative or non-integer size in ``shape``.
    """
    shape = _batch_shape("sample_command", shape)
    low = jnp.asarray(config.low, jnp.float32)
    high = jnp.asarray(config.high, jnp.float32)
    if config.heading_along_velocity > 0:  # a second draw only then: other configs unchanged
        key, key_along = jax.random.split(key)
    u = jax.random.uniform(key, shape + (3,), jnp.float32)
    cmd = jnp.clip(low + u * (high - low), low, high)
    if config.zero_below > 0:
        keep = jnp.linalg.norm(cmd[..., :2], axis=-1, keepdims=True) > config.zero_below
        cmd = jnp.concatenate([jnp.where(keep, cmd[..., :2], 0.0), cmd[..., 2:]], axis=-1)
    if config.heading_along_velocity > 0:
        moving = jnp.any(cmd[..., :2] != 0.0, axis=-1)
        along = jax.random.bernoulli(key_along, config.heading_along_velocity, shape) & moving
        ahead = jnp.arctan2(cmd[..., 1], cmd[..., 0])
        cmd = cmd.at[..., 2].set(jnp.where(along, ahead, cmd[..., 2]))
    return cmd


def resample_where(
    key: jax.Array,
    command: jnp.ndarray,
    mask: jnp.ndarray,
    config: CommandConfig = PAPER_COMMANDS,
) -> jnp.ndarray:
    """Replace the commands where ``mask`` is true with fresh samples (e.g. every
    ``config.resampling_time`` s, or on reset).

    Args:
      key: a PRNG key.
      command: ``(..., 3)`` the current commands, in the mode's frame.
      mask: ``(...)`` bool, broadcastable to ``command``'s batch shape.
      config: as for ``sample_command``.

    Returns:
      ``(..., 3)`` new commands where ``mask``, the old ones elsewhere.
    """
    command = _validate.trailing("resample_where", "command", command, (3,))
    mask = jnp.asarray(mask)
    batch = _validate.broadcast_batch("resample_where", command=(command, 1), mask=(mask, 0))
    if batch != command.shape[:-1]:
        raise ValueError(
            f"resample_where: argument 'mask' has shape {tuple(mask.shape)}; expected a shape "
            f"broadcastable to {command.shape[:-1]}"
        )
    fresh = sample_command(key, config, command.shape[:-1])
    return jnp.where(mask[..., None], fresh, command)


def wrap_angle(angle: jnp.ndarray) -> jnp.ndarray:
    """An angle wrapped into ``[-pi, pi)``.

    Args:
      angle: ``(...)`` rad.

    Returns:
      ``(...)`` rad, ``angle`` plus a whole number of turns, in ``[-pi, pi)``.
    """
    angle = jnp.asarray(angle)
    return jnp.mod(angle + jnp.pi, 2.0 * jnp.pi) - jnp.pi


def resolve_heading(
    cmd: jnp.ndarray, yaw: jnp.ndarray, config: CommandConfig = PAPER_COMMANDS
) -> jnp.ndarray:
    """The stored command with its third component as a yaw rate.

    Without heading commands (``config.heading is None``) the stored command already holds the
    yaw rate and is returned as it is. With them, its third component is the target heading and
    the yaw rate is ``clip(config.heading_gain * wrap_angle(heading - yaw), *config.yaw_rate)``:
    turn the short way towards the heading, at most as fast as the yaw-rate range allows
    (legged_gym's ``heading_command``).

    Example::

      >>> cfg = CommandConfig(heading=(-jnp.pi, jnp.pi))
      >>> out = resolve_heading(jnp.array([1.0, 0.0, 1.0]), 0.2, cfg)   # 0.8 rad to turn, left
      >>> [round(x, 4) for x in out.tolist()]
      [1.0, 0.0, 0.4]

    Args:
      cmd: ``(..., 3)`` the stored ``[vx, vy, yaw_rate or heading]`` (either mode's frame).
      yaw: ``(...)`` rad, the base heading; batch axes broadcast with ``cmd``'s.
      config: the command config (a Python constant).

    Returns:
      ``(..., 3)`` ``[vx, vy, yaw_rate]`` in the stored command's frame (rad/s).

    Raises:
      ValueError: ``cmd``'s last axis is not 3, or the batch axes do not broadcast.
    """
    cmd = _validate.trailing("resolve_heading", "cmd", cmd, (3,))
    if config.heading is None:
        return cmd
    yaw = jnp.asarray(yaw)
    batch = _validate.broadcast_batch("resolve_heading", cmd=(cmd, 1), yaw=(yaw, 0))
    dtype = jnp.result_type(cmd.dtype, yaw.dtype, jnp.float32)
    cmd = jnp.broadcast_to(cmd.astype(dtype), batch + (3,))
    rate = config.heading_gain * wrap_angle(cmd[..., 2] - yaw.astype(dtype))
    rate = jnp.clip(rate, config.yaw_rate[0], config.yaw_rate[1])
    return jnp.concatenate([cmd[..., :2], rate[..., None]], axis=-1)


def _rotate_command(fn: str, cmd, yaw, inverse: bool) -> jnp.ndarray:
    cmd = _validate.trailing(fn, "cmd", cmd, (3,))
    yaw = jnp.asarray(yaw)
    batch = _validate.broadcast_batch(fn, cmd=(cmd, 1), yaw=(yaw, 0))
    dtype = jnp.result_type(cmd.dtype, yaw.dtype, jnp.float32)
    cmd = jnp.broadcast_to(cmd.astype(dtype), batch + (3,))
    yaw = jnp.broadcast_to(yaw.astype(dtype), batch)
    rot = frames.world_to_yaw_xy if inverse else frames.yaw_to_world_xy
    return jnp.concatenate([rot(cmd[..., :2], yaw), cmd[..., 2:]], axis=-1)


def world_to_local_command(cmd: jnp.ndarray, yaw: jnp.ndarray) -> jnp.ndarray:
    """The paper's global velocity tracking: ``c_t = [Rz(yaw)^T W_v_cmd ; w_cmd]``.

    Example::

      >>> B_cmd = world_to_local_command(jnp.array([1.0, 0.0, 0.3]), jnp.pi / 2)   # facing +y
      >>> [round(x, 4) + 0.0 for x in B_cmd.tolist()]   # + 0.0: -0.0 (a rounded -4e-8) prints 0.0
      [0.0, -1.0, 0.3]

    Args:
      cmd: ``W_cmd``, ``(..., 3)`` world-frame ``[vx, vy, yaw_rate]`` (m/s, m/s, rad/s).
      yaw: ``(...)`` rad, the base heading (``frames.yaw_of(quat)``); batch axes broadcast with
        ``cmd``'s.

    Returns:
      ``B_cmd``, ``(..., 3)`` the command in the yaw-aligned base frame (what the policy and the
      tracking reward use); the linear part keeps its norm, the yaw rate is unchanged.

    Raises:
      ValueError: ``cmd``'s last axis is not 3, or the batch axes do not broadcast.
    """
    return _rotate_command("world_to_local_command", cmd, yaw, inverse=True)


def local_to_world_command(cmd: jnp.ndarray, yaw: jnp.ndarray) -> jnp.ndarray:
    """Inverse of ``world_to_local_command``: ``[Rz(yaw) B_v_cmd ; w_cmd]``.

    Args:
      cmd: ``B_cmd``, ``(..., 3)`` base-frame ``[vx, vy, yaw_rate]`` (m/s, m/s, rad/s).
      yaw: ``(...)`` rad, the base heading; batch axes broadcast with ``cmd``'s.

    Returns:
      ``W_cmd``, ``(..., 3)`` the command in the world frame.

    Raises:
      ValueError: ``cmd``'s last axis is not 3, or the batch axes do not broadcast.
    """
    return _rotate_command("local_to_world_command", cmd, yaw, inverse=False)


def command_observation(
    cmd: jnp.ndarray, yaw: jnp.ndarray, mode: CommandMode = "global"
) -> jnp.ndarray:
    """The base-frame command the policy observes, whichever frame the stored command is in.

    Args:
      cmd: ``(..., 3)`` the stored command ``[vx, vy, yaw_rate]``: world frame in ``"global"``
        mode, base frame in ``"local"`` mode.
      yaw: ``(...)`` rad, the base heading; batch axes broadcast with ``cmd``'s (ignored except
        for broadcasting in ``"local"`` mode).
      mode: ``"global"`` or ``"local"`` (``CommandConfig.mode``; a Python string).

    Returns:
      ``(..., 3)`` base-frame command ``[vx, vy, yaw_rate]``.

    Raises:
      ValueError: an unknown ``mode``, a wrong ``cmd`` shape, or batch axes that do not broadcast.
    """
    _check_mode("command_observation", mode)
    if mode == "global":
        return _rotate_command("command_observation", cmd, yaw, inverse=True)
    cmd = _validate.trailing("command_observation", "cmd", cmd, (3,))
    yaw = jnp.asarray(yaw)
    batch = _validate.broadcast_batch("command_observation", cmd=(cmd, 1), yaw=(yaw, 0))
    return jnp.broadcast_to(cmd, batch + (3,))


def command_direction_flags(
    B_cmd_xy: jnp.ndarray, half_angle: float = math.pi / 4
) -> tuple[jnp.ndarray, jnp.ndarray]:
    """Whether a base-frame velocity command points ahead of the robot, or behind it.

    The probe of the heading habit (RESULTS.md): with uniformly sampled commands and headings,
    each flag is true for about ``half_angle / pi`` of the samples (a quarter at 45 degrees); a
    policy that turns its back to its commands drives "behind" up and "ahead" down.

    Args:
      B_cmd_xy: ``(..., 2)`` m/s, the linear command in the base frame (x forward).
      half_angle: rad, the half-width of each cone around +x and -x.

    Returns:
      ``(ahead, behind)``, ``(...)`` bool: the command's direction is within ``half_angle`` of
      +x (-x). A zero command is neither.

    Example:
      >>> ahead, behind = command_direction_flags(jnp.array([[1.0, 0.2], [-1.0, 0.0], [0., 0.]]))
      >>> ahead.tolist(), behind.tolist()
      ([True, False, False], [False, True, False])
    """
    B_cmd_xy = _validate.trailing("command_direction_flags", "B_cmd_xy", B_cmd_xy, (2,))
    x, y = B_cmd_xy[..., 0], B_cmd_xy[..., 1]
    moving = (x != 0) | (y != 0)
    c = math.cos(half_angle)
    norm = jnp.sqrt(jnp.where(moving, x * x + y * y, 1.0))
    return moving & (x >= c * norm), moving & (-x >= c * norm)
