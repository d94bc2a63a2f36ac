"""tools/readme_figures.py: markers are found, rewritten from a source's JSON, and checked."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _tool() -> ModuleType:
    path = ROOT / "tools" / "readme_figures.py"
    spec = importlib.util.spec_from_file_location("readme_figures", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules["readme_figures"] = module
    spec.loader.exec_module(module)
    return module


def test_a_stale_figure_is_rewritten_and_reported() -> None:
    tool = _tool()
    text = ("ratio <!-- fig modality-seeds effect.ratio_mean .2f -->9.99<!-- /fig --> and "
            "<!-- fig assist rows.len -->3<!-- /fig --> rows; "
            "<!-- fig delay-sweep rows.1.stable -->True<!-- /fig -->")
    results = {"modality-seeds": {"effect": {"ratio_mean": 2.3456}},
               "assist": {"rows": [1, 2, 3]},
               "delay-sweep": {"rows": [{"stable": True}, {"stable": False}]}}
    new, changed = tool.rewrite(text, results)
    assert "effect.ratio_mean .2f -->2.35<!-- /fig -->" in new
    assert "rows.len -->3<!-- /fig -->" in new  # unchanged: not reported
    assert "rows.1.stable -->False<!-- /fig -->" in new
    assert changed == ["modality-seeds effect.ratio_mean: 9.99 -> 2.35",
                       "delay-sweep rows.1.stable: True -> False"]
    again, none = tool.rewrite(new, results)
    assert again == new and none == []


def test_a_source_not_run_leaves_its_figures_alone() -> None:
    tool = _tool()
    text = "<!-- fig assist x .1f -->1.0<!-- /fig -->"
    assert tool.rewrite(text, {}) == (text, [])


def test_a_missing_key_is_an_error_not_a_silent_pass() -> None:
    tool = _tool()
    with pytest.raises(KeyError):
        tool.rewrite("<!-- fig assist nope -->1<!-- /fig -->", {"assist": {"x": 1}})


def test_every_readme_marker_names_a_known_source() -> None:
    tool = _tool()
    markers = list(tool.MARKER.finditer((ROOT / "README.md").read_text()))
    assert {m["source"] for m in markers} <= set(tool.SOURCES)
