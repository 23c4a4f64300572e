"""The monomial bases of the jet fits, shared by the numpy and the compiled paths."""

from __future__ import annotations

import numpy as np

__all__ = ["EXPONENTS", "RIDGE"]

#: Tikhonov weight on the cubic and higher coefficients, relative to the mean
#: diagonal of the normal equations.
RIDGE = 1e-6

#: The exponents ``(a, c)`` of ``u^a v^c``, ordered by total degree and, within a
#: degree, by falling power of ``u`` (1; u, v; u², uv, v²; …), for degrees 2 to 5.
EXPONENTS = {
    d: (np.array([a for t in range(d + 1) for a in range(t, -1, -1)]),
        np.array([t - a for t in range(d + 1) for a in range(t, -1, -1)]))
    for d in range(2, 6)
}
