"""The viewer under bad input and signals (issue 18): sessions, ``--set``, SIGTERM, orphans."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import psutil
import pytest

from app.state import SESSION_FORMAT, ViewerState

pytestmark = pytest.mark.gui

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
SMALL = ViewerState(grid=16, kmax=30, k=10)


@pytest.fixture
def window(shared_window):
    """The window kept across tests, reset to its first state (conftest)."""
    return shared_window(SMALL, (1600, 1000))  # MainWindow's own size


def _doc(state=None, view=None, **extra):
    doc = {"format": SESSION_FORMAT, "state": state or {}, **extra}
    if view is not None:
        doc["view"] = view
    return json.dumps(doc)


BAD_SESSIONS = [
    ("[" * 100_000 + "]" * 100_000, "nests deeper than 32"),
    (_doc({"params": {"rx": 1e300}}), "rx = 1e+300 is outside the allowed range"),
    (_doc({"seed": 1e30}), "seed = 1e+30 is outside the allowed range"),
    (_doc({"seed": -5}), "seed = -5 is outside the allowed range"),
    (_doc({"params": {"rx": 20.0}}), "rx = 20 is outside the allowed range 6–10 (the viewer's "),
    (_doc({"seed": 3}, {"camera": {"position": [1.0], "focal_point": [0, 0, 0],
                                   "view_up": [0, 0, 1]}}), "camera position = [1.0] must be"),
    (_doc({"snr_db": 20.0}), "snr_db = 20 is outside the allowed range 40–120"),
    ('{"format": "lbviewer-session/1", "state": {"scale": NaN}}', "not a JSON file"),
    (_doc({"grid": 2.5}), "grid = 2.5 is outside"),
    (" " * 1_100_000, "a session has at most"),
]


def test_bad_sessions_change_nothing(window, tmp_path):
    path = tmp_path / "s.json"
    before = window.current_state()
    sliders = {name: s.value() for name, s in window.controls.sliders.items()}
    camera = window.view_settings()["camera"]
    for text, words in BAD_SESSIONS:
        path.write_text(text)
        with pytest.raises(ValueError) as info:
            window.load_session(path)
        assert words in str(info.value) and "\n" not in str(info.value), str(info.value)
        assert window.current_state() == before
        assert {n: s.value() for n, s in window.controls.sliders.items()} == sliders
        assert window.view_settings()["camera"] == camera


def _viewer(*args, **kw):
    return subprocess.run([sys.executable, "-m", "app", *args], capture_output=True, text=True,
                          timeout=300, env=ENV, cwd=ROOT, **kw)


@pytest.mark.slow
def test_lbviewer_refuses_bad_values_in_one_line(tmp_path):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000)
    for args, words in ((["--set", "rx=1e300"], "rx = 1e+300 is outside"),
                        (["--set", "rx=20"], "rx = 20 is outside the allowed range 6–10"),
                        (["--session", str(deep)], "nests deeper")):
        p = _viewer(*args)
        assert p.returncode == 2, p.stderr
        lines = [ln for ln in p.stderr.splitlines() if "error" in ln]
        assert len(lines) == 1 and words in lines[0], p.stderr
        assert "Traceback" not in p.stderr


def _engines(proc: psutil.Process) -> list[psutil.Process]:
    """The engine processes (spawned by multiprocessing; not its resource tracker)."""
    try:
        return [c for c in proc.children(recursive=True)
                if c.is_running() and "spawn_main" in " ".join(c.cmdline())]
    except psutil.Error:
        return []


def _wait_for(predicate, timeout=120.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.1)
    return False


@pytest.mark.slow
@pytest.mark.parametrize("how", ["SIGTERM", "SIGINT to the process group"])
def test_signals_close_the_viewer_and_its_engine(how):
    p = subprocess.Popen([sys.executable, "-m", "app", "--density", "5025", "--k", "30"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV,
                         cwd=ROOT, start_new_session=True)
    proc = psutil.Process(p.pid)
    try:
        assert _wait_for(lambda: _engines(proc)), "the engine did not start"
        engines = _engines(proc)
        time.sleep(1.0)  # mid-computation
        if how == "SIGTERM":
            p.send_signal(signal.SIGTERM)
        else:
            os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    assert p.returncode == 0, err
    assert "Traceback" not in err and "Error" not in err, err
    assert _wait_for(lambda: not any(e.is_running() and e.status() != psutil.STATUS_ZOMBIE
                                     for e in engines), 10)


PARENT = textwrap.dedent("""
    import multiprocessing as mp, sys, time
    from app.engine import Job, serve
    from app.state import ViewerState
    if __name__ == "__main__":
        ctx = mp.get_context("spawn")
        here, there = ctx.Pipe()
        p = ctx.Process(target=serve, args=(there,), daemon=False)
        p.start()
        there.close()
        here.send(Job(1, ViewerState(grid=60, kmax=200, k=10)))
        print(p.pid, flush=True)
        time.sleep(600)
""")


@pytest.mark.slow
def test_engine_ends_with_its_parent_without_a_traceback():
    parent = subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=ENV, cwd=ROOT)
    try:
        engine = psutil.Process(int(parent.stdout.readline()))
        time.sleep(2.0)  # busy with the job
        parent.kill()
        parent.wait(10)
        assert _wait_for(lambda: not engine.is_running()
                         or engine.status() == psutil.STATUS_ZOMBIE, 10), "orphaned engine"
    finally:
        if parent.poll() is None:
            parent.kill()
    err = parent.stderr.read()
    parent.stdout.close()
    parent.stderr.close()
    assert "Traceback" not in err and "BrokenPipe" not in err, err
