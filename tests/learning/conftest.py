"""Shared fixtures for the learning tests: seeded generators and random valid mixtures."""

from collections.abc import Callable

import numpy as np
import pytest

from telerehab.learning.gaussian_mixture import GaussianMixtureModel

RandomModel = Callable[[int, int], GaussianMixtureModel]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20240611)


def make_random_model(rng: np.random.Generator, k: int, d: int) -> GaussianMixtureModel:
    priors = rng.dirichlet(np.full(k, 2.0))
    means = rng.normal(0.0, 1.5, size=(k, d))
    a = rng.normal(0.0, 0.6, size=(k, d, d))
    covs = a @ np.swapaxes(a, 1, 2) + 0.2 * np.eye(d)
    return GaussianMixtureModel(priors, means, covs, tuple(f"x{i}" for i in range(d)), ("m",) * d)


@pytest.fixture
def random_model(rng: np.random.Generator) -> RandomModel:
    def make(k: int, d: int) -> GaussianMixtureModel:
        return make_random_model(rng, k, d)

    return make


def sample_mixture(model: GaussianMixtureModel, n: int, rng: np.random.Generator) -> np.ndarray:
    labels = rng.choice(model.n_components, size=n, p=model.priors)
    out = np.empty((n, model.n_dims))
    for k in range(model.n_components):
        idx = np.flatnonzero(labels == k)
        out[idx] = rng.multivariate_normal(model.means[k], model.covariances[k], size=idx.size)
    return out
