"""Run a policy in plain MuJoCo (the C engine): sim-to-sim, the viewer, headless checks.

Nothing here imports JAX at module level: with an exported policy (``policy.onnx`` + ``policy.json``
from ``jaxloco.export``, in the format of ``jaxloco.deployment``, which this package reads) a run
needs numpy, mujoco and onnxruntime only. Every policy is a :class:`jaxloco.policy.Policy`, read
by the one loader, ``jaxloco.policy.load_policy``: a training run directory is run through JAX
(the checkpoint), and terrains other than flat are generated with ``jaxloco.export`` (JAX, once,
before the run); the physics and the observation are the same. The comparison with MJX is the
evaluation's (``jaxloco.evaluation.compare_with_mjx``, ``compare_grid``).

One control step, as ``jaxloco.env`` does it in MJX:

1. the observation, in numpy, from ``MjData`` (:func:`observe`): base velocities and projected
   gravity from ``qpos``/``qvel``, the command in the yaw frame, joint angles and velocities, the
   last action; the 17 x 11 height scan at the scan points in the yaw frame, **interpolated
   bilinearly between the heightfield's nodes** as the environment samples its height array
   (:func:`terrain_heights`; vertical ``mujoco.mj_ray`` casts are its other method); the foot
   position map from **forward kinematics of the measured joint angles** (the legs' geometry in
   the JSON);
2. the policy's action, clipped to ``+-action_clip``;
3. ``substeps`` physics steps ``mujoco.mj_step``, each with the PD law ``tau = clip(kp (q_default
   + action_scale a - q) - kd qd, -limit, limit)`` on the measured joints, in
   :func:`player_model`'s copy of the world: MuJoCo's native CCD off (its heightfield contacts
   then agree with MJX's; with the native CCD the same policy fell on stairs down where it walks
   in MJX);
4. the fall test (:func:`fall_state`), the environment's termination: a trunk test point (the
   grid of ``trunk_contact_grid`` points over the box's underside and its top corners,
   :func:`trunk_test_points`) below the terrain (the base contact), or a tilt beyond
   ``max_tilt``; a hip or thigh touching the terrain is recorded (:func:`leg_touch`), not a fall.

Differences from the MJX environment (RESULTS.md, "Sim-to-sim";
docs/investigations/sim2sim_terrain.md): the contacts are C MuJoCo's (on a heightfield one contact
per overlapped cell prism, with libccd's penetration and the normal turned to the foot's centre;
MJX keeps the deepest, at most four per geom pair, with upward normals), in float64 where MJX
steps in float32. The observation and the fall test are the environment's. No domain
randomization, noise or action delay (the evaluation's robot).

The package's rooms: ``_spec`` (:class:`PolicySpec`, the numbers of ``policy.json``), ``_policy``
(a policy and its ``policy.json``, zeros), ``_world`` (the world and its ids), ``_observe`` (the
numpy observation), ``_run`` (the PD law, falls, :class:`Simulation`, headless, viewer, video),
``_web`` (the browser viewer: :class:`Player`,
:class:`WebViewer`, :func:`run_web`; needs the ``viewer`` extra, viser, imported only when a
viewer is made).

Example::

    policy, meta = load_policy("exported/flat-mlp")          # or a run dir, or a .onnx file
    model, spawn = load_world(meta, "flat", 0, policy.directory)
    result = run_headless(policy, meta, model, spawn, command=(1.0, 0.0, 0.0), duration_s=5.0)
    result["distance_m"], result["fell"]
"""

from __future__ import annotations

from jaxloco._moved import moved
from jaxloco.play._observe import (
    foot_position_map,
    foot_positions,
    observe,
    quat_to_matrix,
    terrain_heights,
    yaw_of,
)
from jaxloco.play._policy import load_policy, zero_policy
from jaxloco.play._run import (
    Simulation,
    fall_state,
    leg_touch,
    pd_torque,
    reset_data,
    run_headless,
    run_viewer,
    trunk_test_points,
    write_video,
)
from jaxloco.play._spec import PolicySpec
from jaxloco.play._web import Player, SceneFrame, WebViewer, run_web, scene_frame
from jaxloco.play._world import WorldIndex, load_world, player_model, world_index

__all__ = [
    "PolicySpec",
    "WorldIndex",
    "load_policy",
    "zero_policy",
    "load_world",
    "player_model",
    "world_index",
    "quat_to_matrix",
    "yaw_of",
    "foot_positions",
    "foot_position_map",
    "terrain_heights",
    "observe",
    "pd_torque",
    "trunk_test_points",
    "fall_state",
    "leg_touch",
    "reset_data",
    "Simulation",
    "run_headless",
    "run_viewer",
    "write_video",
    "Player",
    "SceneFrame",
    "scene_frame",
    "WebViewer",
    "run_web",
]

# The world an export carries is the export's (jaxloco.export), the policy type jaxloco.policy's,
# the comparison with MJX the evaluation's; the old paths warn.
__getattr__ = moved(__name__, {
    "FLAT_WORLD": "jaxloco.deployment", "build_world_model": "jaxloco.export",
    "Policy": "jaxloco.policy", "compare_with_mjx": "jaxloco.evaluation",
    "compare_grid": "jaxloco.evaluation"})
