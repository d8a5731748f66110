"""The evaluation API: score predictions (or a baseline agent) on many scenes, then aggregate.

`score_scenes` evaluates every predicted token (in worker processes if asked), pairs frames for EC
and aggregates one-stage (navtest: mean over tokens, EC dropped from a token's weights when it has no
previous frame) or two-stage (navhard / navsafe: Gaussian stage-2 weights, G = (S1 S2 + S1' S2') / 2).
"""

from __future__ import annotations

import math
import sys
import time
import weakref
from collections import defaultdict
from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from superad_eval.agents import Agent, make_agent
from superad_eval.comfort import extended_comfort, extended_comfort_batch
from superad_eval.config import EvaluationSettings, Protocol, ScorerConfig
from superad_eval.metric_set import DEFAULT_METRICS, MetricSet, Stage
from superad_eval.reference_key import reference_settings_key, scoring_settings_key
from superad_eval.results import ResultsTable, stack_rows
from superad_eval.scene_evaluator import SceneEvaluator, SceneScore, evaluate_batch, plan_pdm_closed_batch
from superad_eval.types import PDMReference, ScoringScene, Trajectory

#: Splits scored with the two-stage pseudo-closed-loop aggregation.
TWO_STAGE_SPLITS = frozenset({"navhard", "navhard_two_stage", "navsafe_two_stage", "warmup_two_stage"})
#: Scenes simulated together in one batch (per worker task).
BATCH_SCENES = 32
#: Largest frame gap NAVSIM pairs for one-stage EC, s.
EC_MAX_GAP = 0.55


@dataclass(frozen=True)
class TokenResult:
    """Final per-token row: sub-metrics, EC and the score."""

    token: str
    """Scene token."""
    log_name: str
    """Log of the scene."""
    scenario_type: str
    """Scenario tag."""
    stage: int
    """1 or 2."""
    metrics: dict[str, float]
    """Sub-metrics (after the human filter) keyed by metric key; v2 includes 'ec' (NaN when unpaired)."""
    score: float
    """EPDMS (v2) or PDMS (v1) of the token."""
    raw: SceneScore = field(repr=False)
    """The per-scene outcome (simulated states, endpoint, unfiltered metrics)."""


@dataclass(frozen=True)
class EvaluationResult:
    """Per-token rows and aggregates of one evaluation."""

    protocol: Protocol
    """Protocol scored."""
    tokens: dict[str, TokenResult]
    """Per-token results, in scoring order."""
    aggregate: dict[str, float]
    """Headline figures: the mean of each table metric (by metric key, e.g. 'nc'), 'score' and 'count'."""
    by_scenario: dict[str, dict[str, float]]
    """The same aggregate per scenario type (one-stage: over tokens; two-stage: over groups)."""
    two_stage: dict[str, dict[str, float]] | None = None
    """Two-stage only: 'stage_one', 'stage_two' and 'combined' rows."""
    metric_set: MetricSet = DEFAULT_METRICS
    """The metrics scored (their keys and columns name the aggregates and table columns)."""
    units: dict[str, dict[str, float]] = field(default_factory=dict)
    """The independent test units the aggregate averages, keyed by unit id: one-stage, every token (id =
    token); two-stage, every group (id = its stage-1 token ``orig``, row = the group's combined
    G = (S1 S2 + S1' S2') / 2). Each row holds the table metric keys and 'score'; ``aggregate`` is their
    NaN-skipping mean, so a bootstrap over test units resamples these rows (a group as one unit)."""

    @property
    def score(self) -> float:
        """The headline EPDMS / PDMS."""
        return self.aggregate["score"]

    def columns(self) -> tuple[str, ...]:
        """The paper's columns for this protocol, the score's last (e.g. ``("NC", ..., "EC", "EPDMS")``)."""
        return self.metric_set.columns(self.protocol)

    def headline(self) -> dict[str, float]:
        """The aggregate under the column names, e.g. ``{"NC": 0.97, ..., "EPDMS": 0.71}``."""
        out = {
            m.column: float(self.aggregate.get(m.key, math.nan)) for m in self.metric_set.table(self.protocol)
        }
        out[self.columns()[-1]] = float(self.score)
        return out

    def unit_table(self) -> ResultsTable:
        """One row per test unit (see ``units``): 'unit', then the paper's columns (score last)."""
        cols = ("unit",) + self.columns()
        table = self.metric_set.table(self.protocol)
        rows = []
        for unit, values in self.units.items():
            row: dict[str, object] = {"unit": unit}
            row.update({m.column: values.get(m.key, math.nan) for m in table})
            row[self.columns()[-1]] = values["score"]
            rows.append(row)
        return stack_rows(cols, rows)  # type: ignore[arg-type]

    def per_scene_table(self) -> ResultsTable:
        """One row per token: token, log, scenario, stage, every sub-metric and the score."""
        cols = ("token", "log_name", "scenario_type", "stage") + self.columns()
        table = self.metric_set.table(self.protocol)
        rows = []
        for r in self.tokens.values():
            row: dict[str, object] = {
                "token": r.token,
                "log_name": r.log_name,
                "scenario_type": r.scenario_type,
                "stage": r.stage,
            }
            row.update({m.column: r.metrics.get(m.key, math.nan) for m in table})
            row[self.columns()[-1]] = r.score
            rows.append(row)
        return stack_rows(cols, rows)  # type: ignore[arg-type]

    def summary_table(self) -> ResultsTable:
        """Aggregate rows: 'all', two-stage rows if any, then one per scenario type."""
        cols = ("subset", "count") + self.columns()
        table = self.metric_set.table(self.protocol)

        def row(name: str, agg: Mapping[str, float]) -> dict[str, object]:
            d: dict[str, object] = {"subset": name, "count": int(agg.get("count", math.nan))}
            d.update({m.column: agg.get(m.key, math.nan) for m in table})
            d[self.columns()[-1]] = agg["score"]
            return d

        rows = [row("all", self.aggregate)]
        if self.two_stage:
            rows += [row(k, v) for k, v in self.two_stage.items()]
        rows += [row(f"scenario:{k}", v) for k, v in sorted(self.by_scenario.items())]
        return stack_rows(cols, rows)  # type: ignore[arg-type]


# ----------------------------------------------------------------------------------------------------
# Per-scene work (runs in workers)


#: One scene to score: the scene, the trajectory (None: the agent plans it) and the human's own metrics of
#: an earlier call with the same settings (None: not known yet, the evaluator computes them).
_Job = tuple[ScoringScene, Trajectory | None, dict[str, float] | None]


def _score_job(args: tuple[list[_Job], Agent | None, EvaluationSettings]) -> list[SceneScore]:
    """Score one chunk: each job's trajectory, or where it is None the agent's plan."""
    jobs, agent, settings = args
    evs = [
        SceneEvaluator(scene, settings.protocol, settings.human_filter, settings.scorer, settings.pdm_closed)
        for scene, _, _ in jobs
    ]
    ref_key = reference_settings_key(settings.scorer, settings.pdm_closed)
    for ev, (_, _, human) in zip(evs, jobs):
        ev.__dict__["reference_key"] = ref_key  # the cached_property's slot: one key for the chunk
        if human is not None:
            ev.give_human_metrics(human)
    plan_pdm_closed_batch(evs)
    trajs = []
    for ev, (_, traj, _) in zip(evs, jobs):
        if traj is None:
            if agent is None:
                raise ValueError(f"scene {ev.scene.token!r}: no trajectory and no agent to plan one")
            traj = _agent_plan(agent, ev)
        trajs.append(traj)
    return evaluate_batch(evs, trajs)


def _agent_plan(agent: Agent, evaluator: SceneEvaluator) -> Trajectory:
    traj = agent.plan_scored(evaluator)
    if not isinstance(traj, Trajectory):
        raise TypeError(
            f"agent {agent.name!r} returned {type(traj).__name__} for scene {evaluator.scene.token!r}, "
            "not a Trajectory"
        )
    return traj


class _Progress:
    """A one-line stderr progress report (tqdm is not a dependency of superad-eval)."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled, self.done, self.start, self.last = (
            total,
            enabled,
            0,
            time.perf_counter(),
            0.0,
        )

    def update(self, n: int) -> None:
        self.done += n
        now = time.perf_counter()
        if self.enabled and (now - self.last > 0.5 or self.done == self.total):
            rate = self.done / max(now - self.start, 1e-9)
            sys.stderr.write(f"\rsuperad-eval: scored {self.done}/{self.total} scenes ({rate:.1f}/s)")
            if self.done == self.total:
                sys.stderr.write("\n")
            sys.stderr.flush()
            self.last = now


#: PDM-Closed references planned by earlier calls, per scene object and settings. The reference is a
#: pure function of (scene, scorer config, planner config), so repeated evaluations of the same scenes
#: (validation every epoch) plan it once; scenes are held weakly, so dropping them frees the entry.
_REFERENCE_MEMO: weakref.WeakKeyDictionary[ScoringScene, dict[tuple[object, ...], np.ndarray]] = (
    weakref.WeakKeyDictionary()
)


#: The human trajectory's own sub-metrics (the human filter's reference) from earlier calls, per scene
#: object and full settings. They are a pure function of both and, under reactive traffic, cost a traffic
#: simulation of their own (a fifth of a two-stage navhard scoring), so repeated evaluations of the same
#: scenes (inference draws, sweep cells in one worker, validation epochs) compute them once.
_HUMAN_MEMO: weakref.WeakKeyDictionary[ScoringScene, dict[str, dict[str, float]]] = (
    weakref.WeakKeyDictionary()
)


def _human_memo_key(settings: EvaluationSettings) -> str:
    # Every scorer field counts here, the traffic policy included: the human is scored in its own traffic.
    scorer_key = scoring_settings_key(settings.scorer, settings.pdm_closed)
    return f"{scorer_key}|{settings.protocol.value}|{settings.human_filter}"


def _memo_key(reference_key: str) -> tuple[object, ...]:
    # The settings key leaves out the traffic policy: reactive and log-replay runs share one reference.
    return (reference_key,)


def _usable_reference(scene: ScoringScene, settings: EvaluationSettings, key: str | None = None) -> bool:
    """Whether the scene's stored reference was planned with these settings, whose
    `reference_settings_key` callers looping over scenes pass as `key` (hashing the configs for its
    cache costs more than the comparison)."""
    ref = scene.pdm_reference
    if key is None:
        key = reference_settings_key(settings.scorer, settings.pdm_closed)
    return ref is not None and ref.settings_key == key


def _with_memoised_reference(scene: ScoringScene, settings: EvaluationSettings, key: str) -> ScoringScene:
    if settings.protocol != Protocol.EPDMS or _usable_reference(scene, settings, key):
        return scene
    poses = _REFERENCE_MEMO.get(scene, {}).get(_memo_key(key))
    return scene if poses is None else replace(scene, pdm_reference=_reference(poses, settings))


def _reference(poses: np.ndarray, settings: EvaluationSettings) -> PDMReference:
    key = reference_settings_key(settings.scorer, settings.pdm_closed)
    return PDMReference(poses, settings.scorer.mode.value, key)


def _remember_references(
    jobs: list[tuple[ScoringScene, Trajectory | None]], scores: list[SceneScore], settings: EvaluationSettings
) -> None:
    if settings.protocol != Protocol.EPDMS:
        return
    key = reference_settings_key(settings.scorer, settings.pdm_closed)
    for (scene, _), sc in zip(jobs, scores):
        if not _usable_reference(scene, settings, key) and sc.pdm_closed_poses is not None:
            _REFERENCE_MEMO.setdefault(scene, {})[_memo_key(key)] = sc.pdm_closed_poses


def _run_jobs(
    jobs: list[tuple[ScoringScene, Trajectory | None]],
    agent: Agent | None,
    settings: EvaluationSettings,
    workers: int,
    progress: bool,
) -> list[SceneScore]:
    """Score every job; PDM-Closed references and the human's metrics of earlier calls on the same scene
    objects are reused."""
    key = _human_memo_key(settings)
    ref_key = reference_settings_key(settings.scorer, settings.pdm_closed)
    prepared: list[_Job] = [
        (_with_memoised_reference(scene, settings, ref_key), traj, _HUMAN_MEMO.get(scene, {}).get(key))
        for scene, traj in jobs
    ]
    scores = _score_all(prepared, agent, settings, workers, progress)
    _remember_references(jobs, scores, settings)
    for (scene, _), sc in zip(jobs, scores):
        if sc.human_metrics is not None:
            _HUMAN_MEMO.setdefault(scene, {})[key] = dict(sc.human_metrics)
    return scores


def _score_all(
    jobs: list[_Job],
    agent: Agent | None,
    settings: EvaluationSettings,
    workers: int,
    progress: bool,
) -> list[SceneScore]:
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    bar = _Progress(len(jobs), progress)
    # Scenes are scored in chunks so their simulations share one batch (see evaluate_batch).
    chunk = max(1, min(BATCH_SCENES, -(-len(jobs) // workers)))
    chunks = [jobs[i : i + chunk] for i in range(0, len(jobs), chunk)]
    if workers == 1 or len(chunks) <= 1:
        out = []
        for c in chunks:
            out.extend(_score_job((c, agent, settings)))
            bar.update(len(c))
        return out
    out = []
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for res in pool.map(_score_job, [(c, agent, settings) for c in chunks]):
            out.extend(res)
            bar.update(len(res))
    return out


# ----------------------------------------------------------------------------------------------------
# Aggregation


def _token_score(metrics: Mapping[str, float], settings: EvaluationSettings) -> float:
    return float(settings.scorer.metric_set.score(metrics, settings.protocol))


def _table_keys(settings: EvaluationSettings) -> list[str]:
    """Keys aggregated over tokens / groups: the table metrics and 'score'."""
    return [m.key for m in settings.scorer.metric_set.table(settings.protocol)] + ["score"]


def _ec(now: SceneScore, prev: SceneScore, gap: float, settings: EvaluationSettings) -> float:
    return extended_comfort(now.states, prev.states, gap, settings.scorer.simulator.dt)


def _mean_rows(rows: Sequence[Mapping[str, float]], keys: Sequence[str]) -> dict[str, float]:
    out: dict[str, float] = {"count": float(len(rows))}
    # One (rows, keys) table instead of an array per key; each mean still reduces one contiguous
    # 1-D array of that key's non-NaN values in row order (boolean indexing copies the column).
    table = np.array([[r.get(k, math.nan) for k in keys] for r in rows], dtype=float).reshape(
        len(rows), len(keys)
    )
    for c, k in enumerate(keys):
        col = table[:, c]
        vals = col[~np.isnan(col)]
        out[k] = float(vals.mean()) if len(vals) else math.nan
    return out


def stage_two_weights(endpoint: np.ndarray, starts: np.ndarray, sigma_squared: float = 0.1) -> np.ndarray:
    """NAVSIM's Gaussian weights (K,) of stage-2 scenes starting at `starts` (K, 2) given the stage-1 plan
    endpoint (2,): exp(-d^2 / (2 sigma^2)) normalised; uniform if their sum is ~0 or NaN."""
    d2 = np.sum((np.asarray(starts) - np.asarray(endpoint)[None]) ** 2, axis=1)
    w = np.exp(-d2 / (2.0 * sigma_squared))
    total = w.sum()
    if np.isnan(total) or np.isclose(total, 0.0, atol=1e-8):
        return np.full(len(w), 1.0 / len(w))
    return w / total


def _one_stage(
    scenes: Mapping[str, ScoringScene], scores: list[SceneScore], settings: EvaluationSettings
) -> dict[str, TokenResult]:
    by_token = {s.token: s for s in scores}
    ec: dict[str, float] = {t: math.nan for t in by_token}
    if settings.scorer.metric_set.stage_row(settings.protocol, Stage.FRAME_PAIR) is not None:
        logs: dict[str, list[str]] = defaultdict(list)
        for t in by_token:
            if scenes[t].stage == 1:
                logs[scenes[t].log_name].append(t)
        pairs: list[tuple[str, str, float]] = []
        for toks in logs.values():
            toks.sort(key=lambda t: scenes[t].timestamp_s)
            for prev, now in zip(toks, toks[1:]):
                gap = scenes[now].timestamp_s - scenes[prev].timestamp_s
                # NAVSIM pairs |gap| <= 0.55 s and then asserts 0 < gap < 0.55; exactly 0.55 is left unpaired.
                if 0.0 < gap < EC_MAX_GAP:
                    pairs.append((now, prev, gap))
        ec.update(_ec_pairs(by_token, pairs, settings))
    return _finalise(scenes, by_token, ec, settings)


def _ec_pairs(
    by_token: Mapping[str, SceneScore], pairs: Sequence[tuple[str, str, float]], settings: EvaluationSettings
) -> dict[str, float]:
    """EC of every (now, prev, gap) pair, keyed by the now token: one `extended_comfort_batch` call for
    all pairs (each pair gets the floats of its own `_ec`)."""
    if not pairs:
        return {}
    now = np.stack([by_token[a].states for a, _, _ in pairs])
    prev = np.stack([by_token[b].states for _, b, _ in pairs])
    gaps = np.array([g for _, _, g in pairs])
    got = extended_comfort_batch(now, prev, gaps, settings.scorer.simulator.dt)
    return {a: float(v) for (a, _, _), v in zip(pairs, got.tolist())}


def _finalise(
    scenes: Mapping[str, ScoringScene],
    by_token: Mapping[str, SceneScore],
    ec: Mapping[str, float],
    settings: EvaluationSettings,
) -> dict[str, TokenResult]:
    pair = settings.scorer.metric_set.stage_row(settings.protocol, Stage.FRAME_PAIR)
    out = {}
    for t, s in by_token.items():
        m = dict(s.metrics)
        if pair is not None:
            m[pair.key] = ec[t]
        sc = scenes[t]
        out[t] = TokenResult(t, sc.log_name, sc.scenario_type, sc.stage, m, _token_score(m, settings), s)
    return out


@dataclass(frozen=True)
class TwoStageGroup:
    """One navhard group: stage-1 (orig, prev) and the stage-2 scenes that follow their plans."""

    orig: str
    """Stage-1 token at t = 0."""
    prev: str
    """Stage-1 token 0.5 s earlier ('' if it was not scored)."""
    pairs: tuple[tuple[str, str], ...]
    """(stage-2 token following orig, stage-2 token following prev) pairs (NAVSIM's layout)."""
    now_only: tuple[str, ...] = ()
    """Stage-2 tokens following orig without a paired stage-2 scene on the prev side."""

    @property
    def now_side(self) -> tuple[str, ...]:
        """Every stage-2 token following orig."""
        return tuple(p[0] for p in self.pairs) + self.now_only

    @property
    def prev_side(self) -> tuple[str, ...]:
        """Every stage-2 token following prev."""
        return tuple(p[1] for p in self.pairs)


def two_stage_groups(scenes: Mapping[str, ScoringScene], tokens: Sequence[str]) -> list[TwoStageGroup]:
    """Groups rebuilt from scene links, one per stage-1 token that stage-2 scenes follow.

    A stage-2 scene S (parent orig) whose `previous_token` S' (stage 2, parent prev) is also scored
    forms the pair (S, S'), and orig.previous_token must then be prev; a stage-2 scene without such a
    partner joins its parent's group on the now side only.
    """
    scored = set(tokens)
    pairs: dict[str, list[tuple[str, str]]] = defaultdict(list)
    singles: dict[str, list[str]] = defaultdict(list)
    for t in tokens:
        s = scenes[t]
        if s.stage != 2:
            continue
        if s.previous_token and s.previous_token in scored:
            sp = scenes[s.previous_token]
            if sp.stage != 2:
                raise ValueError(
                    f"scene {t!r}: previous_token {sp.token!r} of a stage-2 scene is not stage 2"
                )
            if s.parent_token in scenes and scenes[s.parent_token].previous_token != sp.parent_token:
                raise ValueError(
                    f"scene {t!r}: its parent {s.parent_token!r} has previous_token "
                    f"{scenes[s.parent_token].previous_token!r}, but the paired stage-2 scene {sp.token!r} "
                    f"follows {sp.parent_token!r}"
                )
            pairs[s.parent_token].append((t, sp.token))
        else:
            singles[s.parent_token].append(t)
    # Stage-2 scenes that are the prev partner of a pair are not singles of their own parent.
    partners = {p[1] for v in pairs.values() for p in v}
    groups = []
    heads = [o for o in set(pairs) | set(singles) if o in scored]
    for orig in sorted(heads, key=lambda o: (scenes[o].log_name, scenes[o].timestamp_s, o)):
        prev = scenes[orig].previous_token if scenes[orig].previous_token in scored else ""
        now_only = tuple(t for t in singles.get(orig, ()) if t not in partners)
        groups.append(TwoStageGroup(orig, prev, tuple(pairs.get(orig, ())), now_only))
    return [g for g in groups if g.now_side]


def _two_stage(
    scenes: Mapping[str, ScoringScene], scores: list[SceneScore], settings: EvaluationSettings
) -> tuple[
    dict[str, TokenResult],
    dict[str, dict[str, float]],
    dict[str, dict[str, float]],
    dict[str, dict[str, float]],
]:
    by_token = {s.token: s for s in scores}
    groups = two_stage_groups(scenes, list(by_token))
    if not groups:
        raise ValueError(
            "two-stage aggregation: no scored stage-1 token has scored stage-2 scenes following it"
        )
    ec: dict[str, float] = {t: math.nan for t in by_token}
    has_ec = settings.scorer.metric_set.stage_row(settings.protocol, Stage.FRAME_PAIR) is not None

    def pair_ec(now: str, prev: str) -> None:
        gap = scenes[now].timestamp_s - scenes[prev].timestamp_s
        if not 0.0 < gap < EC_MAX_GAP:
            raise ValueError(
                f"two-stage EC: tokens {now!r} and {prev!r} are {gap:.3f} s apart, not in (0, 0.55)"
            )
        ec[now] = ec[prev] = _ec(by_token[now], by_token[prev], gap, settings) if has_ec else math.nan

    for g in groups:
        if g.prev:
            pair_ec(g.orig, g.prev)
        for now, prev in g.pairs:
            pair_ec(now, prev)
    tokens = _finalise(scenes, by_token, ec, settings)
    keys = _table_keys(settings)

    def vec(t: str) -> dict[str, float]:
        return {**tokens[t].metrics, "score": tokens[t].score}

    def side(head: str, members: Sequence[str]) -> tuple[dict[str, float], dict[str, float]]:
        starts = np.array([scenes[m].ego_state[:2] for m in members])
        w = stage_two_weights(by_token[head].endpoint, starts, settings.scorer.ec_sigma_squared)
        return vec(head), {k: float(sum(wi * vec(m)[k] for wi, m in zip(w, members))) for k in keys}

    s1_rows, s2_rows, combined = [], [], []
    units: dict[str, dict[str, float]] = {}
    by_type: dict[str, list[dict[str, float]]] = defaultdict(list)
    half = 0
    for g in groups:
        sides = [side(g.orig, g.now_side)]
        if g.prev and g.prev_side:
            sides.append(side(g.prev, g.prev_side))
        else:
            half += 1
        s1_rows += [s1 for s1, _ in sides]
        s2_rows += [s2 for _, s2 in sides]
        # NAVSIM: G = (S1 S2 + S1' S2') / 2; a group with no prev-side stage-2 scenes has only S1 S2.
        row = {k: sum(s1[k] * s2[k] for s1, s2 in sides) / len(sides) for k in keys}
        combined.append(row)
        units[g.orig] = row
        by_type[scenes[g.orig].scenario_type].append(row)
    summary = {
        "stage_one": _mean_rows(s1_rows, keys),
        "stage_two": _mean_rows(s2_rows, keys),
        "combined": _mean_rows(combined, keys),
    }
    summary["combined"]["groups_without_prev_side"] = float(half)
    return tokens, summary, {k: _mean_rows(v, keys) for k, v in by_type.items()}, units


def _aggregate(
    scenes: Mapping[str, ScoringScene],
    scores: list[SceneScore],
    settings: EvaluationSettings,
    two_stage: bool,
) -> EvaluationResult:
    keys = _table_keys(settings)
    metric_set = settings.scorer.metric_set
    if two_stage:
        tokens, summary, by_type, units = _two_stage(scenes, scores, settings)
        return EvaluationResult(
            settings.protocol, tokens, summary["combined"], by_type, summary, metric_set, units
        )
    tokens = _one_stage(scenes, scores, settings)
    rows = [{**r.metrics, "score": r.score} for r in tokens.values()]
    by_type: dict[str, list[dict[str, float]]] = defaultdict(list)
    for r in tokens.values():
        by_type[r.scenario_type].append({**r.metrics, "score": r.score})
    return EvaluationResult(
        settings.protocol,
        tokens,
        _mean_rows(rows, keys),
        {k: _mean_rows(v, keys) for k, v in by_type.items()},
        metric_set=metric_set,
        units={r.token: {**r.metrics, "score": r.score} for r in tokens.values()},
    )


def _reference_job(args: tuple[list[ScoringScene], EvaluationSettings]) -> list[np.ndarray]:
    scenes, settings = args
    return [
        SceneEvaluator(s, Protocol.EPDMS, False, settings.scorer, settings.pdm_closed).pdm_closed_poses
        for s in scenes
    ]


def attach_pdm_references(
    scenes: Mapping[str, ScoringScene], *, workers: int = 1, config: ScorerConfig | None = None
) -> dict[str, ScoringScene]:
    """The scenes with their PDM-Closed EPDMS reference planned once and stored in `pdm_reference`,
    tagged with `config`'s mode and settings key.

    Scoring such scenes with the same settings skips planning (NAVSIM likewise plans PDM-Closed at
    metric-caching time); scoring them in another mode or with other constants replans. A scenes cache
    can store them via `save_scoring_scenes`. A reference already planned with these settings is kept;
    one planned with other settings is replaced.
    """
    settings = EvaluationSettings(scorer=config or ScorerConfig())
    key = reference_settings_key(settings.scorer, settings.pdm_closed)
    items = [s for s in scenes.values() if not _usable_reference(s, settings, key)]
    if workers > 1 and len(items) > 1:
        chunk = max(1, len(items) // (4 * workers))
        parts = [items[i : i + chunk] for i in range(0, len(items), chunk)]
        with ProcessPoolExecutor(max_workers=workers) as pool:
            refs = [r for rs in pool.map(_reference_job, [(c, settings) for c in parts]) for r in rs]
    else:
        refs = _reference_job((items, settings))
    done = {s.token: replace(s, pdm_reference=_reference(r, settings)) for s, r in zip(items, refs)}
    return {t: done.get(t, s) for t, s in scenes.items()}


#: Splits whose aggregation follows the data: two-stage iff a stage-2 scene is scored. NAVSIM's navsafe is
#: two-stage, the procedural world's navsafe is one-stage (NHTSA scenarios without follow-ups).
DATA_DEFINED_SPLITS = frozenset({"navsafe"})


def _is_two_stage(split: str | None, scenes: Mapping[str, ScoringScene], tokens: Sequence[str]) -> bool:
    if split is None or split in DATA_DEFINED_SPLITS:
        return any(scenes[t].stage == 2 for t in tokens)
    return split in TWO_STAGE_SPLITS


def _settings(
    protocol: Protocol | str, human_filter: bool, config: ScorerConfig | None, two_stage: bool
) -> EvaluationSettings:
    """The evaluation's settings with the traffic policy resolved (AUTO: reactive for two-stage EPDMS)."""
    scorer = (config or ScorerConfig()).resolve_traffic(protocol, two_stage)
    return EvaluationSettings(Protocol(protocol), human_filter, scorer)


def score_scenes(
    scenes: Mapping[str, ScoringScene],
    predictions: Mapping[str, Trajectory | np.ndarray],
    *,
    protocol: Protocol | str = Protocol.EPDMS,
    workers: int = 1,
    human_filter: bool = True,
    split: str | None = None,
    config: ScorerConfig | None = None,
    progress: bool = False,
) -> EvaluationResult:
    """Score predicted trajectories (token -> 8 ego-frame poses) on their scenes.

    Every prediction token must be a scene token (ValueError naming the unknown ones); scenes without
    a prediction are not scored. `split` picks the aggregation (navhard: two-stage; None or navsafe:
    two-stage iff a stage-2 scene is scored; anything else: one-stage) and, with `config.traffic` AUTO
    (the default), the traffic: reactive IDM agents for a two-stage EPDMS evaluation, log replay
    otherwise (NAVSIM v2). `workers` > 1 scores in that many processes.
    """
    unknown = [t for t in predictions if t not in scenes]
    if unknown:
        raise ValueError(
            f"predictions for unknown scene tokens: {unknown[:10]}{' ...' if len(unknown) > 10 else ''}"
        )
    trajs: dict[str, Trajectory] = {}
    for t, p in predictions.items():
        try:
            trajs[t] = p if isinstance(p, Trajectory) else Trajectory.from_array(p)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"prediction for token {t!r}: {exc}") from exc
    two_stage = _is_two_stage(split, scenes, list(trajs))
    settings = _settings(protocol, human_filter, config, two_stage)
    jobs = [(scenes[t], trajs[t]) for t in trajs]
    scores = _run_jobs(jobs, None, settings, workers, progress)
    return _aggregate(scenes, scores, settings, two_stage)


def run_baseline(
    agent: str | Agent,
    scenes: Mapping[str, ScoringScene],
    *,
    protocol: Protocol | str = Protocol.EPDMS,
    workers: int = 1,
    human_filter: bool = True,
    split: str | None = None,
    config: ScorerConfig | None = None,
    progress: bool = False,
) -> EvaluationResult:
    """Score an agent on every scene: a registered name (`agents.agent_names()`: built in
    'constant_velocity', 'human', 'pdm_closed'; ValueError listing them for another) or an `Agent`."""
    two_stage = _is_two_stage(split, scenes, list(scenes))
    settings = _settings(protocol, human_filter, config, two_stage)
    if isinstance(agent, str):
        agent = make_agent(agent, settings)
    elif not isinstance(agent, Agent):
        raise TypeError(f"run_baseline: agent must be a name or an Agent, got {type(agent).__name__}")
    jobs: list[tuple[ScoringScene, Trajectory | None]] = [(s, None) for s in scenes.values()]
    scores = _run_jobs(jobs, agent, settings, workers, progress)
    return _aggregate(scenes, scores, settings, two_stage)
