"""Packaging: the core install is jax-only, and the extras cover every import.

The imports are read from the source (every ``import`` statement, function-level ones included),
so a new third-party import fails here until ``pyproject.toml`` declares it.
"""

from __future__ import annotations

import ast
import pathlib
import re
import sys
import tomllib

import pytest

import jaxloco

ROOT = pathlib.Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]

# jaxloco's modules that promise jax alone (README, ``jaxloco/__init__``): the primitives and the
# configs (paths relative to ``jaxloco/``).
JAX_ONLY = ("stability", "commands", "kinematics", "footmap", "frames", "terrain", "curriculum",
            "distributions", "normalization", "observation", "rewards", "randomization",
            "_validate", "_quiet_mjx", "_moved", "_logs", "_extras", "__init__", "config/__init__",
            "config/_codec", "config/_env", "config/_learning", "config/_robot", "config/_train")

# Import name -> the distribution that must be declared for it. ``jupyter_client`` comes with
# nbclient (the notebook test drives nbclient's kernel); everything else is declared directly.
DISTRIBUTION = {
    "jax": "jax",
    "numpy": "numpy",
    "flax": "flax",
    "optax": "optax",
    "mujoco": "mujoco",
    "mujoco.mjx": "mujoco-mjx",
    "orbax": "orbax-checkpoint",
    "tensorboardX": "tensorboardx",
    "tqdm": "tqdm",
    "matplotlib": "matplotlib",
    "PIL": "pillow",
    "tyro": "tyro",
    "chex": "chex",
    "pytest": "pytest",
    "hypothesis": "hypothesis",
    "scipy": "scipy",
    "nbclient": "nbclient",
    "nbformat": "nbformat",
    "jupyter_client": "nbclient",
    "jax2onnx": "jax2onnx",
    "onnxruntime": "onnxruntime",
    "imageio": "imageio",
    "brax": "brax",
    "mujoco_playground": "playground",
    "wandb": "wandb",
    "viser": "viser",
    "websockets": "websockets",
}

# Files whose imports need the ``deploy`` extra (ONNX export and playback) beyond ``train``
# (paths relative to the repository; a directory covers everything under it).
DEPLOY_FILES = ("jaxloco/export.py", "jaxloco/play", "jaxloco/policy.py",
                "tests/test_deploy.py")
# ... and those that need the ``interop`` extra (MuJoCo Playground, brax)
INTEROP_FILES = ("jaxloco/interop", "examples/playground_cop.py", "tests/test_interop.py")
# Files whose imports need the ``wandb`` extra (TrainConfig.loggers "wandb") beyond ``train``
WANDB_FILES = ("jaxloco/training/_wandb.py",)
# ... and those that need the ``viewer`` extra (the browser viewer: viser) beyond ``deploy``
VIEWER_FILES = ("jaxloco/play/_web.py",)


# the suite's own modules (a test may import a sibling's helpers, e.g. its toy environment)
_LOCAL_TEST_MODULES = {p.stem for p in (ROOT / "tests").glob("*.py")}


def _name(requirement: str) -> str:
    return re.match(r"[A-Za-z0-9_.-]+", requirement).group(0).lower()


def _closure(extras: set[str]) -> set[str]:
    """Distribution names the core plus ``extras`` install (following ``jaxloco[...]``)."""
    names = {_name(r) for r in PYPROJECT["dependencies"]}
    todo, seen = list(extras), set()
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        seen.add(extra)
        for req in PYPROJECT["optional-dependencies"][extra]:
            if _name(req) == "jaxloco":
                todo += re.search(r"\[(.*)\]", req).group(1).split(",")
            else:
                names.add(_name(req))
    return names


def _nodes(tree: ast.AST, module_level: bool):
    """Every node, or (``module_level``) those outside function bodies: lazy imports inside a
    function (``terrain``'s MuJoCo export) are not paid for by ``import``."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        if not (module_level and isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)):
            todo.extend(ast.iter_child_nodes(node))


def _needed(path: pathlib.Path, module_level: bool = False) -> set[str]:
    """Distributions the third-party imports of one file need."""
    out = set()
    for node in _nodes(ast.parse(path.read_text()), module_level):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        else:
            continue
        for name in names:
            top = name.split(".")[0]
            if top in sys.stdlib_module_names or top in ("jaxloco", "__future__") \
                    or top in _LOCAL_TEST_MODULES:
                continue
            if name in DISTRIBUTION:
                out.add(DISTRIBUTION[name])
            elif top in DISTRIBUTION:
                out.add(DISTRIBUTION[top])
            else:
                raise AssertionError(f"{path.relative_to(ROOT)} imports {name!r}: add it to "
                                     "DISTRIBUTION and declare it in pyproject.toml")
    return out


def _makefile_extras() -> set[str]:
    line = next(ln for ln in (ROOT / "Makefile").read_text().splitlines() if "pip install" in ln
                and "-e" in ln)
    return set(re.search(r"\.\[([\w,]+)\]", line).group(1).split(","))


def test_the_core_install_is_jax_and_numpy():
    assert {_name(r) for r in PYPROJECT["dependencies"]} == {"jax", "numpy"}


@pytest.mark.parametrize("module", JAX_ONLY)
def test_the_jax_only_modules_import_only_the_core(module):
    assert _needed(ROOT / "jaxloco" / f"{module}.py", module_level=True) <= _closure(set())


def _sources(*folders: str) -> list[pathlib.Path]:
    """Every ``.py`` file under the repository's ``folders``, subpackages included."""
    return [f for d in folders for f in sorted((ROOT / d).rglob("*.py"))]


def _under(path: pathlib.Path, places: tuple[str, ...]) -> bool:
    rel = path.relative_to(ROOT).as_posix()
    return any(rel == d or rel.startswith(d + "/") for d in places)


def _needs_deploy(path: pathlib.Path) -> bool:
    return _under(path, DEPLOY_FILES)


def test_the_train_extra_covers_the_package_and_the_examples():
    files = _sources("jaxloco", "examples")
    assert ROOT / "jaxloco" / "config" / "_env.py" in files  # subpackages are read too
    core = [f for f in files if not _under(f, INTEROP_FILES + WANDB_FILES + VIEWER_FILES)]
    for extras, chosen in (({"train"}, [f for f in core if not _needs_deploy(f)]),
                           ({"deploy"}, core),
                           ({"viewer"}, [f for f in files if _under(f, VIEWER_FILES)]),
                           ({"interop"}, [f for f in files if _under(f, INTEROP_FILES)]),
                           ({"wandb"}, [f for f in files if _under(f, WANDB_FILES)])):
        have = _closure(extras)
        missing = {f.relative_to(ROOT).as_posix(): sorted(_needed(f) - have) for f in chosen
               if _needed(f) - have}
        assert not missing, (extras, missing)


def test_the_makefile_installs_what_the_suite_imports():
    files = _sources("jaxloco", "examples", "tests")
    have = _closure(_makefile_extras())
    missing = {f.name: sorted(_needed(f) - have) for f in files if _needed(f) - have}
    assert not missing, missing
    assert {"flax", "optax", "mujoco", "mujoco-mjx", "chex"} <= have


def test_the_closure_follows_self_references():
    # the helper itself: without following "jaxloco[env,learn]" train would lack mujoco
    assert "mujoco-mjx" in _closure({"train"}) and "mujoco" not in _closure(set())


def test_the_extras_named_in_error_messages_are_pyprojects():
    """``jaxloco._extras`` (what a missing import's one line names) holds, for each extra, what
    ``pyproject.toml`` installs with it, and every optional package's distribution."""
    from jaxloco import _extras

    core = _closure(set())
    for extra, names in _extras.EXTRAS.items():
        assert {DISTRIBUTION[n] for n in names} == _closure({extra}) - core, extra
        assert {_extras.PACKAGES[n].lower() for n in names} == _closure({extra}) - core, extra
    optional = {name for name, dist in DISTRIBUTION.items() if dist in _closure(
        set(_extras.EXTRAS)) - core and name != "jupyter_client"}
    assert optional == set(_extras.PACKAGES)


# --------------------------------------------------------------------------------------------
# What the documents say about installing holds
# --------------------------------------------------------------------------------------------

README = (ROOT / "README.md").read_text()


def _jax_only_list(text: str) -> set[str]:
    """The module names of a document's sentence "... the jax-only modules: a, b and c."."""
    found = re.search(r"jax-only modules:(.*?)[.;]\s", text, flags=re.S)
    assert found, "no 'jax-only modules:' sentence"
    return set(re.findall(r"[a-z_]+", found.group(1))) - {"and"}


def test_readme_init_and_pyproject_list_the_same_jax_only_modules():
    public = {m.split("/")[0] for m in JAX_ONLY if not m.startswith("_")}
    for where, text in (("README.md", README), ("jaxloco/__init__.py", jaxloco.__doc__),
                        ("pyproject.toml", (ROOT / "pyproject.toml").read_text())):
        assert _jax_only_list(text) == public, where


def test_readmes_install_line_is_the_makefiles():
    line = next(ln for ln in README.splitlines() if ln.startswith("Without `make`"))
    extras = set(re.search(r"\.\[([\w,]+)\]", line).group(1).split(","))
    assert extras == _makefile_extras()


def test_readme_states_pyprojects_python_and_cuda():
    assert f'`requires-python = "{PYPROJECT["requires-python"]}"`' in README
    cuda = re.match(r"jax\[\w+\]", PYPROJECT["optional-dependencies"]["cuda"][0]).group(0)
    assert f"It installs `{cuda}`" in README
