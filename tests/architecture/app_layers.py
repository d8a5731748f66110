"""The layering rule inside the app (``src/superad``): data <- modeling <- evaluation <- training/commands.

A module may import the ``superad`` modules of its own layer and of the layers below it, never above:
scene data knows nothing of the model, the model nothing of how it is scored, and the scoring nothing of
how a run is trained or which command asked. Kept apart from the package import table
(``import_rules.py``) because it is about the app's own folders, not about distributions.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from pathlib import Path

#: Bottom to top: each layer lists the ``superad`` modules (dotted prefixes) it is made of.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("foundation", ("superad", "superad.config", "superad.paths", "superad.tracking")),
    ("data", ("superad.scene_data",)),
    ("modeling", ("superad.modeling", "superad.lightning_module")),
    ("evaluation", ("superad.evaluation",)),
    (
        "training",
        (
            "superad.training",
            "superad.resume_state",
            "superad.run_folder",
            "superad.commands",
            "superad.sweeps",
            "superad.cli",
        ),
    ),
)


def layer_of(module: str) -> int:
    """Index in ``LAYERS`` of a ``superad`` module (the longest matching prefix wins)."""
    best: tuple[int, int] | None = None
    for index, (_, prefixes) in enumerate(LAYERS):
        for prefix in prefixes:
            if module == prefix or module.startswith(prefix + "."):
                if best is None or len(prefix) > best[0]:
                    best = (len(prefix), index)
    if best is None:
        raise KeyError(f"{module!r} is in no layer of tests/architecture/app_layers.py:LAYERS; add it")
    return best[1]


def module_name(path: Path, src_root: Path) -> str:
    """``src/superad/a/b.py`` -> ``superad.a.b`` (a package's ``__init__.py`` is the package itself)."""
    parts = list(path.relative_to(src_root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def superad_imports(path: Path) -> list[tuple[int, str]]:
    """(line, dotted module) of every absolute ``superad`` import in a file, nested ones included."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        else:
            continue
        found.extend((node.lineno, n) for n in names if n == "superad" or n.startswith("superad."))
    return found


@dataclass(frozen=True)
class LayerViolation:
    """An import from a module into a layer above its own."""

    file: Path
    line: int
    importer: str
    imported: str

    def __str__(self) -> str:
        low, high = LAYERS[layer_of(self.importer)][0], LAYERS[layer_of(self.imported)][0]
        return f"{self.file}:{self.line}: {self.importer} ({low}) imports {self.imported} ({high})"


def layer_violations(src_root: Path) -> list[LayerViolation]:
    """Every import under ``src_root/superad`` that points to a higher layer."""
    bad: list[LayerViolation] = []
    for path in sorted((src_root / "superad").rglob("*.py")):
        importer = module_name(path, src_root)
        for line, imported in superad_imports(path):
            if layer_of(imported) > layer_of(importer):
                bad.append(LayerViolation(path, line, importer, imported))
    return bad
