"""docs/reliability.md and tests/reliability agree: every test the table names exists, every test is named."""

from __future__ import annotations

import ast
import re
from pathlib import Path

HERE = Path(__file__).resolve().parent
CATALOGUE = HERE.parents[1] / "docs" / "reliability.md"


def _tests_here() -> set[str]:
    found = set()
    for path in sorted(HERE.glob("test_*.py")):
        if path.name == Path(__file__).name:
            continue
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.FunctionDef) and node.name.startswith("test_"):
                found.add(f"{path.name}::{node.name}")
    return found


def _tests_listed() -> set[str]:
    cells = re.findall(r"`(test_\w+\.py::test_\w+)(?:\[[^\]]*\])?`", CATALOGUE.read_text())
    return set(cells)


def test_the_catalogue_lists_exactly_the_reliability_tests() -> None:
    here, listed = _tests_here(), _tests_listed()
    assert listed - here == set(), "docs/reliability.md names tests that do not exist"
    assert here - listed == set(), "tests/reliability has tests that docs/reliability.md does not list"
