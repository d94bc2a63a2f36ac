import numpy as np
import pytest

from telerehab.learning.encodings import state_based, time_based
from telerehab.learning.errors import TrainingDataError


def test_state_based_stacks_position_and_velocity() -> None:
    x = [np.array([0.0, 0.1, 0.2]), np.array([0.0, 0.2])]
    v = [np.array([1.0, 1.0, 0.0]), np.array([2.0, 0.0])]
    enc = state_based(x, v)
    np.testing.assert_array_equal(
        enc.data, [[0.0, 1.0], [0.1, 1.0], [0.2, 0.0], [0.0, 2.0], [0.2, 0.0]]
    )
    assert enc.dim_names == ("position", "velocity") and enc.units == ("m", "m/s")
    assert enc.lengths == (3, 2)
    parts = enc.demos()
    assert [p.shape for p in parts] == [(3, 2), (2, 2)]


def test_state_based_multi_dimensional_positions() -> None:
    x = [np.zeros((4, 2))]
    v = [np.ones((4, 2))]
    enc = state_based(x, v, position_unit="rad")
    assert enc.data.shape == (4, 4)
    assert enc.dim_names == ("position_0", "position_1", "velocity_0", "velocity_1")
    assert enc.units == ("rad", "rad", "rad/s", "rad/s")


def test_time_based_uses_time_since_start() -> None:
    t = [np.array([10.0, 10.5, 11.0]), np.array([3.0, 3.25])]
    x = [np.array([0.0, 0.1, 0.3]), np.array([0.0, 0.05])]
    enc = time_based(t, x)
    np.testing.assert_allclose(
        enc.data, [[0.0, 0.0], [0.5, 0.1], [1.0, 0.3], [0.0, 0.0], [0.25, 0.05]], rtol=0, atol=0
    )
    assert enc.dim_names == ("time", "position") and enc.units == ("s", "m")


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: state_based([np.zeros(3)], [np.zeros(2)]), "3 samples"),
        (lambda: state_based([np.zeros(3)], []), "same non-zero number"),
        (lambda: state_based([np.zeros((2, 2, 2))], [np.zeros(2)]), r"shape \(T,\)"),
        (lambda: state_based([np.array([0.0, np.nan])], [np.zeros(2)]), "non-finite"),
        (lambda: time_based([np.array([0.0, 0.0])], [np.zeros(2)]), "strictly increasing"),
        (lambda: time_based([np.zeros((2, 2))], [np.zeros(2)]), r"times_s\[0\] must have shape"),
        (
            lambda: state_based([np.zeros(2), np.zeros((2, 2))], [np.zeros(2), np.zeros((2, 2))]),
            "same positions/velocities width",
        ),
    ],
)
def test_errors(call, message) -> None:
    with pytest.raises(TrainingDataError, match=message):
        call()
