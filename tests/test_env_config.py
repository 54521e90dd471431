"""The environment does what its config says: every ``RobotConfig`` field given to
``EnvConfig.robot`` reaches the compiled MuJoCo model (joint ranges, torque limits, friction, start
height, home keyframe) or its behaviour (the PD torques, the spawn, the base-height reward), and
the reward terms are weighted by ``EnvConfig.rewards``.

The environment once built its model without ``config.robot``, so ``torque_limits``, the joint
ranges and ``friction`` silently kept the A1 defaults. One ``CHANGED`` config moves every field
away from its default, with values chosen so that any field left at its default shows.

The step tests stub MJX's physics step (:func:`_stub_physics`): what is under test is the path
from the config to the torques and rewards, and one compilation then costs seconds, not a minute.
"""

from __future__ import annotations

import dataclasses
import inspect

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from jaxloco import env as env_lib
from jaxloco import randomization, rewards, robot, terrain
from jaxloco.randomization import NO_RANDOMIZATION

DEFAULT = robot.RobotConfig()
CHANGED = robot.RobotConfig(
    default_joint_angles=(0.05, 0.9, -1.4) * 4,
    kp=60.0,
    kd=5.0,
    action_scale=0.5,
    # joints 0-5 far above the A1 limits (20 / 55), joints 6-11 far below them
    torque_limits=(100.0,) * 6 + (3.0,) * 6,
    joint_lower=(-0.5, -0.5, -2.5) * 4,
    joint_upper=(0.5, 3.0, -1.0) * 4,
    start_height=0.38,
    base_height_target=0.38,  # = the spawn height above the flat ground: zero base-height cost
    friction=0.6,
)
ACTION = 0.5  # every joint
QD_STUB = 0.1  # rad/s, every joint velocity the stub physics reports


def _env(rc: robot.RobotConfig = DEFAULT, weights: rewards.RewardWeights | None = None,
         **fields):
    fields.setdefault("randomization", NO_RANDOMIZATION)
    cfg = env_lib.EnvConfig(robot=rc, rewards=weights or rewards.RewardWeights(), noise=None,
                            **fields)
    flat = terrain.grid_from_heights(np.zeros((30, 30)), horizontal_scale=0.1)  # 3 m x 3 m
    return env_lib.LocomotionEnv(cfg, grid=flat)


def _stub_physics(monkeypatch):
    """MJX's step leaves the pose as it is and reports every velocity as ``QD_STUB``."""
    monkeypatch.setattr(env_lib.mjx, "step", lambda model, data: data.replace(
        qvel=jnp.full_like(data.qvel, QD_STUB)))


@pytest.fixture(scope="module")
def changed():
    return _env(CHANGED)


def test_the_changed_config_changes_every_field():
    same = [f.name for f in dataclasses.fields(robot.RobotConfig)
            if getattr(CHANGED, f.name) == getattr(DEFAULT, f.name)]
    assert not same, f"add a changed value for {same}"


@pytest.mark.slow
def test_the_model_fields_reach_the_compiled_model(changed):
    m, idx = changed.mj_model, changed.index
    np.testing.assert_allclose(m.actuator_ctrlrange[idx.actuator_ids, 1], CHANGED.torque_limits)
    np.testing.assert_allclose(m.actuator_ctrlrange[idx.actuator_ids, 0],
                               np.negative(CHANGED.torque_limits))
    np.testing.assert_allclose(idx.torque_limit, CHANGED.torque_limits)
    np.testing.assert_allclose(m.jnt_range[idx.joint_ids, 0], CHANGED.joint_lower)
    np.testing.assert_allclose(m.jnt_range[idx.joint_ids, 1], CHANGED.joint_upper)
    np.testing.assert_allclose(idx.joint_range, CHANGED.joint_range)
    # the terrain and every robot geom that can touch it
    touching = [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]
    assert idx.terrain_geom in touching and len(touching) > 1
    np.testing.assert_allclose(m.geom_friction[touching, 0], CHANGED.friction)
    home = m.key_qpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")]
    np.testing.assert_allclose(home[2], CHANGED.start_height)
    np.testing.assert_allclose(home[idx.qpos_adr], CHANGED.default_joint_angles)
    np.testing.assert_allclose(m.body_pos[idx.trunk_body, 2], CHANGED.start_height)


@pytest.mark.slow
@pytest.mark.parametrize("rc", [DEFAULT, CHANGED], ids=["default", "changed"])
def test_the_control_fields_reach_the_spawn_torques_and_reward(rc, monkeypatch):
    # With the stub physics the PD law is a worked example: the torques written into ctrl at
    # the last substep are tau = clip(kp (q0 + s a - q) - kd qd, +-limit) with q = q0.
    _stub_physics(monkeypatch)
    # the base height over the flat ground, z itself: "scan_mean" measures from the ground under
    # the scan (0 here); the default, "feet", from the feet, which the stub leaves in the air
    env = _env(rc, base_height_reference="scan_mean")
    state = jax.jit(env.reset)(jax.random.key(0))
    idx = env.index
    # the spawn: trunk start_height above the (zero) ground, joints at the default angles
    np.testing.assert_allclose(state.data.qpos[2], rc.start_height, atol=1e-6)
    np.testing.assert_allclose(state.data.qpos[idx.qpos_adr], rc.default_joint_angles, atol=1e-6)

    nxt = jax.jit(env.step)(state, jnp.full(12, ACTION))
    assert not bool(nxt.termination) and not bool(nxt.truncation)
    tau = np.asarray(nxt.data.ctrl[idx.actuator_ids])
    limit = np.asarray(rc.torque_limits)
    want = np.clip(rc.kp * rc.action_scale * ACTION - rc.kd * QD_STUB, -limit, limit)
    # default: 40 * 0.25 * 0.5 - 1 * 0.1 = 4.9 on every joint (under 20 / 55);
    # changed: 60 * 0.5 * 0.5 - 5 * 0.1 = 14.5 on joints 0-5, clipped to 3 on joints 6-11
    np.testing.assert_allclose(want, [4.9] * 12 if rc is DEFAULT else [14.5] * 6 + [3.0] * 6,
                               rtol=1e-6)
    np.testing.assert_allclose(tau, want, rtol=1e-5)
    base_height_cost = float(nxt.metrics.reward_terms.base_height)
    if rc is CHANGED:  # target = the spawn height
        assert abs(base_height_cost) < 1e-6
    else:  # 0.42 m against 0.25 m
        assert base_height_cost < -1e-4


@pytest.mark.slow
def test_every_reward_term_is_weighted_by_the_config(monkeypatch):
    # Twice every weight: each logged term doubles, and so does the reward (not clipped at 0).
    _stub_physics(monkeypatch)
    fields = {f.name for f in dataclasses.fields(rewards.RewardWeights)}
    assert fields == set(rewards.RewardTerms._fields) | {"tracking_sigma", "only_positive_rewards"}
    base = rewards.RewardWeights(only_positive_rewards=False)
    double = dataclasses.replace(
        base, **{name: 2 * getattr(base, name) for name in rewards.RewardTerms._fields})
    env1, env2 = _env(weights=base), _env(weights=double)
    state = jax.jit(env1.reset)(jax.random.key(0))
    action = jnp.full(12, ACTION)
    s1, s2 = jax.jit(env1.step)(state, action), jax.jit(env2.step)(state, action)
    t1, t2 = s1.metrics.reward_terms._asdict(), s2.metrics.reward_terms._asdict()
    moving = [name for name, v in t1.items() if abs(float(v)) > 1e-9]
    # the stub moves every joint and the base: these terms are nonzero, so their doubling shows
    assert {"lin_vel_tracking", "lin_vel_z", "ang_vel_xy", "torques", "joint_acc",
            "base_height", "action_rate"} <= set(moving), moving
    for name in t1:
        np.testing.assert_allclose(t2[name], 2 * t1[name], rtol=1e-5, atol=1e-9, err_msg=name)
    np.testing.assert_allclose(s2.reward, 2 * s1.reward, rtol=1e-5)
    assert abs(float(s1.reward)) > 1e-6


@pytest.mark.slow
def test_build_model_and_the_env_default_to_the_same_terrain_collision():
    # build_model once defaulted to "feet+legs" while EnvConfig defaulted to "feet".
    def colliding(m):
        return [g for g in range(m.ngeom) if m.geom_contype[g] or m.geom_conaffinity[g]]

    default = robot.build_model()
    assert colliding(default) == colliding(_env().mj_model)
    assert colliding(default) == colliding(
        robot.build_model(terrain_collision=env_lib.EnvConfig().terrain_collision))
    # and the choice shows: the legs add geoms
    assert len(colliding(robot.build_model(terrain_collision="feet+legs"))) > len(
        colliding(default))


@pytest.mark.slow
def test_actions_are_clipped_to_the_configs_action_clip(monkeypatch):
    # The stub's PD law: tau = kp s clip(a) - kd qd = 40 * 0.25 * 0.2 - 1 * 0.1 = 1.9 (the
    # default clip, 100, leaves the 0.5 action alone: 4.9, the test above).
    _stub_physics(monkeypatch)
    env = _env(action_clip=0.2)
    nxt = jax.jit(env.step)(jax.jit(env.reset)(jax.random.key(0)), jnp.full(12, ACTION))
    np.testing.assert_allclose(nxt.data.ctrl[env.index.actuator_ids], 1.9, rtol=1e-5)
    np.testing.assert_allclose(nxt.action_history[0], 0.2)


@pytest.mark.slow
def test_the_action_history_holds_the_longest_delay(monkeypatch):
    """A delay needs ``ceil(delay / substeps)`` older actions: a config whose delay range does
    not fit ``action_history_len`` is refused (the lag was once clipped to 2 in silence), and one
    that fits acts on the right old action."""
    delayed = dataclasses.replace(NO_RANDOMIZATION, action_delay_s=(0.06, 0.06))  # 12 substeps
    with pytest.raises(ValueError, match="action_history_len"):
        env_lib.EnvConfig(randomization=delayed)  # 3 actions hold 2 x 4 = 8 substeps, 40 ms
    env_lib.EnvConfig()  # the paper's 0..40 ms fits the default
    _stub_physics(monkeypatch)
    env = _env(randomization=delayed, action_history_len=4)
    step = jax.jit(env.step)
    state = jax.jit(env.reset)(jax.random.key(0))
    assert state.action_history.shape == (4, 12) and int(state.params.delay) == 12
    idx = env.index
    # The last substep (s = 3) of step k applies the action of step k - (12 - 3 + 3) // 4 =
    # k - 3: the zero history for the first three steps, then the first action (4.9 N m).
    taus = []
    for _ in range(4):
        state = step(state, jnp.full(12, ACTION))
        taus.append(np.asarray(state.data.ctrl[idx.actuator_ids]))
    np.testing.assert_allclose(taus[:3], -QD_STUB * np.ones((3, 12)), rtol=1e-5)  # -kd qd
    np.testing.assert_allclose(taus[3], 4.9, rtol=1e-5)


@pytest.mark.slow
def test_the_privileged_inputs_are_scaled_by_the_config(monkeypatch):
    # Force pushes that start at every step (rate dt / interval >= 1) and a 1.5 kg payload.
    _stub_physics(monkeypatch)
    randomized = dataclasses.replace(NO_RANDOMIZATION, payload_kg=(1.5, 1.5),
                                     push_force_n=30.0, push_interval_s=0.01)
    env = _env(randomization=randomized, privileged_payload_scale_kg=4.0,
               privileged_push_scale_n=10.0)
    nxt = jax.jit(env.step)(jax.jit(env.reset)(jax.random.key(0)), jnp.zeros(12))
    privileged = np.asarray(nxt.obs.privileged)
    assert privileged.shape == (env_lib.NUM_PRIVILEGED,)
    assert max(s.stop for s in env_lib.PRIVILEGED_SLICES.values()) == env_lib.NUM_PRIVILEGED
    np.testing.assert_allclose(privileged[env_lib.PRIVILEGED_SLICES["payload"]], 1.5 / 4.0)
    push = np.asarray(nxt.push_force)
    assert np.abs(push).max() > 1.0  # a push is on
    np.testing.assert_allclose(privileged[env_lib.PRIVILEGED_SLICES["push"]], push / 10.0,
                               rtol=1e-6)
    # the defaults: the paper's 2 kg and its push range, one constant
    assert env_lib.EnvConfig().privileged_push_scale_n == randomization.PAPER_PUSH_FORCE_N


@pytest.mark.slow
def test_tracking_sigma_has_one_default_and_reaches_the_tracking_rewards(monkeypatch):
    default = rewards.RewardWeights().tracking_sigma
    for fn in (rewards.tracking_kernel, rewards.lin_vel_tracking, rewards.ang_vel_tracking):
        assert inspect.signature(fn).parameters["sigma"].default == default, fn.__name__
    # exp(-e / 0.25) = exp(-e / 0.5) ** 2: halving sigma squares both tracking terms
    _stub_physics(monkeypatch)
    weights = rewards.RewardWeights()
    env_a, env_b = _env(weights=weights), _env(weights=dataclasses.replace(weights,
                                                                          tracking_sigma=0.25))
    state = jax.jit(env_a.reset)(jax.random.key(0))
    ta = jax.jit(env_a.step)(state, jnp.full(12, ACTION)).metrics.reward_terms
    tb = jax.jit(env_b.step)(state, jnp.full(12, ACTION)).metrics.reward_terms
    dt = env_a.config.dt
    for name in ("lin_vel_tracking", "ang_vel_tracking"):
        w = getattr(weights, name) * dt
        a, b = float(getattr(ta, name)) / w, float(getattr(tb, name)) / w
        assert a < 0.999, name  # the stub's velocities leave a tracking error to square
        np.testing.assert_allclose(b, a ** 2, rtol=1e-5, err_msg=name)
