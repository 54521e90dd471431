"""The fast tier (``make test-fast``: ``pytest -m "not slow"``) stays fast and keeps the laws.

The fast tier is the suite less the tests marked ``slow`` (``tests/conftest.py`` says what slow
means). Nothing else fails when a new test that builds an MJX environment forgets its mark, or when
a mark spreads over the pure-function tests, so this file collects the fast tier as the Makefile
selects it (in a subprocess) and checks both ends: no test in it requests a fixture that builds an
MJX environment, a trained or exported policy's world or a notebook kernel; and every test of the
primitives' property files is in it.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# (test module, fixture): fixtures whose setup compiles an MJX environment (or plays a policy in
# one, or starts a notebook kernel). A fast test requests none of them.
HEAVY_FIXTURES = {
    ("tests/test_env.py", "env"),  # LocomotionEnv, reset and step compiled for 8 robots
    ("tests/test_env.py", "fns"),
    ("tests/test_env.py", "start"),
    ("tests/test_env_config.py", "changed"),  # an environment built from a changed RobotConfig
    ("tests/test_evaluation.py", "dummy_rows"),  # the protocol's rollout on the real environment
    ("tests/test_interop.py", "go1"),  # Playground's Go1, reset and 30 steps compiled
    ("tests/test_deploy.py", "flat_export"),  # a committed policy exported to ONNX
    ("tests/test_web_viewer.py", "flat"),  # a committed policy and its world in C MuJoCo
    ("tests/test_notebooks.py", "kernel_specs"),  # a Jupyter kernel for the notebook runs
    ("tests/test_run_faults.py", "base_run"),  # a toy training run (conftest.py)
    ("tests/test_run_guards.py", "base_run"),
}

# The property tests of the pure primitives (frames, kinematics, foot map, stability, commands,
# curriculum, randomization, reward terms, terrain generators and sampling): all of each file is
# fast, and stays in the fast tier.
PURE_FILES = [
    "tests/test_frames.py",
    "tests/test_kinematics.py",
    "tests/test_footmap.py",
    "tests/test_stability.py",
    "tests/test_commands.py",
    "tests/test_curriculum.py",
    "tests/test_randomization.py",
    "tests/test_rewards.py",
    "tests/test_terrain.py",
]

# Run in a fresh interpreter: collect what `make test-fast` collects, and write each test's node
# id and fixtures, kept and deselected, to the JSON file named by argv[1].
_COLLECT = """
import json, sys
import pytest

class Record:
    kept, left = [], []

    def pytest_deselected(self, items):
        self.left += [[i.nodeid, sorted(getattr(i, "fixturenames", ()))] for i in items]

    def pytest_collection_finish(self, session):
        self.kept = [[i.nodeid, sorted(getattr(i, "fixturenames", ()))] for i in session.items]

record = Record()
code = pytest.main(["--collect-only", "-q", "-p", "no:cacheprovider", "-m", "not slow"],
                   plugins=[record])
with open(sys.argv[1], "w") as f:
    json.dump({"code": int(code), "kept": record.kept, "left": record.left}, f)
"""


@pytest.fixture(scope="module")
def tier(tmp_path_factory) -> dict[str, dict[str, set[str]]]:
    """``{"kept": {node id: fixtures}, "left": {...}}``: the fast tier and the slow tests."""
    out = tmp_path_factory.mktemp("tier") / "tier.json"
    run = subprocess.run([sys.executable, "-c", _COLLECT, str(out)], cwd=ROOT, timeout=600,
                         capture_output=True, text=True, env={**os.environ, "JAX_PLATFORMS": "cpu"})
    assert run.returncode == 0 and out.exists(), run.stdout[-3000:] + run.stderr[-3000:]
    data = json.loads(out.read_text())
    assert data["code"] == 0, run.stdout[-3000:]
    return {k: {nodeid: set(fixtures) for nodeid, fixtures in data[k]} for k in ("kept", "left")}


def _module(nodeid: str) -> str:
    return nodeid.split("::", 1)[0]


def _recipe(target: str) -> list[str]:
    """The command lines of the Makefile's ``target``."""
    lines = (ROOT / "Makefile").read_text().splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith(f"{target}:"))
    body = []
    for ln in lines[start + 1:]:
        if not ln.startswith("\t"):
            break
        body.append(ln.strip())
    return body


def test_make_test_fast_deselects_the_slow_marker_and_make_test_runs_everything():
    markers = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"][
        "ini_options"]["markers"]
    assert any(re.match(r"slow: \S", m) for m in markers), markers
    fast = [ln for ln in _recipe("test-fast") if "pytest" in ln]
    assert len(fast) == 1 and "-m \"not slow\"" in fast[0], fast
    full = [ln for ln in _recipe("test") if "pytest" in ln]
    assert len(full) == 1, full
    pytest_args = full[0].split(" pytest ", 1)[1].split()  # `python -m pytest ARGS`
    assert "-m" not in pytest_args and "slow" not in full[0], full
    # the same lint and the same pytest command, less the marker expression
    assert [ln for ln in _recipe("test-fast") if "ruff" in ln] == \
        [ln for ln in _recipe("test") if "ruff" in ln]
    assert fast[0].replace(' -m "not slow"', "") == full[0]


def test_the_fast_tier_and_the_slow_tests_split_the_suite(tier):
    kept, left = tier["kept"], tier["left"]
    assert len(kept) >= 500 and len(left) >= 20, (len(kept), len(left))
    assert not kept.keys() & left.keys()
    assert any(n.startswith("tests/test_fast_tier.py::") for n in kept), "the guard is not fast"


def test_no_fast_test_runs_a_notebook_or_requests_an_mjx_environment_fixture(tier):
    kept, left = tier["kept"], tier["left"]
    heavy = sorted(f"{n} requests {fx}" for n, fixtures in kept.items()
                   for module, fx in HEAVY_FIXTURES if _module(n) == module and fx in fixtures)
    assert not heavy, "mark these tests slow (tests/conftest.py):\n" + "\n".join(heavy)
    assert not [n for n in kept if "test_notebook_runs" in n]
    # each fixture named above still exists and is still requested: a rename cannot empty the check
    unused = sorted(f"{module}::{fx}" for module, fx in HEAVY_FIXTURES
                    if not any(_module(n) == module and fx in fixtures
                               for n, fixtures in left.items()))
    assert not unused, f"no slow test requests {unused}: update HEAVY_FIXTURES"


def test_the_fast_tier_keeps_every_property_test_of_the_primitives(tier):
    kept, left = tier["kept"], tier["left"]
    for path in PURE_FILES:
        mine = [n for n in kept if _module(n) == path]
        marked = sorted(n for n in left if _module(n) == path)
        assert len(mine) >= 2, f"{path}: {len(mine)} tests in the fast tier"
        assert not marked, f"{path} is the primitives' laws, fast by design: {marked}"
    # the docstring examples of the primitives run in the fast tier too
    for module in ("frames", "stability", "footmap", "kinematics", "commands"):
        assert any(n.startswith(f"jaxloco/{module}.py::") for n in kept), module
