"""``superad scenes``: build the scene caches a profile's runs use (``make scenes``)."""

from __future__ import annotations

import argparse

from superad.commands.common import add_config_arguments, config_from_args


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``scenes``."""
    parser = subparsers.add_parser(
        "scenes",
        help="build the scene caches of a profile (navtrain, the validation split and every eval split) "
        "where they are missing",
    )
    add_config_arguments(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Build what is missing, then list every split with its size and folder."""
    cfg = config_from_args(args)
    # Imported after the config is checked: a config error must not wait for torch.
    from superad.scene_data.cache import ensure_cache, needed_splits, open_cache, split_dir

    ensure_cache(cfg)
    cache = open_cache(cfg)
    for split in needed_splits(cfg):
        print(f"{split:9s} {len(cache.tokens(split)):6d} scenes  {split_dir(cfg, split)}")
    return 0
