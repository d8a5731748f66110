"""``superad train``: train a variant at a profile, evaluate it, log it to MLflow."""

from __future__ import annotations

import argparse
import time

from superad.commands.common import (
    add_config_arguments,
    config_from_args,
    format_metrics_table,
    summary_metrics,
)


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``train``."""
    parser = subparsers.add_parser(
        "train",
        help="train VARIANT at PROFILE, evaluate it on the eval splits, log everything to MLflow",
        description="Train, evaluate (NAVSIM protocol) and log one run. Put overrides before --resume.",
    )
    add_config_arguments(parser)
    parser.add_argument(
        "--resume",
        nargs="?",
        const=True,
        default=False,
        metavar="RUN",
        help="continue a killed run from its last checkpoint into the same MLflow run: a run id or "
        "runs/train/<id> folder; alone, the newest unfinished run of the same config",
    )
    parser.add_argument("--devices", type=int, default=None, help="devices per node (trainer.devices)")
    parser.add_argument("--num-nodes", type=int, default=None, help="nodes (trainer.num_nodes)")
    parser.add_argument("--strategy", default=None, help="Lightning strategy, e.g. ddp (trainer.strategy)")
    parser.add_argument("--run-name", default=None, help="MLflow run name (default <profile>-<variant>)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Train and print the evaluation summary."""
    extra = []
    for key, value in (("devices", args.devices), ("num_nodes", args.num_nodes), ("strategy", args.strategy)):
        if value is not None:
            extra.append(f"trainer.{key}={value}")
    cfg = config_from_args(args, extra)
    # Imported after the config is checked: torch and Lightning take seconds, a config error must not.
    from superad.training import run_training

    start = time.perf_counter()
    result = run_training(cfg, run_name=args.run_name, resume=args.resume)
    if result.already_finished:
        print(f"run {result.run_id} already finished; nothing to resume (its logged results follow)")
    elif not result.metrics:
        return 0  # a DDP rank other than 0: rank 0 reports
    rows = []
    metrics = summary_metrics()
    for split in cfg.eval.splits:
        row: dict[str, object] = {"split": split}
        row.update({m: result.metrics[f"{split}/{m}"] for m in metrics if f"{split}/{m}" in result.metrics})
        rows.append(row)
    print(format_metrics_table(rows, ["split", *metrics]))
    print(f"run {result.run_id}  checkpoint {result.checkpoint}  ({time.perf_counter() - start:.0f} s)")
    return 0
