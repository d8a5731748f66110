"""``superad robustness``: robustness curves of trained checkpoints (``superad.sweeps.robustness``)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``robustness``."""
    parser = subparsers.add_parser(
        "robustness",
        help="score trained checkpoints on severity-swept degraded copies of a test split (EPDMS, DAC, ECE "
        "vs severity per degradation kind): table + one PNG per metric, in MLflow and --docs",
    )
    parser.add_argument("study", type=Path, help="the study file, e.g. sweeps/robustness.yaml")
    parser.add_argument("--profile", default="cpu", help="config profile (default cpu)")
    parser.add_argument(
        "--checkpoint",
        action="append",
        default=[],
        metavar="ROW=PATH",
        help="a row's checkpoint (repeatable); default: the source study's finished cells found in MLflow",
    )
    parser.add_argument("--draws", type=int, default=1, help="inference-noise draws per copy (default 1)")
    parser.add_argument("--docs", type=Path, default=None, help="also write <study>-<profile>.md/.png here")
    parser.set_defaults(func=run)


def _explicit(pairs: list[str]) -> dict[str, Path]:
    out: dict[str, Path] = {}
    for text in pairs:
        row, sep, path = text.partition("=")
        if not sep or not row or not path:
            raise ValueError(f"--checkpoint {text!r}: expected ROW=PATH")
        if not Path(path).is_file():
            raise ValueError(f"--checkpoint {text!r}: checkpoint {path} does not exist")
        out[row] = Path(path)
    return out


def run(args: argparse.Namespace) -> int:
    """Evaluate, then write ``<runs>/sweeps/<name>/`` (CSV, Markdown, PNGs), the MLflow run and ``--docs``."""
    from mlflow.tracking import MlflowClient

    from superad.config import load_config
    from superad.paths import runs_dir
    from superad.sweeps.docs import format_duration
    from superad.sweeps.robustness import (
        load_spec,
        markdown,
        plot_metric,
        robustness_table,
        study_checkpoints,
    )
    from superad.tracking.mlflow_run import (
        create_run,
        finish_run,
        log_final_metrics,
        log_results_table,
        tracking_uri,
    )

    if args.draws < 1:
        raise ValueError(f"--draws must be >= 1, got {args.draws}")
    spec = load_spec(args.study).for_profile(args.profile)
    cfg = load_config(args.profile, variant="full")  # only its tracking and experiment settings are used
    checkpoints = _explicit(args.checkpoint) or study_checkpoints(cfg, spec, args.profile)
    name = f"{spec.study}-{args.profile}"
    start = time.monotonic()
    table = robustness_table(checkpoints, spec, args.draws)
    wall = time.monotonic() - start
    text = markdown(table, spec, checkpoints)
    command = f"superad robustness {args.study} --profile {args.profile}" + "".join(
        f" --checkpoint {c}" for c in args.checkpoint
    )
    doc = f"Written by `{command}` in {format_duration(wall)}.\n\n{text}"
    print(text)
    local = runs_dir() / "sweeps" / name
    local.mkdir(parents=True, exist_ok=True)
    table.to_csv(local / "robustness.csv", index=False)
    (local / "robustness.md").write_text(doc)
    pngs = [plot_metric(table, spec, m, local / f"{name}-{m}.png") for m in spec.metrics]
    run_id = create_run(
        cfg, run_name=name, tags={"superad.robustness": spec.study, "superad.profile": args.profile}
    )
    try:
        log_results_table(cfg, run_id, table, "robustness")
        client = MlflowClient(tracking_uri(cfg))
        client.log_text(run_id, doc, "tables/robustness.md")
        for png in pngs:
            client.log_artifact(run_id, str(png), "charts")
        curves = {
            f"{r.row}/{r.kind}/sev{r.severity:g}/{m}": float(getattr(r, m))
            for r in table.itertuples()
            for m in spec.metrics
        }
        log_final_metrics(cfg, run_id, curves)
    except BaseException:
        finish_run(cfg, run_id, "FAILED")
        raise
    finish_run(cfg, run_id, "FINISHED")
    if args.docs is not None:
        args.docs.mkdir(parents=True, exist_ok=True)
        (args.docs / f"{name}.md").write_text(doc)
        for m, png in zip(spec.metrics, pngs):
            (args.docs / f"{name}-{m}.png").write_bytes(png.read_bytes())
    print(f"wrote {local}/ and MLflow run {run_id}" + (f"; docs in {args.docs}" if args.docs else ""))
    return 0
