"""Test-suite settings: the ``slow`` tier, hypothesis profiles, chosen by ``HYPOTHESIS_PROFILE``,
and the toy run that the run-layer fault tests share.

Two tiers: ``make test`` runs everything (what CI runs); ``make test-fast`` (``pytest -m "not
slow"``, a few minutes on 2 cores) is the edit loop. A test is marked ``slow``
(``pytestmark = pytest.mark.slow`` for a module that is slow throughout, ``@pytest.mark.slow`` on
one test) when it

* builds and compiles an MJX environment (``LocomotionEnv``, Playground's Go1), directly or through
  a fixture, or plays a committed policy in one (evaluation, export, sim-to-sim, the viewer);
* compiles a training loop (``training.train``, on ``ToyEnv`` too: the PPO iteration and the
  network compile for tens of seconds; brax's trainer), or runs a notebook, an example script or
  a README block end to end;
* or otherwise takes more than ~10 s on 2 CPU cores (a subprocess that collects the suite,
  several interpreters importing the training stack).

The pure primitives' property tests, the small networks, the PPO loss laws, configs, docs and
packaging checks stay fast; ``tests/test_fast_tier.py`` checks that the fast tier keeps them and
requests no MJX-environment fixture.

Hypothesis profiles:

* ``ci`` (default): reproducible (derandomized), 30 examples per property;
* ``dev``: 30 random examples per run, so repeated local runs explore new inputs;
* ``thorough``: 500 random examples per property, for a search before a release
  (``HYPOTHESIS_PROFILE=thorough make test``; much slower than CI).
"""

import os
import shutil
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci",
    derandomize=True,
    max_examples=30,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "dev", max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile(
    "thorough", max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="module")
def base_run(tmp_path_factory) -> Path:
    """A finished toy run (``test_training.ToyEnv``, no MuJoCo): 4 iterations, checkpoints 2 and
    4, metrics 0..3. Module-scoped: tests take a copy (``run``)."""
    from test_training import ToyEnv, toy_config

    from jaxloco import training

    run = tmp_path_factory.mktemp("base") / "run"
    training.train(toy_config(iterations=4, checkpoint_every=2), run, progress=False,
                   env=ToyEnv())
    return run


@pytest.fixture
def run(base_run, tmp_path) -> Path:
    """A copy of ``base_run`` for one test to change."""
    dst = tmp_path / "run"
    shutil.copytree(base_run, dst)
    return dst
