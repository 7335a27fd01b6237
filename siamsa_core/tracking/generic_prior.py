"""SiamSA with a generic localisation cue: frozen-feature correlation mixed into its scores.

The accuracy issue's finding: a tracker with no trained weight (SiamFC over frozen ImageNet
features, :mod:`siamsa_core.tracking.correlation`) finds the target on unseen sequences better
than trained classification heads, but it cannot follow a box's size and aspect the way a
regression head does. :class:`GenericPriorBackend` wraps any SiamSA inference backend so that
the tracker (unchanged) chooses its cell with part of the evidence coming from the frozen
correlation, and keeps the network's regressed box of that cell.

Per search crop ``(287 px)``, with ``q`` the cosine correlation of the template's central
``template_cells`` cells with the search crop's frozen features
(:func:`siamsa_core.tracking.correlation.xcorr`), cut to the score map's ``21 x 21`` cells
(the same stride and centre) and scaled to ``[0, 1]`` over the map (SiamFC normalises its
response before the window the same way):

- ``cls1`` / ``cls2``: foreground probability ``(1 - weight) p + weight q`` (``p`` the
  network's), returned as two-class logits ``[0, logit]``;
- ``cls3`` (the centre-ness logit, which enters the score raw): times ``1 - weight``;
- ``loc`` and ``shape`` (the box): the network's, untouched.

``weight`` 0 is the network alone (bit for bit); 1 leaves the choice of the cell to the frozen
correlation alone, and then the score is not a confidence (it peaks at 2/3 on every frame).
"""

from __future__ import annotations

from typing import Any, Callable, Dict, Tuple

import numpy as np

from siamsa_core.errors import ConfigError
from siamsa_core.tracking.correlation import central_cells, xcorr

EPS = 1e-6


def _nchw_float32(crop: np.ndarray) -> np.ndarray:
    """A crop in either of the tracker's formats as ``(1, 3, S, S)`` float32."""
    if crop.ndim == 4 and crop.shape[-1] == 3 and crop.shape[1] != 3:
        return np.ascontiguousarray(crop.transpose(0, 3, 1, 2), dtype=np.float32)
    return np.ascontiguousarray(crop, dtype=np.float32)


def _logits(probability: np.ndarray) -> np.ndarray:
    """``(H, W)`` foreground probabilities -> ``(1, 2, H, W)`` float32 two-class logits."""
    p = np.clip(probability, EPS, 1 - EPS)
    return np.stack([np.zeros_like(p), np.log(p / (1 - p))])[np.newaxis].astype(np.float32)


def _foreground(logits: np.ndarray) -> np.ndarray:
    """``(1, 2, H, W)`` two-class logits -> ``(H, W)`` foreground probability."""
    return 1.0 / (1.0 + np.exp(logits[0, 0] - logits[0, 1]))


_FORWARDED = ('crop_format', 'box_anchor', 'template_context_dim', 'tracker_defaults')


class GenericPriorBackend:
    """A SiamSA inference backend with the frozen correlation mixed in (module docstring).

    Args:
        backend: the network's backend (torch, ONNX Runtime, OpenVINO).
        features: the frozen feature function, ``(N, 3, S, S)`` float32 BGR 0..255 ->
            ``(N, C, ceil(S / 8), ceil(S / 8))`` (stride 8, as the score map's).
        weight: share of the frozen correlation in the foreground probability, 0..1.
        template_cells: central cells of the template map correlated (correlation.py).
    """

    def __init__(self, backend: Any, features: Callable[[np.ndarray], np.ndarray],
                 weight: float, template_cells: int = 8) -> None:
        if not 0.0 <= weight <= 1.0:
            raise ConfigError(f'generic prior weight must be in [0, 1], got {weight}')
        self.backend = backend
        self.features = features
        self.weight = float(weight)
        self.template_cells = int(template_cells)
        self.variant = backend.variant
        self.template_size = backend.template_size
        self.search_size = backend.search_size
        # The network's optional attributes that SiamSATracker reads, where it has them (an
        # explicit list: anything else is an AttributeError, not the inner backend's).
        for name in _FORWARDED:
            if hasattr(backend, name):
                setattr(self, name, getattr(backend, name))

    def template(self, z_crop: np.ndarray) -> Tuple[Any, np.ndarray]:
        """The network's template features and the frozen map's central cells."""
        frozen = np.asarray(self.features(_nchw_float32(z_crop)), np.float32)
        return self.backend.template(z_crop), central_cells(frozen, self.template_cells)

    def track(self, x_crop: np.ndarray, features: Tuple[Any, np.ndarray]
              ) -> Dict[str, np.ndarray]:
        """The network's outputs with ``cls1`` / ``cls2`` / ``cls3`` mixed (module docstring)."""
        inner, template = features
        outputs = dict(self.backend.track(x_crop, inner))
        if self.weight == 0.0:
            return outputs
        size = outputs['cls1'].shape[-1]
        response = xcorr(template, np.asarray(self.features(_nchw_float32(x_crop)),
                                              np.float32))[0]
        first = (response.shape[-1] - size) // 2
        if first < 0 or (response.shape[-1] - size) % 2:
            raise ConfigError(f'a {response.shape[-1]}-cell correlation does not centre on '
                              f'the {size}-cell score map')
        q = response[first:first + size, first:first + size]
        q = (q - q.min()) / max(float(q.max() - q.min()), EPS)
        for name in ('cls1', 'cls2'):
            mixed = (1 - self.weight) * _foreground(outputs[name]) + self.weight * q
            outputs[name] = _logits(mixed)
        outputs['cls3'] = (outputs['cls3'] * np.float32(1 - self.weight)).astype(np.float32)
        return outputs
