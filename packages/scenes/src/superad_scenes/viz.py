"""Contact sheets of a SceneSample: every camera, the BEV raster with lanes, agents and the expert path."""

from __future__ import annotations

import cv2
import numpy as np

from superad_contracts import BEVGrid, SceneSample
from superad_scenes.geometry import box_corners

#: Display colour per BEV class (RGB).
BEV_COLORS = np.array(
    [
        [30, 30, 30],
        [110, 110, 115],
        [170, 150, 110],
        [240, 240, 240],
        [230, 120, 30],
        [60, 140, 240],
        [240, 60, 60],
    ],
    np.uint8,
)
BEV_PANEL = 320


def _bev_panel(sample: SceneSample, grid: BEVGrid) -> np.ndarray:
    """BEV raster forward-up, left-left (``raster[::-1, ::-1]``), scaled, with vector overlays."""
    raster = sample.bev_semantic[::-1, ::-1]
    img = BEV_COLORS[raster]
    scale = BEV_PANEL / max(grid.height, grid.width)
    img = cv2.resize(
        img, (int(grid.width * scale), int(grid.height * scale)), interpolation=cv2.INTER_NEAREST
    )

    def to_px(xy: np.ndarray) -> np.ndarray:
        rc = grid.ego_to_pixel(xy)
        col = (grid.width - rc[..., 1]) * scale
        row = (grid.height - rc[..., 0]) * scale
        return np.round(np.stack([col, row], -1) * 4).astype(np.int32)

    for pl, lab, m in zip(sample.map_polylines, sample.map_labels, sample.map_mask):
        if m:
            color = (255, 255, 0) if lab == 0 else (0, 220, 120)
            cv2.polylines(img, [to_px(pl)], False, color, 1, cv2.LINE_AA, shift=2)
    for box, lab, m in zip(sample.agent_boxes, sample.agent_labels, sample.agent_mask):
        if m:
            c = box_corners(box[0], box[1], box[2], box[3], box[4])
            color = (0, 255, 255) if lab == 0 else (255, 0, 255)
            cv2.polylines(img, [to_px(c)], True, color, 1, cv2.LINE_AA, shift=2)
    ego = box_corners(1.461, 0.0, 0.0, 5.176, 2.297)
    cv2.fillPoly(img, [to_px(ego)], (255, 255, 255), cv2.LINE_AA, shift=2)
    traj = np.concatenate([[[0.0, 0.0]], sample.trajectory[:, :2]])
    cv2.polylines(img, [to_px(traj)], False, (255, 40, 40), 2, cv2.LINE_AA, shift=2)
    for p, follow in zip(sample.trajectory, sample.lane_follow):
        cv2.circle(
            img,
            tuple(int(v) for v in to_px(p[:2])),
            3 * 4,
            (40, 255, 40) if follow else (255, 40, 40),
            -1,
            cv2.LINE_AA,
            shift=2,
        )
    return img


def contact_sheet(sample: SceneSample, grid: BEVGrid) -> np.ndarray:
    """RGB uint8 picture: cameras on top (left to right as configured), BEV and a legend below."""
    cams = sample.images
    n, h, w, _ = cams.shape
    scale = max(1, int(np.ceil(256 / w)))
    row = np.concatenate(
        [cv2.resize(c, (w * scale, h * scale), interpolation=cv2.INTER_NEAREST) for c in cams], 1
    )
    names = sample.metadata.get("cameras", [f"cam{i}" for i in range(n)])
    for i, name in enumerate(names):
        cv2.putText(
            row, name, (i * w * scale + 4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 0), 1, cv2.LINE_AA
        )
    bev = _bev_panel(sample, grid)
    md = sample.metadata
    lines = [
        f"{sample.split}  token {sample.token}",
        f"type {md.get('scenario_type')}  role {md.get('role')}",
        f"weather {md.get('weather')}  severity {md.get('severity')}",
        f"speed {sample.ego_status[4]:.1f} m/s  accel {sample.ego_status[6]:.1f}",
        f"command {['left', 'straight', 'right', 'unknown'][int(np.argmax(sample.ego_status[:4]))]}",
        f"agents {int(sample.agent_mask.sum())}  map elements {int(sample.map_mask.sum())}",
        f"M_gt {''.join('1' if f else '0' for f in sample.lane_follow)}",
        "BEV: road grey, walkway tan, centerline white,",
        "static orange, vehicle blue, pedestrian red;",
        "boxes cyan/magenta, boundary yellow, divider green,",
        "expert path red, dots green = lane-following",
    ]
    width = max(row.shape[1], bev.shape[1] + 380)
    text = np.full((bev.shape[0], width - bev.shape[1], 3), 20, np.uint8)
    for k, line in enumerate(lines):
        cv2.putText(
            text, line, (10, 22 + 20 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (230, 230, 230), 1, cv2.LINE_AA
        )
    bottom = np.concatenate([bev, text], 1)
    if row.shape[1] < width:
        row = np.concatenate([row, np.zeros((row.shape[0], width - row.shape[1], 3), np.uint8)], 1)
    return np.concatenate([row, bottom[:, :width]], 0)


def save_png(path, rgb: np.ndarray) -> None:
    """Write an RGB image as PNG (cv2 wants BGR); raises OSError naming the path on failure."""
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise OSError(f"could not write PNG to {path}")
