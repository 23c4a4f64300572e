"""The shipped sample surfaces, and the generator that makes them from the model.

Every sample is written from Eq. (8)/(9) with known parameters (listed in
``resources/samples/samples.json``), so its fit and its curvature are known exactly:

- ``pentacam/EXAMPLE_OD_{ELE,PAC,CUR}.CSV``: a Pentacam export set of test A's anterior
  surface (sag from the apex plane, piston 0) with a FAKE ``[PATIENT]`` section;
- ``elevation_grid.csv``: test A as a matrix (x header row, y first column) at 0.1 mm, mm;
- ``points.xyz``: about 4,400 scattered samples of test A (x, y, z columns, mm);
- ``mesh.ply``: test A meshed (binary PLY) with its thickness as a vertex property.

Regenerate with ``python -m lbcore.io.samples`` (writes into ``resources/samples``).
:func:`sample_path` finds a sample in the installed package or the source tree.
"""

from __future__ import annotations

import argparse
import importlib.resources
import json
import logging
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..mesh import disk_mesh
from ..model import PRESETS, CorneaParams, evaluate
from .writers import atomic_path, write_mesh

__all__ = ["sample_path", "write_pentacam_set", "write_grid", "write_points", "write_samples",
           "FAKE_PATIENT", "SAMPLE_PARAMS"]

log = logging.getLogger(__name__)

#: The model every sample is made from: the paper's test A.
SAMPLE_PARAMS: CorneaParams = PRESETS["A"]

#: The invented identity of the sample export; no output may ever show any of it.
FAKE_PATIENT: dict[str, str] = {
    "Last Name": "Zzyzxfake",
    "First Name": "Quorvina",
    "Date of Birth": "29/02/1904",
    "Patient ID": "FAKE-ID-7731",
}

#: Keratometric refractive indices of the cornea's front and back and the aqueous.
_N_CORNEA, _N_AQUEOUS = 1.376, 1.336


def sample_path(name: str = "") -> Path:
    """The path of a shipped sample (e.g. ``"pentacam/EXAMPLE_OD_ELE.CSV"``), or the folder.

    Raises
    ------
    FileNotFoundError
        If the sample is not there.
    """
    root = Path(str(importlib.resources.files("resources"))) / "samples"
    path = root / name if name else root
    if not path.exists():
        raise FileNotFoundError(f"no sample {name!r} in {root}")
    return path


def _cell(value: float, digits: int) -> str:
    if not np.isfinite(value):
        return ""
    text = f"{value:.{digits}f}" if digits > 0 else f"{round(value):d}"
    return text.replace(".", ",")


def _block(label: str, x: np.ndarray, values: np.ndarray, digits: int,
           missing: str) -> list[str]:
    """A map of ``len(x) + 1`` lines; ``values`` (ny, nx) with y descending, NaN missing."""
    lines = [f"{label};" + ";".join(_cell(v, 1) for v in x) + ";"]
    for j, yv in enumerate(x[::-1]):
        cells = (_cell(v, digits) if np.isfinite(v) else missing for v in values[j])
        lines.append(f"{_cell(yv, 1)};" + ";".join(cells) + ";")
    return lines


def _sections(params: CorneaParams, patient: dict[str, str], n: int, t_min: float,
              exam: dict[str, str]) -> list[str]:
    k = 337.5
    lines = ["[SYSTEM]", f"Matrixsize X;{n}", f"Matrixsize Y;{n}", "Matrix-Res, X/Y;100", ""]
    lines += ["[PATIENT]"] + [f"{key};{value}" for key, value in patient.items()] + [""]
    lines += ["[EXAMINATION]"] + [f"{key};{value}" for key, value in exam.items()] + [""]
    general = {
        "Cornea Front Rh": params.rx, "Cornea Front Rv": params.ry,
        "Cornea Front K1": k / params.rx, "Cornea Front K2": k / params.ry,
        "Cornea Front Q-val": 0.5 * (params.qx + params.qy), "Pachy Min": t_min * 1e3,
        "Pachy Min X": params.x0, "Pachy Min Y": params.y0,
    }
    lines += ["[GENERAL DATA]"] + [f"{key};{_cell(v, 2)}" for key, v in general.items()] + [""]
    lines += ["[PUPIL]", "Pupil Diameter;3,20", "Pupil Center X;0,10", "Pupil Center Y;-0,05",
              "", "[CORNEA EDGE]", "Cornea Edge Diameter;11,80", ""]
    return lines


def write_pentacam_set(folder: str | Path, stem: str = "EXAMPLE_OD",
                       params: CorneaParams = SAMPLE_PARAMS, variant: str = "plain",
                       patient: dict[str, str] | None = None, front_radius: float = 5.5,
                       back_radius: float = 5.3, exam: dict[str, str] | None = None
                       ) -> dict[str, Path]:
    """Write an ``_ELE``, ``_PAC`` and ``_CUR`` export of the model's anterior surface.

    Parameters
    ----------
    folder : str or Path
    stem : str
        Files are ``{stem}_ELE.CSV`` etc.
    params : CorneaParams
        The model; the piston is set to 0 (the sag from the apex plane).
    variant : {"plain", "header"}
        ``header``: the newer layout (a header of a few lines, −1 for missing points).
    patient : dict, optional
        The ``[PATIENT]`` section (default :data:`FAKE_PATIENT`).
    front_radius, back_radius : float
        Radii of the measured zones of the anterior and posterior maps, mm.
    exam : dict, optional
        The ``[EXAMINATION]`` section (default: a date, a time and the right eye).

    Returns
    -------
    dict of str to Path
        The files by kind.
    """
    folder = Path(folder)
    p = replace(params, piston=0.0)
    patient = FAKE_PATIENT if patient is None else patient
    exam = exam or {"Exam Date": "15/12/2026", "Exam Time": "08:00:00", "Eye": "Right"}
    x = np.round(np.arange(-70, 71) * 0.1, 10)
    yy, xx = np.meshgrid(x[::-1], x, indexing="ij")  # rows from +7 down to -7
    r = np.hypot(xx, yy)
    zone = r <= front_radius
    geom = evaluate(p, xx[zone], yy[zone])

    def on_grid(values: np.ndarray, where: np.ndarray) -> np.ndarray:
        out = np.full(xx.shape, np.nan)
        out[zone] = values
        out[~where] = np.nan
        return out

    inside = r <= back_radius
    front = on_grid(geom.z, zone)
    thick = on_grid(geom.thickness, inside)
    back_rel = front + thick
    back_own = back_rel - back_rel[70, 70]
    # sagittal (axial) and tangential curvature of the front about the z axis, mm⁻¹
    rz = r[zone]
    safe = np.where(rz > 0, rz, 1.0)
    ex, ey = np.where(rz > 0, xx[zone] / safe, 1.0), np.where(rz > 0, yy[zone] / safe, 0.0)
    slope = ex * geom.zx + ey * geom.zy
    z_rr = ex * ex * geom.zxx + 2 * ex * ey * geom.zxy + ey * ey * geom.zyy
    tangential = z_rr / (1 + slope**2) ** 1.5
    axial = np.where(rz > 1e-9, slope / (safe * np.sqrt(1 + slope**2)), geom.zxx)
    axial_front, tan_front = on_grid(axial, zone), on_grid(tangential, zone)
    # the back is the front shifted by the thickness along z: the same curvatures
    axial_back, tan_back = on_grid(axial, inside), on_grid(tangential, inside)
    # thick-lens power of the two surfaces (Gullstrand), D
    p1 = (_N_CORNEA - 1) * axial_front
    p2 = (_N_AQUEOUS - _N_CORNEA) * axial_back
    power = (p1 + p2 - thick / _N_CORNEA * p1 * p2) * 1e3
    miss = "-1" if variant == "header" else ""
    head = ["Pentacam export;Version 1.0;", "Generated by lbcore from the model (not a device);",
            ""] if variant == "header" else []
    with np.errstate(divide="ignore"):
        radius = {name: 1.0 / v for name, v in (("af", axial_front), ("ab", axial_back),
                                                 ("tf", tan_front), ("tb", tan_back))}
    sections = _sections(p, patient, len(x), float(np.nanmin(thick)), exam)
    ele = head + []
    for label, values in (("FRONT", front), ("BACK", back_own),
                          ("BACK related to FRONT", back_rel)):
        ele += _block(label, x, values * 1e3, 0, miss)
    for label, values in (("FRONT [mm]", front), ("BACK [mm]", back_own),
                          ("BACK related to FRONT [mm]", back_rel)):
        ele += _block(label, x, values, 7, miss)
    pac = head + _block("", x, thick * 1e3, 0, miss)
    cur = head + []
    for label, values in (("FRONT", radius["af"]), ("BACK", radius["ab"]),
                          ("TANGENTIAL FRONT", radius["tf"]), ("TANGENTIAL BACK", radius["tb"]),
                          ("TOTAL CORNEAL REFRACTIVE POWER", power)):
        cur += _block(label, x, values, 3, miss)
    files = {}
    for kind, lines in (("ELE", ele), ("PAC", pac), ("CUR", cur)):
        path = folder / f"{stem}_{kind}.CSV"
        with atomic_path(path) as tmp:
            tmp.write_bytes(("\r\n".join(lines + [""] + sections) + "\r\n").encode("latin-1"))
        files[kind] = path
    return files


def write_grid(path: str | Path, params: CorneaParams = SAMPLE_PARAMS, radius: float = 5.6,
               step: float = 0.1, half: float = 5.7, digits: int = 9) -> Path:
    """Write the model's elevation as a matrix text file (comma-separated, mm).

    The x header row and the y first column hold the positions (−half … half at ``step``);
    points beyond ``radius`` are left empty.
    """
    n = int(round(half / step))
    x = np.round(np.arange(-n, n + 1) * step, 10)
    xx, yy = np.meshgrid(x, x)
    r = np.hypot(xx, yy)
    z = np.full(xx.shape, np.nan)
    ok = r <= radius
    z[ok] = evaluate(params, xx[ok], yy[ok]).z
    lines = ["," + ",".join(f"{v:g}" for v in x)]
    for j, yv in enumerate(x):
        lines.append(f"{yv:g}," + ",".join("" if not np.isfinite(v) else f"{v:.{digits}f}"
                                           for v in z[j]))
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return path


def write_points(path: str | Path, params: CorneaParams = SAMPLE_PARAMS, step: float = 0.15,
                 radius: float = 5.6, seed: int = 0) -> Path:
    """Write scattered samples of the model, x y z in mm.

    A lattice of ``step`` jittered by up to ±30 % of a step (seeded), inside ``radius``, and a
    ring of points on the rim, so that the hull is nearly the disc.
    """
    rng = np.random.default_rng(seed)
    n = int(radius / step) + 1
    gx, gy = np.meshgrid(np.arange(-n, n + 1) * step, np.arange(-n, n + 1) * step)
    x = gx.ravel() + rng.uniform(-0.3, 0.3, gx.size) * step
    y = gy.ravel() + rng.uniform(-0.3, 0.3, gy.size) * step
    keep = np.hypot(x, y) < radius - 0.5 * step
    ring = np.linspace(0, 2 * np.pi, int(2 * np.pi * radius / step), endpoint=False)
    x = np.r_[x[keep], radius * np.cos(ring)]
    y = np.r_[y[keep], radius * np.sin(ring)]
    z = evaluate(params, x, y).z
    path = Path(path)
    with atomic_path(path) as tmp:
        np.savetxt(tmp, np.column_stack([x, y, z]), fmt="%.10f", header="x y z",
                   comments="# lbcore sample: test A, mm\n# ")
    return path


def write_samples(folder: str | Path) -> dict[str, object]:
    """Write every sample and ``samples.json`` (what made each) into ``folder``."""
    folder = Path(folder)
    (folder / "pentacam").mkdir(parents=True, exist_ok=True)
    p = SAMPLE_PARAMS
    files = write_pentacam_set(folder / "pentacam")
    write_grid(folder / "elevation_grid.csv")
    write_points(folder / "points.xyz")
    xy, faces = disk_mesh(30, p.aperture)
    geom = evaluate(p, xy[:, 0], xy[:, 1])
    write_mesh(folder / "mesh.ply", np.column_stack([xy, geom.z]), faces,
               {"thickness": geom.thickness})
    manifest = {
        "model": "Eq. (8)/(9), the paper's test A",
        "params": p.as_dict(),
        "samples": {
            "pentacam": {"files": [f"pentacam/{f.name}" for f in files.values()],
                         "piston": 0.0, "front_radius_mm": 5.5, "back_radius_mm": 5.3,
                         "note": "FAKE patient section; sag from the apex plane"},
            "elevation_grid.csv": {"step_mm": 0.1, "radius_mm": 5.6, "units": "mm"},
            "points.xyz": {"step_mm": 0.15, "jitter": 0.3, "radius_mm": 5.6, "seed": 0},
            "mesh.ply": {"grid": 30, "radius_mm": p.aperture, "fields": ["thickness"]},
        },
    }
    with atomic_path(folder / "samples.json") as tmp:
        tmp.write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def main(argv: list[str] | None = None) -> None:
    """Regenerate the samples (``python -m lbcore.io.samples [--out FOLDER]``)."""
    ap = argparse.ArgumentParser(description="write lbcore's sample surfaces")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[2] / "resources"
                                         / "samples"))
    args = ap.parse_args(argv)
    write_samples(args.out)
    for f in sorted(Path(args.out).rglob("*")):
        if f.is_file():
            log.warning("%s (%d bytes)", f, f.stat().st_size)


if __name__ == "__main__":  # pragma: no cover
    logging.basicConfig(level=logging.WARNING, format="%(message)s")
    main()
