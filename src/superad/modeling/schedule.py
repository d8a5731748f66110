"""Learning-rate schedule: linear warmup to the peak, then cosine decay to ``min_lr``, per optimiser step."""

from __future__ import annotations

import math


def warmup_cosine_factor(step: int, *, warmup_steps: int, total_steps: int, min_ratio: float) -> float:
    """Multiplier of the peak lr at optimiser ``step`` (0-based).

    Rises linearly over ``warmup_steps`` (reaching 1 at the last warmup step), then follows a half cosine
    from 1 down to ``min_ratio`` at ``total_steps``, and stays there beyond it.
    """
    if total_steps <= 0:
        raise ValueError(f"total_steps must be > 0, got {total_steps}")
    if not 0.0 <= min_ratio <= 1.0:
        raise ValueError(f"min_ratio must lie in [0, 1], got {min_ratio}")
    if step < warmup_steps:
        return (step + 1) / warmup_steps
    decay_steps = max(1, total_steps - warmup_steps)
    progress = min(1.0, (step - warmup_steps) / decay_steps)
    return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))
