"""Deployment: the ONNX export agrees with JAX, the numpy observation agrees with the environment's,
and the committed flat policy walks in C MuJoCo (``jaxloco.export``, ``jaxloco.play``)."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

pytest.importorskip("onnxruntime")
pytest.importorskip("jax2onnx")

from jaxloco import config as config_lib  # noqa: E402
from jaxloco import deployment, export, play  # noqa: E402
from jaxloco import terrain as terrain_lib  # noqa: E402
from jaxloco.env import LocomotionEnv  # noqa: E402
from jaxloco.policy import Policy, load_policy  # noqa: E402
from jaxloco.randomization import NO_RANDOMIZATION  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FLAT = ROOT / "policies" / "flat-mlp"
ATTENTION = ROOT / "policies" / "paper-footmap-attention"


@pytest.fixture(scope="module")
def flat_export(tmp_path_factory) -> Path:
    """``policies/flat-mlp`` exported (ONNX, JSON and the flat world) once for the module."""
    out = tmp_path_factory.mktemp("flat-mlp")
    export.export_onnx(FLAT, out)
    return out


def _walk_observations(meta: dict, policy: Policy, steps: int = 30):
    """Observations of a robot walking on flat ground in C MuJoCo: ``(steps, ...)`` each."""
    model, spawn = export.build_world_model(meta, "flat", 0, length_m=8.0)
    spec = play.PolicySpec.from_metadata(meta)
    index = play.world_index(model, spec)
    d = __import__("mujoco").MjData(model)
    play.reset_data(model, d, index, spec, spawn)
    sim = play.Simulation(policy, spec, model, d.qpos[None].copy(), np.array([[1.0, 0.0, 0.0]]))
    obs = []
    for _ in range(steps):
        obs.append(sim.observations())
        sim.step()
    return [np.concatenate(x) for x in zip(*obs, strict=True)]


def _random_observations(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    proprio = rng.normal(size=(n, 48)).astype(np.float32)
    scan = np.concatenate([rng.uniform(-0.8, 0.8, (n, 17, 11, 2)),
                           rng.uniform(-0.6, 0.0, (n, 17, 11, 1))], -1).astype(np.float32)
    fmap = rng.uniform(0.0, 10.0, (n, 17, 11, 4)).astype(np.float32)
    return proprio, scan, fmap


@pytest.mark.slow
@pytest.mark.parametrize("run", [FLAT, ATTENTION], ids=["mlp", "footmap_attention"])
def test_onnx_equals_jax_policy(run, tmp_path):
    loaded = load_policy(run, compute_dtype="float32")  # what export_onnx converts
    # the paper's policy trained in bfloat16; its float32 forward is what deploys
    assert loaded.config.network.compute_dtype == "float32"
    assert load_policy(run).config.network.compute_dtype == (
        "bfloat16" if run == ATTENTION else "float32")
    jax_policy = loaded.act  # jitted
    meta = export.policy_metadata(loaded.config)
    export.to_onnx(jax_policy, tmp_path / "policy.onnx")
    deployment.write_metadata(meta, tmp_path)
    onnx_policy = load_policy(tmp_path / "policy.onnx")
    assert (onnx_policy.backend, onnx_policy.apply, onnx_policy.meta) == ("onnx", None, meta)
    # real observations: the ONNX policy walking in C MuJoCo; random ones beside them
    real = _walk_observations(meta, onnx_policy, steps=30)
    both = [np.concatenate(x) for x in zip(_random_observations(30), real, strict=True)]
    want = np.asarray(jax_policy(*both))  # one batch: one compilation
    got = onnx_policy.act(*both)
    assert got.shape == want.shape == (60, 12)
    for rows in (slice(0, 30), slice(30, 60)):  # random, real
        assert np.abs(want[rows]).max() > 0.1  # a real policy output, not all zeros
        np.testing.assert_allclose(got[rows], want[rows], atol=1e-5, rtol=0)


@pytest.mark.slow
def test_metadata_describes_the_observation(flat_export):
    meta = json.loads((flat_export / "policy.json").read_text())
    layout = meta["inputs"]["proprio"]["layout"]
    assert [b["start"] for b in layout[1:]] == [b["stop"] for b in layout[:-1]]
    assert layout[-1]["stop"] == meta["inputs"]["proprio"]["shape"][1] == 48
    assert meta["joint_names"][:3] == ["FR_hip_joint", "FR_thigh_joint", "FR_calf_joint"]
    assert meta["control_hz"] == pytest.approx(50.0)
    assert len(meta["scan_grid"]["xs"]) == 17 and len(meta["scan_grid"]["ys"]) == 11
    assert (meta["kp"], meta["kd"], meta["action_scale"]) == (40.0, 1.0, 0.25)


def _tilted_moving_state(env, rng, level=2):
    """A reset state of ``env`` with joints, orientation and velocities scrambled (float64)."""
    state = jax.jit(env.reset_at)(jax.random.PRNGKey(3), 0, level)
    qpos = np.asarray(state.data.qpos, np.float64).copy()
    qpos[7:] += rng.normal(0, 0.3, 12)
    quat = rng.normal(size=4) + np.array([3.0, 0, 0, 0])
    qpos[3:7] = quat / np.linalg.norm(quat)
    return state, qpos, rng.normal(size=env.mj_model.nv)


@pytest.mark.slow
@pytest.mark.parametrize("terrain", ["rough", "stones"])
def test_player_observation_equals_the_environments(terrain):
    """``play.observe`` from ``MjData`` against ``LocomotionEnv._observe`` at a tilted, moving
    state: proprio, foot map and height scan to float32 rounding. On stones the scan samples
    the heightfield's nodes bilinearly, as the environment does: MuJoCo's triangles (the ray
    casts the player used to read) differ from it by centimetres at the stones' corners."""
    import mujoco

    config = config_lib.load_config(ATTENTION)
    tcfg = dataclasses.replace(terrain_lib.TEST, types=(terrain,), proportions=(1.0,))
    env = LocomotionEnv(dataclasses.replace(config.env, noise=None, terrain=tcfg,
                                            randomization=NO_RANDOMIZATION))
    rng = np.random.default_rng(0)
    state, qpos, qvel = _tilted_moving_state(env, rng)
    cmd, last = np.array([0.7, -0.3, 0.4]), rng.normal(size=12)
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    want = env._observe(jax.random.PRNGKey(0), f32(qpos), f32(qvel), f32(cmd), f32(last),
                        state.params, jnp.zeros(3), jnp.zeros(4))
    data = mujoco.MjData(env.mj_model)
    data.qpos[:], data.qvel[:] = qpos, qvel
    mujoco.mj_forward(env.mj_model, data)
    spec = play.PolicySpec.from_metadata(export.policy_metadata(config))
    index = play.world_index(env.mj_model, spec)
    proprio, scan, fmap = play.observe(spec, index, env.mj_model, data, cmd, last)
    np.testing.assert_allclose(proprio, want.proprio, atol=1e-5)
    np.testing.assert_allclose(fmap, want.footmap, atol=1e-5)
    assert fmap.max() > 1.0  # feet are on the grid
    np.testing.assert_allclose(scan, want.scan_xyz, atol=1e-5)
    assert np.ptp(scan[..., 2]) > 0.02  # the check sees terrain, not a plane
    rays = play.terrain_heights(env.mj_model, data, index, _world_xy(qpos, scan), method="rays")
    tri = terrain_lib.height_scan(env.grid, f32(qpos[:3]), play.yaw_of(qpos[3:7]), env.scan_xy,
                                  method="triangle")
    np.testing.assert_allclose(rays - qpos[2], np.asarray(tri)[..., 2].reshape(-1), atol=1e-5)
    if terrain == "stones":  # the scan the player used to read is not the environment's here
        assert np.abs(rays - qpos[2] - scan[..., 2].reshape(-1)).max() > 0.01


def _world_xy(qpos, scan):
    """World xy of yaw-frame scan points around the base ``qpos``."""
    yaw = float(play.yaw_of(qpos[3:7]))
    c, s = np.cos(yaw), np.sin(yaw)
    x, y = scan[..., 0].reshape(-1), scan[..., 1].reshape(-1)
    return np.stack([qpos[0] + c * x - s * y, qpos[1] + s * x + c * y], -1)


@pytest.mark.slow
def test_player_falls_where_the_environment_terminates():
    """``play.fall_state`` against the environment's termination (base contact of the trunk's
    test points, tilt beyond ``max_tilt``) at random poses low over stairs: the same verdict
    wherever no test point is within 0.1 mm of the surface. A thigh below the terrain is a
    touch (``play.leg_touch``), not a fall, as in the environment."""
    import mujoco

    config = config_lib.load_config(ATTENTION)
    tcfg = dataclasses.replace(terrain_lib.TEST, types=("stairs_down",), proportions=(1.0,))
    env = LocomotionEnv(dataclasses.replace(config.env, noise=None, terrain=tcfg,
                                            randomization=NO_RANDOMIZATION))
    from jaxloco.env import _trunk_test_points

    spec = play.PolicySpec.from_metadata(export.policy_metadata(config))
    assert spec.trunk_contact_grid == config.env.trunk_contact_grid
    index = play.world_index(env.mj_model, spec)
    np.testing.assert_allclose(
        play.trunk_test_points(index.trunk_half_extents, spec.trunk_contact_grid),
        _trunk_test_points(env.index.trunk_half_extents, config.env.trunk_contact_grid),
        atol=1e-7)
    rng = np.random.default_rng(1)
    state = jax.jit(env.reset_at)(jax.random.PRNGKey(0), 0, 2)
    base = jax.jit(lambda q: (env._base_contact(env._measure_base(q, jnp.zeros(env.mj_model.nv),
                                                                  jnp.zeros(3))),
                              env._measure_base(q, jnp.zeros(env.mj_model.nv), jnp.zeros(3)).B_g))
    data = mujoco.MjData(env.mj_model)
    verdicts, touches = [], 0
    for _ in range(120):
        qpos = np.asarray(state.data.qpos, np.float64).copy()
        qpos[0:2] += rng.uniform(-1.5, 1.5, 2)
        ground = float(terrain_lib.sample_heights(env.grid, jnp.asarray(qpos[:2])))
        qpos[2] = ground + rng.uniform(0.0, 0.25)
        axis = rng.normal(size=3)
        angle = rng.uniform(0.0, 1.3)
        qpos[3:7] = np.concatenate([[np.cos(angle / 2)],
                                    np.sin(angle / 2) * axis / np.linalg.norm(axis)])
        qpos[7:] += rng.normal(0, 0.5, 12)
        data.qpos[:] = qpos
        mujoco.mj_forward(env.mj_model, data)
        R = data.xmat[index.trunk_body].reshape(3, 3)
        W_pts = data.xpos[index.trunk_body] + play.trunk_test_points(
            index.trunk_half_extents, spec.trunk_contact_grid) @ R.T
        gap = W_pts[:, 2] - play.terrain_heights(env.mj_model, data, index, W_pts[:, :2])
        contact, B_g = base(jnp.asarray(qpos, jnp.float32))
        tilt = float(np.arccos(np.clip(-float(B_g[2]), -1, 1)))
        if np.abs(gap).min() < 1e-4 or abs(tilt - spec.max_tilt) < 1e-4:
            continue
        want = bool(contact) or tilt > config.env.max_tilt
        got = play.fall_state(env.mj_model, data, index, spec)
        verdicts.append((want, got is not None))
        if got is None and play.leg_touch(env.mj_model, data, index) is not None:
            touches += 1
    verdicts = np.array(verdicts)
    assert len(verdicts) > 100 and 0.2 < verdicts[:, 0].mean() < 0.8  # both verdicts occur
    np.testing.assert_array_equal(verdicts[:, 1], verdicts[:, 0])
    assert touches > 0  # legs touched the terrain where neither engine calls it a fall


@pytest.mark.slow
def test_player_contacts_keep_the_paper_policy_up_on_stairs_down():
    """The paper's policy walks down stairs (level 3) in the player's C MuJoCo without a fall:
    8 robots spawned across the platform, 6 s at 1 m/s. The player collides with MuJoCo's native
    CCD off (``play.player_model``); with the native CCD, MuJoCo's default, the prism contacts
    at the step edges push the feet sideways and 2 of these 8 robots tilted over
    (docs/investigations/sim2sim_terrain.md), where MJX loses none."""
    import mujoco

    policy, meta = play.load_policy(ATTENTION)
    model, spawn = export.build_world_model(meta, "stairs_down", 3, length_m=16.0)
    native = int(mujoco.mjtDisableBit.mjDSBL_NATIVECCD)
    assert model.opt.disableflags & native  # the world a player builds carries the setting
    spec = play.PolicySpec.from_metadata(meta)
    index = play.world_index(model, spec)
    rng = np.random.default_rng(0)
    qpos0 = []
    for _ in range(8):
        d = mujoco.MjData(model)
        play.reset_data(model, d, index, spec, spawn + np.array([*rng.uniform(-0.5, 0.5, 2), 0]))
        qpos0.append(d.qpos.copy())
    model.opt.disableflags &= ~native  # any world: the player turns the native CCD off itself
    sim = play.Simulation(policy, spec, model, np.array(qpos0), np.array([1.0, 0.0, 0.0]))
    assert sim.model.opt.disableflags & native and not model.opt.disableflags & native
    for _ in range(300):
        sim.step()
    results = sim.results()
    assert [r["fell_reason"] for r in results] == [None] * 8
    assert np.mean([r["distance_m"] for r in results]) > 3.0  # down the stairs, not standing


@pytest.mark.slow
def test_flat_policy_walks_in_c_mujoco(tmp_path):
    out = tmp_path / "walk.json"
    subprocess.run([sys.executable, str(ROOT / "examples" / "play.py"), str(FLAT), "--headless",
                    "--duration", "5", "--json", str(out)], check=True, cwd=ROOT,
                   capture_output=True)
    result = json.loads(out.read_text())
    assert result["backend"] == "jax"
    assert not result["fell"]
    assert result["distance_m"] >= 3.0
    assert result["seconds"] == pytest.approx(5.0)


def test_zero_policy_does_not_walk():
    meta = export.policy_metadata(config_lib.load_config(FLAT))
    model, spawn = export.build_world_model(meta, "flat", 0, length_m=8.0)
    result = play.run_headless(play.zero_policy(), meta, model, spawn, (1.0, 0.0, 0.0), 5.0)
    assert result["distance_m"] < 0.5
    assert not result["fell"]


@pytest.mark.slow
def test_onnx_play_needs_no_jax(flat_export, tmp_path):
    out = tmp_path / "walk.json"
    block = "import sys\nfor m in ('jax', 'jaxlib', 'flax', 'optax'): sys.modules[m] = None\n"
    code = block + (
        "import runpy\n"
        f"sys.argv = ['play.py', {str(flat_export / 'policy.onnx')!r}, '--headless',"
        f" '--duration', '4', '--json', {str(out)!r}]\n"
        "runpy.run_path('examples/play.py', run_name='__main__')\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, capture_output=True)
    result = json.loads(out.read_text())
    assert result["backend"] == "onnx"
    assert not result["fell"] and result["distance_m"] >= 2.4


def test_bad_policy_path_names_the_argument(tmp_path):
    with pytest.raises(FileNotFoundError, match="argument 'path'"):
        play.load_policy(tmp_path / "nothing-here")
    with pytest.raises(ValueError, match="argument 'meta'"):
        play.PolicySpec.from_metadata({"format": "something else"})


@pytest.mark.slow
def test_the_one_loader_reads_an_export_or_a_checkpoint(flat_export, tmp_path):
    """``jaxloco.policy.load_policy``: a directory that holds both (``jaxloco-export --onnx``) is
    read as the checkpoint by default, as the export with ``prefer="onnx"``; both describe the
    same deployment and act alike."""
    import shutil

    both = tmp_path / "both"
    shutil.copytree(FLAT, both)
    for name in (deployment.ONNX_FILE, deployment.META_FILE):
        shutil.copy(flat_export / name, both / name)
    ckpt, onnx = load_policy(both), load_policy(both, prefer="onnx")
    assert (ckpt.backend, ckpt.step, ckpt.name) == ("jax", 2370, "both")
    assert ckpt.apply is not None and ckpt.config.network.encoder == "mlp"
    assert (onnx.backend, onnx.apply, onnx.name, onnx.directory) == ("onnx", None, "policy", both)
    assert {k: v for k, v in onnx.meta.items() if k != "source"} == {
        k: v for k, v in ckpt.meta.items() if k != "source"}
    obs = _random_observations(8)
    np.testing.assert_allclose(onnx.act(*obs), np.asarray(ckpt.act(*obs)), atol=1e-5, rtol=0)
    assert load_policy(both, 2370, prefer="onnx").backend == "jax"  # a step: the checkpoint
    with pytest.raises(ValueError, match="argument 'step'"):
        load_policy(flat_export, 1)
    with pytest.raises(ValueError, match="argument 'meta'"):
        deployment.check_metadata({"format": "jaxloco-policy/0"})
    assert deployment.read_metadata(flat_export) == onnx.meta


def test_old_paths_of_moved_names_warn_and_still_work():
    from jaxloco import checkpoint, evaluation, policy

    for module, name, new in ((play, "Policy", policy.Policy),
                              (evaluation, "Policy", policy.Policy),
                              (checkpoint, "LoadedPolicy", policy.Policy),
                              (checkpoint, "load_policy", policy.load_policy),
                              (play, "compare_grid", evaluation.compare_grid),
                              (play, "compare_with_mjx", evaluation.compare_with_mjx),
                              (export, "FORMAT", deployment.FORMAT),
                              (export, "FLAT_WORLD", deployment.FLAT_WORLD),
                              (play, "FLAT_WORLD", deployment.FLAT_WORLD)):
        with pytest.warns(DeprecationWarning, match="moved to jaxloco"):
            assert getattr(module, name) is new, (module.__name__, name)


def test_sim2sim_grid_writes_one_row_per_cell(tmp_path, monkeypatch, capsys):
    """``examples/sim2sim.py --terrains ... --levels ...`` runs one ``evaluation.compare_grid``
    for the whole grid and writes a table and one CSV row per cell (the simulation is faked here;
    the engines are checked above)."""
    import csv
    import importlib.util

    spec = importlib.util.spec_from_file_location("sim2sim_example",
                                                  ROOT / "examples" / "sim2sim.py")
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    calls = []

    def fake_grid(run, c_policy, *, terrains, levels, on_cell, **settings):
        calls.append((list(terrains), list(levels), settings))
        rows = []
        for t in terrains:
            for lv in levels:
                row = {"terrain": t, "level": lv, "num_robots": settings["num_robots"],
                       "seed": settings["seed"], "duration_s": settings["duration_s"],
                       "velocity": 1.0, "native_ccd": settings["native_ccd"],
                       "c_policy_backend": "jax",
                       "mjx": {"success": 0.5, "fell": 0.25, "distance_m": 4.0, "wall_s": 1.0},
                       "mujoco": {"success": 0.375, "fell": 0.5, "distance_m": 3.0,
                                  "fall_reasons": {"tilt": 3, "trunk": 1},
                                  "leg_touches": {"thigh": 2}, "wall_s": 2.0}}
                on_cell(row)
                rows.append(row)
        return rows

    monkeypatch.setattr(example.evaluation, "compare_grid", fake_grid)
    out = tmp_path / "grid.csv"
    assert example.main(["run", "--terrains", "stairs_up", "stones", "--levels", "0", "9",
                         "--num-robots", "8", "--seed", "2", "--csv", str(out)]) == 0
    assert calls == [(["stairs_up", "stones"], [0, 9],
                      {"num_robots": 8, "duration_s": 20.0, "velocity": 1.0, "seed": 2,
                       "native_ccd": False})]
    rows = list(csv.DictReader(out.open()))
    assert [(r["terrain"], r["level"]) for r in rows] == [
        ("stairs_up", "0"), ("stairs_up", "9"), ("stones", "0"), ("stones", "9")]
    assert list(rows[0]) == list(example.CSV_COLUMNS)
    assert rows[0]["mujoco_fall_reasons"] == "tilt:3;trunk:1" and rows[0]["mjx_fell"] == "0.25"
    table = capsys.readouterr().out
    assert "| stones | 9 | 8 | 50.0 | 25.0 | 4.00 | 37.5 | 50.0 | 3.00 | tilt:3;trunk:1 |" in table
