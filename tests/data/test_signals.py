"""SignalTable: rows in, columns out; a pickled table comes back with its rows and capacity."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from telerehab.data.signals import SignalTable
from telerehab.errors import DatasetError


def test_rows_past_the_capacity_are_dropped_and_counted() -> None:
    table = SignalTable(("time_s", "force_n"), 2)
    for k in range(3):
        table.append((k * 1e-3, float(k)))
    np.testing.assert_array_equal(table.column("force_n"), [0.0, 1.0])
    assert table.rows == 2 and table.dropped == 1


def test_a_pickled_table_keeps_its_rows_capacity_and_drops() -> None:
    table = SignalTable(("time_s", "force_n"), 5)
    for k in range(3):
        table.append((k * 1e-3, 2.0 * k))
    table.dropped = 4
    back = pickle.loads(pickle.dumps(table))
    assert back.columns == table.columns and back.rows == 3 and back.dropped == 4
    np.testing.assert_array_equal(back.column("force_n"), [0.0, 2.0, 4.0])
    back.append((3e-3, 6.0))  # room left as before: capacity 5
    back.append((4e-3, 8.0))
    back.append((5e-3, 10.0))
    assert back.rows == 5 and back.dropped == 5


def test_duplicate_columns_are_refused() -> None:
    with pytest.raises(DatasetError, match="duplicate"):
        SignalTable(("time_s", "time_s"), 1)
