"""superad-eval installs alone into a fresh venv, without torch, and imports."""

from __future__ import annotations

import subprocess
import sys
import venv
from pathlib import Path

import pytest


@pytest.mark.slow
def test_eval_installs_alone_without_torch(tmp_path: Path, repo_root: Path) -> None:
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True, clear=True).create(env_dir)
    python = env_dir / "bin" / "python"
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", str(repo_root / "packages" / "eval")],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    probe = (
        "import importlib.util, sys, superad_eval\n"
        "assert importlib.util.find_spec('torch') is None, 'torch was installed alongside superad-eval'\n"
        "print(superad_eval.__version__)\n"
    )
    done = subprocess.run([str(python), "-c", probe], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip(), "superad_eval has no __version__"
    assert sys.prefix != str(env_dir)


@pytest.mark.slow
def test_navsim_installs_with_eval_only_without_torch(tmp_path: Path, repo_root: Path) -> None:
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True, clear=True).create(env_dir)
    python = env_dir / "bin" / "python"
    pkgs = [str(repo_root / "packages" / p) for p in ("eval", "navsim")]
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", *pkgs], check=True, capture_output=True, text=True
    )
    probe = (
        "import importlib.util, superad_navsim, superad_navsim.cli\n"
        "for mod in ('torch', 'navsim', 'nuplan'):\n"
        "    assert importlib.util.find_spec(mod) is None, mod + ' was installed alongside superad-navsim'\n"
        "print(superad_navsim.__version__)\n"
    )
    done = subprocess.run([str(python), "-c", probe], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip()
