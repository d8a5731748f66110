"""Each package installs alone into a fresh venv, with only the local packages it names, and imports.

The torch-free ones (superad-contracts, superad-eval, superad-navsim) must not pull torch in, and the
NAVSIM bridge must not pull in navsim or nuplan.
"""

from __future__ import annotations

import importlib.metadata
import re
import shutil
import subprocess
import tomllib
import venv
from pathlib import Path

import pytest

#: Folder under packages/ of each local distribution.
LOCAL_FOLDERS = {"superad-contracts": "contracts", "superad-eval": "eval", "superad-scenes": "scenes",
                 "superad-losses": "losses", "superad-perception": "perception",
                 "superad-planning": "planning", "superad-navsim": "navsim"}  # fmt: skip
#: Modules that must not be importable after installing a distribution.
FORBIDDEN = {"superad-contracts": ("torch",), "superad-eval": ("torch",),
             "superad-navsim": ("torch", "navsim", "nuplan")}  # fmt: skip


def _local_requirements(repo_root: Path, dist: str) -> list[str]:
    """The local distributions ``dist`` names in its pyproject, and theirs in turn (dist itself first)."""
    order, todo = [], [dist]
    while todo:
        name = todo.pop(0)
        if name in order:
            continue
        order.append(name)
        pyproject = repo_root / "packages" / LOCAL_FOLDERS[name] / "pyproject.toml"
        for req in tomllib.loads(pyproject.read_text())["project"]["dependencies"]:
            req_name = re.split(r"[<>=!~\[; ]", req, maxsplit=1)[0].strip().lower()
            if req_name.startswith("superad-"):
                assert req_name in LOCAL_FOLDERS, f"{pyproject}: unknown local package {req_name!r}"
                todo.append(req_name)
    return order


def test_every_package_folder_is_listed(repo_root: Path) -> None:
    folders = {p.parent.name for p in (repo_root / "packages").glob("*/pyproject.toml")}
    assert folders == set(LOCAL_FOLDERS.values()), (
        f"packages/ holds {sorted(folders)}; list each in LOCAL_FOLDERS"
    )


@pytest.mark.slow
@pytest.mark.parametrize("dist", sorted(LOCAL_FOLDERS))
def test_package_installs_alone(dist: str, tmp_path: Path, repo_root: Path) -> None:
    env_dir = tmp_path / "venv"
    try:
        _install_and_probe(dist, env_dir, tmp_path, repo_root)
    finally:
        shutil.rmtree(env_dir, ignore_errors=True)  # a venv with torch is gigabytes


def _install_and_probe(dist: str, env_dir: Path, tmp_path: Path, repo_root: Path) -> None:
    venv.EnvBuilder(with_pip=True, clear=True).create(env_dir)
    python = env_dir / "bin" / "python"
    wanted = _local_requirements(repo_root, dist)
    paths = [str(repo_root / "packages" / LOCAL_FOLDERS[d]) for d in wanted]
    # Where torch is pulled in, the build this suite runs on (e.g. 2.13.0+cpu), not the CUDA one.
    constraints = tmp_path / "constraints.txt"
    constraints.write_text(f"torch=={importlib.metadata.version('torch')}\n")
    install = [str(python), "-m", "pip", "install", "-q", "-c", str(constraints), *paths]
    done = subprocess.run(install, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    module = dist.replace("-", "_")
    probe = (
        "import importlib, importlib.metadata as md, importlib.util, pkgutil, sys\n"
        f"pkg = importlib.import_module({module!r})\n"
        "for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + '.'):\n"
        "    importlib.import_module(info.name)  # every module, so a lazily imported dependency counts too\n"
        "names = (d.metadata['Name'] for d in md.distributions())\n"
        "local = ','.join(sorted(n for n in names if n.startswith('superad')))\n"
        f"found = [m for m in {FORBIDDEN.get(dist, ())!r} if importlib.util.find_spec(m)]\n"
        "print(pkg.__version__, local, str(found).replace(' ', ''))\n"
    )
    done = subprocess.run([str(python), "-c", probe], capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    version, local, found = done.stdout.strip().split(" ", 2)
    assert version, f"{module} has no __version__"
    assert local == ",".join(sorted(wanted)), f"installed local packages: {local}"
    assert found == "[]", f"{found} installed alongside {dist}"
