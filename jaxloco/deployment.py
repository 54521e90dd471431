"""The deployment format: what an exported policy is on disk, as plain JSON (no JAX).

``jaxloco.export`` writes an export directory and ``jaxloco.play`` (numpy, mujoco, onnxruntime)
reads it; both take the format from here, and this module imports nothing but the standard
library, so a robot-side program reads an export without JAX, flax, optax or orbax.

An export directory holds:

* :data:`ONNX_FILE` (``policy.onnx``): the deterministic policy, the observation normaliser and
  the actor's mean, with inputs :data:`INPUT_NAMES` and output :data:`OUTPUT_NAME`;
* :data:`META_FILE` (``policy.json``): everything around the graph, its ``format`` entry
  :data:`FORMAT` (``jaxloco.export.policy_metadata`` lists the keys; :func:`read_metadata`
  reads and checks it);
* :data:`FLAT_WORLD` (``flat_world.mjb``, optional): the robot on flat ground as a compiled
  ``MjModel``, its :data:`HOME_KEYFRAME` keyframe at the spawn point.

The graph takes the observation **raw**, as ``jaxloco.env`` lays it out, with a leading batch
axis ``B`` (any size):

=============  ==================  =========================================================
input          shape               contents
=============  ==================  =========================================================
``proprio``    ``(B, 48)``         base lin vel (B_, x2), base ang vel (B_, x0.25), projected
                                   gravity (B_), command (yaw frame, x(2, 2, 0.25)), joint
                                   angles - default, joint velocities (x0.05), last action
                                   (:data:`PROPRIO_LAYOUT`)
``scan_xyz``   ``(B, 17, 11, 3)``  m, yaw frame ``Y_``, relative to the base: the scan points'
                                   xy and the terrain height minus the base height
``footmap``    ``(B, 17, 11, 4)``  the foot position map, one channel per foot FR, FL, RR, RL
=============  ==================  =========================================================

and outputs ``action (B, 12)``; joint targets are ``default_joint_angles + action_scale *
action``, tracked by ``tau = clip(kp (q_target - q) - kd qd, -limit, limit)`` at ``1 / sim_dt``
Hz, the action held for ``substeps`` physics steps (50 Hz control). Every input is present for
every encoder (an MLP policy ignores the foot map), so one robot-side program runs any of them.

Example::

    meta = read_metadata("exported/flat-mlp")        # the directory or its policy.json
    [block["name"] for block in meta["inputs"]["proprio"]["layout"]][:2]
    # ['base_lin_vel', 'base_ang_vel']
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

__all__ = [
    "FORMAT",
    "INPUT_NAMES",
    "OUTPUT_NAME",
    "PROPRIO_LAYOUT",
    "ONNX_FILE",
    "META_FILE",
    "FLAT_WORLD",
    "HOME_KEYFRAME",
    "proprio_layout",
    "check_metadata",
    "read_metadata",
    "write_metadata",
    "find_export",
]

FORMAT = "jaxloco-policy/1"
"""The ``format`` entry of ``policy.json``; bumped when its meaning changes."""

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

ONNX_FILE = "policy.onnx"
"""File name of an export's ONNX graph."""

META_FILE = "policy.json"
"""File name of an export's metadata (beside :data:`ONNX_FILE`)."""

FLAT_WORLD = "flat_world.mjb"
"""File name of the flat sim-to-sim world an export writes beside ``policy.onnx``."""

HOME_KEYFRAME = "home"
"""The keyframe of a world (``jaxloco.robot.build_model``'s) whose base position is the spawn
point: ``jaxloco.export.build_world_model`` writes it, ``jaxloco.play.load_world`` reads it."""


def proprio_layout() -> list[dict[str, Any]]:
    """:data:`PROPRIO_LAYOUT` as ``policy.json`` records it: one dict per block.

    Returns:
      ``[{"name", "start", "stop", "meaning"}, ...]``, ``proprio[start:stop]`` the block; the
      blocks tile ``0..48``.

    Example:
      >>> [(b["name"], b["start"], b["stop"]) for b in proprio_layout()][-1]
      ('last_action', 36, 48)
    """
    layout, start = [], 0
    for name, n, meaning in PROPRIO_LAYOUT:
        layout.append({"name": name, "start": start, "stop": start + n, "meaning": meaning})
        start += n
    return layout


def check_metadata(meta: Any, who: str = "check_metadata") -> dict[str, Any]:
    """``meta`` if it is the dict of a :data:`FORMAT` ``policy.json``.

    Args:
      meta: the dict (``json.loads`` of the file, or ``jaxloco.export.policy_metadata``).
      who: the function named in the error.

    Returns:
      ``meta``.

    Raises:
      ValueError: ``meta`` is not a dict whose ``format`` is :data:`FORMAT` (names argument
        ``'meta'``, what it got and what it wanted).
    """
    got = meta.get("format") if isinstance(meta, dict) else type(meta).__name__
    if not isinstance(meta, dict) or got != FORMAT:
        raise ValueError(f"{who}: argument 'meta' has format {got!r}; expected {FORMAT!r} (a "
                         "policy.json from jaxloco.export)")
    return meta


def read_metadata(path: str | Path) -> dict[str, Any]:
    """Read and check an export's ``policy.json``.

    Args:
      path: the JSON file, or the export directory holding :data:`META_FILE`.

    Returns:
      The metadata dict.

    Raises:
      FileNotFoundError: no such file (names argument ``'path'``).
      ValueError: the file is not a :data:`FORMAT` ``policy.json``.
    """
    path = Path(path)
    if path.is_dir():
        path = path / META_FILE
    if not path.is_file():
        raise FileNotFoundError(f"read_metadata: argument 'path' is {str(path)!r}, which does "
                                f"not exist; expected a {META_FILE} or a directory holding one")
    return check_metadata(json.loads(path.read_text()), f"read_metadata({str(path)!r})")


def write_metadata(meta: dict[str, Any], directory: str | Path) -> Path:
    """Write ``meta`` as ``directory/policy.json`` (checked first; the directory is created).

    Args:
      meta: the metadata (``jaxloco.export.policy_metadata``).
      directory: the export directory.

    Returns:
      The file written.

    Raises:
      ValueError: ``meta`` is not a :data:`FORMAT` dict.
    """
    check_metadata(meta, "write_metadata")
    path = Path(directory) / META_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(meta, indent=1) + "\n")
    return path


def find_export(path: str | Path) -> tuple[Path, Path] | None:
    """The ONNX graph and its metadata file of an export, if ``path`` is one.

    Args:
      path: an export directory (holding :data:`ONNX_FILE`) or a ``.onnx`` file (its JSON
        beside it: ``<stem>.json``, else ``policy.json``).

    Returns:
      ``(onnx_path, json_path)``; ``None`` when ``path`` is neither.

    Raises:
      FileNotFoundError: a ``.onnx`` file with no JSON beside it (names argument ``'path'``).
    """
    path = Path(path)
    if path.is_dir() and (path / ONNX_FILE).exists():
        path = path / ONNX_FILE
    if path.suffix != ".onnx" or not path.is_file():
        return None
    for meta_path in (path.with_suffix(".json"), path.parent / META_FILE):
        if meta_path.exists():
            return path, meta_path
    raise FileNotFoundError(
        f"load_policy: argument 'path' {str(path)!r} has no {path.stem}.json or {META_FILE} "
        "beside it (write both with examples/export_policy.py --onnx)")
