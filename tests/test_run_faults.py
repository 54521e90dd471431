"""The command-line and fault cases of the reliability review (issue 15), one test each.

Bad input must give one clear line and exit status 2, never a traceback; a run must survive a
damaged newest checkpoint or a partial metrics line; a refused run writes nothing; an override on
resume is applied or refused, never recorded unused. The runs use ``ToyEnv`` from
``test_training`` (no MuJoCo compile); the CLIs are called in-process (``main(argv)``) except one
subprocess check of the real exit path.
"""

from __future__ import annotations

import dataclasses
import gc
import importlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tomllib
import types
from pathlib import Path

import jax
import numpy as np
import pytest
from test_training import ToyEnv, toy_config

from jaxloco import checkpoint, cli, training
from jaxloco import config as config_lib
from jaxloco.scripts import evaluate as evaluate_script
from jaxloco.scripts import train as train_script

ROOT = Path(__file__).resolve().parents[1]


def _example(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", ROOT / "examples" /
                                                  f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TRAIN = train_script  # what jaxloco-train and examples/train.py run
EVALUATE = evaluate_script


@pytest.mark.parametrize("name", ["train", "evaluate", "play"])
def test_each_example_runs_its_console_script(name):
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    module, function = scripts[f"jaxloco-{name}"].split(":")
    main = getattr(importlib.import_module(module), function)
    assert callable(main)
    assert _example(name).main is main


def _one_error_line(capsys) -> str:
    err = [ln for ln in capsys.readouterr().err.splitlines()
           if ln.strip() and "absl" not in ln]
    assert len(err) == 1, err
    assert "Traceback" not in err[0]
    return err[0]


def _metric_iterations(run: Path) -> list[int]:
    return [json.loads(ln)["iteration"] for ln in (run / "metrics.jsonl").read_text().splitlines()]


def _truncate_data(run: Path, step: int, item: str = "train_state") -> None:
    for f in (run / "checkpoints" / str(step) / item).rglob("*"):
        if f.is_file() and f.parent.name == "d":
            f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])


# --------------------------------------------------------------------------------------------
# Bad values: one line naming the field, what it got and what it wanted (review: CLI)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "override, match",
    [
        ("stage2_iteration=1.5", r"stage2-iteration.*INT.*'1\.5'"),  # was accepted
        ("stage2_iteration=abc", r"stage2-iteration.*INT.*'abc'"),  # was a TypeError traceback
        ("env.randomization.friction=abc", r"friction.*FLOAT FLOAT.*'abc'"),
        ("env.randomization.friction=0.7", r"friction.*FLOAT FLOAT.*'0\.7'"),
        ("network.policy_hidden=abc", r"policy-hidden.*'abc'"),
        ("ppo.num_minibatches=0", r"ppo\.num_minibatches' must be an int > 0; got 0"),
        ("env.noise.height=0.2", r"env\.noise is None; set it as a whole first"),  # cpu: None
    ],
)
def test_bad_override_values_are_refused_at_parse_time(override, match):
    with pytest.raises(config_lib.ConfigError, match=match) as e:
        cli.apply_overrides(config_lib.PRESETS["cpu"], [override])
    assert "\n" not in str(e.value)


def test_a_section_named_by_its_class_is_that_class_not_a_string():
    # was: env.noise=NoiseConfig stored the string 'NoiseConfig'
    from jaxloco.env import NoiseConfig

    cfg = cli.apply_overrides(config_lib.PRESETS["cpu"],
                                   ["env.noise=NoiseConfig", "env.noise.height=0.2"])
    assert cfg.env.noise == NoiseConfig(height=0.2)
    heading = cli.apply_overrides(cfg, ["env.commands.heading=(-3.1416, 3.1416)"])
    assert heading.env.commands.heading == (-3.1416, 3.1416)


@pytest.mark.slow
def test_a_negative_learning_rate_is_refused_before_anything_is_written(tmp_path):
    cfg = dataclasses.replace(toy_config(), ppo=dataclasses.replace(toy_config().ppo,
                                                                    learning_rate=-1.0))
    with pytest.raises(config_lib.ConfigError, match="learning_rate' must be > 0; got -1"):
        training.train(cfg, tmp_path / "run", progress=False, env=ToyEnv())
    assert not (tmp_path / "run").exists()


@pytest.mark.slow
def test_train_cli_bad_value_is_one_line_and_exit_2_in_a_real_process(tmp_path):
    # The end-to-end exit path: no traceback, status 2, nothing created.
    env = dict(os.environ, PYTHONPATH=str(ROOT), JAX_PLATFORMS="cpu")
    out = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "train.py"), "--run-dir", str(tmp_path / "r"),
         "--set", "stage2_iteration=abc"],
        capture_output=True, text=True, env=env, timeout=300)
    assert out.returncode == 2, out.stderr[-2000:]
    lines = [ln for ln in out.stderr.splitlines() if ln.strip() and "absl" not in ln]
    assert len(lines) == 1 and "stage2_iteration=abc" in lines[0], out.stderr
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("argv", [["--set", "ppo.learning_rate=-1"],
                                  ["--set", "ppo.num_minibatches=0"],
                                  ["--bogus", "3"]])
def test_train_cli_refuses_bad_values_with_one_line(argv, tmp_path, capsys):
    rc = TRAIN.main(["--run-dir", str(tmp_path / "r"), "--num-envs", "8", *argv])
    assert rc == 2
    assert _one_error_line(capsys).startswith("error: ")
    assert not (tmp_path / "r").exists()


# --------------------------------------------------------------------------------------------
# Missing or broken files: one line naming the file, exit 2 (review: CLI and faults)
# --------------------------------------------------------------------------------------------


def test_resume_of_a_missing_or_empty_dir_names_it(tmp_path, capsys):
    assert TRAIN.main(["--resume", "--run-dir", str(tmp_path / "nope")]) == 2
    assert "nope: does not exist" in _one_error_line(capsys)
    (tmp_path / "empty").mkdir()
    assert TRAIN.main(["--resume", "--run-dir", str(tmp_path / "empty")]) == 2
    assert "empty: no config.json" in _one_error_line(capsys)


@pytest.mark.slow
def test_resume_with_config_json_missing_invalid_or_a_file_as_run_dir(run, tmp_path, capsys):
    (run / "config.json").write_text("{bad json")
    assert TRAIN.main(["--resume", "--run-dir", str(run)]) == 2
    assert "config.json: not a valid config file" in _one_error_line(capsys)
    (run / "config.json").unlink()
    assert TRAIN.main(["--resume", "--run-dir", str(run)]) == 2
    assert "no config.json" in _one_error_line(capsys)
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    assert TRAIN.main(["--resume", "--run-dir", str(a_file)]) == 2
    assert f"{a_file}: not a valid config file" in _one_error_line(capsys)


@pytest.mark.slow
def test_a_run_dir_that_is_a_file_or_under_one_is_refused(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    for run_dir, match in ((a_file, "is a file, not a directory"),
                           (a_file / "sub", "is under .*a_file, a file")):
        with pytest.raises(config_lib.ConfigError, match=match):
            training.train(toy_config(), run_dir, progress=False, env=ToyEnv())
    assert a_file.read_text() == "x"


def test_evaluate_cli_names_a_missing_run_config_or_csv(tmp_path, capsys):
    assert EVALUATE.main(["--run", str(tmp_path / "nonexistent")]) == 2
    assert "nonexistent: does not exist" in _one_error_line(capsys)
    (tmp_path / "empty").mkdir()
    assert EVALUATE.main(["--run", str(tmp_path / "empty")]) == 2
    assert "empty: no config.json" in _one_error_line(capsys)
    assert EVALUATE.main(["--combine", str(tmp_path / "missing.csv")]) == 2
    assert "missing.csv: no such file" in _one_error_line(capsys)


@pytest.mark.slow
def test_evaluate_terrain_collision_overrides_only_the_collision_of_each_run(run, capsys):
    # law: --terrain-collision replaces the run's terrain_collision and nothing else; an unknown
    # name exits 2 naming the argument
    own = config_lib.load_config(run).env
    [(_, _, kept)] = EVALUATE._check_inputs(EVALUATE.parse_args(["--run", str(run)]))
    assert kept == own
    args = EVALUATE.parse_args(["--run", str(run), "--terrain-collision", "feet+knees"])
    [(_, _, base)] = EVALUATE._check_inputs(args)
    assert base.terrain_collision == "feet+knees" != own.terrain_collision
    assert dataclasses.replace(base, terrain_collision=own.terrain_collision) == own
    with pytest.raises(SystemExit) as exit_:
        EVALUATE.parse_args(["--run", str(run), "--terrain-collision", "knees"])
    assert exit_.value.code == 2
    assert "--terrain-collision" in capsys.readouterr().err


# --------------------------------------------------------------------------------------------
# A refused run writes nothing; overrides on resume are applied or refused (review: faults, nan)
# --------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_a_refused_run_leaves_the_old_config_alone(run):
    before = (run / "config.json").read_text()
    other = toy_config(iterations=4, checkpoint_every=2, seed=5)
    with pytest.raises(config_lib.ConfigError, match="already has checkpoints"):
        training.train(other, run, progress=False, env=ToyEnv())
    assert (run / "config.json").read_text() == before


@pytest.mark.slow
def test_a_new_learning_rate_on_resume_is_used(run):
    # was: the checkpoint's learning rate was kept while config.json recorded the new one
    cfg = toy_config(iterations=5, checkpoint_every=2)
    new = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, schedule="fixed",
                                                           learning_rate=1e-4))
    result = training.train(new, run, resume=True, progress=False, env=ToyEnv())
    assert [h["ppo/learning_rate"] for h in result.history] == [pytest.approx(1e-4)]
    assert config_lib.load_config(run).ppo.learning_rate == 1e-4


@pytest.mark.slow
def test_a_change_that_cannot_apply_on_resume_is_refused_and_not_recorded(run):
    before = (run / "config.json").read_text()
    for cfg, match in (
        (toy_config(iterations=6, num_envs=16), "holds a carry .*layout.*num_envs"),
        (toy_config(iterations=6, random_episode_start=False), "random_episode_start"),
        (dataclasses.replace(toy_config(iterations=6), network=dataclasses.replace(
            toy_config().network, policy_hidden=(32,))), "a carry of 56 arrays.*different"),
    ):
        with pytest.raises((config_lib.ConfigError, checkpoint.CheckpointError), match=match):
            training.train(cfg, run, resume=True, progress=False, env=ToyEnv())
    assert (run / "config.json").read_text() == before
    # a policy-only checkpoint holds no robots: there num_envs does apply (see the last test)


# --------------------------------------------------------------------------------------------
# Damaged files during a long run (review: faults)
# --------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_resume_skips_a_truncated_newest_checkpoint(run, capsys):
    _truncate_data(run, 4)
    result = training.train(toy_config(iterations=5, checkpoint_every=2), run, resume=True,
                            progress=False, env=ToyEnv())
    gc.collect()  # the failed read's other coroutines report (or not) when collected
    out = capsys.readouterr()
    assert "Event loop is closed" not in out.err
    assert "Exception ignored" not in out.err and "reading array index" not in out.err
    skipped = [ln for ln in out.out.splitlines() if ln.startswith("skipped checkpoint 4")]
    assert len(skipped) == 1 and "cannot be read" in skipped[0], out.out
    assert result.iterations == 5 and len(result.history) == 3  # resumed from 2
    assert _metric_iterations(run) == [0, 1, 2, 3, 4]
    assert (run / "checkpoints_skipped" / "4").is_dir()  # kept, out of the way
    assert checkpoint.checkpoint_steps(run) == [2, 4, 5]  # 4 written again


def test_a_failed_reads_late_reports_are_dropped_and_others_kept():
    # the unraisable reports a truncated checkpoint's other reads leave behind (review: 300-2000
    # lines of them on resume) are dropped; any other unraisable still reaches the old hook
    report = lambda exc, obj: types.SimpleNamespace(exc_value=exc, object=obj)
    late = [report(RuntimeError("Event loop is closed"), None),
            report(Exception("Encountered error while reading array index (0,): ..."), None),
            report(ValueError("x"), "<coroutine object _read_array_index_and_device_put>")]
    for r in late:
        assert checkpoint._is_failed_read_report(r)
    assert not checkpoint._is_failed_read_report(report(RuntimeError("real"), "<object f>"))


@pytest.mark.slow
def test_evaluation_loading_skips_a_damaged_checkpoint_unless_asked_for_it(run, capsys):
    shutil.rmtree(run / "checkpoints" / "4" / "train_state")  # partly deleted
    state, step = checkpoint.restore_train_state(run)  # no environment, no obs_example
    assert step == 2 and int(state.step) == 2  # one update per iteration
    err = [ln for ln in capsys.readouterr().err.splitlines() if "absl" not in ln]
    assert len(err) == 1 and err[0].startswith("skipped checkpoint 4") and "train_state" in err[0]
    with pytest.raises(checkpoint.CheckpointError, match="checkpoint 4 .*cannot be read"):
        checkpoint.restore_train_state(run, step=4)


@pytest.mark.slow
def test_resume_from_a_given_step(run, capsys):
    result = training.train(toy_config(iterations=3, checkpoint_every=2), run, resume_from=2,
                            progress=False, env=ToyEnv())
    assert result.iterations == 3 and len(result.history) == 1
    assert _metric_iterations(run) == [0, 1, 2]
    assert "moved checkpoint 4" in capsys.readouterr().out
    with pytest.raises(checkpoint.CheckpointError, match="no checkpoint 7"):
        training.train(toy_config(iterations=9), run, resume_from=7, progress=False,
                       env=ToyEnv())


@pytest.mark.slow
def test_resume_truncates_a_partial_last_metrics_line(run, capsys):
    with (run / "metrics.jsonl").open("a") as f:
        f.write('{"iteration": 4, "env_st')  # a full disk or a power cut mid-write
    result = training.train(toy_config(iterations=5, checkpoint_every=2), run, resume=True,
                            progress=False, env=ToyEnv())
    assert result.iterations == 5
    assert "dropped 1 incomplete or invalid line" in capsys.readouterr().out
    assert _metric_iterations(run) == [0, 1, 2, 3, 4]


@pytest.fixture
def policy(base_run, tmp_path):
    """``(policy_dir, train_state, step, obs)``: base_run's newest state saved as a policy."""
    state, step = checkpoint.restore_train_state(base_run)
    policy_dir = tmp_path / "policy"
    obs = ToyEnv().reset(jax.random.PRNGKey(0)).obs
    checkpoint.save_policy(policy_dir, state, step, obs_example=obs)
    shutil.copy(base_run / "config.json", policy_dir / "config.json")
    return policy_dir, state, step, obs


def _assert_same_params(a, b) -> None:
    for x, y in zip(jax.tree.leaves(a.params), jax.tree.leaves(b.params), strict=True):
        np.testing.assert_array_equal(x, y)


@pytest.mark.slow
def test_a_policy_only_checkpoint_resumes_and_loads_without_an_environment(policy):
    policy, state, _, _ = policy
    loaded, got = checkpoint.restore_train_state(policy)  # from the recorded observation spec
    assert got == 4
    _assert_same_params(loaded, state)
    result = training.train(toy_config(iterations=5, checkpoint_every=5), policy, resume=True,
                            progress=False, env=ToyEnv())
    assert result.iterations == 5 and int(result.carry.train_state.step) == int(state.step) + 1


@pytest.mark.slow
def test_save_policy_refuses_an_occupied_directory_and_overwrite_replaces_it(policy, tmp_path):
    # Law: a policy directory holds exactly the policy last saved into it, never an older one
    # beside a newer config (orbax alone skips a step that exists, and one older than the last).
    policy, state, step, obs = policy
    with pytest.raises(FileExistsError, match=r"run_dir=.*policy.*step\(s\) \[4\].*overwrite"):
        checkpoint.save_policy(policy, state, step, obs_example=obs)
    changed = state._replace(params=jax.tree.map(lambda a: a + 1.0, state.params))
    for new_step in (step, 2):  # the same step, then an older one
        checkpoint.save_policy(policy, changed, new_step, obs_example=obs, overwrite=True)
        assert checkpoint.checkpoint_steps(policy) == [new_step]
        loaded, got = checkpoint.restore_train_state(policy)
        assert got == new_step
        _assert_same_params(loaded, changed)
    assert sorted(p.name for p in policy.iterdir()) == ["checkpoints", "config.json"]
    with pytest.raises(ValueError, match="step must be >= 0, got -1"):
        checkpoint.save_policy(tmp_path / "other", state, -1)


@pytest.mark.slow
def test_a_checkpoint_of_renamed_parameters_is_refused_naming_the_first(policy, tmp_path,
                                                                       monkeypatch):
    # Arrays are stored by position: a network whose layers were renamed but keep their shapes
    # would load silently into the wrong layers. The recorded names tell it apart.
    policy_dir, state, step, obs = policy
    names = checkpoint.parameter_names(state)
    assert names and all(" (" in n for n in names)
    renamed = [n.replace("/", "/old_", 1) for n in names]
    with monkeypatch.context() as m:
        m.setattr(checkpoint, "parameter_names", lambda _: renamed)
        checkpoint.save_policy(tmp_path / "renamed", state, step, obs_example=obs)
    shutil.copy(policy_dir / "config.json", tmp_path / "renamed" / "config.json")
    with pytest.raises(checkpoint.CheckpointError,
                       match=r"first difference: the checkpoint has .*old_.*, the network"):
        checkpoint.restore_train_state(tmp_path / "renamed")


# --------------------------------------------------------------------------------------------
# The documented commands still parse (README.md, RESULTS.md, bench/*.sh)
# --------------------------------------------------------------------------------------------


def _documented_train_commands() -> list[list[str]]:
    import re
    import shlex

    commands = []
    for doc in ("README.md", "RESULTS.md"):  # the fenced code blocks
        blocks = (ROOT / doc).read_text().split("```")[1::2]
        for line in "\n".join(blocks).replace("\\\n", " ").splitlines():
            if "examples/train.py" in line:
                cmd = line.split("examples/train.py", 1)[1].split("#")[0]
                commands.append(shlex.split(cmd))
    # bench/*.sh, with their shell variables filled in (bench/gpu.sh: the arguments it builds for
    # a new run, no extra --set words, the MLP encoder)
    for sh in sorted((ROOT / "bench").glob("*.sh")):
        text = sh.read_text().replace("\\\n", " ")
        text = text.replace('"${args[@]}"', "--preset paper --iterations 60")
        text = text.replace('"$@"', "").replace('"$enc"', "mlp")
        text = re.sub(r'"\$\{\w+\[@\]\}"', "", text)  # other word lists (gpu.sh curve's sets)
        text = re.sub(r'\$\{\w+:-\}', "", text)  # an empty default: no words
        text = re.sub(r'\$\(\([^)]*\)\)|"?\$\{?\w+(:-\d+)?\}?"?', "60", text)
        for line in text.splitlines():
            if "examples/train.py" in line and not line.lstrip().startswith("#"):
                cmd = re.split(r"2>&1|\s>\s", line.split("examples/train.py", 1)[1])[0]
                commands.append(shlex.split(cmd))
    return commands


def test_every_documented_train_command_parses():
    commands = _documented_train_commands()
    assert len(commands) >= 5, commands
    commands.append(["--set", "env.commands.heading=(-3.1416, 3.1416)",
                     "--set", "network.attention_impl=flax"])
    for argv in commands:
        args, fields = TRAIN.parse_args(argv)
        if args.resume is not None:  # needs a run on disk: check the flags against the preset
            args.resume = None
        cfg = TRAIN.build_config(args, fields)
        assert isinstance(cfg, config_lib.TrainConfig), argv
