"""Laws of command sampling and global velocity tracking in ``jaxloco.commands``."""

import functools

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from jaxloco import commands as C

speed = st.floats(-3.0, 3.0, width=32, allow_subnormal=False)  # XLA flushes subnormals
yaw_f = st.floats(-6.0, 6.0, width=32, allow_subnormal=False)
cmd_batches = hnp.arrays(np.float32, st.tuples(st.integers(1, 6), st.just(3)), elements=speed)
bounds = st.tuples(speed, speed).map(sorted).map(tuple)


# jitted once, so that the many small calls of the property tests do not re-trace
w2l = jax.jit(C.world_to_local_command)
l2w = jax.jit(C.local_to_world_command)


def _rot_xy(yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s], [s, c]])


@given(cmd_batches, hnp.arrays(np.float32, st.just(1), elements=yaw_f))
def test_transform_preserves_the_norm_and_leaves_the_yaw_rate_untouched(cmd, yaw):
    local = np.asarray(w2l(cmd, yaw))
    assert local.shape == cmd.shape
    np.testing.assert_allclose(np.linalg.norm(local[:, :2], axis=-1),
                               np.linalg.norm(cmd[:, :2], axis=-1), atol=1e-5)
    np.testing.assert_array_equal(local[:, 2], cmd[:, 2])


@given(cmd_batches, hnp.arrays(np.float32, st.just(1), elements=yaw_f))
def test_local_to_world_inverts_world_to_local_exactly(cmd, yaw):
    there_and_back = l2w(w2l(cmd, yaw), yaw)
    back_and_there = w2l(l2w(cmd, yaw), yaw)
    np.testing.assert_allclose(there_and_back, cmd, atol=1e-5)
    np.testing.assert_allclose(back_and_there, cmd, atol=1e-5)


@given(cmd_batches)
def test_identity_at_zero_yaw(cmd):
    np.testing.assert_array_equal(C.world_to_local_command(cmd, 0.0), cmd)
    np.testing.assert_array_equal(C.local_to_world_command(cmd, 0.0), cmd)


@given(cmd_batches, yaw_f, yaw_f)
def test_composing_yaw_rotations_adds_the_angles(cmd, a, b):
    twice = w2l(w2l(cmd, a), b)
    np.testing.assert_allclose(twice, w2l(cmd, np.float32(a) + b), atol=2e-5)


@given(cmd_batches, yaw_f)
def test_matches_the_papers_R_transpose_times_the_world_command(cmd, yaw):
    # c_t = [R(yaw)^T v_world ; w]
    want_xy = cmd[:, :2].astype(np.float64) @ _rot_xy(float(yaw))  # row-vector form of R^T v
    got = np.asarray(C.world_to_local_command(cmd, yaw))
    np.testing.assert_allclose(got[:, :2], want_xy, atol=1e-5)


def test_a_robot_facing_plus_y_sees_a_plus_x_world_command_to_its_right():
    # Worked example: facing +y (yaw = 90 deg), world +x is the robot's -y (its right).
    got = np.asarray(C.world_to_local_command(jnp.array([1.0, 0.0, 0.3]), np.pi / 2))
    np.testing.assert_allclose(got, [0.0, -1.0, 0.3], atol=1e-6)


def test_turning_away_from_the_world_command_shows_in_the_base_frame():
    # The paper's point: under global tracking, turning around does not keep the command.
    W_cmd = jnp.array([0.8, 0.0, 0.0])
    facing = C.command_observation(W_cmd, 0.0, "global")
    turned = C.command_observation(W_cmd, np.pi, "global")
    np.testing.assert_allclose(turned[:2], -facing[:2], atol=1e-6)
    # while in local mode the stored command is what the robot sees, whatever its heading.
    np.testing.assert_array_equal(C.command_observation(W_cmd, np.pi, "local"), W_cmd)


@pytest.mark.parametrize(
    ("cmd_shape", "yaw_shape", "out_shape"),
    [((3,), (), (3,)), ((5, 3), (), (5, 3)), ((3,), (2, 4), (2, 4, 3)),
     ((2, 1, 3), (1, 7), (2, 7, 3))],
)
def test_batch_axes_broadcast_and_match_a_loop(cmd_shape, yaw_shape, out_shape):
    rng = np.random.default_rng(0)
    cmd = rng.normal(size=cmd_shape).astype(np.float32)
    yaw = rng.uniform(-np.pi, np.pi, yaw_shape).astype(np.float32)
    for mode in C.MODES:
        out = np.asarray(C.command_observation(cmd, yaw, mode))
        assert out.shape == out_shape
    out = np.asarray(C.world_to_local_command(cmd, yaw))
    cmd_b = np.broadcast_to(cmd, out_shape)
    yaw_b = np.broadcast_to(yaw, out_shape[:-1])
    for idx in np.ndindex(*out_shape[:-1]):
        np.testing.assert_allclose(out[idx], w2l(cmd_b[idx], yaw_b[idx]), atol=1e-6)


def test_command_observation_reads_each_mode():
    cmd = jnp.array([[0.5, -0.2, 0.1], [1.0, 0.3, -0.7]])
    yaw = jnp.array([0.4, -2.0])
    np.testing.assert_array_equal(C.command_observation(cmd, yaw, "global"),
                                  C.world_to_local_command(cmd, yaw))
    np.testing.assert_array_equal(C.command_observation(cmd, yaw, "local"), cmd)
    with pytest.raises(ValueError, match="'mode'"):
        C.command_observation(cmd, yaw, "heading")


@given(st.integers(0, 2**31 - 1), bounds, bounds, bounds)
def test_samples_lie_within_the_ranges(seed, rx, ry, rw):
    config = C.CommandConfig(lin_vel_x=rx, lin_vel_y=ry, yaw_rate=rw, zero_below=0.0)
    cmd = np.asarray(C.sample_command(jax.random.key(seed), config, (256,)))
    assert cmd.shape == (256, 3) and cmd.dtype == np.float32
    assert np.all(cmd >= np.float32(config.low)) and np.all(cmd <= np.float32(config.high))


def test_samples_cover_the_ranges_roughly_uniformly():
    cmd = np.asarray(C.sample_command(jax.random.key(0), C.CommandConfig(zero_below=0.0),
                                      (20000,)))
    # uniform on [-1, 1]: mean 0, variance 1/3 (standard errors about 0.004 and 0.002)
    np.testing.assert_allclose(cmd.mean(0), 0.0, atol=0.03)
    np.testing.assert_allclose(cmd.var(0), 1 / 3, atol=0.02)


@given(st.integers(0, 2**31 - 1))
def test_small_linear_commands_are_zeroed_as_in_legged_gym(seed):
    key = jax.random.key(seed)
    raw = np.asarray(C.sample_command(key, C.CommandConfig(zero_below=0.0), (512,)))
    cmd = np.asarray(C.sample_command(key, C.PAPER_COMMANDS, (512,)))
    small = np.linalg.norm(raw[:, :2], axis=-1) <= 0.2
    np.testing.assert_array_equal(cmd[small, :2], 0.0)
    np.testing.assert_array_equal(cmd[~small], raw[~small])
    np.testing.assert_array_equal(cmd[:, 2], raw[:, 2])  # the yaw rate is never zeroed


@given(st.integers(0, 2**31 - 1))
def test_sampling_is_deterministic_by_key(seed):
    key = jax.random.key(seed)
    a = C.sample_command(key, shape=(2, 8))
    b = C.sample_command(key, shape=(2, 8))
    c = C.sample_command(jax.random.fold_in(key, 1), shape=(2, 8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    np.testing.assert_array_equal(C.sample_command(key, shape=5), C.sample_command(key, shape=(5,)))


def test_a_degenerate_range_gives_its_constant():
    config = C.CommandConfig(lin_vel_x=(1.0, 1.0), lin_vel_y=(0.0, 0.0), yaw_rate=(0.0, 0.0))
    cmd = np.asarray(C.sample_command(jax.random.key(3), config, (10,)))
    np.testing.assert_array_equal(cmd, np.tile([1.0, 0.0, 0.0], (10, 1)))


def test_resample_where_replaces_only_the_masked_commands():
    key = jax.random.key(7)
    old = jnp.full((6, 3), 9.0)
    mask = jnp.array([True, False, True, False, False, True])
    new = np.asarray(C.resample_where(key, old, mask))
    np.testing.assert_array_equal(new[~np.asarray(mask)], 9.0)
    np.testing.assert_array_equal(new[np.asarray(mask)],
                                  np.asarray(C.sample_command(key, shape=(6,)))[np.asarray(mask)])
    with pytest.raises(ValueError, match="'mask'"):
        C.resample_where(key, old[0], mask)


def test_sampling_jits_with_the_config_static_and_does_not_recompile():
    chex.clear_trace_counter()

    @functools.partial(jax.jit, static_argnames=("config", "shape"))
    @chex.assert_max_traces(n=1)
    def sample(key, config, shape):
        return C.sample_command(key, config, shape)

    sample(jax.random.key(0), C.PAPER_COMMANDS, (4,))
    sample(jax.random.key(1), C.CommandConfig(), (4,))  # an equal config: no second trace
    with pytest.raises(AssertionError, match="traced > 1"):  # (the check can fail)
        sample(jax.random.key(1), C.CommandConfig(), (5,))


def test_config_defaults_follow_legged_gym_and_the_paper():
    cfg = C.PAPER_COMMANDS
    assert cfg.mode == "global"
    assert cfg.lin_vel_x == cfg.lin_vel_y == cfg.yaw_rate == (-1.0, 1.0)
    assert cfg.resampling_time == 10.0 and cfg.zero_below == 0.2


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [({"lin_vel_x": (1.0, -1.0)}, "lin_vel_x"), ({"yaw_rate": (0.0,)}, "yaw_rate"),
     ({"mode": "relative"}, "mode"), ({"resampling_time": 0.0}, "resampling_time"),
     ({"zero_below": -0.1}, "zero_below"), ({"heading": (1.0, -1.0)}, "heading"),
     ({"heading_gain": 0.0}, "heading_gain"),
     # review (issue 15): (0, inf) was accepted and then sampled vx = inf
     ({"lin_vel_x": (0.0, np.inf)}, "lin_vel_x"), ({"lin_vel_y": (np.nan, 1.0)}, "lin_vel_y"),
     ({"yaw_rate": (-np.inf, 0.0)}, "yaw_rate"), ({"heading": (-np.inf, np.inf)}, "heading"),
     ({"lin_vel_x": (-3e38, 3e38)}, "lin_vel_x"),  # finite, but high - low overflows float32
     ({"lin_vel_x": 0.7}, "lin_vel_x"), ({"lin_vel_x": "ab"}, "lin_vel_x"),
     ({"heading": ()}, "heading"), ({"resampling_time": np.inf}, "resampling_time"),
     ({"zero_below": np.inf}, "zero_below"), ({"heading_gain": np.nan}, "heading_gain"),
     ({"heading_along_velocity": 1.5, "heading": (-1.0, 1.0)}, "heading_along_velocity"),
     ({"heading_along_velocity": 0.5}, "heading_along_velocity"),  # no heading commands
     ({"heading_along_velocity": 0.5, "heading": (-1.0, 1.0), "mode": "local"},
      "heading_along_velocity")],
)
def test_config_rejects_bad_values_naming_the_field(kwargs, name):
    with pytest.raises(ValueError, match=f"CommandConfig: argument '{name}'.*got"):
        C.CommandConfig(**kwargs)


@given(seed=st.integers(0, 2**31 - 1), share=st.sampled_from([0.0, 0.3, 1.0]))
def test_headings_along_the_velocity_point_the_robot_at_its_command(seed, share):
    # law: with heading_along_velocity = p, a moving command's target heading is atan2(vy, vx)
    # (the command then lies straight ahead of a robot that holds its heading) with probability
    # p, independently drawn otherwise; the linear parts are distributed as without it, and a
    # zeroed command keeps a drawn heading.
    pi = float(np.pi)
    cfg = C.CommandConfig(heading=(-pi, pi), heading_along_velocity=share)
    cmd = np.asarray(C.sample_command(jax.random.key(seed), cfg, (4000,)))
    moving = np.any(cmd[:, :2] != 0, axis=-1)
    ahead = np.arctan2(cmd[:, 1], cmd[:, 0])
    along = moving & (np.abs(cmd[:, 2] - ahead) < 1e-6)
    assert np.all(np.abs(cmd[:, 2]) <= pi + 1e-6)
    # 4000 draws, ~3870 moving: the share within 5 standard errors (sqrt(p (1 - p) / n) <= 0.008)
    assert abs(along[moving].mean() - share) < 0.04
    np.testing.assert_array_less(np.abs(cmd[:, :2]), 1.0 + 1e-6)
    base = np.asarray(C.sample_command(jax.random.key(seed), C.CommandConfig(heading=(-pi, pi)),
                                       (4000,)))
    if share == 0.0:  # no second draw: exactly legged_gym's samples
        np.testing.assert_array_equal(cmd, base)


def test_config_rejects_a_non_number_with_a_type_error_naming_the_field():
    with pytest.raises(TypeError, match="CommandConfig: argument 'resampling_time'.*'10'"):
        C.CommandConfig(resampling_time="10")


def _usable(rng) -> bool:
    """The reference rule: two finite bounds, low <= high, whose float32 difference is finite."""
    lo, hi = rng
    with np.errstate(over="ignore", invalid="ignore"):
        return bool(np.isfinite(lo) and np.isfinite(hi) and lo <= hi
                    and np.isfinite(np.float32(hi) - np.float32(lo)))


@given(st.sampled_from(["lin_vel_x", "lin_vel_y", "yaw_rate", "heading"]),
       st.tuples(st.floats(), st.floats()), st.integers(0, 2**31 - 1))
def test_law_a_config_is_refused_or_samples_only_finite_commands(name, rng, seed):
    """Any pair of floats (NaN, inf and huge values included) is either refused with an error
    naming the field, or gives finite commands inside the range: never an inf sample."""
    try:
        config = C.CommandConfig(**{name: rng}, zero_below=0.0)
    except ValueError as err:
        assert f"CommandConfig: argument '{name}'" in str(err)
        assert not _usable(rng)
        return
    assert _usable(rng)
    cmd = np.asarray(C.sample_command(jax.random.key(seed), config, (64,)))
    assert np.all(np.isfinite(cmd))
    assert np.all(cmd >= np.float32(config.low)) and np.all(cmd <= np.float32(config.high))


@pytest.mark.parametrize("shape", [-1, (2, -1), 2.5, (2.0,), "ab", None])
def test_a_bad_sample_shape_is_refused_naming_the_argument(shape):
    # review (issue 15): shape=-1 gave an MLIRError "invalid tensor dimension size"
    with pytest.raises(ValueError, match=r"sample_command: argument 'shape' must be an int >= 0.*"
                                         r"got"):
        C.sample_command(jax.random.key(0), shape=shape)


def test_sample_shape_accepts_numpy_ints_lists_and_empty_axes():
    key = jax.random.key(0)
    assert C.sample_command(key, shape=np.int64(3)).shape == (3, 3)
    assert C.sample_command(key, shape=[2, 0]).shape == (2, 0, 3)
    assert C.sample_command(key).shape == (3,)


def test_wrong_shapes_name_the_argument():
    with pytest.raises(ValueError, match=r"'cmd' has shape \(2,\); expected \(\.\.\., 3\)"):
        C.world_to_local_command(jnp.zeros(2), 0.0)
    with pytest.raises(ValueError, match="'cmd'.*'yaw'"):
        C.local_to_world_command(jnp.zeros((4, 3)), jnp.zeros(5))
    with pytest.raises(ValueError, match="'cmd'"):
        C.command_observation(jnp.zeros((4, 2)), 0.0, "local")


# -- heading commands -------------------------------------------------------------------------

HEADING = C.CommandConfig(heading=(-np.pi, np.pi))
resolve = jax.jit(C.resolve_heading, static_argnums=2)


@given(st.floats(-50.0, 50.0, width=32, allow_subnormal=False))
def test_law_wrap_angle_lands_in_one_turn_and_keeps_the_direction(a):
    w = float(C.wrap_angle(jnp.float32(a)))
    assert -np.pi - 1e-5 <= w < np.pi + 1e-5
    np.testing.assert_allclose([np.cos(w), np.sin(w)], [np.cos(a), np.sin(a)], atol=1e-4)


def test_law_without_heading_commands_the_command_is_unchanged():
    cmd = jnp.array([[0.5, -0.2, 0.7], [1.0, 0.0, -0.3]])
    np.testing.assert_array_equal(resolve(cmd, jnp.array([0.3, -2.0]), C.PAPER_COMMANDS), cmd)


@given(cmd_batches, hnp.arrays(np.float32, st.just(1), elements=yaw_f))
def test_law_heading_yaw_rate_turns_the_short_way_and_is_clipped(cmd, yaw):
    out = np.asarray(resolve(jnp.asarray(cmd), jnp.asarray(yaw), HEADING))
    np.testing.assert_array_equal(out[:, :2], cmd[:, :2])  # the linear part is untouched
    err = np.angle(np.exp(1j * (cmd[:, 2].astype(np.float64) - yaw.astype(np.float64))))
    want = np.clip(0.5 * err, -1.0, 1.0)
    np.testing.assert_allclose(out[:, 2], want, atol=1e-4)


@given(hnp.arrays(np.float32, st.just(4), elements=yaw_f), yaw_f)
def test_law_heading_yaw_rate_depends_only_on_the_heading_error(heading, turn):
    """Rotating the robot and its target heading by the same angle changes nothing; facing the
    heading gives no turn."""
    cmd = jnp.stack([jnp.ones(4), jnp.zeros(4), jnp.asarray(heading)], -1)
    yaw = jnp.asarray(heading) - 0.3
    a = resolve(cmd, yaw, HEADING)
    b = resolve(cmd.at[:, 2].add(turn), yaw + turn, HEADING)
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-4)
    np.testing.assert_allclose(np.asarray(a[:, 2]), 0.15, atol=1e-4)
    facing = resolve(cmd, jnp.asarray(heading), HEADING)
    np.testing.assert_allclose(np.asarray(facing[:, 2]), 0.0, atol=1e-5)


def test_heading_mode_samples_headings_in_its_range():
    cfg = C.CommandConfig(heading=(-np.pi, np.pi), yaw_rate=(-1.0, 1.0))
    cmd = np.asarray(C.sample_command(jax.random.PRNGKey(3), cfg, (4000,)))
    assert cmd[:, 2].min() >= -np.pi and cmd[:, 2].max() <= np.pi
    assert cmd[:, 2].std() > 1.5  # spread over the whole turn, not the yaw-rate range
    assert cfg.low[2] == -np.pi and C.PAPER_COMMANDS.low[2] == -1.0


# -- command_direction_flags: the heading-habit probe -----------------------------------------


@given(hnp.arrays(np.float32, (16, 2), elements=st.floats(-2, 2, width=32)))
def test_direction_flags_swap_under_a_half_turn(cmd):
    # law: turning the command by pi swaps "ahead" and "behind"; never both
    ahead, behind = C.command_direction_flags(jnp.asarray(cmd))
    ahead2, behind2 = C.command_direction_flags(-jnp.asarray(cmd))
    np.testing.assert_array_equal(ahead, behind2)
    np.testing.assert_array_equal(behind, ahead2)
    assert not np.any(np.asarray(ahead) & np.asarray(behind))


def test_direction_flags_share_of_uniform_directions_is_the_cone_fraction():
    angle = jnp.linspace(-jnp.pi, jnp.pi, 3600, endpoint=False)
    cmd = jnp.stack([jnp.cos(angle), jnp.sin(angle)], axis=-1)
    ahead, behind = C.command_direction_flags(cmd)
    assert float(jnp.mean(ahead)) == pytest.approx(0.25, abs=1e-3)
    assert float(jnp.mean(behind)) == pytest.approx(0.25, abs=1e-3)
    zero_ahead, zero_behind = C.command_direction_flags(jnp.zeros((3, 2)))
    assert not np.any(zero_ahead) and not np.any(zero_behind)
