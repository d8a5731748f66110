"""ResNet-style image trunk (no pretrained weights) shared across cameras, with a 1x1 neck per level."""

from __future__ import annotations

import torch
from torch import nn

_LAYOUTS: dict[int, tuple[int, int, int, int]] = {18: (2, 2, 2, 2), 34: (3, 4, 6, 3)}
_BASE_WIDTHS = (64, 128, 256, 512)
#: Output stride of each ResNet stage (after the stride-4 stem).
STAGE_STRIDES = (4, 8, 16, 32)


class BasicBlock(nn.Module):
    """Two 3x3 convs with batch norm and an identity (or 1x1 projection) shortcut."""

    def __init__(self, in_ch: int, out_ch: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(in_ch, out_ch, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(out_ch)
        self.conv2 = nn.Conv2d(out_ch, out_ch, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(out_ch)
        self.relu = nn.ReLU(inplace=True)
        self.shortcut: nn.Module = nn.Identity()
        if stride != 1 or in_ch != out_ch:
            self.shortcut = nn.Sequential(
                nn.Conv2d(in_ch, out_ch, 1, stride, bias=False), nn.BatchNorm2d(out_ch)
            )
        # Zero-init the last BN so each residual block starts as the identity (stable from scratch).
        nn.init.zeros_(self.bn2.weight)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        return self.relu(out + self.shortcut(x))


class ResNetTrunk(nn.Module):
    """ResNet-18/34 trunk; `forward(images (B', 3, H, W))` returns the requested stages projected to C.

    Output i has shape (B', C, ceil(H / s_i), ceil(W / s_i)) with s_i = STAGE_STRIDES[levels[i]].
    """

    def __init__(
        self, depth: int, width_multiplier: float, levels: tuple[int, ...], out_channels: int
    ) -> None:
        super().__init__()
        if depth not in _LAYOUTS:
            raise ValueError(f"ResNet depth must be one of {sorted(_LAYOUTS)}, got {depth}")
        widths = [max(8, int(round(w * width_multiplier))) for w in _BASE_WIDTHS]
        self.levels = tuple(sorted(levels))
        self.stem = nn.Sequential(
            nn.Conv2d(3, widths[0], 7, 2, 3, bias=False),
            nn.BatchNorm2d(widths[0]),
            nn.ReLU(inplace=True),
            nn.MaxPool2d(3, 2, 1),
        )
        stages = []
        in_ch = widths[0]
        # Stages past the deepest requested level would be computed for nothing.
        for i, (blocks, out_ch) in enumerate(zip(_LAYOUTS[depth], widths)):
            if i > max(self.levels):
                break
            layers = [BasicBlock(in_ch, out_ch, 1 if i == 0 else 2)]
            layers += [BasicBlock(out_ch, out_ch, 1) for _ in range(blocks - 1)]
            stages.append(nn.Sequential(*layers))
            in_ch = out_ch
        self.stages = nn.ModuleList(stages)
        self.neck = nn.ModuleList(
            nn.Sequential(nn.Conv2d(widths[lv], out_channels, 1), nn.GroupNorm(1, out_channels))
            for lv in self.levels
        )
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out", nonlinearity="relu")

    @property
    def strides(self) -> tuple[int, ...]:
        """Output stride of each returned level."""
        return tuple(STAGE_STRIDES[lv] for lv in self.levels)

    def forward(self, images: torch.Tensor) -> list[torch.Tensor]:
        x = self.stem(images)
        feats = []
        for i, stage in enumerate(self.stages):
            x = stage(x)
            if i in self.levels:
                feats.append(x)
        return [neck(f) for neck, f in zip(self.neck, feats)]
