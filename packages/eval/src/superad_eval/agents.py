"""Agents: anything that plans an 8-pose trajectory for a scoring scene, registered by name.

In the spirit of NAVSIM's `AbstractAgent` (a `name` and `compute_trajectory(agent_input)`), reduced to
what a `ScoringScene` offers: `Agent.plan(scene) -> Trajectory`. Registered agents are found by their
one canonical name (lower-case snake_case, e.g. ``pdm_closed``) by `make_agent`, `run_baseline`, the
`superad-eval baseline --agent NAME` CLI and the root app's ``eval.baselines``. Built in: NAVSIM's
constant-velocity agent, the human (logged expert) and PDM-Closed. `PredictionsAgent` presents
precomputed trajectories (a trained model's) as an agent without registering it.

Adding an agent is one class in any module (see "Add an agent" in the package README):

    @register_agent
    class MyAgent(Agent):
        name = "my_agent"

        def plan(self, scene: ScoringScene) -> Trajectory: ...
"""

from __future__ import annotations

import re
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from superad_eval.config import EvaluationSettings, PDMClosedConfig, Protocol, ScorerConfig
from superad_eval.types import TRAJECTORY_INTERVAL_S, TRAJECTORY_POSES, ScoringScene, Trajectory

# The evaluator (scipy, shapely) is imported where PDM-Closed plans: the registry and its names are read
# by config checks (`superad.config`), which must not pay for scipy.
if TYPE_CHECKING:
    from superad_eval.scene_evaluator import SceneEvaluator


class Agent(ABC):
    """A planner: one trajectory (8 poses at 0.5 .. 4.0 s, t = 0 rear-axle ego frame) per scene.

    Agents are handed to scoring worker processes, so an instance must pickle (a module-level class
    with plain attributes does).
    """

    name: str
    """Canonical name: the registry key for registered agents, the result label for ad-hoc ones."""

    @abstractmethod
    def plan(self, scene: ScoringScene) -> Trajectory:
        """The agent's trajectory for `scene` (ValueError naming the scene if it cannot plan it)."""

    def plan_scored(self, evaluator: SceneEvaluator) -> Trajectory:
        """The plan for the evaluator's scene while it is being scored; `plan(evaluator.scene)` unless
        the agent's plan is part of the scoring itself (PDM-Closed, the EP reference), which then reuses
        what the evaluator already computed. Must return what `plan` returns."""
        return self.plan(evaluator.scene)

    @classmethod
    def for_settings(cls, settings: EvaluationSettings) -> Agent:
        """The agent as scored under `settings` (how the registry builds it); `cls()` by default."""
        return cls()


_A = TypeVar("_A", bound=type[Agent])
_NAME = re.compile(r"[a-z][a-z0-9_]*")
_REGISTRY: dict[str, type[Agent]] = {}


def register_agent(cls: _A) -> _A:
    """Class decorator: make `cls` known by `cls.name` (lower-case snake_case, unique)."""
    name = getattr(cls, "name", None)
    if not isinstance(name, str) or not _NAME.fullmatch(name):
        raise ValueError(f"agent class {cls.__qualname__}: name {name!r} is not lower-case snake_case")
    old = _REGISTRY.get(name)
    # The same class imported again (a reloaded module) replaces itself; another class may not.
    if old is not None and (old.__module__, old.__qualname__) != (cls.__module__, cls.__qualname__):
        raise ValueError(f"agent name {name!r} is taken by {old.__module__}.{old.__qualname__}")
    _REGISTRY[name] = cls
    return cls


def agent_names() -> tuple[str, ...]:
    """Names of the registered agents, in registration order."""
    return tuple(_REGISTRY)


def make_agent(name: str, settings: EvaluationSettings | None = None) -> Agent:
    """The registered agent `name` built for `settings` (default settings if None).

    ValueError listing the known names if `name` is not registered.
    """
    cls = _REGISTRY.get(name)
    if cls is None:
        raise ValueError(f"unknown agent {name!r}; known agents: {', '.join(agent_names())}")
    return cls.for_settings(settings or EvaluationSettings())


def constant_velocity_trajectory(scene: ScoringScene) -> Trajectory:
    """NAVSIM's ConstantVelocityAgent: straight ahead at the t = 0 speed |(vx, vy)|, heading 0."""
    speed = float(np.hypot(scene.ego_state[3], scene.ego_state[4]))
    t = np.arange(1, TRAJECTORY_POSES + 1) * TRAJECTORY_INTERVAL_S
    return Trajectory(np.stack([speed * t, np.zeros_like(t), np.zeros_like(t)], axis=1))


def human_trajectory(scene: ScoringScene) -> Trajectory:
    """The logged expert future (ValueError if the scene has none)."""
    if scene.human_trajectory is None:
        raise ValueError(f"ScoringScene {scene.token!r}: the human agent needs 'human_trajectory'")
    return scene.human_trajectory


@register_agent
class ConstantVelocityAgent(Agent):
    """NAVSIM's ConstantVelocityAgent."""

    name = "constant_velocity"

    def plan(self, scene: ScoringScene) -> Trajectory:
        """Straight ahead at the t = 0 speed."""
        return constant_velocity_trajectory(scene)


@register_agent
class HumanAgent(Agent):
    """The logged expert (NAVSIM's HumanAgent); scenes without a logged future cannot be planned."""

    name = "human"

    def plan(self, scene: ScoringScene) -> Trajectory:
        """The scene's `human_trajectory`."""
        return human_trajectory(scene)


@register_agent
@dataclass(frozen=True)
class PDMClosedAgent(Agent):
    """PDM-Closed (spec §10): the same planner the scorer uses as the EP reference."""

    name = "pdm_closed"
    protocol: Protocol = Protocol.EPDMS
    """Protocol whose scorer ranks the planner's proposals."""
    scorer: ScorerConfig = field(default_factory=ScorerConfig)
    """Scorer constants (proposal ranking, simulation)."""
    pdm_closed: PDMClosedConfig = field(default_factory=PDMClosedConfig)
    """Planner constants."""

    @classmethod
    def for_settings(cls, settings: EvaluationSettings) -> PDMClosedAgent:
        """The planner with the run's protocol and constants, so its plan is the run's EP reference."""
        return cls(settings.protocol, settings.scorer, settings.pdm_closed)

    def plan(self, scene: ScoringScene) -> Trajectory:
        """Plan PDM-Closed on `scene` (or read the scene's stored EPDMS reference)."""
        from superad_eval.scene_evaluator import SceneEvaluator

        return SceneEvaluator(
            scene, self.protocol, False, self.scorer, self.pdm_closed
        ).pdm_closed_trajectory()

    def plan_scored(self, evaluator: SceneEvaluator) -> Trajectory:
        """The evaluator's own EP reference (planned once for both roles) when it uses our settings."""
        same = (evaluator.protocol, evaluator.cfg, evaluator.pdm_cfg) == (
            self.protocol,
            self.scorer,
            self.pdm_closed,
        )
        return evaluator.pdm_closed_trajectory() if same else self.plan(evaluator.scene)


@dataclass(frozen=True)
class PredictionsAgent(Agent):
    """Precomputed trajectories (e.g. a trained model's predictions) presented as an agent; not registered."""

    name: str
    """Label of the agent (e.g. ``"model"``)."""
    trajectories: Mapping[str, Trajectory] = field(repr=False)
    """Scene token -> planned trajectory."""

    def plan(self, scene: ScoringScene) -> Trajectory:
        """The stored trajectory of the scene's token."""
        traj = self.trajectories.get(scene.token)
        if traj is None:
            raise ValueError(f"agent {self.name!r} has no trajectory for scene {scene.token!r}")
        return traj
