"""`superad-eval`: score a predictions file or a baseline agent on a scenes cache; write demo scenes.

    superad-eval score --scenes DIR --predictions FILE --split navtest --out results.csv
    superad-eval baseline --agent pdm_closed --scenes DIR --out results.csv [--import MODULE]
    superad-eval demo-scenes --out DIR [--num 16 --seed 0]

`--scenes DIR` reads every scoring-scene file in DIR/scoring/ (or DIR itself). The per-scene table
(every sub-metric and the score) goes to --out (CSV, or Markdown if it ends in .md); the aggregate
table is printed and, with --summary FILE, written too. `--agent` takes a registered agent name
(`superad_eval.agents`); `--import MODULE` imports a module first so that the agents it registers exist.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import TypeVar

from superad_eval.agents import agent_names, make_agent
from superad_eval.config import EvalMode, Protocol, ScorerConfig, Traffic
from superad_eval.evaluate import TWO_STAGE_SPLITS, EvaluationResult, run_baseline, score_scenes
from superad_eval.handbuilt import demo_scenes
from superad_eval.io import load_predictions, load_scoring_dir, save_scoring_scenes
from superad_eval.results import ResultsTable

T = TypeVar("T")
#: Split names ``--split`` accepts, besides NAVSIM's ``*_two_stage`` ones.
KNOWN_SPLITS = ("navtrain", "navval", "navtest", "navhard", "navsafe")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scenes", required=True, type=Path, help="scenes cache folder (reads DIR/scoring/ or DIR)"
    )
    p.add_argument("--out", required=True, type=Path, help="per-scene results file (.csv or .md)")
    p.add_argument("--summary", type=Path, default=None, help="also write the aggregate table here")
    p.add_argument(
        "--split",
        default=None,
        help="split name: navtest (one-stage), navhard (two-stage); default and navsafe: two-stage iff "
        "stage-2 scenes are present",
    )
    p.add_argument("--protocol", choices=[x.value for x in Protocol], default=Protocol.EPDMS.value)
    p.add_argument(
        "--mode",
        choices=[x.value for x in EvalMode],
        default=EvalMode.NAVSIM.value,
        help="navsim: NAVSIM's official code path (default); spec: the mathematically intended one",
    )
    p.add_argument(
        "--traffic",
        choices=[x.value for x in Traffic],
        default=Traffic.AUTO.value,
        help="reactive: vehicles are IDM agents reacting to the ego (EPDMS only); log-replay: logged tracks; "
        "auto (default): NAVSIM v2's choice, reactive for two-stage EPDMS, log replay otherwise",
    )
    p.add_argument(
        "--no-human-filter", action="store_true", help="report raw v2 sub-metrics (no human filter)"
    )
    p.add_argument("--workers", type=int, default=1, help="worker processes")
    p.add_argument("--quiet", action="store_true", help="no progress line on stderr")


def _write(table: ResultsTable, path: Path) -> None:
    if path.suffix == ".md":
        table.to_markdown(path)
    else:
        table.to_csv(path)


def _report(result: EvaluationResult, args: argparse.Namespace) -> None:
    _write(result.per_scene_table(), args.out)
    summary = result.summary_table()
    if args.summary is not None:
        _write(summary, args.summary)
    sys.stdout.write(summary.to_text())
    sys.stdout.write(
        f"{result.columns()[-1]} = {result.score:.4f} over {len(result.tokens)} scenes -> {args.out}\n"
    )


def _import_agents(module: str) -> None:
    try:
        importlib.import_module(module)
    except ImportError as exc:
        raise ValueError(f"--import {module}: {exc}") from exc


def _check_split(split: str | None) -> None:
    """A typo in --split would silently pick the one-stage aggregation: refuse names nobody uses."""
    if split is None or split in KNOWN_SPLITS or split in TWO_STAGE_SPLITS or split.endswith("_two_stage"):
        return
    raise ValueError(
        f"--split {split!r}: unknown split (known: {', '.join(KNOWN_SPLITS)}, or a NAVSIM *_two_stage split)"
    )


def _covering(
    predictions: Mapping[str, T], scenes: Mapping[str, object], args: argparse.Namespace
) -> Mapping[str, T]:
    """The predictions, once they cover every scene (or --allow-missing says a part will do)."""
    if not predictions:
        raise ValueError(f"{args.predictions}: holds no predictions")
    if any(t not in scenes for t in predictions):
        return predictions  # score_scenes names the unknown tokens: the likelier mistake (wrong --scenes)
    missing = [t for t in scenes if t not in predictions]
    if missing and not args.allow_missing:
        raise ValueError(
            f"{args.predictions}: {len(missing)} of {len(scenes)} scenes have no prediction (e.g. "
            f"{missing[:3]}); pass --allow-missing to score only the {len(scenes) - len(missing)} predicted"
        )
    if missing:
        sys.stderr.write(
            f"superad-eval: warning: scoring {len(scenes) - len(missing)} of {len(scenes)} scenes; "
            f"{len(missing)} have no prediction\n"
        )
    return predictions


def main(argv: list[str] | None = None) -> int:
    """Entry point of the `superad-eval` console script; returns the exit status."""
    parser = argparse.ArgumentParser(prog="superad-eval", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p_score = sub.add_parser("score", help="score a predictions file")
    _common(p_score)
    p_score.add_argument(
        "--predictions", required=True, type=Path, help="predictions .npz (token -> 8 poses)"
    )
    p_score.add_argument(
        "--allow-missing",
        action="store_true",
        help="score only the scenes that have a prediction (default: every scene needs one)",
    )
    p_base = sub.add_parser("baseline", help="score a baseline agent")
    _common(p_base)
    p_base.add_argument(
        "--agent",
        required=True,
        help=f"registered agent name ({', '.join(agent_names())}, or one --import adds)",
    )
    p_base.add_argument(
        "--import",
        dest="imports",
        action="append",
        default=[],
        metavar="MODULE",
        help="import this module first (it registers more agents); repeatable",
    )
    p_demo = sub.add_parser("demo-scenes", help="write hand-built demo scenes as a scenes cache")
    p_demo.add_argument("--out", required=True, type=Path, help="cache folder; files go to OUT/scoring/")
    p_demo.add_argument("--num", type=int, default=16, help="number of scenes")
    p_demo.add_argument("--seed", type=int, default=0, help="random seed")
    p_demo.add_argument("--agents", type=int, default=40, help="objects per scene")
    args = parser.parse_args(argv)
    try:
        if args.command == "demo-scenes":
            scenes = demo_scenes(args.num, args.seed, args.agents)
            path = args.out / "scoring" / "demo.npz"
            save_scoring_scenes(path, scenes)
            sys.stdout.write(f"wrote {len(scenes)} scenes to {path}\n")
            return 0
        for module in getattr(args, "imports", ()):
            _import_agents(module)
        if args.command == "baseline" and args.agent not in agent_names():
            make_agent(args.agent)  # raises the unknown-name error before a large cache is read
        scenes = load_scoring_dir(args.scenes)
        common = dict(
            protocol=args.protocol,
            workers=args.workers,
            human_filter=not args.no_human_filter,
            split=args.split,
            progress=not args.quiet,
            config=ScorerConfig.for_mode(args.mode, traffic=Traffic(args.traffic)),
        )
        _check_split(args.split)
        if args.command == "score":
            predictions = _covering(load_predictions(args.predictions), scenes, args)
            result = score_scenes(scenes, predictions, **common)  # type: ignore[arg-type]
        else:
            result = run_baseline(args.agent, scenes, **common)  # type: ignore[arg-type]
    except (ValueError, FileNotFoundError, KeyError) as exc:
        sys.stderr.write(f"superad-eval: error: {exc}\n")
        return 2
    _report(result, args)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
