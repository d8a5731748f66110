"""Fixtures of the reliability tests: the session's smoke scene cache, and a smoke config over it."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.integration.conftest import smoke_cache_dir  # noqa: F401  (re-exported fixture)


@pytest.fixture
def smoke_args(smoke_cache_dir: Path) -> list[str]:  # noqa: F811
    """``superad train`` arguments of a one-epoch smoke run of ``bev`` scored on navtest only."""
    return [
        "--config", "smoke", "--variant", "bev", "trainer.max_epochs=1", "eval.splits=[navtest]",
        "eval.num_pictures=0", f"data.cache_dir={smoke_cache_dir}",
    ]  # fmt: skip
