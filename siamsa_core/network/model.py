"""The SiamSA network: tensors in, tensors out; no tracker state lives here."""

from __future__ import annotations

from typing import Dict

import torch
from torch import nn

from siamsa_core import geometry
from siamsa_core.config import ModelConfig, backbone_spec
from siamsa_core.errors import InvalidInputError
from siamsa_core.network.heads import PairwiseScaleChannelAttention, ScaleAwareAnchorProposal
# The interface names live in a torch-free module (the runtime backends share them).
from siamsa_core.network_io import OUTPUT_NAMES, TemplateFeatures  # noqa: F401


def _check_crop(name: str, crop: torch.Tensor, size: int) -> None:
    if not isinstance(crop, torch.Tensor):
        raise InvalidInputError(f'{name} must be a torch.Tensor, got {type(crop).__name__}')
    if crop.dim() != 4 or crop.shape[1] != 3 or crop.shape[2] != size or crop.shape[3] != size:
        raise InvalidInputError(
            f'{name} must have shape (N, 3, {size}, {size}), got {tuple(crop.shape)}')
    if not crop.is_floating_point():
        raise InvalidInputError(f'{name} must be a floating-point tensor, got {crop.dtype}')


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
            units of ``287 // 4`` px.
        """
        _check_crop('search crop', x, self.search_size)
        x4, x5 = self.backbone(x, self.search_cells)
        shape, apn = self.apn(x4, x5, features.z4, features.apn_kernel)
        outputs = self.psan(x5, features.psan_kernel, apn)
        outputs['shape'] = shape
        return outputs

    def forward(self, z: torch.Tensor, x: torch.Tensor) -> Dict[str, torch.Tensor]:
        """Template and search in one call (training): ``track(x, template(z))``."""
        return self.track(x, self.template(z))


def build_model(config: ModelConfig) -> SiamSA:
    """Build a randomly initialised SiamSA network in eval mode on the CPU."""
    return SiamSA(config).eval()
