"""The scorer registry: a scorer defined in this file alone runs through score_candidates and the planner."""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import pytest
import torch

from superad_planning import (
    SCORERS,
    BEVGrid,
    CandidateScores,
    Evidence,
    ScoringConfig,
    ScoringEvidence,
    register_scorer,
    score_candidates,
)

GRID = BEVGrid(x_min=-16.0, x_max=48.0, y_min=-32.0, y_max=32.0, resolution=1.0)


@dataclass(frozen=True)
class EndPoseScorer:
    """Toy scorer: reads the map at each candidate's last pose only; discards those below `discard_below`
    and picks the highest end value among the rest (confidence breaks nothing), else the most confident."""

    name: ClassVar[str] = "toy_end_pose"
    evidence: ClassVar[Evidence] = Evidence.DRIVABLE_PROB

    discard_below: float = 0.5
    """Candidates whose last pose reads below this are discarded."""

    def score(self, trajectories, confidence_logits, evidence: ScoringEvidence, config) -> CandidateScores:
        score_fn = evidence.need_score_fn(self.name, self.evidence)
        end = score_fn(trajectories[:, :, -1, :2])  # (B, K)
        valid = end >= self.discard_below
        index = torch.where(valid, end, torch.full_like(end, -1.0)).argmax(dim=1)
        none_valid = ~valid.any(dim=1)
        index = torch.where(none_valid, confidence_logits.argmax(dim=1), index)
        chosen = trajectories[torch.arange(trajectories.shape[0]), index]
        return CandidateScores(chosen, index, torch.where(valid, end, 0.0), valid, none_valid)


@pytest.fixture
def toy_scorer():
    """Registered for one test, then removed so no other test sees it."""
    register_scorer(EndPoseScorer())
    yield SCORERS[EndPoseScorer.name]
    del SCORERS[EndPoseScorer.name]


def _pixel_values(score_map: torch.Tensor, points: torch.Tensor, grid: BEVGrid) -> torch.Tensor:
    """Independent reference: the pixel containing each point (B, K, 2) by integer arithmetic."""
    r = ((points[..., 0] - grid.x_min) // grid.resolution).long()
    c = ((points[..., 1] - grid.y_min) // grid.resolution).long()
    return score_map[torch.arange(points.shape[0])[:, None], r, c]


def _straight(y_end: float, length: float = 20.0) -> torch.Tensor:
    t = torch.linspace(1, 8, 8) / 8
    return torch.stack([t * length, t * y_end, torch.zeros(8)], dim=-1)


def test_toy_scorer_runs_through_score_candidates_with_its_own_config(toy_scorer) -> None:
    cols_y = GRID.y_min + (torch.arange(GRID.width) + 0.5) * GRID.resolution
    # Drivability rises to the left: 0.1 at y < 0, 0.6 for 0 <= y < 6, 0.95 beyond.
    score_map = torch.where(cols_y < 0, 0.1, torch.where(cols_y < 6, 0.6, 0.95)).expand(1, GRID.height, -1)
    traj = torch.stack([_straight(-8.0), _straight(3.0), _straight(9.0)])[None]
    logits = torch.tensor([[5.0, 1.0, -2.0]])  # confidence prefers the right-most, discarded one
    evidence = ScoringEvidence.from_map(score_map, GRID, ScoringConfig(mode="toy_end_pose"))

    res = score_candidates(traj, logits, ScoringConfig(mode="toy_end_pose"), evidence)
    ref = _pixel_values(score_map, traj[:, :, -1, :2], GRID)
    assert ref[0].tolist() == pytest.approx([0.1, 0.6, 0.95])
    assert res.valid.tolist() == (ref >= 0.5).tolist()
    assert res.chosen_index.tolist() == [2]
    torch.testing.assert_close(res.chosen, traj[0, 2][None])

    # The discard threshold is the scorer's field, set through ScoringConfig.params.
    strict = ScoringConfig(mode="toy_end_pose", params={"toy_end_pose": {"discard_below": 0.99}})
    assert strict.scorer() == EndPoseScorer(discard_below=0.99)
    res = score_candidates(traj, logits, strict, evidence)
    assert not res.valid.any() and res.all_discarded.tolist() == [True]
    assert res.chosen_index.tolist() == [0]  # its own fallback: the most confident


def test_toy_scorer_runs_through_the_planner(toy_scorer, planner, inputs, grid) -> None:
    planner.eval()
    cols_y = grid.y_min + (torch.arange(grid.width) + 0.5) * grid.resolution
    rows_x = grid.x_min + (torch.arange(grid.height) + 0.5) * grid.resolution
    # A map with a unique value per pixel, so the end-pose argmax is unambiguous.
    score_map = torch.sigmoid(0.3 * cols_y[None, :] - 0.05 * rows_x[:, None]).expand(2, -1, -1).clone()
    scoring = ScoringConfig(mode="toy_end_pose", params={"toy_end_pose": {"discard_below": 0.0}})
    out, sel = planner.plan(
        inputs,
        ScoringEvidence.from_map(score_map, grid, scoring),
        scoring=scoring,
        generator=torch.Generator().manual_seed(0),
    )
    ends = out.trajectories[:, :, -1, :2]
    inside = (ends[..., 0] > grid.x_min) & (ends[..., 0] < grid.x_max)
    inside &= (ends[..., 1] > grid.y_min) & (ends[..., 1] < grid.y_max)
    assert inside.all(), "the fixture planner's candidates should end on the grid"
    ref = _pixel_values(score_map, ends, grid)
    assert sel.chosen_index.tolist() == ref.argmax(dim=1).tolist()
    # The planner's own config still selects with its own scorer (seg) when not overridden.
    with pytest.raises(ValueError, match="needs a score_fn"):
        planner.plan(inputs, generator=torch.Generator().manual_seed(0))


def test_registry_rejects_bad_scorers_and_bad_params(toy_scorer) -> None:
    with pytest.raises(ValueError, match="already registered"):
        register_scorer(EndPoseScorer())

    class Nameless:
        evidence = Evidence.NOTHING

        def score(self, *args):
            raise AssertionError

    with pytest.raises(ValueError, match="name"):
        register_scorer(Nameless())
    with pytest.raises(ValueError, match=r"params.toy_end_pose.threshold: .*has no such field"):
        ScoringConfig(mode="toy_end_pose", params={"toy_end_pose": {"threshold": 0.3}})
    with pytest.raises(ValueError, match=r"params.toy_end_pose.discard_below: expected float"):
        ScoringConfig(params={"toy_end_pose": {"discard_below": "high"}})
    with pytest.raises(ValueError, match="no registered scorer named 'toy_end_posee'"):
        ScoringConfig(params={"toy_end_posee": {}})
    with pytest.raises(ValueError, match="is not one of the registered scorers"):
        ScoringConfig(mode="toy_end_posee")


def test_a_scorer_returning_wrong_shapes_is_named() -> None:
    @dataclass(frozen=True)
    class Broken:
        name: ClassVar[str] = "toy_broken"
        evidence: ClassVar[Evidence] = Evidence.NOTHING

        def score(self, trajectories, confidence_logits, evidence, config) -> CandidateScores:
            b, k = confidence_logits.shape
            index = torch.zeros(b, dtype=torch.long)
            return CandidateScores(
                trajectories[:, 0], index, torch.zeros(b), torch.ones(b, k, dtype=bool), index
            )

    register_scorer(Broken)  # a class registers with its defaults
    try:
        traj = torch.zeros(2, 3, 8, 3)
        with pytest.raises(ValueError, match=r"scorer 'toy_broken' returned CandidateScores.scores \(2,\)"):
            score_candidates(traj, torch.zeros(2, 3), ScoringConfig(mode="toy_broken"))
    finally:
        del SCORERS["toy_broken"]


def test_builtin_scorers_declare_their_evidence() -> None:
    declared = {name: scorer.evidence for name, scorer in SCORERS.items() if not name.startswith("toy_")}
    assert declared == {
        "none": Evidence.NOTHING,
        "seg": Evidence.S_SAFE,
        "vector_unc": Evidence.VECTOR_MAP,
    }
    assert ScoringConfig(mode="seg").scorer().discard_below == 0.2
