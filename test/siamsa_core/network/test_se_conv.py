"""SE convolutions: the basis as specified, and kernels equal to per-scale reference convs."""

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from siamsa_core.network.se_conv import (SEConv1x1, SEConvHH, SEConvZ2H, depthwise_xcorr,
                                         hermite_gaussian_basis, max_projection)
from test.conftest import reference_file

SCALES = (0.833, 1.0, 1.2)


@pytest.mark.parametrize('variant', ['iros22', 'tii22'])
def test_basis_equals_every_stored_basis(variant):
    state = torch.load(reference_file(variant, '.pth'), weights_only=True)['state_dict']
    basis = hermite_gaussian_basis(3, SCALES, 3)
    stored = [k for k in state if k.endswith('.basis')]
    assert len(stored) == 11
    # Bitwise on the AVX-512 Xeon this was written on; on an AVX2-only AMD EPYC torch's
    # vectorised exp differs in the last bit of 12 of the 243 values (3e-8). The model runs
    # the checkpoint's stored basis, so its outputs do not depend on it.
    for key in stored:
        torch.testing.assert_close(state[key], basis, rtol=0, atol=6e-8, msg=key)


def test_basis_formula_by_hand():
    basis = hermite_gaussian_basis(3, SCALES, 3)
    assert basis.shape == (9, 3, 3, 3) and basis.dtype == torch.float32
    # f = 0 is the plain Gaussian; at the smallest scale it has unit L2 norm.
    s = SCALES[1]
    grid = np.array([-1.0, 0.0, 1.0])
    g = np.exp(-grid ** 2 / (2 * s ** 2)) / s
    expected = np.outer(g, g)
    s0 = SCALES[0]
    g0 = np.exp(-grid ** 2 / (2 * s0 ** 2)) / s0
    expected /= np.linalg.norm(np.outer(g0, g0))
    np.testing.assert_allclose(basis[0, 1].numpy(), expected, rtol=1e-6)
    # f = 1 has order_x = 1: He_1(X/s) = X/s along the first index, constant along the second.
    gx = g * grid / s
    np.testing.assert_allclose(basis[1, 1].numpy() * np.linalg.norm(
        np.outer(g0 * grid / s0, g0)), np.outer(gx, g), rtol=1e-5, atol=1e-7)
    for f in range(9):
        assert abs(torch.linalg.norm(basis[f, 0]).item() - 1.0) < 1e-6


def test_small_scale_support_is_zero_padded():
    basis = hermite_gaussian_basis(3, (2.0, 0.5), 3)
    # int(3 * 0.5 / 2.0) // 2 * 2 + 1 = 1: the 0.5 scale lives on the centre pixel only.
    assert torch.isfinite(basis).all()
    border = basis[:, 1].clone()
    border[:, 1, 1] = 0
    assert torch.count_nonzero(border) == 0


def _kernel_for_scale(weight, basis, s):
    return torch.einsum('oif,fhw->oihw', weight, basis[:, s])


def test_z2h_equals_per_scale_convolutions():
    conv = SEConvZ2H(5, 4, SCALES)
    x = torch.randn(2, 5, 9, 9)
    y = conv(x)
    assert y.shape == (2, 4, 3, 9, 9)
    for s in range(3):
        ref = F.conv2d(x, _kernel_for_scale(conv.weight, conv.basis, s), padding=1)
        torch.testing.assert_close(y[:, :, s], ref, rtol=1e-5, atol=1e-5)


def test_hh_equals_per_scale_convolutions():
    conv = SEConvHH(5, 4, SCALES)
    x = torch.randn(2, 5, 3, 9, 9)
    y = conv(x)
    assert y.shape == (2, 4, 3, 9, 9)
    for s in range(3):
        kernel = _kernel_for_scale(conv.weight[:, :, 0], conv.basis, s)
        torch.testing.assert_close(y[:, :, s], F.conv2d(x[:, :, s], kernel, padding=1),
                                   rtol=1e-5, atol=1e-5)


def test_1x1_is_the_same_conv_on_every_scale():
    conv = SEConv1x1(5, 4)
    x = torch.randn(2, 5, 3, 6, 6)
    y = conv(x)
    for s in range(3):
        torch.testing.assert_close(y[:, :, s], F.conv2d(x[:, :, s], conv.weight))


def test_depthwise_xcorr_and_max_projection():
    x, z = torch.randn(2, 3, 10, 10), torch.randn(2, 3, 4, 4)
    out = depthwise_xcorr(x, z)
    assert out.shape == (2, 3, 7, 7)
    n, c, i, j = 1, 2, 3, 5
    expected = (x[n, c, i:i + 4, j:j + 4] * z[n, c]).sum()
    assert abs(out[n, c, i, j].item() - expected.item()) < 1e-5
    stack = torch.randn(2, 3, 4, 5, 5)
    assert torch.equal(max_projection(stack), stack.max(dim=2).values)  # exact


def test_kernel_cache_follows_the_weights():
    conv = SEConvZ2H(4, 3, SCALES)
    x = torch.randn(1, 4, 7, 7)
    with torch.no_grad():
        first = conv(x)
        assert conv.kernel() is conv.kernel()  # cached between frames
        conv.weight.mul_(2.0)  # in-place update: new version, new kernel
        torch.testing.assert_close(conv(x), 2 * first)
        conv.load_state_dict({'weight': torch.zeros_like(conv.weight), 'basis': conv.basis})
        assert torch.count_nonzero(conv(x)) == 0
    y = conv(x)  # with autograd: recomputed, and gradients reach the weight
    y.sum().backward()
    assert conv.weight.grad is not None
