"""L_perc (SUPER-AD Eq. 1; Kendall & Gal 2017): -log of the Monte Carlo mean of softmax over logit samples.

    L_perc = -log( 1/T sum_t softmax(mu + sigma * eps_t)_y ),   eps_t ~ N(0, I)
           = -( logsumexp_t log_softmax(mu + sigma * eps_t)_y - log T )

The second form is what is computed: log-softmax over classes, then logsumexp over the T samples,
never averaging probabilities in linear space (that underflows for confident wrong pixels). The
noise is reparameterised (x = mu + sigma * eps), so gradients reach both mu and sigma. With sigma = 0
the loss equals cross-entropy exactly.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F

from superad_losses.checks import check_class_target
from superad_losses.reduction import Reduction, masked_reduce


def mc_perception_loss(
    mu: torch.Tensor,
    sigma: torch.Tensor,
    target: torch.Tensor,
    *,
    samples: int = 10,
    generator: torch.Generator | None = None,
    valid: torch.Tensor | None = None,
    noise: torch.Tensor | None = None,
    reduction: Reduction = "mean",
) -> torch.Tensor:
    """Heteroscedastic classification loss (Eq. 1) per element, reduced over valid elements.

    Args:
        mu: (B, K, ...) logit means, e.g. seg_mu (B, 7, H, W).
        sigma: (B, K, ...) non-negative logit standard deviations (seg_sigma).
        target: (B, ...) int64 class indices.
        samples: T, the number of Monte Carlo logit draws.
        generator: seeds the noise (a CPU generator reproduces the same draw on any device).
        valid: optional (B, ...) mask; False elements are ignored (the ignore mask).
        noise: optional explicit standard-normal draws (T, B, K, ...) (overrides samples/generator).
        reduction: "mean" over valid elements, "sum" or "none" (returns (B, ...)).
    """
    if sigma.shape != mu.shape:
        raise ValueError(
            f"mc_perception_loss: sigma shape {tuple(sigma.shape)} != mu shape {tuple(mu.shape)}"
        )
    if noise is None:
        if samples < 1:
            raise ValueError(f"mc_perception_loss: samples must be >= 1, got {samples}")
        gen_device = generator.device if generator is not None else mu.device
        noise = torch.randn((samples, *mu.shape), generator=generator, device=gen_device, dtype=torch.float32)
    if noise.shape[1:] != mu.shape:
        raise ValueError(f"mc_perception_loss: noise must be (T, *mu.shape), got {tuple(noise.shape)}")
    noise = noise.to(device=mu.device, dtype=mu.dtype)
    t = noise.shape[0]
    logits = mu.unsqueeze(0) + sigma.unsqueeze(0) * noise  # (T, B, K, ...)
    target = check_class_target(mu, target, "mc_perception_loss")
    log_p = F.log_softmax(logits, dim=2)
    idx = target.unsqueeze(0).unsqueeze(2).expand(t, *target.shape[:1], 1, *target.shape[1:])
    log_p_y = log_p.gather(2, idx).squeeze(2)  # (T, B, ...)
    loss = -(torch.logsumexp(log_p_y, dim=0) - math.log(t))
    return masked_reduce(loss, valid, reduction)
