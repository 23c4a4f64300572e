"""Whether a state fits the controls: a value a slider cannot show is refused, not clamped.

A session (or ``lbviewer --set``) may hold values that the engine accepts but the
window's sliders and spin boxes do not reach (``rx = 20`` on a slider from 6 to
10); shown as it is, the slider would clamp it and the controls and the views
would disagree. :func:`check_fits` reads each control's own range and raises, in
the words of :mod:`lbcore.limits`, before anything is applied.
"""

from __future__ import annotations

from lbcore.limits import Limit

from .state import ViewerState

__all__ = ["check_fits"]


def check_fits(state: ViewerState, controls) -> None:
    """Raise ``ValueError`` if a value of ``state`` lies outside its control's range.

    Parameters
    ----------
    state : ViewerState
    controls : app.controls.ControlPanel
        Its sliders (``sliders``, ``snr``) and spin boxes (``seed``, ``grid``, ``kmax``)
        give the ranges.

    Raises
    ------
    lbcore.limits.LimitError
        Naming the value and the control's range.
    """
    for name, slider in controls.sliders.items():
        lo, hi = float(slider.minimum()), float(slider.maximum())
        Limit(name, lo, hi, "the viewer's slider").check(getattr(state.params, name))
    if state.noise:
        Limit("snr_db", float(controls.snr.minimum()), float(controls.snr.maximum()),
              "dB, the viewer's slider").check(state.snr_db)
    for name in ("seed", "grid", "kmax"):
        box = getattr(controls, name)
        Limit(name, box.minimum(), box.maximum(), "the viewer's control",
              integer=True).check(getattr(state, name))
