import math

import numpy as np
import pytest
from scipy.stats import chi2, norm

from telerehab.errors import ConfigError
from telerehab.learning.ellipse import component_ellipse, gaussian_ellipse

from .conftest import RandomModel

COV = np.array([[2.0, 0.9], [0.9, 0.7]])
MEAN = np.array([1.0, -2.0])


def inside_fraction(ell, rng, n=200_000) -> float:
    x = rng.multivariate_normal(MEAN, COV, size=n)
    d = x - MEAN
    m2 = np.einsum("ni,ij,nj->n", d, np.linalg.inv(COV), d)
    return float(np.mean(m2 <= ell.mahalanobis_radius**2))


@pytest.mark.parametrize(("n", "mass"), [(1.0, 0.682689), (2.0, 0.954500), (3.0, 0.997300)])
def test_coverage_ellipse_holds_the_one_dimensional_n_sigma_mass(n, mass, rng) -> None:
    ell = gaussian_ellipse(MEAN, COV, n_sigma=n)
    exact = norm.cdf(n) - norm.cdf(-n)
    np.testing.assert_allclose(ell.mass, exact, rtol=1e-12)
    np.testing.assert_allclose(ell.mass, mass, atol=1e-6)
    np.testing.assert_allclose(ell.mahalanobis_radius, np.sqrt(chi2(2).ppf(exact)), rtol=1e-9)
    np.testing.assert_allclose(inside_fraction(ell, rng), mass, atol=3e-3)


@pytest.mark.parametrize(("n", "mass"), [(1.0, 0.393469), (2.0, 0.864665), (3.0, 0.988891)])
def test_mahalanobis_ellipse_reports_its_smaller_mass(n, mass, rng) -> None:
    ell = gaussian_ellipse(MEAN, COV, n_sigma=n, scaling="mahalanobis")
    assert ell.mahalanobis_radius == n
    np.testing.assert_allclose(ell.mass, chi2(2).cdf(n * n), rtol=1e-12)
    np.testing.assert_allclose(ell.mass, mass, atol=1e-6)
    np.testing.assert_allclose(inside_fraction(ell, rng), mass, atol=3e-3)


def test_geometry_and_boundary_points() -> None:
    ell = gaussian_ellipse(MEAN, COV, n_sigma=1.0, scaling="mahalanobis")
    vals, vecs = np.linalg.eigh(COV)
    np.testing.assert_allclose(ell.semi_axes, np.sqrt(vals[::-1]), rtol=1e-12)
    major = np.array([math.cos(ell.angle_rad), math.sin(ell.angle_rad)])
    np.testing.assert_allclose(abs(major @ vecs[:, 1]), 1.0, rtol=1e-12)
    assert -math.pi / 2 < ell.angle_rad <= math.pi / 2
    pts = ell.points(64)
    d = pts - MEAN
    np.testing.assert_allclose(np.einsum("ni,ij,nj->n", d, np.linalg.inv(COV), d), 1.0, rtol=1e-10)


def test_matches_gmr_package_axes_at_unit_mahalanobis_radius() -> None:
    mvn_mod = pytest.importorskip("gmr.mvn")
    angle, width, height = mvn_mod.MVN(mean=MEAN, covariance=COV).to_ellipse(factor=1.0)
    ell = gaussian_ellipse(MEAN, COV, n_sigma=1.0, scaling="mahalanobis")
    np.testing.assert_allclose(ell.semi_axes, [width, height], rtol=1e-12)
    np.testing.assert_allclose(math.cos(2 * ell.angle_rad), math.cos(2 * angle), atol=1e-12)


def test_gmr_package_two_d_region_uses_one_degree_of_freedom(rng) -> None:
    # references.md §5: gmr's "68 %" 2-D confidence region holds 39 %.
    mvn_mod = pytest.importorskip("gmr.mvn")
    mvn = mvn_mod.MVN(mean=MEAN, covariance=COV, random_state=0)
    x = rng.multivariate_normal(MEAN, COV, size=4000)
    held = np.mean([mvn.is_in_confidence_region(p, 0.6827) for p in x])
    np.testing.assert_allclose(held, 0.3935, atol=0.03)
    ours = gaussian_ellipse(MEAN, COV, n_sigma=1.0)
    np.testing.assert_allclose(inside_fraction(ours, rng), 0.6827, atol=3e-3)


def test_component_ellipse_projects(random_model: RandomModel) -> None:
    model = random_model(3, 4)
    ell = component_ellipse(model, 2, (3, 1), n_sigma=2.0)
    ref = gaussian_ellipse(
        model.means[2, [3, 1]], model.covariances[2][np.ix_([3, 1], [3, 1])], n_sigma=2.0
    )
    np.testing.assert_allclose(ell.center, ref.center, rtol=0)
    np.testing.assert_allclose(ell.semi_axes, ref.semi_axes, rtol=1e-14)
    with pytest.raises(ConfigError, match="component must be in"):
        component_ellipse(model, 3)
    with pytest.raises(ConfigError, match="distinct indices"):
        component_ellipse(model, 0, (1, 1))


def test_bad_arguments() -> None:
    with pytest.raises(ConfigError, match="n_sigma"):
        gaussian_ellipse(MEAN, COV, n_sigma=0.0)
    with pytest.raises(ConfigError, match="Available: coverage, mahalanobis"):
        gaussian_ellipse(MEAN, COV, scaling="chi1")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="positive definite"):
        gaussian_ellipse(MEAN, [[1.0, 2.0], [2.0, 1.0]])
    with pytest.raises(ConfigError, match="need mean"):
        gaussian_ellipse([0.0, 0.0, 0.0], COV)
