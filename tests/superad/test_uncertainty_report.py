"""The uncertainty report's stratified AUROC / ECE / mean sigma against brute-force references on
hand-made pixels, and its per-pixel signals against their definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from superad.evaluation.uncertainty_report import (
    RANGE_BINS,
    SEVERITY_BINS,
    SIGNALS,
    VISIBILITY_BINS,
    PixelTable,
    UncertaintyReport,
    stratified_table,
)
from superad_contracts import BEVGrid


def _pairwise_auroc(score: np.ndarray, positive: np.ndarray) -> float:
    """Every (positive, negative) pair: 1 when the positive scores higher, 1/2 on a tie."""
    pos, neg = score[positive], score[~positive]
    if len(pos) == 0 or len(neg) == 0:
        return math.nan
    wins = sum(float((p > neg).sum()) + 0.5 * float((p == neg).sum()) for p in pos)
    return wins / (len(pos) * len(neg))


def _loop_ece(p: np.ndarray, y: np.ndarray, bins: int = 15) -> float:
    total = 0.0
    for k in range(bins):
        lo, hi = k / bins, (k + 1) / bins
        m = (p >= lo) & ((p < hi) if k < bins - 1 else (p <= hi))
        if m.any():
            total += m.sum() * abs(p[m].mean() - y[m].mean())
    return total / len(p)


def _pixels(n: int = 700) -> PixelTable:
    rng = np.random.default_rng(7)
    vis = rng.choice([0.0, 0.1, 0.25, 0.3, 0.6, 0.75, 0.9, 1.0, math.nan], n)
    sev = rng.choice([0.0, 0.2, 1 / 3, 0.5, 0.9, 1.0], n)
    drivable = rng.random(n) < 0.5
    p = np.clip(np.where(drivable, 0.7, 0.3) + rng.normal(0, 0.25, n), 0, 1)
    # Rounded signals: ties must count 1/2, as in the pairwise reference.
    return PixelTable(
        p_pos=p,
        drivable=drivable,
        h_mc=np.round(rng.random(n), 1),
        h_mu=np.round(rng.random(n), 2),
        sigma=np.round(rng.random(n) * 2, 1),
        range_m=rng.uniform(0, 60, n),
        visibility=vis,
        severity=sev,
    )


def test_stratified_auroc_ece_and_sigma_match_brute_force() -> None:
    table = _pixels()
    frame = stratified_table(table)
    error = (table.p_pos > 0.5) != table.drivable
    masks = {("all", "all"): np.ones(len(error), bool)}
    for name, lo, hi in RANGE_BINS:
        masks[("range", name)] = (table.range_m >= lo) & (table.range_m < hi)
    for stratum, values, bins in (
        ("visibility", table.visibility, VISIBILITY_BINS),
        ("severity", table.severity, SEVERITY_BINS),
    ):
        for name, lo, hi in bins:
            masks[(stratum, name)] = (
                values == 0 if name in ("unseen", "clear") else (values > lo) & (values <= hi)
            )
    assert len(frame) == len(masks)
    for row in frame.itertuples(index=False):
        m = masks[(row.stratum, row.bin)]
        assert row.pixels == m.sum()
        if not m.any():
            continue
        assert row.error_rate == pytest.approx(error[m].mean())
        for name in SIGNALS:
            ref = _pairwise_auroc(table.signal(name)[m], error[m])
            got = getattr(row, f"AUROC_{name}")
            assert (math.isnan(ref) and math.isnan(got)) or got == pytest.approx(ref, abs=1e-12), (row, name)
        assert row.ECE == pytest.approx(_loop_ece(table.p_pos[m], table.drivable[m].astype(float)), abs=1e-12)
        assert row.mean_sigma == pytest.approx(table.sigma[m].mean())
    # NaN visibility (no label) is in no visibility bin.
    vis_rows = frame[frame["stratum"] == "visibility"]
    assert vis_rows["pixels"].sum() == np.isfinite(table.visibility).sum()


def test_report_signals_follow_their_definitions() -> None:
    grid = BEVGrid(0.0, 8.0, -4.0, 4.0, 2.0)  # 4 x 4
    torch.manual_seed(0)
    b, k = 2, 7
    mu = torch.randn(b, k, 4, 4)
    sigma = torch.rand(b, k, 4, 4)
    p_pos = torch.rand(b, 4, 4)
    target = torch.randint(0, k, (b, 4, 4))
    vis = torch.rand(b, 4, 4)
    report = UncertaintyReport(grid, (1, 3), num_scenes=1)
    report.update(p_pos, mu, sigma, target, vis, [0.0, 0.8], ["a", "b"])
    px = report.pixels()
    soft = torch.softmax(mu, dim=1)
    q = (soft[:, 1] + soft[:, 3]).double().numpy().ravel()
    h_ref = -(q * np.log2(q) + (1 - q) * np.log2(1 - q))
    np.testing.assert_allclose(px.h_mu, h_ref, atol=1e-5)
    pp = p_pos.double().numpy().ravel()
    np.testing.assert_allclose(px.h_mc, -(pp * np.log2(pp) + (1 - pp) * np.log2(1 - pp)), atol=1e-5)
    np.testing.assert_allclose(px.sigma, sigma.mean(1).double().numpy().ravel(), atol=1e-6)
    np.testing.assert_array_equal(px.drivable, np.isin(target.numpy(), (1, 3)).ravel())
    np.testing.assert_array_equal(px.severity, np.repeat([0.0, 0.8], 16))
    centres = grid.pixel_centers()
    np.testing.assert_allclose(px.range_m[:16], np.hypot(centres[..., 0], centres[..., 1]).ravel())
    assert [s.token for s in report.scenes] == ["a"]
    np.testing.assert_array_equal(
        report.scenes[0].error, (p_pos[0] > 0.5).numpy() != np.isin(target[0], (1, 3))
    )
    with pytest.raises(ValueError, match="severities"):
        report.update(p_pos, mu, sigma, target, vis, [0.0], ["a", "b"])
