"""What the world's own expert scores: every split built at a scene profile, the expert's plan scored
with superad-eval per split and per metric, plus the share of expert poses that leave their lane (M_gt 0).

The expert's plan is each token's ``trajectory`` (its next 8 poses), on stage-2 navhard scenes too,
where the expert drives on from the follow-up's start (NAVSIM's human agent has no plan there; ours
does, and a planner can never beat a world whose expert fails). Scored EPDMS with the human filter off
(the filter would excuse the expert from exactly what it fails). Writes OUT/expert.{json,md} and, with
``--doc``, the Markdown table to that file (docs/results/expert.md; the scenes README quotes it between
markers, ``--readme`` refreshes that copy, and tests/benchmarks/test_expert_doc.py fails when it differs).

    python benchmarks/expert_score.py --out bench-results --doc docs/results/expert.md \
        --readme packages/scenes/README.md [--profile cpu] [--seed 0] [--set expert_brake_limit=4.0]

``--set`` overrides SceneConfig fields of the profile: a what-if world, whose ``--doc`` must be another
file than expert.md (the scenes README quotes docs/results/expert-brake-4.md, written with
``--splits navhard navsafe --set expert_brake_limit=4.0``); the README copy is named by the doc's file name.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from report import write_report

from superad import readme_copies
from superad.config.loading import apply_overrides
from superad_contracts.dataclass_tree import from_tree, to_tree
from superad_eval import score_scenes
from superad_scenes import SceneConfig, profile
from superad_scenes.generate import ExpertScene, expert_scene, navhard_group_size

#: Tokens scored per split by default (navhard: 32 two-stage groups of 8 tokens at the default config).
DEFAULT_COUNTS = {"navtrain": 512, "navval": 128, "navtest": 512, "navhard": 256, "navsafe": 256}
#: The results file the scenes README quotes (between ``superad.readme_copies`` markers).
README_NAME = "expert.md"
#: Columns of the table, in order (superad-eval's EPDMS column names), after the split and its count.
METRICS = ("NC", "DAC", "DDC", "TLC", "EP", "TTC", "LK", "HC", "EC", "EPDMS")


@dataclass(frozen=True)
class SplitScore:
    """One split's expert figures."""

    split: str
    """Split name."""
    tokens: int
    """Tokens scored."""
    units: int
    """Independent units the mean runs over (tokens; navhard: two-stage groups)."""
    metrics: dict[str, float]
    """Column name -> mean in [0, 1] over the units (NaN where the metric is never scored)."""
    mgt_zero: float
    """Share of the expert's future poses (8 per token) with M_gt = 0 (off its lane centerline)."""
    scenes_off_lane: float
    """Share of tokens whose expert leaves its lane in at least one future pose."""
    failures: dict[str, int]
    """Column name -> tokens whose metric is below 1 (per token, before two-stage aggregation)."""


def scene_config(name: str, overrides: list[str]) -> SceneConfig:
    """The scene profile ``name`` with dotted ``KEY=VALUE`` overrides of its fields (checked by type)."""
    return from_tree(SceneConfig, apply_overrides(to_tree(profile(name)), overrides))


def _build(job: tuple[str, int, int, SceneConfig]) -> ExpertScene:
    split, index, seed, cfg = job
    return expert_scene(split, index, seed, cfg)


def build_split(split: str, count: int, seed: int, cfg: SceneConfig, workers: int) -> list[ExpertScene]:
    """The first ``count`` tokens of a split (whole navhard groups), built in ``workers`` processes."""
    if split == "navhard":
        size = navhard_group_size(cfg)
        count = max(size, count - count % size)
    jobs = [(split, i, seed, cfg) for i in range(count)]
    if workers <= 1:
        return [_build(j) for j in jobs]
    # Consecutive navhard tokens share one simulated base world per process: hand out whole groups.
    chunk = navhard_group_size(cfg) if split == "navhard" else 8
    with ProcessPoolExecutor(workers) as pool:
        return list(pool.map(_build, jobs, chunksize=chunk))


def score_split(split: str, scenes: list[ExpertScene], workers: int) -> SplitScore:
    """Score the expert's plans on their scenes and count its off-lane poses."""
    scoring = {e.scoring.token: e.scoring for e in scenes}
    plans = {e.scoring.token: e.trajectory for e in scenes}
    result = score_scenes(scoring, plans, human_filter=False, split=split, workers=workers)
    head = result.headline()
    columns = result.columns()
    metrics = {c: float(head.get(c, math.nan)) for c in METRICS if c in columns}
    keys = {m.column: m.key for m in result.metric_set.table(result.protocol)}
    failures = {}
    for column in metrics:
        key = keys.get(column)
        if key is None:
            continue
        vals = [r.metrics.get(key, math.nan) for r in result.tokens.values()]
        failures[column] = int(sum(1 for v in vals if not math.isnan(v) and v < 1.0 - 1e-9))
    follow = np.stack([e.lane_follow for e in scenes])
    return SplitScore(
        split, len(scenes), len(result.units), metrics, float(1.0 - follow.mean()),
        float((~follow).any(axis=1).mean()), failures,
    )  # fmt: skip


def markdown(rows: list[SplitScore], profile_name: str, seed: int, overrides: list[str] | None = None) -> str:
    cols = [c for c in METRICS if any(c in r.metrics for r in rows)]
    what_if = f", what-if world: {' '.join(overrides)}" if overrides else ""
    lines = [
        f"# The expert's own scores ({profile_name} scene profile, seed {seed}{what_if})",
        "",
        "EPDMS and sub-metrics (%) of each split's expert plan (the token's `trajectory`; stage-2 navhard",
        "tokens included), human filter off; navhard aggregates two-stage groups. `M_gt 0` is the share of",
        "future poses off their lane centerline, `off-lane` the share of tokens with any such pose.",
        "",
        "| split | tokens | " + " | ".join(cols) + " | M_gt 0 | off-lane |",
        "|---|---:|" + "---:|" * (len(cols) + 2),
    ]
    for r in rows:
        cells = [
            f"{100 * r.metrics[c]:.1f}" if not math.isnan(r.metrics.get(c, math.nan)) else "-" for c in cols
        ]
        lines.append(
            f"| {r.split} | {r.tokens} | " + " | ".join(cells)
            + f" | {100 * r.mgt_zero:.1f} | {100 * r.scenes_off_lane:.1f} |"
        )  # fmt: skip
    lines += ["", "Tokens failing each metric (score below 1, per token):", ""]
    sub = [c for c in cols if c != "EPDMS"]
    lines += ["| split | " + " | ".join(sub) + " |", "|---|" + "---:|" * len(sub)]
    for r in rows:
        lines.append(f"| {r.split} | " + " | ".join(str(r.failures.get(c, "-")) for c in sub) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="folder for expert.json / expert.md")
    ap.add_argument("--profile", default="cpu", help="scene profile (smoke, cpu, full)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--splits", nargs="+", default=list(DEFAULT_COUNTS), choices=list(DEFAULT_COUNTS))
    ap.add_argument("--scale", type=float, default=1.0, help="multiply every split's token count")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="KEY=VALUE",
        help="SceneConfig overrides (e.g. expert_brake_limit=4.0)",
    )
    ap.add_argument(
        "--doc", type=Path, default=None, help="also write the table here (docs/results/expert.md)"
    )
    ap.add_argument("--readme", type=Path, default=None, help="README whose quoted copy of --doc to refresh")
    args = ap.parse_args()
    if args.set and args.doc is not None and args.doc.name == README_NAME:
        ap.error(f"--set builds a what-if world: its table must not replace the shipped {README_NAME}")
    cfg = scene_config(args.profile, args.set)
    rows, timing = [], {}
    for split in args.splits:
        t = time.perf_counter()
        count = max(1, int(round(DEFAULT_COUNTS[split] * args.scale)))
        scenes = build_split(split, count, args.seed, cfg, args.workers)
        rows.append(score_split(split, scenes, args.workers))
        timing[split] = round(time.perf_counter() - t, 1)
        print(f"{split}: {rows[-1]} ({timing[split]} s)", flush=True)
    text = markdown(rows, args.profile, args.seed, args.set)
    payload = {"profile": args.profile, "seed": args.seed, "overrides": args.set, "seconds": timing,
               "rows": [r.__dict__ for r in rows]}  # fmt: skip
    write_report(args.out, "expert", json.loads(json.dumps(payload, default=float)), text)
    if args.doc is not None:
        command = (args.out / "expert.md").read_text().rstrip("\n").splitlines()[-1]
        args.doc.parent.mkdir(parents=True, exist_ok=True)
        args.doc.write_text(text + "\n" + command + "\n")
        if args.readme is not None:
            readme_copies.refresh_readme_copy(args.readme, args.doc.name, args.doc.read_text())


if __name__ == "__main__":
    main()
