"""Mixed precision and channels-last apply on CUDA only; a CPU run keeps float32 and the default format."""

from __future__ import annotations

import dataclasses

import pytest
import torch
from torch import nn

from superad.config import load_config
from superad.modeling.precision import apply_memory_format, autocast, lightning_precision, runs_on_cuda


def test_full_profile_asks_for_bf16_and_channels_last() -> None:
    t = load_config("full", variant="full").trainer
    assert t.precision == "bf16-mixed" and t.channels_last is True


@pytest.mark.parametrize(
    ("accelerator", "precision", "on_cuda", "expected"),
    [
        ("cpu", "bf16-mixed", False, "32-true"),
        ("cpu", "16-mixed", False, "32-true"),
        ("cpu", "64-true", False, "64-true"),  # only mixed precision is dropped on the CPU
        ("gpu", "bf16-mixed", True, "bf16-mixed"),
        ("cuda", "16-mixed", True, "16-mixed"),
    ],
)
def test_lightning_precision(accelerator: str, precision: str, on_cuda: bool, expected: str) -> None:
    t = dataclasses.replace(
        load_config("smoke", variant="bev").trainer, accelerator=accelerator, precision=precision
    )
    assert runs_on_cuda(t) is on_cuda
    assert lightning_precision(t) == expected


def test_auto_accelerator_follows_cuda_availability() -> None:
    t = dataclasses.replace(
        load_config("smoke", variant="bev").trainer, accelerator="auto", precision="bf16-mixed"
    )
    assert runs_on_cuda(t) is torch.cuda.is_available()
    assert lightning_precision(t) == ("bf16-mixed" if torch.cuda.is_available() else "32-true")


def test_cpu_forward_is_float32_and_weights_stay_contiguous() -> None:
    cfg = load_config("full", variant="full")
    conv = nn.Conv2d(3, 8, 3)
    apply_memory_format(conv, cfg, "cpu")
    assert conv.weight.is_contiguous() and not conv.weight.is_contiguous(memory_format=torch.channels_last)
    with autocast(cfg, "cpu"):
        assert conv(torch.rand(1, 3, 8, 8)).dtype == torch.float32


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_cuda_forward_is_bf16_with_channels_last_weights() -> None:
    cfg = load_config("full", variant="full")
    conv = nn.Conv2d(3, 8, 3).cuda()
    weight = conv.weight
    apply_memory_format(conv, cfg, "cuda")
    assert conv.weight is weight and conv.weight.is_contiguous(memory_format=torch.channels_last)
    with autocast(cfg, "cuda"):
        assert conv(torch.rand(1, 3, 8, 8, device="cuda")).dtype == torch.bfloat16
