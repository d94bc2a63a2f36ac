"""Dependency direction (style.md §1): the library never imports master, slave, tools or tests."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {"master", "slave", "tools", "tests"}


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


def test_library_imports_no_process_or_tool() -> None:
    offenders = {
        str(p.relative_to(ROOT)): sorted(_imports(p) & FORBIDDEN)
        for p in (ROOT / "telerehab").rglob("*.py")
        if _imports(p) & FORBIDDEN
    }
    assert offenders == {}


def test_master_and_slave_never_import_each_other() -> None:
    for side, other in (("master", "slave"), ("slave", "master")):
        for p in (ROOT / side).rglob("*.py"):
            assert other not in _imports(p), p
