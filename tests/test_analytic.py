import math

import numpy as np
import pytest
from scipy.special import lpmv

from lbcore.analytic import cap_degrees, cap_eigenvalues, disc_eigenvalues, ferrers_p
from lbcore.eigen import solve_eigenbasis
from lbcore.operators import assemble
from lbcore.paper.convergence import (
    convergence_table,
    exact_area,
    exact_spectrum,
    reference_mesh,
    relative_errors,
)

THETA0 = math.asin(5.0 / 7.8)


# --------------------------------------------------------------- the Ferrers function
@pytest.mark.parametrize("m", [0, 1, 2, 5, 12])
@pytest.mark.parametrize("theta", [0.1, THETA0, 1.2, 1.5])
def test_ferrers_p_matches_the_integer_degree_legendre_functions(m, theta):
    n = np.arange(m, m + 70)
    p, _ = ferrers_p(n.astype(float), m, theta)
    # scipy's lpmv carries the Condon-Shortley sign; P_n^{-m} = (-1)^m (n-m)!/(n+m)! P_n^m
    scale = np.array([math.exp(math.lgamma(k - m + 1) - math.lgamma(k + m + 1)) for k in n])
    ref = (-1) ** m * scale * lpmv(m, n, math.cos(theta))
    np.testing.assert_allclose(p, ref, rtol=0, atol=2e-13 * np.abs(ref).max())


def test_ferrers_p_of_low_degree_in_closed_form():
    theta = np.linspace(0.05, 1.5, 7)
    for t in theta:
        p0, d0 = ferrers_p(0.0, 0, t)
        p1, d1 = ferrers_p(1.0, 1, t)
        assert p0[0] == pytest.approx(1.0) and d0[0] == pytest.approx(0.0, abs=1e-15)
        assert p1[0] == pytest.approx(math.sin(t) / 2)  # P_1^{-1} = sin(θ)/2
        assert d1[0] == pytest.approx(math.cos(t) / 2)
        ph, _ = ferrers_p(0.5, 0, t)  # P_{1/2}(cos θ) = (2/π) (2 E(sin²(θ/2)) − K(sin²(θ/2)))
        from scipy.special import ellipe, ellipk
        k2 = math.sin(t / 2) ** 2
        assert ph[0] == pytest.approx(2 / math.pi * (2 * ellipe(k2) - ellipk(k2)), rel=1e-13)


@pytest.mark.parametrize("m", [0, 1, 3, 9])
def test_ferrers_p_of_real_degree_solves_legendres_equation(m):
    nu = np.array([0.37, 2.5, 7.91, 18.25, 33.6])
    theta, h = THETA0, 1e-4
    p, dp = ferrers_p(nu, m, theta)
    pp = ferrers_p(nu, m, theta + h)[0]
    pm = ferrers_p(nu, m, theta - h)[0]
    p2, m2 = ferrers_p(nu, m, theta + 2 * h)[0], ferrers_p(nu, m, theta - 2 * h)[0]
    first = (8 * (pp - pm) - (p2 - m2)) / (12 * h)  # error O(h^4)
    np.testing.assert_allclose(first, dp, rtol=1e-8, atol=1e-9 * np.abs(dp).max())
    second = (pp - 2 * p + pm) / h**2
    residual = second + dp / math.tan(theta) + (nu * (nu + 1) - m * m / math.sin(theta) ** 2) * p
    scale = np.abs(nu * (nu + 1) * p).max() + np.abs(second).max()
    assert np.abs(residual).max() < 1e-5 * scale
    # and it agrees with scipy's lpmv at real degree (order -m)
    np.testing.assert_allclose(p, lpmv(-m, nu, math.cos(theta)), rtol=1e-11,
                               atol=1e-13 * np.abs(p).max())


def test_ferrers_p_bad_input():
    with pytest.raises(ValueError, match="order m"):
        ferrers_p(1.0, -1, 0.5)
    with pytest.raises(ValueError, match="theta"):
        ferrers_p(1.0, 0, 0.0)
    with pytest.raises(ValueError, match="degrees nu"):
        ferrers_p(-0.5, 0, 0.5)


# --------------------------------------------------------------------- the spectra
def test_hemisphere_spectrum_is_that_of_the_spherical_harmonics():
    # theta0 = pi/2: Neumann keeps Y_n^m with n + m even (n + 1 of them), Dirichlet n + m odd
    r = 5.0
    neumann = cap_eigenvalues(r, 36, "neumann", aperture=r)
    dirichlet = cap_eigenvalues(r, 36, "dirichlet", aperture=r)
    expect_n = np.concatenate([[n * (n + 1)] * (n + 1) for n in range(8)])[:36] / r**2
    expect_d = np.concatenate([[n * (n + 1)] * n for n in range(1, 9)])[:36] / r**2
    np.testing.assert_allclose(neumann, expect_n, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(dirichlet, expect_d, rtol=1e-10)


def test_cap_degrees_are_roots_with_the_right_multiplicity():
    degrees = cap_degrees(THETA0, 40, "neumann")
    assert degrees[0] == (0.0, 0)
    for nu, m in degrees[1:]:
        dp = ferrers_p(nu, m, THETA0)[1][0]
        scale = max(abs(ferrers_p(nu + 0.3, m, THETA0)[1][0]), 1e-300)
        assert abs(dp) < 1e-9 * scale
    orders = [m for _, m in degrees]
    assert all(orders.count(m) % 2 == 0 for m in set(orders) if m > 0)  # cos and sin
    # Neumann of order 0 are Dirichlet of order 1 (d/dθ P_ν = P_ν^1)
    n0 = [nu for nu, m in degrees if m == 0][1:]
    d1 = [nu for nu, m in cap_degrees(THETA0, 60, "dirichlet") if m == 1][::2]
    np.testing.assert_allclose(n0, d1[: len(n0)], rtol=1e-12)


def test_cap_spectrum_tends_to_the_disc_when_flattened():
    for boundary in ("neumann", "dirichlet"):
        flat = disc_eigenvalues(5.0, 30, boundary)
        keep = flat > 0
        gap = {rs: cap_eigenvalues(rs, 30, boundary)[keep] / flat[keep] - 1 for rs in (40, 80)}
        # the curvature lowers them (the cap is bigger than its shadow), like (a / Rs)^2
        assert np.all(gap[40] < 0) and np.all(np.abs(gap[40]) < 0.5 * 25.0 / 40**2)
        np.testing.assert_allclose(gap[40] / gap[80], 4.0, rtol=0.01)
        assert np.all(cap_eigenvalues(7.8, 30, boundary)[keep] < flat[keep])


def test_disc_spectrum_from_the_bessel_zeros():
    neu = disc_eigenvalues(5.0, 6)
    np.testing.assert_allclose(neu * 25.0, np.array([0, 1.841184, 1.841184, 3.054237, 3.054237,
                                                     3.831706]) ** 2, rtol=1e-6, atol=1e-12)
    dir_ = disc_eigenvalues(2.0, 4, "dirichlet")
    np.testing.assert_allclose(dir_ * 4.0, np.array([2.404826, 3.831706, 3.831706, 5.135622]) ** 2,
                               rtol=1e-6)


def test_spectra_bad_input():
    with pytest.raises(ValueError, match="boundary must be one of"):
        disc_eigenvalues(5.0, 3, "robin")
    with pytest.raises(ValueError, match="number of eigenvalues"):
        disc_eigenvalues(5.0, 0)
    with pytest.raises(ValueError, match="at least the aperture"):
        cap_eigenvalues(4.0, 3)
    with pytest.raises(ValueError, match="radius must be"):
        disc_eigenvalues(-1.0, 3)


# ------------------------------------------------- the FEM against the references
_SOLVED: dict = {}


def _errors(surface, boundary, grid, modes, rim="circle"):
    key = (surface, boundary, grid, modes, rim)
    if key not in _SOLVED:
        v, f = reference_mesh(surface, grid, rim)
        basis = solve_eigenbasis(assemble(v, f, boundary), modes)
        _SOLVED[key] = relative_errors(basis.values, exact_spectrum(surface, boundary, modes))
    return _SOLVED[key]


def _rms(e):
    return float(np.sqrt(np.mean(e**2)))


def _order(e_coarse, e_fine, grid_coarse, grid_fine):
    return math.log(_rms(e_coarse) / _rms(e_fine)) / math.log(grid_fine / grid_coarse)


@pytest.mark.parametrize("boundary, bound", [("neumann", 1e-3), ("dirichlet", 1.5e-3)])
def test_cap_eigenvalues_converge_at_second_order(boundary, bound):
    fine = _errors("cap", boundary, 80, 40)
    coarse = _errors("cap", boundary, 40, 40)
    assert len(fine) == (39 if boundary == "neumann" else 40)  # the Neumann 0 left out
    assert _rms(fine) <= bound
    assert _order(coarse, fine, 40, 80) >= 1.7


@pytest.mark.parametrize("boundary", ["neumann", "dirichlet"])
def test_disc_eigenvalues_within_0p3_percent_of_the_bessel_table(boundary):
    err = _errors("disc", boundary, 80, 30)
    assert np.abs(err).max() < 3e-3


def test_staircase_rim_gives_the_old_first_order_errors():
    # the check above can fail: the lattice rim is 1.4 % short of the cap's area
    fine = _errors("cap", "neumann", 80, 40, "lattice")
    coarse = _errors("cap", "neumann", 40, 40, "lattice")
    assert _rms(fine) == pytest.approx(1.33e-2, rel=0.02)
    assert _rms(fine) > 10 * 1e-3
    assert _order(coarse, fine, 40, 80) < 1.2


@pytest.mark.slow
@pytest.mark.parametrize("surface, boundary", [("cap", "neumann"), ("cap", "dirichlet"),
                                               ("disc", "neumann"), ("disc", "dirichlet")])
def test_observed_order_across_the_paper_densities(surface, boundary):
    modes = 40 if surface == "cap" else 30
    rows = convergence_table(surface, boundary, modes)
    assert [r.n_vertices for r in rows] == [5025, 20081, 45225]
    assert rows[0].order is None
    assert all(r.order >= 1.7 for r in rows[1:])
    assert rows[1].rms_rel_error <= (1e-3 if boundary == "neumann" else 1.5e-3)
    assert all(abs(r.area_error_pct) < 0.05 for r in rows[1:])
    assert all(r.min_angle_deg > 20.0 for r in rows)


def _mesh_area(grid):
    v, f = reference_mesh("disc", grid)
    p = v[f]
    return 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1).sum()


def test_convergence_table_rows_and_errors():
    rows = convergence_table("disc", "neumann", 6, grids=(10, 20), solver="arpack")
    assert [r.n_vertices for r in rows] == [317, 1257]
    assert rows[0].order is None and rows[1].order > 1.5
    assert rows[1].area_error_pct == pytest.approx(
        100 * (_mesh_area(20) / exact_area("disc") - 1), rel=1e-9)
    with pytest.raises(ValueError, match="surface must be one of cap, disc"):
        convergence_table("torus")
    with pytest.raises(ValueError, match="modes must be"):
        convergence_table("disc", modes=1)


def test_exact_cap_area():
    # 2π Rs h with the cap's height h = Rs − √(Rs² − a²)
    assert exact_area("cap") == pytest.approx(2 * math.pi * 7.8 * (7.8 - math.sqrt(7.8**2 - 25)))
