"""Paired bootstrap over test units and seeds: row means with 95 % intervals, and a verdict per claim.

A grid study trains every row at the same seeds and evaluates every cell on the same test scenes, so two
rows' scores are paired twice: by seed and by test unit. A unit is what a split's aggregate averages
(``EvaluationResult.units``): a token on one-stage splits, a two-stage group on navhard (resampling its
tokens independently would treat correlated scenes as independent and make intervals too narrow). One
bootstrap replicate draws the seeds with replacement and, independently, the units with replacement; a
row's statistic is the mean over the drawn (seed, unit) scores, and a claim's is the mean of the paired
differences on the same draw. The interval is the replicates' percentile interval.

A claim (``claims:`` in the study file) reads ``<row> > <row> on [<split>] <METRIC>``; without a split it
is checked on every split of the study, one verdict each. Its verdict is ``reproduced`` when the interval
of (first - second) lies above 0 in the claimed direction, ``refuted`` when it lies on the other side,
``inconclusive`` when it contains 0.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

REPRODUCED = "reproduced"
"""Verdict: the interval excludes 0 in the claimed direction."""
REFUTED = "refuted"
"""Verdict: the interval excludes 0 in the opposite direction."""
INCONCLUSIVE = "inconclusive"
"""Verdict: the interval contains 0."""
NO_DATA = "no data"
"""Verdict: a compared row has no finished cell with per-unit scores on the split."""

_CLAIM = re.compile(r"^\s*(?P<a>[a-z0-9_-]+)\s*(?P<op>[<>])\s*(?P<b>[a-z0-9_-]+)\s+on\s+(?P<what>.+?)\s*$")


class ClaimError(ValueError):
    """A claim that does not parse, or names an unknown row, split or metric."""


@dataclass(frozen=True)
class Claim:
    """One claim of the paper as a study names it: ``better`` scores higher than ``worse`` on ``metric``."""

    text: str
    """The claim as written in the study file, e.g. ``bev_seg_unc > bev on navhard DAC``."""
    better: str
    """Row claimed to score higher."""
    worse: str
    """Row claimed to score lower."""
    metric: str
    """Metric compared (a table column, e.g. ``DAC``)."""
    split: str | None
    """Split it is checked on; None means every split of the study."""


def parse_claim(text: str, rows: Sequence[str], splits: Sequence[str], metrics: Sequence[str]) -> Claim:
    """Parse ``A > B on [split] METRIC`` (or ``A < B ...``); errors name the unknown part."""
    match = _CLAIM.match(text)
    if match is None:
        raise ClaimError(f"{text!r} is not of the form '<row> > <row> on [<split>] <METRIC>'")
    a, b, words = match["a"], match["b"], match["what"].split()
    for row in (a, b):
        if row not in rows:
            raise ClaimError(f"{text!r}: unknown row {row!r} (rows: {list(rows)})")
    if a == b:
        raise ClaimError(f"{text!r}: compares a row with itself")
    if len(words) not in (1, 2):
        raise ClaimError(f"{text!r}: after 'on' give '[<split>] <METRIC>', got {match['what']!r}")
    split = words[0] if len(words) == 2 else None
    metric = words[-1]
    if split is not None and split not in splits:
        raise ClaimError(f"{text!r}: split {split!r} is not evaluated by the study (splits: {list(splits)})")
    if metric not in metrics:
        raise ClaimError(f"{text!r}: metric {metric!r} is not a table column ({list(metrics)})")
    better, worse = (a, b) if match["op"] == ">" else (b, a)
    return Claim(text=text.strip(), better=better, worse=worse, metric=metric, split=split)


def verdict(lo: float, hi: float) -> str:
    """The verdict of a claimed positive difference whose interval is [lo, hi]."""
    if math.isnan(lo) or math.isnan(hi):
        return NO_DATA
    if lo > 0:
        return REPRODUCED
    if hi < 0:
        return REFUTED
    return INCONCLUSIVE


@dataclass(frozen=True)
class BootstrapSpec:
    """How the intervals are drawn."""

    replicates: int = 2000
    """Bootstrap replicates (percentile intervals; 2000 keeps the 2.5 % tails to ~50 replicates)."""
    level: float = 0.95
    """Coverage of the intervals."""
    seed: int = 0
    """Seed of the resampling, so a table is a pure function of its cells."""

    def __post_init__(self) -> None:
        if self.replicates < 100:
            raise ValueError(f"bootstrap replicates must be >= 100, got {self.replicates}")
        if not 0.5 <= self.level < 1.0:
            raise ValueError(f"bootstrap level must lie in [0.5, 1), got {self.level}")


@dataclass(frozen=True)
class Draws:
    """One set of bootstrap draws for an (n seeds, n units) design, shared by every row and claim of a
    split so that differences are paired."""

    seed_counts: np.ndarray
    """(B, S) how often each seed is drawn in each replicate (rows sum to S)."""
    unit_counts: np.ndarray
    """(B, U) how often each unit is drawn in each replicate (rows sum to U)."""

    @classmethod
    def make(cls, n_seeds: int, n_units: int, spec: BootstrapSpec, salt: int = 0) -> Draws:
        """Draws seeded by ``spec.seed`` and ``salt`` (e.g. the split's index)."""
        rng = np.random.default_rng([spec.seed, salt, n_seeds, n_units])
        seeds = rng.integers(0, n_seeds, size=(spec.replicates, n_seeds))
        units = rng.integers(0, n_units, size=(spec.replicates, n_units))
        return cls(_counts(seeds, n_seeds), _counts(units, n_units))


def _counts(index: np.ndarray, n: int) -> np.ndarray:
    out = np.zeros((index.shape[0], n))
    np.add.at(out, (np.arange(index.shape[0])[:, None], index), 1.0)
    return out


def replicate_means(scores: np.ndarray, draws: Draws) -> np.ndarray:
    """(B,) the mean of ``scores`` (S seeds, U units; NaN = missing, e.g. an unpaired EC) over each
    replicate's drawn seeds and units, NaNs skipped as the split aggregate skips them."""
    valid = np.isfinite(scores)
    filled = np.where(valid, scores, 0.0)
    total = np.einsum("bs,su,bu->b", draws.seed_counts, filled, draws.unit_counts)
    weight = np.einsum("bs,su,bu->b", draws.seed_counts, valid.astype(float), draws.unit_counts)
    with np.errstate(invalid="ignore", divide="ignore"):
        return total / weight


@dataclass(frozen=True)
class Estimate:
    """A mean with its bootstrap interval."""

    mean: float
    """Mean over every (seed, unit) score (NaNs skipped)."""
    lo: float
    """Lower end of the interval."""
    hi: float
    """Upper end of the interval."""
    sd_unit: float
    """Sample SD (ddof=1) of the single (seed, unit) scores: the per-unit SD a power estimate needs."""


def estimate(scores: np.ndarray, draws: Draws, level: float) -> Estimate:
    """The mean and percentile interval of ``scores`` (S, U) under ``draws``."""
    finite = scores[np.isfinite(scores)]
    if finite.size == 0:
        return Estimate(math.nan, math.nan, math.nan, math.nan)
    reps = replicate_means(scores, draws)
    reps = reps[np.isfinite(reps)]
    tail = 100 * (1 - level) / 2
    lo, hi = np.percentile(reps, [tail, 100 - tail]) if reps.size else (math.nan, math.nan)
    sd = float(finite.std(ddof=1)) if finite.size > 1 else math.nan
    return Estimate(float(finite.mean()), float(lo), float(hi), sd)


def score_matrix(
    units: Mapping[int, pd.DataFrame],
    seeds: Sequence[int],
    unit_ids: Sequence[str],
    metric: str,
    scale: float,
) -> np.ndarray:
    """(S, U) scores of one row: ``units`` maps seed -> that cell's unit frame (``unit`` + metrics)."""
    out = np.empty((len(seeds), len(unit_ids)))
    for i, seed in enumerate(seeds):
        frame = units[seed].set_index("unit")
        out[i] = frame.loc[list(unit_ids), metric].to_numpy(dtype=float) * scale
    return out


@dataclass(frozen=True)
class SplitData:
    """Every row's per-unit scores on one split, aligned: the same units in the same order."""

    units: tuple[str, ...]
    """Unit ids (tokens or group heads), sorted."""
    by_row: dict[str, dict[int, pd.DataFrame]]
    """Row -> seed -> unit frame, for the cells that logged per-unit scores."""


def align_split(split: str, by_row: Mapping[str, Mapping[int, pd.DataFrame]]) -> SplitData:
    """Check every cell scored the same units on ``split`` (same scene cache); ValueError names a cell."""
    reference: tuple[str, ...] | None = None
    where = ""
    for row, cells in by_row.items():
        for seed, frame in cells.items():
            ids = tuple(sorted(str(u) for u in frame["unit"]))
            if len(set(ids)) != len(ids):
                raise ValueError(f"{split}: row {row!r} seed {seed} lists a unit twice")
            if reference is None:
                reference, where = ids, f"row {row!r} seed {seed}"
            elif ids != reference:
                raise ValueError(
                    f"{split}: row {row!r} seed {seed} scored {len(ids)} units, {where} {len(reference)} "
                    "others; cells of one study must be evaluated on the same scenes"
                )
    return SplitData(reference or (), {r: dict(c) for r, c in by_row.items()})


def claim_lines(
    claims: Iterable[Claim],
    data: Mapping[str, SplitData],
    splits: Sequence[str],
    spec: BootstrapSpec,
    scale: float,
) -> pd.DataFrame:
    """One line per (claim, split): the paired difference better - worse, its interval and verdict.

    Pairs are the seeds both rows finished; every line of a split shares that split's draws.
    """
    lines = []
    for claim in claims:
        for split in [claim.split] if claim.split else list(splits):
            split_data = data.get(split, SplitData((), {}))
            a = split_data.by_row.get(claim.better, {})
            b = split_data.by_row.get(claim.worse, {})
            seeds = sorted(set(a) & set(b))
            line: dict[str, object] = {
                "claim": claim.text,
                "split": split,
                "metric": claim.metric,
                "better": claim.better,
                "worse": claim.worse,
                "n_seeds": len(seeds),
                "n_units": len(split_data.units),
            }
            if seeds and split_data.units:
                units = split_data.units
                diff = score_matrix(a, seeds, units, claim.metric, scale) - score_matrix(
                    b, seeds, units, claim.metric, scale
                )
                draws = Draws.make(len(seeds), len(units), spec, salt=list(splits).index(split))
                est = estimate(diff, draws, spec.level)
            else:
                est = Estimate(math.nan, math.nan, math.nan, math.nan)
            line.update(
                diff=est.mean, lo=est.lo, hi=est.hi, sd_unit=est.sd_unit, verdict=verdict(est.lo, est.hi)
            )
            lines.append(line)
    columns = ["claim", "split", "metric", "better", "worse", "n_seeds", "n_units", "diff", "lo", "hi"]
    return pd.DataFrame(lines, columns=[*columns, "sd_unit", "verdict"])


def row_estimate(
    data: SplitData, row: str, metric: str, split_index: int, spec: BootstrapSpec, scale: float
) -> Estimate:
    """One row's mean and interval on a split (over its finished seeds with per-unit scores)."""
    cells = data.by_row.get(row, {})
    seeds = sorted(cells)
    if not seeds or not data.units:
        return Estimate(math.nan, math.nan, math.nan, math.nan)
    draws = Draws.make(len(seeds), len(data.units), spec, salt=split_index)
    return estimate(score_matrix(cells, seeds, data.units, metric, scale), draws, spec.level)
