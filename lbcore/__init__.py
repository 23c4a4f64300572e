"""lbcore: Laplace–Beltrami shape analysis of ocular and wavefront surfaces.

The engine behind the ``lbviewer`` window and the ``lbcore`` command line. The
public names are re-exported here; each lives in a module named for what it holds.
"""

from .analysis import FIELDS, Analysis, Settings, analyze, build_surface, load_npz
from .curvature import CurvatureEstimate, estimate_curvature
from .eigen import Eigenbasis, solve_eigenbasis
from .model import PARAM_NAMES, PRESETS, CorneaParams
from .operators import Operators, assemble
from .spectral import dna_distance, reconstruct, shape_dna, spectrum
from .surface import Surface, euler_rotation, model_surface, moved, scaled

__all__ = [
    "FIELDS",
    "PARAM_NAMES",
    "PRESETS",
    "Analysis",
    "CorneaParams",
    "CurvatureEstimate",
    "Eigenbasis",
    "Operators",
    "Settings",
    "Surface",
    "analyze",
    "assemble",
    "build_surface",
    "dna_distance",
    "estimate_curvature",
    "euler_rotation",
    "load_npz",
    "model_surface",
    "moved",
    "reconstruct",
    "scaled",
    "shape_dna",
    "solve_eigenbasis",
    "spectrum",
]
__version__ = "0.1.0"
