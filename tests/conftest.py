"""Test-suite settings: hypothesis profiles, chosen by ``HYPOTHESIS_PROFILE``.

* ``ci`` (default): reproducible (derandomized), 30 examples per property;
* ``dev``: 30 random examples per run, so repeated local runs explore new inputs;
* ``thorough``: 500 random examples per property, for a search before a release
  (``HYPOTHESIS_PROFILE=thorough make test``; much slower than CI).
"""

import os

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
