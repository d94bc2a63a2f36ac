"""Confidence ellipses of a 2-D Gaussian with the χ² scaling for two degrees of freedom."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from telerehab.errors import ConfigError
from telerehab.learning.gaussian_mixture import GaussianMixtureModel

EllipseScaling = Literal["coverage", "mahalanobis"]


@dataclass(frozen=True, eq=False)
class ConfidenceEllipse:
    """The ellipse {x : (x − c)ᵀ Σ⁻¹ (x − c) ≤ ρ²} of a 2-D Gaussian N(c, Σ).

    Attributes:
        center: c, shape (2,), in the units of the two dimensions.
        semi_axes: semi-axis lengths (major, minor), shape (2,), ρ·√λ with λ the eigenvalues
            of Σ (not diameters).
        angle_rad: angle of the major axis from the first dimension's axis, in [rad], (−π, π].
        mahalanobis_radius: ρ.
        mass: probability that a sample of N(c, Σ) falls inside, P(χ²₂ ≤ ρ²) = 1 − exp(−ρ²/2).
    """

    center: NDArray[np.float64]
    semi_axes: NDArray[np.float64]
    angle_rad: float
    mahalanobis_radius: float
    mass: float

    def points(self, n_points: int = 100) -> NDArray[np.float64]:
        """Points on the boundary, for plotting.

        Args:
            n_points: number of points, ≥ 3; the first is repeated at the end.

        Returns:
            Boundary points, shape (n_points + 1, 2).
        """
        t = np.linspace(0.0, 2.0 * math.pi, max(n_points, 3) + 1)
        c, s = math.cos(self.angle_rad), math.sin(self.angle_rad)
        rot = np.array([[c, -s], [s, c]])
        local = np.stack([self.semi_axes[0] * np.cos(t), self.semi_axes[1] * np.sin(t)], axis=1)
        pts: NDArray[np.float64] = self.center + local @ rot.T  # x = c + R diag(a) [cos t, sin t]
        return pts


def gaussian_ellipse(
    mean: ArrayLike,
    covariance: ArrayLike,
    *,
    n_sigma: float = 1.0,
    scaling: EllipseScaling = "coverage",
) -> ConfidenceEllipse:
    """Confidence ellipse of a 2-D Gaussian at n·σ.

    With ``scaling="coverage"`` (default) the "n-σ ellipse" encloses the same probability as
    the 1-D interval ±nσ, p = erf(n/√2) (68.27 %, 95.45 %, 99.73 % for n = 1, 2, 3), so its
    Mahalanobis radius is ρ = √(χ²₂⁻¹(p)) = √(−2 ln(1 − p)) (1.515, 2.486, 3.439). Using one
    degree of freedom instead (ρ = n), as the ``gmr`` package does for 2-D regions, encloses
    only 1 − exp(−n²/2) (39.35 %, 86.47 %, 98.89 %). ``scaling="mahalanobis"`` gives ρ = n
    and reports that smaller mass.

    Args:
        mean: centre, shape (2,).
        covariance: covariance, shape (2, 2), symmetric positive definite.
        n_sigma: n > 0.
        scaling: ``"coverage"`` or ``"mahalanobis"``.

    Returns:
        The ellipse with its radius and enclosed probability mass.

    Raises:
        ConfigError: bad shapes, n ≤ 0, unknown scaling or a covariance that is not PD.
    """
    c = np.array(mean, dtype=np.float64)
    cov = np.array(covariance, dtype=np.float64)
    if c.shape != (2,) or cov.shape != (2, 2):
        raise ConfigError(f"need mean (2,) and covariance (2, 2), got {c.shape} and {cov.shape}")
    if not n_sigma > 0.0:
        raise ConfigError(f"n_sigma must be > 0, got {n_sigma}")
    if scaling == "coverage":
        mass = math.erf(n_sigma / math.sqrt(2.0))  # P(|N(0,1)| ≤ n)
        radius = math.sqrt(-2.0 * math.log1p(-mass))  # χ²₂ quantile: 1 − exp(−ρ²/2) = p
    elif scaling == "mahalanobis":
        radius = n_sigma
        mass = -math.expm1(-0.5 * radius * radius)  # P(χ²₂ ≤ ρ²) = 1 − exp(−ρ²/2)
    else:
        raise ConfigError(f"unknown scaling {scaling!r}. Available: coverage, mahalanobis")
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))  # ascending
    if not vals[0] > 0.0:
        raise ConfigError(f"covariance is not positive definite: eigenvalues {vals.tolist()}")
    major = vecs[:, 1]
    angle = math.atan2(float(major[1]), float(major[0]))
    # An axis has no direction: fold the angle into (−π/2, π/2].
    if angle <= -math.pi / 2 or angle > math.pi / 2:
        angle = angle - math.pi if angle > 0 else angle + math.pi
    c.setflags(write=False)
    axes = radius * np.sqrt(vals[::-1])
    axes.setflags(write=False)
    return ConfidenceEllipse(c, axes, angle, radius, mass)


def component_ellipse(
    model: GaussianMixtureModel,
    component: int,
    dims: tuple[int, int] = (0, 1),
    *,
    n_sigma: float = 1.0,
    scaling: EllipseScaling = "coverage",
) -> ConfidenceEllipse:
    """Confidence ellipse of one mixture component in a 2-D projection.

    Args:
        model: the mixture.
        component: component index in [0, K).
        dims: the two dimension indices (first is the horizontal axis).
        n_sigma: n > 0, see :func:`gaussian_ellipse`.
        scaling: see :func:`gaussian_ellipse`.

    Returns:
        The ellipse of the marginal N(μ_k[dims], Σ_k[dims, dims]).

    Raises:
        ConfigError: component or dims out of range, or as :func:`gaussian_ellipse`.
    """
    if not 0 <= component < model.n_components:
        raise ConfigError(f"component must be in [0, {model.n_components}), got {component}")
    i, j = dims
    if i == j or not (0 <= i < model.n_dims and 0 <= j < model.n_dims):
        raise ConfigError(f"dims must be two distinct indices in [0, {model.n_dims}), got {dims}")
    sel = [i, j]
    return gaussian_ellipse(
        model.means[component, sel],
        model.covariances[component][np.ix_(sel, sel)],
        n_sigma=n_sigma,
        scaling=scaling,
    )
