"""Shared pytest configuration: hypothesis profiles (``HYPOTHESIS_PROFILE=ci``: derandomized)."""

import os

import matplotlib
from hypothesis import HealthCheck, settings

matplotlib.use("Agg")
# the MPC NLPs are interpreted in tests (compiling a new model costs tens of seconds; only
# speed differs) unless VERIMPC_JIT is set explicitly
os.environ.setdefault("VERIMPC_JIT", "0")

settings.register_profile(
    "dev", deadline=None, max_examples=40, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large]
)
settings.register_profile(
    "ci",
    deadline=None,
    max_examples=40,
    derandomize=True,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
# `.ci/run` selects the derandomized profile explicitly (HYPOTHESIS_PROFILE=ci); CI=1 alone does too
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE") or ("ci" if os.environ.get("CI") else "dev"))
