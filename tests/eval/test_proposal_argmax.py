"""PDM-Closed's bounded argmax (`proposal_argmax.best_proposals`: only the proposals that can still win
are scored) picks the index the full argmax over every proposal's exact score picks.

The bench's busy demo scenes are scored with the default metrics and with a set without NC and DAC
(there proposals that leave the road keep a high bound, and TTC 0 then decides), each scene with its
own 15 proposals and with random selections of them with repeats (exact ties, resolved to the first
index), so that later rounds run, change the first pick, and start from a first pick whose multiplier
is below 1 (the EP normaliser is then not settled by it). Hand-built metric values with many ties
check the tie rule.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import superad_eval.proposal_argmax as proposal_argmax
from superad_eval import ScorerConfig
from superad_eval.config import Protocol
from superad_eval.handbuilt import demo_scenes
from superad_eval.metric_set import DEFAULT_METRICS, Metric, MetricSet, ProposalContext, Role
from superad_eval.pdm_closed import pdm_closed_candidates_batch
from superad_eval.scene_evaluator import SceneEvaluator, prepare_scene_maps
from superad_eval.scorer import complete_metrics, proposal_metrics_batch
from superad_eval.simulation import simulate_many


def _full_scores(states, maps, obs, cfg, protocol) -> list[np.ndarray]:  # type: ignore[no-untyped-def]
    raws = proposal_metrics_batch(states, maps, obs, cfg, protocol)
    return [complete_metrics(r, cfg, protocol) for r in raws]


def _full_argmax(states, maps, obs, cfg, protocol) -> list[int]:  # type: ignore[no-untyped-def]
    return [int(np.argmax(m["pdm_score"])) for m in _full_scores(states, maps, obs, cfg, protocol)]


@pytest.fixture(scope="module", params=["navsim", "spec"])
def proposals(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    cfg = ScorerConfig.for_mode(request.param)
    # The bench's last 16 scenes: several have proposals with TTC 0 or off the road.
    scenes = list(demo_scenes(64, seed=0, n_agents=40).values())[48:]
    evs = [SceneEvaluator(s, config=cfg) for s in scenes]
    prepare_scene_maps(evs)
    maps = [ev.scene_map for ev in evs]
    cands = pdm_closed_candidates_batch([ev.scene for ev in evs], maps, cfg, evs[0].pdm_cfg)
    n1 = cfg.simulator.num_steps + 1
    states = simulate_many(
        [c.proposals[:, :n1] for c in cands], [ev.scene.ego_state for ev in evs], cfg.simulator, cfg.vehicle
    )
    return cfg, states, maps, [c.observation for c in cands]


#: The default metrics without NC and DAC: proposals that leave the road keep their bound, and TTC 0.
_NO_NC_DAC = MetricSet(tuple(m for m in DEFAULT_METRICS.metrics if m.key not in ("nc", "dac")))


@pytest.mark.parametrize("metric_set", [DEFAULT_METRICS, _NO_NC_DAC], ids=["default", "no_nc_dac"])
@pytest.mark.parametrize("protocol", [Protocol.EPDMS, Protocol.PDMS])
def test_bounded_argmax_picks_the_full_argmax(proposals, protocol, metric_set, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    cfg, states, maps, obs = proposals
    cfg = replace(cfg, metric_set=metric_set)
    rounds: list[list[np.ndarray]] = []
    score = proposal_argmax._score

    def spy(rows, *a, **k):  # type: ignore[no-untyped-def]
        rounds.append([np.array(r) for r in rows])
        return score(rows, *a, **k)

    monkeypatch.setattr(proposal_argmax, "_score", spy)
    full = _full_scores(states, maps, obs, cfg, protocol)
    rng = np.random.default_rng(0)
    later, moved, unsettled, scored = 0, 0, 0, 0
    for trial in range(7):
        sel = [
            np.arange(len(s)) if trial == 0 else rng.choice(len(s), rng.integers(2, 2 * len(s)))
            for s in states
        ]
        sub = [s[r] for s, r in zip(states, sel)]
        rounds.clear()
        got = proposal_argmax.best_proposals(sub, maps, obs, cfg, protocol)
        assert got == _full_argmax(sub, maps, obs, cfg, protocol)
        first = [int(r[0]) for r in rounds[0]]  # the proposal of most raw progress
        later += sum(any(len(r[i]) for r in rounds[1:]) for i in range(len(sub)))
        moved += sum(f != g for f, g in zip(first, got))
        mults = [np.broadcast_to(m["multiplier"], m["pdm_score"].shape) for m in full]
        unsettled += sum(m[r[f]] < 1.0 for m, r, f in zip(mults, sel, first))
        scored += sum(len(r[i]) for r in rounds for i in range(len(sub)))
    assert later > 0 and moved > 0, (later, moved)
    if metric_set is DEFAULT_METRICS:  # without NC and DAC the multipliers are 1 here
        assert unsettled > 0
    assert scored < 0.5 * 7 * sum(len(s) for s in states)  # far from scoring every proposal


def _custom(ctx: ProposalContext) -> np.ndarray:
    return np.full(len(ctx.states), 0.5)


def test_a_metric_that_is_not_built_in_scores_every_proposal(proposals, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    cfg, states, maps, obs = proposals
    extra = Metric("custom", "CUSTOM", Role.WEIGHTED, {Protocol.EPDMS}, compute=_custom, weight=1.0)
    cfg = replace(cfg, metric_set=DEFAULT_METRICS.with_metric(extra))
    monkeypatch.setattr(proposal_argmax, "_score", None)  # the bounded path is not taken
    assert proposal_argmax.best_proposals(states, maps, obs, cfg, Protocol.EPDMS) == _full_argmax(
        states, maps, obs, cfg, Protocol.EPDMS
    )


def test_bounded_argmax_on_hand_built_metrics_with_many_ties(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Random metric values from small sets (so scores tie often, and a proposal before the best one
    often scores exactly what it scores), served by stand-ins for `proposal_metrics_batch` and the raw
    progress that look each row's values up by the id stored in its states."""
    rng = np.random.default_rng(1)
    n_rows = 20000
    table = {
        # Multipliers often below 1, so that the proposal of most progress often does not set EP's
        # normaliser; 0.9 (no built-in metric has it) keeps such a proposal's score above the others' bounds.
        "nc": rng.choice([0.0, 0.5, 0.9, 1.0], n_rows, p=[0.2, 0.1, 0.2, 0.5]),
        "dac": rng.choice([0.0, 1.0], n_rows, p=[0.2, 0.8]),
        "ddc": rng.choice([0.5, 0.9, 1.0], n_rows, p=[0.1, 0.2, 0.7]),
        "tlc": np.ones(n_rows),
        "ttc": rng.choice([0.0, 1.0], n_rows, p=[0.4, 0.6]),
        "lk": rng.choice([0.0, 1.0], n_rows),
        "c": rng.choice([0.0, 1.0], n_rows),
        "progress": rng.choice([0.0, 2.0, 6.0, 9.0, 12.0, 13.0], n_rows),
    }

    def fake(states, maps, obs, cfg, protocol):  # type: ignore[no-untyped-def]
        keys = [r.key for r in cfg.metric_set.of(protocol) if r.compute is not None] + ["progress"]
        return [{k: table[k][s[:, 0, 0].astype(int)] for k in keys} for s in states]

    monkeypatch.setattr(proposal_argmax, "proposal_metrics_batch", fake)
    monkeypatch.setattr(
        proposal_argmax,
        "_raw_progress",
        lambda states, maps, cfg: [table["progress"][s[:, 0, 0].astype(int)] for s in states],
    )
    # TTC and LK weigh the same here, so TTC 0 and LK 1 scores what TTC 1 and LK 0 does.
    rows = tuple(replace(m, weight=2.0) if m.key == "ttc" else m for m in DEFAULT_METRICS.metrics)
    sizes = rng.integers(1, 16, size=800)
    ids = np.split(rng.permutation(n_rows)[: sizes.sum()], np.cumsum(sizes)[:-1])
    states = [np.broadcast_to(i[:, None, None].astype(float), (len(i), 2, 11)) for i in ids]
    tie_wins = 0  # scenes won by a proposal that only ties a later one's exact score
    for metric_set in (DEFAULT_METRICS, MetricSet(rows)):
        for protocol in (Protocol.EPDMS, Protocol.PDMS):
            cfg = ScorerConfig(metric_set=metric_set)
            none = [None] * len(states)
            got = proposal_argmax.best_proposals(states, none, none, cfg, protocol)
            for g, raw in zip(got, fake(states, none, none, cfg, protocol)):
                score = complete_metrics(raw, cfg, protocol)["pdm_score"]
                assert g == int(np.argmax(score))
                tie_wins += bool(np.any(score[g + 1 :] == score[g]))
    assert tie_wins > 0
