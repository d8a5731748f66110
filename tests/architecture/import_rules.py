"""The dependency rules of the monorepo, and a checker that parses every source file's imports.

Kept separate from the tests so the rule table is the one place to read and change.
"""

from __future__ import annotations

import ast
import sys
from dataclasses import dataclass
from pathlib import Path

#: Third-party or local top-level modules each package may import (stdlib is always allowed).
ALLOWED_IMPORTS: dict[str, frozenset[str]] = {
    "superad_contracts": frozenset({"numpy"}),
    "superad_eval": frozenset({"numpy", "scipy", "shapely"}),
    "superad_scenes": frozenset({"numpy", "cv2", "shapely", "tqdm", "superad_contracts", "superad_eval"}),
    "superad_losses": frozenset({"torch", "numpy", "scipy", "superad_contracts"}),
    "superad_perception": frozenset({"torch", "numpy", "superad_contracts"}),
    "superad_planning": frozenset({"torch", "numpy", "cv2", "superad_contracts"}),
    "superad_navsim": frozenset({"numpy", "cv2", "shapely", "superad_contracts", "superad_eval"}),
}
_LOCAL = {
    "superad_contracts",
    "superad_eval",
    "superad_scenes",
    "superad_losses",
    "superad_perception",
    "superad_planning",
    "superad_navsim",
}
ALLOWED_IMPORTS["superad"] = frozenset(
    _LOCAL
    | {"torch", "numpy", "scipy", "shapely", "cv2", "lightning", "optuna", "optuna_integration", "mlflow"}
    | {"pandas", "yaml", "matplotlib", "tqdm", "sqlalchemy"}
)

#: Modules allowed in one file only: NAVSIM's (installed from its repository, not the package index) in
#: the optional agent adapter, which imports them lazily.
OPTIONAL_IMPORTS: dict[str, tuple[str, ...]] = {
    "navsim": ("src/superad/evaluation/navsim_agent.py",),
    "nuplan": ("src/superad/evaluation/navsim_agent.py",),
}

#: Where each import package's sources live, relative to the repository root.
SOURCE_DIRS: dict[str, str] = {
    "superad": "src/superad",
    "superad_contracts": "packages/contracts/src/superad_contracts",
    "superad_eval": "packages/eval/src/superad_eval",
    "superad_scenes": "packages/scenes/src/superad_scenes",
    "superad_losses": "packages/losses/src/superad_losses",
    "superad_perception": "packages/perception/src/superad_perception",
    "superad_planning": "packages/planning/src/superad_planning",
    "superad_navsim": "packages/navsim/src/superad_navsim",
}

#: Import name -> distribution name, where they differ; used to check declared dependencies.
DIST_OF_IMPORT = {
    "cv2": "opencv-python-headless",
    "yaml": "pyyaml",
    "optuna_integration": "optuna-integration",
}


@dataclass(frozen=True)
class ImportViolation:
    """One import that breaks the rules: where it is and what it imports."""

    file: Path
    line: int
    module: str

    def __str__(self) -> str:
        return f"{self.file}:{self.line} imports {self.module!r}"


def top_level_imports(path: Path) -> list[tuple[int, str]]:
    """(line, top-level module) for every absolute import in a Python file, nested ones included."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.extend((node.lineno, alias.name.split(".")[0]) for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module.split(".")[0]))
    return found


def violations(package: str, source_dir: Path) -> list[ImportViolation]:
    """Every import under source_dir that is neither stdlib, the package itself, nor allowed for it."""
    allowed = ALLOWED_IMPORTS[package] | {package}
    bad: list[ImportViolation] = []
    for path in sorted(source_dir.rglob("*.py")):
        for line, module in top_level_imports(path):
            if module in sys.stdlib_module_names or module == "__future__" or module in allowed:
                continue
            if any(path.as_posix().endswith(f) for f in OPTIONAL_IMPORTS.get(module, ())):
                continue
            bad.append(ImportViolation(path, line, module))
    return bad
