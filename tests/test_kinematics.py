"""Laws of the analytic leg kinematics in ``jaxloco.kinematics``."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from jaxloco import kinematics as K

G = K.A1_GEOMETRY
OFFSET, L1, L2 = G.thigh_offset, G.thigh_length, G.calf_length
HIPS = np.array(G.hip_positions)
SIDES = np.array(K.LEG_SIDES)

angle = st.floats(-3.0, 3.0, width=32, allow_subnormal=False)  # rad, any configuration
joint_vectors = hnp.arrays(np.float32, (12,), elements=angle)

# jitted once, so that the many small calls of the property tests do not re-trace
fk = jax.jit(K.foot_positions)
fk_jac = jax.jit(K.foot_jacobian)
full_jac = jax.jit(jax.jacfwd(K.foot_positions))


def _rx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _reference_foot(q3, leg):
    """The chain written as matrix products, in float64: hip + Rx(a)(off + Ry(t)(l1 + Ry(c) l2))."""
    a, t, c = (float(v) for v in q3)
    down1, down2 = np.array([0, 0, -L1]), np.array([0, 0, -L2])
    off = np.array([0, SIDES[leg] * OFFSET, 0])
    return HIPS[leg] + _rx(a) @ (off + _ry(t) @ (down1 + _ry(c) @ down2))


def _thigh_joint(q3, leg):
    return HIPS[leg] + _rx(float(q3[0])) @ np.array([0, SIDES[leg] * OFFSET, 0])


def test_zero_angles_put_each_foot_straight_below_its_thigh_joint():
    feet = np.asarray(K.foot_positions(jnp.zeros(12)))
    want = HIPS + np.stack([np.zeros(4), SIDES * OFFSET, -np.full(4, L1 + L2)], -1)
    np.testing.assert_allclose(feet, want, atol=1e-6)
    # FR: (0.183, -0.047 - 0.08505, -0.4)
    np.testing.assert_allclose(feet[0], [0.183, -0.13205, -0.4], atol=1e-6)


@given(joint_vectors)
def test_matches_the_chain_of_rotation_matrices(q):
    feet = np.asarray(K.foot_positions(q))
    want = np.stack([_reference_foot(q[3 * k : 3 * k + 3], k) for k in range(4)])
    np.testing.assert_allclose(feet, want, atol=2e-6)


def test_positive_thigh_angle_swings_the_knee_backward_and_calf_folds_forward():
    q = np.zeros(12, np.float32)
    q[1] = 0.5  # FR thigh
    bodies = np.asarray(K.leg_body_positions(q))
    knee = bodies[0, 2]
    np.testing.assert_allclose(knee - bodies[0, 1], [-L1 * np.sin(0.5), 0, -L1 * np.cos(0.5)],
                               atol=1e-6)
    q[2] = -1.0  # FR calf negative: the foot comes forward of the knee
    foot = np.asarray(K.foot_positions(q))[0]
    assert foot[0] > knee[0]


@given(joint_vectors)
def test_left_right_mirror_symmetry(q):
    # Mirroring y maps a right leg with angles (a, t, c) onto its left twin with (-a, t, c).
    q = q.reshape(4, 3)
    mirrored = q[[1, 0, 3, 2]] * np.array([-1.0, 1.0, 1.0], np.float32)
    feet = np.asarray(K.foot_positions(q.reshape(12)))
    feet_m = np.asarray(K.foot_positions(mirrored.reshape(12)))
    np.testing.assert_allclose(feet_m[[1, 0, 3, 2]] * np.array([1, -1, 1]), feet, atol=2e-6)


@given(joint_vectors)
def test_leg_length_is_bounded_by_the_straight_leg(q):
    feet = np.asarray(K.foot_positions(q), np.float64)
    reach = np.linalg.norm(feet - HIPS, axis=-1)
    assert np.all(reach <= np.sqrt(OFFSET**2 + (L1 + L2) ** 2) + 1e-6)
    assert np.all(reach <= G.max_reach + 1e-6)
    # and is never shorter than the sideways offset (the sagittal part can fold to zero length)
    assert np.all(reach >= OFFSET - 1e-6)


@given(joint_vectors)
def test_thigh_joint_to_foot_distance_is_the_law_of_cosines_in_the_calf_angle(q):
    # |thigh joint -> foot|^2 = l1^2 + l2^2 + 2 l1 l2 cos(calf); the calf continues the thigh at 0
    feet = np.asarray(K.foot_positions(q), np.float64)
    q3 = q.reshape(4, 3)
    got = np.array([np.sum((feet[k] - _thigh_joint(q3[k], k)) ** 2) for k in range(4)])
    want = L1**2 + L2**2 + 2 * L1 * L2 * np.cos(q3[:, 2].astype(np.float64))
    np.testing.assert_allclose(got, want, atol=2e-6)


@given(joint_vectors)
def test_body_positions_are_hip_thigh_calf_foot_with_the_link_lengths(q):
    bodies = np.asarray(K.leg_body_positions(q), np.float64)  # (4 legs, 4 points, 3)
    np.testing.assert_allclose(bodies[:, 0], HIPS, atol=1e-7)
    np.testing.assert_allclose(bodies[:, 3], np.asarray(K.foot_positions(q)), atol=0)
    np.testing.assert_allclose(np.linalg.norm(bodies[:, 1] - bodies[:, 0], axis=-1), OFFSET,
                               atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(bodies[:, 2] - bodies[:, 1], axis=-1), L1, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(bodies[:, 3] - bodies[:, 2], axis=-1), L2, atol=1e-6)


@given(joint_vectors)
def test_each_foot_depends_only_on_its_own_legs_three_angles(q):
    full = np.asarray(full_jac(q))  # (4, 3, 12)
    blocks = np.asarray(fk_jac(q))  # (4, 3, 3)
    for k, j in itertools.product(range(4), range(4)):
        block = full[k, :, 3 * j : 3 * j + 3]
        if j == k:
            np.testing.assert_allclose(block, blocks[k], atol=1e-6)
        else:
            assert np.all(block == 0.0), (k, j)


def test_foot_jacobian_matches_central_finite_differences_of_the_float64_chain():
    rng = np.random.default_rng(0)
    q = rng.uniform(-1.0, 1.0, 12)
    eps = 1e-6
    J = np.asarray(K.foot_jacobian(jnp.asarray(q, jnp.float32)))
    for k, j in itertools.product(range(4), range(3)):
        dq = np.zeros(3)
        dq[j] = eps
        q3 = q[3 * k : 3 * k + 3]
        fd = (_reference_foot(q3 + dq, k) - _reference_foot(q3 - dq, k)) / (2 * eps)
        np.testing.assert_allclose(J[k, :, j], fd, atol=1e-5)


@pytest.mark.parametrize("batch", [(), (1,), (5,), (2, 3), (2, 1, 3)])
def test_batch_axes_of_any_rank_match_a_loop(batch):
    rng = np.random.default_rng(len(batch))
    q = rng.uniform(-np.pi, np.pi, batch + (12,)).astype(np.float32)
    feet = np.asarray(fk(q))
    jac = np.asarray(fk_jac(q))
    bodies = np.asarray(K.leg_body_positions(q))
    assert feet.shape == batch + (4, 3)
    assert jac.shape == batch + (4, 3, 3)
    assert bodies.shape == batch + (4, 4, 3)
    for idx in np.ndindex(*batch):
        np.testing.assert_allclose(feet[idx], np.asarray(fk(q[idx])), atol=1e-7)
        np.testing.assert_allclose(jac[idx], np.asarray(fk_jac(q[idx])), atol=1e-6)


def test_default_joint_angles_are_legged_gyms_a1_stance():
    q = K.A1_DEFAULT_JOINT_ANGLES
    assert q.shape == (12,) and q.dtype == np.float32
    np.testing.assert_array_equal(q.reshape(4, 3)[:, 0], np.float32([-0.1, 0.1, -0.1, 0.1]))
    np.testing.assert_array_equal(q.reshape(4, 3)[:, 1], np.float32([0.8, 0.8, 1.0, 1.0]))
    np.testing.assert_array_equal(q.reshape(4, 3)[:, 2], np.float32([-1.5] * 4))
    with pytest.raises(ValueError):
        q[0] = 0.0  # read-only: one source of truth
    feet = np.asarray(K.foot_positions(q))
    # A stance: feet below the hips, outward of them, roughly at the standing height.
    assert np.all(feet[:, 2] < -0.25) and np.all(feet[:, 2] > -0.3)
    assert np.all(np.abs(feet[:, 1]) > np.abs(HIPS[:, 1]) + OFFSET)


def test_integer_angles_are_cast_and_geometry_is_a_static_jit_argument():
    np.testing.assert_allclose(K.foot_positions(np.zeros(12, np.int32)),
                               K.foot_positions(np.zeros(12, np.float32)))
    fk = jax.jit(K.foot_positions, static_argnames="geometry")
    long = K.LegGeometry(thigh_length=0.25, calf_length=0.25)
    z = np.asarray(fk(jnp.zeros(12), geometry=long))[:, 2]
    np.testing.assert_allclose(z, -0.5, atol=1e-6)


def test_geometry_rejects_bad_values():
    with pytest.raises(ValueError, match="'thigh_length'"):
        K.LegGeometry(thigh_length=0.0)
    with pytest.raises(ValueError, match="'hip_positions'"):
        K.LegGeometry(hip_positions=((0.0, 0.0, 0.0),))
    with pytest.raises(ValueError, match="'foot_radius'"):
        K.LegGeometry(foot_radius=-0.01)


@pytest.mark.parametrize("fn", [K.foot_positions, K.foot_jacobian, K.leg_body_positions])
def test_wrong_shape_names_the_argument(fn):
    with pytest.raises(ValueError, match=r"'q' has shape \(4, 3\); expected \(\.\.\., 12\)"):
        fn(jnp.zeros((4, 3)))


def _mjcf(geometry):
    """A floating trunk with four 3-DoF legs built from ``geometry`` (no dynamics needed)."""
    legs = []
    for name, hip, side in zip(K.LEG_NAMES, geometry.hip_positions, K.LEG_SIDES, strict=True):
        hx, hy, hz = hip
        legs.append(f"""
      <body name="{name}_hip" pos="{hx} {hy} {hz}">
        <joint name="{name}_hip_joint" axis="1 0 0"/>
        <geom size="0.01" mass="0.1"/>
        <body name="{name}_thigh" pos="0 {side * geometry.thigh_offset} 0">
          <joint name="{name}_thigh_joint" axis="0 1 0"/>
          <geom size="0.01" mass="0.1"/>
          <body name="{name}_calf" pos="0 0 {-geometry.thigh_length}">
            <joint name="{name}_calf_joint" axis="0 1 0"/>
            <geom size="0.01" mass="0.1"/>
            <body name="{name}_foot" pos="0 0 {-geometry.calf_length}">
              <geom size="{geometry.foot_radius}" mass="0.01"/>
            </body>
          </body>
        </body>
      </body>""")
    return f"""<mujoco><worldbody><body name="trunk"><freejoint/><geom size="0.05" mass="1"/>
    {''.join(legs)}</body></worldbody></mujoco>"""


def test_matches_mujoco_kinematics_of_the_same_geometry():
    mujoco = pytest.importorskip("mujoco")
    model = mujoco.MjModel.from_xml_string(_mjcf(G))
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    feet_ids = [model.body(f"{n}_foot").id for n in K.LEG_NAMES]
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 12)
        data.qpos[:] = np.concatenate([[0, 0, 0, 1, 0, 0, 0], q])  # trunk at the origin
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(np.asarray(K.foot_positions(jnp.asarray(q, jnp.float32))),
                                   data.xpos[feet_ids], atol=1e-5)
