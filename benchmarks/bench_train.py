"""Training and inference cost of each variant at the cpu profile, relative to the `bev` baseline.

For every variant: the optimiser step (forward, loss, backward, AdamW) on one real navtrain batch, the
inference pass (perception, truncated diffusion, scoring and selection) per scene, and the NAVSIM
scoring of the chosen trajectories per scene. Batches are generated directly with
``superad_scenes.generate_sample`` (no cache build), so the benchmark stays well under two minutes.
The machine is shared: ratios against ``bev``, measured in the same process, are the figures to read;
absolute times are best-of-N and noisy.

    python benchmarks/bench_train.py --out bench-results [--repeats 3] [--threads 2]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch
from report import write_report

from superad.config import load_config
from superad.lightning_module import inference_generator
from superad.modeling.driving_model import DrivingModel
from superad.modeling.loss import TrainingLoss
from superad.scene_data.batch import collate_samples
from superad.scene_data.dataset import TrainingSample
from superad_eval.evaluate import score_scenes
from superad_planning.anchors import fit_anchors
from superad_scenes.generate import generate_scene

VARIANTS = ("bev", "bev_seg", "bev_seg_unc", "bev_vector_unc", "bev_seg_lane", "full")


def _best(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def _batch(cfg, n: int) -> tuple[dict, dict]:
    from superad_planning.centerline import centerline_distance_map

    samples, scenes = [], {}
    for i in range(n):
        sample, scene = generate_scene("navtrain", i, cfg.data.scene_seed, cfg.scenes)
        dist = centerline_distance_map(sample.bev_semantic, cfg.scenes.bev.resolution)
        fields = {k: getattr(sample, k) for k in sample.__dataclass_fields__}
        samples.append(TrainingSample(**fields, centerline_distance=dist))
        scenes[scene.token] = scene
    return collate_samples(samples), scenes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="folder for train.json and train.md")
    parser.add_argument("--repeats", type=int, default=3, help="timed repetitions (best is kept)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    base = load_config("cpu", variant="bev")
    batch, scenes = _batch(base, base.data.batch_size)
    # Anchors from a few more expert trajectories than the batch holds (k-means needs N >= K).
    extra = [generate_scene("navtrain", 100 + i, base.data.scene_seed, base.scenes)[0] for i in range(8)]
    pool = np.concatenate([batch["trajectory"].numpy(), np.stack([s.trajectory for s in extra])])
    anchors = fit_anchors(pool, k=base.planner.num_anchors, seed=0)
    rows = []
    for variant in VARIANTS:
        cfg = load_config("cpu", variant=variant)
        torch.manual_seed(0)
        model, loss_fn = DrivingModel(cfg, anchors), TrainingLoss(cfg)
        optimizer = torch.optim.AdamW(model.parameters(), lr=1e-4)

        def step(model=model, loss_fn=loss_fn, optimizer=optimizer) -> None:
            model.train()
            out = model(batch)
            loss = loss_fn.total(loss_fn(out, batch, model))
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()

        step()  # warm-up (allocations, first-call overheads)
        step_s = _best(step, args.repeats)
        model.eval()
        chosen = {}

        def infer(model=model, cfg=cfg, chosen=chosen) -> None:
            out = model.plan(batch, inference_generator(cfg.seed, 0))
            chosen.update(zip(batch["token"], out.selection.chosen.numpy()))

        infer()
        infer_s = _best(infer, args.repeats)
        score_s = _best(lambda chosen=chosen: score_scenes(scenes, chosen), 1)
        rows.append({"variant": variant, "step_s": step_s, "infer_s_per_scene": infer_s / len(chosen),
                     "score_s_per_scene": score_s / len(chosen)})  # fmt: skip
    bev = rows[0]
    for row in rows:
        row["step_vs_bev"] = row["step_s"] / bev["step_s"]
        row["infer_vs_bev"] = row["infer_s_per_scene"] / bev["infer_s_per_scene"]
    batch_size = base.data.batch_size
    meta = {"profile": "cpu", "batch_size": batch_size, "threads": args.threads, "repeats": args.repeats}
    lines = [
        f"# bench_train (cpu profile, batch {batch_size}, {args.threads} threads, best of {args.repeats})",
        "",
        "| variant | step (s) | x bev | inference (ms/scene) | x bev | EPDMS scoring (ms/scene) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['variant']} | {r['step_s']:.3f} | {r['step_vs_bev']:.2f} "
            f"| {1000 * r['infer_s_per_scene']:.1f} | {r['infer_vs_bev']:.2f} "
            f"| {1000 * r['score_s_per_scene']:.1f} |"
        )
    write_report(args.out, "train", {"meta": meta, "rows": rows}, "\n".join(lines) + "\n")
    scoring = np.mean([r["score_s_per_scene"] for r in rows])
    print(f"steps/s at bev: {1 / bev['step_s']:.2f}; EPDMS scoring {scoring:.3f} s/scene")


if __name__ == "__main__":
    main()
