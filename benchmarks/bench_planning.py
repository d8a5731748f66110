"""Benchmark of superad-planning: planner latency per sample (2 truncated DDIM steps vs a 20-step schedule)
and the cost of each candidate-scoring mode, at the small (cpu) and full profiles.

Usage: python benchmarks/bench_planning.py --out bench-results [--profiles small full] [--reps 5]

Writes OUT/planning.json and OUT/planning.md and prints a table. Times are medians over `reps` runs on one
thread (torch.set_num_threads(1)), batch 1, random inputs (latency does not depend on their values). The
full profile pools the 256 x 256 BEV to 64 x 64 (bev_pool = 4), the size DiffusionDrive plans on. Scoring
runs on the K anchors as candidates (realistic path lengths). Scoring costs are also given as ratios to
the 2-step planner call measured in the same process, which is what stays comparable on a noisy machine.
"""

from __future__ import annotations

import argparse
import platform
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from report import write_report
from timing import median_time
from tqdm import tqdm

from superad_planning import (
    BEVGrid,
    DiffusionPlanner,
    PlannerConfig,
    PlannerInputs,
    ScoringConfig,
    ScoringEvidence,
    VectorMap,
    fit_anchors,
    score_candidates,
)


@dataclass(frozen=True)
class Profile:
    """One benchmarked size: the planner config and its BEV grid."""

    name: str
    """Profile label in the tables."""
    config: PlannerConfig
    """Planner size (d_model, heads, FFN, feature channels)."""
    grid: BEVGrid
    """BEV grid the features and score maps live on."""


PROFILES = {
    "small": Profile("small", PlannerConfig(), BEVGrid(resolution=1.0)),
    "full": Profile(
        "full",
        PlannerConfig(
            feature_channels=256, bev_pool=4, d_model=256, num_heads=8, ffn_dim=1024, point_embed_dim=64
        ),
        BEVGrid(resolution=0.25),
    ),
}
#: Vector-map size for vector_unc: E polylines of P points (UncAD uses 20 points per element).
MAP_ELEMENTS, MAP_POINTS = 20, 20
#: Batch of the vector_unc evaluation-size case (the cpu profile's data.eval_batch_size).
EVAL_BATCH = 32


def _anchors(k: int) -> np.ndarray:
    rng = np.random.default_rng(0)
    n = 400
    speed, yaw = rng.uniform(1, 12, n), rng.uniform(-0.25, 0.25, n)
    t = np.arange(1, 9) * 0.5
    h = yaw[:, None] * t
    x = speed[:, None] * np.sin(h + 1e-9) / (yaw[:, None] + 1e-9)
    y = speed[:, None] * (1 - np.cos(h)) / (yaw[:, None] + 1e-9)
    return fit_anchors(np.stack([x, y, h], -1).astype(np.float32), k=k, seed=0, restarts=1)


def _vector_batch(anchors: torch.Tensor, reps: int) -> dict[str, float]:
    """vector_unc's violation count at evaluation size (batch EVAL_BATCH, the cpu profile's 40 x 20 map),
    as it runs (one scene and a cache-sized slice of candidates at a time) and as one whole-batch pass
    (the slice made larger than the batch): the same counts, timed in the same process."""
    from superad_planning.scoring import boundaries

    gen = torch.Generator().manual_seed(1)
    b, e, p = EVAL_BATCH, 40, MAP_POINTS
    candidates = anchors[None].repeat(b, 1, 1, 1)
    vmap = VectorMap(
        torch.randn(b, e, p, 2, generator=gen) * 15,
        torch.rand(b, e, p, 2, generator=gen) + 0.1,
        torch.randn(b, e, 2, generator=gen),
    )
    sliced = boundaries._CHUNK_ELEMENTS
    out = {"vector_b32_ms": 1e3 * median_time(lambda: boundaries.vector_violations(candidates, vmap), reps)}
    want = boundaries.vector_violations(candidates, vmap)
    boundaries._CHUNK_ELEMENTS = 1 << 62
    try:
        out["vector_b32_whole_ms"] = 1e3 * median_time(
            lambda: boundaries.vector_violations(candidates, vmap), max(reps // 2, 1)
        )
        if not torch.equal(boundaries.vector_violations(candidates, vmap), want):
            raise AssertionError("vector_violations: sliced and whole-batch counts differ")
    finally:
        boundaries._CHUNK_ELEMENTS = sliced
    out["vector_b32_speedup"] = out["vector_b32_whole_ms"] / out["vector_b32_ms"]
    return out


def bench_profile(profile: Profile, reps: int) -> dict[str, float]:
    cfg, grid = profile.config, profile.grid
    torch.manual_seed(0)
    model = DiffusionPlanner(cfg, grid, _anchors(cfg.num_anchors)).eval()
    gen = torch.Generator().manual_seed(0)
    inputs = PlannerInputs(
        torch.randn(1, cfg.feature_channels, grid.height, grid.width, generator=gen),
        torch.randn(1, 30, cfg.feature_channels, generator=gen),
        torch.randn(1, cfg.ego_status_dim, generator=gen),
    )
    row: dict[str, float] = {"params_M": sum(p.numel() for p in model.parameters()) / 1e6}
    with torch.no_grad():
        row["plan_2step_ms"] = 1e3 * median_time(lambda: model.forward_infer(inputs, steps=2), reps)
        row["plan_20step_ms"] = 1e3 * median_time(
            lambda: model.forward_infer(inputs, steps=20), max(reps // 2, 1)
        )
        # Score the anchors themselves: realistic path lengths, unlike an untrained decoder's output.
        candidates = model.anchors[None].clone()
        logits = torch.randn(1, cfg.num_anchors, generator=gen)
        s_map = torch.rand(1, grid.height, grid.width, generator=gen)
        pts = torch.randn(1, MAP_ELEMENTS, MAP_POINTS, 2, generator=gen) * 15
        vmap = VectorMap(
            pts,
            torch.rand(1, MAP_ELEMENTS, MAP_POINTS, 2, generator=gen) + 0.1,
            torch.randn(1, MAP_ELEMENTS, 2),
        )
        cases = {
            "none": (ScoringConfig(mode="none"), None, None),
            "seg": (ScoringConfig(mode="seg", footprint="axle"), s_map, None),
            "seg_footprint": (ScoringConfig(mode="seg", footprint="outline"), s_map, None),
            "vector_unc": (ScoringConfig(mode="vector_unc"), None, vmap),
        }
        for name, (scfg, smap, vm) in cases.items():
            ev = (
                ScoringEvidence(vector_map=vm) if smap is None else ScoringEvidence.from_map(smap, grid, scfg)
            )
            row[f"score_{name}_ms"] = 1e3 * median_time(
                lambda scfg=scfg, ev=ev: score_candidates(candidates, logits, scfg, ev), reps
            )
        row.update(_vector_batch(model.anchors, reps))
    row["ratio_20_vs_2"] = row["plan_20step_ms"] / row["plan_2step_ms"]
    for name in ("none", "seg", "seg_footprint", "vector_unc"):
        row[f"score_{name}_vs_plan"] = row[f"score_{name}_ms"] / row["plan_2step_ms"]
    return row


def to_markdown(results: dict[str, dict[str, float]]) -> str:
    lines = [
        "# superad-planning benchmark (CPU, 1 thread, batch 1, medians)",
        "",
        "| profile | params (M) | plan 2-step (ms) | plan 20-step (ms) | 20/2 | score none | seg "
        "| seg+footprint | vector_unc (ms) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        lines.append(
            f"| {name} | {r['params_M']:.2f} | {r['plan_2step_ms']:.1f} | {r['plan_20step_ms']:.1f} | "
            f"{r['ratio_20_vs_2']:.1f}x | {r['score_none_ms']:.2f} | {r['score_seg_ms']:.2f} | "
            f"{r['score_seg_footprint_ms']:.2f} | {r['score_vector_unc_ms']:.2f} |"
        )
    lines += ["", "Scoring cost as a fraction of the 2-step planner call (same process):", ""]
    lines += [
        "| profile | none | seg | seg+footprint | vector_unc |",
        "|---|---|---|---|---|",
    ]
    for name, r in results.items():
        cells = " | ".join(
            f"{r[f'score_{m}_vs_plan']:.3f}" for m in ("none", "seg", "seg_footprint", "vector_unc")
        )
        lines.append(f"| {name} | {cells} |")
    lines += [
        "",
        f"vector_unc's violation count at evaluation size (batch {EVAL_BATCH}, 40 boundaries x "
        f"{MAP_POINTS} points, the K anchors as candidates): sliced per scene and cache-sized candidate "
        "slices, as it runs, against one whole-batch pass (same counts, same process):",
        "",
        "| profile | sliced (ms) | whole batch (ms) | speed-up |",
        "|---|---|---|---|",
    ]
    for name, r in results.items():
        lines.append(
            f"| {name} | {r['vector_b32_ms']:.1f} | {r['vector_b32_whole_ms']:.1f} | "
            f"{r['vector_b32_speedup']:.2f}x |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--profiles", nargs="+", default=list(PROFILES), choices=list(PROFILES))
    parser.add_argument("--reps", type=int, default=5, help="timed repetitions per measurement (median)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    results = {}
    for name in tqdm(args.profiles, desc="planning bench", unit="profile"):
        results[name] = bench_profile(PROFILES[name], args.reps)
    meta = {
        "python": sys.version.split()[0],
        "torch": torch.__version__,
        "machine": platform.machine(),
        "threads": 1,
    }
    write_report(args.out, "planning", {"meta": meta, "results": results}, to_markdown(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
