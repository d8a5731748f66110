"""Whole rows of small arrays (RGB triples) scattered as single items.

numpy moves the rows of a ``(K, 3)`` array under an integer index through its general subspace loop, a
few times slower than a 1-D gather or scatter of the same bytes. Viewing each row as one opaque item (a
void scalar of the row's bytes) turns the scatter into ``np.put`` on 1-D arrays (gathers get that speed
from ``np.take(..., axis=0)`` as they are). Bytes are copied, so the values are exactly those of fancy
indexing.
"""

from __future__ import annotations

import numpy as np


def _items(a: np.ndarray) -> np.ndarray:
    """``(K,)`` void view of a C-contiguous ``(K, C)`` array: one item per row, sharing its memory."""
    if a.ndim != 2 or not a.flags.c_contiguous:
        raise ValueError(f"rows: need a C-contiguous 2-D array, got {a.shape} {a.flags.c_contiguous=}")
    return a.view(np.dtype((np.void, a.shape[1] * a.itemsize)))[:, 0]


def put_rows(dst: np.ndarray, idx: np.ndarray, rows: np.ndarray) -> None:
    """``dst[idx] = rows`` for a C-contiguous ``(N, C)`` ``dst``, integer ``idx`` ``(K,)`` and ``rows``
    ``(K, C)`` of ``dst``'s dtype (repeated indices: the last row wins, as with fancy indexing)."""
    if rows.dtype != dst.dtype or rows.shape != (len(idx), dst.shape[1]):
        raise ValueError(f"put_rows: rows {rows.dtype} {rows.shape} for {dst.dtype} {dst.shape}[{len(idx)}]")
    np.put(_items(dst), idx, _items(np.ascontiguousarray(rows)))
