"""The shape-DNA distances of a batch: the matrix, each surface's neighbours, an embedding.

The distance between two surfaces is Eq. (10) of the paper: the Euclidean distance of
their shape-DNAs (:func:`lbcore.spectral.shape_dna`) of one field, over the first
``n`` entries (by default all that every surface of the batch supports). The
embedding is classical multidimensional scaling: the coordinates whose Euclidean
distances best reproduce the matrix in the least-squares sense of its double-centred
squares (Torgerson–Gower).
"""

from __future__ import annotations

import csv
import io
import logging
from pathlib import Path

import numpy as np

from ..atomic import atomic_write
from .table import BatchFolder, read_table

__all__ = ["load_dna", "distance_matrix", "classical_mds", "nearest", "batch_distances"]

log = logging.getLogger(__name__)


def load_dna(folder: str | Path, field: str, n: int | None = None
             ) -> tuple[list[dict[str, str]], np.ndarray]:
    """The shape-DNAs of one field of every analysed surface of a batch.

    Parameters
    ----------
    folder : str or Path
        A batch's ``--out`` folder.
    field : str
        Short field name (``gaussian``, ``mean``, ``thickness``, …).
    n : int, optional
        Entries per shape-DNA; default: the most every surface supports.

    Returns
    -------
    rows : list of dict
        The table rows of the surfaces used, in table order.
    dna : ndarray, shape (m, n)

    Raises
    ------
    ValueError
        If the batch has fewer than two analysed surfaces with this field, or ``n``
        is more than some surface supports.
    """
    batch = BatchFolder.existing(folder)
    _, rows = read_table(batch.table_path)
    used, vectors = [], []
    for row in rows:
        if row.get("status") != "ok":
            continue
        path = batch.result_path(row["key"])
        try:
            with np.load(path, allow_pickle=False) as data:
                if f"dna_{field}" not in data.files:
                    continue
                vec = np.asarray(data[f"dna_{field}"], dtype=float)
        except (OSError, ValueError) as exc:
            log.warning("%s: skipped (%s)", path, exc)
            continue
        if vec.ndim == 1 and len(vec):
            used.append(row)
            vectors.append(vec)
    if len(vectors) < 2:
        raise ValueError(f"{folder}: fewer than two analysed surfaces have a {field} "
                         "shape-DNA")
    most = min(len(v) for v in vectors)
    n = most if n is None else n
    if not 1 <= n <= most:
        raise ValueError(f"--n must be from 1 to {most} for this batch (its shortest "
                         f"{field} shape-DNA), got {n}")
    return used, np.stack([v[:n] for v in vectors])


def distance_matrix(dna: np.ndarray) -> np.ndarray:
    """All pairwise Euclidean distances of the rows, shape (m, m), symmetric, zero diagonal."""
    x = np.asarray(dna, dtype=float)
    sq = np.einsum("ij,ij->i", x, x)
    d2 = np.maximum(sq[:, None] + sq[None, :] - 2.0 * (x @ x.T), 0.0)
    # exact zeros on the diagonal and exact symmetry, whatever the round-off
    d = np.sqrt(d2)
    d = 0.5 * (d + d.T)
    np.fill_diagonal(d, 0.0)
    return d


def classical_mds(d: np.ndarray, dims: int = 2) -> np.ndarray:
    """Classical MDS of a distance matrix, shape (m, dims).

    Axes are the leading eigenvectors of ``−½ J D² J`` scaled by the square roots of
    their eigenvalues (negative ones, from a non-Euclidean ``D``, give zero axes);
    each axis' sign is fixed so that its largest coordinate is positive.
    """
    d = np.asarray(d, dtype=float)
    m = len(d)
    j = np.eye(m) - 1.0 / m
    b = -0.5 * j @ (d * d) @ j
    vals, vecs = np.linalg.eigh(0.5 * (b + b.T))
    order = np.argsort(vals)[::-1][:dims]
    coords = vecs[:, order] * np.sqrt(np.maximum(vals[order], 0.0))
    for a in range(coords.shape[1]):
        if coords[np.argmax(np.abs(coords[:, a])), a] < 0:
            coords[:, a] *= -1
    if coords.shape[1] < dims:
        coords = np.hstack([coords, np.zeros((m, dims - coords.shape[1]))])
    return coords


def nearest(d: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """Each row's ``count`` nearest others: indices and distances, shape (m, count)."""
    d = np.asarray(d, dtype=float)
    count = max(0, min(count, len(d) - 1))
    masked = d + np.diag(np.full(len(d), np.inf))
    idx = np.argsort(masked, axis=1, kind="stable")[:, :count]
    return idx, np.take_along_axis(masked, idx, axis=1)


def _default_colour(rows: list[dict[str, str]]) -> str | None:
    for name in ("group", "h0"):
        if name in rows[0] and len({r[name] for r in rows}) > 1:
            return name
    return None


def _plot(path: Path, coords: np.ndarray, rows: list[dict[str, str]], colour: str | None,
          title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 5.2), dpi=120)
    if colour is None:
        ax.scatter(coords[:, 0], coords[:, 1], s=22, c="tab:blue", edgecolors="none")
    else:
        values = [r.get(colour, "") for r in rows]
        try:
            numbers = np.array([float(v) for v in values])
        except ValueError:
            numbers = None
        if numbers is not None:
            sc = ax.scatter(coords[:, 0], coords[:, 1], s=22, c=numbers, cmap="viridis",
                            edgecolors="none")
            fig.colorbar(sc, ax=ax, label=colour)
        else:
            for i, label in enumerate(sorted(set(values))):
                sel = np.array([v == label for v in values])
                ax.scatter(coords[sel, 0], coords[sel, 1], s=22, color=f"C{i}",
                           edgecolors="none", label=label or "(none)")
            ax.legend(title=colour, frameon=False)
    ax.set_xlabel("MDS axis 1 (shape-DNA distance)")
    ax.set_ylabel("MDS axis 2 (shape-DNA distance)")
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.25)
    save_png(fig, path)


def save_png(fig, path: Path) -> None:
    """Lay out a matplotlib figure, write it as a PNG (atomically) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    atomic_write(path, lambda f: f.write(buf.getvalue()), (".png",))


def batch_distances(folder: str | Path, field: str = "gaussian", n: int | None = None,
                    colour: str | None = None, neighbours: int = 5,
                    prefix: str | Path | None = None) -> list[Path]:
    """Write a batch's distance matrix (CSV and ``.npz``), neighbours and embedding (PNG).

    Returns
    -------
    list of Path
        The files written: ``PREFIX.csv``, ``PREFIX.npz``, ``PREFIX_neighbours.csv``,
        ``PREFIX.png``.

    Raises
    ------
    ValueError
        As :func:`load_dna`; for an unknown colour column; if the files cannot be written.
    """
    rows, dna = load_dna(folder, field, n)
    if colour is not None and colour not in rows[0]:
        raise ValueError(f"no column {colour!r} in the results table; it has "
                         f"{', '.join(list(rows[0])[:12])}, …")
    colour = colour or _default_colour(rows)
    d = distance_matrix(dna)
    coords = classical_mds(d)
    idx, dist = nearest(d, neighbours)
    base = Path(prefix) if prefix else Path(folder) / f"distances_{field}"
    inputs = [r["input"] for r in rows]
    keys = [r["key"] for r in rows]
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(["input", *inputs])
    for name, line in zip(inputs, d, strict=True):
        w.writerow([name, *(repr(float(v)) for v in line)])
    nb = io.StringIO()
    w = csv.writer(nb, lineterminator="\n")
    w.writerow(["input", *(f"{h}_{i + 1}" for i in range(idx.shape[1])
                           for h in ("neighbour", "distance"))])
    for i, name in enumerate(inputs):
        cells = []
        for j, dj in zip(idx[i], dist[i], strict=True):
            cells += [inputs[j], repr(float(dj))]
        w.writerow([name, *cells])
    paths = [base.with_suffix(".csv"), base.with_suffix(".npz"),
             base.with_name(base.name + "_neighbours.csv"), base.with_suffix(".png")]
    try:
        atomic_write(paths[0], lambda f: f.write(out.getvalue().encode()), (".csv",))
        atomic_write(paths[1], lambda f: np.savez(f, distances=d, dna=dna, mds=coords,
                                                  keys=np.array(keys), inputs=np.array(inputs)),
                     (".npz",))
        atomic_write(paths[2], lambda f: f.write(nb.getvalue().encode()), (".csv",))
        _plot(paths[3], coords, rows, colour,
              f"{field} shape-DNA, n = {dna.shape[1]}, {len(rows)} surfaces")
    except OSError as exc:
        raise ValueError(f"cannot write {base}*: {exc.strerror or exc}") from None
    return paths
