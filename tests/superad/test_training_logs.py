"""Training logs stay readable: Lightning's per-fit advertisement is dropped, its other messages kept."""

from __future__ import annotations

import logging

import pytest

import superad.training  # noqa: F401  (installs the filter)

RANK_ZERO = "lightning.pytorch.utilities.rank_zero"


def test_lightning_tip_is_dropped_and_other_info_kept(caplog: pytest.LogCaptureFixture) -> None:
    log = logging.getLogger(RANK_ZERO)
    with caplog.at_level(logging.INFO, logger=RANK_ZERO):
        log.info("\N{ELECTRIC LIGHT BULB} Tip: For seamless cloud logging, try installing litlogger")
        log.info("GPU available: False, used: False")
    messages = [r.getMessage() for r in caplog.records]
    assert messages == ["GPU available: False, used: False"]
