"""Tests of jaxloco.training: the jitted iteration, data parallelism, checkpoints, the NaN guard,
config overrides, and one smoke run on the real MJX environment.

Most tests use :class:`ToyEnv`, a pure-JAX environment with LocomotionEnv's interface (``reset``
and ``step`` for one robot, auto-reset, a state with ``obs`` / ``reward`` / ``termination`` /
``truncation`` / ``metrics``), so the loop logic is checked without MuJoCo's compile cost.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import os
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import chex
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from flax import struct

from jaxloco import checkpoint, cli, learner, training
from jaxloco import config as config_lib
from jaxloco.networks import NetworkConfig
from jaxloco.observation import Observation
from jaxloco.ppo import PPOConfig
from jaxloco.training import _iteration, _memory, _records

# --------------------------------------------------------------------------------------------
# A tiny environment with LocomotionEnv's interface
# --------------------------------------------------------------------------------------------


class ToyTerms(NamedTuple):
    tracking: jnp.ndarray
    effort: jnp.ndarray


class ToyMetrics(NamedTuple):
    reward_terms: ToyTerms
    terrain_level: jnp.ndarray
    episode_done: jnp.ndarray
    tracking_error: jnp.ndarray
    power: jnp.ndarray


@struct.dataclass
class ToyState:
    x: jnp.ndarray
    v: jnp.ndarray
    target: jnp.ndarray
    t: jnp.ndarray
    total_steps: jnp.ndarray
    key: jax.Array
    obs: Observation
    reward: jnp.ndarray
    termination: jnp.ndarray
    truncation: jnp.ndarray
    metrics: ToyMetrics


@dataclasses.dataclass(frozen=True)
class ToyEnv:
    """A point mass on a line that should move at a target velocity (one robot; vmap it).

    Action ``(A,)``: its mean is the acceleration, m/s^2. Reward ``exp(-(v - target)^2) - 0.01
    mean(a^2)``. Terminates when ``|v| > 3``, truncates after ``episode_steps``. With
    ``nan_after`` set, the reward is NaN from that many steps (since the first reset) on.
    """

    action_dim: int = 4
    episode_steps: int = 8
    dt: float = 0.1
    nan_after: int | None = None

    def _obs(self, x, v, target):
        proprio = jnp.stack([x, v, target, v - target])
        return Observation(proprio, jnp.zeros((0,)), jnp.zeros((0,)), target[None])

    def _zero_metrics(self):
        z = jnp.float32(0.0)
        return ToyMetrics(ToyTerms(z, z), z, z, z, z)

    def _fresh(self, key, total_steps):
        k_target, k_next = jax.random.split(key)
        target = jax.random.uniform(k_target, (), minval=-1.0, maxval=1.0)
        zero = jnp.float32(0.0)
        return ToyState(zero, zero, target, jnp.int32(0), total_steps, k_next,
                        self._obs(zero, zero, target), zero, zero, zero, self._zero_metrics())

    def reset(self, key):
        return self._fresh(key, jnp.int32(0))

    def step(self, s: ToyState, action):
        acc = jnp.clip(jnp.mean(action), -5.0, 5.0)
        v = s.v + self.dt * acc
        x = s.x + self.dt * v
        tracking = jnp.exp(-jnp.square(v - s.target))
        effort = -0.01 * jnp.mean(jnp.square(action))
        reward = tracking + effort
        total = s.total_steps + 1
        if self.nan_after is not None:
            reward = jnp.where(total >= self.nan_after, jnp.nan, reward)
        t = s.t + 1
        termination = jnp.abs(v) > 3.0
        truncation = (t >= self.episode_steps) & ~termination
        done = termination | truncation
        key, k_reset = jax.random.split(s.key)
        fresh = self._fresh(k_reset, total)
        pick = lambda a, b: jnp.where(done, a, b)
        x, v = pick(fresh.x, x), pick(fresh.v, v)
        target = pick(fresh.target, s.target)
        metrics = ToyMetrics(ToyTerms(tracking, effort), jnp.float32(0.0),
                             done.astype(jnp.float32), jnp.abs(v - s.target), jnp.abs(acc * v))
        return ToyState(x, v, target, pick(0, t), total, pick(fresh.key, key),
                        self._obs(x, v, target), reward, termination.astype(jnp.float32),
                        truncation.astype(jnp.float32), metrics)


class ToyGrid(NamedTuple):
    type_names: tuple[str, ...]


class CurriculumToyMetrics(NamedTuple):  # ToyMetrics' fields and the curriculum's verdicts
    reward_terms: ToyTerms
    terrain_level: jnp.ndarray
    episode_done: jnp.ndarray
    tracking_error: jnp.ndarray
    power: jnp.ndarray
    promoted: jnp.ndarray
    demoted: jnp.ndarray


@struct.dataclass
class CurriculumToyState:
    inner: ToyState
    terrain_type: jnp.ndarray
    terrain_level: jnp.ndarray
    metrics: CurriculumToyMetrics

    obs = property(lambda self: self.inner.obs)
    reward = property(lambda self: self.inner.reward)
    termination = property(lambda self: self.inner.termination)
    truncation = property(lambda self: self.inner.truncation)


@dataclasses.dataclass(frozen=True)
class CurriculumToyEnv:
    """:class:`ToyEnv` on a pretend grid of 3 columns, two of them ``flat``: each robot on a random
    column from level 0; at each episode end a robot on ``flat`` is promoted (its level + 1,
    at most ``num_levels - 1``), one on ``stones`` demoted (at least 0, so it stays at 0)."""

    inner: ToyEnv = ToyEnv()
    grid: ToyGrid = ToyGrid(("flat", "stones", "flat"))
    num_levels: int = 3

    def _metrics(self, inner: ToyMetrics, level, up, down) -> CurriculumToyMetrics:
        return CurriculumToyMetrics(**inner._replace(terrain_level=level)._asdict(),
                                    promoted=up, demoted=down)

    def reset(self, key):
        k_type, k_inner = jax.random.split(key)
        inner = self.inner.reset(k_inner)
        zero = jnp.float32(0.0)
        return CurriculumToyState(inner, jax.random.randint(k_type, (), 0, 3), jnp.int32(0),
                                  self._metrics(inner.metrics, zero, zero, zero))

    def step(self, s: CurriculumToyState, action):
        inner = self.inner.step(s.inner, action)
        done = (inner.termination > 0) | (inner.truncation > 0)
        stones = s.terrain_type == 1
        up, down = done & ~stones, done & stones
        level = jnp.clip(s.terrain_level + up.astype(jnp.int32) - down.astype(jnp.int32), 0,
                         self.num_levels - 1)
        metrics = self._metrics(inner.metrics, s.terrain_level.astype(jnp.float32),
                                up.astype(jnp.float32), down.astype(jnp.float32))
        return CurriculumToyState(inner, s.terrain_type, level, metrics)


def _tensorboard_tags(tb_dir: Path) -> set[str]:
    """The scalar tags in a run's TensorBoard event files (TFRecords of ``Event`` protos)."""
    from tensorboardX.proto import event_pb2

    tags = set()
    for path in tb_dir.rglob("events.out.tfevents.*"):
        data, i = path.read_bytes(), 0
        while i < len(data):
            n = int.from_bytes(data[i:i + 8], "little")
            event = event_pb2.Event.FromString(data[i + 12:i + 12 + n])
            tags.update(v.tag for v in event.summary.value)
            i += 12 + n + 4
    return tags


def toy_config(**kw) -> config_lib.TrainConfig:
    base = dict(
        num_envs=8,
        rollout_steps=8,
        iterations=4,
        seed=0,
        network=NetworkConfig(encoder="proprio", action_dim=4, policy_hidden=(16,),
                              critic_hidden=(16,)),
        ppo=PPOConfig(num_epochs=2, num_minibatches=2, learning_rate=3e-3),
        checkpoint_every=2,
    )
    base.update(kw)
    return config_lib.TrainConfig(**base)


# --------------------------------------------------------------------------------------------
# The iteration
# --------------------------------------------------------------------------------------------


def test_iteration_metrics_and_no_recompile(caplog):
    env, cfg = ToyEnv(), toy_config()
    ppo = learner.make_stage_ppo(cfg)
    carry = training.init_carry(env, ppo, cfg, jax.random.PRNGKey(0))
    iteration = training.make_train_iteration(env, ppo, cfg)
    k1, k2 = jax.random.PRNGKey(1), jax.random.PRNGKey(2)
    with jax.log_compiles(), caplog.at_level(logging.WARNING, logger="jax"):
        carry, m = jax.block_until_ready(iteration(carry, k1))
        first = [r.getMessage() for r in caplog.records if "Finished tracing" in r.getMessage()]
        caplog.clear()
        carry, m = jax.block_until_ready(iteration(carry, k2))
        again = [r.getMessage() for r in caplog.records if "Finished tracing" in r.getMessage()]
    assert first, "the log shows no trace of the first call: this check would see nothing"
    assert not again, again  # the second call did not retrace (nor recompile)
    for name in ("ppo/total_loss", "ppo/kl", "reward/total", "reward/tracking", "reward/effort",
                 "env/terrain_level", "env/tracking_error", "env/power", "episode/return",
                 "episode/count", "episode/done_fraction", "nonfinite"):
        assert name in m, name
    # one iteration: 8 robots x 8 steps with 8-step episodes (none terminates): 8 episodes.
    assert float(m["episode/count"]) == 8.0
    assert float(m["episode/done_fraction"]) == pytest.approx(1 / 8)
    assert float(m["episode/length"]) == pytest.approx(8.0)
    assert not bool(m["nonfinite"])
    assert int(carry.train_state.step) == 2
    assert carry.episode_return.shape == (8,)


def test_episode_return_is_the_sum_of_the_episode_rewards():
    # One robot, episodes of 8 steps, rollouts of 8 steps starting at a reset: every iteration
    # completes exactly one episode, whose return is the sum of the rollout's 8 rewards.
    env = ToyEnv()
    cfg = toy_config(num_envs=2, rollout_steps=8)
    ppo = learner.make_stage_ppo(cfg)
    carry = training.init_carry(env, ppo, cfg, jax.random.PRNGKey(0))
    _, m = training.make_train_iteration(env, ppo, cfg)(carry, jax.random.PRNGKey(1))
    assert float(m["episode/count"]) == 2.0
    assert float(m["episode/return"]) == pytest.approx(float(m["reward/total"]) * 8, rel=1e-5)


@pytest.mark.slow
def test_toy_training_improves_reward(tmp_path):
    cfg = toy_config(num_envs=64, rollout_steps=16, iterations=30, checkpoint_every=30)
    result = training.train(cfg, tmp_path / "run", progress=False, env=ToyEnv())
    first = np.mean([h["reward/total"] for h in result.history[:3]])
    last = np.mean([h["reward/total"] for h in result.history[-3:]])
    assert last > first + 0.05, (first, last)
    assert result.stopped is None and result.iterations == 30
    for name in ("config.json", "metrics.jsonl", "learning_curve.png", "tb"):
        assert (tmp_path / "run" / name).exists(), name
    lines = (tmp_path / "run" / "metrics.jsonl").read_text().splitlines()
    assert len(lines) == 30 and json.loads(lines[-1])["iteration"] == 29
    assert result.compile_s > 0 and result.steps_per_s > 0


@pytest.mark.slow
def test_a_run_logs_the_curriculum_per_terrain_type(tmp_path):
    """metrics.jsonl and TensorBoard get the mean level of each terrain type (the two ``flat``
    columns pooled) and the share of its resets promoted / demoted; the figure draws them."""
    cfg = toy_config(num_envs=16, iterations=4, checkpoint_every=4)
    training.train(cfg, tmp_path / "run", progress=False, env=CurriculumToyEnv())
    rows = [json.loads(line) for line in (tmp_path / "run" / "metrics.jsonl").open()]
    assert len(rows) == 4
    for r in rows:
        assert not any(k.endswith("/stones_1") or "/flat_" in k for k in r)  # pooled by name
        for t in ("flat", "stones"):
            assert 0.0 <= r[f"env/terrain_level/{t}"] <= CurriculumToyEnv.num_levels - 1
        # every robot's episode ends once per 8-step rollout (8-step episodes, or earlier)
        assert (r["env/promoted/flat"], r["env/demoted/flat"]) == (1.0, 0.0)
        assert (r["env/promoted/stones"], r["env/demoted/stones"]) == (0.0, 1.0)
        assert r["env/terrain_level/stones"] == 0.0  # demoted from 0: it stays there
        assert r["env/promoted"] + r["env/demoted"] == pytest.approx(1.0)
    flat = [r["env/terrain_level/flat"] for r in rows]
    assert flat[0] == 0.0 and flat[-1] > flat[0], flat  # flat climbs while stones stalls
    tags = _tensorboard_tags(tmp_path / "run" / "tb")
    assert {"env/terrain_level/flat", "env/terrain_level/stones", "env/promoted/stones",
            "env/demoted/flat", "env/terrain_level"} <= tags, sorted(tags)
    header = (tmp_path / "run" / "learning_curve.png").read_bytes()[:24]
    assert int.from_bytes(header[16:20], "big") == 4 * 450  # reward, length, level, by type


@pytest.mark.slow
def test_wandb_logs_the_scalars_of_metrics_jsonl_and_the_learning_curve(tmp_path, monkeypatch):
    # law: with loggers ("tensorboard", "wandb") W&B receives, at step = iteration, exactly the
    # finite scalars each metrics.jsonl row holds (and TensorBoard still writes); the run ends
    # with the learning-curve image; a resume reuses the run's W&B id. Offline: no account.
    wandb = pytest.importorskip("wandb")
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_SILENT", "true")
    logged: list[tuple[int | None, dict]] = []
    real_init = wandb.init

    def spying_init(*args, **kwargs):
        run = real_init(*args, **kwargs)
        real_log = run.log

        def log(data, step=None, **kw):
            logged.append((step, dict(data)))
            return real_log(data, step=step, **kw)

        monkeypatch.setattr(run, "log", log)
        return run

    monkeypatch.setattr(wandb, "init", spying_init)
    run_dir = tmp_path / "run"
    cfg = toy_config(iterations=3, loggers=("tensorboard", "wandb"))
    training.train(cfg, run_dir, progress=False, env=ToyEnv())
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    scalars = [(step, d) for step, d in logged if "learning_curve" not in d]
    assert [step for step, _ in scalars] == [r["iteration"] for r in rows] == [0, 1, 2]
    for (_, got), row in zip(scalars, rows, strict=True):
        want = {k: v for k, v in row.items() if k not in ("iteration", "env_steps")
                and isinstance(v, float) and np.isfinite(v)}
        assert got.pop("env_steps") == row["env_steps"]
        assert got == want
    assert any("learning_curve" in d for _, d in logged)
    assert list((run_dir / "tb").iterdir())  # TensorBoard beside it
    run_id = (run_dir / "wandb_id").read_text().strip()
    files = list((run_dir / "wandb").glob(f"offline-run-*-{run_id}/run-{run_id}.wandb"))
    assert files and b"reward/total" in files[0].read_bytes()
    training.train(dataclasses.replace(cfg, iterations=4), run_dir, resume=True, progress=False,
                   env=ToyEnv())
    assert (run_dir / "wandb_id").read_text().strip() == run_id
    assert [step for step, d in logged if "learning_curve" not in d][-1] == 3


def test_unknown_loggers_name_the_argument():
    with pytest.raises(ValueError, match=r"argument 'loggers'.*\('tensorboard', 'wandb'\)"):
        toy_config(loggers=("mlflow",))


def test_types_without_robots_or_resets_are_left_out_of_the_record():
    # NaN only where a type had no robot (its level) or no reset (its shares): other NaNs stay
    nan = jnp.float32(jnp.nan)
    host = _records._host_metrics({
        "env/terrain_level/a": nan, "env/terrain_level/b": jnp.float32(1.5),
        "env/promoted/a": nan, "env/demoted": nan, "reward/total": nan,
        "episode/count": jnp.float32(3.0),
    })
    assert set(host) == {"env/terrain_level/b", "reward/total", "episode/count"}
    assert host["env/terrain_level/b"] == 1.5


# --------------------------------------------------------------------------------------------
# Data parallelism: 2 forced host devices give the single-device update
# --------------------------------------------------------------------------------------------


def _two_device_main() -> None:
    """Run in a subprocess with 2 host devices; prints the largest parameter difference."""
    assert jax.device_count() == 2, jax.devices()
    env, cfg = ToyEnv(), toy_config(num_envs=8)
    ppo = learner.make_stage_ppo(cfg)
    results = []
    for devices in (jax.devices()[:1], jax.devices()):
        mesh = training.make_mesh(devices)
        carry = training.init_carry(env, ppo, cfg, jax.random.PRNGKey(0), mesh)
        iteration = training.make_train_iteration(env, ppo, cfg, mesh)
        for i in range(3):
            carry, _ = iteration(carry, jax.random.PRNGKey(10 + i))
        shards = {d.id for d in carry.env_state.x.sharding.device_set}
        assert len(shards) == len(devices)
        results.append(jax.device_get(carry.train_state.params))
    diff = max(float(np.max(np.abs(a - b)))
               for a, b in zip(jax.tree.leaves(results[0]), jax.tree.leaves(results[1]),
                               strict=True))
    print(f"MAXDIFF {diff:.3e}")


@pytest.mark.slow
def test_two_devices_give_the_single_device_update():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2",
               JAX_PLATFORMS="cpu")
    tests_dir = str(Path(__file__).parent)
    code = f"import sys; sys.path.insert(0, {tests_dir!r}); import test_training as t; " \
           "t._two_device_main()"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    diff = float(out.stdout.split("MAXDIFF")[1])
    assert diff < 1e-5, diff


# --------------------------------------------------------------------------------------------
# Checkpoints and the NaN guard
# --------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_resume_gives_the_same_next_iteration(tmp_path):
    cfg = toy_config(iterations=4, checkpoint_every=2)
    full = training.train(cfg, tmp_path / "full", progress=False, env=ToyEnv())
    part = training.train(dataclasses.replace(cfg, iterations=2), tmp_path / "part",
                          progress=False, env=ToyEnv())
    assert part.last_checkpoint == 2
    resumed = training.train(cfg, tmp_path / "part", resume=True, progress=False, env=ToyEnv())
    assert resumed.iterations == 4 and len(resumed.history) == 2
    chex.assert_trees_all_close(full.carry.train_state.params,
                                resumed.carry.train_state.params, atol=1e-6, rtol=1e-5)
    chex.assert_trees_all_close(full.carry.env_state.x, resumed.carry.env_state.x, atol=1e-6,
                                rtol=1e-5)
    assert full.history[-1]["reward/total"] == pytest.approx(resumed.history[-1]["reward/total"])
    lines = (tmp_path / "part" / "metrics.jsonl").read_text().splitlines()
    assert [json.loads(ln)["iteration"] for ln in lines] == [0, 1, 2, 3]


@pytest.mark.slow
def test_fresh_run_refuses_a_directory_with_checkpoints(tmp_path):
    cfg = toy_config(iterations=2, checkpoint_every=2)
    training.train(cfg, tmp_path / "run", progress=False, env=ToyEnv())
    with pytest.raises(ValueError, match="resume"):
        training.train(cfg, tmp_path / "run", progress=False, env=ToyEnv())


@pytest.mark.slow
def test_an_iteration_larger_than_the_device_fails_before_it_runs_naming_the_remedies(
        tmp_path, monkeypatch):
    # The compiled iteration's temporary buffers are checked against what the device holds:
    # the real toy program fits this machine, and fails (no iteration run, no checkpoint) once
    # the device is said to hold a single byte.
    cfg = toy_config(iterations=2, checkpoint_every=1)
    cpu = jax.local_devices()[0]
    assert training.device_memory_bytes(cpu) > 2**30
    monkeypatch.setattr(_memory, "device_memory_bytes", lambda device: 1)
    with pytest.raises(MemoryError, match=r"temporary buffers.*ppo\.grad_chunks=.*num_envs"):
        training.train(cfg, tmp_path / "run", progress=False, env=ToyEnv())
    assert not (tmp_path / "run" / "metrics.jsonl").exists() or \
        not (tmp_path / "run" / "metrics.jsonl").read_text().strip()


@pytest.mark.parametrize("need_gb, limit_gb, chunks", [(25.0, 23.0, 2), (25.0, 8.0, 4)])
def test_check_memory_suggests_enough_slices(need_gb, limit_gb, chunks, monkeypatch):
    analysis = type("A", (), {"temp_size_in_bytes": int(need_gb * 1e9)})()
    device = jax.local_devices()[0]
    monkeypatch.setattr(_memory, "device_memory_bytes", lambda d: int(limit_gb * 1e9))
    with pytest.raises(MemoryError, match=f"{need_gb:.1f} GB.*{limit_gb:.1f} GB.*"
                                          f"grad_chunks={chunks},"):
        training.check_memory(analysis, device)
    training.check_memory(None, device)  # a backend without an analysis is not checked
    monkeypatch.setattr(_memory, "device_memory_bytes", lambda d: int(need_gb * 1e9))
    training.check_memory(analysis, device)  # exactly fits


@pytest.mark.slow
def test_nan_guard_stops_and_keeps_the_last_good_checkpoint(tmp_path):
    # Rollouts of 8 steps; the reward turns NaN at step 20, i.e. in iteration 2 (steps 17..24).
    cfg = toy_config(iterations=6, checkpoint_every=5)
    result = training.train(cfg, tmp_path / "run", progress=False, env=ToyEnv(nan_after=20))
    assert result.stopped is not None and "NaN guard" in result.stopped
    assert result.iterations == 2 and len(result.history) == 2
    assert result.last_checkpoint == 2
    manager = checkpoint.checkpoint_manager(tmp_path / "run", read_only=True)
    assert manager.latest_step() == 2
    # the kept state is finite and resuming from it gives finite parameters
    assert all(np.all(np.isfinite(x)) for x in jax.tree.leaves(result.carry.train_state.params))
    obs = ToyEnv().reset(jax.random.PRNGKey(0)).obs
    state, step = checkpoint.restore_train_state(tmp_path / "run", learner.make_stage_ppo(cfg), obs)
    assert step == 2 and int(state.step) == 2
    chex.assert_trees_all_equal(state.params, result.carry.train_state.params)


@pytest.mark.slow
def test_stage_two_switches_the_entropy_coefficient(tmp_path):
    cfg = toy_config(iterations=3, stage2_iteration=2, checkpoint_every=3)
    result = training.train(cfg, tmp_path / "run", progress=False, env=ToyEnv())
    assert [h["stage"] for h in result.history] == [1, 1, 2]
    assert learner.make_stage_ppo(cfg, 2).config.entropy_coef == cfg.stage2_entropy_coef
    # the compiled update of each iteration used its stage's coefficient: the loss is linear in
    # its terms, so (policy + value_coef * value - total) / entropy recovers the coefficient
    used = [(h["ppo/policy_loss"] + cfg.ppo.value_coef * h["ppo/value_loss"]
             - h["ppo/total_loss"]) / h["ppo/entropy"] for h in result.history]
    wanted = [cfg.ppo.entropy_coef] * 2 + [cfg.stage2_entropy_coef]
    assert cfg.ppo.entropy_coef != cfg.stage2_entropy_coef
    np.testing.assert_allclose(used, wanted, rtol=1e-3)
    # stage 2 turns noise and randomization on: the observation statistics are weighted as one
    # iteration's samples before its batch is merged (2 iterations' worth, not 3)
    n = cfg.steps_per_iteration
    assert float(result.carry.train_state.normalizer.count) == 2 * n
    nominal = toy_config(iterations=3, stage2_iteration=2, checkpoint_every=3,
                         randomize_from_stage=1)  # nothing changes at stage 2: nothing forgotten
    kept = training.train(nominal, tmp_path / "run1", progress=False, env=ToyEnv())
    assert float(kept.carry.train_state.normalizer.count) == 3 * n


# --------------------------------------------------------------------------------------------
# Config overrides and JSON
# --------------------------------------------------------------------------------------------


def test_overrides_set_nested_fields_with_their_types():
    cfg = cli.apply_overrides(
        config_lib.PRESETS["paper"],
        ["num_envs=256", "env.stability=com", "network.policy_hidden=[128, 64]",
         "ppo.learning_rate=1e-3", "env.terrain=TEST", "env.noise=None",
         "env.commands.mode=local", "env.randomization=NO_RANDOMIZATION", "ppo.num_epochs=4",
         "network.critic_privileged=false"],
    )
    assert cfg.num_envs == 256 and cfg.env.stability == "com"
    assert cfg.network.policy_hidden == (128, 64)
    assert cfg.ppo.learning_rate == 1e-3 and isinstance(cfg.ppo.num_epochs, int)
    assert cfg.env.terrain.tile_size == 4.0 and cfg.env.noise is None
    assert cfg.env.commands.mode == "local" and cfg.network.critic_privileged is False
    assert cfg.env.randomization.friction is None


def test_the_footmap_section_takes_its_preset_by_name():
    from jaxloco import footmap

    sparse = cli.apply_overrides(config_lib.PRESETS["cpu"], ["env.footmap.sigma=0.3"])
    cfg = cli.apply_overrides(sparse, ["env.footmap=PAPER_FOOTMAP"])
    assert cfg.env.footmap == footmap.PAPER_FOOTMAP != sparse.env.footmap


@pytest.mark.parametrize(
    "override, match",
    [
        ("num_env=3", "unknown field 'num_env'"),
        ("env.stabilty=com", "unknown field 'stabilty' of EnvConfig"),
        ("network.foo.bar=1", "unknown field 'foo'"),
        ("num_envs=abc", "'num_envs=abc'.*--num-envs.*'abc'"),
        ("num_envs", "dotted.name=value"),
        ("env.stability=zmp", "stability"),
        ("env.terrain=NOPE", "not a preset of TerrainConfig"),
        ("num_envs.x=1", "not a config section"),
    ],
)
def test_overrides_reject_bad_fields_naming_them(override, match):
    with pytest.raises(ValueError, match=match):
        cli.apply_overrides(config_lib.PRESETS["cpu"], [override])


@pytest.mark.parametrize("name", sorted(config_lib.PRESETS))
def test_config_json_round_trip(name, tmp_path):
    cfg = config_lib.PRESETS[name]
    config_lib.save_config(cfg, tmp_path / "config.json")
    assert config_lib.load_config(tmp_path) == cfg


def test_config_from_dict_rejects_unknown_fields():
    data = config_lib.config_to_dict(config_lib.PRESETS["cpu"])
    data["env"]["wobble"] = 1
    with pytest.raises(ValueError, match="wobble"):
        config_lib.config_from_dict(data)


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        (("seed",), "abc", "seed is 'abc'; wanted an integer"),
        (("seed",), True, "seed is True; wanted an integer"),
        (("stage2_iteration",), 1.5, "stage2_iteration is 1.5"),
        (("env", "noise"), "NoiseConfig", "env.noise is 'NoiseConfig'"),
        (("env", "randomization", "friction"), 0.5, "env.randomization.friction is 0.5"),
        (("env", "randomization", "friction"), [0.5], "friction is \\[0.5\\]"),
        (("env", "terrain", "types"), ["flat", 3], "env.terrain.types\\[1\\] is 3"),
        (("network", "encoder"), "bogus", "network.encoder is 'bogus'; wanted one of"),
        (("ppo", "learning_rate"), "1e-3", "ppo.learning_rate is '1e-3'; wanted a number"),
    ],
)
def test_config_from_dict_rejects_values_of_another_type_naming_the_field(field, value, match):
    """A config file is read as its fields' types say; a value of another type fails where it
    is read, naming its dotted path, not later inside training."""
    data = config_lib.config_to_dict(config_lib.PRESETS["cpu"])
    *sections, name = field
    node = data
    for section in sections:
        node = node[section]
    node[name] = value
    with pytest.raises(ValueError, match=match):
        config_lib.config_from_dict(data)


def test_config_from_dict_reads_an_integer_for_a_number_and_a_list_for_a_tuple():
    data = config_lib.config_to_dict(config_lib.PRESETS["cpu"])
    data["ppo"]["learning_rate"] = 1
    data["env"]["randomization"]["friction"] = [1, 2]
    cfg = config_lib.config_from_dict(data)
    assert cfg.ppo.learning_rate == 1.0 and isinstance(cfg.ppo.learning_rate, float)
    assert cfg.env.randomization.friction == (1.0, 2.0)


# --------------------------------------------------------------------------------------------
# One smoke run with the real MJX environment
# --------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_smoke_real_env_one_iteration(tmp_path):
    """The real LocomotionEnv (feet and legs colliding, full domain randomization, the tiny
    TEST grid) with a narrow footmap_attention network: one iteration, a checkpoint."""
    from jaxloco import randomization, terrain
    from jaxloco.env import EnvConfig

    cfg = config_lib.TrainConfig(
        num_envs=4, rollout_steps=2, iterations=1, checkpoint_every=1,
        env=EnvConfig(terrain=terrain.TEST, randomization=randomization.RandomizationConfig()),
        network=NetworkConfig(d_model=16, cnn_channels=4, num_heads=2, policy_hidden=(32,),
                              critic_hidden=(32,)),
        ppo=PPOConfig(num_epochs=1, num_minibatches=2),
    )
    result = training.train(cfg, tmp_path / "run", progress=False)
    assert result.stopped is None and result.iterations == 1
    h = result.history[0]
    assert np.isfinite(h["ppo/total_loss"]) and np.isfinite(h["reward/total"])
    assert "reward/stability" in h and "env/terrain_level" in h and "env/power" in h
    # the mean level of every terrain type with a robot on it, in metrics.jsonl too
    types = set(np.asarray(result.carry.env_state.terrain_type).tolist())
    names = cfg.env.terrain.types
    row = json.loads((tmp_path / "run" / "metrics.jsonl").read_text().splitlines()[0])
    logged = {k.removeprefix("env/terrain_level/"): v for k, v in row.items()
              if k.startswith("env/terrain_level/")}
    assert set(logged) == {names[t] for t in types}, (logged, types)
    assert all(0.0 <= v <= terrain.TEST.num_levels - 1 for v in logged.values()), logged
    assert checkpoint.checkpoint_manager(tmp_path / "run", read_only=True).latest_step() == 1
    # the checkpoint records the curriculum: each robot's tile as the carry holds it
    saved = checkpoint.read_meta(tmp_path / "run", 1)["curriculum"]
    state = result.carry.env_state
    assert saved == {"terrain_type": np.asarray(state.terrain_type).tolist(),
                     "terrain_level": np.asarray(state.terrain_level).tolist()}


@pytest.mark.slow
def test_init_carry_starts_each_robot_on_its_saved_tile():
    # Law: fresh robots given tiles stand on exactly those tiles (a resumed run's curriculum
    # goes on from the levels it reached), and tiles of another size or grid are not used.
    from jaxloco import terrain
    from jaxloco.env import EnvConfig

    cfg = config_lib.TrainConfig(
        num_envs=4, rollout_steps=2, iterations=1, env=EnvConfig(terrain=terrain.TEST),
        network=NetworkConfig(encoder="mlp", policy_hidden=(16,), critic_hidden=(16,)),
    )
    env = training.make_env(cfg)
    ppo = learner.make_stage_ppo(cfg)
    types, levels = np.array([5, 0, 3, 2]), np.array([2, 0, 1, 2])
    carry = training.init_carry(env, ppo, cfg, jax.random.PRNGKey(0), tiles=(types, levels))
    np.testing.assert_array_equal(carry.env_state.terrain_type, types)
    np.testing.assert_array_equal(carry.env_state.terrain_level, levels)
    assert training.curriculum_of(carry) == {"terrain_type": types.tolist(),
                                             "terrain_level": levels.tolist()}
    with pytest.raises(ValueError, match=r"'tiles' must be two \(4,\) int arrays"):
        training.init_carry(env, ppo, cfg, jax.random.PRNGKey(0), tiles=(types[:3], levels[:3]))
    good = {"curriculum": {"terrain_type": types.tolist(), "terrain_level": levels.tolist()}}
    got = _iteration._saved_tiles(good, cfg, num_levels=3, num_types=6)
    np.testing.assert_array_equal(got[0], types)
    np.testing.assert_array_equal(got[1], levels)
    for meta in ({}, {"curriculum": {"terrain_type": [0], "terrain_level": [0]}},
                 {"curriculum": {"terrain_type": types.tolist(), "terrain_level": [0, 0, 0, 3]}}):
        assert _iteration._saved_tiles(meta, cfg, num_levels=3, num_types=6) is None
    assert training.curriculum_of(carry._replace(env_state=object())) is None


def test_the_learning_curve_gains_a_heading_panel_where_the_run_has_heading_errors(tmp_path):
    """One panel per curve, 450 px wide each: the heading error is drawn only where the run
    logged a non-zero one (heading commands), the terrain level only where it changed, the
    levels per terrain type only where there are two types or more and they changed."""
    def width(rows, name):
        metrics = tmp_path / f"{name}.jsonl"
        metrics.write_text("".join(json.dumps(r) + "\n" for r in rows))
        _records._plot_learning_curve(metrics, tmp_path / f"{name}.png")
        header = (tmp_path / f"{name}.png").read_bytes()[:24]
        assert header[:4] == b"\x89PNG"
        return int.from_bytes(header[16:20], "big")

    rows = [{"iteration": i, "env_steps": 100 * i, "reward/total": 0.01 * i,
             "episode/length": 10.0 * i, "env/terrain_level": 0.0, "env/heading_error": 0.0}
            for i in range(5)]
    plain = width(rows, "plain")
    turned = width([dict(r, **{"env/heading_error": 1.5 - 0.1 * r["iteration"]}) for r in rows],
                   "heading")
    assert (plain, turned) == (900, 1350)
    assert width([dict(r, **{"env/terrain_level": 2.0}) for r in rows], "level2") == 900  # still
    # the levels per terrain type: a panel where there are two types or more whose levels
    # change; a type missing from a row (no robot on it then) leaves a gap in its line
    typed = [dict(r, **{"env/terrain_level/flat": 0.5 * r["iteration"]},
                  **({"env/terrain_level/stones": 1.0} if r["iteration"] != 2 else {}))
             for r in rows]
    one = [{k: v for k, v in r.items() if not k.endswith("/stones")} for r in typed]
    still = [dict(r, **{"env/terrain_level/flat": 1.0}) for r in typed]
    assert (width(typed, "typed"), width(one, "one"), width(still, "still")) == (1350, 900, 900)
