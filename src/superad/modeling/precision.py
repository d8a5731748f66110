"""Numeric precision and memory format per device: bf16 / fp16 autocast and channels-last on CUDA only.

The ``full`` profile asks for ``bf16-mixed`` and channels-last (tensor cores on GPUs); the same config
on a machine without a GPU trains and infers in float32 with the default memory format, since CPU
autocast and NHWC convolutions are slower there, not faster.
"""

from __future__ import annotations

import contextlib

import torch
from torch import nn

from superad.config import SuperADConfig
from superad.config.schema import TrainerConfig


def runs_on_cuda(trainer: TrainerConfig) -> bool:
    """Whether Lightning will place this run on CUDA devices (``auto`` picks CUDA when available)."""
    if trainer.accelerator in ("gpu", "cuda"):
        return True
    return trainer.accelerator == "auto" and torch.cuda.is_available()


def lightning_precision(trainer: TrainerConfig) -> str:
    """``trainer.precision`` on CUDA; ``32-true`` when the run lands on the CPU and asked for mixed."""
    if trainer.precision.endswith("-mixed") and not runs_on_cuda(trainer):
        return "32-true"
    return trainer.precision


def autocast(cfg: SuperADConfig, device: torch.device | str) -> contextlib.AbstractContextManager:
    """Autocast for a forward pass on ``device`` as ``trainer.precision`` asks (CUDA only)."""
    device = torch.device(device)
    precision = cfg.trainer.precision
    if device.type != "cuda" or not precision.endswith("-mixed"):
        return contextlib.nullcontext()
    dtype = torch.bfloat16 if precision.startswith("bf16") else torch.float16
    return torch.autocast("cuda", dtype=dtype)


def apply_memory_format(model: nn.Module, cfg: SuperADConfig, device: torch.device | str) -> nn.Module:
    """Channels-last conv weights when ``trainer.channels_last`` is set and ``device`` is CUDA.

    Parameters are converted in place (the same Parameter objects), so an optimiser built before keeps
    working. cuDNN then runs each convolution in NHWC, since it follows the weight's format.
    """
    if cfg.trainer.channels_last and torch.device(device).type == "cuda":
        model.to(memory_format=torch.channels_last)
    return model
