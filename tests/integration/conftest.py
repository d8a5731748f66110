"""Shared fixtures of the integration tests: one smoke scene cache for the whole session."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def smoke_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A data folder shared by the tests of a session (``data.cache_dir``); caches are built on first use.

    Scene caches are a pure function of the scene config and seed, so sharing them between tests changes
    no result; the builder's file lock keeps parallel test workers from building the same split twice.
    """
    return tmp_path_factory.mktemp("scene-cache")
