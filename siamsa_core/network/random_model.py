"""Untrained but well-conditioned SiamSA models, for pipeline checks, tests and benchmarks.

A freshly initialised network fed raw 0..255 pixels produces activations far outside what its
batch norms expect; the outputs then overflow the box decoding. :func:`build_random_model`
calibrates the batch-norm statistics on random crops and starts the output heads near zero,
so boxes and scores are finite (but meaningless: the model has learned nothing).
"""

from __future__ import annotations

import torch
from torch import nn

from siamsa_core.config import ModelConfig
from siamsa_core.network.model import SiamSA


def build_random_model(config: ModelConfig, seed: int = 0, calibration_batches: int = 2,
                       pretrained_backbone: bool = False) -> SiamSA:
    """Build a seeded, untrained SiamSA model in eval mode with calibrated batch norms.

    With ``pretrained_backbone`` the backbone's registered ImageNet weights are loaded first
    (:mod:`siamsa_core.network.pretrained`) and its batch-norm statistics are kept; the
    provenance lands in ``model.checkpoint_metadata['pretrained']``.
    """
    generator = torch.Generator().manual_seed(seed)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = SiamSA(config)
        kept = set()
        if pretrained_backbone:
            from siamsa_core.network.pretrained import load_pretrained_backbone

            model.checkpoint_metadata['pretrained'] = load_pretrained_backbone(model)
            kept = set(model.backbone.features.modules())
        for head in (model.apn.shape_out, model.psan.loc_out, model.psan.cls1_out,
                     model.psan.cls2_out, model.psan.cls3_out):
            nn.init.normal_(head.weight, std=1e-3)
            nn.init.zeros_(head.bias)
        # Anchors start as 71 px squares: every distance 0.5 * 71 px.
        nn.init.constant_(model.apn.shape_out.bias, 0.5)
        for module in model.modules():
            if isinstance(module, nn.modules.batchnorm._BatchNorm) and module not in kept:
                module.reset_running_stats()
                module.momentum = None  # cumulative average over the calibration batches
        model.train()
        for module in kept:
            module.eval()
        with torch.no_grad():
            for _ in range(calibration_batches):
                z = torch.rand(2, 3, model.template_size, model.template_size,
                               generator=generator) * 255
                x = torch.rand(2, 3, model.search_size, model.search_size,
                               generator=generator) * 255
                model(z, x)
        for module in model.modules():
            if isinstance(module, nn.modules.batchnorm._BatchNorm) and module not in kept:
                module.momentum = 0.1
    return model.eval()
