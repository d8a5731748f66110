"""``superad show``: render one scene with a model's outputs (cameras, BEV, S_safe, candidates) to PNG."""

from __future__ import annotations

import argparse
from pathlib import Path

from superad_contracts import SPLITS


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``show``."""
    parser = subparsers.add_parser(
        "show",
        help="render a scene with a checkpoint's outputs (camera, BEV, S_safe, uncertainty, candidates)",
    )
    parser.add_argument("--checkpoint", type=Path, required=True, help="a .ckpt written by superad train")
    parser.add_argument("--split", default="navval", choices=SPLITS)
    which = parser.add_mutually_exclusive_group()
    which.add_argument("--token", default=None, help="scene token (default: the scene at --index)")
    which.add_argument("--index", type=int, default=0, help="scene index in the split (default 0)")
    parser.add_argument("--out", type=Path, default=None, help="PNG path (default show-<token>.png)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the model on the one scene and write the picture."""
    from superad.evaluation.final import load_module
    from superad.evaluation.inference import picture_of
    from superad.scene_data.batch import collate_samples
    from superad.scene_data.datamodule import SceneDataModule
    from superad.tracking.pictures import render_scene

    module = load_module(args.checkpoint)
    datamodule = SceneDataModule(module.cfg)
    datamodule.prepare_data()
    dataset = datamodule.dataset(args.split)
    if args.token is not None:
        if args.token not in dataset.tokens:
            raise FileNotFoundError(f"token {args.token!r} is not in split {args.split}")
        index = dataset.tokens.index(args.token)
    else:
        if not 0 <= args.index < len(dataset):
            raise FileNotFoundError(
                f"--index {args.index} is outside split {args.split} (0..{len(dataset) - 1})"
            )
        index = args.index
    batch = collate_samples([dataset[index]])
    out = module.model.plan(batch)
    pic = picture_of(module.cfg, batch, out, 0)
    path = render_scene(pic, args.out or Path(f"show-{pic.token}.png"))
    print(f"wrote {path}")
    return 0
