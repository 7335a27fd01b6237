"""The SiamSA network: tensors in, tensors out; no tracker state lives here."""

from __future__ import annotations

from typing import Dict

import torch
import torch.nn.functional as F
from torch import nn

from siamsa_core import geometry
from siamsa_core.config import ModelConfig, backbone_spec
from siamsa_core.errors import InvalidInputError
from siamsa_core.network.heads import PairwiseScaleChannelAttention, ScaleAwareAnchorProposal
# The interface names live in a torch-free module (the runtime backends share them).
from siamsa_core.network_io import OUTPUT_NAMES, TemplateFeatures  # noqa: F401

# Extra output of a model with a correlation prior (training only; the graphs keep OUTPUT_NAMES).
PRIOR_OUTPUT = 'prior'


def _check_crop(name: str, crop: torch.Tensor, size: int) -> None:
    if not isinstance(crop, torch.Tensor):
        raise InvalidInputError(f'{name} must be a torch.Tensor, got {type(crop).__name__}')
    if crop.dim() != 4 or crop.shape[1] != 3 or crop.shape[2] != size or crop.shape[3] != size:
        raise InvalidInputError(
            f'{name} must have shape (N, 3, {size}, {size}), got {tuple(crop.shape)}')
    if not crop.is_floating_point():
        raise InvalidInputError(f'{name} must be a floating-point tensor, got {crop.dtype}')


def normalised_xcorr(x4: torch.Tensor, z4: torch.Tensor, eps: float = 1e-6) -> torch.Tensor:
    """Cosine similarity of the template ``z4 (N, C, k, k)`` with every ``k x k`` window of
    ``x4 (N, C, H, W)``: ``(N, 1, H - k + 1, W - k + 1)`` in ``[-1, 1]`` (SiamFC's normalised
    cross-correlation without the mean removal; ``f4`` is non-negative after its ReLU).
    """
    n, c, h, w = x4.shape
    kh, kw = int(z4.shape[-2]), int(z4.shape[-1])
    dot = F.conv2d(x4.reshape(1, n * c, h, w), z4, groups=n).reshape(n, 1, h - kh + 1, w - kw + 1)
    window = F.conv2d((x4 * x4).sum(1, keepdim=True), x4.new_ones(1, 1, kh, kw))
    z_norm = z4.flatten(1).norm(dim=1).reshape(n, 1, 1, 1)
    return dot / (window.clamp_min(0).sqrt() * z_norm + eps)


class CorrelationPrior(nn.Module):
    """A generic localisation prior: ``scale * normalised_xcorr(x4, z4) + bias``, a foreground
    logit map ``(N, 1, 21, 21)`` added to the foreground channel of ``cls1`` and ``cls2``.

    It has two parameters, so it cannot learn what a target looks like; the heads learn the
    rest on top of it. The template-matching part stays as generic as the backbone's features
    (the accuracy issue's finding: frozen ImageNet features localise well, trained heads learn
    the training set's categories and shapes).
    """

    def __init__(self) -> None:
        super().__init__()
        self.scale = nn.Parameter(torch.tensor(10.0))
        self.bias = nn.Parameter(torch.tensor(-6.0))

    def forward(self, x4: torch.Tensor, z4: torch.Tensor) -> torch.Tensor:
        return self.scale * normalised_xcorr(x4, z4) + self.bias


def _add_foreground(logits: torch.Tensor, prior: torch.Tensor, head_weight: float
                    ) -> torch.Tensor:
    """``(N, 2, H, W)`` two-class logits scaled by ``head_weight``, with ``prior (N, 1, H, W)``
    added to channel 1: the foreground probability is ``sigmoid(w (fg - bg) + prior)``."""
    if head_weight != 1.0:
        logits = logits * head_weight
    return torch.cat((logits[:, :1], logits[:, 1:] + prior), dim=1)


class SiamSA(nn.Module):
    """SiamSA: a backbone (AlexNet-BN as released, or a registered pretrained one), SA-APN and
    PSAN heads.

    Inputs are BGR crops with raw 0..255 values (a backbone that needs another normalisation
    does it inside): the template ``(N, 3, 127, 127)`` and the search region
    ``(N, 3, 287, 287)``.
    """

    template_size = geometry.EXEMPLAR_SIZE
    search_size = geometry.INSTANCE_SIZE
    template_cells = geometry.template_cells()
    search_cells = geometry.search_cells()

    def __init__(self, config: ModelConfig) -> None:
        super().__init__()
        self.config = config
        # Provenance of the checkpoint this model was loaded from (empty for a fresh model).
        self.checkpoint_metadata: dict = {}
        self.backbone = backbone_spec(config.backbone).build(config.backbone_channels)
        self.apn = ScaleAwareAnchorProposal(config)
        self.psan = PairwiseScaleChannelAttention(config)
        self.prior = CorrelationPrior() if config.correlation_prior else None

    def template(self, z: torch.Tensor) -> TemplateFeatures:
        """Encode a template crop ``(N, 3, 127, 127)`` into :class:`TemplateFeatures`."""
        _check_crop('template crop', z, self.template_size)
        z4, z5 = self.backbone(z, self.template_cells)
        return TemplateFeatures(z4, self.apn.template_kernel(z5), self.psan.template_kernel(z5))

    def track(self, x: torch.Tensor, features: TemplateFeatures) -> Dict[str, torch.Tensor]:
        """Run the per-frame network on a search crop ``(N, 3, 287, 287)``.

        Returns:
            ``cls1 (N, 2, 21, 21)`` and ``cls2 (N, 2, 21, 21)`` two-class logits (channel 1 is
            foreground), ``cls3 (N, 1, 21, 21)`` a centre-ness logit, ``loc (N, 4, 21, 21)`` box
            offsets ``(dx, dy, log dw, log dh)`` relative to the anchors, and
            ``shape (N, 4, 21, 21)`` the SA-APN anchor distances (left, right, top, bottom) in
            units of ``287 // 4`` px. A model with ``config.correlation_prior`` adds
            :class:`CorrelationPrior` to the foreground logits of ``cls1`` and ``cls2`` (after
            scaling the heads' classification logits, ``cls3`` included, by
            ``config.head_logit_weight``) and also returns the prior itself as
            ``prior (N, 1, 21, 21)`` (for its training loss).
        """
        _check_crop('search crop', x, self.search_size)
        x4, x5 = self.backbone(x, self.search_cells)
        shape, apn = self.apn(x4, x5, features.z4, features.apn_kernel)
        outputs = self.psan(x5, features.psan_kernel, apn)
        outputs['shape'] = shape
        if self.prior is not None:
            prior = self.prior(x4, features.z4)
            weight = self.config.head_logit_weight
            outputs['cls1'] = _add_foreground(outputs['cls1'], prior, weight)
            outputs['cls2'] = _add_foreground(outputs['cls2'], prior, weight)
            if weight != 1.0:
                outputs['cls3'] = outputs['cls3'] * weight
            outputs[PRIOR_OUTPUT] = prior
        return outputs

    def forward(self, z: torch.Tensor, x: torch.Tensor) -> Dict[str, torch.Tensor]:
        """Template and search in one call (training): ``track(x, template(z))``."""
        return self.track(x, self.template(z))


def build_model(config: ModelConfig) -> SiamSA:
    """Build a randomly initialised SiamSA network in eval mode on the CPU."""
    return SiamSA(config).eval()
