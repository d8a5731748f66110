"""Perception's camera model agrees with the renderer's: a BEV ground cell, projected by
`superad_perception.geometry.project_points` with the sample's own intrinsics and extrinsics, lands on
image pixels of its own kind (grey asphalt for road cells, coloured terrain for background cells).

The independent reference is the rendered image itself: if the two packages disagreed on an axis (a
mirrored y, camera x/y swapped, a wrong mount), the colours read at the projections would stop telling
road from terrain apart.
"""

from __future__ import annotations

import dataclasses

import torch
import torch.nn.functional as F

from superad_contracts import BEV_CLASSES
from superad_perception.geometry import project_points
from superad_perception.grid import cell_centers
from superad_perception.metrics import auroc
from superad_scenes.config import DegradationConfig, DegradationOverride, SceneConfig
from superad_scenes.generate import generate_sample

ROAD, BACKGROUND = BEV_CLASSES.index("road"), BEV_CLASSES.index("background")
#: The cpu world in clear weather, without worn markings.
CLEAR = dataclasses.replace(
    SceneConfig(),
    degradation_override=DegradationOverride("clear", 0.0),
    degradation=dataclasses.replace(DegradationConfig(), ambiguous_fraction=0.0),
)


def _saturation_auroc(samples: list, flip_y: bool) -> float:
    """AUROC of colour saturation (max - min channel) read at each road / background cell's projection
    (nearest pixel, cells under 20 m of camera depth) as a detector of background cells."""
    centres = cell_centers(CLEAR.bev).reshape(-1, 2)
    if flip_y:
        centres = centres * torch.tensor([1.0, -1.0])
    points = torch.cat([centres, torch.zeros(len(centres), 1)], dim=1)[None]
    saturation, is_background = [], []
    for sample in samples:
        images = torch.as_tensor(sample.images).permute(0, 3, 1, 2).float() / 255
        proj = project_points(
            points,
            torch.as_tensor(sample.intrinsics)[None].float(),
            torch.as_tensor(sample.cam_to_ego)[None].float(),
            tuple(images.shape[-2:]),
            min_depth=0.5,
        )
        colours = F.grid_sample(images, proj.grid[0][:, None], mode="nearest", align_corners=False)[:, :, 0]
        labels = torch.as_tensor(sample.bev_semantic).reshape(-1)
        for cam in range(images.shape[0]):
            keep = proj.valid[0, cam] & (proj.depth[0, cam] < 20.0)
            keep &= (labels == ROAD) | (labels == BACKGROUND)
            rgb = colours[cam].T[keep]
            saturation.append(rgb.max(dim=1).values - rgb.min(dim=1).values)
            is_background.append(labels[keep] == BACKGROUND)
    return float(auroc(torch.cat(saturation), torch.cat(is_background)))


def test_projected_ground_cells_land_on_their_own_kind_of_pixel() -> None:
    samples = [generate_sample("navtrain", index, 0, CLEAR) for index in range(8)]
    true, mirrored = _saturation_auroc(samples, flip_y=False), _saturation_auroc(samples, flip_y=True)
    # Measured 0.89 with the true projection and 0.74 with the ego y axis mirrored (8 clear cpu scenes).
    assert true > 0.85, true
    assert true - mirrored > 0.1, (true, mirrored)
