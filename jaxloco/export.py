"""Export a trained policy for deployment: an ONNX graph and a JSON of everything around it.

The ONNX graph is the deterministic policy, ``ppo.mode``: the observation normaliser (running mean
and variance of ``proprio``, clipped to ``+-obs_clip``) followed by the actor's encoder and MLP,
returning the action mean. Its inputs, outputs and files are the deployment format of
``jaxloco.deployment`` (the observation's layout, ``policy.json``'s ``format``, the file names):
this module writes it, ``jaxloco.play`` (numpy + mujoco + onnxruntime, no JAX) reads it, and
both take it from there. This module never imports the player; the player imports this one only
where it needs JAX anyway (a world built for a terrain the export does not carry).

The JSON beside the graph (:func:`policy_metadata`) states that layout, the scales, the action
scale and clip, the default joint angles, the PD gains and torque limits, the joint and actuator
names in order, the control rate, the command mode, the foot map's and the legs' geometry and the
scan grid: what the player reads to run the policy, and what a robot-side program needs.

The export also carries the world a sim-to-sim check runs in (:func:`build_world_model`: the
robot on a terrain strip as a plain ``MjModel``; ``flat_world.mjb`` for flat ground).

The policy is read by the one loader, ``jaxloco.policy.load_policy``; the conversion uses
``jax2onnx`` (``pip install jaxloco[deploy]``).

Example::

    written = export_onnx("policies/flat-mlp", "exported/flat-mlp")
    # exported/flat-mlp/policy.onnx, policy.json
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from jaxloco import _extras, deployment, robot
from jaxloco import terrain as terrain_lib
from jaxloco._moved import moved
from jaxloco._policy_restore import policy_metadata  # every loaded checkpoint carries its own
from jaxloco.config import TrainConfig
from jaxloco.observation import NUM_FEET, PROPRIO_DIM, SCAN_SHAPE
from jaxloco.policy import load_policy

with _extras.required_by("jaxloco.export", "deploy"):  # one line naming the extra if missing
    import mujoco

__all__ = [
    "policy_metadata",
    "to_onnx",
    "export_onnx",
    "build_world_model",
]

_WORLD_LENGTH_M = 64.0


def load_deterministic_policy(
    run_dir: str | Path, step: int | None = None
) -> tuple[Callable[..., jax.Array], TrainConfig, int]:
    """Deprecated: ``jaxloco.policy.load_policy(run_dir, step)`` gives the :class:`Policy`, whose
    ``act``, ``config`` and ``step`` this returns (``(policy, config, step)``)."""
    warnings.warn("jaxloco.export.load_deterministic_policy moved to jaxloco.policy.load_policy "
                  "(policy.act, policy.config, policy.step)", DeprecationWarning, stacklevel=2)
    policy = load_policy(run_dir, step)
    return policy.act, policy.config, policy.step


def to_onnx(policy: Callable[..., jax.Array], path: str | Path, *, opset: int = 17) -> Path:
    """Convert ``policy(proprio, scan_xyz, footmap) -> action`` to an ONNX file (``jax2onnx``).

    Args:
      policy: pure JAX function of ``(B, 48)``, ``(B, 17, 11, 3)``, ``(B, 17, 11, 4)`` float32
        arrays (a checkpoint's ``jaxloco.policy.Policy.act``).
      path: the ``.onnx`` file to write.
      opset: ONNX opset.

    Returns:
      ``path`` as a ``Path``. The graph's batch axis is symbolic (``B``); inputs are named
      ``jaxloco.deployment.INPUT_NAMES``, the output ``OUTPUT_NAME``.
    """
    with _extras.required_by("jaxloco.export.to_onnx", "deploy"):
        from jax2onnx import to_onnx as _convert

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    model = _convert(
        policy,
        [("B", PROPRIO_DIM), ("B", *SCAN_SHAPE, 3), ("B", *SCAN_SHAPE, NUM_FEET)],
        model_name="jaxloco_policy",
        opset=opset,
        input_names=list(deployment.INPUT_NAMES),
        output_names=[deployment.OUTPUT_NAME],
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
      world: also write ``jaxloco.deployment.FLAT_WORLD``, the run's robot on a flat
        heightfield strip (:func:`build_world_model`), so that ``jaxloco.play`` on flat ground
        needs no JAX.

    Returns:
      ``{"onnx": ..., "json": ...}`` (and ``"world"``) paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # the float32 forward, whatever arithmetic the policy trained in: ONNX Runtime has no
    # bfloat16 einsum on the CPU, and a deployed policy is better served by the exact forward
    policy = load_policy(run_dir, step, compute_dtype="float32")
    if policy.backend != "jax":
        raise ValueError(f"export_onnx: argument 'run_dir' is {str(run_dir)!r}, an export already; "
                         "expected a run or policy directory (config.json and checkpoints/)")
    written = {"onnx": to_onnx(policy.act, out / deployment.ONNX_FILE)}  # act is jitted
    meta = policy.meta  # policy_metadata(config, {"run": run_dir, "step": step})
    written["json"] = deployment.write_metadata(meta, out)
    if world:
        model = build_world_model(meta, "flat", 0)[0]
        mujoco.mj_saveModel(model, str(out / deployment.FLAT_WORLD), None)
        written["world"] = out / deployment.FLAT_WORLD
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
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, deployment.HOME_KEYFRAME)
    model.key_qpos[key, 0:3] = spawn + np.array([0.0, 0.0, meta["start_height"]])
    return model, spawn


# The deployment format is jaxloco.deployment's (JAX-free, read by the player); the old paths warn.
__getattr__ = moved(__name__, dict.fromkeys(
    ("FORMAT", "INPUT_NAMES", "OUTPUT_NAME", "PROPRIO_LAYOUT", "FLAT_WORLD", "HOME_KEYFRAME"),
    "jaxloco.deployment"))
