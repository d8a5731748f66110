"""Many short polylines through one numpy call: concatenate, transform elementwise, cut back.

Elementwise transforms give every point the bits it would get alone, so batching only removes the
per-call overhead (thousands of short rings and dash segments per scene in the renderer and the BEV
targets)."""

from __future__ import annotations

import numpy as np

from superad_scenes.geometry import to_local


def split_like(flat: np.ndarray, parts: list[np.ndarray]) -> list[np.ndarray]:
    """``flat`` cut back into pieces as long as ``parts`` (plain slicing; np.split is far slower here)."""
    out, start = [], 0
    for p in parts:
        out.append(flat[start : start + len(p)])
        start += len(p)
    return out


def local_many(rings: list[np.ndarray], pose: np.ndarray) -> list[np.ndarray]:
    """``to_local`` of many global polylines ``(n_i, 2)`` in one call (elementwise, so bit-identical to one
    call per polyline, without the per-call overhead)."""
    if len(rings) <= 1:
        return [to_local(r, pose) for r in rings]
    return split_like(to_local(np.concatenate(rings), pose), rings)
