"""The paired bootstrap: coverage on simulated studies with a known effect, verdicts on hand-made data."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from superad.sweeps.stats import (
    INCONCLUSIVE,
    NO_DATA,
    REFUTED,
    REPRODUCED,
    BootstrapSpec,
    Claim,
    ClaimError,
    Draws,
    align_split,
    claim_lines,
    estimate,
    parse_claim,
    replicate_means,
    row_estimate,
    verdict,
)

ROWS = ("bev", "bev_seg_unc", "full")
SPLITS = ("navhard", "navsafe")
METRICS = ("DAC", "EPDMS")


def _frame(values: np.ndarray, metric: str = "EPDMS", prefix: str = "u") -> pd.DataFrame:
    return pd.DataFrame({"unit": [f"{prefix}{i:03d}" for i in range(len(values))], metric: values})


def test_claims_parse_in_both_directions_and_name_what_is_wrong() -> None:
    claim = parse_claim("bev_seg_unc > bev on navhard DAC", ROWS, SPLITS, METRICS)
    assert claim == Claim("bev_seg_unc > bev on navhard DAC", "bev_seg_unc", "bev", "DAC", "navhard")
    flipped = parse_claim("bev < full on EPDMS", ROWS, SPLITS, METRICS)
    assert (flipped.better, flipped.worse, flipped.split) == ("full", "bev", None)
    for text, message in [
        ("full beats bev", "not of the form"),
        ("full > nope on DAC", "unknown row 'nope'"),
        ("full > bev on navtest DAC", "split 'navtest'"),
        ("full > bev on navhard LK", "metric 'LK'"),
        ("full > full on DAC", "itself"),
    ]:
        with pytest.raises(ClaimError, match=message):
            parse_claim(text, ROWS, SPLITS, METRICS)


def test_verdicts_follow_the_interval() -> None:
    assert verdict(0.5, 3.0) == REPRODUCED
    assert verdict(-3.0, -0.1) == REFUTED
    assert verdict(-1.0, 2.0) == INCONCLUSIVE
    assert verdict(0.0, 2.0) == INCONCLUSIVE  # touching 0 does not exclude it
    assert verdict(math.nan, math.nan) == NO_DATA


def test_hand_made_studies_get_the_expected_verdicts() -> None:
    """full beats bev on every unit (reproduced); bev_seg_unc loses to bev everywhere (so its claim is
    refuted); on navsafe full and bev alternate +-1 around the same mean (inconclusive)."""
    rng = np.random.default_rng(1)
    base = rng.uniform(0.2, 0.8, size=40)
    alternating = np.where(np.arange(40) % 2 == 0, 0.01, -0.01)
    hard = {
        "bev": {s: _frame(base) for s in (0, 1)},
        "full": {s: _frame(base + 0.10 + 0.01 * s) for s in (0, 1)},
        "bev_seg_unc": {s: _frame(base - 0.05) for s in (0, 1)},
    }
    safe = {
        "bev": {s: _frame(base) for s in (0, 1)},
        "full": {s: _frame(base + alternating) for s in (0, 1)},
        "bev_seg_unc": {s: _frame(base) for s in (0, 1)},
    }
    data = {"navhard": align_split("navhard", hard), "navsafe": align_split("navsafe", safe)}
    claims = [
        parse_claim("full > bev on EPDMS", ROWS, SPLITS, METRICS),
        parse_claim("bev_seg_unc > bev on navhard EPDMS", ROWS, SPLITS, METRICS),
    ]
    table = claim_lines(claims, data, SPLITS, BootstrapSpec(replicates=500), scale=100.0)
    got = {(r["claim"], r["split"]): r for r in table.to_dict("records")}
    hard_full = got[("full > bev on EPDMS", "navhard")]
    assert hard_full["verdict"] == REPRODUCED and hard_full["diff"] == pytest.approx(10.5)
    assert hard_full["n_seeds"] == 2 and hard_full["n_units"] == 40
    assert got[("full > bev on EPDMS", "navsafe")]["verdict"] == INCONCLUSIVE
    refuted = got[("bev_seg_unc > bev on navhard EPDMS", "navhard")]
    assert refuted["verdict"] == REFUTED and refuted["diff"] == pytest.approx(-5.0)
    assert refuted["lo"] == pytest.approx(-5.0) and refuted["hi"] == pytest.approx(-5.0)
    assert len(table) == 3


def test_missing_row_gives_no_data_and_misaligned_units_are_an_error() -> None:
    frames = {"bev": {0: _frame(np.ones(5))}}
    data = {"navhard": align_split("navhard", frames)}
    claim = parse_claim("full > bev on navhard EPDMS", ROWS, SPLITS, METRICS)
    line = claim_lines([claim], data, SPLITS, BootstrapSpec(replicates=100), 100.0).iloc[0]
    assert line["verdict"] == NO_DATA and line["n_seeds"] == 0
    with pytest.raises(ValueError, match="row 'full' seed 1 scored 4 units"):
        align_split("navhard", {"bev": {0: _frame(np.ones(5))}, "full": {1: _frame(np.ones(4))}})


def test_replicate_means_are_weighted_means_of_the_drawn_cells_skipping_nan() -> None:
    scores = np.array([[1.0, 2.0, math.nan], [4.0, 5.0, 6.0]])
    draws = Draws(np.array([[2.0, 0.0], [1.0, 1.0]]), np.array([[0.0, 1.0, 2.0], [3.0, 0.0, 0.0]]))
    # replicate 0: seed 0 twice, units 1 and 2 twice: values 2 (x2 seeds x1), NaN skipped -> 2.
    # replicate 1: both seeds, unit 0 three times: (1 + 4) / 2.
    np.testing.assert_allclose(replicate_means(scores, draws), [2.0, 2.5])


def _simulated_study(rng: np.random.Generator, n_seeds: int, n_units: int, effect: float) -> np.ndarray:
    """(S, U) paired differences (points) shaped like the measured ones: a unit's EPDMS is 0 or 100 and
    the two rows mostly agree; per (seed, unit) row A alone passes with probability r_u + effect / 200 and
    row B alone with r_u - effect / 200, r_u ~ U(0.045, 0.06) (unit heterogeneity), every seed independent.
    The true mean difference is ``effect``; the paired SD is ~30 points, as measured in the issue."""
    r = rng.uniform(0.045, 0.06, size=n_units)
    draw = rng.random((n_seeds, n_units))
    up = draw < r + effect / 200
    down = (draw >= r + effect / 200) & (draw < 2 * r)
    return 100.0 * (up.astype(float) - down.astype(float))


def test_interval_covers_the_true_difference_in_at_least_90_percent_of_simulated_studies() -> None:
    rng = np.random.default_rng(2024)
    spec = BootstrapSpec(replicates=1000, seed=7)
    covered, excluded_zero, n_sets = 0, 0, 200
    for k in range(n_sets):
        diff = _simulated_study(rng, n_seeds=3, n_units=64, effect=9.0)
        assert 15.0 < diff.std() < 45.0
        est = estimate(diff, Draws.make(3, 64, spec, salt=k), spec.level)
        covered += est.lo <= 9.0 <= est.hi
        excluded_zero += est.lo > 0
    assert covered / n_sets >= 0.90
    # Not vacuous: the intervals are narrow enough to detect the 9-point effect most of the time.
    assert excluded_zero / n_sets > 0.5


def test_row_interval_uses_the_same_units_and_seeds() -> None:
    values = np.linspace(0.0, 1.0, 11)
    data = align_split("navsafe", {"bev": {0: _frame(values), 1: _frame(values)}})
    est = row_estimate(data, "bev", "EPDMS", 0, BootstrapSpec(replicates=400), 100.0)
    assert est.mean == pytest.approx(50.0)
    assert est.lo < 50.0 < est.hi
    # The bootstrap SE of a mean of 11 points spread 0..100 is ~ sd / sqrt(11) ~ 10: a 95 % interval ~ 40.
    assert 25.0 < est.hi - est.lo < 55.0
