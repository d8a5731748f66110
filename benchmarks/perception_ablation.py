"""What makes the BEV map mean something at a profile? Short in-process trainings of one variant, one per
row of config overrides (finer queries, the stride-4 level, sampling points, ...), each measured on
held-out scenes: per-class IoU (argmax of the read-out's p-bar), ECE of p_pos, the AUROC of H from MC
p-bar vs H from softmax(mu) as drivable-error detectors, and the training seconds per step.

Every row trains ``--steps`` AdamW steps (sigma_spread.train: the config's lr, warm-up, cosine schedule)
on the same ``--train-scenes`` navtrain scenes with the same seed, so rows differ only by their
overrides. Seconds per step are wall clock on whatever else the machine runs: compare rows of one
invocation, or rerun the baseline row beside a change.

    python benchmarks/perception_ablation.py --out bench-results [--rows base q32 ...] [--steps 150]
"""

from __future__ import annotations

import time

import torch
from report import write_report
from sigma_spread import _samples, short_training_parser, train

from superad.config import load_config
from superad.evaluation.perception_metrics import PerceptionMetrics
from superad.scene_data.batch import collate_samples
from superad_perception.metrics import auroc, is_drivable
from superad_perception.uncertainty import group_entropy, positive_prob

#: Row name -> config overrides (dotted keys, as `superad train ... key=value`).
ROWS: dict[str, tuple[str, ...]] = {
    "base": (),
    "q32": ("perception.bev_query_stride=2",),
    "stride4": ("perception.feature_levels=[0,1,2]",),
    "points2": ("perception.points_per_anchor=2",),
    "q32_stride4": ("perception.bev_query_stride=2", "perception.feature_levels=[0,1,2]"),
    "layers2": ("perception.num_encoder_layers=2",),
    # Inverse square root of the navtrain pixel frequency (100 cpu scenes), capped at 10.
    "classw": ("loss.seg_class_weights=[1,2,2.2,3.4,10,6.9,10]",),
    "centerline2": ("scenes.centerline_width=2.0",),
}
CLASSES_SHOWN = ("road", "walkway", "centerline", "vehicle")


@torch.no_grad()
def measure(cfg, model, samples) -> dict[str, float]:
    """Perception metrics of `model` on `samples`, plus the two entropies' AUROC for drivable errors."""
    metrics = PerceptionMetrics(cfg)
    h_mc, h_mu, err = [], [], []
    for start in range(0, len(samples), cfg.data.eval_batch_size):
        batch = collate_samples(samples[start : start + cfg.data.eval_batch_size])
        perception = model.perceive(batch)
        maps = model.read_out(perception)
        metrics.update(maps, batch.bev_semantic)
        p_mu = positive_prob(torch.softmax(perception.seg_mu, 1), cfg.perception.drivable_classes)
        target = is_drivable(batch.bev_semantic, cfg.perception.drivable_classes)
        h_mc.append(maps.entropy.flatten())
        h_mu.append(group_entropy(p_mu).flatten())
        err.append(((maps.p_pos >= 0.5) != target).flatten())
    out = metrics.compute()
    errors = torch.cat(err)
    out["AUROC_H_mc"] = float(auroc(torch.cat(h_mc), errors))
    out["AUROC_H_mu"] = float(auroc(torch.cat(h_mu), errors))
    return out


def main() -> None:
    ap = short_training_parser(__doc__.splitlines()[0], "perception_ablation")
    ap.add_argument("--rows", nargs="+", default=list(ROWS), choices=list(ROWS))
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    base_cfg = load_config(args.profile, variant=args.variant)
    train_set = _samples(base_cfg, "navtrain", args.train_scenes)
    eval_sets = {split: _samples(base_cfg, split, args.eval_scenes) for split in args.splits}
    rows = {}
    for name in args.rows:
        cfg = load_config(args.profile, variant=args.variant, overrides=ROWS[name])
        row_train, row_eval = train_set, eval_sets
        if cfg.scenes != base_cfg.scenes:  # a row that changes the world trains and is scored on its own
            row_train = _samples(cfg, "navtrain", args.train_scenes)
            row_eval = {split: _samples(cfg, split, args.eval_scenes) for split in args.splits}
        torch.manual_seed(cfg.seed)
        start = time.perf_counter()
        model = train(cfg, row_train, args.steps)
        seconds = time.perf_counter() - start
        row = {
            "overrides": list(ROWS[name]),
            "s_per_step": seconds / args.steps,
            "params_M": sum(p.numel() for p in model.perception.parameters()) / 1e6,
        }
        for split, samples in row_eval.items():
            row.update({f"{split}.{k}": v for k, v in measure(cfg, model, samples).items()})
        rows[name] = row
        print(name, {k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()}, flush=True)
    head = ["row", "overrides", "s/step", "params (M)"]
    for split in args.splits:
        head += [f"{split} IoU {c}" for c in CLASSES_SHOWN] + [f"{split} mIoU", f"{split} ECE %"]
    head += [f"{args.splits[-1]} AUROC H_mc / H_mu"]
    lines = [
        f"Perception after {args.steps} steps ({args.profile}, {args.variant}, {args.train_scenes} navtrain "
        f"scenes, {args.eval_scenes} scenes per split, {args.threads} threads)",
        "",
        "| " + " | ".join(head) + " |",
        "|---" * len(head) + "|",
    ]
    for name, r in rows.items():
        cells = [name, " ".join(r["overrides"]) or "-", f"{r['s_per_step']:.2f}", f"{r['params_M']:.2f}"]
        for split in args.splits:
            cells += [f"{r[f'{split}.IoU_{c}']:.2f}" for c in CLASSES_SHOWN]
            cells += [f"{r[f'{split}.mIoU']:.2f}", f"{100 * r[f'{split}.ECE']:.1f}"]
        last = args.splits[-1]
        cells.append(f"{r[f'{last}.AUROC_H_mc']:.3f} / {r[f'{last}.AUROC_H_mu']:.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    write_report(args.out, args.name, {"rows": rows, "steps": args.steps}, "\n".join(lines))


if __name__ == "__main__":
    main()
