"""The scorer registry: the `CandidateScorer` protocol, `SCORERS` (name -> scorer) and `score_candidates`.

A scorer is an object (normally a frozen dataclass) whose fields are its own config (the discard rule's
threshold, ...), with two class attributes: `name`, the value of `ScoringConfig.mode` that selects it, and
`evidence`, the one kind of evidence it reads. Callers ask the registered scorer what to compute
(`config.scorer().evidence`) instead of branching on mode names.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, TypeVar, runtime_checkable

from superad_planning.config import ScoringConfig
from superad_planning.scoring.evidence import Evidence, ScoringEvidence

# torch only in annotations: ScoringConfig validation reads this registry, and a config must be
# checkable without importing torch (the CLI's bad-config errors come in well under a second).
if TYPE_CHECKING:
    import torch

    from superad_planning.scoring.selection import CandidateScores


@runtime_checkable
class CandidateScorer(Protocol):
    """Scores K candidates per sample from their confidence and the evidence it declares, and picks one."""

    name: ClassVar[str]
    """Registry key, the value of `ScoringConfig.mode` that selects this scorer."""
    evidence: ClassVar[Evidence]
    """The evidence the scorer reads; the caller computes exactly this one."""

    def score(
        self,
        trajectories: torch.Tensor,
        confidence_logits: torch.Tensor,
        evidence: ScoringEvidence,
        config: ScoringConfig,
    ) -> CandidateScores:
        """Candidates (B, K, T, 3) ego frame and their confidence logits (B, K) -> the selection."""
        ...


S = TypeVar("S")

SCORERS: dict[str, CandidateScorer] = {}
"""Registered scorers by name, each with its default config (its dataclass defaults)."""


def register_scorer(scorer: S) -> S:
    """Register a scorer instance, or a scorer class with its defaults (usable as a class decorator).

    Returns its argument. Raises ValueError if the object does not follow `CandidateScorer` or its name is
    taken (unregister with `del SCORERS[name]`).
    """
    instance = scorer() if isinstance(scorer, type) else scorer
    name = getattr(instance, "name", None)
    if not isinstance(name, str) or not name:
        raise ValueError(f"register_scorer: {instance!r} needs a non-empty str class attribute `name`")
    if not isinstance(getattr(instance, "evidence", None), Evidence):
        raise ValueError(
            f"register_scorer: scorer {name!r} needs an `evidence` class attribute (an Evidence)"
        )
    if not callable(getattr(instance, "score", None)):
        raise ValueError(f"register_scorer: scorer {name!r} has no score() method")
    if name in SCORERS:
        raise ValueError(f"register_scorer: a scorer named {name!r} is already registered")
    SCORERS[name] = instance
    return scorer


def configured_scorer(name: str, params: Mapping[str, Any] | None = None) -> CandidateScorer:
    """The registered scorer `name` with `params` laid over its default fields.

    Values are converted to the type of the field's default (an int is accepted for a float field, nothing
    else is coerced); unknown names, unknown fields and values the scorer rejects raise ValueError naming
    the scorer and the field.
    """
    if name not in SCORERS:
        raise ValueError(f"mode {name!r} is not one of the registered scorers {sorted(SCORERS)}")
    base = SCORERS[name]
    if not params:
        return base
    fields = {f.name: f for f in dataclasses.fields(base) if f.init} if dataclasses.is_dataclass(base) else {}
    values = {}
    for key, value in params.items():
        if key not in fields:
            raise ValueError(
                f"params.{name}.{key}: scorer {name!r} has no such field (its fields: {sorted(fields)})"
            )
        values[key] = _as_type_of(getattr(base, key), value, f"params.{name}.{key}")
    try:
        return dataclasses.replace(base, **values)
    except ValueError as err:
        raise ValueError(f"params.{name}: {err}") from err


def _as_type_of(default: Any, value: Any, where: str) -> Any:
    if isinstance(default, bool) or isinstance(value, bool):
        if type(value) is not type(default):
            raise ValueError(f"{where}: expected {type(default).__name__}, got {value!r}")
        return value
    if isinstance(default, float) and isinstance(value, int | float):
        return float(value)
    if not isinstance(value, type(default)):
        raise ValueError(f"{where}: expected {type(default).__name__}, got {value!r}")
    return value


def score_candidates(
    trajectories: torch.Tensor,
    confidence_logits: torch.Tensor,
    config: ScoringConfig,
    evidence: ScoringEvidence | None = None,
) -> CandidateScores:
    """Score K candidates (B, K, T, 3) with confidence logits (B, K) by `config.mode`'s scorer and select
    one per sample; `evidence` holds what that scorer's `evidence` kind names."""
    if trajectories.dim() != 4 or trajectories.shape[-1] != 3:
        raise ValueError(
            f"score_candidates: trajectories must be (B, K, T, 3), got {tuple(trajectories.shape)}"
        )
    if tuple(confidence_logits.shape) != tuple(trajectories.shape[:2]):
        raise ValueError(
            f"score_candidates: confidence_logits {tuple(confidence_logits.shape)} do not match trajectories "
            f"{tuple(trajectories.shape[:2])}"
        )
    scorer = config.scorer()
    result = scorer.score(trajectories, confidence_logits, evidence or ScoringEvidence(), config)
    b, k, t, _ = trajectories.shape
    result.check(scorer.name, b, k, t)
    return result
