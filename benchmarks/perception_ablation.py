"""What makes the BEV map mean something at a profile? Short in-process trainings of one variant, one per
row of config overrides (finer queries, the stride-4 level, sampling points, ...), each measured on
held-out scenes: per-class IoU (argmax of the read-out's p-bar), ECE of p_pos, the AUROC of H from MC
p-bar vs H from softmax(mu) as drivable-error detectors, and the training seconds per step. The
`prior` row trains nothing: each pixel's class frequencies over the training scenes, what a map scores
without the cameras, the floor every other row has to beat.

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
from superad_perception.uncertainty import group_entropy, positive_prob, uncertainty_maps

#: The row that does not look at the images.
PRIOR = "prior"
#: Row name -> config overrides (dotted keys, as `superad train ... key=value`).
ROWS: dict[str, tuple[str, ...]] = {
    # Not trained: each pixel's class frequencies over the training scenes (`prior_reader`).
    PRIOR: (),
    "base": (),
    "q32": ("perception.bev_query_stride=2",),
    "stride4": ("perception.feature_levels=[0,1,2]",),
    "points2": ("perception.points_per_anchor=2",),
    "q32_stride4": ("perception.bev_query_stride=2", "perception.feature_levels=[0,1,2]"),
    "layers2": ("perception.num_encoder_layers=2",),
    # Inverse square root of the navtrain pixel frequency (100 cpu scenes), capped at 10.
    "classw": ("loss.seg_class_weights=[1,2,2.2,3.4,10,6.9,10]",),
    "centerline2": ("scenes.centerline_width=2.0",),
    # Twice the image resolution: at 128 x 64 the ground from 16 to 48 m ahead spans 7 image rows.
    "img256": ("scenes.image_width=256", "scenes.image_height=128"),
    # Larger peak learning rates (the cpu profile's is 1e-3): is the 150-step budget the limit?
    "lr3e-3": ("optim.lr=3e-3",),
    "lr1e-2": ("optim.lr=1e-2",),
}
#: IoU columns of the table: per class, and the two groups (`PerceptionMetrics.compute`).
IOUS_SHOWN = ("road", "road_surface", "drivable", "walkway", "centerline", "vehicle")


@torch.no_grad()
def measure(cfg, read, samples) -> dict[str, float]:
    """Perception metrics of a read-out on `samples`, plus the two entropies' AUROC for drivable errors.

    `read(batch)` returns the batch's read-out maps and its p_pos from softmax(mu) alone (no sigma).
    """
    metrics = PerceptionMetrics(cfg)
    h_mc, h_mu, err = [], [], []
    for start in range(0, len(samples), cfg.data.eval_batch_size):
        batch = collate_samples(samples[start : start + cfg.data.eval_batch_size])
        maps, p_mu = read(batch)
        metrics.update(maps, batch.bev_semantic)
        target = is_drivable(batch.bev_semantic, cfg.perception.drivable_classes)
        h_mc.append(maps.entropy.flatten())
        h_mu.append(group_entropy(p_mu).flatten())
        err.append(((maps.p_pos >= 0.5) != target).flatten())
    out = metrics.compute()
    errors = torch.cat(err)
    out["AUROC_H_mc"] = float(auroc(torch.cat(h_mc), errors))
    out["AUROC_H_mu"] = float(auroc(torch.cat(h_mu), errors))
    return out


def model_reader(cfg, model):
    """`measure`'s read-out of a trained model: its own read-out, and p_pos of softmax(mu)."""

    def read(batch):
        perception = model.perceive(batch)
        p_mu = positive_prob(torch.softmax(perception.seg_mu, 1), cfg.perception.drivable_classes)
        return model.read_out(perception), p_mu

    return read


def prior_reader(cfg, samples):
    """`measure`'s read-out of the no-image baseline: every pixel's class frequencies over `samples`.

    What a map scores without looking at the cameras (the road ahead, walkways at the sides): the
    floor a perception row has to beat. One count per class and pixel keeps every log finite.
    """
    k = cfg.perception.num_classes
    labels = torch.stack([torch.as_tensor(s.bev_semantic).long() for s in samples])
    counts = torch.nn.functional.one_hot(labels, k).sum(0).permute(2, 0, 1).float() + 1.0  # (K, H, W)
    log_freq = (counts / counts.sum(0, keepdim=True)).log()

    def read(batch):
        mu = log_freq.expand(batch.bev_semantic.shape[0], -1, -1, -1)
        maps = uncertainty_maps(mu, None, drivable=cfg.perception.drivable_classes)
        return maps, maps.p_pos

    return read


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
        if name == PRIOR:
            read, row = prior_reader(cfg, row_train), {"overrides": [], "s_per_step": 0.0, "params_M": 0.0}
        else:
            torch.manual_seed(cfg.seed)
            start = time.perf_counter()
            model = train(cfg, row_train, args.steps)
            seconds = time.perf_counter() - start
            read = model_reader(cfg, model)
            row = {
                "overrides": list(ROWS[name]),
                "s_per_step": seconds / args.steps,
                "params_M": sum(p.numel() for p in model.perception.parameters()) / 1e6,
            }
        for split, samples in row_eval.items():
            row.update({f"{split}.{k}": v for k, v in measure(cfg, read, samples).items()})
        rows[name] = row
        print(name, {k: round(v, 4) if isinstance(v, float) else v for k, v in row.items()}, flush=True)
    head = ["row", "overrides", "s/step", "params (M)"]
    for split in args.splits:
        head += [f"{split} IoU {c}" for c in IOUS_SHOWN] + [f"{split} mIoU", f"{split} ECE %"]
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
        if name == PRIOR:
            cells = [name, "no images: per-pixel class frequencies of the training scenes", "-", "-"]
        for split in args.splits:
            cells += [f"{r[f'{split}.IoU_{c}']:.2f}" for c in IOUS_SHOWN]
            cells += [f"{r[f'{split}.mIoU']:.2f}", f"{100 * r[f'{split}.ECE']:.1f}"]
        last = args.splits[-1]
        cells.append(f"{r[f'{last}.AUROC_H_mc']:.3f} / {r[f'{last}.AUROC_H_mu']:.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    write_report(args.out, args.name, {"rows": rows, "steps": args.steps}, "\n".join(lines))


if __name__ == "__main__":
    main()
