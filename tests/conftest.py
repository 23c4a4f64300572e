"""Shared fixtures: small analyses built once per session, the viewer's windows
(tests/viewer_windows.py); hypothesis's profiles; ``--test-order``."""

from __future__ import annotations

import os

import pytest
from hypothesis import HealthCheck, settings
from viewer_windows import SharedWindow, open_window

from lbcore import Settings, analyze

# Property tests: a few examples in the quick lane, many more in the full run
# (HYPOTHESIS_PROFILE=ci).
settings.register_profile("quick", max_examples=15, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("ci", max_examples=300, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "quick"))


def pytest_addoption(parser):
    parser.addoption("--test-order", default="file", metavar="file|reverse|SEED",
                     help="run the collected tests in file order, reversed, or shuffled with "
                          "an integer seed (to check that tests do not depend on their order)")


def pytest_collection_modifyitems(config, items):
    order = config.getoption("--test-order")
    if order == "reverse":
        items.reverse()
    elif order != "file":
        import random

        random.Random(int(order)).shuffle(items)


@pytest.fixture(scope="session")
def small_a():
    """Test A at SNR 90 dB on a 1,257-vertex lattice, 60 modes."""
    return analyze(Settings(grid=20, snr_db=90.0, k=60))


# -- the viewer's windows (tests/viewer_windows.py) ------------------------------------------
_POOL = SharedWindow()


@pytest.fixture(scope="session")
def window_pool(qapp):
    """The :class:`SharedWindow` of the session (its window lasts one module at most)."""
    yield _POOL
    _POOL.close()


@pytest.fixture(scope="module", autouse=True)
def _shared_window_ends_with_its_module():
    """No window (nor its engine process) outlives the module that used it."""
    yield
    _POOL.close()


@pytest.fixture
def shared_window(window_pool, qtbot):
    """``shared_window(state, size)``: the window kept for ``(state, size)``, reset."""
    return lambda state, size: window_pool.get(qtbot, state, size)


@pytest.fixture
def new_window(qtbot):
    """``new_window(state, size)``: a window of the test's own, closed after it."""
    return lambda state, size: open_window(qtbot, state, size)


@pytest.fixture
def no_shared_window(window_pool):
    """Close the shared window (for tests that count what the whole process holds)."""
    window_pool.close()
