"""SceneConfig.expert_brake_limit: the expert brakes harder than the limit only in an emergency. The
default (the world every table was trained on, pinned by test_golden_bytes) changes nothing; a lower
limit changes the scenes where the expert braked harder without needing to."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from superad_scenes import profile
from superad_scenes.generate import simulate_scene
from superad_scenes.traffic import EGO_HARD_BRAKE, Vehicle, braking_floor, emergency_need

CFG = profile("cpu")
#: A seed-0 navtrain token whose expert, at the default, brakes at the full 6.5 m/s^2 in its logged
#: frames, first going beyond 4 where a gentler onset would do.
HARD_BRAKE_TOKEN = 81


def _ego_accels(cfg, index: int) -> list[float]:
    sim = simulate_scene("navtrain", index, 0, cfg)
    ego = next(v for v in sim.episode.vehicles if v.is_ego)
    return [entry[4] for entry in ego.log]


def _vehicle(v: float, brake_limit: float) -> Vehicle:
    return Vehicle(
        "ego", 4.0, 2.0, 1.5, None, 0.0, v, v0=10.0, min_gap=2.0, b_max=6.5, brake_limit=brake_limit
    )  # type: ignore[arg-type]


def test_emergency_need_is_the_constant_deceleration_to_the_leaders_speed_within_the_gap() -> None:
    # 10 -> 0 m/s within 14.5 - 2 m: v^2 / (2 d) = 100 / 25.
    assert emergency_need(10.0, 14.5, 0.0, 2.0) == pytest.approx(4.0)
    assert emergency_need(10.0, 14.5, 6.0, 2.0) == pytest.approx((100 - 36) / 25)
    assert emergency_need(10.0, 1.0, 0.0, 2.0) == pytest.approx(100.0)  # the gap floors at 0.5 m
    assert emergency_need(5.0, 3.0, 6.0, 2.0) == 0.0  # not closing in
    assert emergency_need(10.0, math.inf, 0.0, 2.0) == 0.0  # nothing ahead


def test_the_floor_is_the_limit_unless_stopping_needs_more() -> None:
    limited = _vehicle(10.0, 4.0)
    assert braking_floor(limited, math.inf, 0.0) == 4.0
    assert braking_floor(limited, 14.5, 0.0) == 4.0  # exactly the limit is still no emergency
    assert braking_floor(limited, 12.0, 0.0) == 6.5
    assert braking_floor(_vehicle(10.0, math.inf), 50.0, 0.0) == 6.5  # other vehicles: b_max always
    assert braking_floor(_vehicle(10.0, 6.5), 12.0, 0.0) == 6.5


def test_the_default_is_the_hard_limit_and_changes_nothing() -> None:
    assert CFG.expert_brake_limit == EGO_HARD_BRAKE
    # A limit at or above the hard one leaves even the emergency token's log as it is.
    default = _ego_accels(CFG, HARD_BRAKE_TOKEN)
    assert _ego_accels(replace(CFG, expert_brake_limit=EGO_HARD_BRAKE + 1.0), HARD_BRAKE_TOKEN) == default


def test_a_lower_limit_softens_the_onset_and_keeps_the_emergency_stop() -> None:
    default = _ego_accels(CFG, HARD_BRAKE_TOKEN)
    limited = _ego_accels(replace(CFG, expert_brake_limit=4.0), HARD_BRAKE_TOKEN)
    assert min(default) == -EGO_HARD_BRAKE and limited != default
    # Where the default first goes beyond 4 m/s^2 the limited expert stays within it ...
    onset = next(k for k, a in enumerate(default) if a < -4.0)
    assert limited[onset] >= -4.0 - 1e-12
    # ... and it still brakes at the full hard limit when stopping needs it.
    assert min(limited) == -EGO_HARD_BRAKE


def test_a_non_positive_limit_is_refused_with_its_name() -> None:
    with pytest.raises(ValueError, match="expert_brake_limit"):
        replace(CFG, expert_brake_limit=0.0)
