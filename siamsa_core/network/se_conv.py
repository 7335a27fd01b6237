"""Scale-equivariant (SE) convolutions with a steerable Hermite-Gaussian basis.

Shapes: plain maps are ``(N, C, H, W)``; maps with a scale axis are ``(N, C, S, H, W)``.
The basis and the kernel combination follow the SESN formulation used by the release
(spec section 3); the basis is recomputed here and checked against checkpoints.
"""

from __future__ import annotations

import contextlib
from typing import Iterator, Sequence, Tuple

import numpy as np
import torch
import torch.nn.functional as F
from numpy.polynomial.hermite_e import hermeval
from torch import nn


def _one_scale_hermite_gaussian(size: int, scale: float, max_order: int) -> torch.Tensor:
    """Return the ``((max_order+1)**2, size, size)`` Hermite-Gaussian functions at one scale.

    Function ``f = (max_order+1) * order_y + order_x``; the first spatial index runs over X.
    The 1-D factors are evaluated in float64 and the outer product is taken in float32, as the
    release does, so the recomputed basis equals the stored one bit for bit.
    """
    grid = np.linspace(-(size // 2), size // 2, size)
    order_y, order_x = np.indices([max_order + 1, max_order + 1])
    gauss = np.exp(-grid ** 2 / (2 * scale ** 2)) / scale
    basis_x = [gauss * hermeval(grid / scale, [0] * n + [1]) for n in order_x.ravel()]
    basis_y = [gauss * hermeval(grid / scale, [0] * n + [1]) for n in order_y.ravel()]
    bx = torch.tensor(np.stack(basis_x), dtype=torch.float32)
    by = torch.tensor(np.stack(basis_y), dtype=torch.float32)
    return torch.bmm(bx[:, :, None], by[:, None, :])


def hermite_gaussian_basis(kernel_size: int, scales: Sequence[float],
                           effective_size: int) -> torch.Tensor:
    """Compute the normalised steerable basis ``B`` of shape ``(F, S, k, k)``, float32.

    Each scale's support is ``int(k * s / max(scales)) // 2 * 2 + 1`` px, zero-padded to ``k``;
    every function is divided by its L2 norm at the smallest (first) scale.
    """
    max_order = effective_size - 1
    max_scale = max(scales)
    per_scale = []
    for scale in scales:
        support = int(kernel_size * scale / max_scale) // 2 * 2 + 1
        basis = _one_scale_hermite_gaussian(support, scale, max_order)
        pad = (kernel_size - support) // 2
        per_scale.append(F.pad(basis, [pad] * 4))
    basis = torch.stack(per_scale, 1)
    norm = basis.pow(2).sum([2, 3], keepdim=True).sqrt()[:, [0]]
    return basis / norm


_KERNEL_CACHE = {'enabled': True}


@contextlib.contextmanager
def kernel_cache(enabled: bool) -> Iterator[None]:
    """Enable or disable the combined-kernel cache of all SE convolutions inside the block.

    For benchmarks that measure the release's behaviour (kernels recombined every frame).
    """
    previous = _KERNEL_CACHE['enabled']
    _KERNEL_CACHE['enabled'] = enabled
    try:
        yield
    finally:
        _KERNEL_CACHE['enabled'] = previous


class _SEConv(nn.Module):
    """Shared parts of the SE convolutions: the basis buffer and the basis-coefficient weight.

    The weight is ``(Cout, Cin, *weight_scale_dims, F)``; ``basis`` is ``(F, S, k, k)``.
    """

    weight_scale_dims: Tuple[int, ...] = ()

    def __init__(self, in_channels: int, out_channels: int, scales: Sequence[float],
                 kernel_size: int = 3, effective_size: int = 3, padding: int = 1) -> None:
        super().__init__()
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.kernel_size = kernel_size
        self.padding = padding
        self.num_scales = len(scales)
        self.register_buffer('basis', hermite_gaussian_basis(kernel_size, scales, effective_size))
        self.weight = nn.Parameter(torch.empty(out_channels, in_channels, *self.weight_scale_dims,
                                               self.basis.shape[0]))
        nn.init.kaiming_uniform_(self.weight, a=5 ** 0.5)
        self._kernel_cache = None
        self._kernel_key = None

    def combined_kernel(self) -> torch.Tensor:
        """Return the conv2d kernel combined from the weight and the basis."""
        raise NotImplementedError

    def kernel(self) -> torch.Tensor:
        """The combined kernel, computed once and reused while weight and basis are unchanged.

        Without autograd (inference) the kernel is derived state of the parameters: it is cached
        under a key of their storage and version counters, so an in-place update, ``.to()`` or a
        checkpoint load recomputes it. With autograd it is recomputed every call (training).
        """
        if (not _KERNEL_CACHE['enabled'] or (torch.is_grad_enabled() and self.weight.requires_grad)
                or self.weight.is_inference()):
            # Inference tensors have no version counter to key a cache on.
            return self.combined_kernel()
        key = (self.weight.data_ptr(), self.weight._version, self.basis.data_ptr(),
               self.basis._version, self.weight.dtype, self.weight.device)
        if key != self._kernel_key:
            self._kernel_cache = self.combined_kernel()
            self._kernel_key = key
        return self._kernel_cache


class SEConvZ2H(_SEConv):
    """SE convolution from a plain map to a scale map: ``(N, Cin, H, W) -> (N, Cout, S, H, W)``.

    The learnable weight ``(Cout, Cin, F)`` is combined with the basis into one kernel per scale;
    all scales are computed by a single conv2d with ``Cout * S`` output channels. No bias.
    """

    weight_scale_dims = ()

    def combined_kernel(self) -> torch.Tensor:
        """Return the conv2d kernel ``(Cout * S, Cin, k, k)``, output channel = ``o * S + s``."""
        k = self.kernel_size
        kernel = self.weight @ self.basis.view(self.basis.shape[0], -1)
        kernel = kernel.view(self.out_channels, self.in_channels, self.num_scales, k, k)
        return kernel.permute(0, 2, 1, 3, 4).reshape(-1, self.in_channels, k, k)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = F.conv2d(x, self.kernel(), padding=self.padding)
        n, _, h, w = y.shape
        return y.view(n, self.out_channels, self.num_scales, h, w)


class SEConvHH(_SEConv):
    """SE conv between scale maps (scale_size 1): ``(N, Cin, S, H, W) -> (N, Cout, S, H, W)``.

    Scale ``s`` of the output is scale ``s`` of the input convolved with that scale's kernel
    (a conv2d grouped over scales). Weight ``(Cout, Cin, 1, F)``; no bias.
    """

    weight_scale_dims = (1,)

    def combined_kernel(self) -> torch.Tensor:
        """Return the grouped conv2d kernel ``(S * Cout, Cin, k, k)``, scale-major."""
        k = self.kernel_size
        kernel = self.weight[:, :, 0] @ self.basis.view(self.basis.shape[0], -1)
        kernel = kernel.view(self.out_channels, self.in_channels, self.num_scales, k, k)
        return kernel.permute(2, 0, 1, 3, 4).reshape(-1, self.in_channels, k, k)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, c, s, h, w = x.shape
        x = x.permute(0, 2, 1, 3, 4).reshape(n, s * c, h, w)
        y = F.conv2d(x, self.kernel(), padding=self.padding, groups=s)
        _, _, h2, w2 = y.shape
        # contiguous() as in the release: the memory layout fixes the summation order of the
        # BatchNorm3d and attention that follow (see attention.py on why the last ulp matters).
        return y.view(n, s, self.out_channels, h2, w2).permute(0, 2, 1, 3, 4).contiguous()


class SEConv1x1(nn.Module):
    """The same 1x1 convolution on every scale: ``(N, Cin, S, H, W) -> (N, Cout, S, H, W)``.

    Weight ``(Cout, Cin, 1, 1)`` as in the release; no bias.
    """

    def __init__(self, in_channels: int, out_channels: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(out_channels, in_channels, 1, 1))
        nn.init.kaiming_uniform_(self.weight, a=5 ** 0.5)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        # A 1x1 conv2d over the flattened (S*H, W) plane: same sums as a 1x1x1 conv3d, and
        # oneDNN runs it far faster than the CPU's generic conv3d.
        n, c, s, h, w = x.shape
        y = F.conv2d(x.reshape(n, c, s * h, w), self.weight)
        return y.view(n, -1, s, h, w)


class SEBlock(nn.Module):
    """``SE conv -> BatchNorm3d -> ReLU`` on scale maps (the release's SE block)."""

    def __init__(self, conv: nn.Module, out_channels: int) -> None:
        super().__init__()
        self.conv = conv
        self.bn = nn.BatchNorm3d(out_channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.bn(self.conv(x)))


def max_projection(x: torch.Tensor) -> torch.Tensor:
    """Max over the scale axis: ``(N, C, S, H, W) -> (N, C, H, W)``.

    Reduced over a 4-D view ``(N, C, S, H * W)``: the same maximum (exact), and OpenVINO runs a
    4-D reduction faster than a 5-D one (bundled model's track graph, 2 threads: 5 % at fp32,
    7 % at bf16).
    """
    n, c, s, h, w = x.shape
    return x.reshape(n, c, s, h * w).amax(dim=2).view(n, c, h, w)


def depthwise_xcorr(search: torch.Tensor, kernel: torch.Tensor) -> torch.Tensor:
    """Depthwise cross-correlation, per batch item and channel, no padding, no flip.

    Args:
        search: ``(N, C, H, W)`` search features.
        kernel: ``(N, C, h, w)`` template features used as kernels.

    Returns:
        ``(N, C, H - h + 1, W - w + 1)``.
    """
    n, c = kernel.shape[:2]
    out = F.conv2d(search.reshape(1, n * c, search.shape[2], search.shape[3]),
                   kernel.reshape(n * c, 1, kernel.shape[2], kernel.shape[3]), groups=n * c)
    return out.view(n, c, out.shape[2], out.shape[3])
