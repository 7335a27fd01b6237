"""The SiamSA network (pure torch, no tracker logic), its strict checkpoint loader and seeded
random models."""

from siamsa_core.network.model import OUTPUT_NAMES, SiamSA, TemplateFeatures, build_model

__all__ = ['OUTPUT_NAMES', 'SiamSA', 'TemplateFeatures', 'build_model']
