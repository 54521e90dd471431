"""The MJX environment on CPU: jit, shapes, stability on every terrain, rewards, episode ends,
global commands and the curriculum.

One environment (every training and OOD terrain, tiny tiles) is compiled once for the module: the
MJX step costs about a minute to compile on a 2-core CPU.
"""

import dataclasses
import os
import pathlib

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxloco import commands, frames, terrain
from jaxloco import env as env_lib
from jaxloco.observation import PROPRIO_DIM, PROPRIO_SLICES, SCAN_SHAPE

NUM_ROBOTS = 15

TERRAIN = dataclasses.replace(
    terrain.TEST,
    types=terrain.TRAINING_TYPES + terrain.OOD_TYPES,
    proportions=(1.0,) * (len(terrain.TRAINING_TYPES) + len(terrain.OOD_TYPES)),
)


@pytest.fixture(scope="module")
def env():
    return env_lib.LocomotionEnv(env_lib.EnvConfig(terrain=TERRAIN), terrain_key=0)


@pytest.fixture(scope="module")
def fns(env):
    return env_lib.vmapped(env)


@pytest.fixture(scope="module")
def start(env, fns):
    """One robot on level 0 of every terrain type, through ``reset_at``."""
    reset_at = jax.jit(jax.vmap(env.reset_at))
    keys = jax.random.split(jax.random.PRNGKey(1), NUM_ROBOTS)
    types = jnp.arange(NUM_ROBOTS) % len(env.grid.type_names)
    return reset_at(keys, types, jnp.zeros(NUM_ROBOTS, jnp.int32))


def _with(state, **changes):
    return state.replace(**changes)


@pytest.mark.slow
def test_reset_and_step_shapes(env, fns, start):
    reset, step = fns
    s = reset(jax.random.split(jax.random.PRNGKey(0), 3))
    assert s.obs.proprio.shape == (3, PROPRIO_DIM)
    assert s.obs.scan_xyz.shape == (3, *SCAN_SHAPE, 3)
    assert s.obs.footmap.shape == (3, *SCAN_SHAPE, 4)
    assert s.obs.privileged.shape == (3, env_lib.NUM_PRIVILEGED)
    s2 = step(start, jnp.zeros((NUM_ROBOTS, 12)))
    for leaf in jax.tree.leaves(s2.obs) + [s2.reward, s2.termination, s2.truncation]:
        assert leaf.shape[0] == NUM_ROBOTS
        assert bool(jnp.all(jnp.isfinite(leaf)))


@pytest.mark.slow
def test_no_nan_after_hundreds_of_random_steps_on_every_terrain(env, fns, start):
    _, step = fns

    @jax.jit
    def run(state, key):
        def body(s, k):
            a = jax.random.normal(k, (NUM_ROBOTS, 12))
            s = step(s, a)
            return s, (s.reward, s.termination)

        return jax.lax.scan(body, state, jax.random.split(key, 200))

    final, (rew, term) = run(start, jax.random.PRNGKey(2))
    for leaf in jax.tree.leaves(final.obs) + [final.data.qpos, final.data.qvel]:
        assert bool(jnp.all(jnp.isfinite(leaf)))
    assert bool(jnp.all(jnp.isfinite(rew)))
    assert bool(jnp.all(rew >= 0.0))  # only_positive_rewards clips the total at 0
    # random actions on hard terrain do end some episodes; the auto-reset keeps them going
    assert float(jnp.sum(term)) > 0


@pytest.mark.slow
def test_every_reward_term_is_present_with_the_papers_weight(env, fns, start):
    _, step = fns
    s = step(start, jnp.zeros((NUM_ROBOTS, 12)))
    names = set(s.metrics.reward_terms._fields)
    paper = {
        "lin_vel_tracking": 1.5,
        "ang_vel_tracking": 0.5,
        "lin_vel_z": -1.0,
        "ang_vel_xy": -0.05,
        "torques": -1e-4,
        "joint_acc": -2.5e-7,
        "base_height": -1.0,
        "action_rate": -0.03,
        "collisions": -1.0,
        "stumble": -0.1,
        "joint_error": -0.04,
        "stability": 1.0,
    }
    assert names == set(paper)
    w = env.config.rewards
    for name, weight in paper.items():
        assert getattr(w, name) == pytest.approx(weight)
    # a standing robot collects tracking reward only as far as its command is near zero, and
    # pays torque and joint-error penalties: check signs term by term
    t = s.metrics.reward_terms
    assert bool(jnp.all(t.lin_vel_tracking >= 0)) and bool(jnp.all(t.torques <= 0))
    assert bool(jnp.all(t.joint_error <= 0)) and bool(jnp.all(t.collisions <= 0))


@pytest.mark.slow
def test_dropping_the_robot_on_its_back_terminates(env, fns, start):
    _, step = fns
    # upside down (180 degrees about x), 0.15 m above the ground of its spawn
    qpos = start.data.qpos
    flipped = jnp.array([0.0, 1.0, 0.0, 0.0])
    qpos = qpos.at[:, 3:7].set(flipped).at[:, 2].add(-0.25)
    s = _with(start, data=start.data.replace(qpos=qpos))
    terminated = jnp.zeros(NUM_ROBOTS, bool)
    for _ in range(25):
        s = step(s, jnp.zeros((NUM_ROBOTS, 12)))
        terminated |= s.termination > 0
    assert bool(jnp.all(terminated))
    assert bool(jnp.all(s.truncation == 0))


@pytest.mark.slow
def test_a_robot_turning_in_place_sees_its_world_command_rotate(env, fns, start):
    _, step = fns
    world_cmd = jnp.tile(jnp.array([1.0, 0.0, 0.0]), (NUM_ROBOTS, 1))
    s = _with(start, W_command=world_cmd)
    yaws = jnp.linspace(-3.0, 3.0, NUM_ROBOTS)
    quat = jnp.stack([jnp.cos(yaws / 2), 0 * yaws, 0 * yaws, jnp.sin(yaws / 2)], -1)
    s = _with(s, data=s.data.replace(qpos=s.data.qpos.at[:, 3:7].set(quat)))
    s = step(s, jnp.zeros((NUM_ROBOTS, 12)))
    # one step of standing on level 0: nobody falls (no robot is left out of the checks below)
    assert bool(jnp.all(s.termination == 0))
    # the observed (scaled) command is the world command in the heading frame of the robot
    # after the step
    yaw_now = frames.yaw_of(s.data.qpos[:, 3:7])
    # (with heading commands, the default, the third entry is the target heading 0 and the
    # yaw-rate command follows from the heading error)
    resolved = commands.resolve_heading(world_cmd, yaw_now, env.config.commands)
    expected = commands.world_to_local_command(resolved, yaw_now)
    scale = jnp.asarray(env.config.obs_scales.command)
    observed = s.obs.proprio[:, PROPRIO_SLICES["command"]] / scale
    # the observation noise is off for commands, so this is exact up to float32
    np.testing.assert_allclose(observed, expected, atol=1e-4)
    # it really rotates: robots facing away from +x see a negative forward command
    back = np.asarray(jnp.abs(yaw_now) > 2.0)
    assert back.sum() >= 2 and (~back).sum() >= 2
    assert np.all(np.asarray(observed[:, 0])[back] < -0.3)


@pytest.mark.slow
def test_heading_commands_turn_the_robot_towards_its_target_heading():
    """With heading commands the observed yaw-rate command is 0.5 x the wrapped heading error
    after the step (legged_gym's rule), whatever the stored third entry was before; the step's
    ``heading_error`` metric is the size of that error."""
    cfg = env_lib.EnvConfig(terrain=terrain.TEST,
                            commands=commands.CommandConfig(heading=(-np.pi, np.pi)))
    henv = env_lib.LocomotionEnv(cfg, terrain_key=0)
    reset_at, step = jax.jit(jax.vmap(henv.reset_at)), jax.jit(jax.vmap(henv.step))
    n = 4
    s = reset_at(jax.random.split(jax.random.PRNGKey(2), n), jnp.zeros(n, jnp.int32),
                 jnp.zeros(n, jnp.int32))
    yaw0 = frames.yaw_of(s.data.qpos[:, 3:7])
    targets = yaw0 + jnp.array([0.8, -0.8, 3.6, -3.6])  # the last two wrap: shorter the other way
    s = s.replace(W_command=jnp.stack([jnp.ones(n), jnp.zeros(n), targets], -1))
    s = step(s, jnp.zeros((n, 12)))
    assert bool(jnp.all(s.termination == 0))  # every robot is checked below
    yaw = frames.yaw_of(s.data.qpos[:, 3:7])
    yaw_rate = s.obs.proprio[:, PROPRIO_SLICES["command"]][:, 2]
    observed = yaw_rate / cfg.obs_scales.command[2]
    err = np.angle(np.exp(1j * (np.asarray(targets, np.float64) - np.asarray(yaw, np.float64))))
    want = np.clip(0.5 * err, -1.0, 1.0)
    np.testing.assert_allclose(np.asarray(observed), want, atol=1e-3)
    assert want[2] < 0 < want[3]  # 3.6 rad to the left is 2.7 rad to the right
    # the training metric of the heading habit: the absolute wrapped error, rad
    np.testing.assert_allclose(np.asarray(s.metrics.heading_error), np.abs(err), atol=1e-3)


@pytest.mark.slow
def test_curriculum_levels_move_both_ways(env, fns, start):
    _, step = fns
    n = NUM_ROBOTS
    last = env.config.max_episode_steps - 1
    level = jnp.ones(n, jnp.int32)
    half = n // 2
    xy = start.data.qpos[:, 0:2]
    # the first half "walked" 5 m (> half a 4 m tile): up; the second half did not move under a
    # 1 m/s command (< half of 20 m): down
    start_xy = jnp.where((jnp.arange(n) < half)[:, None], xy - jnp.array([5.0, 0.0]), xy)
    s = _with(
        start,
        step_count=jnp.full(n, last, jnp.int32),
        terrain_level=level,
        W_start_xy=start_xy,
        W_command=jnp.tile(jnp.array([1.0, 0.0, 0.0]), (n, 1)),
    )
    s = step(s, jnp.zeros((n, 12)))
    ended = (s.truncation > 0) & (s.termination == 0)
    up = np.asarray(s.terrain_level[:half])[np.asarray(ended[:half])]
    down = np.asarray(s.terrain_level[half:])[np.asarray(ended[half:])]
    assert up.size > 0 and down.size > 0
    assert np.all(up == 2)
    assert np.all(down == 0)
    # the step's metrics carry the verdict, for the robots whose episode ended only
    first = np.arange(n) < half
    promoted, demoted = np.asarray(s.metrics.promoted), np.asarray(s.metrics.demoted)
    done = np.asarray((s.truncation > 0) | (s.termination > 0))
    np.testing.assert_array_equal(promoted, (done & first).astype(np.float32))
    np.testing.assert_array_equal(demoted, (done & ~first).astype(np.float32))
    np.testing.assert_array_equal(s.metrics.terrain_level, 1.0)  # the level the step began on
    # a respawned robot starts a new episode
    assert bool(jnp.all(jnp.where(ended, s.step_count == 0, True)))


@pytest.mark.slow
def test_commands_resample_on_each_robots_own_clock(env, fns, start):
    """Law: a robot's command is resampled exactly where ``step_count + resample_phase`` reaches a
    multiple of the resampling period, and robots whose episodes end at the same step draw
    different phases, so they do not resample together afterwards."""
    _, step = fns
    n = NUM_ROBOTS
    period = env._resample_period
    assert period > 8
    assert bool(jnp.all(start.resample_phase == 0))  # reset: the first command lasts a period
    phase = jnp.arange(n, dtype=jnp.int32) % 7
    due = jnp.arange(n) % 2 == 0
    # after the step's +1: due robots reach a multiple of the period, the others one step past it
    s = _with(start, step_count=jnp.where(due, period - 1 - phase, period - phase),
              resample_phase=phase)
    s2 = step(s, jnp.zeros((n, 12)))
    kept = np.asarray((s2.termination == 0) & (s2.truncation == 0))
    assert kept.sum() >= n - 2
    changed = np.asarray(jnp.any(s2.W_command != s.W_command, axis=-1))
    np.testing.assert_array_equal(changed[kept], np.asarray(due)[kept])
    # every robot times out at this step: their new phases are spread over the period
    last = env.config.max_episode_steps - 1
    s3 = step(_with(start, step_count=jnp.full(n, last, jnp.int32)), jnp.zeros((n, 12)))
    ended = np.asarray(s3.truncation + s3.termination > 0)
    phases = np.asarray(s3.resample_phase)[ended]
    assert ended.sum() >= n - 2
    assert np.all((phases >= 0) & (phases < period))
    assert len(set(phases.tolist())) > ended.sum() // 2


@pytest.mark.slow
def test_reward_terms_sum_to_the_reward(env, fns, start):
    _, step = fns
    s = step(start, 0.3 * jnp.ones((NUM_ROBOTS, 12)))
    total = sum(s.metrics.reward_terms)
    np.testing.assert_allclose(s.reward, jnp.maximum(total, 0.0), rtol=1e-5, atol=1e-7)


def test_config_rejects_unknown_stability_criterion():
    with pytest.raises(ValueError, match="'stability'"):
        env_lib.EnvConfig(stability="zmp")


@pytest.mark.slow
def test_equal_configs_give_equal_environments_and_one_compilation(env):
    # law: the environment is data. Two environments built from equal (not identical) configs
    # have equal tree structures, so a jitted function of the environment traces once for both;
    # a different config is a different structure.
    twin = env_lib.LocomotionEnv(env_lib.EnvConfig(terrain=TERRAIN), terrain_key=0)
    assert twin.config is not env.config
    assert jax.tree.structure(twin) == jax.tree.structure(env)
    other = env_lib.LocomotionEnv(env_lib.EnvConfig(terrain=TERRAIN, max_tilt=0.9), terrain_key=0)
    assert jax.tree.structure(other) != jax.tree.structure(env)
    chex.clear_trace_counter()

    @jax.jit
    @chex.assert_max_traces(n=1)
    def ground(e, xy):
        return terrain.sample_heights(e.grid, xy)

    xy = jnp.zeros((3, 2))
    ground(env, xy)
    ground(twin, xy)  # same structure, new leaves: no second trace
    # passed as an argument the heightfield stays out of the program; closed over, its values
    # are baked into the program text as a constant
    as_arg = jax.jit(lambda e, xy: terrain.sample_heights(e.grid, xy)).lower(env, xy).as_text()
    closed = jax.jit(lambda xy: terrain.sample_heights(env.grid, xy)).lower(xy).as_text()
    assert len(as_arg) < 0.2 * len(closed), (len(as_arg), len(closed))


GOLDEN = pathlib.Path(__file__).parent / "data" / "env_golden.npz"


def _golden_rollout(fns, start) -> dict[str, np.ndarray]:
    """Three steps of random actions from ``start`` (every terrain, default randomization and
    noise): what the step computes, flattened to named arrays."""
    _, step = fns
    out, s = {}, start
    actions = jax.random.normal(jax.random.PRNGKey(11), (3, NUM_ROBOTS, 12))
    for t in range(3):
        s = step(s, actions[t])
        parts = dict(qpos=s.data.qpos, qvel=s.data.qvel, reward=s.reward,
                     termination=s.termination, proprio=s.obs.proprio,
                     privileged=s.obs.privileged, scan_z=s.obs.scan_xyz[..., 2],
                     footmap=s.obs.footmap.sum(axis=(1, 2)), W_command=s.W_command,
                     push=s.push_force, **s.metrics._asdict())
        parts.update(parts.pop("reward_terms")._asdict())
        out.update({f"{t}/{k}": np.asarray(v) for k, v in parts.items()})
    return out


@pytest.mark.slow
def test_the_step_reproduces_its_golden_values(fns, start):
    """The step's outputs equal those of the step before it was split into named parts
    (``_measure``, ``_reward_terms``, ``_termination``, ``_auto_reset``; the golden file was
    written by this test at commit aac63f6, with ``JAXLOCO_WRITE_GOLDEN=<path>``, and again
    after commit 63551c2 gave level 0 of S+R, S+SU and S+SD their narrow-gap floor: then only
    the robots on those three terrains, 12-14 of 15, differed from it; the ``heading_error``
    metric was added to it later, every other value kept, which the new step matched within
    the tolerances below, 2 x 1e-6 relative at most; and again when every gap was built as
    wide as its nominal (issue 44): then only the robots on beams, pallets, circles, small
    stones, pits and gaps, 6-11 of 15, differed from it). The earlier splits agreed with it bit
    for bit on this CPU; the tolerance leaves room for another XLA build or CPU. The height
    scan gets a wider one: a scan point on a step edge turns a rounding-sized change of the base
    position into a height change scaled by the edge's slope (on another CPU, 2 of 2805 heights
    moved by 6e-5 m after three steps); a split that changed what the step computes would move
    them by centimetres."""
    got = _golden_rollout(fns, start)
    if os.environ.get("JAXLOCO_WRITE_GOLDEN"):
        np.savez_compressed(os.environ["JAXLOCO_WRITE_GOLDEN"], **got)
    want = np.load(GOLDEN)
    # the curriculum's verdict metrics came after the golden file (no episode ends in these
    # three steps: they are 0; test_curriculum_levels_move_both_ways checks them)
    later = [k for k in got if k.endswith(("/promoted", "/demoted"))]
    assert all(not got.pop(k).any() for k in later) and len(later) == 6
    assert sorted(want.files) == sorted(got)
    assert np.abs(want["2/qpos"] - want["0/qpos"]).max() > 1e-3  # the robots move
    for name in want.files:
        tol = 1e-3 if name.endswith("/scan_z") else 1e-5
        np.testing.assert_allclose(got[name], want[name], rtol=1e-5, atol=tol, err_msg=name)
