"""Where the repository, its configs, scene caches and run outputs live.

Defaults follow the environment so tests and sweep workers can redirect every output:
``$SUPERAD_DATA_DIR`` (scene caches, default ``<repo>/data``), ``$SUPERAD_RUNS_DIR`` (MLflow store,
checkpoints, baseline caches, default ``<repo>/runs``) and ``$MLFLOW_TRACKING_URI``.
"""

from __future__ import annotations

import os
from pathlib import Path

#: The repository root: src/superad/paths.py -> parents[2] (the package is installed editable).
REPO_ROOT = Path(__file__).resolve().parents[2]


def configs_dir() -> Path:
    """The folder holding the profile YAMLs (``<repo>/configs``) and ``variants/``."""
    return REPO_ROOT / "configs"


def data_dir() -> Path:
    """Root of the scene caches: ``$SUPERAD_DATA_DIR`` or ``<repo>/data``."""
    env = os.environ.get("SUPERAD_DATA_DIR")
    return Path(env).expanduser().resolve() if env else REPO_ROOT / "data"


def runs_dir() -> Path:
    """Root of run outputs: ``$SUPERAD_RUNS_DIR`` or ``<repo>/runs``."""
    env = os.environ.get("SUPERAD_RUNS_DIR")
    return Path(env).expanduser().resolve() if env else REPO_ROOT / "runs"


def default_tracking_uri() -> str:
    """``$MLFLOW_TRACKING_URI`` when set, else the sqlite store ``sqlite:///<runs>/mlflow.db``.

    Always an explicit URI: MLflow 3.18 refuses the file store that Lightning's logger defaults to.
    """
    env = os.environ.get("MLFLOW_TRACKING_URI")
    return env if env else f"sqlite:///{runs_dir() / 'mlflow.db'}"
