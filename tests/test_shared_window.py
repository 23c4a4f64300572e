"""The viewer tests' shared window (conftest): its reset gives back the window it was when
it had just shown its first result, and the check after the reset catches what it misses."""

import json
from pathlib import Path

import pytest
from superqt.utils import signals_blocked
from viewer_windows import fingerprint, fingerprint_diff

from app.state import ViewerState

pytestmark = pytest.mark.gui

SMALL = ViewerState(grid=24, kmax=60, k=20)
SIZE = (1400, 900)
PENTACAM = (Path(__file__).resolve().parents[1] / "resources" / "samples" / "pentacam"
            / "EXAMPLE_OD_ELE.CSV")


def _computed(window, qtbot, change):
    with qtbot.waitSignal(window.computed, timeout=120_000):
        change()


def test_a_reset_window_is_a_new_window(shared_window, window_pool, new_window, qtbot,
                                        tmp_path):
    from PySide6.QtCore import Qt

    from app import clinical_window

    w = shared_window(SMALL, SIZE)
    fresh = window_pool.fresh
    # everything a test may change, short of closing the window or killing its engine
    _computed(w, qtbot, lambda: w.opener.open_file(PENTACAM))
    _computed(w, qtbot, w.opener.panel.fit.click)  # the fit, pinned, its note shown
    assert w.reference is not None and w.opener.fit_note.isVisible()
    w.set_top_view(True)
    w.lock_action.setChecked(True)
    clinical_window.set_layout(w, "clinical")
    w.clinical.scale.setCurrentIndex(2)
    w.clinical.hover(0.5, 0.5)
    c = w.controls
    _computed(w, qtbot, lambda: c.recon_method.setCurrentIndex(c.recon_method.findData(
        "zernike")))
    _computed(w, qtbot, lambda: c.density.setCurrentIndex(0))  # 5,025 vertices
    c.k.setValue(7)
    c.field.setCurrentIndex(c.field.findData("thickness"))
    w._picked(11)
    label = c.sliders["qx"]._label
    label.setFocus()
    label.selectAll()
    qtbot.keyClicks(label, "5")
    qtbot.keyClick(label, Qt.Key.Key_Return)  # a typed value outside the range: its note
    assert c.notes["qx"].isVisible()
    w.show_shortcuts()  # a message box left open
    w.open_batch(_tiny_batch(tmp_path))  # a browser left open
    w.export_views(tmp_path / "x.png")
    c.sliders["h0"].setValue(0.3)  # a job left on its way
    changed = fingerprint(w)
    assert len(fingerprint_diff(fresh, changed)) > 50  # the check sees all that ...
    # ... the reset undoes it (get() raises if any difference is left) ...
    assert shared_window(SMALL, SIZE) is w
    assert fingerprint_diff(fresh, fingerprint(w)) == []
    # ... and the state recorded as the first one is a new window's
    other = new_window(SMALL, SIZE)
    other.settle()  # the turns after its first `computed` (as the pool's first state)
    assert fingerprint_diff(fresh, fingerprint(other)) == []


def _tiny_batch(tmp_path):
    from lbcore.model import PARAM_NAMES, PRESETS

    folder = tmp_path / "batch"
    folder.mkdir()
    base = PRESETS["A"].as_dict()
    cols = ["input", "key", "status", "error", *PARAM_NAMES, "grid", "snr_db", "seed", "k"]
    rows = [[f"sweep[{i}]", f"{i:06d}", "ok", "", *(base[p] for p in PARAM_NAMES), 24, 90.0,
             i, 20] for i in range(3)]
    (folder / "results.csv").write_text("\n".join(",".join(map(str, r))
                                                  for r in [cols, *rows]) + "\n")
    (folder / "manifest.json").write_text(json.dumps({"n_inputs": 3}))
    return folder


@pytest.mark.parametrize("leak", ["pinned reference", "top view", "typed note", "readout",
                                  "file input", "open dialog"])
def test_the_check_after_a_reset_sees_a_leak(shared_window, window_pool, qtbot, leak):
    w = shared_window(SMALL, SIZE)
    fresh = window_pool.fresh
    if leak == "pinned reference":
        w.pin_reference()
    elif leak == "top view":
        w.set_top_view(True)
    elif leak == "typed note":
        w.controls.notes["h0"].say("h0 = 0.6 is outside the slider's range")
    elif leak == "readout":
        w._picked(5)
    elif leak == "file input":
        _computed(w, qtbot, lambda: w.opener.open_file(PENTACAM))
    else:
        w.show_shortcuts()
    assert fingerprint_diff(fresh, fingerprint(w)) != []


def test_a_change_undone_before_its_result_arrives_is_not_shown(shared_window, qtbot):
    w = shared_window(SMALL, SIZE)
    slider = w.controls.sliders["h0"]
    with signals_blocked(slider):
        slider.setValue(0.3)
    w.request()  # computing h0 = 0.3 ...
    with signals_blocked(slider):
        slider.setValue(0.2)
    w.request()  # ... and back to the h0 on screen before any of its results arrived
    qtbot.waitUntil(lambda: not w.runner.busy, timeout=120_000)
    w.settle()
    assert w.current_state().params.h0 == pytest.approx(0.2)
    assert w.surface.params.h0 == pytest.approx(0.2)


def test_a_session_changing_k_and_the_reconstruction_moves_the_k_marker(shared_window, qtbot,
                                                                       tmp_path):
    w = shared_window(SMALL, SIZE)
    path = tmp_path / "s.json"
    w.save_session(path)
    doc = json.loads(path.read_text())
    doc["state"].update(k=12, recon_method="zernike")
    path.write_text(json.dumps(doc))
    _computed(w, qtbot, lambda: w.load_session(path))
    w.settle()
    assert w.shown.k == 12 and "Zernike, 12 terms" in w.views[3].title.text()
    assert w.spectrum.marker_position == pytest.approx(11.5)
