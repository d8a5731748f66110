"""Fixtures of the reliability tests: the session's smoke scene cache, and a smoke config over it."""

from __future__ import annotations

import tempfile
from collections.abc import Callable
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


@pytest.fixture
def spy_mkstemp(monkeypatch: pytest.MonkeyPatch) -> Callable[[], list[Path]]:
    """Call it to start recording the folder of every ``tempfile.mkstemp`` file; returns the live list.

    A function rather than a plain fixture so a test can start recording after its own set-up.
    """

    def start() -> list[Path]:
        staged: list[Path] = []
        real = tempfile.mkstemp

        def spy(*args: object, **kwargs: object) -> tuple[int, str]:
            fd, name = real(*args, **kwargs)
            staged.append(Path(name).parent)
            return fd, name

        monkeypatch.setattr(tempfile, "mkstemp", spy)
        return staged

    return start
