"""Which float platform the tests run on, for the pins that hold bit for bit on one platform only.

NumPy's matmul goes through OpenBLAS, which picks its kernel for the CPU (SkylakeX on Intel AVX-512
machines, Haswell on AMD EPYC ones, ...), and the kernels sum in different orders: the ego simulation's
and the world's geometry then differ by a few ulps, and everything built on them follows. A pin records
the canary of the machine that wrote it; equal canaries mean equal floats of those operations.
"""

from __future__ import annotations

import hashlib

import numpy as np


def platform_canary() -> str:
    """Digest of float results that differ between BLAS kernels and SIMD paths (shapes of the ego
    simulation's products): equal canaries, equal floats of the pinned computations."""
    rng = np.random.default_rng(0)
    h = hashlib.sha256()
    for rows in (1, 2, 3, 40, 150):
        a, b = rng.normal(size=(rows, 40)), rng.normal(size=(40, 40))
        h.update((a @ b).tobytes())
        h.update(np.einsum("pki,pkj->pij", a[:, None, :2], a[:, None, :2]).tobytes())
    x = rng.uniform(-20.0, 20.0, size=4096)
    for values in (np.sin(x), np.cos(x), np.arccos(x / 20.0), np.hypot(x, x[::-1])):
        h.update(values.tobytes())
    return h.hexdigest()[:16]
