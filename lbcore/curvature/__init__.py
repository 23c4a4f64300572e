"""Curvature of a triangle mesh.

The estimators (:mod:`.estimators`; Rusinkiewicz's, the paper's code, in
:mod:`.rusinkiewicz`), the monomial bases of the jet fits (:mod:`.monomials`) and the
compiled kernel of the weighted fits (:mod:`.jet_kernel`).
"""

from .estimators import (
    DEFAULT_METHOD,
    ESTIMATORS,
    CurvatureEstimate,
    auto_rings,
    edge_curvature,
    estimate_curvature,
    estimate_noise,
    igl_curvature,
    jet_curvature,
    relative_rms,
    ring_neighbourhoods,
    vertex_normals,
)
from .rusinkiewicz import max_vertex_normals, mixed_corner_areas, rusinkiewicz_curvature

__all__ = [
    "DEFAULT_METHOD",
    "ESTIMATORS",
    "CurvatureEstimate",
    "auto_rings",
    "edge_curvature",
    "estimate_curvature",
    "estimate_noise",
    "igl_curvature",
    "jet_curvature",
    "max_vertex_normals",
    "mixed_corner_areas",
    "relative_rms",
    "ring_neighbourhoods",
    "rusinkiewicz_curvature",
    "vertex_normals",
]
