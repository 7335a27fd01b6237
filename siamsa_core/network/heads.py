"""The SA-APN and PSAN heads of SiamSA (spec sections 5 and 6).

Scale maps are ``(N, C, S, H, W)``; ``Cr`` is ``head_channels``. Each head is split into a
template part (run once per target) and a per-frame part.
"""

from __future__ import annotations

from typing import Dict, Tuple

import torch
import torch.nn.functional as F
from torch import nn

from siamsa_core.config import ModelConfig
from siamsa_core.network.attention import (ScaleChannelAttention, ScaleChannelAttentionMap,
                                           SpatialAttention)
from siamsa_core.network.se_conv import (SEBlock, SEConvHH, SEConvZ2H, depthwise_xcorr,
                                         max_projection)


def _z2h_block(config: ModelConfig, in_channels: int, out_channels: int) -> SEBlock:
    conv = SEConvZ2H(in_channels, out_channels, config.scales, config.kernel_size,
                     config.effective_size, padding=config.kernel_size // 2)
    return SEBlock(conv, out_channels)


def _hh_block(config: ModelConfig, channels: int) -> SEBlock:
    conv = SEConvHH(channels, channels, config.scales, config.kernel_size,
                    config.effective_size, padding=config.kernel_size // 2)
    return SEBlock(conv, channels)


class ScaleFusion(nn.Module):
    """``ReLU(ConvTranspose3d_1x1x1(concat_C(a, b)))``: ``2 Cr -> Cr`` with bias."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.proj = nn.ConvTranspose3d(2 * channels, channels, kernel_size=1)

    def forward(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        x = torch.cat((a, b), dim=1)
        n, c, s, h, w = x.shape
        # The 1x1x1 transposed conv as a 1x1 transposed conv2d over (S*H, W).
        y = F.conv_transpose2d(x.reshape(n, c, s * h, w), self.proj.weight.squeeze(-1),
                               self.proj.bias)
        return F.relu(y.view(n, -1, s, h, w))


class ConvNormReLU(nn.Sequential):
    """``conv3x3 (bias, padding 1) -> norm -> ReLU`` on plain maps."""

    def __init__(self, in_channels: int, out_channels: int, norm: nn.Module) -> None:
        super().__init__()
        self.conv = nn.Conv2d(in_channels, out_channels, 3, padding=1)
        self.norm = norm
        self.add_module('relu', nn.ReLU())


class ScaleAwareAnchorProposal(nn.Module):
    """SA-APN: scale-aware anchor proposals from the f4 and f5 correlations.

    Per frame it maps search ``x4 (N, c4, 28, 28)``, ``x5 (N, c5, 26, 26)`` and the template
    features to ``shape (N, 4, 21, 21)`` (left, right, top, bottom anchor distances in units of
    ``instance_size // 4`` px) and the fused map ``(N, Cr, 21, 21)`` that PSAN consumes.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        c4, c5, cr = config.f4_channels, config.f5_channels, config.head_channels
        self.f4_corr_block = _z2h_block(config, c4, cr)
        self.search_f5_block = _z2h_block(config, c5, cr)
        self.template_f5_block = _z2h_block(config, c5, cr)
        self.f5_corr_block = _z2h_block(config, cr, cr)
        self.attention_map = ScaleChannelAttentionMap(cr)
        self.attention = ScaleChannelAttention(cr)
        # Owned by released checkpoints but never used by SA-APN.
        self.spatial_attention_unused = SpatialAttention(cr)
        self.fusion = ScaleFusion(cr)
        self.gamma_cross = nn.Parameter(torch.zeros(1))
        self.gamma_fusion = nn.Parameter(torch.zeros(1))
        self.shape_tower = ConvNormReLU(cr, cr, nn.BatchNorm2d(cr))
        self.shape_out = nn.Conv2d(cr, 4, 3, padding=1)

    def template_kernel(self, z5: torch.Tensor) -> torch.Tensor:
        """Template-only branch: ``maxproj(template_f5_block(z5))`` ``(N, Cr, 6, 6)``."""
        return max_projection(self.template_f5_block(z5))

    def forward(self, x4: torch.Tensor, x5: torch.Tensor, z4: torch.Tensor,
                z5_kernel: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        r4 = self.f4_corr_block(depthwise_xcorr(x4, z4))
        r5 = self.f5_corr_block(
            depthwise_xcorr(max_projection(self.search_f5_block(x5)), z5_kernel))
        cross = self.attention(r5, self.attention_map(r4))
        fused = self.fusion(r5, r4)
        apn = max_projection(r5 + self.gamma_cross * cross + self.gamma_fusion * fused)
        shape = self.shape_out(self.shape_tower(apn))
        return shape, apn


class PairwiseScaleChannelAttention(nn.Module):
    """PSAN: classification and regression from the f5 correlation and the SA-APN map.

    Outputs ``cls1 (N, 2, 21, 21)``, ``cls2 (N, 2, 21, 21)``, ``cls3 (N, 1, 21, 21)`` and
    ``loc (N, 4, 21, 21)``.
    """

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        c5, cr = config.f5_channels, config.head_channels
        groups = config.group_norm_groups
        self.search_f5_block = _z2h_block(config, c5, cr)
        self.template_f5_block = _z2h_block(config, c5, cr)
        self.corr_block = _z2h_block(config, cr, cr)
        self.apn_block = _z2h_block(config, cr, cr)
        self.corr_self_block = _hh_block(config, cr)
        self.corr_cross_block = _hh_block(config, cr)
        self.apn_self_block = _hh_block(config, cr)
        self.attention_map = ScaleChannelAttentionMap(cr)
        self.attention = ScaleChannelAttention(cr)
        self.spatial_attention = SpatialAttention(cr)
        self.use_spatial_attention = config.spatial_attention
        self.fusion = ScaleFusion(cr)
        self.gamma_cross = nn.Parameter(torch.zeros(1))
        self.gamma_fusion = nn.Parameter(torch.zeros(1))
        self.cls_tower = nn.Sequential(
            *[ConvNormReLU(cr, cr, nn.GroupNorm(groups, cr)) for _ in range(2)])
        self.cls1_out = nn.Conv2d(cr, 2, 3, padding=1)
        self.cls2_out = nn.Conv2d(cr, 2, 3, padding=1)
        self.cls3_out = nn.Conv2d(cr, 1, 3, padding=1)
        self.loc_tower = nn.Sequential(
            *[ConvNormReLU(cr, cr, nn.GroupNorm(groups, cr)) for _ in range(4)])
        self.loc_out = nn.Conv2d(cr, 4, 3, padding=1)

    def template_kernel(self, z5: torch.Tensor) -> torch.Tensor:
        """Template-only branch: ``maxproj(template_f5_block(z5))`` ``(N, Cr, 6, 6)``."""
        return max_projection(self.template_f5_block(z5))

    def forward(self, x5: torch.Tensor, z5_kernel: torch.Tensor,
                apn: torch.Tensor) -> Dict[str, torch.Tensor]:
        corr = self.corr_block(
            depthwise_xcorr(max_projection(self.search_f5_block(x5)), z5_kernel))
        anchor = self.apn_block(apn)
        if self.use_spatial_attention:
            corr = self.spatial_attention(corr)
            anchor = self.spatial_attention(anchor)
        corr_map = self.attention_map(corr)
        anchor_map = self.attention_map(anchor)
        corr_self = self.corr_self_block(self.attention(corr, corr_map))
        corr_cross = self.corr_cross_block(self.attention(anchor, corr_map))
        anchor_self = self.apn_self_block(self.attention(anchor, anchor_map))
        fused = self.fusion(corr_self, anchor_self)
        feat = max_projection(corr_self + self.gamma_cross * corr_cross
                              + self.gamma_fusion * fused)
        cls_feat = self.cls_tower(feat)
        return {
            'cls1': self.cls1_out(cls_feat),
            'cls2': self.cls2_out(cls_feat),
            'cls3': self.cls3_out(cls_feat),
            'loc': self.loc_out(self.loc_tower(feat)),
        }
