"""The ``superad`` command: train, evaluate, predict, anchors, show (plus sweep and report from sweeps).

Every subcommand sets ``func``; ``main`` parses and calls ``args.func(args)``. Bad configs, missing files
and unknown names exit with status 2 and a one-line message naming the culprit.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from superad.commands import anchors, evaluate, predict, scenes, show, train
from superad.config import ConfigError


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``superad`` with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="superad",
        description="SUPER-AD: train, evaluate and ablate semantic-uncertainty-aware end-to-end driving.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in (train, evaluate, predict, anchors, show, scenes):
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
    except (ConfigError, FileNotFoundError) as err:
        print(f"superad {args.command}: error: {err}", file=sys.stderr)
        return 2
    return int(result or 0)


if __name__ == "__main__":  # pragma: no cover - `python -m superad.cli` (and DDP re-launches) land here
    sys.exit(main())
