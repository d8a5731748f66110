"""``superad predict``: a checkpoint's trajectories on a split, in the file ``superad-eval score`` reads."""

from __future__ import annotations

import argparse
from pathlib import Path

from superad_contracts import EVAL_SPLITS


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``predict``."""
    parser = subparsers.add_parser(
        "predict", help="write a predictions file (token -> 8 ego-frame poses) for superad-eval score"
    )
    parser.add_argument("--checkpoint", type=Path, required=True, help="a .ckpt written by superad train")
    parser.add_argument("--split", default="navtest", choices=EVAL_SPLITS)
    parser.add_argument(
        "--out", type=Path, default=None, help="output file (default predictions-<split>.npz)"
    )
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Predict every scene of the split and save the file."""
    from superad.evaluation.final import load_module
    from superad.evaluation.inference import predict_split
    from superad.scene_data.cache import split_dir
    from superad.scene_data.datamodule import SceneDataModule
    from superad_eval import save_predictions

    module = load_module(args.checkpoint)
    datamodule = SceneDataModule(module.cfg)
    datamodule.prepare_data()
    preds = predict_split(module.model, datamodule.dataset(args.split), module.cfg, description=args.split)
    out = args.out or Path(f"predictions-{args.split}.npz")
    out.parent.mkdir(parents=True, exist_ok=True)
    save_predictions(out, preds.trajectories)
    print(f"wrote {len(preds.trajectories)} predictions to {out}")
    if module.cfg.data.source == "navsim":
        d = module.cfg.data
        print(
            f"score them with: superad-navsim score --root {d.navsim_root} --split {args.split} "
            f"--predictions {out}"
        )
        return 0
    # navsafe is one-stage in our world, so let superad-eval pick the aggregation from the scenes.
    print(
        f"score them with: superad-eval score --scenes {split_dir(module.cfg, args.split)} "
        f"--predictions {out} --out scores-{args.split}.csv"
    )
    return 0
