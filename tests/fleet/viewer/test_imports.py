"""Rerun stays at the edge: only the recorder, reader and viewer plumbing import it."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[3]
PACKAGES = ("planner", "agents", "sim", "fleet", "agvfleet")
# The Rerun side of telemetry: the recorder, the viewer launcher and the reader.
ALLOWED = ("fleet/viewer/rerun_", "fleet/viewer/rrd_")


def rerun_imports(path: Path) -> list[int]:
    """Line numbers where a module imports rerun (or rerun_bindings / rerun_cli)."""
    lines = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        if any(n.split(".")[0] in {"rerun", "rerun_bindings", "rerun_cli"} for n in names):
            lines.append(node.lineno)
    return lines


def test_only_the_telemetry_edge_imports_rerun() -> None:
    offenders = []
    scanned = 0
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            scanned += 1
            if rel.startswith(ALLOWED):
                continue
            offenders += [f"{rel}:{line}" for line in rerun_imports(path)]
    assert scanned > 10
    assert offenders == []


def test_the_scan_sees_imports(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("import os\nimport rerun as rr\nfrom rerun.chunk import RrdReader\n"
                     "def f():\n    import rerun_bindings\n")
    assert rerun_imports(probe) == [2, 3, 5]


def test_the_recorder_modules_do_import_rerun() -> None:
    # The allow-list is not a blanket: these are the modules that need the SDK.
    for name in ("rerun_log.py", "rerun_log_columns.py", "rerun_log_site.py", "rrd_read.py"):
        assert rerun_imports(ROOT / "fleet" / "viewer" / name), name
