"""The ``superad`` command: train, evaluate, predict, anchors, show (plus sweep and report from sweeps).

Every subcommand sets ``func``; ``main`` parses and calls ``args.func(args)``. A failure ends in one line
on stderr (``superad.errors.describe``): exit 2 for what the user can fix (bad configs, files, folders,
disks, tracking URIs), 1 for a bug; ``--debug`` or ``SUPERAD_DEBUG=1`` prints the traceback instead.
Building the parser imports no torch, so ``superad --help`` is fast; handlers import what they need.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from superad.commands import anchors, evaluate, export_navsim, predict, robustness, scenes, show, train
from superad.errors import DEBUG_ENV, debug_requested, describe


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``superad`` with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="superad",
        description="SUPER-AD: train, evaluate and ablate semantic-uncertainty-aware end-to-end driving.",
    )
    parser.add_argument(
        "--debug",
        action="store_true",
        help=f"print the full traceback of an error instead of one line (or set {DEBUG_ENV}=1)",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in (train, evaluate, predict, anchors, show, scenes, export_navsim, robustness):
        command.register(subparsers)
    from superad.sweeps.cli import register as register_sweeps

    register_sweeps(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``superad`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        result = args.func(args)
    except (Exception, KeyboardInterrupt) as err:
        if debug_requested(args.debug):
            raise
        message, status = describe(err)
        print(f"superad {args.command}: error: {message}", file=sys.stderr)
        return status
    return int(result or 0)


if __name__ == "__main__":  # pragma: no cover - `python -m superad.cli` (and DDP re-launches) land here
    sys.exit(main())
