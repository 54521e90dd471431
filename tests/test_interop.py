"""jaxloco in other people's code: Playground's Go1 with the CoP stability term, and our
environment under brax's PPO (``jaxloco.interop``; ``pip install -e ".[interop]"``, which
``make install`` and CI do). Where the extra is not installed the tests that need it skip and
say so; the rest run everywhere.
"""

from __future__ import annotations

import ast
import pathlib
import re
import tomllib
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxloco import footmap, kinematics, stability
from jaxloco.config import NetworkConfig
from jaxloco.interop import brax as jbrax
from jaxloco.networks import heights_from_scan
from jaxloco.observation import Observation

ROOT = pathlib.Path(__file__).resolve().parents[1]
NEEDS = 'needs the interop extra: pip install -e ".[interop]"'


def _playground():
    pytest.importorskip("mujoco_playground", reason=f"MuJoCo Playground not installed ({NEEDS})")
    pytest.importorskip("brax", reason=f"brax not installed ({NEEDS})")
    from jaxloco.interop import playground

    return playground


# --------------------------------------------------------------------------------------------
# The extra's declaration
# --------------------------------------------------------------------------------------------

# what jaxloco/interop, the example and the benchmark import beyond the train extra
_INTEROP_IMPORTS = {"brax": "brax", "mujoco_playground": "playground"}


def _third_party(path: pathlib.Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names & set(_INTEROP_IMPORTS)


def test_the_interop_extra_declares_what_the_adapters_import():
    # Law: every third-party package the interop files import (function-level imports included)
    # is a requirement of the `interop` extra, and `make install` installs that extra.
    files = [*sorted((ROOT / "jaxloco" / "interop").glob("*.py")),
             ROOT / "examples" / "playground_cop.py", ROOT / "bench" / "brax_vs_jaxloco.py"]
    imported = set().union(*(_third_party(f) for f in files))
    assert imported == set(_INTEROP_IMPORTS)  # the probe sees both packages
    extra = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]["interop"]
    declared = {re.match(r"[A-Za-z0-9_.-]+", r).group(0).lower() for r in extra}
    assert {_INTEROP_IMPORTS[n] for n in imported} <= declared
    assert {"playground==0.2.0"} <= set(extra)  # Playground's JAX environments are frozen there
    # the mujoco pins are repeated for pip's resolver (pyproject's comment): they must be env's
    env = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]["env"]
    mujoco_pins = {r for r in env if r.startswith("mujoco")}
    assert mujoco_pins and mujoco_pins <= set(extra), (mujoco_pins, extra)
    install = next(ln for ln in (ROOT / "Makefile").read_text().splitlines()
                   if "pip install" in ln and "-e" in ln)
    assert "interop" in re.search(r"\.\[([\w,]+)\]", install).group(1).split(",")


def test_importing_jaxloco_interop_needs_neither_brax_nor_playground():
    import subprocess
    import sys

    code = ("import json, sys; import jaxloco.interop.brax, jaxloco.interop.playground; "
            "names = ('brax', 'mujoco_playground'); "
            "print(json.dumps(sorted(m for m in names if m in sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         env={"PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu", "PATH": "/usr/bin"},
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[-1] == "[]"


# --------------------------------------------------------------------------------------------
# The brax adapter on a toy environment (the mapping itself, no physics)
# --------------------------------------------------------------------------------------------


class _Terms(NamedTuple):
    tracking: jnp.ndarray
    stability: jnp.ndarray


class _Metrics(NamedTuple):
    reward_terms: _Terms
    margin: jnp.ndarray


class _ToyState(NamedTuple):
    obs: Observation
    reward: jnp.ndarray
    termination: jnp.ndarray
    truncation: jnp.ndarray
    metrics: _Metrics
    t: jnp.ndarray


class _ToyConfig(NamedTuple):
    max_episode_steps: int = 3
    dt: float = 0.02


class _ToyEnv:
    """Episodes of 3 steps: step 3 times out; reward = the step count; a scan at z = -0.3 m."""

    config = _ToyConfig()
    q_default = jnp.zeros(12)

    def _state(self, t, reward, term, trunc):
        obs = Observation(
            proprio=jnp.full(48, 1.0) * t,
            scan_xyz=jnp.zeros((17, 11, 3)).at[..., 2].set(-0.3),
            footmap=jnp.zeros((17, 11, 4)),
            privileged=jnp.arange(12.0),
        )
        metrics = _Metrics(_Terms(reward, 0.5 * reward), -reward)
        return _ToyState(obs, reward, term, trunc, metrics, t)

    def reset(self, key):
        del key
        return self._state(jnp.float32(0.0), jnp.float32(0.0), jnp.float32(0.0), jnp.float32(0.0))

    def step(self, state, action):
        t = state.t + 1.0
        timeout = (t >= 3).astype(jnp.float32)
        return self._state(jnp.where(timeout > 0, 0.0, t), t + 0.0 * action.sum(),
                           jnp.float32(0.0), timeout)


def test_flat_observation_is_proprio_then_scaled_heights_then_privileged():
    obs = _ToyEnv()._state(jnp.float32(2.0), 0.0, 0.0, 0.0).obs
    net = NetworkConfig(encoder="mlp")
    flat = jbrax.flat_observation(obs, net)
    heights = heights_from_scan(obs.scan_xyz, net).reshape(-1)
    np.testing.assert_array_equal(flat["state"], jnp.concatenate([obs.proprio, heights]))
    np.testing.assert_array_equal(flat["privileged_state"],
                                  jnp.concatenate([flat["state"], obs.privileged]))
    # z = -0.3 m below the base: clip(0.3 - 0.5, -1, 1) * 5 = -1 (legged_gym's scaling)
    np.testing.assert_allclose(heights, -1.0, rtol=1e-6)
    blind = jbrax.flat_observation(obs, NetworkConfig(encoder="proprio"))
    assert blind["state"].shape == (48,) and blind["privileged_state"].shape == (60,)
    with pytest.raises(ValueError, match="'network.encoder' is 'cnn'"):
        jbrax.flat_observation(obs, NetworkConfig(encoder="cnn"))


def test_the_adapter_keeps_time_outs_apart_from_failures_and_sums_episodes():
    pytest.importorskip("brax", reason=f"brax not installed ({NEEDS})")
    benv = jbrax.BraxLocomotionEnv(_ToyEnv(), NetworkConfig(encoder="proprio"))
    env = jbrax.wrap_for_training(benv, episode_length=3)
    state = env.reset(jax.random.split(jax.random.PRNGKey(0), 2))
    seen = []
    for _ in range(4):
        state = env.step(state, jnp.zeros((2, 12)))
        seen.append(jax.tree.map(lambda x: np.asarray(x)[0], (state.reward, state.done,
                                                            state.info, state.metrics)))
    rewards, dones, infos, metrics = zip(*seen, strict=True)
    # hand arithmetic: rewards 1, 2, 3 (time-out: done, truncation, not a failure), then 1 again
    assert [float(r) for r in rewards] == [1.0, 2.0, 3.0, 1.0]
    assert [float(d) for d in dones] == [0.0, 0.0, 1.0, 0.0]
    assert [float(i["truncation"]) for i in infos] == [0.0, 0.0, 1.0, 0.0]
    assert [float(i["time_out"]) for i in infos] == [0.0, 0.0, 1.0, 0.0]
    # episode sums restart after the done step: 1, 1+2, 1+2+3, then 1
    assert [float(i["episode_metrics"]["sum_reward"]) for i in infos] == [1.0, 3.0, 6.0, 1.0]
    assert [float(i["episode_metrics"]["length"]) for i in infos] == [1.0, 2.0, 3.0, 1.0]
    assert [float(i["steps"]) for i in infos] == [1.0, 2.0, 3.0, 1.0]
    assert [float(i["episode_metrics"]["reward/stability"]) for i in infos] == [0.5, 1.5, 3.0,
                                                                               0.5]
    assert set(metrics[0]) == {"reward/tracking", "reward/stability", "env/margin"}
    assert benv.observation_size == {"state": (48,), "privileged_state": (60,)}
    assert benv.action_size == 12 and benv.backend == "mjx" and env.unwrapped is benv


def test_wrap_for_training_refuses_what_the_environment_does_itself():
    benv = jbrax.BraxLocomotionEnv(_ToyEnv())
    with pytest.raises(ValueError, match="'episode_length' is 1000; the environment's episodes "
                                         "last 3 steps"):
        jbrax.wrap_for_training(benv, episode_length=1000)
    with pytest.raises(ValueError, match="'action_repeat' must be 1"):
        jbrax.wrap_for_training(benv, episode_length=3, action_repeat=2)
    with pytest.raises(ValueError, match="'randomization_fn' must be None"):
        jbrax.wrap_for_training(benv, episode_length=3, randomization_fn=lambda sys: sys)


def test_ppo_kwargs_translate_jaxloco_ppo():
    from jaxloco.config import PRESETS

    cfg = PRESETS["paper"]
    kw = jbrax.ppo_kwargs(cfg)
    # one brax training step = one jaxloco iteration: 4096 robots x 24 steps, 4 minibatches
    assert kw["batch_size"] * kw["num_minibatches"] == cfg.num_envs == kw["num_envs"]
    assert (kw["unroll_length"], kw["num_updates_per_batch"]) == (24, 5)
    assert kw["learning_rate_schedule"] == "ADAPTIVE_KL" and kw["bootstrap_on_timeout"]
    assert kw["vf_loss_coefficient"] == 2.0 * cfg.ppo.value_coef  # brax halves its squared error
    assert kw["clipping_epsilon_value"] == cfg.ppo.clip_param
    with pytest.raises(ValueError, match="not divisible by config.ppo.num_minibatches"):
        import dataclasses

        jbrax.ppo_kwargs(dataclasses.replace(cfg, num_envs=4094))


def test_patch_gives_jax_a_working_device_put_replicated():
    jbrax.patch_jax_for_brax()
    x = {"a": jnp.arange(3.0), "b": 2.0}
    y = jax.device_put_replicated(x, jax.local_devices())
    n = len(jax.local_devices())
    np.testing.assert_array_equal(y["a"], np.stack([np.arange(3.0)] * n))
    assert y["b"].shape == (n,)
    assert jbrax.patch_jax_for_brax() is False  # there now: a second call changes nothing


# --------------------------------------------------------------------------------------------
# brax's PPO on the real environment (the tiny curriculum grid)
# --------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_brax_ppo_train_runs_on_the_terrain_curriculum():
    """brax.training.agents.ppo.train, two tiny training epochs on LocomotionEnv (the TEST
    curriculum grid, feet-only collisions, 10-step episodes so that time-outs and the
    curriculum's respawns happen inside the run)."""
    pytest.importorskip("brax", reason=f"brax not installed ({NEEDS})")
    from jaxloco import randomization, terrain
    from jaxloco.config import EnvConfig, PPOConfig, TrainConfig
    from jaxloco.env import LocomotionEnv

    cfg = TrainConfig(
        num_envs=4, rollout_steps=4,
        env=EnvConfig(terrain=terrain.TEST, terrain_collision="feet", episode_length_s=0.2,
                      randomization=randomization.NO_RANDOMIZATION, noise=None),
        network=NetworkConfig(encoder="mlp", policy_hidden=(16,), critic_hidden=(16,)),
        ppo=PPOConfig(num_epochs=1, num_minibatches=2),
    )
    env = LocomotionEnv(cfg.env, terrain_key=0)
    log = []
    _, params, metrics = jbrax.train(
        env, cfg, num_timesteps=2 * cfg.num_envs * cfg.rollout_steps, num_evals=3,
        run_evals=False, progress_fn=lambda step, m: log.append((step, m)),
    )
    # two epochs of one training step each: 4 robots x 4 steps apiece
    assert [step for step, _ in log] == [16, 32]
    for _, m in log:
        assert np.isfinite(float(m["training/total_loss"])), m
        assert float(m["training/sps"]) > 0
    assert all(np.all(np.isfinite(x)) for x in jax.tree.leaves(params))


# --------------------------------------------------------------------------------------------
# Playground's Go1 with the stability term
# --------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def go1():
    """The wrapped Go1 (flat terrain, the stability term at weight 1 and the foot map on) and
    31 states: a random spawn, then 30 steps with zero actions (the robot lands and settles on
    its feet). One compile of reset and step serves every test that uses it."""
    pg = _playground()
    env = pg.load_go1("Go1JoystickFlatTerrain",
                      pg.StabilityConfig(footmap=footmap.PAPER_FOOTMAP))
    @jax.jit
    def rollout(key):
        first = env.reset(key)
        step = lambda s, _: (env.step(s, jnp.zeros(env.action_size)),) * 2
        return first, jax.lax.scan(step, first, None, length=30)[1]

    first, traj = rollout(jax.random.PRNGKey(0))
    return env, [first] + [jax.tree.map(lambda x, i=i: x[i], traj) for i in range(30)]


def _independent_foot_state(env, data):
    """Feet and vertical foot forces read in numpy from MJX's own contact solution (not through
    ``jaxloco.robot``): every active contact slot's force in the world frame. Not
    ``mj_contactForce`` on ``mjx.get_data``: in a long-lived process that read garbage (up to
    -6e228 N) for some slots."""
    import mujoco

    pg = _playground()
    m = env.mj_model
    contact, efc_force = data._impl.contact, np.asarray(data._impl.efc_force)
    adr, dim = np.asarray(contact.efc_address), np.asarray(contact.dim)
    geom, frame = np.asarray(contact.geom), np.asarray(contact.frame).reshape(-1, 3, 3)
    friction = np.asarray(contact.friction)
    active = (adr >= 0) & (np.asarray(contact.dist) < np.asarray(contact.includemargin))
    pyramidal = int(m.opt.cone) == int(mujoco.mjtCone.mjCONE_PYRAMIDAL)
    feet = [m.geom(name).id for name in pg.GO1_FEET]
    forces = np.zeros(4)
    for i in np.nonzero(active)[0]:
        a, n = adr[i], dim[i]
        f = np.zeros(3)  # contact frame: normal, tangent 1, tangent 2
        if pyramidal and n > 1:  # 2 (n - 1) edge rows: the normal is their sum, a tangent
            r = efc_force[a:a + 2 * (n - 1)]  # the difference of a pair times its friction
            f[0] = r.sum()
            for j in range(min(n - 1, 2)):
                f[1 + j] = (r[2 * j] - r[2 * j + 1]) * friction[i, j]
        else:
            f[:min(n, 3)] = efc_force[a:a + min(n, 3)]
        W_f = frame[i].T @ f  # force of geom1 on geom2, world frame
        for k, g in enumerate(feet):
            forces[k] += W_f[2] * (int(geom[i, 1] == g) - int(geom[i, 0] == g))
    sites = np.array([np.asarray(data.site_xpos)[m.site(name).id] for name in pg.GO1_FEET])
    trunk = np.asarray(data.xpos)[m.body("trunk").id]
    return sites[:, :2] - trunk[:2], forces


@pytest.mark.slow
def test_go1_stability_term_is_cop_margin_of_the_go1s_own_feet(go1):
    # Law: the wrapper's margin equals jaxloco.stability.cop_margin of the Go1's feet and foot
    # forces read independently (numpy, from MJX's contact solution); the reward term is
    # weight * stability_reward(margin); both finite. Standing on its feet (the end of the
    # rollout) the CoP is inside the support polygon, so the margin is positive there.
    env, states = go1
    for s in states[1:]:
        feet_xy, forces = _independent_foot_state(env, s.data)
        fs = env.foot_state(s.data)
        np.testing.assert_allclose(fs.normal_forces, forces, rtol=1e-5, atol=1e-3)
        np.testing.assert_allclose(fs.feet_xy, feet_xy, atol=1e-6)
        expected = stability.cop_margin(feet_xy, forces)
        margin = s.metrics["stability/margin"]
        assert np.isfinite(margin)
        np.testing.assert_allclose(margin, expected, atol=2e-6)
        np.testing.assert_allclose(s.metrics["reward/stability"],
                                   env.config.weight * stability.stability_reward(margin),
                                   rtol=1e-6, atol=1e-9)
    feet_xy, forces = _independent_foot_state(env, states[-1].data)
    assert np.sum(forces > 1.0) >= 3, forces  # standing on three or four feet
    assert float(states[-1].metrics["stability/margin"]) > 0.01
    mass = env.mj_model.body_subtreemass[env.mj_model.body("trunk").id]
    np.testing.assert_allclose(forces.sum(), 9.81 * mass, rtol=0.3)  # N: it carries its weight


@pytest.mark.slow
def test_go1_reward_is_playgrounds_plus_the_stability_term(go1):
    # Playground's reward is clip(sum of its scaled terms * dt, 0, 1e4); the wrapper adds the
    # stability term times dt after the clip.
    env, states = go1
    for s in states[1:]:
        terms = sum(v for k, v in s.metrics.items()
                    if k.startswith("reward/") and k != "reward/stability")
        playground_reward = jnp.clip(terms * env.dt, 0.0, 10000.0)
        np.testing.assert_allclose(
            s.reward, playground_reward + s.metrics["reward/stability"] * env.dt,
            rtol=1e-5, atol=1e-7)


def test_go1_leg_geometry_gives_the_go1s_foot_sites():
    # Law: forward kinematics with the geometry read from the model puts the feet where MuJoCo
    # puts the foot sites, for random joint angles (the Go1's legs are longer than the A1's).
    import mujoco

    pg = _playground()
    env = pg.load_go1("Go1JoystickFlatTerrain", stability_config=None)
    m = env.mj_model
    geometry = pg.go1_leg_geometry(m)
    assert (geometry.thigh_length, geometry.calf_length) == (0.213, 0.213)
    assert geometry != kinematics.A1_GEOMETRY
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    trunk = m.body("trunk").id
    qadr = [m.jnt_qposadr[m.joint(n).id] for n in pg.GO1_JOINTS]
    for _ in range(5):
        d.qpos[:] = m.qpos0
        d.qpos[qadr] = rng.uniform(-0.8, 0.8, 12)
        mujoco.mj_kinematics(m, d)
        R, p = d.xmat[trunk].reshape(3, 3), d.xpos[trunk]
        B_sites = np.array([R.T @ (d.site_xpos[m.site(n).id] - p) for n in pg.GO1_FEET])
        B_fk = kinematics.foot_positions(jnp.asarray(d.qpos[qadr], jnp.float32), geometry)
        np.testing.assert_allclose(B_fk, B_sites, atol=2e-6)


@pytest.mark.slow
def test_go1_foot_map_observation_is_the_map_of_the_go1s_feet(go1):
    # Law: the appended observation is foot_position_map of the Go1's foot sites (placed by
    # MuJoCo, not by jaxloco's kinematics) in the yaw frame, after reset and after steps; the
    # Go1's own 48 + 123 entries come first, unchanged in length.
    import mujoco
    from mujoco import mjx

    pg = _playground()
    env, states = go1
    h, w = footmap.PAPER_FOOTMAP.shape
    assert env.observation_size == {"state": (48 + h * w * 4,),
                                    "privileged_state": (123 + h * w * 4,)}
    m = env.mj_model
    trunk = m.body("trunk").id
    for state in (states[0], states[-1]):
        appended = np.asarray(state.obs["state"][48:]).reshape(h, w, 4)
        np.testing.assert_array_equal(
            appended, np.asarray(state.obs["privileged_state"][123:]).reshape(h, w, 4))
        d = mjx.get_data(m, state.data)
        mujoco.mj_kinematics(m, d)  # sites of the state's own qpos (a step ends integrated)
        W_rel = np.array([d.site_xpos[m.site(n).id] - d.xpos[trunk] for n in pg.GO1_FEET])
        R = d.xmat[trunk].reshape(3, 3)
        yaw = np.arctan2(R[1, 0], R[0, 0])
        c, s = np.cos(yaw), np.sin(yaw)
        Y_xy = W_rel[:, :2] @ np.array([[c, -s], [s, c]])  # each row rotated by -yaw
        expected = footmap.foot_position_map(jnp.asarray(Y_xy, jnp.float32),
                                             footmap.scan_grid())
        np.testing.assert_allclose(appended, expected, atol=1e-3)
        assert appended.max() > 1.0  # the feet are on the grid


def test_domain_randomization_reaches_the_wrapper():
    # Playground's randomization wrapper swaps `unwrapped._mjx_model` and calls `unwrapped.step`:
    # `unwrapped` must be the stability wrapper, and the swap must reach the Go1 inside it.
    pg = _playground()
    wrapper = pytest.importorskip("mujoco_playground").wrapper

    env = pg.load_go1("Go1JoystickFlatTerrain")
    assert env.unwrapped is env
    dr = wrapper.BraxDomainRandomizationVmapWrapper(env, lambda model: (model, None))
    marker = object()
    with dr.v_env_fn(marker) as v_env:
        assert v_env is env and env.env.mjx_model is marker
    assert env.env.mjx_model is not marker


def test_stability_config_and_load_go1_reject_bad_input():
    pg = _playground()
    with pytest.raises(ValueError, match="'weight' must be a finite number >= 0; got -1.0"):
        pg.StabilityConfig(weight=-1.0)
    with pytest.raises(ValueError, match="'outside_slope' must be a finite number > 0"):
        pg.StabilityConfig(outside_slope=0.0)
    with pytest.raises(ValueError, match="'env_name' is 'Go1Getup'"):
        pg.load_go1("Go1Getup")
