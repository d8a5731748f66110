"""`superad-planning` command line: build the k-means anchor file from expert trajectories."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from superad_planning.anchors import fit_anchors, read_trajectories, save_anchors


def _anchors(args: argparse.Namespace) -> int:
    trajectories = read_trajectories(args.trajectories)
    anchors = fit_anchors(trajectories, k=args.k, seed=args.seed, iterations=args.iterations)
    digest = save_anchors(args.out, anchors)
    final = anchors[:, -1, :2]
    print(f"{len(trajectories)} trajectories -> {len(anchors)} anchors in {args.out} (sha256 {digest[:16]})")
    print(f"final waypoint x in [{final[:, 0].min():.1f}, {final[:, 0].max():.1f}] m, ", end="")
    print(f"y in [{final[:, 1].min():.1f}, {final[:, 1].max():.1f}] m")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (one sub-command, `anchors`)."""
    parser = argparse.ArgumentParser(prog="superad-planning", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    anchors = sub.add_parser("anchors", help="k-means anchors (K, 8, 3) from expert trajectories (N, 8, 3)")
    anchors.add_argument("--trajectories", type=Path, required=True, help=".npy, or .npz with 'trajectories'")
    anchors.add_argument("--k", type=int, default=20, help="number of anchors (default 20)")
    anchors.add_argument("--seed", type=int, default=0, help="k-means++ seed (default 0)")
    anchors.add_argument(
        "--iterations", type=int, default=100, help="Lloyd iterations per restart (default 100)"
    )
    anchors.add_argument("--out", type=Path, required=True, help="output .npz (anchors + sha256)")
    anchors.set_defaults(func=_anchors)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; errors in the inputs exit with status 2 and a message."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, TypeError, FileNotFoundError) as err:
        print(f"superad-planning {args.command}: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
