"""Inside the app, imports point down the layers only (scene_data never imports evaluation, and so on)."""

from __future__ import annotations

from pathlib import Path

from tests.architecture.app_layers import LAYERS, layer_of, layer_violations


def test_app_imports_point_down_the_layers(repo_root: Path) -> None:
    bad = layer_violations(repo_root / "src")
    order = " <- ".join(name for name, _ in LAYERS)
    assert not bad, f"the app's layers are {order}; offenders:\n" + "\n".join(map(str, bad))


def test_every_app_module_has_a_layer(repo_root: Path) -> None:
    src = repo_root / "src"
    for path in (src / "superad").rglob("*.py"):
        layer_of(".".join(path.relative_to(src).with_suffix("").parts))  # raises for an unplaced module


def test_every_app_folder_is_a_package(repo_root: Path) -> None:
    root = repo_root / "src" / "superad"
    folders = [p for p in root.rglob("*") if p.is_dir() and p.name != "__pycache__" and any(p.glob("*.py"))]
    missing = [str(p.relative_to(root)) for p in [root, *folders] if not (p / "__init__.py").is_file()]
    assert not missing, f"src/superad folders without an __init__.py: {missing}"


def test_checker_catches_data_importing_evaluation(tmp_path: Path) -> None:
    """The guard must fail on the arrow it exists to forbid, also inside a function, and pass the rest."""
    pkg = tmp_path / "superad" / "scene_data"
    pkg.mkdir(parents=True)
    (tmp_path / "superad" / "__init__.py").write_text("")
    (pkg / "__init__.py").write_text("")
    (pkg / "ok.py").write_text("from superad.config import SuperADConfig\nimport superad.paths\n")
    (pkg / "bad.py").write_text("def f():\n    from superad.evaluation.protocol import score_predictions\n")
    bad = layer_violations(tmp_path)
    assert [(v.file.name, v.line, v.imported) for v in bad] == [("bad.py", 2, "superad.evaluation.protocol")]
    assert "data" in str(bad[0]) and "evaluation" in str(bad[0])
