"""The sigma head can learn: L_perc's MC term moves log sigma with a useful gradient, up where a confident
mu is a coin flip and down where it is always right (Kendall & Gal attenuation)."""

from __future__ import annotations

import math

import torch

from superad_losses.heteroscedastic import mc_perception_loss
from superad_perception import PerceptionConfig
from superad_perception.heads import SegmentationHead

H = W = 12
K = 7


def _confident_mu(cue: torch.Tensor, margin: float = 4.0) -> torch.Tensor:
    """(1, K, H, W) logits that put class cue (0 or 1) `margin` above the other and the rest far below:
    what a segmentation trained on look-alike pixels predicts for every pixel of that look."""
    mu = torch.full((1, K, *cue.shape), -6.0)
    mu[0, 0] = torch.where(cue == 0, margin / 2, -margin / 2)
    mu[0, 1] = -mu[0, 0]
    return mu


def _fit_log_sigma(coin_flip: bool, steps: int = 150) -> tuple[torch.Tensor, torch.Tensor]:
    """Fit per-pixel, per-class log sigma (starting at sigma = 1) under L_perc with a fixed confident mu;
    the label of every pixel is its cue class, or a fresh coin flip between the two classes each step."""
    gen = torch.Generator().manual_seed(0)
    cue = torch.randint(0, 2, (H, W), generator=gen)
    mu = _confident_mu(cue)
    log_sigma = torch.zeros(1, K, H, W, requires_grad=True)
    opt = torch.optim.Adam([log_sigma], lr=0.05)
    for _ in range(steps):
        label = cue
        if coin_flip:
            label = torch.where(torch.rand(H, W, generator=gen) < 0.5, 1 - cue, cue)
        loss = mc_perception_loss(mu, log_sigma.exp(), label[None], samples=16, generator=gen)
        opt.zero_grad()
        loss.backward()
        opt.step()
    sigma = log_sigma.detach().exp()[0]
    # What attenuates a wrong pixel is the noise on the two classes' logit difference, std
    # hypot(sigma_0, sigma_1) (sqrt(2) at init); either class's sigma may carry it.
    return torch.hypot(sigma[0], sigma[1]), sigma


def test_sigma_grows_on_a_coin_flip_target() -> None:
    spread, _ = _fit_log_sigma(coin_flip=True)
    # From sqrt(2): the logit-difference noise grows on every pixel, by a factor of several on most.
    assert float(spread.min()) > 1.5 * math.sqrt(2)
    assert float(spread.median()) > 4 * math.sqrt(2)


def test_sigma_shrinks_on_a_deterministic_target() -> None:
    spread, sigma = _fit_log_sigma(coin_flip=False)
    assert float(spread.max()) < math.sqrt(2)
    # Noise only lowers the probability of a label that mu already predicts: every sigma falls.
    assert float(sigma.max()) < 0.8
    assert float(sigma[:2].median()) < 0.5


def test_sigma_head_gradient_is_on_the_scale_of_mu() -> None:
    """At sigma_init = 1 the MC term's gradient on the head's log-sigma bias is a sizeable fraction of the
    one on mu's bias; the earlier softplus head at sigma = 0.05 got about 1/30 of it."""
    torch.manual_seed(0)
    cfg = PerceptionConfig(embed_dim=8, num_heads=2)
    head = SegmentationHead(cfg)
    bev = torch.randn(2, 8, H, W)
    target = torch.randint(0, K, (2, H, W))
    mu, sigma = head(bev)
    assert torch.allclose(sigma, torch.full_like(sigma, cfg.sigma_init))
    loss = mc_perception_loss(
        mu, sigma, target, samples=cfg.mc_samples, generator=torch.Generator().manual_seed(1)
    )
    loss.backward()
    g_sigma = head.log_sigma.bias.grad.abs().sum()
    g_mu = head.mu.bias.grad.abs().sum()
    assert float(g_sigma) > 0.1 * float(g_mu)
    assert torch.isfinite(head.log_sigma.weight.grad).all() and head.log_sigma.weight.grad.abs().sum() > 0


def test_sigma_is_clamped_to_the_config_range() -> None:
    cfg = PerceptionConfig(embed_dim=8, num_heads=2)
    head = SegmentationHead(cfg)
    with torch.no_grad():
        head.log_sigma.bias.fill_(100.0)
    _, sigma = head(torch.randn(1, 8, H, W))
    assert torch.allclose(sigma, torch.full_like(sigma, cfg.sigma_max))
    with torch.no_grad():
        head.log_sigma.bias.fill_(-100.0)
    _, sigma = head(torch.randn(1, 8, H, W))
    assert torch.allclose(sigma, torch.full_like(sigma, cfg.sigma_min))
    assert math.isclose(math.log(cfg.sigma_init), 0.0, abs_tol=1e-12)
