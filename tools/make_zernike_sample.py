"""Write the shipped Zernike coefficient sample, ``resources/samples/wavefront.zer``.

A typical keratoconic-looking ocular wavefront over a 3 mm pupil radius (6 mm
pupil): defocus, with-the-rule astigmatism, vertical coma, spherical aberration
and a little trefoil, in µm (OSA/ANSI, unit RMS). Run from the repository root::

    python tools/make_zernike_sample.py
"""

from __future__ import annotations

from pathlib import Path

from lbcore.io.zernike import write
from lbcore.zernike import CONVENTION, nm_to_j

#: (n, m) -> µm
TERMS = {
    (2, 0): 1.20,     # defocus
    (2, 2): -0.45,    # astigmatism 0/90
    (2, -2): 0.18,    # oblique astigmatism
    (3, -1): -0.62,   # vertical coma
    (3, 1): 0.11,     # horizontal coma
    (3, -3): 0.09,    # trefoil
    (4, 0): 0.21,     # spherical aberration
    (4, 2): -0.05,    # secondary astigmatism
    (5, -1): -0.04,   # secondary coma
    (6, 0): 0.015,    # secondary spherical
}
PUPIL_RADIUS_MM = 3.0


def main() -> None:
    """Write the sample and print its path."""
    out = Path(__file__).resolve().parents[1] / "resources" / "samples" / "wavefront.zer"
    coefficients = {nm_to_j(n, m): c for (n, m), c in TERMS.items()}
    write(out, coefficients, PUPIL_RADIUS_MM,
          comment=f"lbcore sample wavefront, written by tools/make_zernike_sample.py\n"
                  f"{CONVENTION}")
    print(out)


if __name__ == "__main__":
    main()
