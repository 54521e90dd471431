"""Export a trained policy for deployment: an ONNX graph and a JSON of everything around it.

The ONNX graph is the deterministic policy, ``ppo.mode``: the observation normaliser (running mean
and variance of ``proprio``, clipped to ``+-obs_clip``) followed by the actor's encoder and MLP,
returning the action mean. It takes the observation **raw**, as ``jaxloco.env`` lays it out, with a
leading batch axis ``B`` (any size):

=============  ==================  =========================================================
input          shape               contents
=============  ==================  =========================================================
``proprio``    ``(B, 48)``         base lin vel (B_, x2), base ang vel (B_, x0.25), projected
                                   gravity (B_), command (yaw frame, x(2, 2, 0.25)), joint
                                   angles - default, joint velocities (x0.05), last action
``scan_xyz``   ``(B, 17, 11, 3)``  m, yaw frame ``Y_``, relative to the base: the scan points'
                                   xy and the terrain height minus the base height
``footmap``    ``(B, 17, 11, 4)``  the foot position map, one channel per foot FR, FL, RR, RL
=============  ==================  =========================================================

and outputs ``action (B, 12)``; joint targets are ``default_joint_angles + action_scale *
action``, tracked by ``tau = clip(kp (q_target - q) - kd qd, -limit, limit)`` at ``1 / sim_dt``
Hz, the action held for ``substeps`` physics steps (50 Hz control). Every input is present for
every encoder (an MLP policy ignores the foot map), so one robot-side program runs any of them.

The JSON beside the graph (:func:`policy_metadata`) states that layout, the scales, the action
scale and clip, the default joint angles, the PD gains and torque limits, the joint and actuator
names in order, the control rate, the command mode, the foot map's and the legs' geometry and the
scan grid: what ``jaxloco.play`` (numpy + mujoco + onnxruntime, no JAX) reads to run the policy,
and what a robot-side program needs.

The export also carries the world a sim-to-sim check runs in (:func:`build_world_model`: the
robot on a terrain strip as a plain ``MjModel``; ``flat_world.mjb`` for flat ground).

The deployment side has two modules, and one direction between them: this one writes an export
and defines its format (:data:`FORMAT`, :data:`PROPRIO_LAYOUT`, :data:`FLAT_WORLD`), and
``jaxloco.play`` reads it (it imports this module, never the reverse). This module's top level
imports no JAX (the player on a robot-side machine reads the format constants with numpy and
mujoco alone); the functions that load a checkpoint, convert or build a world import JAX when
called. The conversion uses ``jax2onnx`` (``pip install jaxloco[deploy]``).

Example::

    written = export_onnx("policies/flat-mlp", "exported/flat-mlp")
    # exported/flat-mlp/policy.onnx, policy.json
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from jaxloco import _extras

with _extras.required_by("jaxloco.export", "deploy"):  # one line naming the extra if missing
    import mujoco

if TYPE_CHECKING:
    import jax

    from jaxloco.config import TrainConfig
    from jaxloco.observation import Observation

__all__ = [
    "FORMAT",
    "INPUT_NAMES",
    "OUTPUT_NAME",
    "PROPRIO_LAYOUT",
    "FLAT_WORLD",
    "HOME_KEYFRAME",
    "load_deterministic_policy",
    "policy_metadata",
    "to_onnx",
    "export_onnx",
    "build_world_model",
]

FORMAT = "jaxloco-policy/1"
"""The ``format`` entry of the JSON; bumped when its meaning changes."""

INPUT_NAMES = ("proprio", "scan_xyz", "footmap")
"""The ONNX graph's inputs, in order."""

OUTPUT_NAME = "action"
"""The ONNX graph's output."""

PROPRIO_LAYOUT = (
    ("base_lin_vel", 3, "B_ m/s x obs_scales.lin_vel"),
    ("base_ang_vel", 3, "B_ rad/s x obs_scales.ang_vel"),
    ("projected_gravity", 3, "B_ unit vector, R^T (0, 0, -1)"),
    ("command", 3, "yaw frame (vx, vy, yaw rate) x obs_scales.command"),
    ("joint_pos", 12, "rad, q - default_joint_angles, x obs_scales.dof_pos"),
    ("joint_vel", 12, "rad/s x obs_scales.dof_vel"),
    ("last_action", 12, "the previous action (clipped to +-action_clip)"),
)
"""``proprio``'s blocks in order: (name, length, meaning); 48 in all (joints FR, FL, RR, RL x
(hip, thigh, calf))."""

FLAT_WORLD = "flat_world.mjb"
"""File name of the flat sim-to-sim world an export writes beside ``policy.onnx``."""

HOME_KEYFRAME = "home"
"""The keyframe of a world (``jaxloco.robot.build_model``'s) whose base position is the spawn
point: :func:`build_world_model` writes it, ``jaxloco.play.load_world`` reads it."""

_WORLD_LENGTH_M = 64.0


def _obs_example() -> Observation:
    import jax.numpy as jnp

    from jaxloco.env import NUM_PRIVILEGED
    from jaxloco.observation import NUM_FEET, PROPRIO_DIM, SCAN_SHAPE, Observation

    return Observation(
        proprio=jnp.zeros(PROPRIO_DIM),
        scan_xyz=jnp.zeros((*SCAN_SHAPE, 3)),
        footmap=jnp.zeros((*SCAN_SHAPE, NUM_FEET)),
        privileged=jnp.zeros(NUM_PRIVILEGED),
    )


def load_deterministic_policy(
    run_dir: str | Path, step: int | None = None
) -> tuple[Callable[..., jax.Array], TrainConfig, int]:
    """The deterministic policy of a run (or of an ``examples/export_policy.py`` directory).

    Args:
      run_dir: a directory with ``config.json`` and ``checkpoints/``.
      step: checkpoint step (default the newest).

    Returns:
      ``(policy, config, step)``: ``policy(proprio (B, 48), scan_xyz (B, 17, 11, 3), footmap (B,
      17, 11, 4)) -> (B, 12)`` actions, pure and jit-able (the normaliser and the parameters are
      closed over; the critic's privileged inputs are fed zeros, the actor never reads them);
      the run's ``TrainConfig``; the step loaded (all read by
      :func:`jaxloco.checkpoint.load_policy`).
    """
    from jaxloco import checkpoint

    loaded = checkpoint.load_policy(run_dir, step, obs_example=_obs_example())
    return loaded.act, loaded.config, loaded.step


def _floats(x) -> list[float]:
    return [float(v) for v in np.asarray(x, np.float64).reshape(-1)]


def policy_metadata(config: TrainConfig, source: dict | None = None) -> dict[str, Any]:
    """Everything outside the ONNX graph that running the policy needs, as a JSON-able dict.

    Args:
      config: the run's ``TrainConfig`` (its environment's robot, scales, rates, foot map).
      source: extra provenance to record (e.g. ``{"run": ..., "step": ...}``).

    Returns:
      A dict; keys: ``format``, ``source``, ``encoder``, ``inputs`` (name -> shape, frame,
      layout), ``output``, ``obs_scales``, ``command``, ``joint_names``, ``actuator_names``,
      ``foot_order``, ``default_joint_angles`` (rad), ``action_scale`` (rad), ``action_clip``,
      ``kp`` (N m/rad), ``kd`` (N m s/rad), ``torque_limits`` (N m), ``sim_dt`` (s),
      ``substeps``, ``control_hz``, ``footmap`` (weight, sigma, grid), ``scan_grid`` (xs, ys m,
      yaw frame), ``leg_geometry`` (m), ``start_height`` (m), ``max_tilt`` (rad),
      ``trunk_contact_grid`` (the base-contact test points), ``terrain_collision``,
      ``obs_clip``.
    """
    from jaxloco import robot
    from jaxloco.kinematics import A1_GEOMETRY, LEG_NAMES
    from jaxloco.observation import NUM_FEET, PROPRIO_DIM, SCAN_SHAPE

    env = config.env
    rc, fm, s = env.robot, env.footmap, env.obs_scales
    xs, ys = (np.asarray(a, np.float64) for a in fm.axes())
    layout, start = [], 0
    for name, n, meaning in PROPRIO_LAYOUT:
        layout.append({"name": name, "start": start, "stop": start + n, "meaning": meaning})
        start += n
    g = A1_GEOMETRY
    return {
        "format": FORMAT,
        "source": dict(source or {}),
        "encoder": config.network.encoder,
        "inputs": {
            "proprio": {"shape": ["B", PROPRIO_DIM], "layout": layout},
            "scan_xyz": {
                "shape": ["B", *SCAN_SHAPE, 3],
                "meaning": "m, yaw frame Y_ (x forward, y left, z up), relative to the base: "
                "(scan x, scan y, terrain height - base height); axis 1 along xs, axis 2 along ys",
            },
            "footmap": {
                "shape": ["B", *SCAN_SHAPE, NUM_FEET],
                "meaning": "weight * exp(-|grid_xy - Y_foot_xy|^2 / (2 sigma^2)) per foot FR, FL, "
                "RR, RL; feet from forward kinematics of the measured joint angles",
            },
        },
        "output": {"name": OUTPUT_NAME, "shape": ["B", config.network.action_dim]},
        "normalizer": "inside the graph: feed raw observations",
        "obs_scales": {
            "lin_vel": s.lin_vel, "ang_vel": s.ang_vel, "dof_pos": s.dof_pos,
            "dof_vel": s.dof_vel, "command": list(s.command),
        },
        "command": {
            "mode": env.commands.mode,
            "heading": None if env.commands.heading is None else list(env.commands.heading),
            "heading_gain": env.commands.heading_gain,
            "yaw_rate": list(env.commands.yaw_rate),
            "lin_vel_x": list(env.commands.lin_vel_x),
            "lin_vel_y": list(env.commands.lin_vel_y),
        },
        "joint_names": list(robot.JOINT_NAMES),
        "actuator_names": [n[: -len("_joint")] for n in robot.JOINT_NAMES],
        "foot_order": list(LEG_NAMES),
        "default_joint_angles": _floats(rc.default_joint_angles),
        "action_scale": rc.action_scale,
        "action_clip": 100.0,
        "kp": rc.kp,
        "kd": rc.kd,
        "torque_limits": _floats(rc.torque_limits),
        "joint_lower": _floats(rc.joint_lower),
        "joint_upper": _floats(rc.joint_upper),
        "sim_dt": env.sim_dt,
        "substeps": env.substeps,
        "control_hz": 1.0 / env.dt,
        "footmap": {"weight": fm.weight, "sigma": fm.sigma, "length_x": fm.length_x,
                    "length_y": fm.length_y, "spacing": fm.spacing},
        "scan_grid": {"xs": _floats(xs), "ys": _floats(ys)},
        "leg_geometry": {
            "hip_positions": [list(p) for p in g.hip_positions],
            "thigh_offset": g.thigh_offset, "thigh_length": g.thigh_length,
            "calf_length": g.calf_length, "foot_radius": g.foot_radius,
            "sides": [-1.0, 1.0, -1.0, 1.0],
        },
        "start_height": rc.start_height,
        "max_tilt": env.max_tilt,
        "trunk_contact_grid": list(env.trunk_contact_grid),
        "terrain_collision": env.terrain_collision,
        "obs_clip": config.ppo.obs_clip,
    }


def to_onnx(policy: Callable[..., jax.Array], path: str | Path, *, opset: int = 17) -> Path:
    """Convert ``policy(proprio, scan_xyz, footmap) -> action`` to an ONNX file (``jax2onnx``).

    Args:
      policy: pure JAX function of ``(B, 48)``, ``(B, 17, 11, 3)``, ``(B, 17, 11, 4)`` float32
        arrays (:func:`load_deterministic_policy`'s).
      path: the ``.onnx`` file to write.
      opset: ONNX opset.

    Returns:
      ``path`` as a ``Path``. The graph's batch axis is symbolic (``B``); inputs are named
      :data:`INPUT_NAMES`, the output :data:`OUTPUT_NAME`.
    """
    from jax2onnx import to_onnx as _convert

    from jaxloco.observation import NUM_FEET, PROPRIO_DIM, SCAN_SHAPE

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = _convert(
        policy,
        [("B", PROPRIO_DIM), ("B", *SCAN_SHAPE, 3), ("B", *SCAN_SHAPE, NUM_FEET)],
        model_name="jaxloco_policy",
        opset=opset,
        input_names=list(INPUT_NAMES),
        output_names=[OUTPUT_NAME],
    )
    path.write_bytes(model.SerializeToString())
    return path


def export_onnx(
    run_dir: str | Path, out_dir: str | Path, step: int | None = None, *, world: bool = True
) -> dict[str, Path]:
    """Write ``policy.onnx`` and ``policy.json`` (and the flat sim-to-sim world) for a run.

    Args:
      run_dir: a training run directory (or an ``examples/export_policy.py`` one).
      out_dir: the directory to write into (created).
      step: checkpoint step (default the newest).
      world: also write :data:`FLAT_WORLD`, the run's robot on a flat heightfield strip
        (:func:`build_world_model`), so that ``jaxloco.play`` on flat ground needs no JAX.

    Returns:
      ``{"onnx": ..., "json": ...}`` (and ``"world"``) paths written.
    """
    import jax

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    policy, config, got = load_deterministic_policy(run_dir, step)
    written = {"onnx": to_onnx(jax.jit(policy), out / "policy.onnx")}
    meta = policy_metadata(config, {"run": str(run_dir), "step": int(got)})
    (out / "policy.json").write_text(json.dumps(meta, indent=1) + "\n")
    written["json"] = out / "policy.json"
    if world:
        model = build_world_model(meta, "flat", 0)[0]
        mujoco.mj_saveModel(model, str(out / FLAT_WORLD), None)
        written["world"] = out / FLAT_WORLD
    return written


def build_world_model(
    meta: dict,
    terrain: str = "flat",
    level: int = 0,
    *,
    length_m: float = _WORLD_LENGTH_M,
    terrain_seed: int = 1,
) -> tuple[mujoco.MjModel, np.ndarray]:
    """The robot (``jaxloco.robot.build_model``) on one terrain tile type and level (uses JAX).

    The terrain is the evaluation's (``jaxloco.terrain.build_eval_grid``): copies of the
    ``(terrain, level)`` tile along +x, ``length_m`` of them, inside a flat 5 m border; the tiles
    are those of ``terrain_seed`` (evaluation: 1, training: 0), at the evaluation's cells, but
    ``"flat"`` at the ``FLAT`` preset's (5 cm: the cell size changes a foot's contacts).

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
      MuJoCo's native convex collision (CCD) is off in it (``opt.disableflags`` has
      ``mjDSBL_NATIVECCD``): the setting under which C MuJoCo's heightfield contacts agree with
      the MJX training's (``jaxloco.play.player_model``, which the player applies to any world).

    Raises:
      ValueError: an unknown terrain or a level outside 0..9.
    """
    import jax

    from jaxloco import robot
    from jaxloco import terrain as terrain_lib

    cfg = terrain_lib.EVALUATION
    if terrain == "flat":  # flat ground as the FLAT preset trains on it (its 5 cm cells)
        cfg = dataclasses.replace(cfg, horizontal_scale=terrain_lib.FLAT.horizontal_scale)
    if terrain not in terrain_lib.GENERATORS:
        raise ValueError(f"build_world_model: argument 'terrain' is {terrain!r}; expected one of "
                         f"{sorted(terrain_lib.GENERATORS)}")
    if not 0 <= level < cfg.num_levels:
        raise ValueError(f"build_world_model: argument 'level' is {level}; expected 0.."
                         f"{cfg.num_levels - 1}")
    rows = max(1, math.ceil(length_m / cfg.tile_size))
    grid = terrain_lib.build_eval_grid(jax.random.PRNGKey(terrain_seed), cfg, [(terrain, level)],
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
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_NATIVECCD)
    spawn = np.asarray(grid.tile_origins[0, 0], np.float64)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME_KEYFRAME)
    model.key_qpos[key, 0:3] = spawn + np.array([0.0, 0.0, meta["start_height"]])
    return model, spawn
