"""AlexNet with batch norm, the SiamSA backbone (spec section 2)."""

from __future__ import annotations

from typing import Sequence, Tuple

import torch
import torch.nn.functional as F
from torch import nn


class BackboneStage(nn.Module):
    """``conv (bias) -> BN [-> maxpool 3/2] [-> ReLU]``, no padding."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1,
                 pool: bool = False, relu: bool = True) -> None:
        super().__init__()
        self.conv = nn.Conv2d(in_channels, out_channels, kernel_size, stride=stride)
        self.bn = nn.BatchNorm2d(out_channels)
        self.pool = pool
        self.relu = relu

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.bn(self.conv(x))
        if self.pool:
            x = F.max_pool2d(x, kernel_size=3, stride=2)
        if self.relu:
            x = F.relu(x)
        return x


class AlexNetBackbone(nn.Module):
    """AlexNet-BN returning the layer4 and layer5 features.

    Input ``(N, 3, H, W)`` BGR float 0..255. For a 127 px template the outputs are ``f4``
    ``(N, c4, 8, 8)`` and ``f5`` ``(N, c5, 6, 6)``; for a 287 px search region ``(N, c4, 28, 28)``
    and ``(N, c5, 26, 26)``.
    """

    def __init__(self, channels: Sequence[int]) -> None:
        super().__init__()
        c1, c2, c3, c4, c5 = channels
        self.layer1 = BackboneStage(3, c1, 11, stride=2, pool=True)
        self.layer2 = BackboneStage(c1, c2, 5, pool=True)
        self.layer3 = BackboneStage(c2, c3, 3)
        self.layer4 = BackboneStage(c3, c4, 3)
        self.layer5 = BackboneStage(c4, c5, 3, relu=False)

    def forward(self, x: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        f4 = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        return f4, self.layer5(f4)
