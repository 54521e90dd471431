"""The checkpoint side of ``jaxloco.policy``: a run's (or a policy directory's) train state
restored, its deterministic policy as JAX functions, and the deployment metadata of its config
(:func:`policy_metadata`, public as ``jaxloco.export.policy_metadata``).

``jaxloco.policy.load_policy`` imports this module only for a checkpoint (it needs JAX and the
``train`` extra: flax, optax, orbax, mujoco-mjx), so that an exported policy loads with numpy and
onnxruntime alone. Import the names from ``jaxloco.policy``.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxloco import checkpoint, deployment, robot, rundir
from jaxloco.config import TrainConfig, load_config
from jaxloco.env import NUM_PRIVILEGED
from jaxloco.kinematics import A1_GEOMETRY, LEG_NAMES
from jaxloco.learner import make_stage_ppo
from jaxloco.observation import NUM_FEET, PROPRIO_DIM, SCAN_SHAPE, Observation

__all__ = ["policy_metadata"]


class Restored(NamedTuple):
    """What a checkpoint gives a :class:`jaxloco.policy.Policy` (see there)."""

    apply: Callable[[Any, Any], jax.Array]
    params: Any
    act: Callable[..., jax.Array]  # three_input_actor's, jitted
    config: TrainConfig
    step: int
    meta: dict  # policy_metadata of the config, the source the run and the step


def _floats(x) -> list[float]:
    return [float(v) for v in np.asarray(x, np.float64).reshape(-1)]


def _inputs_meta() -> dict[str, Any]:
    """The three inputs of the graph: shapes (``B`` the batch), frames, the proprio layout."""
    return {
        "proprio": {"shape": ["B", PROPRIO_DIM], "layout": deployment.proprio_layout()},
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
    }


def _command_meta(commands) -> dict[str, Any]:
    """The command the policy was trained to follow: mode and ranges (m/s, rad/s, rad)."""
    return {
        "mode": commands.mode,
        "heading": None if commands.heading is None else list(commands.heading),
        "heading_gain": commands.heading_gain,
        "yaw_rate": list(commands.yaw_rate),
        "lin_vel_x": list(commands.lin_vel_x),
        "lin_vel_y": list(commands.lin_vel_y),
    }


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
    env = config.env
    rc, fm, s = env.robot, env.footmap, env.obs_scales
    xs, ys = (np.asarray(a, np.float64) for a in fm.axes())
    g = A1_GEOMETRY
    return {
        "format": deployment.FORMAT,
        "source": dict(source or {}),
        "encoder": config.network.encoder,
        "inputs": _inputs_meta(),
        "output": {"name": deployment.OUTPUT_NAME, "shape": ["B", config.network.action_dim]},
        "normalizer": "inside the graph: feed raw observations",
        "obs_scales": {
            "lin_vel": s.lin_vel, "ang_vel": s.ang_vel, "dof_pos": s.dof_pos,
            "dof_vel": s.dof_vel, "command": list(s.command),
        },
        "command": _command_meta(env.commands),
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


def standard_observation() -> Observation:
    """One robot's observation of zeros in the environment's default shapes: proprio ``(48,)``,
    scan ``(17, 11, 3)``, foot map ``(17, 11, 4)``, privileged ``(12,)`` (for a checkpoint that
    records no observation spec)."""
    return Observation(proprio=jnp.zeros(PROPRIO_DIM), scan_xyz=jnp.zeros((*SCAN_SHAPE, 3)),
                       footmap=jnp.zeros((*SCAN_SHAPE, NUM_FEET)),
                       privileged=jnp.zeros(NUM_PRIVILEGED))


def _default_observation(run_dir: Path, step: int | None) -> Observation | None:
    """``None`` where the checkpoint to read records its observation spec (restore reads it),
    else :func:`standard_observation`."""
    steps = checkpoint.checkpoint_steps(run_dir)
    target = step if step is not None else (steps[-1] if steps else None)
    if target is None or target not in steps:
        return None  # the restore names what is missing
    try:
        recorded = checkpoint.read_meta(run_dir, target).get("observation")
    except checkpoint.CheckpointError:
        return None  # a damaged meta item: the restore skips or reports it
    return None if recorded else standard_observation()


def three_input_actor(apply: Callable[[Any, Any], jax.Array], params: Any
                      ) -> Callable[..., jax.Array]:
    """The policy on the three inputs a robot has (what ``jaxloco.export`` converts to ONNX).

    Args:
      apply: ``apply(params, obs) -> (..., 12)``, the action means of batched observations.
      params: its parameters (closed over).

    Returns:
      ``act(proprio (B, 48), scan_xyz (B, 17, 11, 3) m, footmap (B, 17, 11, 4)) -> (B, 12)``:
      pure and jit-able, inputs cast to float32, the critic's privileged inputs fed zeros (the
      actor never reads them).
    """

    def act(proprio, scan_xyz, footmap):
        proprio, scan_xyz, footmap = (jnp.asarray(x, jnp.float32)
                                      for x in (proprio, scan_xyz, footmap))
        privileged = jnp.zeros(proprio.shape[:-1] + (NUM_PRIVILEGED,), proprio.dtype)
        return apply(params, Observation(proprio, scan_xyz, footmap, privileged))

    return act


def restore(run_dir: Path, step: int | None, obs_example: Any, on_skip: Any,
            compute_dtype: str | None = None) -> Restored:
    """The deterministic policy of a checkpoint (``jaxloco.policy.load_policy``'s arguments).

    Returns:
      The :class:`Restored` parts, on the default device; their ``config`` holds the arithmetic
      the network runs (``compute_dtype`` where given).
    """
    config = load_config(run_dir)
    if compute_dtype is not None:
        config = dataclasses.replace(
            config, network=dataclasses.replace(config.network, compute_dtype=compute_dtype))
    ppo = make_stage_ppo(config)
    if obs_example is None:
        obs_example = _default_observation(run_dir, step)
    state, got = checkpoint.restore_train_state(run_dir, ppo, obs_example, step, on_skip=on_skip)
    who = rundir.holder(run_dir)
    if who is not None:  # a run being trained: what was read may be superseded in minutes
        print(f"{run_dir} is being trained now by {who.describe()}; read its "
              f"{'newest complete ' if step is None else ''}checkpoint {got}",
              file=sys.stderr, flush=True)
    meta = policy_metadata(config, {"run": str(run_dir), "step": int(got)})
    return Restored(ppo.mode, state, jax.jit(three_input_actor(ppo.mode, state)), config, got,
                    meta)
