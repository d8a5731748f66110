"""Benchmark of superad-perception: forward, forward+backward time per sample, and the S_safe read-out cost.

Usage: python benchmarks/bench_perception.py --out bench-results [--profiles smoke cpu] [--reps 5]

Writes OUT/perception.json and OUT/perception.md and prints a table. Times are medians over `reps`
runs on one thread (torch.set_num_threads(1)); the read-out costs are also given as ratios to the
forward pass measured in the same process, which is what stays comparable on a noisy shared machine.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
from pathlib import Path

import torch
from report import write_report
from timing import median_time
from tqdm import tqdm

from superad.config import known_profiles, load_config
from superad_losses import mc_perception_loss
from superad_perception import BEVPerception
from superad_perception.uncertainty import safe_score_at, uncertainty_maps

#: Planner path points scored per sample: 20 candidates x 8 poses.
PATH_POINTS = 160


def _rig(batch: int, cams: int, hw: tuple[int, int]) -> tuple[torch.Tensor, torch.Tensor]:
    """A fan of level cameras (contracts.md frames): intrinsics (B, N, 3, 3), cam_to_ego (B, N, 4, 4)."""
    h, w = hw
    f = (w / 2) / math.tan(math.radians(35))
    k = torch.tensor([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
    mats = []
    for i in range(cams):
        yaw = (i - (cams - 1) / 2) * -1.0
        t = torch.eye(4)
        t[:3, 0] = torch.tensor([math.sin(yaw), -math.cos(yaw), 0.0])
        t[:3, 1] = torch.tensor([0.0, 0.0, -1.0])
        t[:3, 2] = torch.tensor([math.cos(yaw), math.sin(yaw), 0.0])
        t[:3, 3] = torch.tensor([1.5, 0.0, 1.6])
        mats.append(t)
    return k.expand(batch, cams, 3, 3).clone(), torch.stack(mats).expand(batch, cams, 4, 4).clone()


def bench_profile(name: str, batch: int, cams: int, reps: int) -> dict:
    """All measurements for one profile; seconds are per sample (batch time / batch)."""
    torch.manual_seed(0)
    run = load_config(name, variant="full")  # the profile's perception model and rendered image size
    cfg, image_hw = run.perception, (run.scenes.image_height, run.scenes.image_width)
    model = BEVPerception(cfg)
    k, e = _rig(batch, cams, image_hw)
    images = torch.rand(batch, cams, 3, *image_hw, generator=torch.Generator().manual_seed(0))
    target = torch.randint(0, 7, (batch, cfg.grid.height, cfg.grid.width))

    def forward() -> None:
        with torch.no_grad():
            model(images, k, e)

    def forward_backward() -> None:
        out = model(images, k, e)
        loss = mc_perception_loss(out.seg_mu, out.seg_sigma, target, samples=cfg.mc_samples)
        loss = loss + sum(
            t.float().mean() for t in (out.det_boxes, out.det_logits, out.map_points, out.map_scale)
        )
        model.zero_grad(set_to_none=True)
        loss.backward()

    model.eval()
    t_fwd = median_time(forward, reps)
    model.train()
    t_fb = median_time(forward_backward, reps)
    model.eval()
    with torch.no_grad():
        out = model(images, k, e)
    mu, sigma = out.seg_mu, out.seg_sigma
    pts = torch.rand(batch, PATH_POINTS, 2, generator=torch.Generator().manual_seed(1)) * 40 - torch.tensor(
        [0, 20.0]
    )
    t_samples = cfg.mc_samples

    def full_map() -> None:
        uncertainty_maps(mu, sigma, t_samples, torch.Generator().manual_seed(0))

    def full_map_det() -> None:
        uncertainty_maps(mu, None)

    def path_points() -> None:
        safe_score_at(mu, sigma, pts, cfg.grid, t_samples, torch.Generator().manual_seed(0))

    def path_points_det() -> None:
        safe_score_at(mu, None, pts, cfg.grid)

    readout = {
        "full_map_mc": median_time(full_map, reps),
        "full_map_deterministic": median_time(full_map_det, reps),
        "path_points_mc": median_time(path_points, reps),
        "path_points_deterministic": median_time(path_points_det, reps),
    }
    return {
        "profile": name,
        "batch": batch,
        "cameras": cams,
        "image_hw": list(image_hw),
        "bev_hw": [cfg.grid.height, cfg.grid.width],
        "mc_samples": t_samples,
        "path_points": PATH_POINTS,
        "parameters": sum(p.numel() for p in model.parameters()),
        "forward_s_per_sample": t_fwd / batch,
        "forward_backward_s_per_sample": t_fb / batch,
        "forward_backward_s_per_batch": t_fb,
        "readout_s_per_sample": {k2: v / batch for k2, v in readout.items()},
        "readout_over_forward": {k2: v / t_fwd for k2, v in readout.items()},
    }


def to_markdown(results: list[dict]) -> str:
    lines = [
        "# bench_perception",
        "",
        "Median per-sample times on one thread; read-out ratios are relative to the forward pass "
        f"(batch of B, {PATH_POINTS} path points, T = profile mc_samples).",
        "",
        "| profile | B | params | fwd ms | fwd+bwd ms | full map MC / fwd | full map det / fwd | "
        "path MC / fwd | path det / fwd |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        ratio = r["readout_over_forward"]
        lines.append(
            f"| {r['profile']} (T={r['mc_samples']}) | {r['batch']} | {r['parameters']:,} | "
            f"{1e3 * r['forward_s_per_sample']:.2f} | {1e3 * r['forward_backward_s_per_sample']:.2f} | "
            f"{ratio['full_map_mc']:.3f} | {ratio['full_map_deterministic']:.4f} | "
            f"{ratio['path_points_mc']:.4f} | {ratio['path_points_deterministic']:.4f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="output directory for perception.json/.md")
    parser.add_argument("--profiles", nargs="+", default=["smoke", "cpu"], choices=known_profiles())
    parser.add_argument("--batch", type=int, default=4, help="samples per batch")
    parser.add_argument("--cameras", type=int, default=3, help="cameras per sample")
    parser.add_argument("--reps", type=int, default=5, help="timed repetitions (median reported)")
    args = parser.parse_args(argv)
    if args.batch < 1 or args.cameras < 1 or args.reps < 1:
        parser.error("--batch, --cameras and --reps must be >= 1")
    torch.set_num_threads(1)
    results = [
        bench_profile(p, args.batch, args.cameras, args.reps) for p in tqdm(args.profiles, desc="profiles")
    ]
    payload = {
        "benchmark": "perception",
        "torch": torch.__version__,
        "python": platform.python_version(),
        "threads": torch.get_num_threads(),
        "results": results,
    }
    write_report(args.out, "perception", payload, to_markdown(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
