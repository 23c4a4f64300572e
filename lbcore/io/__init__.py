"""Readers of measured surfaces, one module per format family (e.g. :mod:`.zernike`)."""
