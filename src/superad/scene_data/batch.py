"""Turning ``SceneSample``s into model batches (dicts of tensors) and back to per-scene tokens.

A batch is ``{field: tensor}`` for every array field of ``superad_scenes.SceneSample`` with a leading
batch dimension B (dtypes kept: images stay uint8 ``(B, N, H_img, W_img, 3)`` so loaders move a quarter
of the bytes; the model converts them), plus ``"token"``: the list of B scene tokens.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from superad_contracts import ARRAY_FIELDS, SceneSample

Batch = dict[str, torch.Tensor | list[str]]

#: Fields a training sample adds to SceneSample's arrays (see ``scene_data.dataset.TrainingSample``).
EXTRA_FIELDS = ("centerline_distance",)


def collate_samples(samples: Sequence[SceneSample]) -> Batch:
    """Stack samples into a batch; every sample must have the same shapes (one cache, one config)."""
    if not samples:
        raise ValueError("collate_samples: empty list of samples")
    batch: Batch = {"token": [s.token for s in samples]}
    names = [*ARRAY_FIELDS, *(f for f in EXTRA_FIELDS if hasattr(samples[0], f))]
    for name in names:
        arrays = [getattr(s, name) for s in samples]
        shapes = {a.shape for a in arrays}
        if len(shapes) != 1:
            raise ValueError(f"collate_samples: field {name!r} has mixed shapes {sorted(shapes)}")
        batch[name] = torch.from_numpy(np.stack(arrays))
    return batch


def images_to_float(images: torch.Tensor) -> torch.Tensor:
    """uint8 ``(B, N, H, W, 3)`` RGB -> float ``(B, N, 3, H, W)`` in [0, 1], the perception input."""
    if images.dtype != torch.uint8 or images.dim() != 5 or images.shape[-1] != 3:
        raise ValueError(f"images must be uint8 (B, N, H, W, 3), got {images.dtype} {tuple(images.shape)}")
    return images.permute(0, 1, 4, 2, 3).float().div_(255.0)


def batch_to(batch: Batch, device: torch.device | str) -> Batch:
    """The batch with every tensor moved to ``device`` (tokens untouched)."""
    return {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}
