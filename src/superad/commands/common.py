"""Arguments and printing shared by the subcommands."""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the config schema imports torch (through perception); --help must not pay for it
    from superad.config import SuperADConfig


def summary_metrics() -> list[str]:
    """Metric columns printed per split after training and evaluation: the EPDMS, its sub-metrics (in
    superad-eval's metric table order) and the perception metrics."""
    from superad_eval import DEFAULT_METRICS, Protocol  # loads scipy and shapely: not at --help time

    columns = DEFAULT_METRICS.columns(Protocol.EPDMS)
    return [columns[-1], *columns[:-1], "mIoU", "ECE"]


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """``--config PROFILE``, ``--variant NAME`` and positional ``KEY=VALUE`` overrides."""
    parser.add_argument(
        "--config",
        default="cpu",
        metavar="PROFILE",
        help="profile name (smoke, cpu, full) or a YAML path such as configs/cpu.yaml (default: cpu)",
    )
    parser.add_argument("--variant", default="full", help="configs/variants/<VARIANT>.yaml (default: full)")
    parser.add_argument(
        "overrides", nargs="*", metavar="KEY=VALUE", help="dotted config overrides, e.g. optim.lr=3e-4"
    )


def config_from_args(args: argparse.Namespace, extra: list[str] | None = None) -> SuperADConfig:
    """The config named by ``--config``, ``--variant`` and the overrides (``extra`` applied last)."""
    from superad.config import load_config

    return load_config(args.config, variant=args.variant, overrides=[*args.overrides, *(extra or [])])


def format_metrics_table(rows: list[Mapping[str, object]], columns: list[str]) -> str:
    """A fixed-width text table of ``rows`` (dicts) over ``columns``; floats as percentages (2 decimals)."""

    def cell(value: object) -> str:
        if isinstance(value, float):
            # NaN is a metric without data (EC where no scene has a previous frame): a dash, as in the
            # READMEs' tables.
            return "–" if math.isnan(value) else f"{100 * value:.2f}"
        return str(value)

    body = [[cell(row.get(c, "")) for c in columns] for row in rows]
    widths = [max(len(c), *(len(r[i]) for r in body)) if body else len(c) for i, c in enumerate(columns)]
    line = "  ".join(c.ljust(w) for c, w in zip(columns, widths))
    out = [line, "  ".join("-" * w for w in widths)]
    out += ["  ".join(v.ljust(w) for v, w in zip(r, widths)) for r in body]
    return "\n".join(out)
