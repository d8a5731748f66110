"""A package's sources at another git revision, for the benchmarks' ``--baseline-rev`` comparisons."""

from __future__ import annotations

import subprocess
import tarfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def extract_package_sources(rev: str, package_src: str, into: Path) -> Path:
    """Write ``package_src`` (a folder relative to the repository root) as of ``rev`` under ``into``.

    Returns the extracted folder, to put first on a child process's PYTHONPATH. A revision git cannot
    archive ends the benchmark with one line naming it.
    """
    archive = into / "base.tar"
    try:
        subprocess.run(
            ["git", "-C", str(REPO), "archive", "-o", str(archive), rev, package_src],
            check=True, capture_output=True, text=True,
        )  # fmt: skip
    except subprocess.CalledProcessError as e:
        raise SystemExit(f"--baseline-rev {rev!r}: git archive failed: {e.stderr.strip()}") from e
    with tarfile.open(archive) as tar:
        tar.extractall(into / "base", filter="data")
    return into / "base" / package_src
