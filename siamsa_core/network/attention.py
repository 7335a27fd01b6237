"""Scale-channel attention and the spatial (HW) attention of the TII 2022 variant.

All maps are scale maps ``(N, C, S, H, W)``. See spec section 4.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from siamsa_core.network.se_conv import SEConv1x1


# Both poolings use adaptive 3-D pooling over the last two dims, as the release does: its
# average sums in another order than ``Tensor.mean``, and on real frames the HW attention's
# energies (in the thousands) amplify that last-ulp difference into visible box changes.


def _pool_spatial(x: torch.Tensor) -> torch.Tensor:
    """Mean plus max over H, W: ``(N, C, S, H, W) -> (N, C, S, 1, 1)``."""
    return F.adaptive_avg_pool3d(x, (None, 1, 1)) + F.adaptive_max_pool3d(x, (None, 1, 1))


def _pool_channels_scales(x: torch.Tensor) -> torch.Tensor:
    """Mean plus max over C, S: ``(N, C, S, H, W) -> (N, 1, 1, H, W)``."""
    return _pool_spatial(x.permute(0, 3, 4, 1, 2)).permute(0, 3, 4, 1, 2)


class ScaleChannelAttentionMap(nn.Module):
    """``SCGen``: the pairwise scale-channel attention map ``(N, C*S, C*S)`` of a scale map.

    ``p = mean_HW + max_HW`` per channel and scale; ``A = softmax_j(q_i k_j)`` with
    ``q, k`` 1x1 projections of ``p`` flattened channel-major. ``gamma_unused`` exists only
    because released checkpoints carry it.
    """

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.query = SEConv1x1(channels, channels)
        self.key = SEConv1x1(channels, channels)
        self.gamma_unused = nn.Parameter(torch.zeros(1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pooled = _pool_spatial(x)
        n = x.shape[0]
        query = self.query(pooled).reshape(n, -1, 1)
        key = self.key(pooled).reshape(n, 1, -1)
        return torch.softmax(query * key, dim=-1)


class ScaleChannelAttention(nn.Module):
    """``SCApply``: ``gamma * (A @ value(x)) + x`` for an attention map ``A`` ``(N, C*S, C*S)``."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.value = SEConv1x1(channels, channels)
        self.gamma = nn.Parameter(torch.zeros(1))

    def forward(self, x: torch.Tensor, attention: torch.Tensor) -> torch.Tensor:
        n, c, s, h, w = x.shape
        value = self.value(x).reshape(n, c * s, h * w)
        out = torch.bmm(attention, value).view(n, c, s, h, w)
        return self.gamma * out + x


class SpatialAttention(nn.Module):
    """HW attention of the tii22 variant: attention over the ``H*W`` positions.

    ``p = mean_CS + max_CS``; ``E = softmax_j(a p_i * b p_j)`` with scalar ``a, b``.
    Quirk reproduced on purpose: the value map is reinterpreted, without permutation, from its
    contiguous ``(N, C, S, H, W)`` memory as ``(N, H*W, C*S)``, and the product is reinterpreted
    back the same way.
    """

    def __init__(self, channels: int) -> None:
        super().__init__()
        self.query = SEConv1x1(1, 1)
        self.key = SEConv1x1(1, 1)
        self.value = SEConv1x1(channels, channels)
        self.gamma = nn.Parameter(torch.zeros(1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, c, s, h, w = x.shape
        pooled = _pool_channels_scales(x)
        query = self.query(pooled).reshape(n, h * w, 1)
        key = self.key(pooled).reshape(n, 1, h * w)
        energy = torch.softmax(query * key, dim=-1)
        value = self.value(x).contiguous().view(n, h * w, c * s)
        out = torch.bmm(energy, value).view(n, c, s, h, w)
        return self.gamma * out + x
