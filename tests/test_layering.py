"""The engine never imports the GUI (import-linter contract in pyproject.toml)."""

import subprocess
import sys
from pathlib import Path


def test_import_contract_holds():
    exe = Path(sys.executable).with_name("lint-imports")
    p = subprocess.run([str(exe)], capture_output=True, text=True,
                       cwd=Path(__file__).resolve().parents[1])
    assert p.returncode == 0, p.stdout + p.stderr


def test_numerical_modules_do_not_import_vtk_or_qt():
    code = ("import sys, lbcore, lbcore.cli; "
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('vtk', 'vtkmodules', 'pyvista', 'PySide6', 'matplotlib')]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True).stdout
    assert out.strip() == "[]"
