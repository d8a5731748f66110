"""A NAVSIM fixture written once per test session (read-only for the tests)."""

from __future__ import annotations

from pathlib import Path

import pytest

from superad_navsim.fixture import FIXTURE_LOCATION, write_fixture
from superad_navsim.nuplan_map import NuPlanMap


@pytest.fixture(scope="session")
def navsim_root(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Root of a written fixture download (navsim_logs/mini, sensor_blobs/mini, maps)."""
    return write_fixture(tmp_path_factory.mktemp("navsim"))


@pytest.fixture(scope="session")
def fixture_map(navsim_root: Path) -> NuPlanMap:
    """The fixture's city map."""
    return NuPlanMap.from_root(navsim_root / "maps", FIXTURE_LOCATION)
