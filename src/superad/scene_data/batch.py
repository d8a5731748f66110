"""``Batch``: ``SceneSample``s stacked for the model (one typed dataclass), and the image conversion.

Every tensor field is the ``superad_contracts.SceneSample`` array of the same name with a leading batch
dimension B, dtypes kept (images stay uint8 so loaders move a quarter of the bytes; the model converts
them with ``images_to_float``). Frames are SceneSample's: the ego frame of each scene's t = 0 pose (x
forward, y left, origin at the rear axle, metres, headings in radians). ``N`` cameras of
``H_img x W_img`` pixels, ``(H, W)`` the BEV grid, ``A`` agent rows (30), ``E`` map elements of ``P``
points.

Lightning moves a batch between devices by calling its ``to`` (``move_data_to_device`` treats any object
with a ``to`` method as transferable), so ``transfer_batch_to_device`` needs no override.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from superad_contracts import ARRAY_FIELDS, SceneSample


@dataclass
class Batch:
    """B scenes' model inputs and targets (see the module docstring for frames and letters)."""

    token: list[str]
    """The B scene tokens, in batch order."""
    images: torch.Tensor
    """uint8 ``(B, N, H_img, W_img, 3)``: RGB of the current frame of each camera."""
    intrinsics: torch.Tensor
    """float32 ``(B, N, 3, 3)``: pinhole K per camera (pixels)."""
    cam_to_ego: torch.Tensor
    """float32 ``(B, N, 4, 4)``: camera frame (x right, y down, z forward; OpenCV) to ego frame."""
    bev_semantic: torch.Tensor
    """int64 ``(B, H, W)``: BEV class per pixel (superad-contracts ``BEV_CLASSES``)."""
    bev_visibility: torch.Tensor
    """float32 ``(B, H, W)`` in [0, 1] (NaN = unknown): how well the cameras show each BEV pixel. A
    target-side label for the uncertainty report's strata; the model never reads it
    (tests/superad/test_visibility_not_an_input.py)."""
    agent_boxes: torch.Tensor
    """float32 ``(B, A, 5)``: agent boxes (x, y, heading, length, width); zero rows past the mask."""
    agent_mask: torch.Tensor
    """bool ``(B, A)``: which agent rows are real."""
    agent_labels: torch.Tensor
    """int64 ``(B, A)``: 0 vehicle, 1 pedestrian (0 on padding rows)."""
    map_polylines: torch.Tensor
    """float32 ``(B, E, P, 2)``: (x, y) points of road boundaries and lane dividers."""
    map_labels: torch.Tensor
    """int64 ``(B, E)``: 0 road boundary, 1 lane divider."""
    map_mask: torch.Tensor
    """bool ``(B, E)``: which map rows are real."""
    trajectory: torch.Tensor
    """float32 ``(B, 8, 3)``: expert future poses (x, y, heading) at t = 0.5 .. 4.0 s."""
    lane_follow: torch.Tensor
    """bool ``(B, 8)``: M_gt, whether each expert pose follows its lane centerline."""
    ego_status: torch.Tensor
    """float32 ``(B, 8)``: command one-hot (left, straight, right, unknown), velocity (2), acceleration
    (2)."""
    centerline_segments: torch.Tensor | None = None
    """float32 ``(B, S, 2, 2)``: ego-frame (start, end) segments of the map's vector lane centerlines near
    the grid, nearest first (the L_center target), or None when the samples carry none."""
    centerline_segment_mask: torch.Tensor | None = None
    """bool ``(B, S)``: which rows of ``centerline_segments`` are real."""

    def __len__(self) -> int:
        """B, the number of scenes."""
        return len(self.token)

    def to(self, device: torch.device | str, non_blocking: bool = False) -> Batch:
        """A batch with every tensor on ``device`` (tokens shared; tensors already there are not copied)."""
        moved = {
            f.name: value.to(device, non_blocking=non_blocking)
            for f in dataclasses.fields(self)
            if isinstance(value := getattr(self, f.name), torch.Tensor)
        }
        return dataclasses.replace(self, **moved)


#: Batch fields filled from a training sample's extra arrays (``scene_data.dataset.TrainingSample``).
EXTRA_FIELDS = ("centerline_segments", "centerline_segment_mask")


def collate_samples(samples: Sequence[SceneSample]) -> Batch:
    """Stack samples into a batch; every sample must have the same shapes (one cache, one config)."""
    if not samples:
        raise ValueError("collate_samples: empty list of samples")
    names = [*ARRAY_FIELDS, *(f for f in EXTRA_FIELDS if hasattr(samples[0], f))]
    tensors: dict[str, torch.Tensor] = {}
    for name in names:
        arrays = [getattr(s, name) for s in samples]
        shapes = {a.shape for a in arrays}
        if len(shapes) != 1:
            raise ValueError(f"collate_samples: field {name!r} has mixed shapes {sorted(shapes)}")
        tensors[name] = torch.from_numpy(np.stack(arrays))
    return Batch(token=[s.token for s in samples], **tensors)


def images_to_float(images: torch.Tensor) -> torch.Tensor:
    """uint8 ``(B, N, H, W, 3)`` RGB -> float ``(B, N, 3, H, W)`` in [0, 1], the perception input."""
    if images.dtype != torch.uint8 or images.dim() != 5 or images.shape[-1] != 3:
        raise ValueError(f"images must be uint8 (B, N, H, W, 3), got {images.dtype} {tuple(images.shape)}")
    return images.permute(0, 1, 4, 2, 3).float().div_(255.0)
