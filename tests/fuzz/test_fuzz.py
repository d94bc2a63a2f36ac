"""Property-based fuzzing, small runs: no input makes a decoder or loader crash.

The same targets run for 100,000+ inputs each in ``tools/fuzz.py``. A failure here prints the
smallest input hypothesis found; add it to the product's own tests when fixing the bug.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings

from .targets import TARGETS, Target

_SMALL = settings(
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                           HealthCheck.data_too_large],
)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folders = {}
    for target in TARGETS:
        folder = tmp_path_factory.mktemp(f"fuzz-{target.name}")
        if target.prepare is not None:
            target.prepare(folder)
        folders[target.name] = folder
    return folders


def _target(name: str) -> Target:
    return next(t for t in TARGETS if t.name == name)


@_SMALL
@given(data=_target("codec").inputs)
def test_the_message_decoders_raise_only_message_errors(
    data: Any, scratch: dict[str, Path]
) -> None:
    _target("codec").run(data, scratch["codec"])


@_SMALL
@given(case=_target("config").inputs)
def test_the_config_loaders_raise_only_config_errors(case: Any, scratch: dict[str, Path]) -> None:
    _target("config").run(case, scratch["config"])


@_SMALL
@given(data=_target("model").inputs)
def test_the_model_loader_raises_only_model_file_errors(
    data: Any, scratch: dict[str, Path]
) -> None:
    _target("model").run(data, scratch["model"])


@settings(_SMALL, max_examples=150)
@given(edits=_target("dataset").inputs)
def test_the_dataset_reader_raises_only_dataset_errors(
    edits: Any, scratch: dict[str, Path]
) -> None:
    _target("dataset").run(edits, scratch["dataset"])


def test_the_dataset_template_has_every_kind_of_episode(scratch: dict[str, Path]) -> None:
    from telerehab.data import Dataset

    from .targets import DATASET_TEMPLATE

    statuses = sorted(i.status for i in Dataset.open(scratch["dataset"] / DATASET_TEMPLATE,
                                                     recover=False).episodes())
    assert statuses == ["complete", "incomplete", "recording"]
