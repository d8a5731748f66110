"""The violation count of `vector_unc` (UncAD's map test): boundary crossings, near passes and uncertain
map collisions of candidate paths, as torch tensors (see vector_unc.py for the rule)."""

from __future__ import annotations

import torch

from superad_planning.path_sampling import densify_paths
from superad_planning.scoring.evidence import VectorMap
from superad_planning.scoring.vector_unc import VectorUncScorer

#: Elements of one (candidates, samples, boundaries, points) slice in vector_violations (~0.5 MB float32).
_CHUNK_ELEMENTS = 1 << 17


def _segments_intersect(
    p1: torch.Tensor, p2: torch.Tensor, q1: torch.Tensor, q2: torch.Tensor
) -> torch.Tensor:
    """Proper intersection of segments p1p2 and q1q2 (broadcast over leading dims, last dim 2)."""

    def cross(o: torch.Tensor, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
            b[..., 0] - o[..., 0]
        )

    d1, d2 = cross(q1, q2, p1), cross(q1, q2, p2)
    d3, d4 = cross(p1, p2, q1), cross(p1, p2, q2)
    return (d1 * d2 < 0) & (d3 * d4 < 0)


def _near_segments(w: torch.Tensor, a: torch.Tensor, b: torch.Tensor, radius: float) -> torch.Tensor:
    """Bool (B, K, E): does any sample w (B, K, M, 2) come within `radius` of a segment ab (B, E, S, 2)?

    Per-axis arithmetic on (B, K, M, E, S) tensors, without a trailing coordinate axis or a square root,
    because this is the hot loop of vector_unc.
    """
    wx, wy = (w[..., i].contiguous()[:, :, :, None, None] for i in (0, 1))
    ax, ay = (a[..., i].contiguous()[:, None, None] for i in (0, 1))
    abx, aby = ((b[..., i] - a[..., i]).contiguous()[:, None, None] for i in (0, 1))
    inv_len2 = 1.0 / (abx * abx + aby * aby).clamp_min(1e-12)
    rx, ry = wx - ax, wy - ay
    t = ((rx * abx + ry * aby) * inv_len2).clamp_(0.0, 1.0)
    dx, dy = rx - t * abx, ry - t * aby
    return (dx * dx + dy * dy < radius * radius).any(dim=4).any(dim=2)


def vector_violations(
    trajectories: torch.Tensor,
    vector_map: VectorMap,
    scorer: VectorUncScorer | None = None,
    max_samples_per_segment: int = 64,
) -> torch.Tensor:
    """(B, K) float violation count of candidates (B, K, T, 3) against the confident road boundaries,
    with `scorer`'s thresholds (defaults when None); `max_samples_per_segment` caps the path samples."""
    scorer = scorer or VectorUncScorer()
    b = trajectories.shape[0]
    vector_map.check(b)
    n_cls = vector_map.map_logits.shape[-1]
    if not 0 <= scorer.boundary_class < n_cls:
        raise ValueError(f"scorer 'vector_unc': boundary_class {scorer.boundary_class} not in [0, {n_cls})")
    keep = torch.sigmoid(vector_map.map_logits[..., scorer.boundary_class]) >= scorer.score_threshold
    mu = vector_map.map_points.to(trajectories)
    scale = vector_map.map_scale.to(trajectories).clamp_min(scorer.min_laplace_scale)
    step, cap = scorer.path_step_m, max_samples_per_segment
    # The sample spacing comes from the whole batch's longest segment (densify_paths), so it is fixed
    # here, before the batch is split: the count of a scene must not depend on how it is chunked.
    samples, _ = densify_paths(trajectories, step, cap)  # (B, K, M, 2)
    # One scene and a slice of its candidates at a time: the (K, M, E, P) intermediates of a whole batch
    # are hundreds of MB and memory-bound; slices that stay in cache give the same values several times
    # faster (every operation is elementwise or an exact min / any reduction).
    per_candidate = samples.shape[2] * mu.shape[1] * mu.shape[2]
    k_chunk = max(1, _CHUNK_ELEMENTS // max(per_candidate, 1))
    counts = [
        _scene_violations(
            trajectories[i : i + 1, k : k + k_chunk],
            samples[i : i + 1, k : k + k_chunk],
            mu[i : i + 1],
            scale[i : i + 1],
            keep[i : i + 1],
            scorer,
        )
        for i in range(b)
        for k in range(0, trajectories.shape[1], k_chunk)
    ]
    return torch.cat(counts, dim=1).reshape(b, trajectories.shape[1])


def _scene_violations(
    trajectories: torch.Tensor,
    samples: torch.Tensor,
    mu: torch.Tensor,
    scale: torch.Tensor,
    keep: torch.Tensor,
    scorer: VectorUncScorer,
) -> torch.Tensor:
    """(1, k) violation count of candidates (1, k, T, 3) with path samples (1, k, M, 2) against one
    scene's boundaries mu / scale (1, E, P, 2) and confident-boundary mask keep (1, E)."""
    b = trajectories.shape[0]

    # Uncertain map collision: (B, K, M, E, P) ellipse membership and NLL, one axis at a time.
    # Contiguous per-axis copies: broadcasting strided coordinate slices is several times slower on CPU.
    sx, sy = (samples[..., i].contiguous()[:, :, :, None, None] for i in (0, 1))
    mx, my = (mu[..., i].contiguous()[:, None, None] for i in (0, 1))
    ibx, iby = ((1.0 / scale[..., i]).contiguous()[:, None, None] for i in (0, 1))
    zx, zy = (sx - mx) * ibx, (sy - my) * iby
    usable = (zx * zx + zy * zy <= 1.0) & keep[:, None, None, :, None]
    nll = torch.log(2 * scale).sum(-1)[:, None, None] + zx.abs() + zy.abs()
    min_nll = nll.masked_fill(~usable, torch.inf).flatten(2).amin(dim=-1)
    collision = (min_nll < scorer.nll_threshold).to(trajectories.dtype)

    # Deterministic crossings per boundary element: segment intersection or a near pass.
    a, c = mu[:, :, :-1], mu[:, :, 1:]  # (B, E, P-1, 2) boundary segments
    origin = trajectories.new_zeros(b, trajectories.shape[1], 1, 2)
    way = torch.cat([origin, trajectories[..., :2]], dim=2)
    p1, p2 = way[:, :, :-1], way[:, :, 1:]  # (B, K, T, 2) path segments
    crosses = _segments_intersect(
        p1[:, :, :, None, None], p2[:, :, :, None, None], a[:, None, None], c[:, None, None]
    ).any(dim=(2, 4))  # (B, K, E)
    crossed = crosses
    if scorer.crossing_distance > 0:
        crossed = crossed | _near_segments(samples, a, c, scorer.crossing_distance)
    crossed = crossed & keep[:, None, :]
    return crossed.sum(dim=-1).to(trajectories.dtype) + collision
