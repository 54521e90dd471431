"""Tests of jaxloco.evaluation: the protocol on the real environment (few robots, 2 s), the
first-episode mask, the evaluation grid, and the CSV / Markdown / plot writers."""

from __future__ import annotations

import csv
import dataclasses
import logging
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxloco import commands, rewards, terrain
from jaxloco import evaluation as ev
from jaxloco.env import EnvConfig
from jaxloco.evaluation import _policies, _protocol
from jaxloco.observation import PROPRIO_SLICES
from jaxloco.policy import load_policy
from jaxloco.randomization import NO_RANDOMIZATION

SMALL = ev.EvalConfig(terrains=("smooth",), levels=(0,), num_robots=4, duration_s=2.0,
                      sweep_terrain=None, batch_size=8)


@pytest.fixture(scope="module")
def dummy_rows():
    """The standing and the folding policy on smooth level 0 (one env, one compiled rollout)."""
    base = EnvConfig()
    return {name: ev.evaluate_policy(ev.constant_policy(name), base, SMALL)
            for name in ("zero", "fold")}


@pytest.mark.slow
def test_standing_still_survives_without_success(dummy_rows):
    (row,) = dummy_rows["zero"]
    assert row["protocol"] == "terrain" and row["terrain"] == "smooth" and row["n"] == 4
    assert row["success"] == 0.0  # it never gets 4 m away
    assert row["survival"] >= 0.75
    assert np.isfinite(row["power"]) and row["tracking_error"] > 0.5  # commanded 1 m/s, ~0 done


@pytest.mark.slow
def test_folding_the_legs_falls(dummy_rows):
    (row,) = dummy_rows["fold"]
    assert row["survival"] == 0.0 and row["success"] == 0.0


# --------------------------------------------------------------------------------------------
# The first-episode mask, on a tiny environment with the same interface
# --------------------------------------------------------------------------------------------


def _toy_env(fail_at: int):
    """Walks at its action's speed along x; terminates at step ``fail_at`` (then auto-resets)."""
    from typing import NamedTuple

    from flax import struct

    from jaxloco.commands import CommandConfig
    from jaxloco.env import ObsScales
    from jaxloco.observation import Observation

    class M(NamedTuple):
        distance: jnp.ndarray
        base_contact: jnp.ndarray
        tracking_error: jnp.ndarray
        power: jnp.ndarray

    @struct.dataclass
    class S:
        x: jnp.ndarray
        t: jnp.ndarray
        obs: Observation
        W_command: jnp.ndarray
        termination: jnp.ndarray
        truncation: jnp.ndarray
        metrics: M

    class Cfg(NamedTuple):
        commands: CommandConfig = CommandConfig()
        obs_scales: ObsScales = ObsScales()

    class Env:
        config = Cfg()

        def reset_at(self, key, column, row):
            z = jnp.float32(0.0)
            obs = Observation(jnp.zeros(48), jnp.zeros(0), jnp.zeros(0), jnp.zeros(1))
            return S(z, jnp.int32(0), obs, jnp.zeros(3), z, z, M(z, z, z, z))

        def step(self, s, action):
            x = s.x + action[0]
            t = s.t + 1
            term = t == fail_at
            m = M(jnp.abs(x), term.astype(jnp.float32), jnp.float32(1.0), jnp.float32(2.0))
            x = jnp.where(term, 0.0, x)
            return S(x, jnp.where(term, 0, t), s.obs, s.W_command, term.astype(jnp.float32),
                     jnp.float32(0.0), m)

    # the rollouts take the environment as a jit argument: a pytree (this one has no arrays)
    jax.tree_util.register_static(Env)
    return Env()


def test_only_the_first_episode_counts():
    rollout = ev.make_rollout(_toy_env(fail_at=3), _policies._constant_apply, num_steps=10)
    out = rollout(jnp.ones(1), jax.random.split(jax.random.PRNGKey(0), 2),
                  jnp.zeros(2, jnp.int32), jnp.ones(2))
    assert out.terminated.tolist() == [True, True]
    assert out.steps.tolist() == [3, 3]  # steps after the reset are masked
    np.testing.assert_allclose(out.distance, 3.0)  # the distance at the failing step
    np.testing.assert_allclose(out.tracking_error_sum, 3.0)
    np.testing.assert_allclose(out.power_sum, 6.0)


def test_a_robot_that_never_fails_is_followed_to_the_end():
    rollout = ev.make_rollout(_toy_env(fail_at=100), _policies._constant_apply, num_steps=10)
    out = rollout(jnp.full(1, 0.5), jax.random.split(jax.random.PRNGKey(0), 1),
                  jnp.zeros(1, jnp.int32), jnp.ones(1))
    assert not out.terminated[0] and int(out.steps[0]) == 10
    np.testing.assert_allclose(out.distance, 5.0)


# --------------------------------------------------------------------------------------------
# Tasks and grid
# --------------------------------------------------------------------------------------------


def test_tasks_share_the_sweep_groups_of_the_terrain_protocol():
    cfg = ev.EvalConfig(terrains=("smooth", "stones"), levels=(0, 9), num_robots=3,
                        sweep_velocities=(0.5, 1.0))
    task = ev.make_tasks(cfg)
    # 4 terrain groups + stones x 2 levels x 0.5 m/s (the 1.0 m/s ones are shared)
    assert len(task.groups) == 6 and task.column.shape == (18,)
    assert set(task.columns) == {("smooth", 0), ("smooth", 9), ("stones", 0), ("stones", 9)}


def test_eval_env_is_the_nominal_robot_with_only_the_chosen_action_delay():
    base = EnvConfig()
    plain = ev.eval_env_config(base, SMALL)
    assert plain.randomization == NO_RANDOMIZATION and plain.spawn_yaw_range == 0.0
    delayed = ev.eval_env_config(base, ev.EvalConfig(terrains=("smooth",), action_delay_s=0.02))
    assert delayed.randomization.action_delay_s == (0.02, 0.02)
    assert delayed.randomization.friction is None and delayed.randomization.push_force_n is None
    with pytest.raises(ValueError, match="action_delay_s"):
        ev.EvalConfig(action_delay_s=-0.01)


@pytest.mark.slow
def test_set_commands_points_the_command_in_the_robots_frame():
    env, task = ev.make_eval_env(EnvConfig(), SMALL)
    n = 3
    state = jax.vmap(env.reset_at)(jax.random.split(jax.random.PRNGKey(0), n),
                                   jnp.zeros(n, jnp.int32), jnp.zeros(n, jnp.int32))
    direction = jnp.array([0.0, np.pi / 2, np.pi])
    state = ev.set_commands(env, state, jnp.full(n, 0.5), direction)
    seen = (np.asarray(state.obs.proprio[:, PROPRIO_SLICES["command"]])
            / np.asarray(env.config.obs_scales.command))
    want = np.stack([0.5 * np.cos(direction), 0.5 * np.sin(direction), np.zeros(n)], -1)
    np.testing.assert_allclose(seen, want, atol=1e-5)  # facing +x: world and robot frame agree
    np.testing.assert_allclose(np.asarray(state.W_command), want, atol=1e-5)


@pytest.mark.slow
def test_a_policy_that_ignores_commands_moves_the_same_whatever_the_direction(caplog):
    """The standing policy: same robots in every direction, so the same path; its small drift
    while settling projects with opposite signs on opposite commands. A second sweep reuses the
    first one's compilation (it once defined a new jitted closure, so an MJX compile, per call)."""
    def sweep(directions):
        return ev.direction_sweep(ev.constant_policy("zero"), EnvConfig(), directions,
                                  num_robots=2, duration_s=1.0)

    with jax.log_compiles(), caplog.at_level(logging.WARNING, logger="jax"):
        rows = sweep((0, 90, 180))
        first = [r.getMessage() for r in caplog.records if "Finished tracing" in r.getMessage()]
        caplog.clear()
        again_rows = sweep((45,))
        again = [r.getMessage() for r in caplog.records if "Finished tracing" in r.getMessage()]
    assert any("_sweep_rollout" in m for m in first), "this check would see no trace at all"
    assert not again, again
    assert again_rows[0]["survival"] == 1.0
    assert [r["direction_deg"] for r in rows] == [0.0, 90.0, 180.0]
    ahead, left, back = rows
    assert ahead["path_m"] == left["path_m"] == back["path_m"] < 0.3
    np.testing.assert_allclose(ahead["speed_along"], -back["speed_along"], atol=1e-5)
    assert abs(ahead["speed_along"]) < 0.1
    for r in rows:
        assert r["survival"] == 1.0 and r["max_abs_action"] == 0.0
        assert 0.2 < r["base_z"] < 0.45  # standing on its legs


@pytest.mark.slow
def test_a_policy_that_does_not_move_keeps_the_heading_error_it_was_given():
    """heading_response's law: the standing policy never turns, so each robot's heading error
    stays the offset it was commanded (to the drift of settling on its legs); the zero offset
    counts as turned from the first step."""
    rows = ev.heading_response(ev.constant_policy("zero"), EnvConfig(), (0, 90, -150),
                               num_robots=2, duration_s=1.0)
    assert [r["offset_deg"] for r in rows] == [0.0, 90.0, -150.0]
    zero, left, behind = rows
    assert zero["turned"] == 1.0 and zero["final_error_deg"] < 3.0
    np.testing.assert_allclose(zero["time_to_turn_s"], EnvConfig().dt)
    for r, offset in ((left, 90.0), (behind, 150.0)):
        assert r["turned"] == 0.0 and np.isnan(r["time_to_turn_s"])
        assert abs(r["final_error_deg"] - offset) < 3.0
        assert r["survival"] == 1.0 and abs(r["speed_along"]) < 0.1


def test_heading_response_refuses_a_run_without_heading_commands():
    base = dataclasses.replace(EnvConfig(), commands=commands.CommandConfig())
    with pytest.raises(ValueError, match="argument 'base' must have heading commands"):
        ev.heading_response(ev.constant_policy("zero"), base)
    with pytest.raises(ValueError, match="argument 'duration_s' must be >= 1 s"):
        ev.heading_response(ev.constant_policy("zero"), EnvConfig(), duration_s=0.5)
    with pytest.raises(ValueError, match="argument 'velocity' must be >= 0 m/s"):
        ev.heading_response(ev.constant_policy("zero"), EnvConfig(), velocity=-1.0)


@pytest.mark.slow
def test_reward_breakdown_terms_add_up_to_the_reward_of_the_steps_walked():
    """reward_breakdown's law: with the clip at 0 off, the reward per step walked is the sum of
    its weighted terms per step walked, at every heading; a standing robot stays on its spot,
    survives, and misses its 1 m/s command by about 1 m/s; once it has landed from the spawn
    its four feet stay on flat ground (never in the air, no strike), while counting the spawn's
    drop puts every foot in the air at a clearance that is its height above the ground."""
    base = dataclasses.replace(
        EnvConfig(), rewards=dataclasses.replace(EnvConfig().rewards, only_positive_rewards=False))
    rows = ev.reward_breakdown(ev.constant_policy("zero"), base, (0, 180), num_robots=2,
                               duration_s=0.8, settle_s=0.6)
    assert [r["spawn_heading_deg"] for r in rows] == [0.0, 180.0]
    for r in rows:
        assert set(r["terms"]) == set(rewards.RewardTerms._fields)
        np.testing.assert_allclose(sum(r["terms"].values()), r["reward"], rtol=1e-4, atol=1e-7)
        assert r["survival"] == 1.0 and r["distance_m"] < 0.3
        assert 0.8 < r["tracking_error"] < 1.2 and r["power"] > 0
        feet = r["feet"]
        assert all(len(v) == 4 for v in feet.values())
        assert feet["air_fraction"] == [0.0] * 4 and feet["stumble_fraction"] == [0.0] * 4
        assert feet["swing_clearance_m"] == [0.0] * 4 and feet["peak_clearance_m"] == [0.0] * 4
    dropping = ev.reward_breakdown(ev.constant_policy("zero"), base, (0,), num_robots=2,
                                   duration_s=0.8, settle_s=0.0)[0]["feet"]
    assert all(0.0 < a < 1.0 for a in dropping["air_fraction"])
    # the spawn puts the base 0.42 m up with the legs bent: the feet start well clear of the ground
    assert all(0.05 < c < 0.42 for c in dropping["peak_clearance_m"])
    assert all(0.0 < s <= p for s, p in zip(dropping["swing_clearance_m"],
                                             dropping["peak_clearance_m"], strict=True))
    with pytest.raises(ValueError, match="argument 'velocity' must be > 0"):
        ev.reward_breakdown(ev.constant_policy("zero"), base, velocity=0.0)
    with pytest.raises(ValueError, match="argument 'settle_s' must be >= 0 s"):
        ev.reward_breakdown(ev.constant_policy("zero"), base, duration_s=1.0, settle_s=1.0)


@pytest.mark.slow
def test_the_rollout_takes_the_terrain_as_an_argument_not_a_constant():
    """The compiled rollout reads the heightfield from its inputs: no constant in its program is
    anywhere near the grid's size (closing over the environment baked it in as one)."""
    env, task = ev.make_eval_env(EnvConfig(), SMALL)
    n = 2
    lowered = _protocol._protocol_rollout.lower(
        env, ev.DUMMY_ACTIONS["zero"], jax.random.split(jax.random.PRNGKey(0), n),
        jnp.zeros(n, jnp.int32), jnp.ones(n), apply=_policies._constant_apply, num_steps=2)
    text = lowered.as_text()
    cells = env.grid.heights.size
    assert cells > 10_000  # a check that a grid-sized constant would fail
    constants = re.findall(r"stablehlo\.constant dense<(.*?)> :", text)
    assert constants, "no constants found: the pattern no longer matches the printed program"
    assert max(len(c) for c in constants) < cells, "a grid-sized constant in the program"


def test_eval_grid_columns_hold_one_level_along_x():
    cfg = terrain.TEST
    cols = [("stones", 2), ("smooth", 0)]
    grid = terrain.build_eval_grid(jax.random.PRNGKey(0), cfg, cols, rows=2)
    assert grid.tile_origins.shape == (2, 2, 3)
    ref = terrain.build_grid(jax.random.PRNGKey(0), cfg, types=("stones",), levels=(2,))
    np.testing.assert_array_equal(terrain.tile_heights(grid, 0, 0),
                                  terrain.tile_heights(ref, 0, 0))
    np.testing.assert_array_equal(terrain.tile_heights(grid, 1, 0),
                                  terrain.tile_heights(ref, 0, 0))
    np.testing.assert_allclose(grid.tile_origins[0, 1, :2], [2.0, 6.0])
    with pytest.warns(DeprecationWarning, match="jaxloco.terrain.build_eval_grid"):
        assert ev.build_eval_grid is terrain.build_eval_grid  # the old path still works


# --------------------------------------------------------------------------------------------
# Writers
# --------------------------------------------------------------------------------------------


def _rows():
    rows = []
    for m, s in (("Ours", 0.8), ("MLP", 0.5)):
        for t in ("smooth", "stones", "pallets"):
            for lv in (0, 9):
                rows.append(dict(protocol="terrain", method=m, terrain=t, level=lv, velocity=1.0,
                                 success=s, survival=s + 0.1, tracking_error=0.2, power=60.0,
                                 n=10))
        for v in (0.5, 1.0):
            rows.append(dict(protocol="velocity", method=m, terrain="stones", level=0,
                             velocity=v, success=s, survival=s, tracking_error=0.2, power=60.0,
                             n=10))
    return rows


def test_csv_has_the_expected_columns_and_round_trips(tmp_path):
    ev.write_csv(_rows(), tmp_path / "r.csv")
    with (tmp_path / "r.csv").open() as f:
        header = next(csv.reader(f))
    assert tuple(header) == ev.CSV_COLUMNS
    assert {"terrain", "level", "velocity", "success", "survival", "tracking_error", "power",
            "n"} <= set(header)
    assert ev.read_csv(tmp_path / "r.csv") == _rows()


def test_markdown_tables_have_the_papers_columns():
    md = ev.markdown_tables(_rows())
    assert ("| Method | Success rate [%] ↑ | Survival rate [%] ↑ | Tracking error [m/s] ↓ | "
            "Power [W] ↓ |") in md
    assert "| Ours | 80.0 | 90.0 | 0.200 | 60.0 |" in md
    assert "pallets*" in md  # out-of-domain marked
    assert "Stones: success rate by level" in md and "0.5 m/s" in md
    assert "paper:" not in md


def test_the_papers_figures_sit_beside_ours_when_asked():
    md = ev.markdown_tables(_rows(), paper_reference=True)
    overall = md.split("## Success rate per terrain")[0]
    assert "| Ours | 80.0 | 90.0 | 0.200 | 60.0 |" in overall
    assert "| paper: Ours | 77.0 | 78.5 | 0.169 | 58.5 |" in overall
    assert "| paper: MLP | 58.7 | 62.1 | 0.268 | 69.3 |" in overall


def test_a_method_on_fewer_terrains_stays_out_of_the_overall_table():
    # law: the overall table only holds methods evaluated on every terrain the widest one ran
    # (a mean over 6 terrains beside one over 15 would mislead); the narrower method gets its
    # own table with its terrain count, missing cells read "-", and the stones tables leave out
    # a method with no stones (or sweep) rows.
    narrow = [dict(r, method="Ours-random-heading") for r in _rows() if r["method"] == "Ours"
              and r["protocol"] == "terrain" and r["terrain"] == "smooth"]
    md = ev.markdown_tables(_rows() + narrow)
    overall, rest = md.split("## Evaluated on fewer terrains")
    assert "| Ours | 80.0 |" in overall and "random-heading" not in overall
    assert "| Ours-random-heading | 1 | 80.0 | 90.0 | 0.200 | 60.0 |" in rest
    per_terrain = rest.split("## Success rate per terrain")[1].split("## Stones")[0]
    assert "| Ours-random-heading | 80.0 | - | - |" in per_terrain
    stones = rest.split("## Stones: success rate by level")[1]
    assert "random-heading" not in stones


def test_plot_writes_a_png(tmp_path):
    ev.plot_results(_rows(), tmp_path / "success.png")
    assert (tmp_path / "success.png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow
def test_random_heading_robots_face_anywhere_and_are_commanded_along_world_x():
    """``EvalConfig.random_heading``: spawn headings spread over the circle; the protocol's
    command (as its rollout sets it) is still 1 m/s along world +x, and with the heading
    commands of training (``EnvConfig``'s default) the target heading is the spawn heading, so
    the yaw rate commanded at spawn is 0."""
    from jaxloco import frames

    cfg = dataclasses.replace(SMALL, random_heading=True, num_robots=16)
    env, _ = ev.make_eval_env(EnvConfig(), cfg)
    assert env.config.spawn_yaw_range == pytest.approx(np.pi)
    n = 16
    zeros = jnp.zeros(n, jnp.int32)
    state = jax.vmap(env.reset_at)(jax.random.split(jax.random.PRNGKey(0), n), zeros, zeros)
    yaw = jax.vmap(frames.yaw_of)(state.data.qpos[:, 3:7])
    assert np.ptp(np.asarray(yaw)) > 3.0
    state = _protocol._protocol_commands(env, state, jnp.ones(n))  # what the rollout does
    np.testing.assert_allclose(state.W_command[:, :2], np.tile([1.0, 0.0], (n, 1)), atol=1e-6)
    np.testing.assert_allclose(state.W_command[:, 2], yaw, atol=1e-6)  # hold the spawn heading
    rate = commands.resolve_heading(state.W_command, yaw, env.config.commands)[:, 2]
    np.testing.assert_allclose(rate, 0.0, atol=1e-6)


@pytest.mark.slow
def test_a_spawn_heading_of_180_degrees_walks_the_protocol_backwards():
    """``EvalConfig.spawn_heading_deg``: every robot faces the given heading and is commanded
    along world +x, which is straight behind it at 180 degrees; the target heading is the spawn
    heading. ``random_heading`` overrides it with uniform headings."""
    from jaxloco import frames

    cfg = dataclasses.replace(SMALL, spawn_heading_deg=180.0, num_robots=4)
    env, _ = ev.make_eval_env(EnvConfig(), cfg)
    n = 4
    zeros = jnp.zeros(n, jnp.int32)
    state = jax.vmap(env.reset_at)(jax.random.split(jax.random.PRNGKey(0), n), zeros, zeros)
    yaw = jax.vmap(frames.yaw_of)(state.data.qpos[:, 3:7])
    np.testing.assert_allclose(np.abs(np.asarray(yaw)), np.pi, atol=1e-5)
    state = _protocol._protocol_commands(env, state, jnp.ones(n))
    np.testing.assert_allclose(state.W_command[:, :2], np.tile([1.0, 0.0], (n, 1)), atol=1e-6)
    B_command = commands.world_to_local_command(state.W_command, yaw)
    np.testing.assert_allclose(B_command[:, :2], np.tile([-1.0, 0.0], (n, 1)), atol=1e-5)
    rate = commands.resolve_heading(state.W_command, yaw, env.config.commands)[:, 2]
    np.testing.assert_allclose(rate, 0.0, atol=1e-6)
    anywhere = dataclasses.replace(cfg, random_heading=True)
    assert ev.eval_env_config(EnvConfig(), anywhere).spawn_yaw == pytest.approx(np.pi)
    assert ev.make_eval_env(EnvConfig(), anywhere)[0].config.spawn_yaw == 0.0
    with pytest.raises(ValueError, match="argument 'spawn_heading_deg' must be finite"):
        dataclasses.replace(SMALL, spawn_heading_deg=float("nan"))


@pytest.mark.slow
def test_the_evaluation_keeps_the_heading_commands_the_policy_was_trained_with():
    """The law: a robot that turns ``delta`` away from its spawn heading is commanded back at
    ``-heading_gain x delta`` (legged_gym's play); without heading commands the rate stays 0."""
    env, _ = ev.make_eval_env(EnvConfig(), SMALL)
    assert env.config.commands.heading == EnvConfig().commands.heading
    n = 3
    zeros = jnp.zeros(n, jnp.int32)
    state = jax.vmap(env.reset_at)(jax.random.split(jax.random.PRNGKey(0), n), zeros, zeros)
    state = _protocol._protocol_commands(env, state, jnp.ones(n))
    delta = jnp.array([0.4, -0.2, 0.0])
    rate = commands.resolve_heading(state.W_command, delta, env.config.commands)[:, 2]
    np.testing.assert_allclose(rate, -env.config.commands.heading_gain * delta, atol=1e-6)
    plain = ev.eval_env_config(dataclasses.replace(EnvConfig(), commands=commands.CommandConfig()),
                               SMALL)
    assert plain.commands.heading is None and plain.commands.yaw_rate == (0.0, 0.0)


def test_a_policy_loads_without_an_observation_from_its_recorded_spec():
    """``load_policy(dir)`` reads the parameter shapes from the observation spec the checkpoint
    records; the same parameters as when an observation of those shapes is given."""
    from pathlib import Path

    from jaxloco import checkpoint

    run = Path(__file__).resolve().parents[1] / "policies" / "paper-mlp"
    step = checkpoint.checkpoint_steps(run)[-1]
    obs = checkpoint.observation_example(checkpoint.read_meta(run, step)["observation"])
    alone, given = load_policy(run), load_policy(run, obs_example=obs)
    assert alone.name == given.name == "paper-mlp"
    assert alone.backend == "jax" and alone.config.network.encoder == "mlp"
    with pytest.warns(DeprecationWarning, match="jaxloco.policy.load_policy"):
        old = ev.load_policy(run, obs)  # the old path still works
    assert old.step == alone.step
    for a, b in zip(jax.tree.leaves(alone.params), jax.tree.leaves(given.params), strict=True):
        np.testing.assert_array_equal(a, b)
    action = jax.jit(alone.apply)(alone.params, jax.tree.map(lambda x: x[None], obs))
    assert action.shape == (1, 12) and bool(jnp.all(jnp.isfinite(action)))


def test_reading_a_policy_logs_no_read_only_warning(caplog):
    """Restores open the run read-only on purpose; orbax's warning about it is not shown."""
    from pathlib import Path

    from jaxloco import checkpoint

    run = Path(__file__).resolve().parents[1] / "policies" / "paper-mlp"
    with caplog.at_level(logging.INFO):
        assert checkpoint.checkpoint_steps(run) == [111]
    assert not [r for r in caplog.records if "read only" in r.getMessage()]
