"""The packages' layers (docs/architecture.md#layers), read from the source: what each may import.

Every ``import`` and ``from ... import`` of every module counts, at any depth (a deferred import
inside a function is still a dependency), except those under ``if TYPE_CHECKING:``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
OURS = ("protocol", "mission", "vehicle_sim", "gcs", "tools", "bench")

MAY_IMPORT = {
    "protocol": set(),
    "mission": {"protocol"},
    "vehicle_sim": {"protocol", "mission"},
    "gcs": {"protocol", "mission"},
    "tools": {"protocol", "mission", "vehicle_sim", "gcs"},
}


def _type_checking_blocks(tree: ast.AST) -> set[int]:
    """ids of the nodes under ``if TYPE_CHECKING:``."""
    skipped = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skipped.update(id(n) for stmt in node.body for n in ast.walk(stmt))
    return skipped


def imported_packages(path: Path) -> set[str]:
    """The first-party packages a module imports."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    skipped = _type_checking_blocks(tree)
    found = set()
    for node in ast.walk(tree):
        if id(node) in skipped:
            continue
        if isinstance(node, ast.Import):
            found.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
    return found & set(OURS)


@pytest.mark.parametrize("package", sorted(MAY_IMPORT))
def test_a_package_imports_only_the_layers_below_it(package):
    offenders = {}
    for path in sorted((REPO / package).rglob("*.py")):
        if "_generated" in path.parts:
            continue
        bad = imported_packages(path) - MAY_IMPORT[package] - {package}
        if bad:
            offenders[str(path.relative_to(REPO))] = sorted(bad)
    assert offenders == {}


def test_the_reader_sees_deferred_and_dotted_imports(tmp_path):
    """The rule can fail: a module with a deferred import of the simulator is caught."""
    module = tmp_path / "m.py"
    module.write_text("import numpy\nfrom typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                      "    from tools.cli import main\n"
                      "def f():\n    import vehicle_sim.world as w\n    from gcs.config import tracker_setup\n")
    assert imported_packages(module) == {"vehicle_sim", "gcs"}


def test_the_foreign_test_vehicle_imports_nothing_of_ours():
    """tests/foreign_vehicle.py stands for a vehicle cooptrack did not write."""
    assert imported_packages(REPO / "tests" / "foreign_vehicle.py") == set()
