"""The A1 robot for the MJX environment: model building, name look-ups, the PD law, contact forces.

* ``build_model`` loads ``robots/a1.xml`` through ``mujoco.MjSpec``, adds the terrain (a floor plane
  or a heightfield from raw arrays), chooses which robot geoms collide with it, writes the
  ``RobotConfig`` joint and torque limits and a ``home`` keyframe, and compiles a
  ``mujoco.MjModel`` (put it on the device with ``mjx.put_model(model, impl="jax")``).
* ``robot_index`` looks every id and address the environment needs up by name.
* ``pd_torque`` is the paper's joint PD law, in JAX, with per-robot gains for domain randomization.
* ``foot_contact_forces``, ``collision_counts``, ``trunk_contact`` read the contact solution of an
  ``mjx.Data`` (MJX, ``impl="jax"``).

Conventions: foot order FR, FL, RR, RL; joint order (12) per leg in that order, each (hip abduction,
thigh, calf) (``jaxloco.kinematics``); world frame ``W_``; N, N m, rad, m.

How the contact forces are read (MJX ``impl="jax"``, mujoco-mjx 3.17): MJX allocates a fixed-size
contact list in ``data._impl.contact``, ``ncon`` slots (4 per geom-heightfield pair and per
box-plane pair, 2 per capsule-plane, 1 per sphere-plane: what its collision functions emit). Each
slot has static constraint rows ``efc_address`` and condim ``dim`` (numpy), and dynamic ``geom
(ncon, 2)``, ``dist``, ``frame (ncon, 3, 3)`` (row 0 the normal, from geom 0 towards geom 1) and
``friction``; the solver's row forces are ``data._impl.efc_force``. With the pyramidal cone a
condim-3 contact has 4 rows ``p``: normal ``f_n = sum(p)``, tangential ``f_t,i = (p[2i] -
p[2i+1]) mu_i`` (as ``mujoco.mjx._src.support._decode_pyramid``); with the elliptic cone the rows
are ``(f_n, f_t1, f_t2)`` directly. The contact-frame force times ``frame`` is the world-frame
force that geom 0 exerts on geom 1. Slots not touching (``dist >= includemargin``) count as zero.
Which slot belongs to which geom is read from ``contact.geom`` at run time (the order differs
between MJX's own collision and ``mjx.put_data``), so a geom's force is a masked sum: one gather of
``4 ncon`` rows and an ``(n_geoms, ncon) x (ncon, 3)`` product, negligible next to a physics step.
``mujoco.mjx`` 3.17 has no public accessor for these fields, hence the ``_impl`` reads, kept in
``_contact_solution``.
"""

from __future__ import annotations

import pathlib
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxloco import _extras, _validate

with _extras.required_by("jaxloco.robot", "env"):  # the env extra: one line naming it if missing
    import mujoco

from jaxloco.config import (  # the robot's settings are data (jaxloco.config), read here
    DEFAULT_TERRAIN_COLLISION,
    TERRAIN_COLLISION,
    RobotConfig,
    TerrainCollision,
)
from jaxloco.kinematics import LEG_NAMES

__all__ = [
    "XML_PATH",
    "LEG_NAMES",
    "JOINT_NAMES",
    "build_model",
    "RobotIndex",
    "robot_index",
    "pd_torque",
    "geom_contact_forces",
    "foot_contact_forces",
    "collision_counts",
    "trunk_contact",
]

XML_PATH = pathlib.Path(__file__).parent / "robots" / "a1.xml"
"""The robot's MJCF (no terrain in it; ``build_model`` adds one)."""

JOINT_NAMES = tuple(f"{leg}_{part}_joint" for leg in LEG_NAMES for part in ("hip", "thigh", "calf"))
"""The 12 actuated joints in jaxloco's order; actuator ``k`` is named ``JOINT_NAMES[k][:-6]``."""

def _hfield_arrays(data, size, pos) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    data = np.asarray(data, dtype=np.float32)
    if data.ndim != 2 or min(data.shape) < 2:
        raise ValueError(
            f"build_model: argument 'hfield_data' has shape {data.shape}; expected (nrow, ncol) "
            "with nrow, ncol >= 2"
        )
    if not np.all(np.isfinite(data)) or data.min() < 0 or data.max() > 1:
        raise ValueError("build_model: argument 'hfield_data' must be finite and within [0, 1]")
    if size is None:
        raise ValueError("build_model: argument 'hfield_size' is required with 'hfield_data'")
    size = np.asarray(size, dtype=np.float64)
    if size.shape != (4,) or not np.all(size > 0):
        raise ValueError(
            f"build_model: argument 'hfield_size' must be (4,) values > 0; got {size.tolist()}"
        )
    pos = np.asarray(pos, dtype=np.float64)
    if pos.shape != (3,):
        raise ValueError(f"build_model: argument 'hfield_pos' has shape {pos.shape}; expected (3,)")
    return data, size, pos


def _geom_role(name: str) -> str | None:
    if name == "trunk":
        return "trunk"
    leg, _, part = name.partition("_")
    if leg in LEG_NAMES and part in ("foot", "calf", "thigh", "knee", "shin"):
        return part
    return None


def build_model(
    hfield_data=None,
    hfield_size=None,
    hfield_pos=(0.0, 0.0, 0.0),
    *,
    terrain_collision: TerrainCollision = DEFAULT_TERRAIN_COLLISION,
    config: RobotConfig | None = None,
    timestep: float | None = None,
    max_contact_points: int | None = None,
) -> mujoco.MjModel:
    """Compile the robot on a terrain: a flat floor, or a heightfield from raw arrays.

    Args:
      hfield_data: ``None`` for a flat floor (an infinite plane at z = 0), or ``(nrow, ncol)``
        elevations normalised to ``[0, 1]`` in MuJoCo's layout: rows along world y (row 0 at
        ``-size[1]``), columns along world x (column 0 at ``-size[0]``) (what
        ``jaxloco.terrain.to_hfield`` produces). Written into the compiled model as given
        (MuJoCo's compiler would renormalise it to span [0, 1]).
      hfield_size: ``(4,)`` m, ``(x half-extent, y half-extent, z top, z base depth)``: elevation
        ``e`` is at world height ``hfield_pos[2] + e * hfield_size[2]``. Required with data.
      hfield_pos: ``(3,)`` m, the heightfield's centre in the world.
      terrain_collision: which robot geoms collide with the terrain, a key of
        ``TERRAIN_COLLISION``: ``"feet"`` (default, ``DEFAULT_TERRAIN_COLLISION``),
        ``"feet+knees"``, ``"feet+legs"`` (feet, calves, thighs) or ``"all"`` (also the trunk
        box). Robot self-collisions are always off.
      config: the ``RobotConfig`` whose joint ranges, torque limits (``ctrlrange``), start height,
        default angles (``home`` keyframe) and friction are written into the model (``None``:
        the defaults). Its other fields (``kp``, ``kd``, ``action_scale``,
        ``base_height_target``) are not model properties: the environment's PD law and reward
        read them from ``EnvConfig.robot``, which ``LocomotionEnv`` passes here.
      timestep: physics step, s; ``None`` keeps the MJCF's 0.005.
      max_contact_points: ``None`` (default) or a cap on the contacts MJX passes to the solver
        (MJX's ``max_contact_points`` numeric: the deepest ones after collision detection). MJX
        otherwise keeps 4 per geom-heightfield pair, most of them empty, and the solver's cost
        grows with them; plain MuJoCo ignores the cap.

    Returns:
      The compiled ``mujoco.MjModel``. The terrain geom is named ``"terrain"`` (contype 1,
      conaffinity 0; robot geoms that collide have contype 0, conaffinity 1). Keyframe ``"home"``:
      the trunk at ``(0, 0, start_height)``, level, joints at ``default_joint_angles``.

    Raises:
      ValueError: an unknown ``terrain_collision``, or heightfield arrays of the wrong shape or
        range.

    Example:
      >>> model = build_model(terrain_collision="feet")
      >>> model.nu, model.opt.timestep
      (12, 0.005)
    """
    config = RobotConfig() if config is None else config
    if terrain_collision not in TERRAIN_COLLISION:
        raise ValueError(
            f"build_model: argument 'terrain_collision' is {terrain_collision!r}; expected one of "
            f"{tuple(TERRAIN_COLLISION)}"
        )
    roles = TERRAIN_COLLISION[terrain_collision]
    spec = mujoco.MjSpec.from_file(str(XML_PATH))

    for k, name in enumerate(JOINT_NAMES):
        spec.joint(name).range = [config.joint_lower[k], config.joint_upper[k]]
        act = spec.actuator(name[: -len("_joint")])
        act.ctrlrange = [-config.torque_limits[k], config.torque_limits[k]]
    spec.body("trunk").pos = [0.0, 0.0, config.start_height]
    if timestep is not None:
        spec.option.timestep = _validate.positive("build_model", "timestep", float(timestep))

    for geom in spec.geoms:
        role = _geom_role(geom.name)
        if role is not None:
            geom.contype = 0
            geom.conaffinity = 1 if role in roles else 0
            geom.friction = [config.friction, geom.friction[1], geom.friction[2]]

    terrain = spec.worldbody.add_geom()
    terrain.name = "terrain"
    terrain.contype, terrain.conaffinity, terrain.condim = 1, 0, 3
    terrain.friction = [config.friction, 0.005, 0.0001]
    terrain.rgba = [0.55, 0.6, 0.65, 1.0]
    data = None
    if hfield_data is None:
        terrain.type = mujoco.mjtGeom.mjGEOM_PLANE
        terrain.size = [0.0, 0.0, 0.05]
    else:
        data, size, pos = _hfield_arrays(hfield_data, hfield_size, hfield_pos)
        asset = spec.add_hfield()
        asset.name = "terrain"
        asset.nrow, asset.ncol = data.shape
        asset.size = size.tolist()
        asset.userdata = data.ravel()  # a numpy array: no Python list of ~10^7 floats
        terrain.type = mujoco.mjtGeom.mjGEOM_HFIELD
        terrain.hfieldname = "terrain"
        terrain.pos = pos.tolist()

    if max_contact_points is not None:
        if int(max_contact_points) < 1:
            raise ValueError(
                f"build_model: argument 'max_contact_points' must be >= 1; got {max_contact_points}"
            )
        numeric = spec.add_numeric()
        numeric.name, numeric.data = "max_contact_points", [float(int(max_contact_points))]

    key = spec.add_key()
    key.name = "home"
    key.qpos = [0.0, 0.0, config.start_height, 1.0, 0.0, 0.0, 0.0, *config.default_joint_angles]

    model = spec.compile()
    if data is not None:
        model.hfield_data[:] = data.ravel()
    return model


class RobotIndex(NamedTuple):
    """Ids and addresses looked up by name in a compiled model (``robot_index``).

    Ids are ints or integer numpy arrays (static): close over a ``RobotIndex`` in jitted code
    rather than passing it as a traced argument, so that indexing with it stays a static gather.

    Attributes:
      trunk_body: body id of ``trunk``.
      base_qpos_adr: qpos address of the free joint (position 3 then quaternion 4, w x y z).
      base_qvel_adr: qvel address of the free joint (linear 3 world frame, angular 3 base frame).
      joint_ids: ``(12,)`` joint ids in ``JOINT_NAMES`` order.
      qpos_adr: ``(12,)`` qpos addresses of the 12 joints in order.
      qvel_adr: ``(12,)`` qvel (dof) addresses of the 12 joints in order.
      actuator_ids: ``(12,)`` actuator ids in joint order (``ctrl[actuator_ids] = tau``).
      foot_geoms: ``(4,)`` geom ids of ``{leg}_foot`` (spheres), FR, FL, RR, RL.
      foot_sites: ``(4,)`` site ids of ``{leg}_foot_site`` (foot sphere centres).
      calf_geoms: ``(4,)`` geom ids of ``{leg}_calf`` (capsules).
      thigh_geoms: ``(4,)`` geom ids of ``{leg}_thigh`` (capsules).
      knee_geoms: ``(4,)`` geom ids of ``{leg}_knee`` (spheres at the calf joints, calf body).
      shin_geoms: ``(4,)`` geom ids of ``{leg}_shin`` (spheres mid-calf, calf body).
      trunk_geom: geom id of the trunk box.
      terrain_geom: geom id of the terrain (plane or heightfield).
      imu_site: site id of ``imu`` (at the trunk origin).
      leg_bodies: ``(12,)`` body ids of the hip, thigh and calf bodies in joint order.
      joint_range: ``(12, 2)`` float32 rad, the model's ``(lower, upper)`` joint limits in order.
      torque_limit: ``(12,)`` float32 N m, the actuators' ``ctrlrange`` upper bounds in order.
      trunk_half_extents: ``(3,)`` float32 m, half sizes of the trunk box.
    """

    trunk_body: int
    base_qpos_adr: int
    base_qvel_adr: int
    joint_ids: np.ndarray
    qpos_adr: np.ndarray
    qvel_adr: np.ndarray
    actuator_ids: np.ndarray
    foot_geoms: np.ndarray
    foot_sites: np.ndarray
    calf_geoms: np.ndarray
    thigh_geoms: np.ndarray
    knee_geoms: np.ndarray
    shin_geoms: np.ndarray
    trunk_geom: int
    terrain_geom: int
    imu_site: int
    leg_bodies: np.ndarray
    joint_range: np.ndarray
    torque_limit: np.ndarray
    trunk_half_extents: np.ndarray


def _id(model: mujoco.MjModel, obj: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise ValueError(f"robot_index: the model has no {obj.name[6:].lower()} named {name!r}")
    return int(i)


def robot_index(model: mujoco.MjModel) -> RobotIndex:
    """Look up the robot's ids and addresses by name.

    Args:
      model: a ``mujoco.MjModel`` from ``build_model`` (or any model with the same names).

    Returns:
      The ``RobotIndex``.

    Raises:
      ValueError: a name is missing from the model.
    """
    obj_t = mujoco.mjtObj
    ids = lambda obj, names: np.array([_id(model, obj, n) for n in names], dtype=np.int32)
    joint_ids = ids(obj_t.mjOBJ_JOINT, JOINT_NAMES)
    trunk = _id(model, obj_t.mjOBJ_BODY, "trunk")
    root = int(model.body_jntadr[trunk])
    if root < 0 or model.jnt_type[root] != mujoco.mjtJoint.mjJNT_FREE:
        raise ValueError("robot_index: body 'trunk' has no free joint")
    act = ids(obj_t.mjOBJ_ACTUATOR, [n[: -len("_joint")] for n in JOINT_NAMES])
    trunk_geom = _id(model, obj_t.mjOBJ_GEOM, "trunk")
    if model.geom_type[trunk_geom] != mujoco.mjtGeom.mjGEOM_BOX:
        raise ValueError("robot_index: geom 'trunk' is not a box")
    if not np.array_equal(model.actuator_trnid[act, 0], joint_ids):
        raise ValueError("robot_index: actuators do not drive the joints of the same names")
    return RobotIndex(
        trunk_body=trunk,
        base_qpos_adr=int(model.jnt_qposadr[root]),
        base_qvel_adr=int(model.jnt_dofadr[root]),
        joint_ids=joint_ids,
        qpos_adr=model.jnt_qposadr[joint_ids].astype(np.int32),
        qvel_adr=model.jnt_dofadr[joint_ids].astype(np.int32),
        actuator_ids=act,
        foot_geoms=ids(obj_t.mjOBJ_GEOM, [f"{leg}_foot" for leg in LEG_NAMES]),
        foot_sites=ids(obj_t.mjOBJ_SITE, [f"{leg}_foot_site" for leg in LEG_NAMES]),
        calf_geoms=ids(obj_t.mjOBJ_GEOM, [f"{leg}_calf" for leg in LEG_NAMES]),
        thigh_geoms=ids(obj_t.mjOBJ_GEOM, [f"{leg}_thigh" for leg in LEG_NAMES]),
        knee_geoms=ids(obj_t.mjOBJ_GEOM, [f"{leg}_knee" for leg in LEG_NAMES]),
        shin_geoms=ids(obj_t.mjOBJ_GEOM, [f"{leg}_shin" for leg in LEG_NAMES]),
        trunk_geom=trunk_geom,
        terrain_geom=_id(model, obj_t.mjOBJ_GEOM, "terrain"),
        imu_site=_id(model, obj_t.mjOBJ_SITE, "imu"),
        leg_bodies=ids(obj_t.mjOBJ_BODY, [n[: -len("_joint")] for n in JOINT_NAMES]),
        joint_range=model.jnt_range[joint_ids].astype(np.float32),
        torque_limit=model.actuator_ctrlrange[act, 1].astype(np.float32),
        trunk_half_extents=model.geom_size[trunk_geom].astype(np.float32),
    )


def _gain(name: str, g, batch_ndim: int) -> jnp.ndarray:
    """A gain as ``(..., 12)``-broadcastable: scalar, ``(...)`` per robot, or ``(..., 12)``."""
    g = jnp.asarray(g, dtype=jnp.float32)
    if g.ndim == batch_ndim + 1:
        if g.shape[-1] not in (1, 12):
            raise ValueError(
                f"pd_torque: argument '{name}' has shape {g.shape}; expected per joint (..., 12) "
                f"with {batch_ndim} batch axes, per robot (...,) or a scalar"
            )
        return g
    if g.ndim <= batch_ndim:
        return g[..., None]
    raise ValueError(
        f"pd_torque: argument '{name}' has shape {g.shape}; expected at most {batch_ndim + 1} axes "
        "(per joint (..., 12), per robot (...,) or a scalar)"
    )


def pd_torque(
    action,
    q,
    qd,
    *,
    q_default,
    kp,
    kd,
    action_scale: float,
    torque_limit,
    motor_strength=1.0,
) -> jnp.ndarray:
    """The paper's joint PD law, clipped to the torque limits.

    ``tau = clip(motor_strength * (kp (q_default + action_scale a - q) - kd qd), -limit, limit)``

    Args:
      action: ``(..., 12)`` policy action (unitless).
      q: ``(..., 12)`` rad, measured joint angles.
      qd: ``(..., 12)`` rad/s, measured joint velocities.
      q_default: ``(12,)`` or ``(..., 12)`` rad, the action offset.
      kp: N m / rad: a scalar, per robot ``(...)`` (the batch axes of ``action``), or per joint
        ``(..., 12)`` with as many axes as ``action`` (a shared per-joint ``(12,)`` for a batch is
        written ``kp[None]``).
      kd: N m s / rad, same forms as ``kp``.
      action_scale: rad per action unit.
      torque_limit: scalar or ``(12,)`` / ``(..., 12)`` N m, > 0.
      motor_strength: multiplier of the torque before clipping, same forms as ``kp``.

    Returns:
      ``(..., 12)`` N m joint torques (the batch shape of all arguments broadcast).

    Example:
      >>> tau = pd_torque(jnp.ones(12), jnp.zeros(12), jnp.zeros(12), q_default=jnp.zeros(12),
      ...                 kp=40.0, kd=1.0, action_scale=0.25, torque_limit=55.0)
      >>> float(tau[0])  # 40 * 0.25
      10.0
    """
    a = _validate.trailing("pd_torque", "action", action, (12,))
    q = _validate.trailing("pd_torque", "q", q, (12,))
    qd = _validate.trailing("pd_torque", "qd", qd, (12,))
    q0 = _validate.trailing("pd_torque", "q_default", q_default, (12,))
    limit = jnp.asarray(torque_limit, dtype=jnp.float32)
    if limit.ndim and limit.shape[-1] not in (1, 12):
        raise ValueError(
            f"pd_torque: argument 'torque_limit' has shape {limit.shape}; expected () or (..., 12)"
        )
    nb = len(_validate.broadcast_batch("pd_torque", action=(a, 1), q=(q, 1), qd=(qd, 1)))
    kp = _gain("kp", kp, nb)
    kd = _gain("kd", kd, nb)
    strength = _gain("motor_strength", motor_strength, nb)
    tau = strength * (kp * (q0 + action_scale * a - q) - kd * qd)
    return jnp.clip(tau, -limit, limit)


def _contact_solution(data):
    """``(contact, efc_force)`` of an MJX (``impl="jax"``) ``Data``: not public in mjx 3.17."""
    impl = getattr(data, "_impl", None)
    contact = getattr(impl, "contact", None)
    if contact is None or not hasattr(impl, "efc_force"):
        raise TypeError(
            "contact forces need an mjx.Data of the JAX implementation (mjx.put_model(..., "
            "impl='jax')); got " + type(data).__name__
        )
    return contact, impl.efc_force


def _contact_frame_forces(model, data) -> tuple[jnp.ndarray, object]:
    """``(ncon, 3)`` contact-frame force (normal, tangent 1, tangent 2) of every contact slot."""
    contact, efc_force = _contact_solution(data)
    dims = np.asarray(contact.dim)
    adr = np.asarray(contact.efc_address)
    ncon = dims.shape[0]
    out = jnp.zeros((ncon, 3), dtype=efc_force.dtype)
    pyramidal = int(model.opt.cone) == int(mujoco.mjtCone.mjCONE_PYRAMIDAL)
    for dim in np.unique(dims):
        sel = np.nonzero((dims == dim) & (adr >= 0))[0]
        if sel.size == 0:
            continue
        dim = int(dim)
        if dim == 1:
            f = jnp.stack([efc_force[adr[sel]], *([jnp.zeros(sel.size, efc_force.dtype)] * 2)], -1)
        elif pyramidal:
            rows = efc_force[adr[sel, None] + np.arange(2 * (dim - 1))[None]]
            mu = contact.friction[sel, :2]
            f = jnp.concatenate(
                [rows.sum(-1, keepdims=True), (rows[:, 0:4:2] - rows[:, 1:4:2]) * mu], axis=-1
            )
        else:
            f = efc_force[adr[sel, None] + np.arange(3)[None]]
        out = out.at[sel].set(f)
    return out, contact


def geom_contact_forces(model, data, geom_ids) -> jnp.ndarray:
    """World-frame contact force on each of some geoms, summed over its contacts.

    Args:
      model: the ``mjx.Model`` (``impl="jax"``; its cone type, pyramidal or elliptic, is read).
      data: one robot's ``mjx.Data`` after ``mjx.step`` / ``mjx.forward`` (unbatched: use
        ``jax.vmap`` for a batch).
      geom_ids: ``(k,)`` static geom ids (e.g. ``RobotIndex.foot_geoms``).

    Returns:
      ``(k, 3)`` N, world frame: the force the other geoms (the terrain) exert on each geom
      (normal + friction; torsional/rolling friction moments are not included). Zero for a geom
      without contact.
    """
    geom_ids = np.asarray(geom_ids, dtype=np.int32).reshape(-1)
    f_local, contact = _contact_frame_forces(model, data)
    if f_local.shape[0] == 0:
        return jnp.zeros((geom_ids.size, 3), dtype=f_local.dtype)
    W_f = jnp.einsum("ci,cij->cj", f_local, contact.frame)
    touching = (contact.dist < contact.includemargin).astype(W_f.dtype)
    g = contact.geom
    # force of geom 0 on geom 1 is +W_f; on geom 0 it is -W_f
    sign = (g[None, :, 1] == geom_ids[:, None]).astype(W_f.dtype) - (
        g[None, :, 0] == geom_ids[:, None]
    ).astype(W_f.dtype)
    return (sign * touching[None]) @ W_f


def foot_contact_forces(model, data, index: RobotIndex) -> jnp.ndarray:
    """Contact force of the terrain on each foot, world frame.

    Used by the CoP stability reward (normal forces) and the stumble penalty
    (``|f_xy| > 5 |f_z|``).

    Args:
      model: the ``mjx.Model`` (``impl="jax"``).
      data: one robot's ``mjx.Data`` (unbatched; ``jax.vmap`` for a batch).
      index: the model's ``RobotIndex``.

    Returns:
      ``W_f_feet``: ``(4, 3)`` N, FR, FL, RR, RL; normal plus friction, summed over each foot
      sphere's contacts; zero for a foot in the air. Standing still, ``W_f_feet[:, 2].sum()`` is
      the robot's weight ``m g``.
    """
    return geom_contact_forces(model, data, index.foot_geoms)


def collision_counts(model, data, index: RobotIndex, threshold: float = 0.1) -> jnp.ndarray:
    """Number of thigh and calf links touching the terrain (the paper's collision penalty count).

    As legged_gym: a link counts when its contact force exceeds ``threshold`` N. A calf link's
    force is the sum over its calf capsule, knee sphere and shin sphere. Only geoms that collide
    with the terrain can count (``build_model(terrain_collision=...)``: ``"feet+knees"`` sees
    knees and shins, ``"feet+legs"`` and ``"all"`` the whole thigh and calf; with ``"feet"`` the
    count is always 0).

    Args:
      model, data, index: as ``foot_contact_forces``.
      threshold: N.

    Returns:
      ``()`` int32 in ``0..8``.
    """
    calf_parts = np.stack([index.calf_geoms, index.knee_geoms, index.shin_geoms])  # (3, 4)
    f = geom_contact_forces(model, data, np.concatenate([index.thigh_geoms, calf_parts.ravel()]))
    thigh, calf = f[:4], f[4:].reshape(3, 4, 3).sum(0)
    links = jnp.concatenate([thigh, calf])
    return jnp.sum(jnp.linalg.norm(links, axis=-1) > threshold).astype(jnp.int32)


def trunk_contact(model, data, index: RobotIndex, threshold: float = 1.0) -> jnp.ndarray:
    """Whether the trunk box touches the terrain (legged_gym: base contact force > 1 N).

    Only meaningful with ``build_model(terrain_collision="all")``; otherwise the trunk does not
    collide, this is always ``False`` and base contact must be detected from the terrain array.

    Args:
      model, data, index: as ``foot_contact_forces``.
      threshold: N.

    Returns:
      ``()`` bool.
    """
    f = geom_contact_forces(model, data, np.array([index.trunk_geom]))
    return jnp.linalg.norm(f[0]) > threshold
