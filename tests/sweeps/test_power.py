"""The power estimate: its SE formula against simulated paired data sets, the ANOVA pilot, and the
estimate a study prints before it trains."""

from __future__ import annotations

import math
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from superad.cli import main
from superad.sweeps.plan import SweepOptions
from superad.sweeps.power import Components, expected_se, pilot, z_factor
from superad.sweeps.runner import run_sweep
from superad.sweeps.spec import load_study_spec
from superad.sweeps.stats import BootstrapSpec, Draws, replicate_means

REPO = Path(__file__).resolve().parents[2]


def _simulate(rng: np.random.Generator, c: Components, delta: float, s: int, u: int, n: int) -> np.ndarray:
    """(n, s, u) paired differences delta + a_s + b_u + e_su with the components' SDs."""
    a = rng.normal(0, c.seed, (n, s, 1))
    b = rng.normal(0, c.unit, (n, 1, u))
    e = rng.normal(0, c.residual, (n, s, u))
    return delta + a + b + e


@pytest.mark.parametrize(
    "comp",
    [Components(0.0, 25.0, 0.0, "x"), Components(4.0, 15.0, 20.0, "x"), Components(0.0, 0.0, 30.0, "x")],
)
def test_expected_se_matches_the_spread_of_simulated_study_means(comp: Components) -> None:
    rng = np.random.default_rng(7)
    s, u, n = 3, 64, 4000
    means = _simulate(rng, comp, 0.0, s, u, n).mean(axis=(1, 2))
    se = expected_se(comp, s, u)
    # The SD of 4000 simulated means is within ~2.3 % of the truth (1 / sqrt(2 n)); allow 3 SEs of it.
    assert means.std(ddof=1) == pytest.approx(se, rel=0.07)


def test_a_true_difference_of_mde_is_detected_at_the_quoted_power() -> None:
    rng = np.random.default_rng(11)
    comp, s, u, n = Components(2.0, 20.0, 15.0, "x"), 3, 64, 4000
    se = expected_se(comp, s, u)
    mde = z_factor(0.95, 0.8) * se
    means = _simulate(rng, comp, mde, s, u, n).mean(axis=(1, 2))
    detected = np.mean(means - 1.959964 * se > 0)
    assert detected == pytest.approx(0.8, abs=0.03)  # binomial SD at n=4000 is 0.006
    assert z_factor(0.95, 0.8) == pytest.approx(1.959964 + 0.841621, abs=1e-5)
    assert z_factor(0.95, 0.5) == pytest.approx(1.959964, abs=1e-5)


def test_the_bootstrap_behind_the_verdicts_has_about_the_expected_se() -> None:
    """The verdicts come from the paired bootstrap; its spread on one data set estimates the same SE (a
    little above it, as the module says), so the printed MDE is what the verdicts can resolve."""
    rng = np.random.default_rng(3)
    comp, s, u = Components(0.0, 20.0, 15.0, "x"), 3, 64
    ratios = []
    for data in _simulate(rng, comp, 0.0, s, u, 40):
        reps = replicate_means(data, Draws.make(s, u, BootstrapSpec(replicates=1000), salt=len(ratios)))
        ratios.append(reps.std() / expected_se(comp, s, u))
    assert 0.9 < float(np.mean(ratios)) < 1.25


def test_pilot_recovers_the_components_of_a_large_design() -> None:
    rng = np.random.default_rng(5)
    truth = Components(3.0, 12.0, 20.0, "x")
    est = pilot(_simulate(rng, truth, 5.0, 40, 3000, 1)[0])
    assert est.seed == pytest.approx(3.0, rel=0.3)
    assert est.unit == pytest.approx(12.0, rel=0.05)
    assert est.residual == pytest.approx(20.0, rel=0.02)
    assert est.source == "pilot (40 seeds x 3000 units)"
    one = pilot(np.array([[1.0, 3.0, 5.0]]))
    assert (one.seed, one.residual) == (0.0, 0.0) and one.unit == pytest.approx(2.0)
    with pytest.raises(ValueError, match="2 units"):
        pilot(np.ones((3, 1)))


def _expected_line(claim: str, split: str, units: int, sd: float) -> str:
    se = sd / math.sqrt(units)  # the default assumption: all of the per-unit SD is the unit's own
    return (
        f"| {claim} | {split} | {units} | {sd:.1f} | assumed | {se:.2f} | {1.959964 * se:.2f} | "
        f"{z_factor(0.95, 0.8) * se:.2f} |"
    )


def test_power_only_prints_the_cpu_estimate_of_ablation_unc(capsys: pytest.CaptureFixture) -> None:
    assert main(["sweep", str(REPO / "sweeps" / "ablation_unc.yaml"), "--power-only"]) == 0
    out = capsys.readouterr().out
    assert "Power of ablation-unc-cpu before training" in out and "at 3 seeds" in out
    # 512 navhard tokens are 64 two-stage groups of 8; navsafe's units are its 512 tokens.
    assert _expected_line("bev_seg_unc > bev on EPDMS", "navhard", 64, 25.0) in out
    assert _expected_line("bev_seg_unc > bev on EPDMS", "navsafe", 512, 35.0) in out
    assert _expected_line("bev_seg_unc > bev on navhard DAC", "navhard", 64, 25.0) in out
    # The issue's ~9-point effect of a score map is resolvable on navhard at these sizes.
    assert z_factor(0.95, 0.8) * 25.0 / 8 < 9.0


def test_study_prints_its_estimate_before_training_and_uses_finished_cells_as_pilot(
    grid_file: Path, objectives: ModuleType, fast_options: dict, capsys: pytest.CaptureFixture
) -> None:
    spec = load_study_spec(grid_file)
    first = run_sweep(spec, SweepOptions(**fast_options), objective=objectives.fake_objective)
    printed = capsys.readouterr().out
    # Smoke sizes: navhard 4 tokens = 1 group, navsafe 4 tokens; two claims, one on both splits.
    assert printed.startswith("Power of test-grid-smoke before training")  # before the workers start
    assert _expected_line("full > bev on EPDMS", "navsafe", 4, 35.0) in printed
    assert _expected_line("bev > full on navhard DAC", "navhard", 1, 25.0) in printed
    assert first.power_text and first.power_text in printed

    again = run_sweep(spec, SweepOptions(**fast_options), objective=objectives.fake_objective)
    assert "| full > bev on EPDMS | navsafe | 4 |" in again.power_text
    assert "pilot (2 seeds x" in again.power_text  # the finished cells replace the assumption
