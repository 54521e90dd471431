"""Running a policy in C MuJoCo: the PD law, the fall test, resets, the lockstep
:class:`Simulation` of ``N`` robots, headless runs, the viewer and videos (no JAX)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from jaxloco.play._observe import observe, terrain_heights, yaw_of
from jaxloco.play._spec import PolicySpec
from jaxloco.play._world import WorldIndex, player_model, world_index
from jaxloco.policy import Policy

__all__ = ["pd_torque", "trunk_test_points", "fall_state", "leg_touch", "reset_data", "Simulation",
           "run_headless", "run_viewer", "write_video"]


def pd_torque(spec: PolicySpec, action: np.ndarray, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """The PD law of ``jaxloco.robot.pd_torque`` with the nominal gains, in numpy.

    Args:
      spec: supplies ``q_default``, ``action_scale``, ``kp``, ``kd``, ``torque_limits``.
      action: ``(12,)`` the (clipped) policy action.
      q: ``(12,)`` rad, measured joint angles.
      qd: ``(12,)`` rad/s, measured joint velocities.

    Returns:
      ``(12,)`` N m, clipped to the torque limits.
    """
    tau = spec.kp * (spec.q_default + spec.action_scale * action - q) - spec.kd * qd
    return np.clip(tau, -spec.torque_limits, spec.torque_limits)


def trunk_test_points(half_extents: np.ndarray, grid: tuple[int, int]) -> np.ndarray:
    """The environment's base-contact test points of the trunk box, in the trunk frame.

    A grid of ``nx x ny`` points over the box's underside (its corners included) and the box's 4
    top corners: the points ``jaxloco.env`` tests against the terrain (``EnvConfig.
    trunk_contact_grid``), in numpy.

    Args:
      half_extents: ``(3,)`` m, the trunk box's half sizes.
      grid: ``(nx, ny)`` points along the box's x and y.

    Returns:
      ``(nx * ny + 4, 3)`` m.
    """
    hx, hy, hz = np.asarray(half_extents, np.float64)
    nx, ny = grid
    bottom = [[x, y, -hz] for x in np.linspace(-hx, hx, nx) for y in np.linspace(-hy, hy, ny)]
    top = [[sx * hx, sy * hy, hz] for sx in (-1, 1) for sy in (-1, 1)]
    return np.array(bottom + top)


def fall_state(
    model: mujoco.MjModel, data: mujoco.MjData, index: WorldIndex, spec: PolicySpec
) -> str | None:
    """Whether the robot has fallen, and why: the environment's termination, in C MuJoCo.

    The tests of ``jaxloco.env``'s termination, so that a fall here is a failure of the
    evaluation protocol there: a trunk test point (:func:`trunk_test_points`, the grid
    ``spec.trunk_contact_grid``) below the terrain (the base contact), or a tilt beyond
    ``max_tilt``. A hip or thigh touching the terrain is no fall (the environment does not end
    an episode for it; training only penalises it): :func:`leg_touch` reports it.

    Args:
      model, data: the world (after a step or ``mj_forward``).
      index: the world's :class:`WorldIndex`.
      spec: supplies ``max_tilt`` and ``trunk_contact_grid``.

    Returns:
      ``None`` (standing), ``"trunk"`` (a trunk test point below the terrain) or ``"tilt"``
      (the base tilted beyond ``max_tilt``).
    """
    R = data.xmat[index.trunk_body].reshape(3, 3)
    W_points = data.xpos[index.trunk_body] + trunk_test_points(
        index.trunk_half_extents, spec.trunk_contact_grid) @ R.T
    if np.any(W_points[:, 2] < terrain_heights(model, data, index, W_points[:, :2])):
        return "trunk"
    if math.acos(float(np.clip(R[2, 2], -1.0, 1.0))) > spec.max_tilt:
        return "tilt"
    return None


def leg_touch(model: mujoco.MjModel, data: mujoco.MjData, index: WorldIndex) -> str | None:
    """Whether a hip or a thigh touches the terrain (a diagnostic; no fall, see :func:`fall_state`).

    Args:
      model, data: the world (after a step or ``mj_forward``).
      index: the world's :class:`WorldIndex`.

    Returns:
      ``None``, ``"hip"`` (a hip sphere within its radius of the terrain) or ``"thigh"`` (a point
      of a thigh capsule, its ends or its centre, within its radius of the terrain).
    """
    hips = data.geom_xpos[index.hip_geoms]
    r_hip = model.geom_size[index.hip_geoms, 0]
    th_c = data.geom_xpos[index.thigh_geoms]
    th_axis = data.geom_xmat[index.thigh_geoms].reshape(4, 3, 3)[:, :, 2]
    half = model.geom_size[index.thigh_geoms, 1][:, None]
    thighs = np.concatenate([th_c - half * th_axis, th_c, th_c + half * th_axis])
    r_thigh = np.tile(model.geom_size[index.thigh_geoms, 0], 3)
    points = np.concatenate([hips, thighs])
    gap = points[:, 2] - terrain_heights(model, data, index, points[:, :2]) - np.concatenate(
        [r_hip, r_thigh])
    if np.any(gap[:4] < 0):
        return "hip"
    if np.any(gap[4:] < 0):
        return "thigh"
    return None


def reset_data(
    model: mujoco.MjModel, data: mujoco.MjData, index: WorldIndex, spec: PolicySpec,
    W_spawn: np.ndarray, yaw: float = 0.0, qpos: np.ndarray | None = None,
) -> None:
    """Put a robot at its spawn pose, at rest, and run ``mj_forward``.

    Args:
      model, data: the world and the robot's ``MjData`` (reset).
      index, spec: the world's ids and the policy's settings.
      W_spawn: ``(3,)`` m, the ground point to spawn above (base at ``+ start_height``).
      yaw: rad, the heading (the evaluation's: 0, facing +x).
      qpos: ``(nq,)`` a whole ``qpos`` to use instead (then ``W_spawn`` and ``yaw`` are unused).
    """
    mujoco.mj_resetData(model, data)
    if qpos is None:
        qpos = model.qpos0.copy()
        qpos[0:3] = np.asarray(W_spawn, np.float64) + np.array([0.0, 0.0, spec.start_height])
        qpos[3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
        qpos[index.qpos_adr] = spec.q_default
    data.qpos[:] = qpos
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)


class Simulation:
    """``N`` robots in one world, stepped in lockstep, one batched policy call per control step.

    Each robot has its own ``MjData`` (robots do not see each other). A robot that falls is
    frozen (not stepped further) when ``stop_on_fall``. The robots step in
    :func:`player_model`'s copy of ``model`` (``self.model``): MuJoCo's native CCD off unless
    ``native_ccd``.

    Args:
      policy: the :class:`Policy`.
      spec: its :class:`PolicySpec`.
      model: the world.
      qpos0: ``(N, nq)`` initial ``qpos`` (e.g. from :func:`reset_data` or an MJX reset).
      W_commands: ``(N, 3)`` stored commands (see :func:`observe`).
      stop_on_fall: freeze fallen robots.
      native_ccd: collide with MuJoCo's native CCD, its default (see :func:`player_model`).
    """

    def __init__(self, policy: Policy, spec: PolicySpec, model: mujoco.MjModel,
                 qpos0: np.ndarray, W_commands: np.ndarray, stop_on_fall: bool = True,
                 native_ccd: bool = False):
        qpos0 = np.atleast_2d(np.asarray(qpos0, np.float64))
        if qpos0.shape[1] != model.nq:
            raise ValueError(f"Simulation: argument 'qpos0' has shape {qpos0.shape}; expected "
                             f"(N, {model.nq})")
        model = player_model(model, native_ccd)
        self.policy, self.spec, self.model = policy, spec, model
        self.index = world_index(model, spec)
        self.n = qpos0.shape[0]
        self.datas = []
        for qp in qpos0:
            d = mujoco.MjData(model)
            reset_data(model, d, self.index, spec, qp[0:3], qpos=qp)
            self.datas.append(d)
        self.W_commands = np.broadcast_to(np.asarray(W_commands, np.float64), (self.n, 3)).copy()
        self.last_action = np.zeros((self.n, 12))
        self.start_xy = qpos0[:, 0:2].copy()
        self.fell: list[str | None] = [None] * self.n
        self.fall_time = np.full(self.n, np.nan)
        self.leg_touch: list[str | None] = [None] * self.n
        self.steps = 0
        self.stop_on_fall = stop_on_fall

    @property
    def time(self) -> float:
        """Seconds simulated."""
        return self.steps * self.spec.dt

    def observations(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(N, 48)``, ``(N, 17, 11, 3)``, ``(N, 17, 11, 4)`` of every robot now."""
        obs = [observe(self.spec, self.index, self.model, d, c, a)
               for d, c, a in zip(self.datas, self.W_commands, self.last_action, strict=True)]
        return tuple(np.stack(x) for x in zip(*obs, strict=True))

    def step(self) -> None:
        """One control step of every robot still standing (or of all without ``stop_on_fall``)."""
        spec, idx = self.spec, self.index
        actions = np.asarray(self.policy.act(*self.observations()), np.float64)
        actions = np.clip(actions, -spec.action_clip, spec.action_clip)
        for i, d in enumerate(self.datas):
            if self.stop_on_fall and self.fell[i] is not None:
                continue
            for _ in range(spec.substeps):
                d.ctrl[idx.actuator_ids] = pd_torque(spec, actions[i], d.qpos[idx.qpos_adr],
                                                     d.qvel[idx.qvel_adr])
                mujoco.mj_step(self.model, d)
            self.last_action[i] = actions[i]
            if self.fell[i] is None:
                why = fall_state(self.model, d, idx, spec)
                if why is not None or not np.all(np.isfinite(d.qpos)):
                    self.fell[i] = why or "non-finite"
                    self.fall_time[i] = (self.steps + 1) * spec.dt
            if self.leg_touch[i] is None and self.fell[i] is None:
                self.leg_touch[i] = leg_touch(self.model, d, idx)
        self.steps += 1

    def distances(self) -> np.ndarray:
        """``(N,)`` m, horizontal distance of each base from its start."""
        xy = np.stack([d.qpos[0:2] for d in self.datas])
        return np.linalg.norm(xy - self.start_xy, axis=-1)

    def results(self) -> list[dict[str, Any]]:
        """Per robot: ``distance_m``, ``mean_speed_mps`` (distance over the time it walked),
        ``fell`` (bool), ``fell_reason`` (:func:`fall_state`'s), ``leg_touch`` (the first
        :func:`leg_touch` before any fall, or ``None``), ``seconds`` (simulated, up to the
        fall), ``base_height_m``."""
        out = []
        for i, dist in enumerate(self.distances()):
            secs = float(self.fall_time[i]) if self.fell[i] else self.time
            out.append({
                "distance_m": float(dist),
                "mean_speed_mps": float(dist / secs) if secs > 0 else 0.0,
                "fell": self.fell[i] is not None,
                "fell_reason": self.fell[i],
                "leg_touch": self.leg_touch[i],
                "seconds": secs,
                "base_height_m": float(self.datas[i].qpos[2]),
            })
        return out


def run_headless(
    policy: Policy, meta: dict, model: mujoco.MjModel, W_spawn: np.ndarray,
    command: Sequence[float] = (1.0, 0.0, 0.0), duration_s: float = 5.0,
    on_frame: Callable[[mujoco.MjData], None] | None = None, native_ccd: bool = False,
) -> dict[str, Any]:
    """One robot, spawned facing +x at ``W_spawn``, a fixed command for ``duration_s``.

    Args:
      policy, meta: from :func:`load_policy` (or :func:`zero_policy` and any policy's meta).
      model, W_spawn: from :func:`load_world`.
      command: ``(vx, vy, yaw rate)`` m/s, m/s, rad/s: the stored command (world frame in global
        mode; the robot faces +x at the start, so ``(1, 0, 0)`` is straight ahead).
      duration_s: s simulated (the run stops early if the robot falls).
      on_frame: called with the robot's ``MjData`` after each control step (video).
      native_ccd: collide with MuJoCo's native CCD (see :func:`player_model`).

    Returns:
      :meth:`Simulation.results`' dict with ``command``, ``policy``, ``backend`` and
      ``wall_s`` added.
    """
    spec = PolicySpec.from_metadata(meta)
    if len(command) != 3:
        raise ValueError(f"run_headless: argument 'command' has {len(command)} values; "
                         "expected 3 (vx, vy, yaw rate)")
    if not duration_s > 0:
        raise ValueError(f"run_headless: argument 'duration_s' is {duration_s}; expected > 0")
    index = world_index(model, spec)
    d = mujoco.MjData(model)
    reset_data(model, d, index, spec, W_spawn)
    sim = Simulation(policy, spec, model, d.qpos[None].copy(), np.asarray(command)[None],
                     native_ccd=native_ccd)
    t0 = time.perf_counter()
    for _ in range(int(round(duration_s / spec.dt))):
        sim.step()
        if on_frame is not None:
            on_frame(sim.datas[0])
        if sim.fell[0] is not None:
            break
    result = sim.results()[0]
    result.update(command=[float(c) for c in command], policy=policy.name,
                  backend=policy.backend, wall_s=time.perf_counter() - t0)
    return result


# Keys of MuJoCo's viewer (GLFW codes) and what they do to the command.
_KEYS = {
    265: (0, +0.1),  # up: faster forward
    264: (0, -0.1),  # down: slower / backward
    266: (1, +0.1),  # page up: to the left
    267: (1, -0.1),  # page down: to the right
    263: (2, +0.1),  # left: turn left
    262: (2, -0.1),  # right: turn right
}
_KEY_STOP = 269  # end: stop


def run_viewer(policy: Policy, meta: dict, model: mujoco.MjModel, W_spawn: np.ndarray,
               command: Sequence[float] = (0.0, 0.0, 0.0), native_ccd: bool = False) -> None:
    """MuJoCo's passive viewer, real time, velocity commands from the keyboard.

    Keys: up / down arrow: forward speed +-0.1 m/s; page up / page down: sideways +-0.1 m/s;
    left / right arrow: yaw rate +-0.1 rad/s; end: stop. The command is in the robot's frame
    (it is turned into the world frame each step for a global-mode policy, as a joystick would).
    A fallen robot is put back at the spawn point. Close the window to quit.

    Args:
      policy, meta: from :func:`load_policy`.
      model, W_spawn: from :func:`load_world`.
      command: ``(3,)`` the starting command, robot frame (m/s, m/s, rad/s).
      native_ccd: collide with MuJoCo's native CCD (see :func:`player_model`).
    """
    import mujoco.viewer

    spec = PolicySpec.from_metadata(meta)
    index = world_index(model, spec)
    B_cmd = np.asarray(command, np.float64).copy()

    def on_key(key: int) -> None:
        if key in _KEYS:
            axis, delta = _KEYS[key]
            B_cmd[axis] = round(B_cmd[axis] + delta, 2)
        elif key == _KEY_STOP:
            B_cmd[:] = 0.0
        print(f"command (robot frame): vx {B_cmd[0]:+.1f} m/s  vy {B_cmd[1]:+.1f} m/s  "
              f"yaw rate {B_cmd[2]:+.1f} rad/s", flush=True)

    d0 = mujoco.MjData(model)
    reset_data(model, d0, index, spec, W_spawn)
    sim = Simulation(policy, spec, model, d0.qpos[None].copy(), np.zeros((1, 3)),
                     stop_on_fall=False, native_ccd=native_ccd)
    model = sim.model
    with mujoco.viewer.launch_passive(model, sim.datas[0], key_callback=on_key) as viewer:
        viewer.cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        viewer.cam.trackbodyid = index.trunk_body
        viewer.cam.distance = 2.0
        for g in range(4):
            viewer.opt.geomgroup[g] = 1
        while viewer.is_running():
            t0 = time.perf_counter()
            yaw = float(yaw_of(sim.datas[0].qpos[3:7]))
            cmd = B_cmd.copy()
            if spec.command_mode == "global":
                c, s = math.cos(yaw), math.sin(yaw)
                cmd[:2] = [c * B_cmd[0] - s * B_cmd[1], s * B_cmd[0] + c * B_cmd[1]]
            sim.W_commands[0] = cmd
            with viewer.lock():
                sim.step()
                if sim.fell[0] is not None:
                    print(f"fell ({sim.fell[0]}): back to the start", flush=True)
                    reset_data(model, sim.datas[0], index, spec, W_spawn)
                    sim.fell[0], sim.last_action[0] = None, 0.0
            viewer.sync()
            time.sleep(max(0.0, spec.dt - (time.perf_counter() - t0)))


def write_video(frames: list[np.ndarray], path: str | Path, fps: float) -> None:
    """Write RGB frames as a GIF (Pillow) or an MP4 (needs ``imageio``).

    Args:
      frames: ``(H, W, 3)`` uint8 images.
      path: ``.gif`` or ``.mp4`` file.
      fps: frames per second.

    Raises:
      ValueError: ``path`` ends in neither ``.gif`` nor ``.mp4``, or there are no frames.
      ImportError: an MP4 without ``imageio`` (and its ffmpeg plugin) installed.
    """
    path = Path(path)
    if not frames:
        raise ValueError("write_video: argument 'frames' is empty")
    if path.suffix == ".gif":
        from PIL import Image

        images = [Image.fromarray(f) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:],
                       duration=round(1000 / fps), loop=0)
    elif path.suffix == ".mp4":
        import imageio.v2 as imageio  # optional: pip install imageio[ffmpeg]

        imageio.mimwrite(path, frames, fps=fps)
    else:
        raise ValueError(f"write_video: argument 'path' is {str(path)!r}; expected a .gif or .mp4")
