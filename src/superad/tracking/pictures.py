"""PNG pictures of one scene with a model's outputs: cameras, BEV semantics, S_safe, uncertainty, candidates.

BEV panels follow contracts.md's picture convention (forward up, left on the left): ``raster[::-1, ::-1]``
drawn with the extent (y_max, y_min, x_min, x_max), so ego points plot as (y, x) in metres.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import ListedColormap  # noqa: E402

from superad_contracts import BEV_CLASSES  # noqa: E402

#: One colour per BEV class (background, road, walkway, centerline, static object, vehicle, pedestrian).
CLASS_COLOURS = ("#1b1b1b", "#6e6e6e", "#b59b6d", "#f2e14c", "#8a4fbf", "#2f7ed8", "#e8463a")


@dataclass
class ScenePicture:
    """Everything drawn for one scene (numpy, ego frame; H x W the BEV grid)."""

    token: str
    """Scene token (the title)."""
    images: np.ndarray
    """uint8 (N, H_img, W_img, 3) camera images, tiled left to right."""
    bev_target: np.ndarray
    """int64 (H, W) ground-truth classes."""
    bev_pred: np.ndarray
    """int64 (H, W) predicted classes (argmax of the expected probabilities)."""
    s_safe: np.ndarray
    """float (H, W) S_safe (or the drivable probability for deterministic variants) in [0, 1]."""
    entropy: np.ndarray
    """float (H, W) group entropy H_group in bits."""
    candidates: np.ndarray
    """float (K, 8, 3) planner candidates."""
    chosen: np.ndarray
    """float (8, 3) the selected trajectory."""
    expert: np.ndarray
    """float (8, 3) the expert trajectory."""
    extent: tuple[float, float, float, float]
    """BEV grid (x_min, x_max, y_min, y_max) in metres."""
    caption: str = ""
    """Extra text under the title (variant, scoring mode, per-scene score)."""


def _bev_axes(ax: plt.Axes, raster: np.ndarray, extent: tuple[float, float, float, float], **kwargs) -> None:
    x_min, x_max, y_min, y_max = extent
    ax.imshow(raster[::-1, ::-1], extent=(y_max, y_min, x_min, x_max), interpolation="nearest", **kwargs)
    ax.plot([0.0], [0.0], marker="^", color="white", markersize=6, markeredgecolor="black")
    # Paths may leave the grid; keep every panel on the same metric window.
    ax.set_xlim(y_max, y_min)
    ax.set_ylim(x_min, x_max)
    ax.set_xlabel("y (m, left)")
    ax.set_ylabel("x (m, forward)")


def _draw_paths(ax: plt.Axes, pic: ScenePicture) -> None:
    for cand in pic.candidates:
        ax.plot(cand[:, 1], cand[:, 0], color="#9ecae1", linewidth=0.8, alpha=0.8)
    ax.plot(pic.expert[:, 1], pic.expert[:, 0], color="#31a354", linewidth=2.0, label="expert")
    ax.plot(pic.chosen[:, 1], pic.chosen[:, 0], color="#e6550d", linewidth=2.0, marker=".", label="chosen")
    ax.legend(loc="lower right", fontsize=6)


def render_scene(pic: ScenePicture, path: Path) -> Path:
    """Write the picture of one scene to ``path`` (PNG) and return it."""
    cmap = ListedColormap(CLASS_COLOURS[: len(BEV_CLASSES)])
    fig = plt.figure(figsize=(16, 7.5), dpi=80)
    grid = fig.add_gridspec(2, 4, height_ratios=(1.0, 2.6))
    cam = fig.add_subplot(grid[0, :])
    cam.imshow(np.concatenate(list(pic.images), axis=1))
    cam.set_axis_off()
    cam.set_title(f"{pic.token}  {pic.caption}", fontsize=9)
    panels = [fig.add_subplot(grid[1, i]) for i in range(4)]
    _bev_axes(panels[0], pic.bev_target, pic.extent, cmap=cmap, vmin=0, vmax=len(BEV_CLASSES) - 1)
    panels[0].set_title("BEV ground truth + expert", fontsize=9)
    panels[0].plot(pic.expert[:, 1], pic.expert[:, 0], color="#31a354", linewidth=2.0)
    _bev_axes(panels[1], pic.bev_pred, pic.extent, cmap=cmap, vmin=0, vmax=len(BEV_CLASSES) - 1)
    panels[1].set_title("predicted semantics", fontsize=9)
    _bev_axes(panels[2], pic.s_safe, pic.extent, cmap="RdYlGn", vmin=0.0, vmax=1.0)
    panels[2].set_title("S_safe + candidates / chosen", fontsize=9)
    _draw_paths(panels[2], pic)
    _bev_axes(panels[3], pic.entropy, pic.extent, cmap="magma", vmin=0.0, vmax=1.0)
    panels[3].set_title("uncertainty H_group (bits)", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
