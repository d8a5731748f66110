"""The agent registry: built-in baselines, an agent registered from this file through the CLI, errors."""

from __future__ import annotations

import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from superad_eval import ScoringScene, Trajectory, save_scoring_scenes
from superad_eval.agents import (
    Agent,
    PDMClosedAgent,
    PredictionsAgent,
    agent_names,
    make_agent,
    register_agent,
)
from superad_eval.cli import main
from superad_eval.evaluate import run_baseline, score_scenes
from superad_eval.handbuilt import demo_scenes, straight_trajectory
from superad_eval.results import ResultsTable
from superad_eval.scene_evaluator import SceneEvaluator


@register_agent
class CreepAgent(Agent):
    """Toy agent: straight ahead at 1 m/s whatever the scene."""

    name = "test_creep"

    def plan(self, scene: ScoringScene) -> Trajectory:
        return straight_trajectory(1.0)


def _cache(tmp_path: Path, n: int = 4) -> tuple[Path, dict[str, ScoringScene]]:
    scenes = demo_scenes(n, seed=4, n_agents=8)
    save_scoring_scenes(tmp_path / "cache" / "scoring" / "part.npz", scenes)
    return tmp_path / "cache", scenes


def test_builtin_baselines_are_registered_under_one_spelling() -> None:
    assert agent_names()[:3] == ("constant_velocity", "human", "pdm_closed")
    scene = demo_scenes(1, seed=0, n_agents=4)["demo-00000"]
    cv = make_agent("constant_velocity").plan(scene)
    speed = float(np.hypot(scene.ego_state[3], scene.ego_state[4]))
    np.testing.assert_allclose(cv.poses[:, 0], speed * 0.5 * np.arange(1, 9))
    np.testing.assert_array_equal(make_agent("human").plan(scene).poses, scene.human_trajectory.poses)
    for wrong in ("pdm-closed", "constant-velocity", "PDM_Closed"):
        with pytest.raises(
            ValueError, match=r"unknown agent .*known agents: constant_velocity, human, pdm_closed"
        ):
            make_agent(wrong)
        with pytest.raises(ValueError, match="known agents"):
            run_baseline(wrong, {scene.token: scene})


def test_registration_rejects_bad_and_taken_names() -> None:
    def named(name: str) -> type[Agent]:
        return type("Named", (CreepAgent,), {"name": name})

    with pytest.raises(ValueError, match="'my-agent' is not lower-case snake_case"):
        register_agent(named("my-agent"))
    with pytest.raises(ValueError, match="'pdm_closed' is taken by superad_eval.agents.PDMClosedAgent"):
        register_agent(named("pdm_closed"))
    assert make_agent("pdm_closed").__class__ is PDMClosedAgent


def test_pdm_closed_plans_alone_what_the_scorer_reuses() -> None:
    # plan_scored reuses the evaluator's EP reference; it must equal planning from the scene alone.
    for scene in demo_scenes(3, seed=6, n_agents=12).values():
        agent = PDMClosedAgent()
        alone = agent.plan(scene).poses
        np.testing.assert_array_equal(agent.plan_scored(SceneEvaluator(scene)).poses, alone)
        assert not np.allclose(alone, make_agent("constant_velocity").plan(scene).poses)


def test_registered_toy_agent_runs_through_the_cli_baseline(tmp_path: Path) -> None:
    cache, scenes = _cache(tmp_path)
    rc = main(
        [
            "baseline",
            "--agent",
            "test_creep",
            "--scenes",
            str(cache),
            "--out",
            str(tmp_path / "c.csv"),
            "--quiet",
        ]
    )
    assert rc == 0
    table = ResultsTable.read_csv(tmp_path / "c.csv")
    direct = score_scenes(scenes, {t: straight_trajectory(1.0) for t in scenes})
    assert sorted(table.column("token")) == sorted(scenes)
    assert table.column("EPDMS") == pytest.approx([direct.tokens[t].score for t in table.column("token")])


def test_cli_imports_a_module_that_registers_an_agent(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    cache, scenes = _cache(tmp_path, n=2)
    (tmp_path / "mods").mkdir()
    (tmp_path / "mods" / "stand_agent_for_cli_test.py").write_text(
        textwrap.dedent(
            """
            from superad_eval.agents import Agent, register_agent
            from superad_eval.handbuilt import straight_trajectory

            @register_agent
            class Stand(Agent):
                name = "test_stand_still"

                def plan(self, scene):
                    return straight_trajectory(0.0)
            """
        )
    )
    monkeypatch.syspath_prepend(str(tmp_path / "mods"))
    monkeypatch.delitem(sys.modules, "stand_agent_for_cli_test", raising=False)
    args = [
        "baseline",
        "--agent",
        "test_stand_still",
        "--scenes",
        str(cache),
        "--out",
        str(tmp_path / "s.csv"),
    ]
    assert main([*args, "--quiet"]) == 2
    assert "unknown agent 'test_stand_still'; known agents: constant_velocity" in capsys.readouterr().err
    assert main([*args, "--import", "stand_agent_for_cli_test", "--quiet"]) == 0
    direct = score_scenes(scenes, {t: straight_trajectory(0.0) for t in scenes})
    table = ResultsTable.read_csv(tmp_path / "s.csv")
    assert table.column("EPDMS") == pytest.approx([direct.tokens[t].score for t in table.column("token")])
    assert main([*args, "--import", "no_such_module_xyz", "--quiet"]) == 2
    assert "--import no_such_module_xyz" in capsys.readouterr().err


def test_predictions_agent_scores_like_score_scenes_and_names_a_missing_token() -> None:
    scenes = demo_scenes(3, seed=8, n_agents=10)
    preds = {t: straight_trajectory(3.0 + i) for i, t in enumerate(scenes)}
    via_agent = run_baseline(PredictionsAgent("model", preds), scenes, workers=2)
    direct = score_scenes(scenes, preds)
    assert [r.score for r in via_agent.tokens.values()] == [direct.tokens[t].score for t in via_agent.tokens]
    partial = PredictionsAgent("model", {t: preds[t] for t in list(scenes)[:2]})
    with pytest.raises(ValueError, match="agent 'model' has no trajectory for scene 'demo-00002'"):
        run_baseline(partial, scenes)


def test_an_agent_returning_an_array_is_named_in_the_error() -> None:
    class Sloppy(Agent):
        name = "sloppy"

        def plan(self, scene: ScoringScene) -> Trajectory:
            return np.zeros((8, 3))  # type: ignore[return-value]

    with pytest.raises(TypeError, match="agent 'sloppy' returned ndarray .* not a Trajectory"):
        run_baseline(Sloppy(), demo_scenes(1, seed=0, n_agents=2))
