"""Many short polylines through one numpy call: concatenate, transform elementwise, cut back.

Elementwise transforms give every point the bits it would get alone, so batching only removes the
per-call overhead (thousands of short rings and dash segments per scene in the renderer and the BEV
targets)."""

from __future__ import annotations

import numpy as np

from superad_scenes.geometry import segment_lengths, to_local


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


def offsets(parts: list[np.ndarray]) -> np.ndarray:
    """int64 ``(P + 1,)``: where each part starts in their concatenation, then the total length."""
    out = np.zeros(len(parts) + 1, np.int64)
    np.cumsum([len(p) for p in parts], out=out[1:])
    return out


def arc_lengths_many(flat: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """float64 ``(N,)``: ``geometry.arc_lengths`` of each polyline ``flat[bounds[i] : bounds[i + 1]]`` (at
    least one point each) of the concatenation ``flat`` ``(N, 2)``, bit for bit.

    The segment lengths of all polylines come from one ``segment_lengths``; their running sums from one
    ``np.cumsum`` along the rows of a zero-padded ``(P, longest)`` block: an accumulation adds one element
    at a time in order, so each row gets the floats of ``np.cumsum`` of its polyline alone (the padding
    only follows its own elements)."""
    seg = segment_lengths(flat[1:] - flat[:-1])  # the rows across two polylines are never read
    counts = np.diff(bounds) - 1
    col = np.arange(int(counts.max()) if len(counts) else 0)
    inside = col < counts[:, None]  # (P, longest)
    block = np.zeros(inside.shape)
    block[inside] = seg[(bounds[:-1, None] + col)[inside]]
    out = np.zeros(len(flat))
    rest = np.ones(len(flat), bool)
    rest[bounds[:-1]] = False  # every polyline's first arc length is 0.0
    out[rest] = np.cumsum(block, axis=1)[inside]
    return out


def resample_step_many(lines: list[np.ndarray], step: float) -> tuple[np.ndarray, np.ndarray]:
    """``geometry.resample_step(lines[i], step)`` of every polyline ``(n_i, 2)`` at once, bit for bit: the
    points concatenated ``(M, 2)`` and where each polyline's points start (``offsets``-style bounds).

    The arc lengths (``arc_lengths_many``) and ``np.linspace``'s samples (``arange * (length / (num - 1))``
    or ``(arange / (num - 1)) * length`` where that step is 0, plus 0.0, the last one set to the length)
    are computed for all polylines at once with numpy's own operations; only ``np.interp`` runs per
    polyline."""
    if not lines:
        return np.zeros((0, 2)), np.zeros(1, np.int64)
    flat = np.concatenate(lines).astype(np.float64, copy=False)
    knots = offsets(lines)
    s = arc_lengths_many(flat, knots)
    total = s[knots[1:] - 1]
    nums = np.maximum(2, np.ceil(total / step).astype(np.int64) + 1)
    bounds = np.zeros(len(lines) + 1, np.int64)
    np.cumsum(nums, out=bounds[1:])
    line = np.repeat(np.arange(len(lines)), nums)
    k = np.arange(bounds[-1]) - bounds[:-1][line]
    div = (nums - 1).astype(np.float64)
    spacing = total / div
    t = k * spacing[line]
    zero = np.flatnonzero(spacing[line] == 0.0)
    t[zero] = (k[zero] / div[line[zero]]) * total[line[zero]]
    t += 0.0
    t[bounds[1:] - 1] = total
    out = np.empty((bounds[-1], 2))
    for a, b, c, d, length in zip(knots[:-1].tolist(), knots[1:].tolist(), bounds[:-1].tolist(),
                                  bounds[1:].tolist(), total.tolist()):  # fmt: skip
        if length <= 0:  # geometry.resample repeats the first point of a polyline of zero length
            out[c:d] = flat[a]
            continue
        out[c:d, 0] = np.interp(t[c:d], s[a:b], flat[a:b, 0])
        out[c:d, 1] = np.interp(t[c:d], s[a:b], flat[a:b, 1])
    return out, bounds
