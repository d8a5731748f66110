"""The GPU check: the full profile on one GPU, written to one JSON (run by benchmarks/gpu_check.sh).

Sections, each measured on the same trained model:

- ``train``: optimiser steps/s and peak GPU memory at the full profile (variant ``full``, batch
  ``data.batch_size``, bf16 autocast and channels-last as the profile configures them), through the real
  DataLoader (workers, pinned memory), plus the phase shares of a step (``step_profile``).
- ``inference``: latency and FPS at batch 1 of the whole inference pass (perception, S_safe read-out,
  truncated DDIM, candidate scoring) with 2 and with 20 denoising steps.
- ``readout``: the MC read-out (S_safe from ``perception.mc_samples`` draws) alone at batch 1, and its
  share of the 2-step forward pass.
- ``epdms``: navtest EPDMS of the short run (the steps ``train`` ran, within ``--train-budget-s``)
  against constant velocity on the same scenes.

``--tiny`` runs the same code at the smoke profile on the CPU in seconds (the default test suite runs it,
so the script cannot rot); its numbers mean nothing. Without ``--tiny`` a CUDA device is required.

    python benchmarks/gpu_check.py --out DIR [--tiny] [--train-budget-s 150] [--data DIR] [--batch N]

The full profile's batch (64) has never run on a GPU; if it runs out of memory the check halves it until
it fits and lists the batches that did not in ``train.oom_batch_sizes``.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

import torch
from report import command_line
from step_profile import profile_steps, train_step

from superad.config import load_config
from superad.evaluation.inference import predict_split
from superad.modeling.driving_model import DrivingModel
from superad.modeling.loss import TrainingLoss
from superad.modeling.precision import apply_memory_format, autocast
from superad.scene_data.anchors import anchors_for
from superad.scene_data.batch import collate_samples
from superad.scene_data.cache import ensure_split, open_cache
from superad.scene_data.datamodule import SceneDataModule
from superad_eval.evaluate import run_baseline, score_scenes

#: Goals of the GPU run (issue 17): batch-1 FPS with 2 steps, 2-step speedup over 20, read-out share.
GOAL_FPS = 60.0
GOAL_SPEEDUP = 5.0
GOAL_READOUT_SHARE = 0.05


def _settings(tiny: bool) -> dict:
    """Sizes of each section: the full check fits 8 minutes on one H100; tiny fits seconds on a CPU."""
    if tiny:
        return {"profile": "smoke", "train_scenes": 24, "test_scenes": 8, "warmup": 1, "timed_steps": 2,
                "profile_steps": 1, "max_train_steps": 4, "latency_reps": 2}  # fmt: skip
    return {"profile": "full", "train_scenes": 512, "test_scenes": 128, "warmup": 5, "timed_steps": 30,
            "profile_steps": 5, "max_train_steps": 2000, "latency_reps": 50}  # fmt: skip


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def _median_ms(fn, device: torch.device, reps: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(reps):
        _sync(device)
        t0 = time.perf_counter()
        fn()
        _sync(device)
        times.append(time.perf_counter() - t0)
    return 1000.0 * statistics.median(times)


def _endless(loader):
    while True:
        yield from loader


@torch.no_grad()
def _plan(model: DrivingModel, batch, steps: int, cfg, device) -> torch.Tensor:
    """``DrivingModel.plan`` with the denoising steps given (read-out, the scorer's evidence, the
    planner's own inference noise)."""
    with autocast(cfg, device):
        perception = model.perceive(batch)
        maps = model.read_out(perception)
        _, scores = model.planner.plan(
            model.planner_inputs(batch, perception),
            model.evidence(perception, maps),
            steps=steps,
        )
    return scores.chosen


def _train(cfg, device: torch.device, s: dict, train_budget_s: float) -> tuple[DrivingModel, dict]:
    """A fresh model trained for the short run: phase shares, then plain steps/s and peak memory."""
    torch.manual_seed(cfg.seed)
    model = DrivingModel(cfg, anchors_for(cfg)).to(device)
    apply_memory_format(model, cfg, device)
    batches = _endless(SceneDataModule(cfg).train_dataloader())
    phases = profile_steps(cfg, model, batches, s["profile_steps"], device, warmup=s["warmup"])
    loss = TrainingLoss(cfg)
    optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.optim.lr)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    _sync(device)
    t0 = time.perf_counter()
    for _ in range(s["timed_steps"]):
        train_step(model, loss, optimizer, next(batches).to(device), cfg, device)
    _sync(device)
    steps_per_s = s["timed_steps"] / (time.perf_counter() - t0)
    peak = torch.cuda.max_memory_allocated(device) / 2**30 if device.type == "cuda" else None
    # The short run goes on until its budget is spent (counting every step taken so far).
    done = s["warmup"] + s["profile_steps"] + s["timed_steps"]
    t_train = time.perf_counter()
    while done < s["max_train_steps"] and time.perf_counter() - t_train < train_budget_s:
        train_step(model, loss, optimizer, next(batches).to(device), cfg, device)
        done += 1
    return model, {
        "batch_size": cfg.data.batch_size, "num_workers": cfg.data.num_workers,
        "steps_timed": s["timed_steps"], "steps_per_s": steps_per_s,
        "samples_per_s": steps_per_s * cfg.data.batch_size, "peak_memory_gib": peak,
        "phase_share": phases["share"], "_steps_done": done,
    }  # fmt: skip


def run(out: Path, tiny: bool, train_budget_s: float, data_dir: str | None, batch: int | None = None) -> dict:
    start = time.perf_counter()
    if tiny:
        device = torch.device("cpu")
    elif torch.cuda.is_available():
        device = torch.device("cuda")
    else:
        raise SystemExit("gpu_check: no CUDA device here; run with --tiny on a CPU (a plumbing check)")
    s = _settings(tiny)
    with tempfile.TemporaryDirectory() as tmp:
        root = data_dir or tmp
        workers = max(1, min(os.cpu_count() or 1, 16))
        overrides = [
            f"data.cache_dir={root}", f"data.splits.navtrain={s['train_scenes']}",
            f"data.splits.navtest={s['test_scenes']}", f"data.build_workers={workers}",
        ]  # fmt: skip
        if tiny:  # in-process loading and building: worker start-up would dominate seconds of work
            overrides += ["data.num_workers=0", "data.build_workers=1"]
        cfg = load_config(s["profile"], variant="full", overrides=overrides)
        for split in ("navtrain", "navtest"):
            ensure_split(cfg, split, progress=False)
        data_s = time.perf_counter() - start
        # The profile's batch has never been tried on a GPU: when it does not fit, halve it and say so
        # in the JSON (train.oom_batch_sizes) rather than fail the whole check.
        oom: list[int] = []
        while True:
            if batch is not None:
                cfg = load_config(
                    s["profile"], variant="full", overrides=[*overrides, f"data.batch_size={batch}"]
                )
            try:
                model, train = _train(cfg, device, s, train_budget_s)
                break
            except torch.cuda.OutOfMemoryError:
                oom.append(cfg.data.batch_size)
            if oom[-1] == 1:
                raise SystemExit("gpu_check: out of GPU memory at training batch 1")
            batch = oom[-1] // 2
            gc.collect()  # the failed attempt's model and activations, before the next one allocates
            torch.cuda.empty_cache()
        train["oom_batch_sizes"] = oom
        done = train.pop("_steps_done")

        # Inference at batch 1.
        model.eval()
        test = SceneDataModule(cfg).dataset("navtest")
        one = collate_samples([test[0]]).to(device)
        latency = {
            n: _median_ms(lambda n=n: _plan(model, one, n, cfg, device), device, s["latency_reps"])
            for n in (2, 20)
        }
        with torch.no_grad(), autocast(cfg, device):
            perception = model.perceive(one)
            readout_ms = _median_ms(lambda: model.read_out(perception), device, s["latency_reps"])

        # EPDMS of the short run against constant velocity on the same navtest scenes.
        preds = predict_split(model, test, cfg, device=device, description="navtest")
        scenes = open_cache(cfg).scoring_scenes("navtest")
        model_epdms = score_scenes(scenes, preds.trajectories, split="navtest").score
        cv_epdms = run_baseline("constant_velocity", scenes, split="navtest").score

    fps = {n: 1000.0 / ms for n, ms in latency.items()}
    result = {
        "meta": {
            "tiny": tiny, "profile": s["profile"], "variant": "full", "device": str(device),
            "gpu": torch.cuda.get_device_name(device) if device.type == "cuda" else None,
            "torch": torch.__version__, "python": platform.python_version(),
            "precision": cfg.trainer.precision if device.type == "cuda" else "32-true",
            "channels_last": bool(cfg.trainer.channels_last and device.type == "cuda"),
            "data_build_s": data_s, "wall_s": time.perf_counter() - start,
        },
        "train": train,
        "inference": {
            "batch_size": 1,
            "steps_2": {"latency_ms": latency[2], "fps": fps[2]},
            "steps_20": {"latency_ms": latency[20], "fps": fps[20]},
            "speedup_2_vs_20": latency[20] / latency[2],
        },
        "readout": {
            "mc_samples": cfg.perception.mc_samples, "latency_ms": readout_ms,
            "forward_ms": latency[2], "share_of_forward": readout_ms / latency[2],
        },
        "epdms": {
            "split": "navtest", "scenes": len(scenes), "train_steps": done,
            "model": model_epdms, "constant_velocity": cv_epdms,
        },
        "goals": {
            "fps_2_steps": fps[2] >= GOAL_FPS,
            "speedup_2_vs_20": latency[20] / latency[2] >= GOAL_SPEEDUP,
            "readout_share": readout_ms / latency[2] <= GOAL_READOUT_SHARE,
        },
    }  # fmt: skip
    result["command"] = command_line()
    out.mkdir(parents=True, exist_ok=True)
    (out / "gpu_check.json").write_text(json.dumps(result, indent=2))
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="folder for gpu_check.json")
    ap.add_argument("--tiny", action="store_true", help="smoke profile on the CPU (a plumbing check)")
    ap.add_argument("--train-budget-s", type=float, default=150.0, help="wall seconds of the short run")
    ap.add_argument("--data", default=None, help="scene cache root to reuse (default: a temporary one)")
    ap.add_argument("--batch", type=int, default=None, help="training batch (default: the profile's)")
    args = ap.parse_args()
    result = run(args.out, args.tiny, args.train_budget_s, args.data, args.batch)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
