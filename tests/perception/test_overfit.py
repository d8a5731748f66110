"""A tiny encoder overfits one batch of rendered scenes on CPU; its BEV output depends on the right images."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from tests.profiles import run_config

from superad_losses import mc_perception_loss
from superad_perception import BEVPerception
from superad_scenes.generate import generate_sample


def _rendered_batch(n: int) -> dict[str, torch.Tensor]:
    """n smoke-profile navtrain scenes as model inputs and BEV targets."""
    cfg = run_config("smoke").scenes
    samples = [generate_sample("navtrain", i, 0, cfg) for i in range(n)]
    images = torch.from_numpy(np.stack([s.images for s in samples])).permute(0, 1, 4, 2, 3).float() / 255
    return {
        "images": images,
        "intrinsics": torch.from_numpy(np.stack([s.intrinsics for s in samples])),
        "cam_to_ego": torch.from_numpy(np.stack([s.cam_to_ego for s in samples])),
        "bev_semantic": torch.from_numpy(np.stack([s.bev_semantic for s in samples])),
        "grid": cfg.bev,
    }


def test_tiny_encoder_overfits_one_batch_of_rendered_scenes() -> None:
    torch.manual_seed(0)
    cfg = run_config("smoke").perception
    batch = _rendered_batch(2)
    assert batch["grid"] == cfg.grid  # resolution gives both the one sizes.grid
    images, k, e, sem = batch["images"], batch["intrinsics"], batch["cam_to_ego"], batch["bev_semantic"]
    model = BEVPerception(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=3e-3)
    gen = torch.Generator().manual_seed(0)
    losses = []
    for _ in range(80):
        out = model(images, k, e)
        loss = mc_perception_loss(out.seg_mu, out.seg_sigma, sem, samples=4, generator=gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    assert losses[-1] < losses[0] / 8, losses[::10]
    # The fit comes from the images: swapping the two samples' inputs (same batch statistics) breaks it.
    with torch.no_grad():
        ce_right = F.cross_entropy(model(images, k, e).seg_mu, sem).item()
        ce_swapped = F.cross_entropy(model(images.flip(0), k.flip(0), e.flip(0)).seg_mu, sem).item()
    assert ce_swapped > 3 * ce_right
