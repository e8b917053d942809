"""The layout's import rules (issue 15), from the ``ast`` of every module.

* ``simrobot/`` (the robot) imports nothing of the controller, the dashboard or the tools;
* the shared interface (``liptrack/`` but its tools) imports none of the services or tools;
* the paper's layers and motion import no I/O library;
* nothing under ``controller/`` imports the tools or the dashboard.

Imports inside functions count: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOOLS = ("liptrack.lab", "liptrack.session", "liptrack.cli", "liptrack.__main__")
SERVICES = ("controller", "simrobot", "dashboard")
IO_LIBS = ("zenoh", "mujoco", "viser", "mcap", "foxglove")
PAPER = ("controller.estimation", "controller.posture_force", "controller.com_zmp", "controller.motion")
PAPER_TOP = ("controller.stabilizer", "controller.params")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path) -> list[tuple[int, list[str]]]:
    """(line, names) of every import statement in the file, relative ones
    resolved: for ``from a.b import c`` the names are ``a.b`` and ``a.b.c``
    (``c`` may be a module)."""
    name = module_name(path)
    pkg = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out: list[tuple[int, list[str]]] = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, [a.name]) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(pkg[: len(pkg) - node.level + 1] + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            out.append((node.lineno, [base, *(f"{base}.{a.name}" for a in node.names)]))
    return out


def modules(*packages: str) -> list[Path]:
    return sorted(p for pkg in packages for p in (ROOT / pkg).rglob("*.py"))


def under(mod: str, prefixes: tuple[str, ...]) -> bool:
    return any(mod == p or mod.startswith(p + ".") for p in prefixes)


def is_tool(path: Path) -> bool:
    return under(module_name(path), TOOLS)


def breaks(paths: list[Path], forbidden: tuple[str, ...]) -> list[str]:
    out = []
    for p in paths:
        for line, names in imports_of(p):
            bad = [m for m in names if under(m, forbidden)]
            if bad:
                out.append(f"{p.relative_to(ROOT)}:{line} imports {bad[0]}")
    return out


def test_the_packages_exist():
    """The rules below would pass vacuously on an empty tree."""
    for pkg in ("liptrack", "liptrack/lab", "liptrack/session", "liptrack/cli", *[p.replace(".", "/") for p in PAPER]):
        assert (ROOT / pkg / "__init__.py").is_file(), pkg
    assert len(modules("simrobot")) >= 5 and len(modules(*[p.replace(".", "/") for p in PAPER])) >= 15


def test_simrobot_imports_no_controller_dashboard_or_tools():
    assert breaks(modules("simrobot"), ("controller", "dashboard", *TOOLS)) == []


def test_shared_interface_imports_no_service_or_tool():
    shared = [p for p in modules("liptrack") if not is_tool(p)]
    assert {module_name(p) for p in shared} >= {"liptrack.wire", "liptrack.config", "liptrack.net", "liptrack.router"}
    assert breaks(shared, (*SERVICES, *TOOLS)) == []


def test_paper_layers_and_motion_import_no_io_library():
    paths = modules(*[p.replace(".", "/") for p in PAPER]) + [ROOT / (m.replace(".", "/") + ".py") for m in PAPER_TOP]
    assert breaks(paths, IO_LIBS) == []


def test_controller_imports_no_tool_or_dashboard():
    assert breaks(modules("controller"), ("dashboard", *TOOLS)) == []


@pytest.mark.parametrize("path", modules("liptrack/cli") + [ROOT / s / "cli.py" for s in SERVICES], ids=module_name)
def test_cli_modules_are_small(path):
    """The CLI is a thin dispatcher: each command family in its own module."""
    assert len(path.read_text().splitlines()) <= 300


def test_the_checker_sees_a_break(tmp_path, monkeypatch):
    """The checker itself: lazy and relative imports of a forbidden package are caught."""
    monkeypatch.setattr("test_layout.ROOT", tmp_path)
    (tmp_path / "simrobot").mkdir()
    probe = tmp_path / "simrobot" / "probe.py"
    probe.write_text("def f():\n    from controller.stabilizer import Stabilizer\n    from . import constants\n")
    assert breaks([probe], ("controller",)) == ["simrobot/probe.py:2 imports controller.stabilizer"]
    assert breaks([probe], ("simrobot.constants",)) == ["simrobot/probe.py:3 imports simrobot.constants"]
    assert breaks([probe], ("dashboard",)) == []
