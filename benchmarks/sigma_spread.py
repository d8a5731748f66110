"""Does the segmentation sigma learn? A short in-process training of one variant at a profile, then the
spread of the predicted sigma and what it adds to mu as an error detector on held-out scenes.

Trains ``--steps`` AdamW steps (the config's lr, warm-up and cosine schedule) on ``--train-scenes``
navtrain scenes generated in memory (batch ``data.batch_size``), then reads ``--eval-scenes`` scenes of
each ``--splits`` entry: quantiles of sigma (every pixel and class), of the per-pixel mean sigma, the mean
|p_pos(MC p-bar) - p_pos(softmax mu)|, and the AUROC of H_group from MC p-bar, H_group from softmax(mu)
and mean sigma for detecting drivable-group errors of the softmax(mu) map (p_pos >= 0.5 vs the target).
Only the model code differs between two checkouts, so running this script from each (PYTHONPATH) gives
the before / after of a change to the sigma head.

    python benchmarks/sigma_spread.py --out bench-results [--profile cpu] [--variant full] [--steps 150]
"""

from __future__ import annotations

import argparse
import math

import numpy as np
import torch
from report import write_report

from superad.config import load_config
from superad.modeling.driving_model import DrivingModel
from superad.modeling.loss import TrainingLoss
from superad.modeling.schedule import warmup_cosine_factor
from superad.scene_data.batch import collate_samples
from superad.scene_data.dataset import TrainingSample, training_sample
from superad_perception.metrics import auroc, is_drivable
from superad_perception.uncertainty import group_entropy, positive_prob
from superad_planning.anchors import fit_anchors
from superad_scenes.generate import generate_scene


def _samples(cfg, split: str, n: int) -> list[TrainingSample]:
    out = []
    for i in range(n):
        sample, scene = generate_scene(split, i, cfg.data.scene_seed, cfg.scenes)
        out.append(training_sample(sample, scene, cfg))
    return out


def train(cfg, samples: list[TrainingSample], steps: int) -> DrivingModel:
    anchors = fit_anchors(np.stack([s.trajectory for s in samples]), k=cfg.planner.num_anchors, seed=cfg.seed)
    model = DrivingModel(cfg, anchors)
    loss_fn = TrainingLoss(cfg)
    o = cfg.optim
    opt = torch.optim.AdamW(model.parameters(), lr=o.lr, betas=o.betas, weight_decay=o.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt,
        lambda s: warmup_cosine_factor(
            s, warmup_steps=min(o.warmup_steps, steps - 1), total_steps=steps, min_ratio=o.min_lr / o.lr
        ),
    )
    rng = np.random.default_rng(cfg.seed)
    bs = cfg.data.batch_size
    model.train()
    for _ in range(steps):
        batch = collate_samples([samples[i] for i in rng.choice(len(samples), bs, replace=False)])
        terms = loss_fn(model(batch), batch, model)
        opt.zero_grad()
        loss_fn.total(terms).backward()
        opt.step()
        sched.step()
    return model.eval()


@torch.no_grad()
def measure(cfg, model: DrivingModel, samples: list[TrainingSample]) -> dict[str, float]:
    sig, mean_sig, h_mc, h_det, err, gap = [], [], [], [], [], []
    for start in range(0, len(samples), cfg.data.eval_batch_size):
        batch = collate_samples(samples[start : start + cfg.data.eval_batch_size])
        perception = model.perceive(batch)
        maps = model.read_out(perception)
        p_det = positive_prob(torch.softmax(perception.seg_mu, 1), cfg.perception.drivable_classes)
        target = is_drivable(batch.bev_semantic, cfg.perception.drivable_classes)
        sig.append(perception.seg_sigma.flatten())
        mean_sig.append(perception.seg_sigma.mean(1).flatten())
        h_mc.append(maps.entropy.flatten())
        h_det.append(group_entropy(p_det).flatten())
        err.append(((p_det >= 0.5) != target).flatten())
        gap.append((maps.p_pos - p_det).abs().flatten())
    sig, mean_sig = torch.cat(sig), torch.cat(mean_sig)
    errors = torch.cat(err)
    q = torch.tensor([0.01, 0.5, 0.99])
    out = {f"sigma_q{int(p * 100):02d}": float(v) for p, v in zip(q, torch.quantile(sig[:1_000_000], q))}
    out.update({f"mean_sigma_q{int(p * 100):02d}": float(v) for p, v in zip(q, torch.quantile(mean_sig, q))})
    out["p_pos_gap"] = float(torch.cat(gap).mean())
    out["error_rate"] = float(errors.float().mean())
    for name, signal in (("H_mc", h_mc), ("H_mu", h_det), ("mean_sigma", [mean_sig])):
        out[f"AUROC_{name}"] = float(auroc(torch.cat(signal), errors)) if errors.any() else math.nan
    return out


def short_training_parser(description: str, name: str) -> argparse.ArgumentParser:
    """The arguments of a short in-process training and its held-out measurement (this script's and
    perception_ablation's)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out", required=True)
    ap.add_argument("--profile", default="cpu")
    ap.add_argument("--variant", default="full")
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--train-scenes", type=int, default=600)
    ap.add_argument("--eval-scenes", type=int, default=64)
    ap.add_argument("--splits", nargs="+", default=["navtest", "navhard"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--name", default=name, help="report file name (OUT/<name>.json, .md)")
    return ap


def main() -> None:
    args = short_training_parser(__doc__.splitlines()[0], "sigma_spread").parse_args()
    torch.set_num_threads(args.threads)
    cfg = load_config(args.profile, variant=args.variant)
    torch.manual_seed(cfg.seed)
    model = train(cfg, _samples(cfg, "navtrain", args.train_scenes), args.steps)
    rows = {split: measure(cfg, model, _samples(cfg, split, args.eval_scenes)) for split in args.splits}
    keys = list(next(iter(rows.values())))
    lines = [
        f"sigma after {args.steps} steps ({args.profile}, {args.variant}, "
        f"{args.train_scenes} navtrain scenes)",
        "",
        "| split | " + " | ".join(keys) + " |",
        "|---" * (len(keys) + 1) + "|",
    ]
    lines += [f"| {s} | " + " | ".join(f"{r[k]:.4g}" for k in keys) + " |" for s, r in rows.items()]
    write_report(args.out, args.name, {"rows": rows, "steps": args.steps}, "\n".join(lines))


if __name__ == "__main__":
    main()
