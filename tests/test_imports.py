"""Import hygiene: the primitives need only jax, a run's config is read and written with jax and
numpy alone, PPO needs no flax, and ``jaxloco.env`` imports quietly.

Each check runs in a fresh interpreter, since this process has long since imported everything.
"""

from __future__ import annotations

import json
import pathlib
import subprocess
import sys

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

# The modules the README and ``jaxloco/__init__`` promise need jax alone (``distributions`` is
# what lets ``ppo`` need no flax).
JAX_ONLY = (
    "stability",
    "commands",
    "kinematics",
    "footmap",
    "frames",
    "terrain",
    "curriculum",
    "distributions",
    "normalization",
    "observation",
    "rewards",
    "randomization",
)
HEAVY = ("flax", "optax", "mujoco", "orbax", "chex")


def _run(code: str) -> subprocess.CompletedProcess:
    env = {"PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu", "PATH": "/usr/bin:/bin"}
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT, timeout=300
    )


def _loaded_after(*modules: str) -> set[str]:
    """Top-level package names in ``sys.modules`` after importing ``modules`` afresh."""
    code = "\n".join(
        ["import importlib, json, sys"]
        + [f"importlib.import_module({m!r})" for m in modules]
        + ["print(json.dumps(sorted({n.split('.')[0] for n in sys.modules})))"]
    )
    out = _run(code)
    assert out.returncode == 0, out.stderr
    return set(json.loads(out.stdout.splitlines()[-1]))


def test_the_primitives_load_no_flax_optax_or_mujoco():
    loaded = _loaded_after(*(f"jaxloco.{m}" for m in JAX_ONLY))
    assert "jaxloco" in loaded and "jax" in loaded  # the probe itself works
    assert not loaded & set(HEAVY), f"jax-only modules loaded {sorted(loaded & set(HEAVY))}"


def test_a_runs_config_reads_and_writes_with_jax_and_numpy_alone(tmp_path):
    # the committed policy's config.json: every section (env, robot, network, ppo) is read back
    code = (
        "import json, sys\n"
        "from jaxloco.config import load_config, save_config\n"
        "config = load_config('policies/paper-footmap-attention')\n"
        f"save_config(config, {str(tmp_path / 'config.json')!r})\n"
        f"assert load_config({str(tmp_path)!r}) == config\n"
        "print(config.network.encoder, config.env.robot.kp, config.ppo.entropy_coef)\n"
        "print(json.dumps(sorted({n.split('.')[0] for n in sys.modules})))\n"
    )
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[0] == "footmap_attention 40.0 0.005"
    loaded = set(json.loads(out.stdout.splitlines()[-1]))
    assert "numpy" in loaded and "jax" in loaded
    assert not loaded & {*HEAVY, "tyro"}, sorted(loaded & {*HEAVY, "tyro"})


def test_the_policy_type_and_the_deployment_format_load_no_jax():
    # an exported policy is read on a robot-side machine without JAX (jaxloco.play imports these)
    loaded = _loaded_after("jaxloco.policy", "jaxloco.deployment")
    assert "numpy" in loaded  # the probe sees what the policy type does need
    assert not loaded & {"jax", "jaxlib", *HEAVY}, sorted(loaded & {"jax", "jaxlib", *HEAVY})


def test_ppo_loads_no_flax_or_mujoco():
    loaded = _loaded_after("jaxloco.ppo")
    assert "optax" in loaded  # the probe sees what ppo does need
    assert not loaded & {"flax", "mujoco"}, sorted(loaded & {"flax", "mujoco"})


def test_networks_still_exports_the_gaussian_helpers():
    from jaxloco import distributions, networks

    for name in distributions.__all__:
        assert getattr(networks, name) is getattr(distributions, name)
        assert name in networks.__all__


@pytest.mark.parametrize("module", ["jaxloco.env", "jaxloco.training"])
def test_importing_the_environment_prints_nothing(module):
    # and leaves no import hook of jaxloco's behind (absl, which jax's neighbours import, adds
    # one finder of its own)
    out = _run(f"import sys\nbefore = list(sys.meta_path)\nimport {module}\n"
               "added = [type(f).__module__ for f in sys.meta_path if f not in before]\n"
               "assert not [m for m in added if m.startswith('jaxloco')], added\n")
    assert out.returncode == 0, out.stderr
    assert out.stdout == "" and out.stderr == "", (out.stdout, out.stderr)


def test_a_warp_that_is_installed_but_fails_is_still_reported(tmp_path):
    # A real error (warp present but broken) must reach the user; only "not installed" is quiet.
    (tmp_path / "warp").mkdir()
    broken = "raise ImportError('libcuda.so.1: cannot open shared object file')\n"
    (tmp_path / "warp" / "__init__.py").write_text(broken)
    out = _run(f"import sys; sys.path.insert(0, {str(tmp_path)!r}); import jaxloco.env")
    assert out.returncode == 0, out.stderr
    assert "Failed to import warp: libcuda.so.1" in out.stdout, out.stdout


def test_importing_the_package_changes_nothing_in_the_interpreter():
    # no import hook, no submodule, no third-party package: `import jaxloco` only defines names
    code = (
        "import json, sys\n"
        "before = ([repr(f) for f in sys.meta_path], list(sys.path_hooks), set(sys.modules))\n"
        "import jaxloco\n"
        "after = ([repr(f) for f in sys.meta_path], list(sys.path_hooks), set(sys.modules))\n"
        "new = sorted(after[2] - before[2])\n"
        "print(json.dumps([after[0] == before[0], after[1] == before[1], new]))\n"
    )
    out = _run(code)
    assert out.returncode == 0, out.stderr
    same_finders, same_hooks, new_modules = json.loads(out.stdout.splitlines()[-1])
    assert same_finders and same_hooks
    assert new_modules == ["jaxloco"], new_modules


def test_the_filter_keeps_every_other_line():
    from jaxloco import _quiet_mjx

    text = (
        "Failed to import warp: No module named 'warp'\n"
        "something else\n"
        "Failed to import mujoco_warp: No module named 'warp'\n"
        "Failed to import mujoco_warp: No module named 'warp.fem'\n"
    )
    assert _quiet_mjx.filter_output(text) == (
        "something else\nFailed to import mujoco_warp: No module named 'warp.fem'\n"
    )


def test_overrides_work_whatever_the_interpreter_last_showed():
    # The interactive interpreter (and doctest) keeps its last shown value in ``builtins._``; tyro
    # 1.0 hashes every builtin when first imported, so a shown tuple holding a list used to make
    # the first ``apply_overrides`` raise TypeError (a doctest failed when run after another).
    code = (
        "import builtins\n"
        "from jaxloco import cli, config\n"
        "builtins._ = ('shown', [1, 2])\n"
        "new = cli.apply_overrides(config.PRESETS['cpu'], ['seed=3'])\n"
        "print(new.seed)\n"
    )
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines()[-1] == "3"
