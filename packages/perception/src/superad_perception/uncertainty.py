"""Uncertainty read-out (SUPER-AD Sec. 3.1, Eq. 2-4): p-bar by Monte Carlo, p_pos, H_group, S_safe.

    p-bar    = 1/T sum_t softmax(mu + sigma * eps_t),  eps_t ~ N(0, I)          (Eq. 2)
    p_pos    = sum_{c in drivable} p-bar_c                                       (Eq. 3)
    H_group  = -p_pos log2 p_pos - (1 - p_pos) log2 (1 - p_pos)   in [0, 1] bits
    S_safe   = p_pos (1 - H_group) + 0.5 H_group                                 (Eq. 4)

Deterministic mode (the no-uncertainty ablations) uses sigma = 0, i.e. p-bar = softmax(mu), with no
sampling. Maps are (B, K, H, W) on the contracts.md BEV grid; point queries take ego-frame (x, y)
points (B, M, 2), sample mu and sigma bilinearly there (grid_sample, align_corners=False) and then
run the Monte Carlo on the sampled logits, so a planner can score M path points without building the
whole map. Points outside the grid read `outside` (default 0.5: unknown, the S_safe of H = 1).

All sampling takes an optional `torch.Generator`; with the same seed the result is bit-identical.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F

from superad_contracts import DRIVABLE_CLASSES, BEVGrid
from superad_perception.grid import sampling_coords


def draw_noise(
    shape: Sequence[int], samples: int, generator: torch.Generator | None, like: torch.Tensor
) -> torch.Tensor:
    """Standard normal noise (T, *shape) on like's device and dtype, from `generator` when given."""
    if samples < 1:
        raise ValueError(f"samples (T) must be >= 1, got {samples}")
    # Drawn on the generator's device (CPU generators are the common case) then moved, so a seed
    # reproduces the same numbers whatever device the maps live on.
    gen_device = generator.device if generator is not None else like.device
    eps = torch.randn((samples, *shape), generator=generator, device=gen_device, dtype=torch.float32)
    return eps.to(device=like.device, dtype=like.dtype)


def expected_probs(
    mu: torch.Tensor,
    sigma: torch.Tensor | None,
    samples: int = 10,
    generator: torch.Generator | None = None,
    class_dim: int = 1,
) -> torch.Tensor:
    """p-bar (Eq. 2): MC average of softmax over `samples` Gaussian logit draws; same shape as mu.

    `sigma=None` (or all zeros) is the deterministic mode: softmax(mu), without drawing noise.
    """
    if sigma is None:
        return torch.softmax(mu, dim=class_dim)
    if sigma.shape != mu.shape:
        raise ValueError(f"sigma shape {tuple(sigma.shape)} != mu shape {tuple(mu.shape)}")
    if (sigma < 0).any():
        raise ValueError("sigma must be non-negative (a logit standard deviation)")
    eps = draw_noise(mu.shape, samples, generator, mu)
    logits = mu.unsqueeze(0) + sigma.unsqueeze(0) * eps
    dim = class_dim if class_dim < 0 else class_dim + 1
    return torch.softmax(logits, dim=dim).mean(0)


def positive_prob(
    p_bar: torch.Tensor, drivable: Sequence[int] = DRIVABLE_CLASSES, class_dim: int = 1
) -> torch.Tensor:
    """p_pos (Eq. 3): the summed probability of the drivable classes; class axis removed."""
    k = p_bar.shape[class_dim]
    idx = list(drivable)
    if not idx or any(c < 0 or c >= k for c in idx) or len(set(idx)) != len(idx):
        raise ValueError(f"drivable classes {tuple(drivable)} must be distinct indices in [0, {k})")
    index = torch.tensor(idx, device=p_bar.device)
    return p_bar.index_select(class_dim, index).sum(class_dim).clamp(0.0, 1.0)


def group_entropy(p_pos: torch.Tensor) -> torch.Tensor:
    """H_group in bits: binary entropy of p_pos, 0 at p_pos in {0, 1}, 1 at 0.5."""
    p = p_pos.clamp(0.0, 1.0)
    q = 1 - p
    # Clamping only inside the logs keeps 0 * log 0 = 0 exact (1 - 1e-12 rounds to 1 in float32) and
    # the gradient finite at the end points.
    tiny = torch.finfo(p.dtype).tiny
    h = -(p * torch.log2(p.clamp_min(tiny)) + q * torch.log2(q.clamp_min(tiny)))
    return h.clamp(0.0, 1.0)


def safe_score(p_pos: torch.Tensor, entropy: torch.Tensor | None = None) -> torch.Tensor:
    """S_safe (Eq. 4) = p_pos (1 - H) + 0.5 H; H defaults to group_entropy(p_pos)."""
    h = group_entropy(p_pos) if entropy is None else entropy
    return p_pos * (1 - h) + 0.5 * h


@dataclass
class UncertaintyMaps:
    """The read-out on a BEV map (B, H, W each, except p_bar)."""

    p_bar: torch.Tensor
    """(B, K, H, W) expected class probabilities (Eq. 2)."""
    p_pos: torch.Tensor
    """(B, H, W) drivable probability (Eq. 3)."""
    entropy: torch.Tensor
    """(B, H, W) group entropy H_group in bits."""
    s_safe: torch.Tensor
    """(B, H, W) uncertainty-aware drivable score S_safe in [0, 1] (Eq. 4)."""


def uncertainty_maps(
    seg_mu: torch.Tensor,
    seg_sigma: torch.Tensor | None,
    samples: int = 10,
    generator: torch.Generator | None = None,
    drivable: Sequence[int] = DRIVABLE_CLASSES,
) -> UncertaintyMaps:
    """Full-map read-out from seg_mu, seg_sigma (B, K, H, W); seg_sigma=None is the deterministic mode."""
    _check_map(seg_mu, "seg_mu")
    p_bar = expected_probs(seg_mu, seg_sigma, samples, generator)
    p_pos = positive_prob(p_bar, drivable)
    h = group_entropy(p_pos)
    return UncertaintyMaps(p_bar=p_bar, p_pos=p_pos, entropy=h, s_safe=safe_score(p_pos, h))


def sample_map_at(maps: torch.Tensor, points_xy: torch.Tensor, grid: BEVGrid) -> torch.Tensor:
    """Bilinear values of maps (B, C, H, W) at ego points (B, M, 2): (B, M, C); zeros outside the grid."""
    _check_map(maps, "maps")
    if points_xy.dim() != 3 or points_xy.shape[-1] != 2 or points_xy.shape[0] != maps.shape[0]:
        raise ValueError(f"points_xy must be (B={maps.shape[0]}, M, 2), got {tuple(points_xy.shape)}")
    if maps.shape[-2:] != (grid.height, grid.width):
        raise ValueError(
            f"map size {tuple(maps.shape[-2:])} does not match the grid {grid.height}x{grid.width}"
        )
    g = sampling_coords(points_xy.to(maps.dtype), grid).unsqueeze(1)  # (B, 1, M, 2)
    # 'border' so that points in the outermost half pixel read the edge value; truly outside points are
    # overwritten by the callers, so unknown space is never mistaken for non-drivable.
    out = F.grid_sample(maps, g, mode="bilinear", padding_mode="border", align_corners=False)
    return out.squeeze(2).transpose(1, 2)


def safe_score_at(
    seg_mu: torch.Tensor,
    seg_sigma: torch.Tensor | None,
    points_xy: torch.Tensor,
    grid: BEVGrid,
    samples: int = 10,
    generator: torch.Generator | None = None,
    drivable: Sequence[int] = DRIVABLE_CLASSES,
    outside: float = 0.5,
) -> torch.Tensor:
    """S_safe (B, M) at ego points (B, M, 2): bilinear mu and sigma at the points, then Eq. 2-4.

    seg_sigma=None gives the deterministic score (sigma = 0). Points outside the grid get `outside`.
    """
    mu = sample_map_at(seg_mu, points_xy, grid)  # (B, M, K)
    sigma = None if seg_sigma is None else sample_map_at(seg_sigma, points_xy, grid).clamp_min(0.0)
    p_pos = positive_prob(expected_probs(mu, sigma, samples, generator, class_dim=-1), drivable, class_dim=-1)
    score = safe_score(p_pos)
    return _fill_outside(score, points_xy, grid, outside)


def drivable_prob_at(
    seg_mu: torch.Tensor,
    points_xy: torch.Tensor,
    grid: BEVGrid,
    drivable: Sequence[int] = DRIVABLE_CLASSES,
    outside: float = 0.5,
) -> torch.Tensor:
    """Deterministic drivable probability (B, M) = p_pos of softmax(mu) at ego points (B, M, 2)."""
    mu = sample_map_at(seg_mu, points_xy, grid)
    p_pos = positive_prob(torch.softmax(mu, dim=-1), drivable, class_dim=-1)
    return _fill_outside(p_pos, points_xy, grid, outside)


def make_score_fn(
    seg_mu: torch.Tensor,
    seg_sigma: torch.Tensor | None,
    grid: BEVGrid,
    *,
    mode: str = "safe",
    samples: int = 10,
    seed: int | None = 0,
    drivable: Sequence[int] = DRIVABLE_CLASSES,
    outside: float = 0.5,
) -> Callable[[torch.Tensor], torch.Tensor]:
    """A planner-facing `score_fn(points_xy (B, M, 2)) -> (B, M)` in [0, 1] (contracts.md).

    mode "safe": S_safe with MC sampling (seg_sigma=None gives sigma = 0); "drivable": deterministic p_pos.
    Each call re-seeds a fresh CPU generator with `seed` (None: global RNG), so scores are reproducible.
    """
    if mode not in ("safe", "drivable"):
        raise ValueError(f"score mode must be 'safe' or 'drivable', got {mode!r}")

    def score_fn(points_xy: torch.Tensor) -> torch.Tensor:
        if mode == "drivable":
            return drivable_prob_at(seg_mu, points_xy, grid, drivable, outside)
        gen = torch.Generator().manual_seed(seed) if seed is not None else None
        return safe_score_at(seg_mu, seg_sigma, points_xy, grid, samples, gen, drivable, outside)

    return score_fn


def _fill_outside(
    values: torch.Tensor, points_xy: torch.Tensor, grid: BEVGrid, outside: float
) -> torch.Tensor:
    if not 0.0 <= outside <= 1.0:
        raise ValueError(f"outside value must be in [0, 1], got {outside}")
    inside = grid.contains(points_xy)
    return torch.where(inside, values, torch.full_like(values, outside))


def _check_map(t: torch.Tensor, name: str) -> None:
    if not isinstance(t, torch.Tensor) or t.dim() != 4:
        raise ValueError(f"{name} must be a (B, C, H, W) tensor, got {getattr(t, 'shape', type(t))}")
