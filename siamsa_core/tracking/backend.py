"""Inference backends: the small interface between the tracker and a network implementation.

A backend turns crops (numpy) into network outputs (numpy). The tracker only sees this
interface, so torch and other runtimes are interchangeable behind it: this module holds the
Protocol and the torch implementation; the ONNX Runtime and OpenVINO ones are in
:mod:`siamsa_core.deploy.runtimes`, the factory that picks one in
:mod:`siamsa_core.deploy.builder`. torch is imported by :class:`TorchBackend` only, so the
tracker runs on the other backends where torch is not installed.
"""

from __future__ import annotations

import contextlib
import sys
from typing import TYPE_CHECKING, Any, Dict, Protocol

import numpy as np

from siamsa_core.config import BACKEND_PRECISIONS, TRACKER_DEFAULTS_KEY, TrackerConfig
from siamsa_core.errors import ConfigError
from siamsa_core.network_io import OUTPUT_NAMES, TemplateFeatures
from siamsa_core.runtime import require_torch

if TYPE_CHECKING:  # annotations only: this module loads no torch
    import torch

    from siamsa_core.network.model import SiamSA


class InferenceBackend(Protocol):
    """What the tracker needs from a network implementation.

    A backend may also name ``crop_format`` (one of
    :data:`siamsa_core.tracking.crop.CROP_FORMATS`): the tracker then passes its crops as
    ``(1, S, S, 3)`` uint8 instead of the default ``(1, 3, S, S)`` float32. A backend that names
    it still takes the float32 layout too (tests and parity checks pass that). It may name
    ``box_anchor`` and ``template_context_dim`` (:class:`siamsa_core.config.ModelConfig`);
    without them the tracker uses the release's ``'apn'`` and 0. It may name
    ``tracker_defaults``, the tracker settings its model records
    (:func:`siamsa_core.config.check_tracker_defaults`; :func:`tracker_defaults_of`).
    """

    variant: str
    template_size: int
    search_size: int

    def template(self, z_crop: np.ndarray) -> Any:
        """Encode a ``(1, 3, 127, 127)`` float32 BGR crop into opaque template features."""

    def track(self, x_crop: np.ndarray, features: Any) -> Dict[str, np.ndarray]:
        """Map a ``(1, 3, 287, 287)`` float32 crop to float32 outputs ``cls1..shape``."""


PRECISIONS = BACKEND_PRECISIONS['torch']


class TorchBackend:
    """Runs a :class:`SiamSA` module with torch on the model's device, without autograd.

    Args:
        model: the network.
        precision: ``'fp32'`` (default, the release's numbers) or ``'bf16'`` (autocast to
            bfloat16: oneDNN uses AMX / AVX-512-BF16 where the CPU has them; outputs change at
            the 1e-2 level, so measure accuracy before relying on it).
    """

    def __init__(self, model: SiamSA, precision: str = 'fp32') -> None:
        if precision not in PRECISIONS:
            raise ConfigError(f'precision must be one of {PRECISIONS}, got {precision!r}')
        self._torch = require_torch('the torch backend')
        self.model = model.eval()
        self.precision = precision
        self.variant = model.config.variant
        self.box_anchor = model.config.box_anchor
        self.template_context_dim = model.config.template_context_dim
        self.tracker_defaults = dict(model.checkpoint_metadata.get(TRACKER_DEFAULTS_KEY, {}))
        self.template_size = model.template_size
        self.search_size = model.search_size

    @property
    def device(self) -> 'torch.device':
        """Device of the model's parameters."""
        return next(self.model.parameters()).device

    def _tensor(self, crop: np.ndarray) -> 'torch.Tensor':
        return self._torch.from_numpy(crop).to(self.device)

    def _context(self):
        if self.precision == 'bf16':
            return self._torch.autocast(self.device.type, dtype=self._torch.bfloat16)
        return contextlib.nullcontext()

    def template(self, z_crop: np.ndarray) -> TemplateFeatures:
        """Template features of a ``(1, 3, 127, 127)`` float32 crop."""
        with self._torch.no_grad(), self._context():
            return self.model.template(self._tensor(z_crop))

    def track(self, x_crop: np.ndarray, features: TemplateFeatures) -> Dict[str, np.ndarray]:
        """Float32 outputs ``cls1..shape`` of a ``(1, 3, 287, 287)`` float32 crop."""
        with self._torch.no_grad(), self._context():
            outputs = self.model.track(self._tensor(x_crop), features)
        return {name: outputs[name].float().cpu().numpy() for name in OUTPUT_NAMES}


def tracker_defaults_of(backend: Any) -> Dict[str, Any]:
    """The tracker settings ``backend``'s model records (empty: none, the release's)."""
    return dict(getattr(backend, 'tracker_defaults', None) or {})


def model_tracker_config(model_or_backend: Any, **overrides: Any) -> TrackerConfig:
    """The tracker settings for a model (a :class:`SiamSA` or an inference backend): its
    variant's release preset, then the settings it records (:func:`tracker_defaults_of`), then
    ``overrides`` (:meth:`TrackerConfig.preset`)."""
    backend = as_backend(model_or_backend)
    return TrackerConfig.preset(backend.variant, tracker_defaults_of(backend), **overrides)


def as_backend(model_or_backend: Any) -> InferenceBackend:
    """Wrap a :class:`SiamSA` module in a :class:`TorchBackend`; pass a backend through."""
    # A SiamSA instance can only exist once its module is loaded: no import (and no torch) here.
    network = sys.modules.get('siamsa_core.network.model')
    if network is not None and isinstance(model_or_backend, network.SiamSA):
        return TorchBackend(model_or_backend)
    for attribute in ('template', 'track', 'variant', 'template_size', 'search_size'):
        if not hasattr(model_or_backend, attribute):
            raise TypeError(f'{type(model_or_backend).__name__} is neither a SiamSA model nor '
                            f'an inference backend (no {attribute!r})')
    return model_or_backend
