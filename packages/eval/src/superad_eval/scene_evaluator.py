"""Scoring one scene: PDM-Closed reference, simulation, sub-metrics, human filter (NAVSIM §8).

A `SceneEvaluator` holds everything of a scene that does not depend on the prediction (map index,
log-replay observation, ego history, PDM-Closed reference, the human's own metrics), so several
trajectories for the same scene reuse it. Under reactive traffic (`ScorerConfig.traffic`) the observation
does depend on the plan: PDM-Closed and the prediction are scored against the traffic reacting to the
prediction, the human against the traffic reacting to the human (NAVSIM `pdm_score`).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from superad_eval.config import PDMClosedConfig, Protocol, ScorerConfig, Traffic
from superad_eval.geometry import global_to_relative, relative_to_global
from superad_eval.interpolation import (
    Observation,
    interpolate_histories,
    interpolate_history,
    interpolate_objects,
    reference_from_trajectory,
    references_from_trajectories,
)
from superad_eval.metric_set import Stage
from superad_eval.observation import ScoringObservation, log_replay_observation, log_replay_observations
from superad_eval.pdm_closed import (
    PDMClosedCandidates,
    pdm_closed_candidates_batch,
    pdm_closed_reference,
    select_proposals_batch,
)
from superad_eval.reactive_observation import reactive_observation
from superad_eval.reference_key import reference_settings_key
from superad_eval.scene_map import SceneMap, scene_maps
from superad_eval.scorer import (
    apply_human_filter,
    complete_metrics,
    padded_history_comfort_batch,
    proposal_metrics,
    proposal_metrics_batch,
)
from superad_eval.simulation import simulate, simulate_many
from superad_eval.types import TRAJECTORY_POSES, ScoringScene, Trajectory


@dataclass(frozen=True)
class SceneScore:
    """The per-token outcome before EC pairing."""

    token: str
    """Scene token."""
    metrics: dict[str, float]
    """Sub-metrics after the human filter, keyed by `MetricSet.scene_keys` (built in, v2: nc dac ddc tlc ep
    ttc lk hc; v1: nc dac ep ttc c ddc)."""
    raw_metrics: dict[str, float]
    """The same before the human filter."""
    human_metrics: dict[str, float] | None
    """The human trajectory's own sub-metrics when the filter ran, else None."""
    states: np.ndarray = field(repr=False)
    """float64 (41, 11): the prediction's simulated states (kept for EC)."""
    endpoint: np.ndarray = field(repr=False)
    """float64 (2,): global position of the planned (not simulated) last pose."""
    progress: float = 0.0
    """Raw progress of the prediction along the centerline, m."""
    pdm_closed_poses: np.ndarray | None = field(default=None, repr=False)
    """float64 (51, 3): the PDM-Closed reference used (global), so callers can reuse it."""


class SceneEvaluator:
    """Scores trajectories on one scene under one protocol.

    The PDM-Closed reference and the human's metrics are computed on first use, or handed in by the
    batch functions below (`set_pdm_closed_poses`, and the human scored inside the first batch), so
    that many scenes share one simulation batch.
    """

    def __init__(
        self,
        scene: ScoringScene,
        protocol: Protocol | str = Protocol.EPDMS,
        human_filter: bool = True,
        config: ScorerConfig | None = None,
        pdm_config: PDMClosedConfig | None = None,
    ) -> None:
        self.scene = scene
        self.protocol = Protocol(protocol)
        self.human_filter = human_filter
        self.cfg = config or ScorerConfig()
        self.pdm_cfg = pdm_config or PDMClosedConfig()
        self._pdm_closed_poses: np.ndarray | None = None
        self._human_metrics: dict[str, float] | None = None
        # Whether `_human_metrics` came from an earlier evaluation (`give_human_metrics`): the human is
        # then still simulated with the batch, so the batched ego simulation (matmuls, whose floats may
        # depend on a batch's shape) sees the rows of a first evaluation, but not scored again, which
        # under reactive traffic saves its traffic simulation.
        self._human_given = False
        # A lone evaluator has no two-stage context: AUTO is log replay (score_scenes resolves it first).
        self.reactive = self.cfg.traffic == Traffic.REACTIVE
        if self.reactive and self.protocol != Protocol.EPDMS:
            raise ValueError(
                f"scene {scene.token!r}: traffic 'reactive' needs the EPDMS protocol, not "
                f"{self.protocol.value}"
            )

    @cached_property
    def scene_map(self) -> SceneMap:
        """Map index of the scene."""
        return SceneMap(self.scene, self.cfg.map_radius)

    @property
    def observation_steps(self) -> int:
        """Steps of the log-replay observation: 40 for EPDMS, 50 for v1 (its TTC looks 1 s past the
        horizon)."""
        return self.cfg.simulator.num_steps + (10 if self.protocol == Protocol.PDMS else 0)

    @cached_property
    def observation(self) -> ScoringObservation:
        """Log-replay objects: 41 frames for EPDMS, 51 for v1 (`prepare_observations` fills it for a
        batch)."""
        sim = self.cfg.simulator
        return log_replay_observation(
            self.scene, self.scene_map, self.cfg.vehicle, self.observation_steps, sim.dt
        )

    @cached_property
    def log_objects(self) -> Observation:
        """The logged objects on the scoring grid (reactive traffic's frame 0 and non-vehicle objects)."""
        sim = self.cfg.simulator
        return interpolate_objects(self.scene, sim.num_steps, sim.dt)

    def observation_for(self, states: np.ndarray) -> ScoringObservation:
        """What a plan with simulated states (41, 11) is scored against: the log replay, or under reactive
        traffic the vehicles reacting to these states."""
        if not self.reactive:
            return self.observation
        return reactive_observation(self.scene, self.scene_map, states, self.cfg, self.log_objects)

    def metric_rows(self, states: np.ndarray) -> list[tuple[np.ndarray, ScoringObservation]]:
        """The simulated states (P, 41, 11) of `_references` (or the human alone) split by the traffic each
        is scored against: all in the log replay, or under reactive traffic PDM-Closed and the prediction
        in the prediction's traffic and the human (third row) in its own (NAVSIM `pdm_score`), unless the
        human's metrics were given."""
        if not self.reactive:
            return [(states, self.observation)]
        driver = min(1, len(states) - 1)
        rows = [(states[:2], self.observation_for(states[driver]))]
        if self.scores_human(states):
            rows.append((states[2:], self.observation_for(states[2])))
        return rows

    def give_human_metrics(self, metrics: Mapping[str, float]) -> None:
        """Use the human's metrics of an earlier evaluation with the same scene and settings instead of
        scoring the human again (they are a pure function of both)."""
        self._human_metrics = dict(metrics)
        self._human_given = True

    def scores_human(self, states: np.ndarray) -> bool:
        """Whether the simulated states (P, 41, 11) of `_references` include a human row to score."""
        return len(states) == 3 and not self._human_given

    def _raw_metrics(self, states: np.ndarray) -> dict[str, np.ndarray]:
        """`proposal_metrics` of every row of `states`, each against its traffic (`metric_rows`)."""
        parts = [
            proposal_metrics(st, self.scene_map, obs, self.cfg, self.protocol)
            for st, obs in self.metric_rows(states)
        ]
        return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}

    @cached_property
    def history(self) -> np.ndarray:
        """The HC history: past ego states on the 0.1 s grid, last sample dropped, as (H, 11) states
        (`prepare_histories` fills it for a batch)."""
        return _history_states(interpolate_history(self.scene, self.cfg.simulator.dt))

    @cached_property
    def reference_key(self) -> str:
        """The settings key a stored PDM-Closed reference must carry to be used here."""
        return reference_settings_key(self.cfg, self.pdm_cfg)

    def has_stored_reference(self) -> bool:
        """Whether the scene carries a precomputed PDM-Closed reference usable here: EPDMS, and planned
        with this evaluator's mode and settings (a reference of the other mode is ignored and replanned)."""
        ref = self.scene.pdm_reference
        return ref is not None and self.protocol == Protocol.EPDMS and ref.settings_key == self.reference_key

    def needs_pdm_planning(self) -> bool:
        """Whether PDM-Closed still has to be planned for this evaluator (no stored or given reference)."""
        return self._pdm_closed_poses is None and not self.has_stored_reference()

    def set_pdm_closed_poses(self, poses: np.ndarray) -> None:
        """Adopt a PDM-Closed reference planned elsewhere (`plan_pdm_closed_batch`): global poses (51, 3)."""
        if not self.needs_pdm_planning():
            raise ValueError(f"scene {self.scene.token!r}: the PDM-Closed reference is already known")
        self._pdm_closed_poses = np.asarray(poses, dtype=np.float64)

    @property
    def pdm_closed_poses(self) -> np.ndarray:
        """PDM-Closed's trajectory: global rear-axle poses (51, 3) at 0.1 s from t = 0 (the scene's stored
        `pdm_reference` when it was planned with these settings and scoring EPDMS; planned here on first
        use otherwise)."""
        if self.has_stored_reference():
            return self.scene.pdm_reference.poses  # type: ignore[union-attr]
        if self._pdm_closed_poses is None:
            self._pdm_closed_poses = pdm_closed_reference(
                self.scene, self.scene_map, self.cfg, self.protocol, self.pdm_cfg
            )
        return self._pdm_closed_poses

    def pdm_closed_trajectory(self) -> Trajectory:
        """PDM-Closed's plan as a submitted 8-pose trajectory (poses at 0.5 .. 4.0 s, ego frame)."""
        stride = round(0.5 / self.cfg.simulator.dt)
        idx = stride * np.arange(1, TRAJECTORY_POSES + 1)
        return Trajectory(global_to_relative(self.scene.ego_state[:3], self.pdm_closed_poses[idx]))

    def _simulate(self, references: np.ndarray) -> np.ndarray:
        return simulate(references, self.scene.ego_state, self.cfg.simulator, self.cfg.vehicle)

    def _names(self) -> tuple[str, ...]:
        return self.cfg.metric_set.scene_keys(self.protocol)

    def _human_reference(self) -> np.ndarray:
        sim = self.cfg.simulator
        return reference_from_trajectory(self.scene, self._human_trajectory(), sim.num_steps, sim.dt)

    def _human_from(self, states: np.ndarray, raw: dict[str, np.ndarray]) -> dict[str, float]:
        """The human scored as a single proposal without history (so its EP and HC are 1)."""
        one = {k: v[-1:] for k, v in raw.items()}
        m = complete_metrics(one, self.cfg, self.protocol, hc=None)
        return {k: float(m[k][0]) for k in self._names()}

    @property
    def human_metrics(self) -> dict[str, float]:
        """The human trajectory scored alone (single proposal, no history), as the filter needs."""
        if self._human_metrics is None:
            states = self._simulate(self._human_reference()[None])
            raw = self._raw_metrics(states)
            self._human_metrics = self._human_from(states, raw)
        return self._human_metrics

    def _needs_human(self) -> bool:
        return self.human_filter and self.protocol == Protocol.EPDMS and not self.scene.synthetic

    def _check_trajectory(self, trajectory: Trajectory) -> None:
        if not isinstance(trajectory, Trajectory):
            raise TypeError(
                f"scene {self.scene.token!r}: expected a Trajectory, got {type(trajectory).__name__}"
            )

    def _simulates_human(self) -> bool:
        """Whether `_references` has a human row: the first time a stage-1 v2 scene is evaluated with the
        filter, or whenever its metrics were given (see `give_human_metrics`)."""
        return self._needs_human() and (self._human_metrics is None or self._human_given)

    def _human_trajectory(self) -> Trajectory:
        if self.scene.human_trajectory is None:
            raise ValueError(f"ScoringScene {self.scene.token!r}: the human filter needs 'human_trajectory'")
        return self.scene.human_trajectory

    def _stack_references(self, prediction: np.ndarray, human: np.ndarray | None) -> np.ndarray:
        n = self.cfg.simulator.num_steps
        refs = [self.pdm_closed_poses[: n + 1], prediction] + ([] if human is None else [human])
        return np.stack(refs)

    def _references(self, trajectory: Trajectory) -> np.ndarray:
        """Reference poses (2 or 3, 41, 3) to simulate: PDM-Closed, the prediction and, the first time a
        stage-1 v2 scene is evaluated with the filter, the human."""
        self._check_trajectory(trajectory)
        sim = self.cfg.simulator
        prediction = reference_from_trajectory(self.scene, trajectory, sim.num_steps, sim.dt)
        return self._stack_references(
            prediction, self._human_reference() if self._simulates_human() else None
        )

    def evaluate(self, trajectory: Trajectory) -> SceneScore:
        """Sub-metrics of `trajectory` against PDM-Closed (proposal 0) and, for stage-1 v2 scenes, the
        human filter. EC is not included (it needs the neighbouring frame)."""
        return self._finish(trajectory, self._simulate(self._references(trajectory)))

    def _finish(
        self, trajectory: Trajectory, states: np.ndarray, raw_all: dict[str, np.ndarray] | None = None
    ) -> SceneScore:
        """Score simulated states (2 or 3, 41, 11) of `_references(trajectory)`, whose `proposal_metrics`
        `raw_all` a batch may have computed already (`finish_batch` of this scene alone)."""
        if raw_all is None:
            raw_all = self._raw_metrics(states)
        return finish_batch([self], [trajectory], [states], [raw_all])[0]


def finish_batch(
    evaluators: Sequence[SceneEvaluator],
    trajectories: Sequence[Trajectory],
    states: Sequence[np.ndarray],
    raws: Sequence[dict[str, np.ndarray]],
) -> list[SceneScore]:
    """`SceneEvaluator._finish` of several scenes with one configuration and protocol: scene i's
    simulated states (2 or 3, 41, 11) of `_references(trajectories[i])` and their `proposal_metrics`
    `raws[i]`.

    PDM-Closed, the prediction and the human are measured in one batch; EP is then normalised within
    {PDM-Closed, prediction} and for the human alone, exactly as NAVSIM's separate calls do. Those
    normalisations and the scores run for all scenes at once as (S, 2) and (S_human, 1) arrays, each
    row on its own (`complete_metrics`), so every scene gets the floats of a call of its own.
    """
    if not evaluators:
        return []
    cfg, protocol = evaluators[0].cfg, evaluators[0].protocol
    if any((ev.cfg is not cfg and ev.cfg != cfg) or ev.protocol != protocol for ev in evaluators):
        raise ValueError("finish_batch: evaluators must share one ScorerConfig and protocol")
    names = evaluators[0]._names()
    keys = list(raws[0])
    humans = [i for i, (ev, st) in enumerate(zip(evaluators, states)) if ev.scores_human(st)]
    if humans:
        # The human scored as a single proposal without history (so its EP and HC are 1).
        one = {k: np.stack([raws[i][k][-1:] for i in humans]) for k in keys}  # (S_human, 1)
        m = complete_metrics(one, cfg, protocol, hc=None)
        for r, i in enumerate(humans):
            evaluators[i]._human_metrics = {k: float(m[k][r, 0]) for k in names}
    pair = {k: np.stack([raw[k][:2] for raw in raws]) for k in keys}  # (S, 2)
    hc = None
    if cfg.metric_set.stage_row(protocol, Stage.HISTORY) is not None:
        # Only the prediction's HC is reported; PDM-Closed's does not enter EP.
        hc = np.ones((len(evaluators), 2))
        prepare_histories(evaluators)
        got = padded_history_comfort_batch([st[1:2] for st in states], [ev.history for ev in evaluators], cfg)
        hc[:, 1] = [v[0] for v in got]
    m = complete_metrics(pair, cfg, protocol, hc)
    filtered = cfg.metric_set.human_filtered(protocol)
    out = []
    for i, (ev, trajectory, st) in enumerate(zip(evaluators, trajectories, states)):
        raw = {k: float(m[k][i, 1]) for k in names}
        human = None
        metrics = raw
        if ev._needs_human():
            human = ev.human_metrics
            metrics = apply_human_filter(raw, human, filtered)
        endpoint = relative_to_global(ev.scene.ego_state[:3], trajectory.poses[-1])[:2]
        out.append(
            SceneScore(
                token=ev.scene.token,
                metrics=metrics,
                raw_metrics=raw,
                human_metrics=human,
                states=st[1],
                endpoint=endpoint,
                progress=float(m["progress"][i, 1]),
                pdm_closed_poses=ev.pdm_closed_poses,
            )
        )
    return out


def _history_states(h: np.ndarray) -> np.ndarray:
    """Interpolated past ego states (H, 7) as (H, 11) states (steering and yaw terms zero)."""
    out = np.zeros((len(h), 11))
    out[:, :7] = h
    return out


def _fill_cached(
    evaluators: Sequence[SceneEvaluator],
    name: str,
    group: Callable[[SceneEvaluator], Hashable | None],
    build: Callable[[list[SceneEvaluator]], Sequence[object]],
) -> None:
    """Set the cached property `name` of every evaluator that still lacks it: evaluators with the same
    `group(ev)` (None: left to the property itself) get their values from one `build(evs)` call, in
    order, written into the cached_property's slot."""
    groups: dict[Hashable, list[SceneEvaluator]] = {}
    for ev in evaluators:
        if name not in ev.__dict__ and (key := group(ev)) is not None:
            groups.setdefault(key, []).append(ev)
    for evs in groups.values():
        for ev, value in zip(evs, build(evs), strict=True):
            ev.__dict__[name] = value


def prepare_histories(evaluators: Sequence[SceneEvaluator]) -> None:
    """Build the HC histories that evaluators still lack, those with the same dt in one
    `interpolate_histories` call (the arrays `SceneEvaluator.history` builds one scene at a time)."""

    def build(evs: list[SceneEvaluator]) -> list[np.ndarray]:
        got = interpolate_histories([ev.scene for ev in evs], evs[0].cfg.simulator.dt)
        return [_history_states(h) for h in got]

    _fill_cached(evaluators, "history", lambda ev: ev.cfg.simulator.dt, build)


def plan_pdm_closed_batch(evaluators: Sequence[SceneEvaluator]) -> None:
    """Plan PDM-Closed for every evaluator that lacks it, simulating all their proposals in one batch."""
    todo = [ev for ev in evaluators if ev.needs_pdm_planning()]
    if not todo:
        return
    prepare_scene_maps(todo)
    # Evaluators with the same settings plan together (one batched IDM rollout).
    cands: dict[int, PDMClosedCandidates] = {}
    groups: dict[tuple[ScorerConfig, PDMClosedConfig], list[int]] = {}
    for i, ev in enumerate(todo):
        groups.setdefault((ev.cfg, ev.pdm_cfg), []).append(i)
    for (cfg, pdm_cfg), idx in groups.items():
        batch = pdm_closed_candidates_batch(
            [todo[i].scene for i in idx], [todo[i].scene_map for i in idx], cfg, pdm_cfg
        )
        cands.update(zip(idx, batch))
    n1 = todo[0].cfg.simulator.num_steps + 1
    states = simulate_many(
        [cands[i].proposals[:, :n1] for i in range(len(todo))],
        [ev.scene.ego_state for ev in todo],
        todo[0].cfg.simulator,
        todo[0].cfg.vehicle,
    )
    # Candidates of evaluators with the same settings and protocol are scored in one batch.
    by_setting: dict[tuple[ScorerConfig, Protocol], list[int]] = {}
    for i, ev in enumerate(todo):
        by_setting.setdefault((ev.cfg, ev.protocol), []).append(i)
    for (cfg, protocol), idx in by_setting.items():
        chosen = select_proposals_batch(
            [cands[i] for i in idx], [states[i] for i in idx], [todo[i].scene_map for i in idx], cfg, protocol
        )
        for i, poses in zip(idx, chosen):
            todo[i].set_pdm_closed_poses(poses)


def prepare_scene_maps(evaluators: Sequence[SceneEvaluator]) -> None:
    """Build the map indexes that evaluators still lack, those with the same map radius in one
    `scene_maps` call (the maps `SceneEvaluator.scene_map` builds one scene at a time)."""
    _fill_cached(
        evaluators,
        "scene_map",
        lambda ev: ev.cfg.map_radius,
        lambda evs: scene_maps([ev.scene for ev in evs], evs[0].cfg.map_radius),
    )


def prepare_observations(evaluators: Sequence[SceneEvaluator]) -> None:
    """Build the log-replay observations that log-replay evaluators still lack, those of evaluators
    with the same simulator, vehicle and step count in one `log_replay_observations` call (the same
    arrays as `SceneEvaluator.observation` builds one scene at a time)."""

    # Grouped by config identity (hashing the frozen configs per scene costs more than the grouping
    # saves); equal configs in separate groups get the same arrays, as every value is per object.
    def group(ev: SceneEvaluator) -> tuple[int, int, int] | None:
        return None if ev.reactive else (id(ev.cfg.simulator), id(ev.cfg.vehicle), ev.observation_steps)

    def build(evs: list[SceneEvaluator]) -> list[ScoringObservation]:
        cfg, steps = evs[0].cfg, evs[0].observation_steps
        scenes, maps = [ev.scene for ev in evs], [ev.scene_map for ev in evs]
        return log_replay_observations(scenes, maps, cfg.vehicle, steps, cfg.simulator.dt)

    _fill_cached(evaluators, "observation", group, build)


def _references_batch(
    evaluators: Sequence[SceneEvaluator], trajectories: Sequence[Trajectory]
) -> list[np.ndarray]:
    """`SceneEvaluator._references` of every evaluator (one configuration), the predictions' and the
    humans' interpolations each in one `references_from_trajectories` call (the same arrays)."""
    for ev, t in zip(evaluators, trajectories):
        ev._check_trajectory(t)
    sim = evaluators[0].cfg.simulator
    scenes = [ev.scene for ev in evaluators]
    predictions = references_from_trajectories(scenes, trajectories, sim.num_steps, sim.dt)
    with_human = [i for i, ev in enumerate(evaluators) if ev._simulates_human()]
    humans: list[np.ndarray | None] = [None] * len(evaluators)
    if with_human:
        got = references_from_trajectories(
            [scenes[i] for i in with_human],
            [evaluators[i]._human_trajectory() for i in with_human],
            sim.num_steps,
            sim.dt,
        )
        for i, ref in zip(with_human, got):
            humans[i] = ref
    return [ev._stack_references(p, h) for ev, p, h in zip(evaluators, predictions, humans)]


def evaluate_batch(
    evaluators: Sequence[SceneEvaluator], trajectories: Sequence[Trajectory]
) -> list[SceneScore]:
    """`SceneEvaluator.evaluate` for many scenes with every simulation batched (identical results).

    All evaluators must share one scorer configuration.
    """
    if len(evaluators) != len(trajectories):
        raise ValueError(f"evaluate_batch: {len(evaluators)} evaluators for {len(trajectories)} trajectories")
    if not evaluators:
        return []
    cfg = evaluators[0].cfg
    if any(ev.cfg is not cfg and ev.cfg != cfg for ev in evaluators):
        raise ValueError("evaluate_batch: evaluators must share one ScorerConfig")
    prepare_scene_maps(evaluators)
    plan_pdm_closed_batch(evaluators)
    prepare_observations(evaluators)
    refs = _references_batch(evaluators, trajectories)
    states = simulate_many(refs, [ev.scene.ego_state for ev in evaluators], cfg.simulator, cfg.vehicle)
    raw: list[dict[str, np.ndarray]] = [{} for _ in evaluators]
    by_protocol: dict[Protocol, list[int]] = {}
    for i, ev in enumerate(evaluators):
        by_protocol.setdefault(ev.protocol, []).append(i)
    for protocol, idx in by_protocol.items():
        # One batch row per (states, traffic) part: a scene under reactive traffic has two (see metric_rows).
        parts = [(i, st, obs) for i in idx for st, obs in evaluators[i].metric_rows(states[i])]
        got = proposal_metrics_batch(
            [st for _, st, _ in parts],
            [evaluators[i].scene_map for i, _, _ in parts],
            [obs for _, _, obs in parts],
            cfg,
            protocol,
        )
        mine: dict[int, list[dict[str, np.ndarray]]] = {}
        for (j, _, _), m in zip(parts, got):
            mine.setdefault(j, []).append(m)
        for i in idx:
            # One part (log replay) is used as it is: joining it alone would copy the same values.
            ms = mine[i]
            raw[i] = ms[0] if len(ms) == 1 else {k: np.concatenate([m[k] for m in ms]) for k in ms[0]}
    out: list[SceneScore | None] = [None] * len(evaluators)
    for idx in by_protocol.values():
        got = finish_batch(
            [evaluators[i] for i in idx],
            [trajectories[i] for i in idx],
            [states[i] for i in idx],
            [raw[i] for i in idx],
        )
        for i, sc in zip(idx, got):
            out[i] = sc
    return out  # type: ignore[return-value]
