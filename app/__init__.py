"""The lbviewer desktop window (PySide6 + pyvistaqt + superqt) over the lbcore engine."""
