"""The SiamSA network modules (pure torch, no tracker logic)."""

from siamsa_core.network.model import OUTPUT_NAMES, SiamSA, TemplateFeatures, build_model

__all__ = ['OUTPUT_NAMES', 'SiamSA', 'TemplateFeatures', 'build_model']
