"""Dependency direction (style.md §1): the library never imports master, slave, tools or tests;
rerun-sdk is imported only by ``telerehab.viz``, a leaf the numeric core never imports."""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FORBIDDEN = {"master", "slave", "tools", "tests"}
VIZ = ROOT / "telerehab" / "viz"
VIZ_FREE = ("config", "data", "link", "robot", "security", "teleoperator", "timing", "errors.py",
            "passivity.py", "seeding.py")
"""Parts of the library that must work without visualisation: they never import telerehab.viz."""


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
        files = list((ROOT / side).rglob("*.py"))
        assert sum(len(p.read_text().splitlines()) for p in files) > 60  # a program, not a shell
        for p in files:
            assert other not in _imports(p), p


def test_the_robot_and_the_teleoperator_never_import_each_other() -> None:
    for side, other in (("robot", "teleoperator"), ("teleoperator", "robot")):
        files = list((ROOT / "telerehab" / side).rglob("*.py"))
        assert len(files) >= 5
        offenders = sorted(
            str(p.relative_to(ROOT))
            for p in files
            if any(m.startswith(f"telerehab.{other}") for m in _modules(p))
        )
        assert offenders == [], offenders


def _modules(path: Path) -> set[str]:
    """Full dotted names of every absolute import in a file (also inside functions)."""
    tree = ast.parse(path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_only_the_viz_package_imports_rerun() -> None:
    offenders = sorted(
        str(p.relative_to(ROOT))
        for p in (ROOT / "telerehab").rglob("*.py")
        if VIZ not in p.parents and {"rerun", "rerun_bindings"} & _imports(p)
    )
    assert offenders == []
    assert any("rerun" in _imports(p) for p in VIZ.rglob("*.py"))  # the check can fail


def test_the_numeric_core_never_imports_viz() -> None:
    core = [ROOT / "telerehab" / part for part in VIZ_FREE]
    files = [f for c in core for f in ([c] if c.is_file() else c.rglob("*.py"))]
    assert len(files) > 20
    offenders = sorted(
        str(p.relative_to(ROOT))
        for p in files
        if any(m == "telerehab.viz" or m.startswith("telerehab.viz.") for m in _modules(p))
    )
    assert offenders == []
