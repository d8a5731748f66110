"""A missing sqlite MLflow store is created whole: its schema is built in a temporary file beside it and
then linked into place, so a kill during the first run's start never leaves a half-made store.

MLflow creates its tables (about forty, one transaction each) the first time a store is opened; a
process killed halfway leaves a file that every later run fails on with ``table ... already exists``.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from mlflow.tracking import MlflowClient

SQLITE_PREFIX = "sqlite:///"


def ensure_sqlite_store(uri: str) -> None:
    """Create the store of a ``sqlite:///`` URI when its file is missing (others are left alone)."""
    if not uri.startswith(SQLITE_PREFIX):
        return
    path = Path(uri[len(SQLITE_PREFIX) :])
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.exists():
        return
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)  # an empty file is an empty sqlite database
    tmp = Path(name)
    try:
        MlflowClient(f"{SQLITE_PREFIX}{tmp}").search_experiments(max_results=1)  # builds every table
        try:
            os.link(tmp, path)  # never replaces a store another process finished first
        except FileExistsError:
            pass
    finally:
        tmp.unlink(missing_ok=True)
