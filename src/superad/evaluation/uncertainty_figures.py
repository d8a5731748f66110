"""PNG figures of an uncertainty report: the reliability diagram of p-bar_pos, mean sigma per visibility
and severity bin, and per scene the mean sigma map beside the drivable-error map.

BEV panels follow contracts.md's picture convention (forward up, left on the left), as
``superad.tracking.pictures`` draws them.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

from superad.evaluation.uncertainty_report import SIGNALS, SceneMaps, UncertaintyResult  # noqa: E402
from superad.tracking.pictures import CLASS_COLOURS, _bev_axes  # noqa: E402
from superad_contracts import BEV_CLASSES  # noqa: E402


def reliability_figure(result: UncertaintyResult, title: str, path: Path) -> Path:
    """Reliability diagram of p-bar_pos (observed drivable frequency per confidence bin, bin sizes under
    it) to ``path``."""
    rel = result.reliability
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(5, 6), dpi=90, height_ratios=(3, 1), sharex=True)
    centres = (rel["lo"] + rel["hi"]) / 2
    top.plot([0, 1], [0, 1], color="grey", linestyle="--", linewidth=1, label="calibrated")
    top.bar(
        centres, rel["frequency"], width=rel["hi"] - rel["lo"], alpha=0.6, edgecolor="black", label="observed"
    )
    top.plot(rel["confidence"], rel["frequency"], marker="o", color="#e6550d", label="mean p-bar_pos")
    top.set_ylabel("drivable frequency")
    top.set_title(f"{title}: ECE {100 * result.ece:.2f} %", fontsize=9)
    top.legend(fontsize=7, loc="upper left")
    bottom.bar(centres, rel["pixels"], width=rel["hi"] - rel["lo"], color="#3182bd")
    bottom.set_yscale("log")
    bottom.set_xlabel("p-bar_pos")
    bottom.set_ylabel("pixels")
    fig.tight_layout()
    return _save(fig, path)


def strata_figure(result: UncertaintyResult, title: str, path: Path) -> Path:
    """Per stratum (range, visibility, severity): AUROC of each signal and mean sigma per bin."""
    strata = [s for s in ("range", "visibility", "severity") if s in set(result.strata["stratum"])]
    fig, axes = plt.subplots(2, len(strata), figsize=(4.2 * len(strata), 6), dpi=90, squeeze=False)
    for j, name in enumerate(strata):
        rows = result.strata[result.strata["stratum"] == name]
        x = np.arange(len(rows))
        for k, signal in enumerate(SIGNALS):
            axes[0, j].bar(x + (k - 1) * 0.27, rows[f"AUROC_{signal}"], width=0.27, label=signal)
        axes[0, j].set_ylim(0.4, 1.0)
        axes[0, j].set_title(f"{title}: error AUROC by {name}", fontsize=9)
        axes[0, j].set_xticks(x, rows["bin"], fontsize=7)
        axes[0, j].legend(fontsize=6)
        axes[1, j].plot(x, rows["mean_sigma"], marker="o")
        axes[1, j].set_xticks(x, rows["bin"], fontsize=7)
        axes[1, j].set_title(f"mean sigma by {name}", fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def scene_figure(scene: SceneMaps, extent: tuple[float, float, float, float], path: Path) -> Path:
    """One scene: target classes, visibility, drivable-group error, mean sigma and H_group maps."""
    fig, axes = plt.subplots(1, 5, figsize=(17, 4), dpi=80)
    cmap = ListedColormap(CLASS_COLOURS[: len(BEV_CLASSES)])
    _bev_axes(axes[0], scene.target, extent, cmap=cmap, vmin=0, vmax=len(BEV_CLASSES) - 1)
    axes[0].set_title("BEV ground truth", fontsize=9)
    _bev_axes(axes[1], scene.visibility, extent, cmap="gray", vmin=0.0, vmax=1.0)
    axes[1].set_title("visibility (target side)", fontsize=9)
    _bev_axes(axes[2], scene.error.astype(np.float32), extent, cmap="Reds", vmin=0.0, vmax=1.0)
    axes[2].set_title(f"drivable error ({100 * scene.error.mean():.1f} %)", fontsize=9)
    _bev_axes(axes[3], scene.sigma, extent, cmap="viridis")
    image = axes[3].images[-1]
    fig.colorbar(image, ax=axes[3], fraction=0.046)
    axes[3].set_title("mean sigma (logit)", fontsize=9)
    _bev_axes(axes[4], scene.h_mc, extent, cmap="magma", vmin=0.0, vmax=1.0)
    axes[4].set_title("H_group of MC p-bar (bits)", fontsize=9)
    fig.suptitle(scene.token, fontsize=9)
    fig.tight_layout()
    return _save(fig, path)


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
