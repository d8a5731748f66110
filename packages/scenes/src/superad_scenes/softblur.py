"""The soft-edged ground of an ambiguous scene at the texels the cameras read, without blurring it all.

``blurred_at`` equals ``cv2.GaussianBlur(colours[labels], (0, 0), sigma)`` read at some texels, bit for
bit, at a fraction of the cost. It rests on two properties of OpenCV's separable float filter (pinned by
tests/scenes/test_softblur.py against the full blur):

- a pixel's value depends only on the source values in its kernel window (the SIMD lanes all run the same
  multiply-add chain), except in a row's last few elements, which a scalar tail loop computes, with other
  roundings. A crop therefore reproduces the full blur wherever its window lies inside the crop, away
  from the crop's tail, and a crop that ends at the image's right edge does so in the tail as well when
  it starts at a column where the full image's SIMD blocks start (a multiple of ``_ALIGN``).
- most texels the cameras read lie on terrain far from any road: their window holds one surface only, and
  every such texel takes the blur of a uniform patch of that colour, computed once.

So only texels within a kernel radius of a surface edge are blurred for real, in crops around them.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from superad_scenes.rows import put_rows

#: Crops that end at the image's right edge start at a multiple of this many pixels: 16 pixels of 3
#: floats are 48 floats, whole SIMD blocks of 4, 8 and 16 lanes, so the last columns fall in the same
#: (vector or scalar tail) code as in the full image.
_ALIGN = 16
#: Extra columns right of a crop's last needed texel: more than a scalar tail (< 16 floats) can span.
_TAIL = 6
#: Rows of texels gathered into one crop band (at least; bands grow with the kernel, see ``_bands``).
_BAND = 96
#: Columns of terrain between two groups of texels worth a crop of their own (per-call overhead).
_GAP = 16
#: Band rows per kernel radius at least (taller bands pay the 2 radius rows of margin less often).
_BAND_PER_RADIUS = 2


def _radius(sigma: float) -> int:
    """An upper bound on the kernel radius cv2 picks for a float image (ksize = round(8 sigma + 1) | 1)."""
    return int(math.ceil(4.0 * sigma + 1.0))


def _uniform_values(colours: np.ndarray, sigma: float, radius: int) -> np.ndarray:
    """float32 ``(L, 3)``: the blur of a region of one colour, per colour (one cv2 call on side-by-side
    uniform blocks, each wide enough that its centre column's window stays inside it)."""
    side = 2 * radius + 1
    block = 2 * side
    img = np.repeat(colours[:, None, :], block, axis=0).reshape(1, -1, 3)
    img = np.ascontiguousarray(np.broadcast_to(img, (side, img.shape[1], 3)))
    out = cv2.GaussianBlur(img, (0, 0), sigma)
    # Centre of each block: ``side`` columns from either end of it, so never in the row's scalar tail.
    return out[radius, np.arange(len(colours)) * block + side].copy()


def _edge_near(labels: np.ndarray, radius: int) -> np.ndarray:
    """bool ``(H, W)``: the (2 radius + 1)^2 window of the texel (reflected at the borders, as the blur
    reflects) holds more than one surface."""
    k = np.ones((2 * radius + 1, 2 * radius + 1), np.uint8)
    hi = cv2.dilate(labels, k, borderType=cv2.BORDER_REFLECT_101)
    lo = cv2.erode(labels, k, borderType=cv2.BORDER_REFLECT_101)
    near = hi != lo
    # The full image's right columns may be computed by the scalar tail: never assume them uniform.
    near[:, -_TAIL:] = True
    return near


def blurred_at(labels: np.ndarray, colours: np.ndarray, sigma: float, texels: np.ndarray) -> np.ndarray:
    """float32 ``(K, 3)``: ``cv2.GaussianBlur(colours[labels], (0, 0), sigma)`` at the flat indices
    ``texels`` ``(K,)`` (row * W + col), bit for bit.

    ``labels``: uint8 ``(H, W)`` surface indices; ``colours``: float32 ``(L, 3)`` their colours."""
    h, w = labels.shape
    radius = _radius(sigma)
    flat = labels.reshape(-1)
    # (np.take and put_rows move whole RGB rows, as fancy indexing does, several times faster.)
    out = np.take(_uniform_values(colours, sigma, radius), np.take(flat, texels), axis=0)
    hard = np.flatnonzero(_edge_near(labels, radius).reshape(-1)[texels])
    if not len(hard):
        return out
    lut = np.zeros((1, 256, 3), np.float32)
    lut[0, : len(colours)] = colours
    rows, cols = np.divmod(texels[hard], w)
    band = max(_BAND, _BAND_PER_RADIUS * radius)
    key = rows // band
    # ``hard`` is sorted by texel, so by row and then by band; within a band, columns further apart than
    # two kernel radii (and a tail) go to separate crops, which then blur less terrain in between.
    starts = np.flatnonzero(np.diff(key, prepend=-1))
    for a, b in zip(starts.tolist(), [*starts[1:].tolist(), len(hard)]):
        order = np.argsort(cols[a:b], kind="stable")
        c_sorted = cols[a:b][order]
        cuts = np.flatnonzero(np.diff(c_sorted) > 2 * radius + _TAIL + _GAP) + 1
        for part in np.split(order, cuts):
            idx = a + part
            r, c = rows[idx], cols[idx]
            r0, r1 = max(int(r.min()) - radius, 0), min(int(r.max()) + radius + 1, h)
            c0, c1 = max(int(c.min()) - radius, 0), int(c.max()) + radius + 1 + _TAIL
            if c1 >= w:
                c0, c1 = c0 // _ALIGN * _ALIGN, w
            crop = labels[r0:r1, c0:c1]
            img = cv2.LUT(cv2.merge([crop, crop, crop]), lut)
            blurred = cv2.GaussianBlur(img, (0, 0), sigma)
            put_rows(out, hard[idx], np.take(blurred.reshape(-1, 3), (r - r0) * (c1 - c0) + (c - c0), axis=0))
    return out
