"""Run a policy in plain MuJoCo (the C engine): sim-to-sim, the viewer, headless checks.

Nothing here imports JAX at module level: with an exported policy (``policy.onnx`` + ``policy.json``
from ``jaxloco.export``) a run needs numpy, mujoco and onnxruntime only. A training run directory
is run through JAX (the checkpoint), and terrains other than flat are generated with
``jaxloco.terrain`` (JAX, once, before the run); the physics and the observation are the same.

One control step, as ``jaxloco.env`` does it in MJX:

1. the observation, in numpy, from ``MjData`` (:func:`observe`): base velocities and projected
   gravity from ``qpos``/``qvel``, the command in the yaw frame, joint angles and velocities, the
   last action; the 17 x 11 height scan by **ray casting** (``mujoco.mj_ray``, vertical rays
   against the terrain geom only) at the scan points in the yaw frame; the foot position map from
   **forward kinematics of the measured joint angles** (the legs' geometry in the JSON);
2. the policy's action, clipped to ``+-action_clip``;
3. ``substeps`` physics steps ``mujoco.mj_step``, each with the PD law ``tau = clip(kp (q_default
   + action_scale a - q) - kd qd, -limit, limit)`` on the measured joints;
4. the fall test (:func:`fall_state`): a corner of the trunk box below the terrain (the
   environment's base contact), a hip or thigh closer to the terrain than its radius, or a tilt
   beyond ``max_tilt``.

Differences from the MJX environment (RESULTS.md, "Sim-to-sim"): the contacts are C MuJoCo's
(on a heightfield one contact per overlapped cell, each with that cell's normal; MJX keeps at most
four per geom pair, with upward normals), and the scan reads MuJoCo's triangulated surface where
the environment interpolates its height array bilinearly (the same on flat ground and on flat
tops). No domain randomization, noise or action delay (the evaluation's robot).

Example::

    policy, meta = load_policy("exported/flat-mlp")          # or a run dir, or a .onnx file
    model, spawn = load_world(meta, "flat", 0, policy.directory)
    result = run_headless(policy, meta, model, spawn, command=(1.0, 0.0, 0.0), duration_s=5.0)
    result["distance_m"], result["fell"]
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

__all__ = [
    "FLAT_WORLD",
    "PolicySpec",
    "Policy",
    "WorldIndex",
    "load_policy",
    "zero_policy",
    "build_world_model",
    "load_world",
    "world_index",
    "quat_to_matrix",
    "yaw_of",
    "foot_positions",
    "foot_position_map",
    "terrain_heights",
    "observe",
    "pd_torque",
    "fall_state",
    "reset_data",
    "Simulation",
    "run_headless",
    "run_viewer",
    "write_video",
    "compare_with_mjx",
]

FLAT_WORLD = "flat_world.mjb"
"""File name of the flat sim-to-sim world an export writes beside ``policy.onnx``."""

_FLAT_LENGTH_M = 64.0
_HOME = "home"


# --------------------------------------------------------------------------------------------
# The policy's settings (from policy.json)
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class PolicySpec:
    """The numbers of ``policy.json`` as arrays (see ``jaxloco.export.policy_metadata``).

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
          ValueError: ``meta`` is not a ``jaxloco-policy/1`` dict.
        """
        if meta.get("format") != "jaxloco-policy/1":
            raise ValueError(
                f"PolicySpec: argument 'meta' has format {meta.get('format')!r}; expected "
                "'jaxloco-policy/1' (a policy.json from jaxloco.export)"
            )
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
            joint_names=tuple(meta["joint_names"]),
            actuator_names=tuple(meta["actuator_names"]),
        )


# --------------------------------------------------------------------------------------------
# Policies
# --------------------------------------------------------------------------------------------


@dataclasses.dataclass
class Policy:
    """A deterministic policy on numpy arrays.

    Attributes:
      name: for messages.
      act: ``act(proprio (N, 48), scan_xyz (N, 17, 11, 3), footmap (N, 17, 11, 4)) -> (N, 12)``
        float32 numpy.
      directory: where its files are (the export or run directory), or ``None``.
      backend: ``"onnx"``, ``"jax"`` or ``"constant"``.
    """

    name: str
    act: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
    directory: Path | None
    backend: str


def _onnx_policy(onnx_path: Path) -> Policy:
    import onnxruntime as ort

    options = ort.SessionOptions()
    options.log_severity_level = 3  # the graph's unused constants are not worth a warning
    options.intra_op_num_threads = 1
    session = ort.InferenceSession(str(onnx_path), options, providers=["CPUExecutionProvider"])
    names = [i.name for i in session.get_inputs()]

    def act(proprio, scan_xyz, footmap):
        feed = dict(zip(names, (proprio, scan_xyz, footmap), strict=True))
        feed = {k: np.ascontiguousarray(v, np.float32) for k, v in feed.items()}
        return session.run(None, feed)[0]

    return Policy(onnx_path.stem, act, onnx_path.parent, "onnx")


def load_policy(path: str | Path, step: int | None = None) -> tuple[Policy, dict]:
    """A policy and its ``policy.json`` dict from an ONNX file, an export or a run directory.

    Args:
      path: a ``.onnx`` file (its JSON beside it: ``<stem>.json`` or ``policy.json``), a
        directory with ``policy.onnx`` (a ``jaxloco.export`` output), or a directory with
        ``config.json`` and ``checkpoints/`` (a training run, or an ``examples/export_policy.py``
        directory; run through JAX).
      step: checkpoint step of a run directory (default the newest).

    Returns:
      ``(policy, meta)``.

    Raises:
      FileNotFoundError: ``path`` is none of these (the message says what was looked for).
    """
    path = Path(path)
    if path.is_dir() and (path / "policy.onnx").exists():
        path = path / "policy.onnx"
    if path.suffix == ".onnx" and path.is_file():
        for meta_path in (path.with_suffix(".json"), path.parent / "policy.json"):
            if meta_path.exists():
                return _onnx_policy(path), json.loads(meta_path.read_text())
        raise FileNotFoundError(
            f"load_policy: argument 'path' {str(path)!r} has no {path.stem}.json or policy.json "
            "beside it (write both with examples/export_policy.py --onnx)"
        )
    if path.is_dir() and (path / "config.json").exists() and (path / "checkpoints").is_dir():
        import jax

        from jaxloco import export

        fn, config, got = export.load_deterministic_policy(path, step)
        jitted = jax.jit(fn)

        def act(proprio, scan_xyz, footmap):
            return np.asarray(jitted(proprio.astype(np.float32), scan_xyz.astype(np.float32),
                                     footmap.astype(np.float32)))

        meta = export.policy_metadata(config, {"run": str(path), "step": int(got)})
        return Policy(path.name, act, path, "jax"), meta
    raise FileNotFoundError(
        f"load_policy: argument 'path' is {str(path)!r}; expected a .onnx file, a directory with "
        "policy.onnx, or a run directory with config.json and checkpoints/"
    )


def zero_policy() -> Policy:
    """A policy that always outputs zeros: it stands in the default pose (a test's baseline).

    Returns:
      The :class:`Policy` (backend ``"constant"``).
    """

    def act(proprio, scan_xyz, footmap):
        return np.zeros((proprio.shape[0], 12), np.float32)

    return Policy("zero", act, None, "constant")


# --------------------------------------------------------------------------------------------
# The world
# --------------------------------------------------------------------------------------------


def build_world_model(
    meta: dict,
    terrain: str = "flat",
    level: int = 0,
    *,
    length_m: float = _FLAT_LENGTH_M,
    terrain_seed: int = 1,
) -> tuple[mujoco.MjModel, np.ndarray]:
    """The robot (``jaxloco.robot.build_model``) on one terrain tile type and level (uses JAX).

    The terrain is the evaluation's (``jaxloco.evaluation.build_eval_grid``): copies of the
    ``(terrain, level)`` tile along +x, ``length_m`` of them, inside a flat 5 m border; the tiles
    are those of ``terrain_seed`` (evaluation: 1, training: 0).

    Args:
      meta: the policy's ``policy.json`` dict (``terrain_collision``, ``sim_dt``,
        ``start_height``).
      terrain: a terrain name (``jaxloco.terrain.GENERATORS``), e.g. ``"flat"``, ``"stones"``.
      level: difficulty level 0..9.
      length_m: m of terrain along +x from the spawn tile's near edge.
      terrain_seed: seed of the tiles.

    Returns:
      ``(model, W_spawn (3,))``: the compiled ``MjModel`` (its ``home`` keyframe's base position
      is the spawn point) and the spawn point, m, world frame (tile centre, platform height).

    Raises:
      ValueError: an unknown terrain or a level outside 0..9.
    """
    import jax

    from jaxloco import evaluation, robot
    from jaxloco import terrain as terrain_lib

    cfg = terrain_lib.EVALUATION
    if terrain not in terrain_lib.GENERATORS:
        raise ValueError(f"build_world_model: argument 'terrain' is {terrain!r}; expected one of "
                         f"{sorted(terrain_lib.GENERATORS)}")
    if not 0 <= level < cfg.num_levels:
        raise ValueError(f"build_world_model: argument 'level' is {level}; expected 0.."
                         f"{cfg.num_levels - 1}")
    rows = max(1, math.ceil(length_m / cfg.tile_size))
    grid = evaluation.build_eval_grid(jax.random.PRNGKey(terrain_seed), cfg, [(terrain, level)],
                                      rows)
    hf = terrain_lib.to_hfield(grid, base_depth=cfg.base_depth)
    rc = robot.RobotConfig(
        default_joint_angles=tuple(meta["default_joint_angles"]),
        kp=meta["kp"], kd=meta["kd"], action_scale=meta["action_scale"],
        torque_limits=tuple(meta["torque_limits"]), joint_lower=tuple(meta["joint_lower"]),
        joint_upper=tuple(meta["joint_upper"]), start_height=meta["start_height"],
    )
    model = robot.build_model(hfield_data=hf.data, hfield_size=hf.size, hfield_pos=hf.pos,
                              terrain_collision=meta["terrain_collision"], config=rc,
                              timestep=meta["sim_dt"])
    spawn = np.asarray(grid.tile_origins[0, 0], np.float64)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, _HOME)
    model.key_qpos[key, 0:3] = spawn + np.array([0.0, 0.0, meta["start_height"]])
    return model, spawn


def load_world(
    meta: dict, terrain: str = "flat", level: int = 0, directory: str | Path | None = None,
    *, length_m: float = _FLAT_LENGTH_M,
) -> tuple[mujoco.MjModel, np.ndarray]:
    """The world to run in: ``directory/flat_world.mjb`` for flat ground if there (no JAX), else
    :func:`build_world_model`.

    Args:
      meta: the policy's ``policy.json`` dict.
      terrain, level: the terrain tile (see :func:`build_world_model`).
      directory: the policy's directory (an export carries ``flat_world.mjb``).
      length_m: m of terrain to build along +x (ignored for the saved flat world, 64 m).

    Returns:
      ``(model, W_spawn (3,))`` as :func:`build_world_model`.
    """
    saved = None if directory is None else Path(directory) / FLAT_WORLD
    if terrain == "flat" and saved is not None and saved.exists():
        model = mujoco.MjModel.from_binary_path(str(saved))
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, _HOME)
        spawn = model.key_qpos[key, 0:3] - np.array([0.0, 0.0, meta["start_height"]])
        return model, spawn
    return build_world_model(meta, terrain, level, length_m=length_m)


@dataclasses.dataclass(frozen=True)
class WorldIndex:
    """Ids and addresses of a compiled world, looked up by name (numpy, no JAX).

    Attributes:
      qpos_adr, qvel_adr: ``(12,)`` the joints' addresses in order.
      actuator_ids: ``(12,)`` in joint order.
      trunk_body: body id of ``trunk``; ``trunk_half_extents`` ``(3,)`` m of its box.
      terrain_geom: geom id of ``terrain``; ``terrain_group`` its geom group.
      ray_top: m, world height above every terrain point (rays start there).
      hip_geoms, thigh_geoms: ``(4,)`` geom ids, FR, FL, RR, RL.
    """

    qpos_adr: np.ndarray
    qvel_adr: np.ndarray
    actuator_ids: np.ndarray
    trunk_body: int
    trunk_half_extents: np.ndarray
    terrain_geom: int
    terrain_group: int
    ray_top: float
    hip_geoms: np.ndarray
    thigh_geoms: np.ndarray

    @property
    def geomgroup(self) -> np.ndarray:
        """``(6,)`` uint8 mask selecting only the terrain's geom group for ``mj_ray``."""
        mask = np.zeros(6, np.uint8)
        mask[self.terrain_group] = 1
        return mask


def _name_id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise ValueError(f"world_index: the model has no {obj.name[6:].lower()} named {name!r}")
    return int(i)


def world_index(model: mujoco.MjModel, spec: PolicySpec) -> WorldIndex:
    """Look the world's ids up by the names in ``policy.json``.

    Args:
      model: the compiled world.
      spec: the policy's settings (joint and actuator names).

    Returns:
      The :class:`WorldIndex`.

    Raises:
      ValueError: a name is missing, or a robot geom shares the terrain's geom group (the scan's
        rays would hit the robot).
    """
    obj = mujoco.mjtObj
    joints = [_name_id(model, obj.mjOBJ_JOINT, n) for n in spec.joint_names]
    acts = np.array([_name_id(model, obj.mjOBJ_ACTUATOR, n) for n in spec.actuator_names])
    trunk = _name_id(model, obj.mjOBJ_BODY, "trunk")
    terrain = _name_id(model, obj.mjOBJ_GEOM, "terrain")
    group = int(model.geom_group[terrain])
    robot_geoms = np.nonzero(model.geom_bodyid >= trunk)[0]
    if np.any(model.geom_group[robot_geoms] == group):
        raise ValueError(f"world_index: robot geoms share the terrain's geom group {group}")
    top = float(model.geom_pos[terrain, 2])
    if model.geom_type[terrain] == mujoco.mjtGeom.mjGEOM_HFIELD:
        top += float(model.hfield_size[model.geom_dataid[terrain], 2])
    legs = ("FR", "FL", "RR", "RL")
    return WorldIndex(
        qpos_adr=model.jnt_qposadr[joints].astype(np.int64),
        qvel_adr=model.jnt_dofadr[joints].astype(np.int64),
        actuator_ids=acts,
        trunk_body=trunk,
        trunk_half_extents=model.geom_size[_name_id(model, obj.mjOBJ_GEOM, "trunk")].copy(),
        terrain_geom=terrain,
        terrain_group=group,
        ray_top=top + 1.0,
        hip_geoms=np.array([_name_id(model, obj.mjOBJ_GEOM, f"{leg}_hip") for leg in legs]),
        thigh_geoms=np.array([_name_id(model, obj.mjOBJ_GEOM, f"{leg}_thigh") for leg in legs]),
    )


# --------------------------------------------------------------------------------------------
# The observation, in numpy
# --------------------------------------------------------------------------------------------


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
    model: mujoco.MjModel, data: mujoco.MjData, index: WorldIndex, W_xy: np.ndarray
) -> np.ndarray:
    """Terrain height under world points by vertical ray casting (``mujoco.mj_ray``).

    Each ray starts at ``index.ray_top`` above the point and points down; only the terrain's
    geom group is hit (the robot is invisible to it).

    Args:
      model, data: the world (``data``'s geom poses are read: call after a step or forward).
      index: the world's :class:`WorldIndex`.
      W_xy: ``(N, 2)`` m, world frame.

    Returns:
      ``(N,)`` m, world heights; a ray that misses the terrain (off the heightfield) reads 0, the
      border's height.
    """
    W_xy = np.asarray(W_xy, np.float64).reshape(-1, 2)
    out = np.zeros(W_xy.shape[0])
    down = np.array([0.0, 0.0, -1.0])
    group = index.geomgroup
    geomid = np.zeros(1, np.int32)
    top = index.ray_top
    for i, (x, y) in enumerate(W_xy):
        d = mujoco.mj_ray(model, data, np.array([x, y, top]), down, group, 1, -1, geomid)
        out[i] = top - d if d >= 0 else 0.0
    return out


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
      model, data: the world, after ``mj_step`` or ``mj_forward`` (the rays read geom poses).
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


def fall_state(
    model: mujoco.MjModel, data: mujoco.MjData, index: WorldIndex, spec: PolicySpec
) -> str | None:
    """Whether the robot has fallen, and why.

    Args:
      model, data: the world (after a step or ``mj_forward``).
      index: the world's :class:`WorldIndex`.
      spec: supplies ``max_tilt``.

    Returns:
      ``None`` (standing), ``"trunk"`` (a corner of the trunk box below the terrain: the
      environment's base contact), ``"hip"`` / ``"thigh"`` (a hip within its 4.6 cm radius or a
      point of a thigh capsule within its radius of the terrain), or ``"tilt"`` (the base tilted
      beyond ``max_tilt``).
    """
    hx, hy, hz = index.trunk_half_extents
    corners = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1)
                        for sz in (-1, 1)])
    W_corners = data.xpos[index.trunk_body] + corners @ data.xmat[index.trunk_body].reshape(3, 3).T
    hips = data.geom_xpos[index.hip_geoms]
    r_hip = model.geom_size[index.hip_geoms, 0]
    th_c = data.geom_xpos[index.thigh_geoms]
    th_axis = data.geom_xmat[index.thigh_geoms].reshape(4, 3, 3)[:, :, 2]
    half = model.geom_size[index.thigh_geoms, 1][:, None]
    thighs = np.concatenate([th_c - half * th_axis, th_c, th_c + half * th_axis])
    r_thigh = np.tile(model.geom_size[index.thigh_geoms, 0], 3)
    points = np.concatenate([W_corners, hips, thighs])
    ground = terrain_heights(model, data, index, points[:, :2])
    gap = points[:, 2] - ground - np.concatenate([np.zeros(8), r_hip, r_thigh])
    if np.any(gap[:8] < 0):
        return "trunk"
    if np.any(gap[8:12] < 0):
        return "hip"
    if np.any(gap[12:] < 0):
        return "thigh"
    B_g = data.xmat[index.trunk_body].reshape(3, 3).T @ np.array([0.0, 0.0, -1.0])
    if math.acos(float(np.clip(-B_g[2], -1.0, 1.0))) > spec.max_tilt:
        return "tilt"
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


# --------------------------------------------------------------------------------------------
# Running
# --------------------------------------------------------------------------------------------


class Simulation:
    """``N`` robots in one world, stepped in lockstep, one batched policy call per control step.

    Each robot has its own ``MjData`` (robots do not see each other). A robot that falls is
    frozen (not stepped further) when ``stop_on_fall``.

    Args:
      policy: the :class:`Policy`.
      spec: its :class:`PolicySpec`.
      model: the world.
      qpos0: ``(N, nq)`` initial ``qpos`` (e.g. from :func:`reset_data` or an MJX reset).
      W_commands: ``(N, 3)`` stored commands (see :func:`observe`).
      stop_on_fall: freeze fallen robots.
    """

    def __init__(self, policy: Policy, spec: PolicySpec, model: mujoco.MjModel,
                 qpos0: np.ndarray, W_commands: np.ndarray, stop_on_fall: bool = True):
        qpos0 = np.atleast_2d(np.asarray(qpos0, np.float64))
        if qpos0.shape[1] != model.nq:
            raise ValueError(f"Simulation: argument 'qpos0' has shape {qpos0.shape}; expected "
                             f"(N, {model.nq})")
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
        self.steps += 1

    def distances(self) -> np.ndarray:
        """``(N,)`` m, horizontal distance of each base from its start."""
        xy = np.stack([d.qpos[0:2] for d in self.datas])
        return np.linalg.norm(xy - self.start_xy, axis=-1)

    def results(self) -> list[dict[str, Any]]:
        """Per robot: ``distance_m``, ``mean_speed_mps`` (distance over the time it walked),
        ``fell`` (bool), ``fell_reason``, ``seconds`` (simulated, up to the fall)."""
        out = []
        for i, dist in enumerate(self.distances()):
            secs = float(self.fall_time[i]) if self.fell[i] else self.time
            out.append({
                "distance_m": float(dist),
                "mean_speed_mps": float(dist / secs) if secs > 0 else 0.0,
                "fell": self.fell[i] is not None,
                "fell_reason": self.fell[i],
                "seconds": secs,
                "base_height_m": float(self.datas[i].qpos[2]),
            })
        return out


def run_headless(
    policy: Policy, meta: dict, model: mujoco.MjModel, W_spawn: np.ndarray,
    command: Sequence[float] = (1.0, 0.0, 0.0), duration_s: float = 5.0,
    on_frame: Callable[[mujoco.MjData], None] | None = None,
) -> dict[str, Any]:
    """One robot, spawned facing +x at ``W_spawn``, a fixed command for ``duration_s``.

    Args:
      policy, meta: from :func:`load_policy` (or :func:`zero_policy` and any policy's meta).
      model, W_spawn: from :func:`load_world`.
      command: ``(vx, vy, yaw rate)`` m/s, m/s, rad/s: the stored command (world frame in global
        mode; the robot faces +x at the start, so ``(1, 0, 0)`` is straight ahead).
      duration_s: s simulated (the run stops early if the robot falls).
      on_frame: called with the robot's ``MjData`` after each control step (video).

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
    sim = Simulation(policy, spec, model, d.qpos[None].copy(), np.asarray(command)[None])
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
               command: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
    """MuJoCo's passive viewer, real time, velocity commands from the keyboard.

    Keys: up / down arrow: forward speed +-0.1 m/s; page up / page down: sideways +-0.1 m/s;
    left / right arrow: yaw rate +-0.1 rad/s; end: stop. The command is in the robot's frame
    (it is turned into the world frame each step for a global-mode policy, as a joystick would).
    A fallen robot is put back at the spawn point. Close the window to quit.

    Args:
      policy, meta: from :func:`load_policy`.
      model, W_spawn: from :func:`load_world`.
      command: ``(3,)`` the starting command, robot frame (m/s, m/s, rad/s).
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
                     stop_on_fall=False)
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


# --------------------------------------------------------------------------------------------
# Sim-to-sim: the same robots in MJX and in C MuJoCo
# --------------------------------------------------------------------------------------------


def compare_with_mjx(
    run_dir: str | Path,
    c_policy: Policy | None = None,
    *,
    terrain: str = "flat",
    level: int = 0,
    num_robots: int = 32,
    duration_s: float = 20.0,
    velocity: float = 1.0,
    success_distance: float = 4.0,
    seed: int = 0,
) -> dict[str, Any]:
    """Success of one policy on the same robots in MJX (the evaluation protocol) and C MuJoCo.

    MJX: ``jaxloco.evaluation``'s rollout of ``num_robots`` robots on the evaluation grid's
    ``(terrain, level)`` column (success: never terminated and more than ``success_distance`` m
    from the start). C MuJoCo: the same compiled ``MjModel`` (``env.mj_model``, the model MJX
    was put from), each robot started from the ``qpos`` MJX's ``reset_at`` gave it, with the
    same stored command, stepped by :class:`Simulation` (success: never fell, see
    :func:`fall_state`, and the same distance). Uses JAX.

    Args:
      run_dir: the training run (its checkpoint drives MJX, and C MuJoCo unless ``c_policy``).
      c_policy: the policy for C MuJoCo (e.g. the ONNX export); default the run's, via JAX.
      terrain, level: the evaluation tile.
      num_robots, duration_s, velocity, success_distance, seed: the protocol's settings.

    Returns:
      ``{"mjx": {...}, "mujoco": {...}, ...}``: per engine ``success`` (fraction), ``fell``
      (fraction), mean ``distance_m``; for C MuJoCo also the fall reasons; the wall time of each.
    """
    import jax
    import jax.numpy as jnp

    from jaxloco import evaluation as ev
    from jaxloco import export
    from jaxloco.config import load_config
    from jaxloco.env import LocomotionEnv

    base = load_config(run_dir).env
    cfg = ev.EvalConfig(terrains=(terrain,), levels=(level,), num_robots=num_robots,
                        duration_s=duration_s, velocity=velocity, sweep_terrain=None,
                        batch_size=num_robots, seed=seed, success_distance=success_distance)
    env_cfg = ev.eval_env_config(base, cfg)
    task = ev.make_tasks(cfg)
    rows = max(1, math.ceil((cfg.terrain.tile_size / 2 + env_cfg.spawn_xy_range
                             + 1.25 * velocity * duration_s) / cfg.terrain.tile_size))
    grid = ev.build_eval_grid(jax.random.PRNGKey(cfg.terrain_seed), cfg.terrain, task.columns,
                              rows)
    env = LocomotionEnv(env_cfg, grid=grid)
    policy = ev.load_policy(run_dir, jax.jit(env.reset)(jax.random.PRNGKey(0)).obs)

    t0 = time.perf_counter()
    rollout = ev.make_rollout(env, policy.apply, env_cfg.max_episode_steps)
    out = ev.run_robots(rollout, policy.params, task, num_robots, seed)
    mjx_wall = time.perf_counter() - t0
    mjx_ok = ~out.terminated & ~out.base_contact & (out.distance > success_distance)

    # the robots of run_robots: key fold_in(PRNGKey(seed), i), column task.column[i], row 0
    keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.PRNGKey(seed), i))(
        jnp.arange(num_robots))
    col = jnp.asarray(task.column)
    state = jax.vmap(env.reset_at)(keys, col, jnp.zeros_like(col))
    state = ev.set_commands(env, state, jnp.asarray(task.velocity))
    qpos0 = np.asarray(state.data.qpos, np.float64)
    W_cmd = np.asarray(state.W_command, np.float64)

    if c_policy is None:
        c_policy, meta = load_policy(run_dir)
    else:
        meta = export.policy_metadata(load_config(run_dir))
    spec = PolicySpec.from_metadata(meta)
    t0 = time.perf_counter()
    sim = Simulation(c_policy, spec, env.mj_model, qpos0, W_cmd)
    for _ in range(env_cfg.max_episode_steps):
        sim.step()
    mj_wall = time.perf_counter() - t0
    res = sim.results()
    dist = np.array([r["distance_m"] for r in res])
    fell = np.array([r["fell"] for r in res])
    reasons: dict[str, int] = {}
    for r in res:
        if r["fell"]:
            reasons[r["fell_reason"]] = reasons.get(r["fell_reason"], 0) + 1
    return {
        "run": str(run_dir), "terrain": terrain, "level": level, "num_robots": num_robots,
        "duration_s": duration_s, "velocity": velocity, "c_policy_backend": c_policy.backend,
        "mjx": {"success": float(mjx_ok.mean()), "fell": float(out.terminated.mean()),
                "distance_m": float(out.distance.mean()), "wall_s": mjx_wall},
        "mujoco": {"success": float(np.mean(~fell & (dist > success_distance))),
                   "fell": float(fell.mean()), "distance_m": float(dist.mean()),
                   "fall_reasons": reasons, "wall_s": mj_wall},
    }
