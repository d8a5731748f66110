"""Planner quality of a trained checkpoint: one table per split (model, PDM-Closed, constant velocity,
human) with per-metric failure counts, EPDMS over inference-noise draws, 2 vs 20 DDIM steps, and which
EC term fails on navhard's frame pairs.

    python benchmarks/planner_quality.py --checkpoint runs/train/<id>/checkpoints/best.ckpt \
        --set data.splits.navtest=512 --out docs/results [--readme packages/planning/README.md]

Writes OUT/planner.json and OUT/planner.md (the Markdown ends with the command) and, with --readme,
replaces that README's quoted copy (`superad.readme_copies` markers of ``planner.md``). `--set`
overrides the checkpoint's config (a larger navtest is built when missing, beside the other caches;
inference settings such as ``planner.inference_noise_scale`` apply to the trained weights).
Baselines are scored here, per token, because the failure counts need every token's metrics. With a
noise scale other than 1 the navtest draws are also scored at 1 (DiffusionDrive's start noise).
"""

from __future__ import annotations

import argparse
import hashlib
import math
import subprocess
import sys
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from report import write_report
from timing import median_time

from superad import readme_copies
from superad.checkpoints import read_checkpoint
from superad.config.loading import apply_overrides
from superad.evaluation.inference import SplitPredictions, predict_split
from superad.evaluation.protocol import evaluate_predictions, scorer_config
from superad.lightning_module import SuperADModule
from superad.scene_data.batch import collate_samples
from superad.scene_data.datamodule import SceneDataModule
from superad_eval.comfort import ExtendedComfortThresholds, extended_comfort_rms
from superad_eval.config import ScorerConfig
from superad_eval.evaluate import EvaluationResult, run_baseline, two_stage_groups
from superad_eval.types import ScoringScene

#: The results file's name under docs/results and in the README's copy markers (superad.readme_copies).
NAME = "planner.md"
#: Baselines beside the model, in table order (the human where the split has logged futures).
BASELINES = ("pdm_closed", "constant_velocity", "human")
#: Metrics whose failures are not counted: EP is a continuous ratio, not a pass / fail.
UNCOUNTED = frozenset({"ep"})
#: EC's four terms, in `extended_comfort_rms` order, with their thresholds' field names.
EC_TERMS = (("acceleration", "acc"), ("jerk", "jerk"), ("yaw_rate", "yaw rate"), ("yaw_accel", "yaw acc"))


@dataclass
class MethodResult:
    """One method's evaluation on one split."""

    name: str
    """Row label: model, pdm_closed, constant_velocity or human."""
    result: EvaluationResult
    """Aggregate and per-token rows."""


def failure_counts(result: EvaluationResult) -> dict[str, int]:
    """Metric key -> tokens whose metric is below 1 (a failed or partly failed check); NaN (EC of an
    unpaired token) does not count. Every token of both stages counts on two-stage splits."""
    counts: dict[str, int] = {}
    for m in result.metric_set.table(result.protocol):
        if m.key in UNCOUNTED:
            continue
        vals = [r.metrics.get(m.key, math.nan) for r in result.tokens.values()]
        counts[m.key] = int(sum(1 for v in vals if not math.isnan(v) and v < 1.0))
    return counts


def split_table(split: str, rows: list[MethodResult]) -> list[str]:
    """Markdown rows of one split: mean % of every column, failing tokens in brackets."""
    first = rows[0].result
    metrics = first.metric_set.table(first.protocol)
    cols = [m.column for m in metrics] + [first.columns()[-1]]
    lines = [
        f"### {split} ({len(first.tokens)} tokens)",
        "",
        "| method | " + " | ".join(cols) + " |",
        "|---|" + "---|" * len(cols),
    ]
    for row in rows:
        fails = failure_counts(row.result)
        cells = []
        for m in metrics:
            value = row.result.aggregate.get(m.key, math.nan)
            text = "–" if math.isnan(value) else f"{100 * value:.1f}"
            if m.key in fails and not math.isnan(value):
                text += f" ({fails[m.key]})"
            cells.append(text)
        cells.append(f"{100 * row.result.score:.1f}")
        lines.append(f"| {row.name} | " + " | ".join(cells) + " |")
    return lines


def ec_pairs(scenes: Mapping[str, ScoringScene], result: EvaluationResult) -> list[tuple[str, str, int]]:
    """(now, previous, stage) of every frame pair EC compares on a two-stage split."""
    out = []
    for g in two_stage_groups(scenes, list(result.tokens)):
        if g.prev:
            out.append((g.orig, g.prev, 1))
        out += [(now, prev, 2) for now, prev in g.pairs]
    return out


def ec_breakdown(
    scenes: Mapping[str, ScoringScene],
    result: EvaluationResult,
    chosen: Mapping[str, int] | None = None,
    dt: float | None = None,
) -> dict[str, object]:
    """Per stage: pairs, EC passes, pairs over each term's threshold, median RMS of each term and (with
    the model's chosen candidate indices) pairs choosing the same candidate in both frames."""
    dt = ScorerConfig().simulator.dt if dt is None else dt
    th = ExtendedComfortThresholds()
    out: dict[str, object] = {}
    for stage in (1, 2):
        pairs = [(n, p) for n, p, s in ec_pairs(scenes, result) if s == stage]
        if not pairs:
            continue
        rms = np.array(
            [
                extended_comfort_rms(
                    result.tokens[n].raw.states,
                    result.tokens[p].raw.states,
                    scenes[n].timestamp_s - scenes[p].timestamp_s,
                    dt,
                )
                for n, p in pairs
            ]
        )
        limits = np.array([getattr(th, f) for f, _ in EC_TERMS])
        over = rms > limits
        row: dict[str, object] = {
            "pairs": len(pairs),
            "pass": int((~over.any(axis=1)).sum()),
            "over": {f: int(over[:, i].sum()) for i, (f, _) in enumerate(EC_TERMS)},
            "median_rms": {f: float(np.median(rms[:, i])) for i, (f, _) in enumerate(EC_TERMS)},
        }
        if chosen is not None:
            same = np.array([chosen[n] == chosen[p] for n, p in pairs])
            row["same_candidate"] = int(same.sum())
            row["pass_same_candidate"] = int((same & ~over.any(axis=1)).sum())
        out[f"stage{stage}"] = row
    return out


def ec_table(breakdowns: Mapping[str, Mapping[str, object]]) -> list[str]:
    """Markdown of `ec_breakdown` per method."""
    head = " | ".join(f"> {name} (median RMS)" for _, name in EC_TERMS)
    lines = [
        f"| method | stage | pairs | EC pass | {head} | same candidate (of which pass) |",
        "|---|---|---|---|" + "---|" * len(EC_TERMS) + "---|",
    ]
    th = ExtendedComfortThresholds()
    for method, per_stage in breakdowns.items():
        for stage, row in per_stage.items():
            terms = " | ".join(
                f"{row['over'][f]} ({row['median_rms'][f]:.2f} / {getattr(th, f)})" for f, _ in EC_TERMS
            )
            same = (
                f"{row['same_candidate']} ({row['pass_same_candidate']})" if "same_candidate" in row else "–"
            )
            lines.append(f"| {method} | {stage[-1]} | {row['pairs']} | {row['pass']} | {terms} | {same} |")
    return lines


def plan_latency_ms(module, dataset, steps: tuple[int, ...], reps: int) -> dict[int, float]:
    """Median ms of the planner (DDIM + selection) at each step count on one real navtest sample, batch 1,
    its perception computed once (the planner's share is what the step count changes)."""
    model = module.model
    batch = collate_samples([dataset[0]])
    with torch.no_grad():
        perception = model.perceive(batch)
        maps = model.read_out(perception)
        return {
            s: 1e3 * median_time(lambda s=s: model.select(batch, perception, maps, steps=s), reps)
            for s in steps
        }


def load_with_overrides(checkpoint: Path, overrides: list[str]) -> tuple[SuperADModule, str]:
    """The trained module of ``checkpoint`` under its own config with dotted ``overrides`` applied
    (``data.splits.navtest=512``, ``planner.inference_noise_scale=0``): the weights are the run's, the
    sizes and inference settings the overrides'. Also the first 12 hex digits of the file's SHA-256."""
    content = read_checkpoint(checkpoint)
    tree = content["hyper_parameters"]["config"]
    # The file's hash names the weights; a config fingerprint would be recomputed under today's defaults.
    trained = hashlib.sha256(checkpoint.read_bytes()).hexdigest()[:12]
    module = SuperADModule(apply_overrides(tree, overrides), content["hyper_parameters"]["anchors"])
    module.load_state_dict(content["state_dict"])
    return module.eval(), trained


def git_commit() -> str:
    try:
        return subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", type=Path, required=True, help="a .ckpt written by superad train")
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="dotted overrides of the checkpoint's config (e.g. data.splits.navtest=512)",
    )
    ap.add_argument("--splits", nargs="+", default=["navtest", "navhard", "navsafe"])
    ap.add_argument("--draws", type=int, default=3, help="inference-noise draws for the EPDMS spread")
    ap.add_argument("--steps", type=int, nargs=2, default=[2, 20], help="the two DDIM step counts compared")
    ap.add_argument("--reps", type=int, default=20, help="timed repetitions per step count (median)")
    ap.add_argument("--out", type=Path, required=True, help="folder for planner.json and planner.md")
    ap.add_argument("--readme", type=Path, default=None, help="README whose quoted copy to refresh")
    args = ap.parse_args(argv)
    if not args.checkpoint.is_file():
        ap.error(f"--checkpoint {args.checkpoint}: no such file")
    torch.set_num_threads(1)
    module, trained = load_with_overrides(args.checkpoint, args.set)
    cfg = module.cfg
    dm = SceneDataModule(cfg)
    dm.prepare_data()
    dm.setup()
    cache = dm.cache

    def predict(split: str, draw: int = 0, steps: int | None = None) -> SplitPredictions:
        return predict_split(module.model, dm.dataset(split), cfg, description=split, draw=draw, steps=steps)

    lines = [
        "# Planner quality (cpu profile)",
        "",
        f"Checkpoint of `superad train --config {cfg.profile} --variant {cfg.variant.name}` (file SHA-256 "
        f"`{trained}...`), scored at commit `{git_commit()}` with "
        + (", ".join(f"`{o}`" for o in args.set) or "its own config")
        + ". Percent; in brackets, the tokens failing each metric (value below 1; every token of both "
        "stages on navhard, whose means are the two-stage aggregates).",
    ]
    payload: dict[str, object] = {"splits": {}, "checkpoint_sha256": trained, "overrides": args.set}
    ec: dict[str, dict[str, object]] = {}
    draw0: dict[str, SplitPredictions] = {}
    for split in args.splits:
        scenes = cache.scoring_scenes(split)
        draw0[split] = predict(split)
        rows = [MethodResult("model", evaluate_predictions(cfg, cache, split, draw0[split].trajectories))]
        for method in BASELINES:
            if method == "human" and any(s.human_trajectory is None for s in scenes.values()):
                continue
            res = run_baseline(
                method,
                scenes,
                workers=cfg.eval.workers,
                human_filter=cfg.eval.human_filter,
                config=scorer_config(cfg),
            )
            rows.append(MethodResult(method.replace("_", " ").replace("pdm closed", "PDM-Closed"), res))
        lines += ["", *split_table(split, rows)]
        payload["splits"][split] = {
            r.name: {"aggregate": r.result.aggregate, "failures": failure_counts(r.result)} for r in rows
        }
        if split == "navhard":
            ec = {
                r.name: ec_breakdown(
                    scenes, r.result, draw0[split].chosen_index if r.name == "model" else None
                )
                for r in rows
            }
    if ec:
        lines += [
            "",
            "### navhard EC: which term fails",
            "",
            "Frame pairs EC compares (stage 1: the scored frame and its frame 0.5 s earlier; stage 2: the "
            "paired follow-ups). Per term: pairs over its threshold (median RMS / threshold).",
            "",
            *ec_table(ec),
        ]
        payload["ec"] = ec
    if "navtest" in args.splits:
        first = payload["splits"]["navtest"]["model"]["aggregate"]["score"]

        def navtest_epdms(draw: int = 0, steps: int | None = None) -> float:
            preds = predict("navtest", draw, steps)
            return 100 * evaluate_predictions(cfg, cache, "navtest", preds.trajectories).score

        # Draw 0 at the configured steps is the table's model row.
        epdms = [100 * first, *(navtest_epdms(d) for d in range(1, args.draws))]
        planner = module.model.planner
        scale = planner.config.inference_noise_scale
        spread_rows = [(scale, epdms)]
        if scale != 1.0:
            # The same weights under DiffusionDrive's full start noise, for comparison.
            planner.config = replace(planner.config, inference_noise_scale=1.0)
            spread_rows.append((1.0, [navtest_epdms(d) for d in range(args.draws)]))
            planner.config = replace(planner.config, inference_noise_scale=scale)
        few, many = args.steps
        configured = cfg.planner.inference_steps
        few_epdms = 100 * first if few == configured else navtest_epdms(steps=few)
        many_epdms = 100 * first if many == configured else navtest_epdms(steps=many)
        latency = plan_latency_ms(module, dm.dataset("navtest"), (few, many), args.reps)
        lines += [
            "",
            f"### navtest: inference noise and DDIM steps ({len(cache.tokens('navtest'))} tokens)",
            "",
            "| figure | value |",
            "|---|---|",
            *(
                f"| EPDMS per fixed noise draw, noise scale {sc:g} (spread max - min) | "
                + ", ".join(f"{e:.2f}" for e in row)
                + f" ({max(row) - min(row):.2f}) |"
                for sc, row in spread_rows
            ),
            f"| EPDMS at {few} / {many} DDIM steps (draw 0) | {few_epdms:.2f} / {many_epdms:.2f} |",
            f"| planner latency at {few} / {many} steps (ms, batch 1, 1 thread) | {latency[few]:.1f} / "
            f"{latency[many]:.1f} |",
            f"| speed-up of {few} over {many} steps | {latency[many] / latency[few]:.2f}x |",
        ]
        payload["draws_epdms"] = {str(sc): row for sc, row in spread_rows}
        payload["steps"] = {"epdms": {few: few_epdms, many: many_epdms}, "latency_ms": latency}
    markdown = "\n".join(lines) + "\n"
    write_report(args.out, "planner", payload, markdown)
    if args.readme is not None:
        readme_copies.refresh_readme_copy(args.readme, NAME, (args.out / "planner.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
