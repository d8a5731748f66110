"""Trajectory anchors: seeded k-means over expert trajectories, stored as npz with a content hash.

Clustering runs on the flattened (x, y) waypoints (16-D, as DiffusionDrive's recipe); each anchor's
heading is the circular mean of its members' headings. Anchors are ordered by descending cluster size
(ties by first x, then y) so the same data and seed always give the same file, byte for byte.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from superad_contracts.atomic import atomic_write


def _check_trajectories(trajectories: np.ndarray, what: str) -> np.ndarray:
    arr = np.asarray(trajectories)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"{what}: expected trajectories (N, T, 3), got shape {arr.shape}")
    if not np.issubdtype(arr.dtype, np.floating):
        raise TypeError(f"{what}: trajectories must be floating point, got {arr.dtype}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{what}: trajectories contain non-finite values")
    return arr.astype(np.float64)


def _sq_dists(points: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """(N, K) squared distances without an (N, K, D) temporary (navtrain has ~100k trajectories)."""
    d2 = (points**2).sum(1)[:, None] - 2.0 * points @ centres.T + (centres**2).sum(1)[None]
    return np.maximum(d2, 0.0)


def _kmeans_pp_init(points: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """k-means++ seeding: each new centre drawn with probability proportional to squared distance."""
    centres = [points[rng.integers(len(points))]]
    d2 = ((points - centres[0]) ** 2).sum(1)
    for _ in range(1, k):
        total = d2.sum()
        # All remaining points coincide with a centre: any choice is equivalent, take uniform.
        idx = rng.integers(len(points)) if total <= 0 else rng.choice(len(points), p=d2 / total)
        centres.append(points[idx])
        d2 = np.minimum(d2, ((points - points[idx]) ** 2).sum(1))
    return np.stack(centres)


def fit_anchors(
    trajectories: np.ndarray, k: int = 20, seed: int = 0, iterations: int = 100, restarts: int = 4
) -> np.ndarray:
    """k-means anchors (K, T, 3) float32 from expert trajectories (N, T, 3) in the ego frame.

    Runs `restarts` seeded k-means++ initialisations of Lloyd's algorithm and keeps the lowest inertia;
    an emptied cluster is re-seeded at the point farthest from its centre.
    """
    traj = _check_trajectories(trajectories, "fit_anchors")
    n, t, _ = traj.shape
    if k < 1 or n < k:
        raise ValueError(f"fit_anchors: need 1 <= k <= N trajectories, got k={k}, N={n}")
    points = traj[:, :, :2].reshape(n, t * 2)
    dim = t * 2
    rng = np.random.default_rng(seed)
    best: tuple[float, np.ndarray, np.ndarray] | None = None
    for _ in range(max(restarts, 1)):
        centres = _kmeans_pp_init(points, k, rng)
        for _ in range(iterations):
            d2 = _sq_dists(points, centres)
            labels = d2.argmin(1)
            counts = np.bincount(labels, minlength=k)
            sums = np.stack([np.bincount(labels, weights=points[:, i], minlength=k) for i in range(dim)], 1)
            new = sums / np.maximum(counts, 1)[:, None]
            # An emptied cluster restarts at the point farthest from its centre.
            new[counts == 0] = points[d2.min(1).argmax()]
            if np.allclose(new, centres, atol=1e-9, rtol=0):
                centres = new
                break
            centres = new
        d2 = _sq_dists(points, centres)
        labels = d2.argmin(1)
        inertia = float(d2.min(1).sum())
        if best is None or inertia < best[0]:
            best = (inertia, labels, centres)
    assert best is not None
    _, labels, centres = best
    anchors = np.zeros((k, t, 3))
    sizes = np.zeros(k, dtype=np.int64)
    for j in range(k):
        members = traj[labels == j]
        if not len(members):
            # Coincident trajectories can leave a cluster empty after the final assignment: use the
            # trajectory nearest its centre so the anchor is still a real expert path.
            members = traj[[int(((points - centres[j]) ** 2).sum(1).argmin())]]
        sizes[j] = (labels == j).sum()
        anchors[j, :, :2] = members[:, :, :2].mean(0)
        anchors[j, :, 2] = np.arctan2(np.sin(members[:, :, 2]).mean(0), np.cos(members[:, :, 2]).mean(0))
    order = np.lexsort((anchors[:, 0, 1], anchors[:, 0, 0], -sizes))
    return anchors[order].astype(np.float32)


def anchors_hash(anchors: np.ndarray) -> str:
    """SHA-256 (hex) of the float32 little-endian bytes and shape of an anchor array."""
    arr = np.ascontiguousarray(anchors, dtype="<f4")
    digest = hashlib.sha256(str(arr.shape).encode())
    digest.update(arr.tobytes())
    return digest.hexdigest()


def save_anchors(path: str | Path, anchors: np.ndarray) -> str:
    """Write anchors (K, T, 3) and their hash to an npz, atomically (a failed write keeps the previous
    file); returns the hash."""
    arr = np.asarray(anchors, dtype=np.float32)
    if arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"save_anchors: expected anchors (K, T, 3), got shape {arr.shape}")
    digest = anchors_hash(arr)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path) as fh:
        np.savez(fh, anchors=arr, sha256=np.array(digest))
    return digest


def load_anchors(path: str | Path) -> tuple[np.ndarray, str]:
    """Read (anchors (K, T, 3) float32, hash) from an npz written by save_anchors, verifying the hash."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"anchor file not found: {path}")
    with np.load(path, allow_pickle=False) as data:
        missing = {"anchors", "sha256"} - set(data.files)
        if missing:
            raise ValueError(f"{path}: anchor file lacks field(s) {sorted(missing)}")
        anchors = data["anchors"].astype(np.float32)
        stored = str(data["sha256"])
    if anchors.ndim != 3 or anchors.shape[2] != 3:
        raise ValueError(f"{path}: field 'anchors' must be (K, T, 3), got shape {anchors.shape}")
    actual = anchors_hash(anchors)
    if actual != stored:
        raise ValueError(f"{path}: anchor hash mismatch (stored {stored[:12]}..., content {actual[:12]}...)")
    return anchors, actual


def read_trajectories(path: str | Path) -> np.ndarray:
    """Expert trajectories (N, T, 3) from a .npy, or an .npz's `trajectories` field (or its only array)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"trajectory file not found: {path}")
    if path.suffix == ".npy":
        arr = np.load(path, allow_pickle=False)
    elif path.suffix == ".npz":
        with np.load(path, allow_pickle=False) as data:
            if "trajectories" in data.files:
                arr = data["trajectories"]
            elif len(data.files) == 1:
                arr = data[data.files[0]]
            else:
                raise ValueError(f"{path}: npz has no 'trajectories' field (fields: {data.files})")
    else:
        raise ValueError(f"{path}: expected a .npy or .npz file")
    return _check_trajectories(arr, str(path)).astype(np.float32)
