"""Shared fixtures: small analyses built once per session."""

from __future__ import annotations

import pytest

from lbcore import Settings, analyze


@pytest.fixture(scope="session")
def small_a():
    """Test A at SNR 90 dB on a 1,257-vertex lattice, 60 modes."""
    return analyze(Settings(grid=20, snr_db=90.0, k=60))
