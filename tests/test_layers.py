"""The layer rule holds and cannot be dodged.

``lint-imports`` (run by ``python3 dev.py test``) checks the contracts in pyproject.toml. These
tests check what the contracts alone cannot: that every module of ``fleet/`` is named in a
layer (a new module cannot slip between them), that every package of the repository is a
root of the contracts, that no dynamic import reaches outside its own package (the linter
does not see ``importlib.import_module``), and that the contract does break on an upward
import made inside a function.
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIG = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
PACKAGES: list[str] = CONFIG["root_packages"]


def _layer_modules() -> set[str]:
    """Every module named in the layers contract."""
    (layers,) = [c["layers"] for c in CONFIG["contracts"] if c["type"] == "layers"]
    names: set[str] = set()
    for layer in layers:
        for part in layer.replace("|", ":").split(":"):
            names.add(part.strip())
    return names


def test_every_package_of_the_repository_is_a_root_of_the_contracts() -> None:
    found = {p.parent.name for p in ROOT.glob("*/__init__.py")} - {"tests"}
    assert found == set(PACKAGES)


def test_every_module_of_fleet_is_in_a_layer() -> None:
    named = _layer_modules()
    children = {f"fleet.{p.stem}" for p in (ROOT / "fleet").glob("*.py") if p.stem != "__init__"}
    children |= {f"fleet.{p.parent.name}" for p in (ROOT / "fleet").glob("*/__init__.py")}
    assert children, "no modules found under fleet/"
    assert sorted(children - named) == []
    assert sorted(n for n in named if n.startswith("fleet.") and n not in children) == []


def _dynamic_imports(path: Path) -> tuple[bool, set[str]]:
    """Whether ``path`` calls import_module / __import__, and the dotted names of our
    packages that appear in it as string constants (what such a call could load)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    calls = False
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            func = node.func
            name = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            calls = calls or name in {"import_module", "__import__"}
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            value = node.value
            dotted = "." in value and value.replace(".", "").replace("_", "").isalnum()
            if dotted and value.split(".")[0] in PACKAGES:
                names.add(value)
    return calls, names


def test_no_dynamic_import_reaches_outside_its_own_package() -> None:
    offenders = []
    scanned = 0
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            calls, names = _dynamic_imports(path)
            if not calls:
                continue
            scanned += 1
            offenders += [f"{path.relative_to(ROOT)}: {n}" for n in sorted(names)
                          if n.split(".")[0] != package]
    assert scanned >= 3   # the lazy exports of planner and agents, the command table
    assert offenders == []


def test_the_scan_sees_a_dynamic_import(tmp_path: Path) -> None:
    probe = tmp_path / "probe.py"
    probe.write_text("import importlib\n"
                     "def f():\n    return importlib.import_module('sim.runner')\n")
    assert _dynamic_imports(probe) == (True, {"sim.runner"})


def test_the_contract_breaks_on_an_upward_import_inside_a_function(tmp_path: Path) -> None:
    for package in PACKAGES:
        shutil.copytree(ROOT / package, tmp_path / package,
                        ignore=shutil.ignore_patterns("__pycache__", "*.map", "*.png"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    lint = [str(Path(sys.executable).with_name("lint-imports")), "--no-cache"]
    kept = subprocess.run(lint, cwd=tmp_path, capture_output=True, text=True, check=False)
    assert kept.returncode == 0, kept.stdout[-2000:]
    with (tmp_path / "fleet" / "jobs.py").open("a") as f:
        f.write("\n\ndef _upward() -> object:\n    from fleet.dispatch.store import JobStore\n"
                "    return JobStore\n")
    broken = subprocess.run(lint, cwd=tmp_path, capture_output=True, text=True, check=False)
    assert broken.returncode != 0
    assert "fleet.jobs -> fleet.dispatch.store" in broken.stdout


def test_the_api_is_a_room_beside_the_dispatcher_and_the_viewer() -> None:
    (layers,) = [c["layers"] for c in CONFIG["contracts"] if c["type"] == "layers"]
    rooms = next(layer for layer in layers if "fleet.dispatch" in layer)
    assert {r.strip() for r in rooms.split("|")} == {"agents", "fleet.dispatch", "fleet.viewer",
                                                     "fleet.api"}
    edge = next(c for c in CONFIG["contracts"] if c["id"] == "http-at-the-edge")
    assert "fleet.api" not in edge["source_modules"]
    assert {"fastapi", "uvicorn"} <= set(edge["forbidden_modules"])
