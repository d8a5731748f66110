"""``superad anchors``: fit the planner's k-means anchors on a profile's navtrain and save them."""

from __future__ import annotations

import argparse
from pathlib import Path

from superad.commands.common import add_config_arguments, config_from_args


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``anchors``."""
    parser = subparsers.add_parser(
        "anchors",
        help="fit planner.num_anchors k-means anchors on navtrain expert trajectories (builds the cache if "
        "missing) and save them (usable as planner.anchor_path)",
    )
    add_config_arguments(parser)
    parser.add_argument("--out", type=Path, default=None, help="output .npz (default anchors-<profile>.npz)")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Fit, save, print the anchors' hash and endpoints."""
    cfg = config_from_args(args)
    # Imported after the config is checked: a config error must not wait for torch.
    from superad.scene_data.anchors import anchors_for
    from superad.scene_data.cache import ensure_cache
    from superad_planning.anchors import save_anchors

    ensure_cache(cfg)
    anchors = anchors_for(cfg)
    out = args.out or Path(f"anchors-{cfg.profile}.npz")
    digest = save_anchors(out, anchors)
    print(f"wrote {len(anchors)} anchors to {out} (sha256 {digest[:16]})")
    for i, a in enumerate(anchors):
        print(f"  {i:2d}: end at x={a[-1, 0]:6.1f} m, y={a[-1, 1]:6.1f} m, heading {a[-1, 2]:+.2f} rad")
    return 0
