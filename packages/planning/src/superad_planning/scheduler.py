"""Truncated DDIM for trajectories: [-1, 1] normalisation, forward noising and the clean-sample step.

The model predicts the clean sample x0 directly (diffusers' prediction_type="sample", eta = 0), so a step
from t to t_prev re-noises the prediction with the noise implied by (x_t, x0):
    eps = (x_t - sqrt(abar_t) x0) / sqrt(1 - abar_t),   x_prev = sqrt(abar_prev) x0 + sqrt(1 - abar_prev) eps,
with abar_prev = 1 past the last step (which returns x0). Only (x, y) are diffused; headings are predicted.
"""

from __future__ import annotations

import torch

from superad_planning.config import PlannerConfig


class TrajectoryNormalizer:
    """Linear map of ego (x, y) metres to [-1, 1] per axis, with ranges from PlannerConfig.

    Defaults (DiffusionDrive): x in [-1.2, 55.7] m, y in [-20, 26] m; points outside map beyond +-1.
    """

    def __init__(self, x_range: tuple[float, float], y_range: tuple[float, float]) -> None:
        self.low = torch.tensor([x_range[0], y_range[0]], dtype=torch.float32)
        self.span = torch.tensor([x_range[1] - x_range[0], y_range[1] - y_range[0]], dtype=torch.float32)

    def normalize(self, xy: torch.Tensor) -> torch.Tensor:
        """(..., 2) metres -> (..., 2) normalised."""
        return 2.0 * (xy - self.low.to(xy)) / self.span.to(xy) - 1.0

    def denormalize(self, xy_n: torch.Tensor) -> torch.Tensor:
        """(..., 2) normalised -> (..., 2) metres."""
        return (xy_n + 1.0) / 2.0 * self.span.to(xy_n) + self.low.to(xy_n)


class TruncatedDDIM:
    """Scaled-linear DDPM schedule with truncated training noise and a few-step DDIM at inference."""

    def __init__(self, config: PlannerConfig) -> None:
        betas = torch.linspace(config.beta_start**0.5, config.beta_end**0.5, config.num_train_timesteps) ** 2
        self.alphas_cumprod = torch.cumprod(1.0 - betas.double(), dim=0).float()
        self.config = config
        self.normalizer = TrajectoryNormalizer(config.norm_x_range, config.norm_y_range)

    def _abar(self, t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        """abar at integer timesteps t (t < 0 means abar = 1), broadcast over like's trailing dims."""
        t = torch.as_tensor(t, device=like.device).long()
        if int(t.max()) >= self.config.num_train_timesteps:
            raise ValueError(
                f"timestep {int(t.max())} >= num_train_timesteps {self.config.num_train_timesteps}"
            )
        table = torch.cat([torch.ones(1), self.alphas_cumprod]).to(like)
        abar = table[(t + 1).clamp_min(0)]
        return abar.reshape(abar.shape + (1,) * (like.dim() - abar.dim()))

    def add_noise(self, x0: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Forward noising x_t = sqrt(abar_t) x0 + sqrt(1 - abar_t) noise; t (B,) per leading sample."""
        abar = self._abar(t, x0)
        return abar.sqrt() * x0 + (1.0 - abar).sqrt() * noise

    def recover_clean(self, x_t: torch.Tensor, noise: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """Exact inverse of add_noise given the noise: x0 = (x_t - sqrt(1 - abar_t) noise) / sqrt(abar_t)."""
        abar = self._abar(t, x_t)
        return (x_t - (1.0 - abar).sqrt() * noise) / abar.sqrt()

    def step(self, x0_pred: torch.Tensor, t: int, x_t: torch.Tensor, t_prev: int) -> torch.Tensor:
        """Deterministic DDIM step from t to t_prev (< 0: the clean end) given the predicted x0."""
        if not t_prev < t:
            raise ValueError(f"DDIM step must go backwards, got t={t} -> t_prev={t_prev}")
        if self.config.clip_sample:
            x0_pred = x0_pred.clamp(-1.0, 1.0)
        abar_t = self._abar(torch.tensor(t), x_t)
        abar_prev = self._abar(torch.tensor(t_prev), x_t)
        eps = (x_t - abar_t.sqrt() * x0_pred) / (1.0 - abar_t).sqrt()
        return abar_prev.sqrt() * x0_pred + (1.0 - abar_prev).sqrt() * eps

    def inference_timesteps(self, steps: int | None = None) -> list[int]:
        """Descending timesteps, DiffusionDrive's rule: round(arange(steps) * horizon / steps) reversed."""
        steps = self.config.inference_steps if steps is None else steps
        if steps < 1:
            raise ValueError(f"inference steps must be >= 1, got {steps}")
        ratio = self.config.inference_horizon / steps
        ts = sorted({int(round(i * ratio)) for i in range(steps)}, reverse=True)
        return ts

    def sample_train_timesteps(
        self, batch: int, generator: torch.Generator | None, device: torch.device
    ) -> torch.Tensor:
        """t ~ UniformInt[0, train_max_t) per sample (the same t for all K candidates of a sample)."""
        return torch.randint(0, self.config.train_max_t, (batch,), generator=generator).to(device)

    def truncated_start(self, anchors_xy: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
        """Normalised anchors (B, K, 8, 2) noised at inference_start_t (and clipped): the inference start."""
        t = torch.full((anchors_xy.shape[0],), self.config.inference_start_t, dtype=torch.long)
        x = self.add_noise(anchors_xy, noise, t)
        return x.clamp(-1.0, 1.0) if self.config.clip_sample else x
