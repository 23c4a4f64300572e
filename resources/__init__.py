"""Data files shipped with lbcore (installed as ``lbcore.resources``): sample surfaces."""
