"""Training cost: where a training step's time goes (cpu and full profiles), and each variant's step,
inference and scoring cost at the cpu profile relative to the `bev` baseline.

Step breakdown (``--profiles``, default cpu and full; variant ``full``): a navtrain cache is built in a
temporary folder (``--train-scenes`` scenes, 256 by default so the loader crosses shards), the real
``SceneDataModule`` loader feeds ``--steps`` optimiser steps and ``step_profile.profile_steps`` splits
each step into data loading, backbone, BEV encoder, seg head + MC loss, detection, vector map,
planner, backward and optimiser. The full profile on a CPU runs 1 step (after 1 warm-up) at batch 1
(``--full-batch``) with in-process loading: its shares, not its seconds, are what to read there.

Variants (cpu profile): the optimiser step (forward, loss, backward, AdamW) on one real navtrain batch,
the inference pass (perception, truncated diffusion, scoring and selection) per scene, and the NAVSIM
scoring of the chosen trajectories per scene. Batches are generated directly with
``superad_scenes.generate_sample`` (no cache build). The machine is shared: ratios against ``bev``,
measured in the same process, are the figures to read; absolute times are best-of-N and noisy.

    python benchmarks/bench_train.py --out bench-results [--repeats 3] [--threads 2]
        [--profiles cpu full] [--steps 8] [--train-scenes 256] [--full-batch 1] [--no-variants]
"""

from __future__ import annotations

import argparse
import itertools
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from report import write_report
from step_profile import PHASES, profile_steps

from superad.config import load_config
from superad.modeling.driving_model import DrivingModel
from superad.modeling.loss import TrainingLoss
from superad.scene_data.batch import collate_samples
from superad.scene_data.cache import ensure_split, open_cache
from superad.scene_data.datamodule import SceneDataModule
from superad.scene_data.dataset import training_sample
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
    samples, scenes = [], {}
    for i in range(n):
        sample, scene = generate_scene("navtrain", i, cfg.data.scene_seed, cfg.scenes)
        samples.append(training_sample(sample, scene, cfg))
        scenes[scene.token] = scene
    return collate_samples(samples), scenes


def _endless(loader):
    """Batches of a DataLoader, epoch after epoch (each epoch reshuffles, as training does)."""
    for _ in itertools.count():
        yield from loader


def breakdown(profile: str, steps: int, train_scenes: int, batch: int | None, device: torch.device) -> dict:
    """The step profile of the ``full`` variant at ``profile`` on a fresh navtrain cache (``batch``: a
    smaller batch, loaded in-process, for a profile too big for this machine)."""
    with tempfile.TemporaryDirectory() as tmp:
        overrides = [f"data.cache_dir={tmp}", f"data.splits.navtrain={train_scenes}"]
        if batch is not None:
            overrides += [f"data.batch_size={batch}", "data.num_workers=0"]
        cfg = load_config(profile, variant="full", overrides=overrides)
        t0 = time.perf_counter()
        ensure_split(cfg, "navtrain", progress=False)
        build_s = time.perf_counter() - t0
        anchors = fit_anchors(open_cache(cfg).trajectories("navtrain"), k=cfg.planner.num_anchors, seed=0)
        torch.manual_seed(0)
        model = DrivingModel(cfg, anchors).to(device)
        loader = SceneDataModule(cfg).train_dataloader()
        result = profile_steps(cfg, model, _endless(loader), steps, device)
    return {"profile": profile, "device": str(device), "batch_size": cfg.data.batch_size,
            "num_workers": cfg.data.num_workers, "train_scenes": train_scenes, "cache_build_s": build_s,
            **result}  # fmt: skip


def breakdown_markdown(rows: list[dict]) -> list[str]:
    lines = [
        "| profile | device | batch | workers | steps | s/step | " + " | ".join(PHASES) + " |",
        "|" + "---|" * (6 + len(PHASES)),
    ]
    for r in rows:
        shares = " | ".join(f"{100 * r['share'][k]:.1f}%" for k in PHASES)
        lines.append(
            f"| {r['profile']} | {r['device']} | {r['batch_size']} | {r['num_workers']} | {r['steps']} "
            f"| {r['step_s']:.3f} | {shares} |"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True, help="folder for train.json and train.md")
    parser.add_argument("--repeats", type=int, default=3, help="timed repetitions (best is kept)")
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    parser.add_argument("--profiles", nargs="*", default=["cpu", "full"], help="step-breakdown profiles")
    parser.add_argument("--steps", type=int, default=8, help="profiled steps at cpu (full: 2 on a CPU)")
    parser.add_argument("--train-scenes", type=int, default=256, help="navtrain scenes of the cache")
    parser.add_argument("--full-batch", type=int, default=1, help="batch of the full profile on a CPU")
    parser.add_argument("--no-variants", action="store_true", help="skip the per-variant comparison")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    profiles = []
    for name in args.profiles:
        on_cpu = device.type == "cpu" and name == "full"
        steps = 1 if on_cpu else args.steps
        scenes = 24 if on_cpu else args.train_scenes  # k-means needs >= 20 (the full profile's anchors)
        profiles.append(breakdown(name, steps, scenes, args.full_batch if on_cpu else None, device))
    if args.no_variants:
        _write(args, profiles, [])
        return
    torch.set_num_threads(args.threads)
    base = load_config("cpu", variant="bev")
    batch, scenes = _batch(base, base.data.batch_size)
    # Anchors from a few more expert trajectories than the batch holds (k-means needs N >= K).
    extra = [generate_scene("navtrain", 100 + i, base.data.scene_seed, base.scenes)[0] for i in range(8)]
    pool = np.concatenate([batch.trajectory.numpy(), np.stack([s.trajectory for s in extra])])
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
            out = model.plan(batch)
            chosen.update(zip(batch.token, out.selection.chosen.numpy()))

        infer()
        infer_s = _best(infer, args.repeats)
        score_s = _best(lambda chosen=chosen: score_scenes(scenes, chosen), 1)
        rows.append({"variant": variant, "step_s": step_s, "infer_s_per_scene": infer_s / len(chosen),
                     "score_s_per_scene": score_s / len(chosen)})  # fmt: skip
    _write(args, profiles, rows)
    scoring = np.mean([r["score_s_per_scene"] for r in rows])
    print(f"steps/s at bev: {1 / rows[0]['step_s']:.2f}; EPDMS scoring {scoring:.3f} s/scene")


def _write(args, profiles: list[dict], rows: list[dict]) -> None:
    lines = []
    if profiles:
        lines += [
            f"# bench_train: where a training step goes (variant full, {args.threads} threads)",
            "",
            *breakdown_markdown(profiles),
            "",
        ]
    if rows:
        bev = rows[0]
        for row in rows:
            row["step_vs_bev"] = row["step_s"] / bev["step_s"]
            row["infer_vs_bev"] = row["infer_s_per_scene"] / bev["infer_s_per_scene"]
        batch_size = load_config("cpu", variant="bev").data.batch_size
        lines += [
            f"## Variants (cpu profile, batch {batch_size}, {args.threads} threads, best of {args.repeats})",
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
    meta = {"threads": args.threads, "repeats": args.repeats}
    write_report(
        args.out, "train", {"meta": meta, "breakdown": profiles, "rows": rows}, "\n".join(lines) + "\n"
    )


if __name__ == "__main__":
    main()
