"""A stable fingerprint of the settings a PDM-Closed reference was planned with.

A stored reference (`ScoringScene.pdm_reference`) is reusable only under the same mode, scorer constants,
metric table (the proposals are ranked with it) and planner constants. `repr` is not stable across
processes (metric functions print their address), so the configs are encoded canonically: dataclasses
field by field, enums by value, floats by `repr` (exact), callables by module and qualified name.
"""

from __future__ import annotations

import dataclasses
import hashlib
from enum import Enum
from functools import lru_cache

from superad_eval.config import PDMClosedConfig, ScorerConfig


def _encode(value: object, every_field: bool = False) -> str:
    if isinstance(value, Enum):
        return f"{type(value).__name__}.{value.value}"
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        # Fields marked `reference_key: False` (scoring-time traffic) do not change what PDM-Closed plans.
        fields = [
            f for f in dataclasses.fields(value) if every_field or f.metadata.get("reference_key", True)
        ]
        inner = ",".join(f"{f.name}={_encode(getattr(value, f.name), every_field)}" for f in fields)
        return f"{type(value).__name__}({inner})"
    if isinstance(value, (tuple, list)):
        return "(" + ",".join(_encode(v, every_field) for v in value) + ")"
    if isinstance(value, (frozenset, set)):
        return "{" + ",".join(sorted(_encode(v, every_field) for v in value)) + "}"
    if isinstance(value, dict):
        items = sorted(value.items(), key=repr)
        return "{" + ",".join(f"{_encode(k, every_field)}:{_encode(v, every_field)}" for k, v in items) + "}"
    if callable(value):
        return f"fn:{getattr(value, '__module__', '?')}.{getattr(value, '__qualname__', repr(value))}"
    if value is None or isinstance(value, (bool, int, float, str)):
        return f"{type(value).__name__}:{value!r}"
    raise TypeError(f"reference_settings_key: cannot fingerprint a {type(value).__name__} ({value!r})")


@lru_cache(maxsize=64)
def reference_settings_key(scorer: ScorerConfig, planner: PDMClosedConfig) -> str:
    """Hex digest (20 characters, mode first for readability: 'navsim:...' / 'spec:...') of the scorer
    and planner configs; equal configs give equal keys in every process."""
    digest = hashlib.sha256(f"{_encode(scorer)}|{_encode(planner)}".encode()).hexdigest()[:20]
    return f"{scorer.mode.value}:{digest}"


@lru_cache(maxsize=64)
def scoring_settings_key(scorer: ScorerConfig, planner: PDMClosedConfig) -> str:
    """Like `reference_settings_key`, but over every field, the scoring-time traffic ones included: equal
    keys mean equal scores of the same scene and plan (what a memo of scores may be keyed by)."""
    digest = hashlib.sha256(f"{_encode(scorer, True)}|{_encode(planner, True)}".encode()).hexdigest()[:20]
    return f"{scorer.mode.value}:{digest}"
