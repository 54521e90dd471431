"""The world a policy runs in: the export's flat world or one built for a terrain, and the ids of
its joints, actuators and geoms looked up by name (numpy, no JAX)."""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import mujoco
import numpy as np

from jaxloco import deployment
from jaxloco.play._spec import PolicySpec

__all__ = ["load_world", "player_model", "WorldIndex", "world_index"]


def load_world(
    meta: dict, terrain: str = "flat", level: int = 0, directory: str | Path | None = None,
    *, length_m: float | None = None,
) -> tuple[mujoco.MjModel, np.ndarray]:
    """The world to run in: the export's ``flat_world.mjb`` for flat ground if there (no JAX),
    else :func:`jaxloco.export.build_world_model` (JAX, once, before the run).

    Args:
      meta: the policy's ``policy.json`` dict.
      terrain, level: the terrain tile (see :func:`jaxloco.export.build_world_model`).
      directory: the policy's directory (an export carries ``flat_world.mjb``).
      length_m: m of terrain to build along +x (default: ``build_world_model``'s, 64 m, the
        saved flat world's; ignored for the saved flat world).

    Returns:
      ``(model, W_spawn (3,))`` as :func:`jaxloco.export.build_world_model`.
    """
    saved = None if directory is None else Path(directory) / deployment.FLAT_WORLD
    if terrain == "flat" and saved is not None and saved.exists():
        model = mujoco.MjModel.from_binary_path(str(saved))
        key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, deployment.HOME_KEYFRAME)
        spawn = model.key_qpos[key, 0:3] - np.array([0.0, 0.0, meta["start_height"]])
        return model, spawn
    # the JAX side (the terrain generators), only for a world the export does not carry
    from jaxloco import export

    length = {} if length_m is None else {"length_m": length_m}
    return export.build_world_model(meta, terrain, level, **length)


def player_model(model: mujoco.MjModel, native_ccd: bool = False) -> mujoco.MjModel:
    """A copy of ``model`` with the collision setting the player runs: MuJoCo's native
    convex-collision (CCD) off, so that heightfield contacts go through libccd and MuJoCo fixes
    each sphere contact's normal to point at the sphere's centre.

    C MuJoCo collides a sphere with every heightfield prism it overlaps. With its native CCD
    (MuJoCo's default) the normal of each prism contact is the penetration direction of that
    prism, often through one of its side walls: at step edges a foot gets several contacts
    pushing sideways and along the edge, and a foot sunk deep at a cell boundary is held by
    horizontal normals only. MJX (``impl="jax"``) keeps the deepest prism contacts and replaces
    sideways normals by the prism's top normal. The policy is trained in MJX: on stairs down
    (level 3, 24 robots, 10 s) 9 robots fell with the native CCD, 8 of them tilted over, where
    MJX lost none; with this setting none fell; on discrete obstacles (level 3, 48 robots) 85 %
    fell against MJX's 29 % and this setting's 31 % (docs/investigations/sim2sim_terrain.md).

    Args:
      model: the world (not modified).
      native_ccd: keep MuJoCo's native CCD (its default collision).

    Returns:
      The copy, ``opt.disableflags`` with ``mjDSBL_NATIVECCD`` set (or cleared with
      ``native_ccd``).
    """
    out = copy.deepcopy(model)
    bit = int(mujoco.mjtDisableBit.mjDSBL_NATIVECCD)
    out.opt.disableflags = (out.opt.disableflags & ~bit) if native_ccd else (
        out.opt.disableflags | bit)
    return out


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
      terrain_z: ``(nx, ny)`` m, world heights of the heightfield's nodes, x first (the layout of
        ``jaxloco.terrain.TerrainGrid.heights``); ``(1, 1)`` the plane's height for a plane.
      terrain_origin: ``(2,)`` m, world xy of node ``(0, 0)``; ``terrain_spacing``: ``(2,)`` m
        between nodes along x and y.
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
    terrain_z: np.ndarray
    terrain_origin: np.ndarray
    terrain_spacing: np.ndarray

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
    z, origin, spacing = _terrain_nodes(model, terrain)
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
        terrain_z=z,
        terrain_origin=origin,
        terrain_spacing=spacing,
    )


def _terrain_nodes(model: mujoco.MjModel, terrain: int):
    """``(z (nx, ny), origin (2,), spacing (2,))`` of the terrain geom's heightfield nodes in the
    world (MuJoCo's layout is rows along y, columns along x: transposed here), or a plane's
    height as one node."""
    pos = model.geom_pos[terrain].astype(np.float64)
    if model.geom_type[terrain] != mujoco.mjtGeom.mjGEOM_HFIELD:
        return np.full((1, 1), pos[2]), pos[:2].copy(), np.ones(2)
    if not np.allclose(model.geom_quat[terrain], [1.0, 0.0, 0.0, 0.0]):
        raise ValueError("world_index: the terrain heightfield is rotated; expected it "
                         "axis-aligned")
    h = int(model.geom_dataid[terrain])
    nrow, ncol = int(model.hfield_nrow[h]), int(model.hfield_ncol[h])
    sx, sy, sz, _ = model.hfield_size[h].astype(np.float64)
    adr = int(model.hfield_adr[h])
    data = model.hfield_data[adr: adr + nrow * ncol].astype(np.float64).reshape(nrow, ncol)
    z = pos[2] + sz * data.T
    spacing = np.array([2 * sx / (ncol - 1), 2 * sy / (nrow - 1)])
    return z, pos[:2] - np.array([sx, sy]), spacing
