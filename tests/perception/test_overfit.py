"""A tiny encoder overfits one batch of camera scenes on CPU; its BEV output depends on the right images."""

from __future__ import annotations

import torch
from tests.perception.camera_rig import rig
from tests.perception.synthetic_scenes import synthetic_batch

from superad_losses import mc_perception_loss
from superad_perception import BEVPerception, profile


def test_tiny_encoder_overfits_one_batch() -> None:
    torch.manual_seed(0)
    cfg = profile("smoke")
    k, e = rig(2, 64, 32)
    images, sem = synthetic_batch(cfg.grid, k, e, (32, 64), seed=0)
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
    # The fit comes from the images: swapping the two samples' cameras (same batch statistics) breaks it.
    with torch.no_grad():
        right = model(images, k, e)
        swapped = model(images.flip(0), k, e)
        ce_right = torch.nn.functional.cross_entropy(right.seg_mu, sem).item()
        ce_swapped = torch.nn.functional.cross_entropy(swapped.seg_mu, sem).item()
    assert ce_swapped > 3 * ce_right
