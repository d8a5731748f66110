"""The lr schedule against its closed form, and the NaN guard naming the offending term."""

from __future__ import annotations

import math

import pytest
import torch

from superad.modeling.nan_guard import NonFiniteLossError, check_finite, first_non_finite
from superad.modeling.schedule import warmup_cosine_factor


def test_warmup_is_linear_and_reaches_the_peak() -> None:
    factors = [warmup_cosine_factor(s, warmup_steps=4, total_steps=20, min_ratio=0.1) for s in range(4)]
    assert factors == pytest.approx([0.25, 0.5, 0.75, 1.0])


def test_cosine_matches_the_closed_form_and_ends_at_min_ratio() -> None:
    warmup, total, floor = 5, 105, 0.01

    def factor(step: int) -> float:
        return warmup_cosine_factor(step, warmup_steps=warmup, total_steps=total, min_ratio=floor)

    for step in range(warmup, total + 10):
        progress = min(1.0, (step - warmup) / (total - warmup))
        assert factor(step) == pytest.approx(floor + (1 - floor) * 0.5 * (1 + math.cos(math.pi * progress)))
    assert factor(total) == pytest.approx(floor)
    values = [factor(s) for s in range(warmup, total)]
    assert all(a >= b for a, b in zip(values, values[1:])), "not monotone after warmup"


def test_no_warmup_starts_at_the_peak() -> None:
    assert warmup_cosine_factor(0, warmup_steps=0, total_steps=10, min_ratio=0.0) == 1.0


@pytest.mark.parametrize("bad", [{"total_steps": 0}, {"min_ratio": 1.5}])
def test_schedule_rejects_bad_arguments(bad: dict) -> None:
    kwargs = {"warmup_steps": 1, "total_steps": 10, "min_ratio": 0.1} | bad
    with pytest.raises(ValueError):
        warmup_cosine_factor(3, **kwargs)


def test_guard_names_the_first_non_finite_term() -> None:
    terms = {"perc": torch.tensor(1.0), "det": torch.tensor(float("inf")), "traj": torch.tensor(float("nan"))}
    assert first_non_finite(terms) == "det"
    with pytest.raises(NonFiniteLossError, match=r"loss term 'det' is inf at step 7"):
        check_finite(terms, step=7)
    check_finite({"perc": torch.tensor(2.0), "cls": torch.tensor(0.0)}, step=0)
    assert first_non_finite({"a": torch.tensor(1.0)}) is None
