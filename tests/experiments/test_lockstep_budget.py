"""tools/lockstep_budget.py: its workers run the real trial; stand-ins replace what they name."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

TOOL = Path(__file__).resolve().parents[2] / "tools" / "lockstep_budget.py"


def _worker(parts: str, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(TOOL), "--worker", parts, "--duration-s", "0.3", *extra],
        capture_output=True, text=True, timeout=120,
    )


def test_worker_reports_the_trials_speed_as_built_and_with_stand_ins() -> None:
    for parts in ("", "prepare,finish,safety,therapist"):
        done = _worker(parts)
        assert done.returncode == 0, done.stderr
        rtf = json.loads(done.stdout.strip().splitlines()[-1])["rtf"]
        assert rtf > 0.0


def test_stand_ins_replace_the_named_parts_only() -> None:
    probe = (
        "import sys; sys.path.insert(0, sys.argv[1]); import lockstep_budget as b; "
        "from telerehab.robot.tde_impedance import TDEImpedanceController as C; "
        "from telerehab.robot.safety import SafetyLayer as S; "
        "before = (C.prepare, C.finish, S.limit_reference); b._stub(('prepare',)); "
        "print(C.prepare is not before[0], C.finish is before[1], S.limit_reference is before[2])"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe, str(TOOL.parent)], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["True", "True", "True"]
