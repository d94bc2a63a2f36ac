"""Per-Gaussian WLS stiffness (seed 002): known springs are recovered; eq. (5) and (6) hold."""

from pathlib import Path

import numpy as np
import pytest

from telerehab.errors import ModelFileError
from telerehab.learning.force_gmr import fit_force_gmr, load_force_gmr, save_force_gmr
from telerehab.learning.gaussian_mixture import GaussianMixtureModel
from telerehab.learning.stiffness import (
    METHOD_SPECS,
    METHODS,
    ForceDemo,
    StiffnessConfig,
    StiffnessModel,
    fit_stiffness,
    load_stiffness,
    responsibilities,
    save_stiffness,
    wls_stiffness,
)


def test_wls_recovers_known_stiffness_per_component_and_axis(rng: np.random.Generator) -> None:
    k_true = np.array([[120.0, 30.0, 800.0], [45.0, 600.0, 5.0]])  # (K = 2, P = 3) [N/m]
    n = 4000
    lever = rng.uniform(0.01, 0.3, size=(n, 3))
    owner = rng.integers(0, 2, n)
    weights = np.eye(2)[owner] * 0.98 + 0.01  # mostly one component, a little of the other
    force = lever * k_true[owner] + rng.normal(0.0, 0.05, size=(n, 3))
    # With soft weights the other component's points leak in; weigh them out for the check.
    hard = np.eye(2)[owner]
    k, c = wls_stiffness(lever, force, hard, affine=False)
    np.testing.assert_allclose(k, k_true, rtol=0.01)
    assert np.all(c == 0.0)
    k_soft, _ = wls_stiffness(lever, force, weights, affine=False)
    assert np.all(np.isfinite(k_soft))
    offset = np.array([[2.0, -1.0, 0.5], [0.0, 3.0, -2.0]])
    k_aff, c_aff = wls_stiffness(lever, force + offset[owner], hard, affine=True)
    np.testing.assert_allclose(k_aff, k_true, rtol=0.01)
    np.testing.assert_allclose(c_aff, offset, atol=0.02)


def test_wls_is_the_closed_form_on_a_hand_computed_case() -> None:
    lever = np.array([[0.1], [0.2], [0.3]])
    force = np.array([[1.0], [2.5], [2.9]])
    w = np.array([[1.0], [2.0], [1.0]]) / 4.0
    k, _ = wls_stiffness(lever, force, w, affine=False)
    expected = (0.1 * 1.0 * 0.25 + 0.2 * 2.5 * 0.5 + 0.3 * 2.9 * 0.25) / (
        0.01 * 0.25 + 0.04 * 0.5 + 0.09 * 0.25
    )
    assert k[0, 0] == pytest.approx(expected, rel=1e-12)


def _two_region_demos(rng: np.random.Generator) -> tuple[list[ForceDemo], list[ForceDemo]]:
    """Springs towards x_f = 0.25 m: 60 N/m below 0.12 m and 200 N/m above, assisted; 20 N/m
    everywhere unassisted."""
    demos_a, demos_n = [], []
    for _ in range(3):
        x = np.sort(rng.uniform(0.0, 0.25, 600))[:, None]
        k_a = np.where(x < 0.12, 60.0, 200.0)
        demos_a.append(ForceDemo(x, k_a * (0.25 - x), np.array([0.25])))
        xn = np.sort(rng.uniform(0.0, 0.25, 600))[:, None]
        demos_n.append(ForceDemo(xn, 20.0 * (0.25 - xn), np.array([0.2])))
    return demos_a, demos_n


def test_therapist_stiffness_is_assisted_minus_unassisted(rng: np.random.Generator) -> None:
    demos_a, demos_n = _two_region_demos(rng)
    model = fit_stiffness(demos_a, demos_n, StiffnessConfig(n_components=6, method="plain"))
    np.testing.assert_array_equal(model.k_therapist, model.k_assisted - model.k_unassisted)
    assert model.goal_m[0] == pytest.approx(0.25)  # the mean end of the assisted demonstrations
    np.testing.assert_allclose(model.k_unassisted, 20.0, rtol=1e-9)
    low = model.gmm.means[:, 0] < 0.08
    high = model.gmm.means[:, 0] > 0.17
    np.testing.assert_allclose(model.k_therapist[low], 40.0, rtol=0.05)
    np.testing.assert_allclose(model.k_therapist[high], 180.0, rtol=0.05)


def test_reproduced_force_is_equation_6() -> None:
    gmm = GaussianMixtureModel(
        np.array([0.5, 0.5]), np.array([[0.05], [0.2]]), np.array([[[0.01**2]], [[0.02**2]]]),
        ("position",), ("m",),
    )
    z = np.zeros((2, 1))
    model = StiffnessModel(gmm, np.array([0.25]), z, z, np.array([[100.0], [300.0]]), z, z,
                           np.array([[0.0], [0.0]]), "plain", 60.0)
    x = np.array([[0.05], [0.12], [0.2]])
    w = responsibilities(gmm, x)
    expected = (0.25 - x[:, 0]) * (w[:, 0] * 100.0 + w[:, 1] * 300.0)
    np.testing.assert_allclose(model.force_n(x)[:, 0], expected, rtol=1e-12)
    # Hand-computed: at the first component's mean its weight is ~1: 100 × 0.2 = 20 N.
    assert model.force_n(np.array([[0.05]]))[0, 0] == pytest.approx(20.0, rel=1e-6)
    for xi in x[:, 0]:
        assert model.force_one(float(xi)) == pytest.approx(model.force_n(np.array([[xi]]))[0, 0],
                                                           rel=1e-12)
    # The per-tick fast path and the batch agree where the bound is active too, both signs.
    strong = StiffnessModel(gmm, np.array([0.25]), z, z, np.array([[1e4], [-1e4]]), z, z, z,
                            "plain", 60.0)
    for xi in (0.0, 0.05, 0.2, 0.24):
        assert strong.force_one(xi) == pytest.approx(strong.force_n(np.array([[xi]]))[0, 0],
                                                     abs=1e-9)


def test_a_stiffness_model_round_trips_and_bad_files_are_refused(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    demos_a, demos_n = _two_region_demos(rng)
    model = fit_stiffness(demos_a, demos_n, StiffnessConfig(n_components=4))
    path = save_stiffness(tmp_path / "k.npz", model)
    loaded = load_stiffness(path)
    np.testing.assert_array_equal(loaded.k_therapist, model.k_therapist)
    np.testing.assert_array_equal(loaded.c_therapist, model.c_therapist)
    assert loaded.method == "affine" and loaded.goal_m[0] == model.goal_m[0]
    path.write_bytes(path.read_bytes()[:300])
    with pytest.raises(ModelFileError, match="k.npz"):
        load_stiffness(path)


GOAL = 0.25


def _demos(rng: np.random.Generator, assisted_force, unassisted_force) -> tuple[list[ForceDemo],
                                                                               list[ForceDemo]]:
    """Three assisted and three unassisted demonstrations over the travel, forces from x."""
    a, n = [], []
    for _ in range(3):
        x = np.sort(rng.uniform(0.0, GOAL, 800))[:, None]
        a.append(ForceDemo(x, assisted_force(x) + rng.normal(0, 0.05, x.shape),
                           np.array([GOAL])))
        xn = np.sort(rng.uniform(0.0, GOAL, 800))[:, None]
        n.append(ForceDemo(xn, unassisted_force(xn) + rng.normal(0, 0.05, xn.shape),
                           np.array([0.2])))
    return a, n


def test_an_offset_fit_recovers_an_affine_therapist_the_plain_fit_cannot(
    rng: np.random.Generator,
) -> None:
    """f_T = 60 (x_f − x) + 6 N: it holds 6 N at the goal, which K (x_f − x) cannot."""
    def f_na(x):
        return 40.0 * (GOAL - x) - 5.0

    def f_t(x):
        return 60.0 * (GOAL - x) + 6.0

    demos = _demos(rng, lambda x: f_na(x) + f_t(x), f_na)
    probe = np.array([[0.05], [0.15], [0.245]])
    errors = {}
    for method in ("plain", "offset"):
        model = fit_stiffness(*demos, StiffnessConfig(n_components=6, method=method))
        errors[method] = np.abs(model.force_n(probe) - f_t(probe))[:, 0]
    assert errors["offset"].max() < 0.3
    assert errors["plain"][-1] > 3.0  # near the goal the lever arm is too short


def test_only_the_total_force_is_bounded_never_k_t(rng: np.random.Generator) -> None:
    """A therapist who resists (assisted stiffer the wrong way): K_T < 0 is kept as fitted."""
    def f_na(x):
        return 40.0 * (GOAL - x)

    demos = _demos(rng, lambda x: 25.0 * (GOAL - x), f_na)
    x = np.array([[0.05], [0.15]])
    forces = {}
    for method in METHODS:
        model = fit_stiffness(*demos, StiffnessConfig(n_components=4, method=method))
        np.testing.assert_allclose(model.k_therapist, model.k_assisted - model.k_unassisted)
        assert np.median(model.k_therapist) < -10.0, method  # not clipped to >= 0
        if method == "plain":
            np.testing.assert_allclose(model.k_therapist, -15.0, rtol=0.05)
        forces[method] = model.force_n(x)[:, 0]
    for method, spec in METHOD_SPECS.items():
        if spec.assist_only:
            assert np.all(forces[method] == 0.0), method
        else:  # it resists, about −15 N/m × the lever arm
            np.testing.assert_allclose(forces[method], -15.0 * (GOAL - x[:, 0]), rtol=0.1)


def test_the_force_gmr_baseline_recovers_a_force_no_spring_gives(
    tmp_path: Path, rng: np.random.Generator
) -> None:
    """f_T a bump over the travel, zero at both ends: GMR(F|x) difference recovers it."""
    def f_na(x):
        return 40.0 * (GOAL - x) - 40.0 * x

    def f_t(x):
        return 12.0 * np.sin(np.pi * x / GOAL) ** 2

    demos = _demos(rng, lambda x: f_na(x) + f_t(x), f_na)
    model = fit_force_gmr(*demos, n_components=8, max_force_n=60.0, seed=0)
    x = np.linspace(0.02, 0.23, 30)[:, None]
    np.testing.assert_allclose(model.force_n(x), f_t(x), atol=1.0)
    for xi in x[::7, 0]:
        assert model.force_one(float(xi)) == pytest.approx(
            model.force_n(np.array([[xi]]))[0, 0], abs=1e-9)
    save_force_gmr(tmp_path, model)
    loaded = load_force_gmr(tmp_path)
    np.testing.assert_array_equal(loaded.force_n(x), model.force_n(x))
    (tmp_path / "force_gmr_unassisted.npz").write_bytes(
        (tmp_path / "force_gmr_assisted.npz").read_bytes())
    with pytest.raises(ModelFileError, match="unassisted"):
        load_force_gmr(tmp_path)
