"""lbcore: Laplace–Beltrami shape analysis of ocular and wavefront surfaces.

The engine behind the ``lbviewer`` window and the ``lbcore`` command line. The
public names are re-exported here; each lives in a module named for what it holds.
"""

from .analysis import (
    FIELDS,
    STAGES,
    Analysis,
    Settings,
    Stage,
    analyze,
    build_surface,
    load_npz,
    stages,
)
from .curvature import CurvatureEstimate, estimate_curvature
from .eigen import Eigenbasis, solve_eigenbasis
from .fields import FIELD_INFO, field_values
from .model import PARAM_NAMES, PRESETS, CorneaParams
from .operators import Operators, assemble
from .spectral import dna_distance, reconstruct, shape_dna, spectrum
from .surface import Surface, euler_rotation, model_surface, moved, scaled

__all__ = [
    "FIELDS",
    "FIELD_INFO",
    "STAGES",
    "PARAM_NAMES",
    "PRESETS",
    "Analysis",
    "CorneaParams",
    "CurvatureEstimate",
    "Eigenbasis",
    "Operators",
    "Settings",
    "Stage",
    "Surface",
    "analyze",
    "assemble",
    "build_surface",
    "dna_distance",
    "estimate_curvature",
    "field_values",
    "euler_rotation",
    "load_npz",
    "model_surface",
    "moved",
    "reconstruct",
    "scaled",
    "shape_dna",
    "solve_eigenbasis",
    "spectrum",
    "stages",
]
__version__ = "0.1.0"
