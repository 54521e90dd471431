"""The numbers of ``policy.json`` as arrays: :class:`PolicySpec` (numpy, no JAX)."""

from __future__ import annotations

import dataclasses

import numpy as np

from jaxloco import deployment

__all__ = ["PolicySpec"]


@dataclasses.dataclass(frozen=True)
class PolicySpec:
    """The numbers of ``policy.json`` as arrays (the format of ``jaxloco.deployment``; the keys:
    ``jaxloco.export.policy_metadata``).

    Attributes:
      q_default: ``(12,)`` rad, default joint angles (FR, FL, RR, RL x hip, thigh, calf).
      action_scale: rad per action unit.
      action_clip: actions are clipped to ``+-action_clip``.
      kp, kd: PD gains, N m / rad and N m s / rad.
      torque_limits: ``(12,)`` N m.
      sim_dt: s, physics step; ``substeps`` physics steps per control step.
      scales: ``(lin_vel, ang_vel, dof_pos, dof_vel)`` observation scales.
      command_scale: ``(3,)`` scales of the observed command.
      command_mode: ``"global"`` (world-frame command) or ``"local"``.
      heading: ``None`` or the heading range (heading commands; then ``heading_gain`` 1/s and
        the yaw-rate clip ``yaw_rate``).
      xs, ys: ``(17,)``, ``(11,)`` m, the scan grid's axes in the yaw frame.
      footmap_weight, footmap_sigma: the foot map's peak and width (m).
      hips: ``(4, 3)`` m, hip joints in the base frame; ``sides`` ``(4,)``; ``thigh_offset``,
        ``thigh_length``, ``calf_length`` m.
      start_height: m, trunk height above the ground at spawn.
      max_tilt: rad, a larger tilt counts as a fall.
      trunk_contact_grid: ``(nx, ny)`` the trunk's base-contact test points (the environment's
        ``EnvConfig.trunk_contact_grid``; ``(5, 3)``, its default, for a ``policy.json`` written
        before the key).
      joint_names, actuator_names: the 12 joints and actuators in order.
    """

    q_default: np.ndarray
    action_scale: float
    action_clip: float
    kp: float
    kd: float
    torque_limits: np.ndarray
    sim_dt: float
    substeps: int
    scales: tuple[float, float, float, float]
    command_scale: np.ndarray
    command_mode: str
    heading: tuple[float, float] | None
    heading_gain: float
    yaw_rate: tuple[float, float]
    xs: np.ndarray
    ys: np.ndarray
    footmap_weight: float
    footmap_sigma: float
    hips: np.ndarray
    sides: np.ndarray
    thigh_offset: float
    thigh_length: float
    calf_length: float
    start_height: float
    max_tilt: float
    trunk_contact_grid: tuple[int, int]
    joint_names: tuple[str, ...]
    actuator_names: tuple[str, ...]

    @property
    def dt(self) -> float:
        """Control period, s."""
        return self.sim_dt * self.substeps

    @classmethod
    def from_metadata(cls, meta: dict) -> PolicySpec:
        """Read the dict of ``policy.json``.

        Args:
          meta: the dict (``json.loads`` of the file, or ``jaxloco.export.policy_metadata``).

        Returns:
          The :class:`PolicySpec`.

        Raises:
          ValueError: ``meta`` is not a :data:`jaxloco.deployment.FORMAT` dict.
        """
        deployment.check_metadata(meta, "PolicySpec")
        s, c, g, fm = meta["obs_scales"], meta["command"], meta["leg_geometry"], meta["footmap"]
        f32 = lambda x: np.asarray(x, np.float64)  # noqa: E731
        return cls(
            q_default=f32(meta["default_joint_angles"]),
            action_scale=float(meta["action_scale"]),
            action_clip=float(meta["action_clip"]),
            kp=float(meta["kp"]),
            kd=float(meta["kd"]),
            torque_limits=f32(meta["torque_limits"]),
            sim_dt=float(meta["sim_dt"]),
            substeps=int(meta["substeps"]),
            scales=(s["lin_vel"], s["ang_vel"], s["dof_pos"], s["dof_vel"]),
            command_scale=f32(s["command"]),
            command_mode=c["mode"],
            heading=None if c["heading"] is None else tuple(c["heading"]),
            heading_gain=float(c["heading_gain"]),
            yaw_rate=tuple(c["yaw_rate"]),
            xs=f32(meta["scan_grid"]["xs"]),
            ys=f32(meta["scan_grid"]["ys"]),
            footmap_weight=float(fm["weight"]),
            footmap_sigma=float(fm["sigma"]),
            hips=f32(g["hip_positions"]),
            sides=f32(g["sides"]),
            thigh_offset=float(g["thigh_offset"]),
            thigh_length=float(g["thigh_length"]),
            calf_length=float(g["calf_length"]),
            start_height=float(meta["start_height"]),
            max_tilt=float(meta["max_tilt"]),
            trunk_contact_grid=tuple(int(n) for n in meta.get("trunk_contact_grid", (5, 3))),
            joint_names=tuple(meta["joint_names"]),
            actuator_names=tuple(meta["actuator_names"]),
        )
