"""Tests of the A1 model and ``jaxloco.robot``: model facts, kinematics against the analytic
``jaxloco.kinematics``, the PD law, standing, and contact forces against plain MuJoCo.

Plain ``mujoco`` (C) does the long simulations; MJX is compiled once (``test_mjx_standing``).
"""

import functools

import hypothesis.extra.numpy as hnp
import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from mujoco import mjx

from jaxloco import kinematics, robot

CONFIG = robot.RobotConfig()
G = 9.81


@functools.cache
def _model(terrain_collision="feet+legs", cone="pyramidal"):
    m = robot.build_model(terrain_collision=terrain_collision)
    if cone == "elliptic":
        m.opt.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    return m


def _total_mass(m):
    return float(m.body_subtreemass[robot.robot_index(m).trunk_body])


def _settle(m, seconds=2.0, data=None, record=False):
    """Plain MuJoCo: PD law at the default angles with zero action, from the home keyframe."""
    idx = robot.robot_index(m)
    d = mujoco.MjData(m) if data is None else data
    if data is None:
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    heights = []
    for _ in range(round(seconds / m.opt.timestep)):
        tau = (
            CONFIG.kp * (CONFIG.q_default - d.qpos[idx.qpos_adr]) - CONFIG.kd * d.qvel[idx.qvel_adr]
        )
        d.ctrl[idx.actuator_ids] = np.clip(tau, -idx.torque_limit, idx.torque_limit)
        mujoco.mj_step(m, d)
        heights.append(d.qpos[2])
    mujoco.mj_forward(m, d)
    return (d, np.array(heights)) if record else d


def _mujoco_geom_forces(m, d, geom_ids):
    """Reference: ``mj_contactForce`` per contact, rotated to the world, summed per geom."""
    out = np.zeros((len(geom_ids), 3))
    for i in range(d.ncon):
        c = d.contact[i]
        f = np.zeros(6)
        mujoco.mj_contactForce(m, d, i, f)
        W_f = f[:3] @ c.frame.reshape(3, 3)  # force of geom1 on geom2
        for k, g in enumerate(geom_ids):
            out[k] += W_f * (int(c.geom2 == g) - int(c.geom1 == g))
    return out


# ------------------------------------------------------------------------------------ the model
@pytest.mark.parametrize("option", list(robot.TERRAIN_COLLISION))
def test_model_compiles_and_only_robot_terrain_pairs_collide(option):
    m = robot.build_model(terrain_collision=option)
    idx = robot.robot_index(m)
    assert (m.nq, m.nv, m.nu) == (19, 18, 12)
    assert m.opt.timestep == 0.005
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    assert m.opt.cone == mujoco.mjtCone.mjCONE_PYRAMIDAL
    assert m.opt.solver == mujoco.mjtSolver.mjSOL_NEWTON
    assert (m.opt.iterations, m.opt.ls_iterations) == (1, 5)
    assert m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    robot_geoms = np.arange(m.ngeom) != idx.terrain_geom
    # robot geoms never collide with each other: contype 0 everywhere on the robot
    assert np.all(m.geom_contype[robot_geoms] == 0)
    assert (m.geom_contype[idx.terrain_geom], m.geom_conaffinity[idx.terrain_geom]) == (1, 0)
    colliding = set(np.nonzero(m.geom_conaffinity & m.geom_contype[idx.terrain_geom])[0])
    by_role = {
        "foot": idx.foot_geoms,
        "calf": idx.calf_geoms,
        "thigh": idx.thigh_geoms,
        "knee": idx.knee_geoms,
        "shin": idx.shin_geoms,
        "trunk": [idx.trunk_geom],
    }
    want = {int(g) for role in robot.TERRAIN_COLLISION[option] for g in by_role[role]}
    assert colliding == want
    # MJX primitives only (no cylinder/ellipsoid/mesh that MJX cannot collide with an hfield)
    ok = {mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_BOX}
    assert all(mujoco.mjtGeom(t) in ok for t in m.geom_type[robot_geoms])


def test_total_mass_is_a1s():
    m = _model()
    idx = robot.robot_index(m)
    # 4.713 + 4 (0.696 + 1.013 + 0.166 + 0.06) = 12.453 kg (foot merged into the calf body)
    assert _total_mass(m) == pytest.approx(12.453, abs=1e-9)
    mass = m.body_mass[idx.leg_bodies].reshape(4, 3)
    np.testing.assert_allclose(mass, np.tile([0.696, 1.013, 0.226], (4, 1)), atol=1e-12)
    assert m.body_mass[idx.trunk_body] == pytest.approx(4.713)
    # every inertia positive and satisfying the triangle inequality (a physical body)
    inertia = m.body_inertia[1:]
    assert np.all(inertia > 0)
    assert np.all(inertia.sum(-1, keepdims=True) - inertia >= inertia)


def test_names_order_and_limits():
    m = _model()
    idx = robot.robot_index(m)
    assert robot.JOINT_NAMES[:3] == ("FR_hip_joint", "FR_thigh_joint", "FR_calf_joint")
    assert [m.joint(int(j)).name for j in idx.joint_ids] == list(robot.JOINT_NAMES)
    np.testing.assert_array_equal(idx.qpos_adr, np.arange(7, 19))
    np.testing.assert_array_equal(idx.qvel_adr, np.arange(6, 18))
    np.testing.assert_array_equal(m.actuator_trnid[idx.actuator_ids, 0], idx.joint_ids)
    axes = np.tile([[1, 0, 0], [0, 1, 0], [0, 1, 0]], (4, 1))
    np.testing.assert_array_equal(m.jnt_axis[idx.joint_ids], axes)
    np.testing.assert_allclose(idx.joint_range, CONFIG.joint_range, atol=1e-7)
    np.testing.assert_allclose(idx.torque_limit, np.tile([20.0, 55.0, 55.0], 4))
    np.testing.assert_allclose(m.actuator_ctrlrange[:, 0], -idx.torque_limit)
    np.testing.assert_allclose(idx.trunk_half_extents, [0.1335, 0.097, 0.057], atol=1e-7)
    for leg, g, s in zip(kinematics.LEG_NAMES, idx.foot_geoms, idx.foot_sites, strict=True):
        assert m.geom(int(g)).name == f"{leg}_foot" and m.site(int(s)).name == f"{leg}_foot_site"
        assert m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE
        assert m.geom_size[g, 0] == pytest.approx(kinematics.A1_GEOMETRY.foot_radius)
    assert m.site(idx.imu_site).name == "imu" and m.site_bodyid[idx.imu_site] == idx.trunk_body
    key = m.key("home")
    np.testing.assert_allclose(key.qpos[:7], [0, 0, CONFIG.start_height, 1, 0, 0, 0])
    np.testing.assert_allclose(key.qpos[idx.qpos_adr], CONFIG.q_default, atol=1e-7)


def test_xml_defaults_agree_with_robot_config():
    """The MJCF's own limits are the ones RobotConfig writes (one set of published values)."""
    m = mujoco.MjModel.from_xml_path(str(robot.XML_PATH))
    joints = [m.joint(n).id for n in robot.JOINT_NAMES]
    np.testing.assert_allclose(m.jnt_range[joints], CONFIG.joint_range, atol=1e-7)
    acts = [m.actuator(n[: -len("_joint")]).id for n in robot.JOINT_NAMES]
    np.testing.assert_allclose(m.actuator_ctrlrange[acts, 1], CONFIG.torque_limit)
    assert m.body("trunk").pos[2] == pytest.approx(CONFIG.start_height)


def test_robot_config_and_build_model_reject_bad_arguments():
    with pytest.raises(ValueError, match="terrain_collision"):
        robot.build_model(terrain_collision="legs")
    with pytest.raises(ValueError, match="hfield_data"):
        robot.build_model(np.zeros(10), np.ones(4))
    with pytest.raises(ValueError, match="hfield_data"):
        robot.build_model(np.full((3, 3), 2.0), np.ones(4))
    with pytest.raises(ValueError, match="hfield_size"):
        robot.build_model(np.zeros((3, 3)), np.ones(3))
    with pytest.raises(ValueError, match="default_joint_angles"):
        robot.RobotConfig(default_joint_angles=(0.0,) * 11)
    with pytest.raises(ValueError, match="kp"):
        robot.RobotConfig(kp=0.0)
    with pytest.raises(ValueError, match="no geom named 'terrain'"):
        robot.robot_index(mujoco.MjModel.from_xml_path(str(robot.XML_PATH)))


def test_heightfield_data_is_kept_and_laid_out_rows_along_y():
    data = np.full((21, 41), 0.5, np.float32)
    data[0:3, -3:] = 0.25  # rows 0-2 = the -y edge, last 3 columns = the +x edge
    size, pos = np.array([2.0, 1.0, 0.4, 0.1]), np.array([1.0, 0.0, -0.1])
    m = robot.build_model(data, size, pos, terrain_collision="feet")
    np.testing.assert_array_equal(m.hfield_data.reshape(21, 41), data)  # not renormalised
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    geomid = np.zeros(1, np.int32)

    def height(x, y):
        origin = np.array([x, y, 2.0])
        groups = np.array([1, 0, 0, 0, 0, 0], np.uint8)  # the terrain's group only
        return 2.0 - mujoco.mj_ray(m, d, origin, np.array([0, 0, -1.0]), groups, 1, -1, geomid)

    assert height(0.0, 0.0) == pytest.approx(-0.1 + 0.5 * 0.4, abs=1e-6)
    assert height(2.95, -0.95) == pytest.approx(-0.1 + 0.25 * 0.4, abs=1e-6)
    assert height(-0.95, 0.95) == pytest.approx(-0.1 + 0.5 * 0.4, abs=1e-6)


# ------------------------------------------------------------------------------------ kinematics
_LOWER, _UPPER = CONFIG.joint_range[:, 0], CONFIG.joint_range[:, 1]


@given(
    u=hnp.arrays(np.float64, 12, elements=st.floats(0.0, 1.0)),
    pos=hnp.arrays(np.float64, 3, elements=st.floats(-2.0, 2.0)),
    quat=hnp.arrays(np.float64, 4, elements=st.floats(-1.0, 1.0)).filter(
        lambda q: np.linalg.norm(q) > 0.1
    ),
)
def test_foot_sites_match_analytic_kinematics(u, pos, quat):
    """MuJoCo's foot sites in the trunk frame are ``kinematics.foot_positions`` (any base pose)."""
    m = _model()
    idx = robot.robot_index(m)
    q = _LOWER + u * (_UPPER - _LOWER)
    d = mujoco.MjData(m)
    d.qpos[0:3], d.qpos[3:7] = pos, quat / np.linalg.norm(quat)
    d.qpos[idx.qpos_adr] = q
    mujoco.mj_kinematics(m, d)
    W_R_B = d.xmat[idx.trunk_body].reshape(3, 3)
    B_p_sites = (d.site_xpos[idx.foot_sites] - d.xpos[idx.trunk_body]) @ W_R_B
    B_p_feet = np.asarray(kinematics.foot_positions(jnp.asarray(q, jnp.float32)))
    np.testing.assert_allclose(B_p_feet, B_p_sites, atol=1e-5)
    # the leg bodies' origins too (hip, thigh, calf joints)
    B_p_bodies = (d.xpos[idx.leg_bodies] - d.xpos[idx.trunk_body]) @ W_R_B
    B_p_chain = np.asarray(kinematics.leg_body_positions(jnp.asarray(q, jnp.float32)))[:, :3]
    np.testing.assert_allclose(B_p_chain.reshape(12, 3), B_p_bodies, atol=1e-5)


# ------------------------------------------------------------------------------------ PD law
def _pd(action, q, qd, **kw):
    args = dict(
        q_default=CONFIG.q_default,
        kp=CONFIG.kp,
        kd=CONFIG.kd,
        action_scale=CONFIG.action_scale,
        torque_limit=CONFIG.torque_limit,
    )
    args.update(kw)
    return np.asarray(robot.pd_torque(action, q, qd, **args))


def test_pd_torque_worked_example_and_clipping():
    q0 = CONFIG.q_default
    a = np.zeros(12, np.float32)
    a[1] = 2.0  # FR thigh target q0 + 0.5
    qd = np.zeros(12, np.float32)
    qd[2] = 3.0  # FR calf moving
    tau = _pd(a, q0, qd)
    # thigh: 40 * 0.25 * 2 = 20 N m; calf: -1.0 * 3 = -3 N m; the rest 0
    np.testing.assert_allclose(tau[:3], [0.0, 20.0, -3.0], atol=1e-5)
    np.testing.assert_allclose(tau[3:], 0.0, atol=1e-5)
    # clipping: 40 * 0.25 * 10 = 100 -> 20 (hip) / 55 (thigh, calf); symmetric
    big = _pd(np.full(12, 10.0), q0, np.zeros(12))
    np.testing.assert_allclose(big, CONFIG.torque_limit)
    np.testing.assert_allclose(_pd(np.full(12, -10.0), q0, np.zeros(12)), -CONFIG.torque_limit)
    # motor strength scales before the clip: 0.5 * 20 = 10
    assert _pd(a, q0, qd, motor_strength=0.5)[1] == pytest.approx(10.0)


@given(
    kp=hnp.arrays(np.float32, 3, elements=st.floats(20.0, 60.0, width=32)),
    kd=hnp.arrays(np.float32, 3, elements=st.floats(0.5, 2.0, width=32)),
    strength=hnp.arrays(np.float32, (3, 12), elements=st.floats(0.75, 1.25, width=32)),
    a=hnp.arrays(np.float32, (3, 12), elements=st.floats(-3.0, 3.0, width=32)),
    qd=hnp.arrays(np.float32, (3, 12), elements=st.floats(-20.0, 20.0, width=32)),
)
def test_pd_torque_per_robot_gains_equal_robot_by_robot(kp, kd, strength, a, qd):
    """Batched per-robot (B,) and per-joint (B, 12) gains == each robot computed alone."""
    q = np.broadcast_to(CONFIG.q_default, (3, 12))
    batched = _pd(a, q, qd, kp=kp, kd=kd, motor_strength=strength)
    per_joint = _pd(a, q, qd, kp=np.repeat(kp[:, None], 12, 1), kd=kd[:, None])
    for b in range(3):
        alone = _pd(a[b], q[b], qd[b], kp=kp[b], kd=kd[b], motor_strength=strength[b])
        np.testing.assert_allclose(batched[b], alone, rtol=1e-6, atol=1e-5)
        unit = _pd(a[b], q[b], qd[b], kp=kp[b], kd=kd[b])
        np.testing.assert_allclose(per_joint[b], unit, rtol=1e-6, atol=1e-5)
    assert np.all(np.abs(batched) <= CONFIG.torque_limit + 1e-6)


def test_pd_torque_rejects_bad_shapes():
    z = np.zeros(12)
    with pytest.raises(ValueError, match="'action'"):
        _pd(np.zeros(11), z, z)
    with pytest.raises(ValueError, match="'kp'"):
        _pd(z, z, z, kp=np.ones(5))
    with pytest.raises(ValueError, match="'kd'"):
        _pd(z, z, z, kd=np.ones((2, 3, 12)))


# ------------------------------------------------------------------------------------ standing
def test_standing_plain_mujoco():
    """Dropped from 0.42 m with zero action: settles at a stable height, upright, weight on feet."""
    m = _model()
    idx = robot.robot_index(m)
    d, h = _settle(m, seconds=3.0, record=True)
    # measured here (mujoco 4.0.1): 0.279 m at 3 s, creeping down to 0.277 m by 8 s
    assert 0.26 < h[-1] < 0.30
    assert np.ptp(h[-100:]) < 2e-3  # last 0.5 s: steady
    assert h.min() > 0.22  # never collapsed
    B_up = d.xmat[idx.trunk_body].reshape(3, 3)[:, 2]
    assert B_up[2] > 0.99  # upright
    assert np.abs(d.qvel).max() < 0.05
    f = _mujoco_geom_forces(m, d, idx.foot_geoms)
    assert f[:, 2].sum() == pytest.approx(_total_mass(m) * G, rel=0.01)
    assert np.all(f[:, 2] > 20.0)  # all four feet carry load


# ------------------------------------------------------------------------------------ contacts
@pytest.mark.parametrize("cone", ["pyramidal", "elliptic"])
def test_foot_contact_forces_match_mj_contactForce(cone):
    """Same state: robot.foot_contact_forces (on mjx.put_data) == mj_contactForce per foot."""
    m = _model(cone=cone)
    idx = robot.robot_index(m)
    d = _settle(m, seconds=1.5)
    ref = _mujoco_geom_forces(m, d, idx.foot_geoms)
    mx, dx = mjx.put_model(m, impl="jax"), mjx.put_data(m, d, impl="jax")
    got = np.asarray(robot.foot_contact_forces(mx, dx, idx))
    np.testing.assert_allclose(got, ref, atol=1e-3)
    assert got[:, 2].sum() == pytest.approx(_total_mass(m) * G, rel=0.01)
    assert np.abs(got[:, :2]).max() > 0.1  # friction is in there (the legs splay)
    assert int(robot.collision_counts(mx, dx, idx)) == 0
    assert not bool(robot.trunk_contact(mx, dx, idx))


def test_foot_contact_forces_on_a_heightfield_and_a_lifted_foot():
    rng = np.random.default_rng(0)
    data = (0.5 + 0.02 * rng.standard_normal((41, 41))).clip(0, 1).astype(np.float32)
    m = robot.build_model(data, [2.0, 2.0, 0.2, 0.1], [0.0, 0.0, -0.1],  # ground near z = 0
                          terrain_collision="feet+legs")
    idx = robot.robot_index(m)
    d = _settle(m, seconds=1.0)
    d.qpos[idx.qpos_adr[1]] -= 0.6  # FR thigh forward: FR foot leaves the ground
    mujoco.mj_forward(m, d)
    ref = _mujoco_geom_forces(m, d, idx.foot_geoms)
    got = np.asarray(
        robot.foot_contact_forces(mjx.put_model(m, impl="jax"), mjx.put_data(m, d, impl="jax"), idx)
    )
    np.testing.assert_allclose(got, ref, atol=1e-3)
    np.testing.assert_array_equal(got[0], 0.0)
    assert np.all(got[1:, 2] > 1.0)


@pytest.mark.parametrize("option", list(robot.TERRAIN_COLLISION))
def test_collision_counts_and_trunk_contact_after_a_limp_fall(option):
    """Motors off (damping only): the robot collapses; counts agree with mj_contactForce."""
    m = _model(option)
    idx = robot.robot_index(m)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    for _ in range(400):
        d.ctrl[idx.actuator_ids] = np.clip(-1.0 * d.qvel[idx.qvel_adr], -5.0, 5.0)
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    calf_parts = np.concatenate([idx.calf_geoms, idx.knee_geoms, idx.shin_geoms])
    f_calf = _mujoco_geom_forces(m, d, calf_parts).reshape(3, 4, 3).sum(0)
    f_links = np.concatenate([_mujoco_geom_forces(m, d, idx.thigh_geoms), f_calf])
    ref_legs = np.linalg.norm(f_links, axis=-1)
    ref_trunk = np.linalg.norm(_mujoco_geom_forces(m, d, [idx.trunk_geom]))
    mx, dx = mjx.put_model(m, impl="jax"), mjx.put_data(m, d, impl="jax")
    n = int(robot.collision_counts(mx, dx, idx))
    assert n == int(np.sum(ref_legs > 0.1))
    assert bool(robot.trunk_contact(mx, dx, idx)) == bool(ref_trunk > 1.0)
    if option == "feet":
        assert n == 0 and ref_trunk == 0.0
    else:  # measured: thighs (feet+legs, trunk sinks through) or calves + belly (all) touch
        assert n >= 2
    assert bool(robot.trunk_contact(mx, dx, idx)) is (option == "all")


@pytest.mark.slow
def test_mjx_standing_and_contact_forces():
    """MJX (impl="jax"), one compiled function: a 2 s settle reaches plain MuJoCo's height with the
    weight on the feet; and MJX's own collision + solve, on a state settled by plain MuJoCo, gives
    mj_contactForce's per-foot forces."""
    m = _model()
    idx = robot.robot_index(m)
    mx = mjx.put_model(m, impl="jax")
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    dx = mjx.put_data(m, d, impl="jax")
    d_settled = _settle(m, seconds=1.5)
    dx_settled = mjx.put_data(m, d_settled, impl="jax")

    def substep(dx, _):
        q, qd = dx.qpos[idx.qpos_adr], dx.qvel[idx.qvel_adr]
        tau = robot.pd_torque(
            jnp.zeros(12),
            q,
            qd,
            q_default=CONFIG.q_default,
            kp=CONFIG.kp,
            kd=CONFIG.kd,
            action_scale=CONFIG.action_scale,
            torque_limit=idx.torque_limit,
        )
        dx = mjx.step(mx, dx.replace(ctrl=dx.ctrl.at[idx.actuator_ids].set(tau)))
        return dx, dx.qpos[2]

    @jax.jit
    def run(dx, dx_settled):
        dx, z = jax.lax.scan(substep, dx, None, length=400)
        f_same_state = robot.foot_contact_forces(mx, mjx.forward(mx, dx_settled), idx)
        return (
            z,
            robot.foot_contact_forces(mx, dx, idx),
            robot.collision_counts(mx, dx, idx),
            f_same_state,
        )

    z, f, n, f_same_state = jax.device_get(run(dx, dx_settled))
    _, h_ref = _settle(m, seconds=2.0, record=True)
    assert z[-1] == pytest.approx(h_ref[-1], abs=3e-3)
    assert z.min() > 0.22
    assert f[:, 2].sum() == pytest.approx(_total_mass(m) * G, rel=0.02)
    assert np.all(f[:, 2] > 20.0)
    assert int(n) == 0
    ref = _mujoco_geom_forces(m, d_settled, idx.foot_geoms)
    np.testing.assert_allclose(f_same_state, ref, atol=5e-3)


def test_max_contact_points_caps_mjx_contact_slots():
    full = mjx.make_data(mjx.put_model(_model(), impl="jax"))
    capped_model = robot.build_model(terrain_collision="feet+legs", max_contact_points=8)
    capped = mjx.make_data(mjx.put_model(capped_model, impl="jax"))
    assert (full._impl.ncon, capped._impl.ncon) == (20, 8)  # 4 spheres x 1 + 8 capsules x 2
    with pytest.raises(ValueError, match="max_contact_points"):
        robot.build_model(max_contact_points=0)
