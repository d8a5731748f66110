"""``superad export-navsim``: scene tokens of our world written as a NAVSIM download (logs, JPEGs, map)."""

from __future__ import annotations

import argparse

from superad.commands.common import add_config_arguments, config_from_args


def _indices(text: str) -> list[int]:
    """``0-9`` or ``0,3,7`` (or a mix) -> the listed indices, in order."""
    out: list[int] = []
    for part in text.split(","):
        lo, sep, hi = part.partition("-")
        try:
            out.extend(range(int(lo), int(hi) + 1) if sep else [int(lo)])
        except ValueError:
            raise argparse.ArgumentTypeError(f"--indices {text!r}: use 0-9 or 0,3,7") from None
    return out


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``export-navsim``."""
    parser = subparsers.add_parser(
        "export-navsim",
        help="write scene tokens of the procedural world as NAVSIM files (navsim_logs, sensor_blobs, maps)",
    )
    parser.add_argument(
        "--split", default="navtest", help="our split whose tokens to export (default navtest)"
    )
    parser.add_argument(
        "--indices", type=_indices, default=[0], help="token indices, e.g. 0-9 or 0,4 (default 0)"
    )
    parser.add_argument("--out", required=True, help="folder to write (an OPENSCENE_DATA_ROOT with maps/)")
    parser.add_argument("--log-split", default="superad", help="navsim_logs/<name> folder (default superad)")
    add_config_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Regenerate the tokens (same bytes as the cache) and write them."""
    cfg = config_from_args(args)
    # Imported after the config is checked: a config error must not wait for torch.
    from superad.scene_data.navsim_export import export_navsim
    from superad_navsim.export import ExportConfig

    root = export_navsim(
        args.out,
        args.split,
        args.indices,
        cfg.data.scene_seed,
        cfg.scenes,
        ExportConfig(split=args.log_split),
    )
    print(
        f"wrote {len(args.indices)} scenes to {root} (navsim_logs/{args.log_split}, maps/, export_ids.json)"
    )
    return 0
