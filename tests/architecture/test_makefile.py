"""The Makefile is the user's entry point: `make help` documents every target, jobs set up first."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

TARGETS = [
    "help", "setup", "test", "test-slow", "lint", "format", "bench", "scenes", "train", "evaluate",
    "ablation-unc", "ablation-lane", "robustness", "sweep-lambda", "mlflow-ui", "dashboard", "clean",
]  # fmt: skip
JOB_TARGETS = ["scenes", "train", "evaluate", "ablation-unc", "ablation-lane", "robustness", "sweep-lambda",
               "mlflow-ui", "dashboard", "bench", "test", "test-slow", "lint"]  # fmt: skip


def _make(repo_root: Path, *args: str) -> str:
    done = subprocess.run(["make", "-C", str(repo_root), *args], capture_output=True, text=True, check=True)
    return done.stdout


def test_help_lists_every_target(repo_root: Path) -> None:
    listed = {line.split()[0] for line in _make(repo_root, "help").splitlines()[1:] if line.strip()}
    missing = [t for t in TARGETS if t not in listed]
    assert not missing, f"`make help` does not list {missing}"


@pytest.mark.parametrize("target", JOB_TARGETS)
def test_job_targets_depend_on_setup(target: str, repo_root: Path) -> None:
    """On a fresh clone `make <job>` alone must do the set-up, so every job lists setup as a prerequisite."""
    text = (repo_root / "Makefile").read_text()
    rule = re.search(rf"^{re.escape(target)}:([^#\n]*)", text, flags=re.M)
    assert rule, f"no rule for {target}"
    assert "setup" in rule.group(1).split(), f"`{target}` does not depend on setup: {rule.group(0)!r}"
