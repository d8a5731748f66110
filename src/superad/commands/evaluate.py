"""``superad evaluate``: score a checkpoint on splits with the NAVSIM protocol, beside the baselines."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from superad.commands.common import format_metrics_table, summary_metrics
from superad_contracts import EVAL_SPLITS


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``evaluate``."""
    parser = subparsers.add_parser(
        "evaluate",
        help="score a checkpoint on SPLIT(s) with the NAVSIM protocol, beside constant velocity, PDM-Closed "
        "and the human",
    )
    parser.add_argument("--checkpoint", type=Path, required=True, help="a .ckpt written by superad train")
    parser.add_argument(
        "--split",
        nargs="+",
        default=None,
        choices=EVAL_SPLITS,
        help="split(s) to score (default: the run's eval.splits)",
    )
    parser.add_argument("--out", type=Path, default=None, help="folder for results.csv and metrics.json")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Evaluate and print the table (fractions shown as percentages)."""
    from superad.evaluation import SplitScorer
    from superad.evaluation.final import evaluate_splits, load_module
    from superad.scene_data.datamodule import SceneDataModule

    module = load_module(args.checkpoint)
    splits = tuple(args.split) if args.split else module.cfg.eval.splits
    datamodule = SceneDataModule(module.cfg)
    datamodule.prepare_data()
    scorer = SplitScorer(module.cfg, datamodule.cache)
    metrics, table, _, _ = evaluate_splits(module, datamodule, scorer, splits)
    columns = ["split", "method", *summary_metrics()]  # printed per (split, method) row
    print(format_metrics_table(table.to_dict("records"), [c for c in columns if c in table.columns]))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        table.to_csv(args.out / "results.csv", index=False)
        (args.out / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))
        print(f"wrote {args.out / 'results.csv'} and {args.out / 'metrics.json'}")
    return 0
