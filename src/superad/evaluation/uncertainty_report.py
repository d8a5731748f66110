"""The uncertainty-quality report of one split: do the candidate uncertainty signals find the drivable
errors, where, and does sigma rise where the world is ambiguous?

Per BEV pixel of every scene it keeps the MC drivable probability p-bar_pos (the batch's one read-out),
the drivable-group error (``p-bar_pos > 0.5`` disagrees with the target's drivable group), the three
candidate signals (H_group of the MC p-bar, H_group of softmax(mu) alone, and sigma averaged over the
classes) and the strata: range (metres from the rear axle), the target-side visibility label
(``bev_visibility``, 0 = occluded or out of view) and the scene's degradation severity. ``compute()``
gives one row per stratum bin: pixels, error rate, AUROC of each signal as an error detector, ECE of
p-bar_pos, mean sigma; plus the reliability diagram of p-bar_pos over the whole split.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd
import torch

from superad_contracts import BEVGrid
from superad_perception.metrics import CalibrationResult, auroc, expected_calibration_error, is_drivable
from superad_perception.uncertainty import group_entropy, positive_prob

#: The candidate uncertainty signals, in table order: H_group of the MC p-bar, H_group of softmax(mu),
#: mean sigma over the classes.
SIGNALS = ("H_mc", "H_mu", "sigma")

#: Range bins (metres from the rear axle): [lo, hi).
RANGE_BINS: tuple[tuple[str, float, float], ...] = (
    ("0-16m", 0.0, 16.0),
    ("16-32m", 16.0, 32.0),
    ("32-48m", 32.0, 48.0),
    ("48m+", 48.0, math.inf),
)
#: Visibility bins: exactly 0 (occluded or out of view), then (lo, hi].
VISIBILITY_BINS: tuple[tuple[str, float, float], ...] = (
    ("unseen", -math.inf, 0.0),
    ("0-0.25", 0.0, 0.25),
    ("0.25-0.5", 0.25, 0.5),
    ("0.5-0.75", 0.5, 0.75),
    ("0.75-1", 0.75, 1.0),
)
#: Severity bins: exactly 0 (clear), then (lo, hi].
SEVERITY_BINS: tuple[tuple[str, float, float], ...] = (
    ("clear", -math.inf, 0.0),
    ("low", 0.0, 1.0 / 3.0),
    ("mid", 1.0 / 3.0, 2.0 / 3.0),
    ("high", 2.0 / 3.0, 1.0),
)


@dataclass(frozen=True)
class PixelTable:
    """Flat per-pixel arrays of a split (P pixels), float64 unless stated."""

    p_pos: np.ndarray
    """MC p-bar_pos in [0, 1]."""
    drivable: np.ndarray
    """bool: the target's class is in the drivable group."""
    h_mc: np.ndarray
    """H_group (bits) of the MC p-bar_pos."""
    h_mu: np.ndarray
    """H_group (bits) of softmax(mu)'s drivable probability."""
    sigma: np.ndarray
    """Mean of sigma over the classes (logit units)."""
    range_m: np.ndarray
    """Distance of the pixel centre from the rear axle (m)."""
    visibility: np.ndarray
    """Target-side visibility in [0, 1]; NaN where the source has none."""
    severity: np.ndarray
    """The scene's degradation severity in [0, 1]; NaN where unknown."""

    @property
    def error(self) -> np.ndarray:
        """bool: the drivable-group decision (p-bar_pos > 0.5) is wrong."""
        return (self.p_pos > 0.5) != self.drivable

    def signal(self, name: str) -> np.ndarray:
        """One of ``SIGNALS``."""
        return {"H_mc": self.h_mc, "H_mu": self.h_mu, "sigma": self.sigma}[name]


def bin_mask(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """bool of a visibility or severity bin: ``values == hi`` for the ``(-inf, 0)`` bin (exactly 0),
    else ``lo < values <= hi``. NaN is in no bin."""
    if lo == -math.inf:
        return values == hi
    return (values > lo) & (values <= hi)


def _range_mask(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """bool of a range bin: ``lo <= values < hi``."""
    return (values >= lo) & (values < hi)


def _row(table: PixelTable, keep: np.ndarray, stratum: str, label: str) -> dict[str, object]:
    error = table.error[keep]
    row: dict[str, object] = {"stratum": stratum, "bin": label, "pixels": int(keep.sum())}
    row["error_rate"] = float(error.mean()) if keep.any() else math.nan
    err_t = torch.from_numpy(error)
    for name in SIGNALS:
        row[f"AUROC_{name}"] = (
            auroc(torch.from_numpy(table.signal(name)[keep]), err_t) if keep.any() else math.nan
        )
    row["ECE"] = (
        expected_calibration_error(
            torch.from_numpy(table.p_pos[keep]), torch.from_numpy(table.drivable[keep])
        ).ece
        if keep.any()
        else math.nan
    )
    row["mean_sigma"] = float(table.sigma[keep].mean()) if keep.any() else math.nan
    return row


def stratified_table(table: PixelTable) -> pd.DataFrame:
    """One row per stratum bin (``all``, then range, visibility and severity bins): pixels, error rate,
    ``AUROC_<signal>`` for each of ``SIGNALS`` (NaN where a bin has no error or only errors), ``ECE`` of
    p-bar_pos and ``mean_sigma``."""
    rows = [_row(table, np.ones(len(table.p_pos), bool), "all", "all")]
    rows += [_row(table, _range_mask(table.range_m, lo, hi), "range", name) for name, lo, hi in RANGE_BINS]
    for stratum, values, bins in (
        ("visibility", table.visibility, VISIBILITY_BINS),
        ("severity", table.severity, SEVERITY_BINS),
    ):
        rows += [_row(table, bin_mask(values, lo, hi), stratum, name) for name, lo, hi in bins]
    return pd.DataFrame(rows)


def reliability_table(result: CalibrationResult) -> pd.DataFrame:
    """The reliability diagram of p-bar_pos as rows: bin edges, mean confidence, observed drivable
    frequency, pixel count."""
    edges = result.bin_edges
    return pd.DataFrame(
        {
            "lo": edges[:-1],
            "hi": edges[1:],
            "confidence": result.bin_confidence,
            "frequency": result.bin_frequency,
            "pixels": result.bin_count,
        }
    )


@dataclass
class SceneMaps:
    """One scene's maps for the sigma-beside-error picture, ``(H, W)`` each on the BEV grid."""

    token: str
    """Scene token."""
    error: np.ndarray
    """bool drivable-group error."""
    sigma: np.ndarray
    """float32 mean sigma over the classes."""
    h_mc: np.ndarray
    """float32 H_group of the MC p-bar."""
    visibility: np.ndarray
    """float32 target-side visibility."""
    target: np.ndarray
    """int64 target classes."""


@dataclass
class UncertaintyResult:
    """A split's report: the stratified table, the reliability diagram and a few scenes' maps."""

    strata: pd.DataFrame
    """``stratified_table``."""
    reliability: pd.DataFrame
    """``reliability_table`` of p-bar_pos over every pixel."""
    ece: float
    """ECE of p-bar_pos over every pixel."""
    scenes: list[SceneMaps]
    """The first scenes' maps, as many as asked for."""


class UncertaintyReport:
    """Accumulates one split's pixels batch by batch; ``compute()`` gives the ``UncertaintyResult``."""

    def __init__(self, grid: BEVGrid, drivable: Sequence[int], num_scenes: int = 0) -> None:
        self.grid = grid
        self.drivable = tuple(drivable)
        self.num_scenes = num_scenes
        centres = grid.pixel_centers()
        self._range = np.hypot(centres[..., 0], centres[..., 1]).astype(np.float64)
        self._parts: list[dict[str, np.ndarray]] = []
        self.scenes: list[SceneMaps] = []

    @torch.no_grad()
    def update(
        self,
        p_pos: torch.Tensor,
        seg_mu: torch.Tensor,
        seg_sigma: torch.Tensor,
        bev_semantic: torch.Tensor,
        visibility: torch.Tensor,
        severity: Sequence[float],
        tokens: Sequence[str],
    ) -> None:
        """Add a batch: the read-out's p-bar_pos (B, H, W), the head's mu and sigma (B, K, H, W), the
        targets (B, H, W) and visibility (B, H, W), and each scene's severity and token."""
        b = p_pos.shape[0]
        if len(severity) != b or len(tokens) != b:
            raise ValueError(
                f"UncertaintyReport.update: {b} maps but {len(severity)} severities, {len(tokens)} tokens"
            )
        p = p_pos.float().cpu()
        h_mc = group_entropy(p)
        h_mu = group_entropy(positive_prob(torch.softmax(seg_mu.float().cpu(), dim=1), self.drivable))
        sigma = seg_sigma.float().cpu().mean(dim=1)
        drivable = is_drivable(bev_semantic.cpu(), self.drivable)
        vis = visibility.float().cpu()
        sev = torch.tensor([float(s) for s in severity], dtype=torch.float64)[:, None, None].expand(p.shape)
        self._parts.append(
            {
                "p_pos": p.double().numpy().ravel(),
                "drivable": drivable.numpy().ravel(),
                "h_mc": h_mc.double().numpy().ravel(),
                "h_mu": h_mu.double().numpy().ravel(),
                "sigma": sigma.double().numpy().ravel(),
                "range_m": np.broadcast_to(self._range, p.shape).ravel().copy(),
                "visibility": vis.double().numpy().ravel(),
                "severity": sev.numpy().ravel().copy(),
            }
        )
        for i in range(b):
            if len(self.scenes) >= self.num_scenes:
                break
            self.scenes.append(
                SceneMaps(
                    token=tokens[i],
                    error=((p[i] > 0.5) != drivable[i]).numpy(),
                    sigma=sigma[i].numpy(),
                    h_mc=h_mc[i].numpy(),
                    visibility=vis[i].numpy(),
                    target=bev_semantic[i].cpu().numpy(),
                )
            )

    def pixels(self) -> PixelTable:
        """Every pixel added so far."""
        if not self._parts:
            raise ValueError("UncertaintyReport: no batch was added")
        cat = {k: np.concatenate([part[k] for part in self._parts]) for k in self._parts[0]}
        return PixelTable(**cat)

    def compute(self) -> UncertaintyResult:
        """The stratified table, the reliability diagram of p-bar_pos and the kept scenes' maps."""
        table = self.pixels()
        calib = expected_calibration_error(torch.from_numpy(table.p_pos), torch.from_numpy(table.drivable))
        return UncertaintyResult(stratified_table(table), reliability_table(calib), calib.ece, self.scenes)
