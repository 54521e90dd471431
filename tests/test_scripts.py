"""The console scripts: each ``[project.scripts]`` entry is the ``main`` of its example, an
install without the script's extra gets one line naming it (not a traceback), ``import
jaxloco.env`` without MuJoCo says which extra brings it, and ``jaxloco-export`` writes a policy
directory the loaders read.

The core install (``pip install .``: jax and numpy) is played in a fresh interpreter whose
import system refuses the optional packages (a ``sys.meta_path`` finder that raises
``ModuleNotFoundError`` for them, as a missing package does).
"""

from __future__ import annotations

import importlib
import importlib.util
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from jaxloco import _extras, checkpoint
from jaxloco import scripts as scripts_lib
from jaxloco.policy import load_policy

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
EXAMPLE = {"train": "train", "evaluate": "evaluate", "play": "play", "export": "export_policy"}
OPTIONAL = sorted(_extras.PACKAGES)  # every package an extra brings

# A fresh interpreter without the packages named in BLOCKED (JSON), as the core install is.
BLOCKER = """\
import json, sys
BLOCKED = set(json.loads({blocked!r}))
class Missing:
    def find_spec(self, name, path=None, target=None):
        if name in BLOCKED or name.split(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
        return None
sys.meta_path.insert(0, Missing())
"""


def _without(blocked, code: str, *args: str) -> subprocess.CompletedProcess:
    source = BLOCKER.format(blocked=json.dumps(sorted(blocked))) + code
    return subprocess.run([sys.executable, "-c", source, *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=300,
                          env={"PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu",
                               "PATH": "/usr/bin:/bin"})


def _example(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}",
                                                  ROOT / "examples" / f"{EXAMPLE[name]}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("name", sorted(EXAMPLE))
def test_each_console_script_is_its_examples_main(name):
    module, function = PYPROJECT["scripts"][f"jaxloco-{name}"].split(":")
    main = getattr(importlib.import_module(module), function)
    assert main is getattr(scripts_lib, f"{name}_main")
    assert _example(name).main is main
    assert scripts_lib.EXTRA[name] in PYPROJECT["optional-dependencies"]


def test_the_scripts_are_the_ones_registered():
    assert set(PYPROJECT["scripts"]) == {f"jaxloco-{name}" for name in scripts_lib.EXTRA}


@pytest.mark.parametrize("name", sorted(EXAMPLE))
def test_a_script_without_its_extra_says_which_to_install(name, tmp_path):
    # export's --help needs nothing beyond the core; an export does
    args = ["policies/paper-mlp", str(tmp_path / "out")] if name == "export" else ["--help"]
    code = (f"sys.argv = ['jaxloco-{name}', *{args!r}]\n"
            f"from jaxloco.scripts import {name}_main\n"
            f"sys.exit({name}_main())\n")
    out = _without(OPTIONAL, code)
    err = [line for line in out.stderr.splitlines() if line.strip()]
    assert out.returncode == 2, out.stderr
    assert len(err) == 1 and "Traceback" not in out.stderr, out.stderr
    extra = scripts_lib.EXTRA[name]
    assert err[0].startswith(f"error: jaxloco-{name} needs "), err[0]
    assert f"pip install 'jaxloco[{extra}]'" in err[0], err[0]
    assert out.stdout == ""  # nothing before the refusal (no half-printed --help)


@pytest.mark.parametrize(("blocked", "package"), [
    ("mujoco", "mujoco"), ("flax", "flax"), ("mujoco.mjx", "mujoco-mjx")])
def test_importing_the_environment_without_mujoco_names_the_extra(blocked, package):
    out = _without({blocked}, "import jaxloco.env\n")
    assert out.returncode == 1
    last = out.stderr.strip().splitlines()[-1]
    assert last == (f"ModuleNotFoundError: jaxloco.env needs {package} (not installed): "
                    "pip install 'jaxloco[env]' (in a checkout: pip install -e '.[env]')"), last


def test_the_core_primitives_still_import_without_the_extras():
    out = _without(OPTIONAL, "import jaxloco.stability, jaxloco.terrain, jaxloco.config, "
                             "jaxloco.scripts, jaxloco._extras\nprint('ok')\n")
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


def test_a_missing_package_outside_the_extras_is_not_hidden():
    with pytest.raises(ModuleNotFoundError, match="no_such_package"):
        with _extras.required_by("jaxloco.x"):
            importlib.import_module("no_such_package")
    assert _extras.extra_for("tyro") == "train"
    assert _extras.extra_for("onnxruntime", "train") == "deploy"  # train does not bring it
    assert _extras.extra_for("flax.linen", "train") == "train"
    assert _extras.extra_for("mujoco.mjx") == "env"


def test_export_writes_a_policy_directory_that_loads(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    out = tmp_path / "paper-mlp"
    assert scripts_lib.export_main(["policies/paper-mlp", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"exported policies/paper-mlp step 111 -> {out}"
    assert {"config.json", "metrics.jsonl", "checkpoints"} <= {p.name for p in out.iterdir()}
    assert checkpoint.checkpoint_steps(out) == [111]
    policy = load_policy(out)
    assert policy.step == 111 and policy.config.network.encoder == "mlp"


@pytest.mark.parametrize("argv", [["no/such/run", "out"], ["policies/paper-mlp", "out",
                                                           "--no-checkpoint"]])
def test_export_refusals_are_one_error_line(argv, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    argv = [argv[0], str(tmp_path / argv[1]), *argv[2:]]
    assert scripts_lib.export_main(argv) == 2
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert not (tmp_path / "out").exists()
