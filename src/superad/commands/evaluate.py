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
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="folder for results.csv, metrics.json and uncertainty/<split>/ (default: uncertainty/ beside "
        "the checkpoint's run folder, i.e. <run>/evaluate/<checkpoint name>/)",
    )
    parser.set_defaults(func=run)


def default_out(checkpoint: Path) -> Path:
    """``<run folder>/evaluate/<checkpoint stem>`` for a checkpoint under ``<run folder>/checkpoints/``."""
    return checkpoint.resolve().parent.parent / "evaluate" / checkpoint.stem


def run(args: argparse.Namespace) -> int:
    """Evaluate, print the table (fractions shown as percentages) and the uncertainty reports' headline,
    write them to the output folder and log them to an MLflow run of their own (tagged with the
    checkpoint and the run that trained it)."""
    from superad.evaluation import SplitScorer
    from superad.evaluation.final import evaluate_splits, load_module, write_and_log_reports
    from superad.evaluation.uncertainty_output import UNCERTAINTY_DIR
    from superad.run_folder import read_meta
    from superad.scene_data.datamodule import SceneDataModule
    from superad.tracking.mlflow_run import create_run, finish_run, log_final_metrics, log_results_table

    module = load_module(args.checkpoint)
    cfg = module.cfg
    splits = tuple(args.split) if args.split else cfg.eval.splits
    datamodule = SceneDataModule(cfg)
    datamodule.prepare_data()
    scorer = SplitScorer(cfg, datamodule.cache)
    metrics, table, _, _, reports = evaluate_splits(module, datamodule, scorer, splits)
    columns = ["split", "method", *summary_metrics()]  # printed per (split, method) row
    print(format_metrics_table(table.to_dict("records"), [c for c in columns if c in table.columns]))
    out = args.out if args.out is not None else default_out(args.checkpoint)
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "results.csv", index=False)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))
    source = read_meta(args.checkpoint.resolve().parent.parent).get("run_id", "")
    run_id = create_run(
        cfg,
        run_name=f"evaluate-{cfg.profile}-{cfg.variant.name}",
        tags={"superad.checkpoint": str(args.checkpoint.resolve()), "superad.source_run": source},
    )
    try:
        log_final_metrics(cfg, run_id, metrics)
        log_results_table(cfg, run_id, table, "results")
        write_and_log_reports(cfg, run_id, reports, out / UNCERTAINTY_DIR)
    except BaseException:
        finish_run(cfg, run_id, "FAILED")
        raise
    finish_run(cfg, run_id, "FINISHED")
    for split, report in reports.items():
        print(f"uncertainty ({split}):")
        print(report.strata.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    written = f"{out / 'results.csv'}, {out / 'metrics.json'} and {out / UNCERTAINTY_DIR}/"
    print(f"wrote {written}; MLflow run {run_id}")
    return 0
