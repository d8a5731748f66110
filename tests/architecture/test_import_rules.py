"""Each package imports only what its row of the dependency table allows, and declares it."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

from tests.architecture.import_rules import (
    ALLOWED_IMPORTS,
    DIST_OF_IMPORT,
    SOURCE_DIRS,
    violations,
)


@pytest.mark.parametrize("package", sorted(SOURCE_DIRS))
def test_package_imports_only_what_it_may(package: str, repo_root: Path) -> None:
    source_dir = repo_root / SOURCE_DIRS[package]
    assert source_dir.is_dir(), f"missing sources for {package}: {source_dir}"
    bad = violations(package, source_dir)
    assert not bad, f"{package} may import only {sorted(ALLOWED_IMPORTS[package])}; offenders:\n" + "\n".join(
        map(str, bad)
    )


def test_checker_catches_torch_in_eval(tmp_path: Path) -> None:
    """The guard itself must fail on the import the rules exist to forbid, even nested in a function."""
    fake = tmp_path / "superad_eval"
    fake.mkdir()
    (fake / "ok.py").write_text("import numpy as np\nfrom shapely import Polygon\nimport json\n")
    (fake / "bad.py").write_text("def f():\n    import torch.nn as nn\n    return nn\n")
    bad = violations("superad_eval", fake)
    assert [(v.file.name, v.line, v.module) for v in bad] == [("bad.py", 2, "torch")]


def test_navsim_is_imported_by_the_adapter_only(tmp_path: Path) -> None:
    """NAVSIM may appear in the agent adapter and nowhere else in the app."""
    app = tmp_path / "src" / "superad"
    (app / "evaluation").mkdir(parents=True)
    (app / "evaluation" / "navsim_agent.py").write_text("def f():\n    from navsim.agents import x\n")
    (app / "training.py").write_text("import navsim\n")
    bad = violations("superad", app)
    assert [(v.file.name, v.module) for v in bad] == [("training.py", "navsim")]


def _requirement_name(req: str) -> str:
    return re.split(r"[<>=!~\[; ]", req, maxsplit=1)[0].strip().lower()


@pytest.mark.parametrize("package", sorted(SOURCE_DIRS))
def test_declared_dependencies_follow_the_table(package: str, repo_root: Path) -> None:
    """No package declares a dependency its row forbids, and none pins an exact version."""
    src = SOURCE_DIRS[package]
    pyproject = repo_root / (src.split("/src/")[0] if "/src/" in src else ".") / "pyproject.toml"
    deps = tomllib.loads(pyproject.read_text())["project"]["dependencies"]
    allowed_dists = {DIST_OF_IMPORT.get(m, m).replace("_", "-") for m in ALLOWED_IMPORTS[package]}
    allowed_dists |= {"superad-" + m.removeprefix("superad_") for m in ALLOWED_IMPORTS[package] if "_" in m}
    for req in deps:
        name = _requirement_name(req)
        assert "==" not in req, f"{pyproject}: {req!r} pins an exact version; declare a range"
        if package == "superad":
            continue  # the root composes everything; its extra runtime deps are listed in ALLOWED_IMPORTS
        assert name in allowed_dists, f"{pyproject}: dependency {req!r} is not allowed for {package}"


def test_no_package_imports_the_root(repo_root: Path) -> None:
    for package, rel in SOURCE_DIRS.items():
        if package == "superad":
            continue
        bad = [v for v in violations(package, repo_root / rel) if v.module == "superad"]
        assert not bad, "\n".join(map(str, bad))
