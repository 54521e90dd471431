"""The docstring examples run with the suite: pytest collects ``jaxloco/`` with
``--doctest-modules`` (``pyproject.toml``), so every ``>>>`` line of every module is a test.

This file guards that setting, since a missing flag fails nothing else: the examples would
silently stop running (as 24 of them once did).
"""

from __future__ import annotations

import os
import pathlib
import subprocess
import sys
import tomllib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PYTEST = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]


def test_the_suite_collects_every_modules_doctests():
    assert "--doctest-modules" in PYTEST["addopts"].split()
    assert "jaxloco" in PYTEST["testpaths"]
    # floats compare to the precision the example writes, so `0.4` matches `0.39999998`
    assert "NUMBER" in PYTEST["doctest_optionflags"]


@pytest.mark.slow
def test_a_plain_pytest_run_collects_the_examples():
    # what `make test` runs (`pytest -q`, no path) collects the examples of these modules
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "--collect-only", "-q", "-p", "no:cacheprovider"],
        capture_output=True, text=True, cwd=ROOT, timeout=600,
        env={**os.environ, "JAX_PLATFORMS": "cpu"},
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    items = out.stdout.splitlines()
    # (the terrain examples live in its stage modules since the split: the generators' rooms)
    for name in ("stability", "_terrain_generators/_tile", "_terrain_generators/_stones", "robot",
                 "normalization", "ppo", "distributions"):
        assert any(i.startswith(f"jaxloco/{name}.py::") for i in items), name
