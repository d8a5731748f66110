"""Code that superad-eval carries a copy of, because it installs alone (it imports no other local package),
is the same code as the original: only the module docstring may differ."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

#: (the copy in superad-eval, the original in superad-contracts), relative to the repository root.
COPIES = [
    ("packages/eval/src/superad_eval/lazy.py", "packages/contracts/src/superad_contracts/lazy.py"),
    ("packages/eval/src/superad_eval/atomic.py", "packages/contracts/src/superad_contracts/atomic.py"),
]


def _code(path: Path) -> str:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    if tree.body and isinstance(tree.body[0], ast.Expr) and isinstance(tree.body[0].value, ast.Constant):
        tree.body = tree.body[1:]  # the module docstring says where the copy lives and why
    return ast.dump(tree)


@pytest.mark.parametrize(("copy", "original"), COPIES, ids=[c for c, _ in COPIES])
def test_the_copy_is_the_original(copy: str, original: str, repo_root: Path) -> None:
    assert _code(repo_root / copy) == _code(repo_root / original), f"{copy} has drifted from {original}"


def test_a_changed_copy_is_caught(tmp_path: Path, repo_root: Path) -> None:
    changed = tmp_path / "lazy.py"
    changed.write_text((repo_root / COPIES[0][1]).read_text().replace("sorted(", "list(", 1))
    assert _code(changed) != _code(repo_root / COPIES[0][1])
