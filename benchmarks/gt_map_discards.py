"""Does the map scorer leave expert plans alone when the map is perfect? Ground-truth BEV maps fed to the
`seg` scorer, scoring each scene's expert trajectory, for the scoring rules one can choose.

For every scene of ``--split`` at ``--profile`` (its first ``--scenes``), the target classes become a
one-hot p-bar, p_pos = the sum over the drivable group, S_safe (Eq. 4) and the scorer's path score of
the expert plan (the min over the footprint points swept along the path). Reports the share of expert
plans discarded (path score < the scorer's ``discard_below``) and penalised (path score < 0.99, which
lowers their rank by the product), for each rule: the footprint points read, the off-grid score, and
whether the dynamic agents' t = 0 cells count as drivable, the footprint margin. The first row is the
configured default; each discarded plan is attributed to the class of the pixel under its lowest-scoring
footprint point (or "off grid").

    python benchmarks/gt_map_discards.py --out bench-results [--profile cpu] [--split navtest] [--scenes 128]
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np
import torch
from report import write_report

from superad.config import load_config
from superad_contracts import BEV_CLASSES, DRIVABLE_CLASSES
from superad_perception.metrics import is_drivable
from superad_perception.uncertainty import safe_score
from superad_planning.scoring import ScoringEvidence, path_min_scores
from superad_scenes.generate import generate_scene

STATIC_GROUP = DRIVABLE_CLASSES


def discard_rates(
    semantic: torch.Tensor, experts: torch.Tensor, grid, scoring, drivable
) -> tuple[float, float, dict[str, int]]:
    """(discarded, penalised) shares of the expert paths (N, 8, 3) on the ground-truth maps (N, H, W), and
    the discarded plans counted by why: the class of the pixel under each one's lowest-scoring point."""
    s_map = safe_score(is_drivable(semantic, drivable).float())
    evidence = ScoringEvidence.from_map(s_map, grid, scoring)
    read: list[tuple[torch.Tensor, torch.Tensor]] = []

    def recording_fn(points_xy: torch.Tensor) -> torch.Tensor:
        values = evidence.score_fn(points_xy)
        read.append((points_xy, values))
        return values

    path = path_min_scores(experts[:, None], recording_fn, scoring)[:, 0]
    threshold = scoring.scorer().discard_below
    discarded = path < threshold
    points, values = read[0]
    worst = points[torch.arange(len(points)), values.argmin(dim=1)]  # (N, 2) the lowest-scoring point
    pixel = np.floor(grid.ego_to_pixel(worst.numpy())).astype(int)
    rows, cols = pixel[:, 0], pixel[:, 1]
    reasons: dict[str, int] = {}
    for n in torch.nonzero(discarded).flatten().tolist():
        on_grid = 0 <= rows[n] < grid.height and 0 <= cols[n] < grid.width
        name = BEV_CLASSES[int(semantic[n, rows[n], cols[n]])] if on_grid else "off grid"
        reasons[name] = reasons.get(name, 0) + 1
    return float(discarded.float().mean()), float((path < 0.99).float().mean()), reasons


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--split", default="navtest")
    ap.add_argument("--scenes", type=int, default=128)
    args = ap.parse_args()
    cfg = load_config(args.profile, variant="full")
    samples = [generate_scene(args.split, i, cfg.data.scene_seed, cfg.scenes)[0] for i in range(args.scenes)]
    semantic = torch.from_numpy(np.stack([s.bev_semantic for s in samples])).long()
    experts = torch.from_numpy(np.stack([s.trajectory for s in samples])).float()
    grid, base = cfg.perception.grid, cfg.planner.scoring
    group = cfg.perception.drivable_classes
    rules = {
        "default": (base, group),
        "exact box (margin 0)": (replace(base, footprint_margin=0.0), group),
        "margin 0.5 m": (replace(base, footprint_margin=0.5), group),
        "dynamic agents non-drivable": (base, STATIC_GROUP),
        "off-grid scores 0.5": (replace(base, outside_score=0.5), group),
        "rear axle only": (replace(base, footprint="axle"), group),
        "outline (axle, corners, midpoints)": (replace(base, footprint="outline"), group),
        "previous rule (axle, off-grid 0.5, agents non-drivable)": (
            replace(base, footprint="axle", outside_score=0.5),
            STATIC_GROUP,
        ),
    }
    rows = {}
    for name, (scoring, drivable) in rules.items():
        discarded, penalised, reasons = discard_rates(semantic, experts, grid, scoring, drivable)
        rows[name] = {
            "discarded": discarded,
            "penalised": penalised,
            "reasons": reasons,
            "footprint": scoring.footprint,
            "margin": scoring.footprint_margin if scoring.footprint != "axle" else None,
            "outside_score": scoring.outside_score,
            "drivable": [BEV_CLASSES[c] for c in drivable],
        }
    lines = [
        f"Expert plans on ground-truth maps ({args.profile}, {args.split}, {args.scenes} scenes, "
        f"discard below S_safe {base.scorer().discard_below}); why = the class under the lowest-scoring "
        "footprint point of each discarded plan",
        "",
        "| rule | footprint | margin (m) | off-grid score | drivable group | discarded | penalised (< 0.99) "
        "| discarded, why |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, r in rows.items():
        why = ", ".join(f"{k} {v}" for k, v in sorted(r["reasons"].items(), key=lambda kv: -kv[1])) or "-"
        margin = "-" if r["margin"] is None else f"{r['margin']:g}"
        lines.append(
            f"| {name} | {r['footprint']} | {margin} | {r['outside_score']} | {', '.join(r['drivable'])} | "
            f"{100 * r['discarded']:.1f} % | {100 * r['penalised']:.1f} % | {why} |"
        )
    write_report(args.out, "gt_map_discards", {"rows": rows, "scenes": args.scenes}, "\n".join(lines))


if __name__ == "__main__":
    main()
