"""Shared fixtures: small analyses built once per session; hypothesis's profiles."""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, settings

from lbcore import Settings, analyze

# Property tests: a few examples in the quick lane, many more in the full run
# (HYPOTHESIS_PROFILE=ci).
settings.register_profile("quick", max_examples=15, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("ci", max_examples=300, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "quick"))


@pytest.fixture(scope="session")
def small_a():
    """Test A at SNR 90 dB on a 1,257-vertex lattice, 60 modes."""
    return analyze(Settings(grid=20, snr_db=90.0, k=60))
