"""The README's API tour runs as written and says what it prints."""

import pathlib
import re

import numpy as np
import pytest

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"


def test_readme_api_tour_runs_and_its_comments_hold():
    text = README.read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert blocks, "README.md has no python block"
    scope: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), scope)  # noqa: S102
    # the values the tour's comments state
    assert abs(float(scope["margin"]) - 0.13) < 1e-6
    np.testing.assert_allclose(scope["B_cmd"], [0.0, -1.0, 0.0], atol=1e-6)
    assert scope["B_feet"].shape == (4, 3)
    assert scope["fmap"].shape == (17, 11, 4)


@pytest.mark.slow
def test_readme_committed_policy_block_runs(monkeypatch, capsys):
    """The second python block (a committed policy through the library) runs from the repository
    root as written and prints the paper's tables for the rows it evaluated."""
    text = README.read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, flags=re.S)
    assert len(blocks) >= 2, "README.md lost its committed-policy block"
    monkeypatch.chdir(README.parent)
    scope: dict = {}
    exec(compile(blocks[1], "README.md", "exec"), scope)  # noqa: S102
    rows = scope["rows"]
    assert [(r["terrain"], r["level"]) for r in rows] == [("smooth", 0)]
    assert all(0.0 <= r["success"] <= 1.0 and np.isfinite(r["power"]) for r in rows)
    assert "Success rate" in capsys.readouterr().out
