"""tools/lockstep_instructions.py: its children run the real workloads; counts are read right."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parents[2] / "tools" / "lockstep_instructions.py"
_SPEC = importlib.util.spec_from_file_location("lockstep_instructions", TOOL)
assert _SPEC is not None and _SPEC.loader is not None
tool = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(tool)

CALLGRIND_TAIL = """==2901==
==2901== Events    : Ir
==2901== Collected : 2840854464
==2901==
==2901== I   refs:      2,840,854,464
"""


def test_reads_the_count_callgrind_prints_at_exit() -> None:
    assert tool.collected_instructions(CALLGRIND_TAIL) == 2_840_854_464


def test_a_log_without_the_count_names_how_it_ended() -> None:
    with pytest.raises(ValueError, match=r"(?s)no .Collected : N. line.*Killed"):
        tool.collected_instructions("==1== Command: python\nKilled\n")


def test_per_tick_is_the_difference_over_the_ticks_between() -> None:
    assert tool.per_tick(1_000, 5_000, 100, 300) == 20.0
    with pytest.raises(ValueError, match="not more than"):
        tool.per_tick(1_000, 5_000, 300, 300)
    with pytest.raises(ValueError, match="fewer than the short"):
        tool.per_tick(5_000, 1_000, 100, 300)


@pytest.mark.parametrize("workload", tool.WORKLOADS)
def test_each_child_runs_its_workload_for_the_ticks_asked(workload: str) -> None:
    done = subprocess.run(
        [sys.executable, str(TOOL), "--child", workload, "--duration-s", "0.2"],
        capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["ticks"] == 200
    if workload == "pair":
        assert result["rtf"] > 0.0
