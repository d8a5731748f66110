"""PDM-Closed's bounded argmax (`proposal_argmax.best_proposals`, TTC only where it can matter) picks
the index the full argmax over every proposal's exact score picks.

On the bench's busy demo scenes the proposal with the best TTC = 1 bound always has TTC 1 (there the
TTC = 0 proposals also leave the drivable area, and DAC = 0 zeroes their bound), so the scenes are also
scored with a metric set without NC and DAC, where their bound stays high; and besides the scenes' own
15 proposals each scene gets random selections of its proposals with repeats (exact ties, resolved to
the first index). So the second round (TTC of every proposal whose bound can still beat or tie the
first pick) runs and changes the choice.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import superad_eval.proposal_argmax as proposal_argmax
from superad_eval import ScorerConfig
from superad_eval.config import Protocol
from superad_eval.handbuilt import demo_scenes
from superad_eval.metric_set import DEFAULT_METRICS, MetricSet
from superad_eval.pdm_closed import pdm_closed_candidates_batch
from superad_eval.scene_evaluator import SceneEvaluator, prepare_scene_maps
from superad_eval.scorer import complete_metrics, proposal_metrics_batch
from superad_eval.simulation import simulate_many


def _full_argmax(states, maps, obs, cfg, protocol) -> list[int]:  # type: ignore[no-untyped-def]
    raws = proposal_metrics_batch(states, maps, obs, cfg, protocol)
    return [int(np.argmax(complete_metrics(r, cfg, protocol)["pdm_score"])) for r in raws]


@pytest.fixture(scope="module", params=["navsim", "spec"])
def proposals(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    cfg = ScorerConfig.for_mode(request.param)
    # The bench's last 16 scenes: several have TTC = 0 proposals.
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
    compute = proposal_argmax._compute_deferred

    def spy(rows, *a, **k):  # type: ignore[no-untyped-def]
        rounds.append([np.array(r) for r in rows])
        return compute(rows, *a, **k)

    monkeypatch.setattr(proposal_argmax, "_compute_deferred", spy)
    assert proposal_argmax.best_proposals(states, maps, obs, cfg, protocol) == _full_argmax(
        states, maps, obs, cfg, protocol
    )
    ttc = [r["ttc"] for r in proposal_metrics_batch(states, maps, obs, cfg, protocol)]
    rng = np.random.default_rng(0)
    second_round, moved = 0, 0
    for trial in range(6):
        sel = []
        for t in ttc:
            rows = rng.choice(len(t), size=rng.integers(2, 2 * len(t)), replace=True)
            if trial % 2:  # the TTC = 0 proposals first: they then hold the best bound more often
                rows = np.concatenate([np.flatnonzero(t == 0.0), rows])
            sel.append(rows)
        sub = [s[r] for s, r in zip(states, sel)]
        rounds.clear()
        got = proposal_argmax.best_proposals(sub, maps, obs, cfg, protocol)
        assert got == _full_argmax(sub, maps, obs, cfg, protocol)
        first, again = rounds[0], rounds[1:] and rounds[1]  # no second call when nothing is left
        second_round += sum(len(r) > 0 for r in again)
        # The first pick (the best bound) lost to a proposal of the second round.
        moved += sum(len(f) == 1 and int(f[0]) != g for f, g in zip(first, got))
    if metric_set is _NO_NC_DAC:
        assert second_round > 0 and moved > 0, (second_round, moved)


def test_without_ttc_the_plain_argmax_runs() -> None:
    cfg = ScorerConfig(metric_set=MetricSet(tuple(m for m in DEFAULT_METRICS.metrics if m.key != "ttc")))
    assert proposal_argmax._split_configs(cfg, Protocol.EPDMS) is None
    assert proposal_argmax._split_configs(ScorerConfig(), Protocol.EPDMS) is not None


def test_bounded_argmax_on_hand_built_metrics_with_many_ties(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Random metric values from small sets (so scores tie often, and a TTC = 1 proposal before the
    first pick often scores exactly what the first pick scores with TTC 0), served by a stand-in for
    `proposal_metrics_batch` that looks each row's values up by the id stored in its states."""
    rng = np.random.default_rng(1)
    n_rows = 20000
    table = {
        "nc": rng.choice([0.0, 0.5, 1.0], n_rows, p=[0.1, 0.1, 0.8]),
        "dac": rng.choice([0.0, 1.0], n_rows, p=[0.1, 0.9]),
        "ddc": rng.choice([0.5, 1.0], n_rows, p=[0.1, 0.9]),
        "tlc": np.ones(n_rows),
        "ttc": rng.choice([0.0, 1.0], n_rows, p=[0.4, 0.6]),
        "lk": rng.choice([0.0, 1.0], n_rows),
        "c": rng.choice([0.0, 1.0], n_rows),
        "progress": rng.choice([0.0, 2.0, 6.0, 12.0], n_rows),
    }

    def fake(states, maps, obs, cfg, protocol):  # type: ignore[no-untyped-def]
        keys = [r.key for r in cfg.metric_set.of(protocol) if r.compute is not None] + ["progress"]
        return [{k: table[k][s[:, 0, 0].astype(int)] for k in keys} for s in states]

    monkeypatch.setattr(proposal_argmax, "proposal_metrics_batch", fake)
    # TTC and LK weigh the same here, so TTC 0 and LK 1 scores what TTC 1 and LK 0 does.
    rows = tuple(replace(m, weight=2.0) if m.key == "ttc" else m for m in DEFAULT_METRICS.metrics)
    sizes = rng.integers(1, 16, size=800)
    ids = np.split(rng.permutation(n_rows)[: sizes.sum()], np.cumsum(sizes)[:-1])
    states = [np.broadcast_to(i[:, None, None].astype(float), (len(i), 2, 11)) for i in ids]
    tie_wins = 0  # scenes won by an earlier proposal that only ties the first pick's exact score
    for metric_set in (DEFAULT_METRICS, MetricSet(rows)):
        for protocol in (Protocol.EPDMS, Protocol.PDMS):
            cfg = ScorerConfig(metric_set=metric_set)
            none = [None] * len(states)
            got = proposal_argmax.best_proposals(states, none, none, cfg, protocol)
            for g, raw in zip(got, fake(states, none, none, cfg, protocol)):
                score = complete_metrics(raw, cfg, protocol)["pdm_score"]
                bound = complete_metrics({**raw, "ttc": np.ones(len(score))}, cfg, protocol)["pdm_score"]
                assert g == int(np.argmax(score))
                b1 = int(np.argmax(bound))
                tie_wins += g < b1 and score[g] == score[b1]
    assert tie_wins > 0
