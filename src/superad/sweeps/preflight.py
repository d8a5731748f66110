"""What a grid study prints before it trains: the power of each claim at the configured sizes.

Units per split come from the cells' resolved config (``data.splits``; navhard counts tokens, and its units
are the two-stage groups of ``navhard_group_size`` tokens). Finished cells already in the study (a resumed
run) are the pilot of every claim whose two rows they cover; other claims use the study's ``power:``
assumptions (``superad.sweeps.power``).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from superad.config import load_config
from superad.sweeps.plan import SweepPlan
from superad.sweeps.power import Components, PowerLine, pilot, power_lines, render_power
from superad.sweeps.results import CellResult, split_data
from superad.sweeps.stats import score_matrix
from superad_scenes.generate import navhard_group_size


def configured_units(plan: SweepPlan) -> dict[str, int]:
    """Test units per evaluated split at the study's configured sizes."""
    first = plan.cells[0]
    cfg = load_config(plan.profile, variant=first.variant, overrides=first.overrides)
    units = {}
    for split in plan.spec.splits:
        n = int(getattr(cfg.data.splits, split))
        units[split] = -(-n // navhard_group_size(cfg.scenes)) if split == "navhard" else n
    return units


def pilots(plan: SweepPlan, results: Iterable[CellResult]) -> dict[tuple[str, str], Components]:
    """(claim, split) -> components from the finished cells that pair the claim's two rows."""
    spec = plan.spec
    scale = 100.0 if spec.table.percent else 1.0
    data = split_data(spec, results)
    out = {}
    for claim in spec.parsed_claims():
        for split in [claim.split] if claim.split else list(spec.splits):
            d = data[split]
            a, b = d.by_row.get(claim.better, {}), d.by_row.get(claim.worse, {})
            seeds = sorted(set(a) & set(b))
            if not seeds or len(d.units) < 2:
                continue
            diff = score_matrix(a, seeds, d.units, claim.metric, scale) - score_matrix(
                b, seeds, d.units, claim.metric, scale
            )
            keep = np.isfinite(diff).all(axis=0)  # units missing a metric (an unpaired EC) drop out
            if keep.sum() >= 2:
                out[(claim.text, split)] = pilot(diff[:, keep])
    return out


def study_power(plan: SweepPlan, results: Iterable[CellResult] = ()) -> list[PowerLine]:
    """The power lines of a grid study at its configured sizes (pilots from ``results`` where they pair)."""
    spec = plan.spec
    pairs = [
        (claim.text, split)
        for claim in spec.parsed_claims()
        for split in ([claim.split] if claim.split else list(spec.splits))
    ]
    return power_lines(
        pairs,
        len(spec.seeds),
        configured_units(plan),
        spec.power,
        spec.bootstrap.level,
        pilots(plan, results),
    )


def power_text(plan: SweepPlan, results: Iterable[CellResult] = ()) -> str:
    """The printed estimate of a grid study ("" for a study without claims)."""
    if plan.spec.kind != "grid" or not plan.spec.claims:
        return ""
    lines = study_power(plan, results)
    title = f"Power of {plan.study_name} before training"
    return render_power(lines, plan.spec.bootstrap.level, plan.spec.power.power, title)
