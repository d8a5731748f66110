"""The evaluator's metrics in one table: one `Metric` row per (metric, protocol), everything else derives.

The scorer (`scorer.py`: which metrics a proposal gets, the multiplier, the weighted average, the human
filter), the per-scene keys of `SceneEvaluator`, the result columns and aggregates (`evaluate.py`) and
the root app's metric lists read this table; none keeps its own list. Adding a metric is one row in
`DEFAULT_METRICS` (or, for an experiment, `DEFAULT_METRICS.with_metric(row)` passed as
`ScorerConfig(metric_set=...)`); see "Add a metric" in the package README.

Row order is the paper's column order, and it is also the order in which products and weighted sums
are accumulated (so the built-in scores are bit-identical to the hand-written formulas they replace).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from enum import StrEnum
from typing import TYPE_CHECKING

import numpy as np

from superad_eval.comfort import comfort_v1
from superad_eval.config import Protocol
from superad_eval.metrics import (
    EgoGeometry,
    SceneRows,
    drivable_area_compliance,
    driving_direction_compliance,
    lane_keeping,
    lane_keeping_batch,
    no_at_fault_collision,
    no_at_fault_collision_batch,
    time_to_collision,
    time_to_collision_batch,
    traffic_light_compliance,
    traffic_light_compliance_batch,
)
from superad_eval.scene_map import AreaFlags

if TYPE_CHECKING:
    from superad_eval.config import ScorerConfig
    from superad_eval.observation import ScoringObservation
    from superad_eval.scene_map import SceneMap


class Role(StrEnum):
    """How a metric enters the score."""

    MULTIPLIER = "multiplier"
    """The score is multiplied by it; it also masks which proposals count for EP normalisation."""
    WEIGHTED = "weighted"
    """It enters the weighted average with its `weight`."""


class Stage(StrEnum):
    """When (and from what) a metric is computed; only `PROPOSAL` rows carry their own function."""

    PROPOSAL = "proposal"
    """`Metric.compute(ProposalContext)` on each simulated proposal, independent of the others."""
    PROGRESS = "progress"
    """EP: `metrics.normalised_progress` of the raw progress across the proposals of one scorer call,
    masked by the multiplier rows (so it needs every PROPOSAL row first)."""
    HISTORY = "history"
    """HC: `comfort.history_comfort` of the ego history followed by the proposal (1 without history)."""
    FRAME_PAIR = "frame_pair"
    """EC: `comfort.extended_comfort` of two consecutive frames, at aggregation; NaN when a token has no
    partner frame, and then its weight drops out of the average."""


@dataclass(frozen=True)
class ProposalContext:
    """Everything a per-proposal metric may read, computed once per scorer call."""

    states: np.ndarray
    """float64 (P, T, 11): simulated proposals at dt = 0.1 s from t = 0, GLOBAL frame (superad_eval.simulation
    column layout: x, y, heading, vx, vy, ax, ay, steering, steering rate, omega, omega_dot)."""
    geometry: EgoGeometry
    """Ego boxes along the proposals (corners (P, T, 4, 2), centres, rear axles, speed, heading)."""
    flags: AreaFlags
    """Per-step map area flags of the ego box (drivable, multiple lanes, oncoming, intersection)."""
    scene_map: SceneMap
    """The scene's map index (centerline, lanes, polygons)."""
    observation: ScoringObservation
    """Log-replay objects and red lane connectors at the simulation steps."""
    config: ScorerConfig
    """Scorer thresholds, simulator and vehicle constants."""
    protocol: Protocol
    """The protocol being scored."""


@dataclass(frozen=True)
class ProposalBatch:
    """The proposals of several scenes scored together: row p of every array belongs to scene
    `scene_of[p]` (rows grouped by scene). Built-in metrics read it whole (`batched_metric`); any other
    row is computed per scene on `scene(i)`."""

    states: np.ndarray
    """float64 (P, T, 11): every scene's simulated proposals, concatenated (as `ProposalContext.states`)."""
    geometry: EgoGeometry
    """Ego boxes of all rows."""
    flags: AreaFlags
    """Area flags of all rows, each on its own scene's map."""
    rows: SceneRows
    """Each row's scene (`rows.scene_of`) and the scenes' observations."""
    offsets: np.ndarray
    """int (S + 1,): scene i owns rows offsets[i]:offsets[i + 1]."""
    scene_maps: tuple[SceneMap, ...]
    """(S,) map indexes."""
    config: ScorerConfig
    """Scorer thresholds, simulator and vehicle constants."""
    protocol: Protocol
    """The protocol being scored."""

    def scene(self, i: int) -> ProposalContext:
        """Scene i's rows as the `ProposalContext` a per-scene metric function takes."""
        sl = slice(int(self.offsets[i]), int(self.offsets[i + 1]))
        geo = EgoGeometry(*(getattr(self.geometry, f.name)[sl] for f in fields(EgoGeometry)))
        flags = AreaFlags(*(getattr(self.flags, f.name)[sl] for f in fields(AreaFlags)))
        return ProposalContext(
            self.states[sl],
            geo,
            flags,
            self.scene_maps[i],
            self.rows.observations[i],
            self.config,
            self.protocol,
        )


#: Keys the scorer and the aggregation use for their own values beside the metrics.
RESERVED_KEYS = frozenset({"progress", "multiplier", "pdm_score", "score", "count"})

#: A per-proposal metric function: (P,) float64 values in [0, 1] from a `ProposalContext`.
ProposalMetric = Callable[[ProposalContext], np.ndarray]


@dataclass(frozen=True)
class Metric:
    """One metric of one or more protocols: its key, column, role in the score and how it is computed."""

    key: str
    """Lower-case name in metric dicts and aggregates, e.g. ``"ttc"``."""
    column: str
    """Header in results tables and the root app's metric names, e.g. ``"TTC"``."""
    role: Role
    """Multiplier or weighted term."""
    protocols: frozenset[Protocol]
    """The protocols that score it (a metric whose role or function differs per protocol gets one row
    per protocol, e.g. DDC: a v2 multiplier, a weight-0 term in v1)."""
    stage: Stage = Stage.PROPOSAL
    """When it is computed; every stage but PROPOSAL is built into the scorer (one row each at most)."""
    compute: ProposalMetric | None = None
    """The function computing it for PROPOSAL rows (a module-level function, so configs pickle to
    worker processes); None for the other stages."""
    weight: float = 0.0
    """Weight in the average (WEIGHTED rows; NAVSIM `PDMScorerConfig`: EP 5, TTC 5, LK 2, HC 2, EC 2,
    v1 C 2)."""
    human_filtered: bool = False
    """NAVSIM v2's false-positive filter may reset it to 1 when the human scores it 0 (the filter runs
    for EPDMS only)."""
    in_table: bool = True
    """Whether it is a results-table column and aggregated; False keeps it in the per-token metrics only."""

    def __post_init__(self) -> None:
        where = f"Metric {self.key!r}"
        # Plain strings and sets are accepted and normalised, so rows hash and compare by value.
        object.__setattr__(self, "role", Role(self.role))
        object.__setattr__(self, "stage", Stage(self.stage))
        object.__setattr__(self, "protocols", frozenset(Protocol(p) for p in self.protocols))
        if not self.key.isidentifier() or self.key != self.key.lower():
            raise ValueError(f"{where}: key must be a lower-case identifier")
        if self.key in RESERVED_KEYS:
            raise ValueError(
                f"{where}: the key is reserved for the scorer's own values {sorted(RESERVED_KEYS)}"
            )
        if not self.column:
            raise ValueError(f"{where}: empty column name")
        if not self.protocols:
            raise ValueError(f"{where}: no protocol scores it")
        if (self.stage == Stage.PROPOSAL) != (self.compute is not None):
            raise ValueError(f"{where}: PROPOSAL rows need `compute`, other stages must leave it None")
        if self.role == Role.MULTIPLIER and (self.weight != 0.0 or self.stage != Stage.PROPOSAL):
            raise ValueError(f"{where}: a multiplier is a PROPOSAL metric with weight 0")
        if self.role == Role.WEIGHTED and not self.weight >= 0.0:
            raise ValueError(f"{where}: weight must be >= 0, got {self.weight!r}")
        if self.human_filtered and Protocol.EPDMS not in self.protocols:
            raise ValueError(f"{where}: the human filter exists in EPDMS only")
        if self.human_filtered and self.stage == Stage.FRAME_PAIR:
            raise ValueError(
                f"{where}: the human has no partner frame, so a FRAME_PAIR metric cannot be filtered"
            )


#: Header of each protocol's final score column.
SCORE_COLUMNS: Mapping[Protocol, str] = {Protocol.EPDMS: "EPDMS", Protocol.PDMS: "PDMS"}


@dataclass(frozen=True)
class MetricSet:
    """The rows scored; per protocol, keys and columns are unique."""

    metrics: tuple[Metric, ...]
    """Rows in column order."""

    def __post_init__(self) -> None:
        # The per-protocol rows, looked up for every scored scene: computed once (not a field, so
        # equality, hashing and the reference settings key see only `metrics`).
        by_protocol = {p: tuple(m for m in self.metrics if p in m.protocols) for p in Protocol}
        object.__setattr__(self, "_by_protocol", by_protocol)
        for p in Protocol:
            rows = self.of(p)
            if not rows:
                continue
            for what, values in (("key", [m.key for m in rows]), ("column", [m.column for m in rows])):
                dup = sorted({v for v in values if values.count(v) > 1})
                if dup:
                    raise ValueError(f"MetricSet: {p.value} has {what} {dup[0]!r} twice")
            if SCORE_COLUMNS[p] in [m.column for m in rows]:
                raise ValueError(f"MetricSet: column {SCORE_COLUMNS[p]!r} is the {p.value} score column")
            for stage in (Stage.PROGRESS, Stage.HISTORY, Stage.FRAME_PAIR):
                if sum(m.stage == stage for m in rows) > 1:
                    raise ValueError(f"MetricSet: {p.value} has more than one {stage.value} metric")
            if not any(m.role == Role.WEIGHTED and m.weight > 0 for m in rows):
                raise ValueError(f"MetricSet: {p.value} has no weighted metric with a positive weight")

    def of(self, protocol: Protocol) -> tuple[Metric, ...]:
        """The rows `protocol` scores, in column order."""
        return self._by_protocol[Protocol(protocol)]  # type: ignore[attr-defined]

    def stage_row(self, protocol: Protocol, stage: Stage) -> Metric | None:
        """The protocol's row computed at `stage` (PROGRESS, HISTORY, FRAME_PAIR), if it has one."""
        return next((m for m in self.of(protocol) if m.stage == stage), None)

    def scene_keys(self, protocol: Protocol) -> tuple[str, ...]:
        """Keys a scene's score carries before frame pairing (every row but the FRAME_PAIR one)."""
        return tuple(m.key for m in self.of(protocol) if m.stage != Stage.FRAME_PAIR)

    def table(self, protocol: Protocol) -> tuple[Metric, ...]:
        """The rows shown as results columns and aggregated, in column order."""
        return tuple(m for m in self.of(protocol) if m.in_table)

    def columns(self, protocol: Protocol) -> tuple[str, ...]:
        """Results columns: the table rows' columns, then the score column (e.g. ``... "EC", "EPDMS"``)."""
        return tuple(m.column for m in self.table(protocol)) + (SCORE_COLUMNS[protocol],)

    def human_filtered(self, protocol: Protocol) -> tuple[str, ...]:
        """Keys the human filter applies to."""
        return tuple(m.key for m in self.of(protocol) if m.human_filtered)

    def all_columns(self) -> tuple[str, ...]:
        """Every column any protocol reports, score columns included (EPDMS's first, then the rest)."""
        out: list[str] = []
        for p in (Protocol.EPDMS, *[q for q in Protocol if q != Protocol.EPDMS]):
            out += [c for c in self.columns(p) if c not in out]
        return tuple(out)

    def with_metric(self, metric: Metric) -> MetricSet:
        """This set with `metric` appended (ValueError if its key or column clashes)."""
        return MetricSet(self.metrics + (metric,))

    def multiplier(self, m: Mapping[str, np.ndarray], protocol: Protocol) -> np.ndarray:
        """Product of the multiplier rows' values, in row order."""
        out: np.ndarray | float = 1.0
        for row in self.of(protocol):
            if row.role == Role.MULTIPLIER:
                out = out * np.asarray(m[row.key])
        return np.asarray(out)

    def weighted_average(self, m: Mapping[str, object], protocol: Protocol) -> np.ndarray:
        """Weighted average of the weighted rows, accumulated in row order. The FRAME_PAIR row drops out
        (weight and all) where it is absent or NaN: a token without a partner frame, or a proposal."""
        num: np.ndarray | float = 0.0
        den = 0.0
        for row in self.of(protocol):
            if row.role != Role.WEIGHTED:
                continue
            if row.stage == Stage.FRAME_PAIR:
                v = m.get(row.key)
                if v is None or np.isnan(v):  # type: ignore[arg-type]
                    continue
            num = num + row.weight * np.asarray(m[row.key])
            den += row.weight
        return np.asarray(num) / den

    def score(self, m: Mapping[str, object], protocol: Protocol) -> np.ndarray:
        """The protocol's score: multiplier times weighted average."""
        return self.multiplier(m, protocol) * self.weighted_average(m, protocol)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------------------------------
# The built-in per-proposal metrics (NAVSIM PDMScorer, epdms-spec.md §5), bound to their functions.


def _nc(ctx: ProposalContext) -> np.ndarray:
    return no_at_fault_collision(ctx.geometry, ctx.flags, ctx.observation, ctx.config)


def _dac(ctx: ProposalContext) -> np.ndarray:
    return drivable_area_compliance(ctx.flags)


def _ddc_v2(ctx: ProposalContext) -> np.ndarray:
    # v2 ignores steps inside intersections (NAVSIM main); v1.1 does not.
    return driving_direction_compliance(ctx.geometry, ctx.flags, ctx.config, exclude_intersections=True)


def _ddc_v1(ctx: ProposalContext) -> np.ndarray:
    return driving_direction_compliance(ctx.geometry, ctx.flags, ctx.config, exclude_intersections=False)


def _tlc(ctx: ProposalContext) -> np.ndarray:
    return traffic_light_compliance(ctx.geometry, ctx.observation)


def _ttc(ctx: ProposalContext) -> np.ndarray:
    return time_to_collision(ctx.geometry, ctx.flags, ctx.observation, ctx.config)


def _lk(ctx: ProposalContext) -> np.ndarray:
    return lane_keeping(ctx.geometry, ctx.flags, ctx.scene_map, ctx.config)


def _c(ctx: ProposalContext) -> np.ndarray:
    return comfort_v1(ctx.states, ctx.config.simulator.dt)


def _nc_batch(b: ProposalBatch) -> np.ndarray:
    return no_at_fault_collision_batch(b.geometry, b.flags, b.rows, b.config)


def _dac_batch(b: ProposalBatch) -> np.ndarray:
    return drivable_area_compliance(b.flags)


def _ddc_v2_batch(b: ProposalBatch) -> np.ndarray:
    return driving_direction_compliance(b.geometry, b.flags, b.config, exclude_intersections=True)


def _ddc_v1_batch(b: ProposalBatch) -> np.ndarray:
    return driving_direction_compliance(b.geometry, b.flags, b.config, exclude_intersections=False)


def _tlc_batch(b: ProposalBatch) -> np.ndarray:
    return traffic_light_compliance_batch(b.geometry, b.rows)


def _ttc_batch(b: ProposalBatch) -> np.ndarray:
    return time_to_collision_batch(b.geometry, b.flags, b.rows, b.config)


def _lk_batch(b: ProposalBatch) -> np.ndarray:
    return lane_keeping_batch(b.geometry, b.flags, b.scene_maps, b.rows.scene_of, b.config)


def _c_batch(b: ProposalBatch) -> np.ndarray:
    return comfort_v1(b.states, b.config.simulator.dt)  # row by row: scenes do not interact


#: The built-in per-proposal functions and their whole-batch equivalents (the same values row by row;
#: tests/eval/test_scoring_golden.py); a row whose function is not here is computed scene by scene.
_BATCHED: Mapping[ProposalMetric, Callable[[ProposalBatch], np.ndarray]] = {
    _nc: _nc_batch,
    _dac: _dac_batch,
    _ddc_v2: _ddc_v2_batch,
    _ddc_v1: _ddc_v1_batch,
    _tlc: _tlc_batch,
    _ttc: _ttc_batch,
    _lk: _lk_batch,
    _c: _c_batch,
}


def batched_metric(compute: ProposalMetric) -> Callable[[ProposalBatch], np.ndarray] | None:
    """The whole-batch form of a built-in per-proposal function, None for any other function."""
    return _BATCHED.get(compute)


_BOTH = frozenset(Protocol)
_V2 = frozenset({Protocol.EPDMS})
_V1 = frozenset({Protocol.PDMS})
_M, _W = Role.MULTIPLIER, Role.WEIGHTED

#: NAVSIM's metrics: EPDMS (v2) = NC DAC DDC TLC x (5 EP + 5 TTC + 2 LK + 2 HC + 2 EC) / 16;
#: PDMS (v1) = NC DAC x (5 EP + 5 TTC + 2 C + 0 DDC) / 12, DDC kept per token but not tabled.
#: The human filter (NAVSIM #151, EPDMS only) covers every v2 metric but EC; for EP and HC it is vacuous
#: (the human scored alone has EP = HC = 1) but stated as NAVSIM states it.
DEFAULT_METRICS = MetricSet(
    (
        Metric("nc", "NC", _M, _BOTH, compute=_nc, human_filtered=True),
        Metric("dac", "DAC", _M, _BOTH, compute=_dac, human_filtered=True),
        Metric("ddc", "DDC", _M, _V2, compute=_ddc_v2, human_filtered=True),
        Metric("tlc", "TLC", _M, _V2, compute=_tlc, human_filtered=True),
        Metric("ep", "EP", _W, _BOTH, stage=Stage.PROGRESS, weight=5.0, human_filtered=True),
        Metric("ttc", "TTC", _W, _BOTH, compute=_ttc, weight=5.0, human_filtered=True),
        Metric("lk", "LK", _W, _V2, compute=_lk, weight=2.0, human_filtered=True),
        Metric("hc", "HC", _W, _V2, stage=Stage.HISTORY, weight=2.0, human_filtered=True),
        Metric("ec", "EC", _W, _V2, stage=Stage.FRAME_PAIR, weight=2.0),
        Metric("c", "C", _W, _V1, compute=_c, weight=2.0),
        Metric("ddc", "DDC", _W, _V1, compute=_ddc_v1, weight=0.0, in_table=False),
    )
)
