"""The keratoconus-detection experiment: a synthetic cohort and how well distances separate it.

Normal corneas draw their shape from published population figures; keratoconic ones
add a protruding cone. Every surface is the paper's model (Eq. 8) over the 5 mm
aperture, with awgn noise. After the batch, each field's shape-DNA distance feeds a
k-nearest-neighbour classifier, cross-validated, scored by the area under its ROC
curve; the same classifier on the obvious clinical summaries (central power and the
steepest power) is the baseline that the shape-DNA must beat to be worth its cost.

Population figures (normal eyes):

* mean anterior radius 7.69 ± 0.28 mm (Hoffmann & Hütz, J Cataract Refract Surg
  36:1479, 2010; 23,239 eyes);
* corneal astigmatism 0.98 ± 0.76 D (Yu et al. as reported for 5,662 eyes before
  cataract surgery, Hebei Eye Hospital; J Ophthalmol 2020, PMC7542495), drawn from
  the gamma distribution with that mean and SD; axis with the rule, against the rule
  and oblique in 46.8 / 34.4 / 18.9 % of eyes (Hoffmann & Hütz 2010);
* anterior asphericity Q = −0.28 ± 0.18 (Xiong et al., Handan Eye Study, 1,683 eyes;
  PLoS One 2017, PMC5436654).

Keratoconic cones: the cone's apex decentred 0.5–1.0 mm from the corneal vertex, the
commonest range in 100 keratoconic eyes (Menoufia Med J 33(2), 2020), towards the
inferior half (within 45° of straight down); its width σ uniform in 0.8–1.5 mm; its
height set by the power it adds at its apex, ΔP = 337.5 h / σ², uniform in 2–10 D,
which takes a normal cornea's 43–44 D into the 47–55 D of probable to clinical
keratoconus by Rabinowitz's criteria (central K > 47.2 D probable, > 48.7 D
clinical; as tabulated in PMC7853137). The cone is the model's protruding form
(``bump_sign = −1``: the bump is taken from the sag, so the surface comes forward,
and from the thickness, so the cornea thins under the cone as a keratoconic one does).
"""

from __future__ import annotations

import logging
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..analysis import Settings
from ..model import PRESETS
from .distances import distance_matrix, load_dna, save_png
from .table import BatchFolder, read_table, write_json
from .tasks import Task

__all__ = ["CohortSpec", "cohort_tasks", "evaluate_cohort", "roc_auc", "knn_scores"]

log = logging.getLogger(__name__)

#: Keratometric index: power in D = KERATOMETRIC / radius in mm.
KERATOMETRIC = 337.5


@dataclass(frozen=True)
class CohortSpec:
    """How many corneas of each group, and the seed of the draws.

    The distributions are the module's documented figures; they are recorded with
    every run (:meth:`record`).
    """

    normal: int = 60
    keratoconus: int = 60
    seed: int = 0
    radius_mm: tuple[float, float] = (7.69, 0.28)
    astigmatism_d: tuple[float, float] = (0.98, 0.76)
    axis_shares: tuple[float, float, float] = (0.468, 0.344, 0.189)
    asphericity: tuple[float, float] = (-0.28, 0.18)
    cone_decentration_mm: tuple[float, float] = (0.5, 1.0)
    cone_width_mm: tuple[float, float] = (0.8, 1.5)
    cone_power_d: tuple[float, float] = (2.0, 10.0)

    def record(self) -> dict[str, Any]:
        """The specification as plain values, for the manifest."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}


def _draw_base(spec: CohortSpec, rng: np.random.Generator) -> tuple[dict[str, float], float,
                                                                      dict[str, float]]:
    mean_r = rng.normal(*spec.radius_mm)
    m, sd = spec.astigmatism_d
    shape = (m / sd) ** 2
    astig = rng.gamma(shape, sd * sd / m)
    kind = rng.choice(3, p=np.array(spec.axis_shares) / sum(spec.axis_shares))
    # steep meridian: with the rule near 90°, against the rule near 0°, oblique between
    steep = (90.0 + rng.uniform(-30, 30), rng.uniform(-30, 30) % 180,
             rng.choice([45.0, 135.0]) + rng.uniform(-15, 15))[kind]
    power = KERATOMETRIC / mean_r
    # The model's principal meridians are x and y: y steep, then the whole surface is
    # turned about z so that the steep meridian lies at ``steep`` degrees.
    rx = KERATOMETRIC / (power - astig / 2)
    ry = KERATOMETRIC / (power + astig / 2)
    q = rng.normal(*spec.asphericity)
    params = {"rx": rx, "ry": ry, "qx": q, "qy": q, "h0": 0.0}
    labels = {"mean_radius_mm": mean_r, "astigmatism_d": astig, "steep_axis_deg": steep % 180,
              "asphericity": q}
    return params, steep - 90.0, labels


def cohort_tasks(spec: CohortSpec, base: Settings) -> list[Task]:
    """The cohort's surfaces as batch tasks, normal ones first.

    Parameters
    ----------
    spec : CohortSpec
    base : Settings
        Mesh, noise, k, estimator and solver for every surface.

    Returns
    -------
    list of Task
        ``labels`` hold ``group`` (``normal`` / ``keratoconus``) and the drawn values.

    Raises
    ------
    ValueError
        If a drawn cornea is outside the model's domain (reported with its index).
    """
    rng = np.random.default_rng(spec.seed)
    tasks = []
    total = spec.normal + spec.keratoconus
    for i in range(total):
        params, turn, labels = _draw_base(spec, rng)
        group = "normal" if i < spec.normal else "keratoconus"
        if group == "keratoconus":
            dist = rng.uniform(*spec.cone_decentration_mm)
            angle = math.radians(270.0 + rng.uniform(-45, 45))
            width = rng.uniform(*spec.cone_width_mm)
            added = rng.uniform(*spec.cone_power_d)
            height = added * width * width / KERATOMETRIC
            # the cone is placed in the eye's frame: undo the turn applied afterwards
            back = math.radians(-turn)
            cx, cy = dist * math.cos(angle), dist * math.sin(angle)
            x0 = cx * math.cos(back) - cy * math.sin(back)
            y0 = cx * math.sin(back) + cy * math.cos(back)
            params.update(h0=height, bump_sign=-1.0, sigma_x=width, sigma_y=width, x0=x0, y0=y0)
            labels.update(cone_height_um=1000 * height, cone_width_mm=width,
                          cone_decentration_mm=dist, cone_added_power_d=added)
        try:
            p = PRESETS["A"].with_values(**params)
        except ValueError as exc:
            raise ValueError(f"cohort cornea {i} is outside the model: {exc}") from None
        settings = replace(base, params=p, seed=spec.seed * 100_003 + i,
                           rotate=(0.0, 0.0, float(turn)))
        tasks.append(Task(i, f"cohort[{i}]", settings, {"group": group, **labels}))
    return tasks


def roc_auc(scores: np.ndarray, positive: np.ndarray) -> float:
    """Area under the ROC curve: P(score of a positive > score of a negative), ties ½."""
    s = np.asarray(scores, dtype=float)
    y = np.asarray(positive, dtype=bool)
    pos, neg = s[y], s[~y]
    if not len(pos) or not len(neg):
        raise ValueError("the ROC needs both groups")
    greater = (pos[:, None] > neg[None, :]).sum()
    ties = (pos[:, None] == neg[None, :]).sum()
    return float((greater + 0.5 * ties) / (len(pos) * len(neg)))


def roc_curve(scores: np.ndarray, positive: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """False- and true-positive rates at every threshold, from (0, 0) to (1, 1)."""
    s = np.asarray(scores, dtype=float)
    y = np.asarray(positive, dtype=bool)
    thresholds = np.r_[np.inf, np.unique(s)[::-1]]
    tpr = np.array([(s[y] >= t).mean() for t in thresholds])
    fpr = np.array([(s[~y] >= t).mean() for t in thresholds])
    return fpr, tpr


def _folds(positive: np.ndarray, folds: int, seed: int) -> np.ndarray:
    """Stratified fold number of each item, shape (m,)."""
    rng = np.random.default_rng(seed)
    fold = np.empty(len(positive), dtype=int)
    for group in (True, False):
        idx = np.flatnonzero(positive == group)
        rng.shuffle(idx)
        fold[idx] = np.arange(len(idx)) % folds
    return fold


def knn_scores(d: np.ndarray, positive: np.ndarray, folds: int = 5, neighbours: int = 5,
               seed: int = 0) -> np.ndarray:
    """Cross-validated k-NN scores from a distance matrix, shape (m,).

    Each item is scored, with its fold held out, by the distance-weighted share of
    positives among its ``neighbours`` nearest items of the other folds (weights
    ``1 / (d + ε)``, ε a millionth of the median distance).
    """
    d = np.asarray(d, dtype=float)
    y = np.asarray(positive, dtype=bool)
    fold = _folds(y, folds, seed)
    eps = 1e-6 * (np.median(d[d > 0]) if np.any(d > 0) else 1.0)
    scores = np.empty(len(y))
    for f in range(folds):
        test = np.flatnonzero(fold == f)
        train = np.flatnonzero(fold != f)
        k = min(neighbours, len(train))
        for i in test:
            order = train[np.argsort(d[i, train], kind="stable")[:k]]
            w = 1.0 / (d[i, order] + eps)
            scores[i] = float(w @ y[order] / w.sum())
    return scores


def _feature_distances(rows: list[dict[str, str]], columns: list[str]) -> np.ndarray | None:
    try:
        x = np.array([[float(r[c]) for c in columns] for r in rows])
    except (KeyError, ValueError):
        return None
    if not np.isfinite(x).all():
        return None
    sd = x.std(axis=0)
    sd[sd == 0] = 1.0
    return distance_matrix((x - x.mean(axis=0)) / sd)


#: Baselines: the clinical summaries, by the table columns that hold them (first found).
BASELINES: dict[str, tuple[tuple[str, ...], ...]] = {
    "central K + Kmax (readouts)": (("sim_k_mean_d", "kmax_d"),),
    "central + steepest mean-curvature power": (("h_central_d", "h_p99_d"),),
    "Zernike coefficients of the elevation (j ≤ 27)":
        (tuple(f"zernike_{j}_um" for j in range(28)),),
}


def evaluate_cohort(folder: str | Path, folds: int = 5, neighbours: int = 5, seed: int = 0,
                    fields: tuple[str, ...] | None = None) -> dict[str, Any]:
    """Cross-validated ROC AUC of k-NN on each field's shape-DNA distance and on baselines.

    Writes ``DIR/cohort.json`` (the report) and ``DIR/cohort_roc.png``.

    Returns
    -------
    dict
        ``{"n_normal", "n_keratoconus", "folds", "neighbours", "auc": {name: value},
        "dna_length": {field: n}}``.

    Raises
    ------
    ValueError
        If the batch has no groups or too few surfaces of one.
    """
    batch = BatchFolder.existing(folder)
    _, table = read_table(batch.table_path)
    ok = [r for r in table if r.get("status") == "ok" and r.get("group")]
    y = np.array([r["group"] == "keratoconus" for r in ok])
    if y.sum() < folds or (~y).sum() < folds:
        raise ValueError(f"{folder}: need at least {folds} analysed surfaces of each group")
    curves: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    auc: dict[str, float] = {}
    lengths: dict[str, int] = {}
    from ..analysis import FIELDS

    for field in fields or tuple(FIELDS):
        try:
            rows, dna = load_dna(folder, field)
        except ValueError as exc:
            log.info("cohort: no %s shape-DNA (%s)", field, exc)
            continue
        keep = {r["key"] for r in rows}
        if keep != {r["key"] for r in ok}:
            continue
        name = f"shape-DNA of {field}"
        s = knn_scores(distance_matrix(dna), y, folds, neighbours, seed)
        auc[name] = roc_auc(s, y)
        curves[name] = roc_curve(s, y)
        lengths[field] = int(dna.shape[1])
    for name, options in BASELINES.items():
        for columns in options:
            d = _feature_distances(ok, list(columns))
            if d is not None:
                s = knn_scores(d, y, folds, neighbours, seed)
                auc[name] = roc_auc(s, y)
                curves[name] = roc_curve(s, y)
                break
    report = {"n_normal": int((~y).sum()), "n_keratoconus": int(y.sum()), "folds": folds,
              "neighbours": neighbours, "auc": auc, "dna_length": lengths}
    try:
        write_json(batch.path / "cohort.json", report)
        _plot_roc(batch.path / "cohort_roc.png", curves, auc, report)
    except OSError as exc:
        raise ValueError(f"cannot write into {batch.path}: {exc.strerror or exc}") from None
    return report


def _plot_roc(path: Path, curves: dict[str, tuple[np.ndarray, np.ndarray]],
              auc: dict[str, float], report: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 5.4), dpi=120)
    for i, (name, (fpr, tpr)) in enumerate(curves.items()):
        style = "--" if not name.startswith("shape-DNA") else "-"
        # wider lines first, so that curves which coincide stay visible
        ax.step(fpr, tpr, where="post", ls=style, color=f"C{i}", lw=max(1.0, 4.0 - 0.8 * i),
                label=f"{name} (AUC {auc[name]:.3f})")
    ax.plot([0, 1], [0, 1], color="0.7", lw=0.8)
    ax.set_xlabel("false-positive rate (normal called keratoconic)")
    ax.set_ylabel("true-positive rate (keratoconus found)")
    ax.set_title(f"{report['neighbours']}-NN, {report['folds']}-fold CV: "
                 f"{report['n_normal']} normal, {report['n_keratoconus']} keratoconic",
                 fontsize=10)
    ax.set_xlim(-0.01, 1.01)
    ax.set_ylim(-0.01, 1.01)
    ax.legend(loc="lower right", fontsize=8, frameon=False)
    ax.grid(alpha=0.25)
    save_png(fig, path)


def report_markdown(report: dict[str, Any]) -> str:
    """The report as a Markdown table (for the README)."""
    lines = ["| classifier input | ROC AUC |", "| --- | ---: |"]
    for name, value in report["auc"].items():
        lines.append(f"| {name} | {value:.3f} |")
    return "\n".join(lines)


