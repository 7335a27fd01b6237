"""A training-free correlation tracker: SiamFC's search over frozen features (issue 34's floor).

No learned tracking weights at all: the template's feature map is cross-correlated with the
search region's at three scales, and the peak of the upsampled, cosine-windowed response is the
new centre (Bertinetto et al., *Fully-Convolutional Siamese Networks for Object Tracking*,
ECCV-W 2016, the SiamFC-3s tracker and its published hyper-parameters). The features are
whatever ``features`` returns; :func:`siamsa_core.network.frozen.imagenet_features` gives the
ImageNet EfficientNet-Lite0 cut at stage 4 with stride 8, the generic features that the
accuracy issue measured localising better than trained heads on unseen sequences.

Per frame, with ``s_z = sqrt((w + p)(h + p))``, ``p = context_amount (w + h)`` (image px):

1. The search crops: side ``s_x * k`` image px for every scale factor ``k`` of
   ``scale_step ** (-1, 0, 1)`` (with ``scale_count`` 3; ``s_x = s_z * instance_size /
   exemplar_size``), resized to ``instance_size`` px, centred on the last centre, padded with
   the init image's mean colour.
2. ``r_k = xcorr(features(z), features(x_k))``: ``(R, R)`` per scale (``R = 17`` for stride 8),
   upsampled bicubically by ``response_up``; the scales other than 1 are multiplied by
   ``scale_penalty``; the scale with the highest peak wins.
3. Its response is shifted to a minimum of 0, divided by its sum and blended with a Hanning
   window: ``(1 - window_influence) r + window_influence hann``; the peak's displacement from
   the centre, ``/ response_up * stride`` crop px, times ``s_x k / instance_size`` is the move in
   image px.
4. The size follows the winning scale slowly: ``size *= 1 + scale_lr (k - 1)``, bounded to
   ``[min_scale, max_scale]`` times the init size.

One departure from SiamFC, whose features were trained for a plain dot product: the
correlation is the cosine of the template with each window (``normalised``), since with frozen
features the dot product follows the feature energy, not the match. The score reported is the
winning peak (the cosine; with ``normalised`` off, the dot product over the template's own
energy ``sum(z * z)``); the status is always ``tracking`` (no cue for a lost target).

``discriminative`` replaces step 2's correlation by a discriminative correlation filter learnt
online on the same features (the multichannel filter of Bolme et al., *Visual Object
Tracking using Adaptive Correlation Filters*, CVPR 2010, in Danelljan et al.'s form, *Accurate
Scale Estimation for Robust Visual Tracking*, BMVC 2014): on the init frame's search crop
``x`` (features per crop scaled to a mean cell energy of 1, times a Hanning window) and a
Gaussian label ``y`` on the target (``dcf_sigma`` of its side), ``A_c = conj(Y) X_c`` and
``B = sum_c conj(X_c) X_c``; a search map ``z`` responds ``F^-1(sum_c conj(A_c) Z_c / (B +
dcf_lambda mean(B)))``, which is high on the target and low on the background it was learnt
against (the template correlation is high on anything that looks alike). After each frame
``A`` and ``B`` move ``dcf_rate`` of the way to those of the winning scale's crop with the
label on the new position (no feature pass more). The response has the search map's side; its
centre is the crop's. The score is the filter's peak (1: the label's). With ``dcf_blend`` below
1 the filter's response is sampled at the template correlation's centres and averaged with it
(``(1 - b) xcorr + b filter``); the template memory's test stays the correlation's cosine.

``scale_search='template'`` moves the scale search from the search crops to the template (one
feature pass a frame instead of ``scale_count``): one search crop of side ``s_x``, correlated
with the template taken at every scale ``k`` (crops of side ``s_z / k``, where the target shows
``k`` times as large as in the plain template); the peak of scale ``k`` says the target grew by
``k`` as in SiamFC, and the move is read at the crop's own scale. The filter's response (one
search map) is shared by the scales. ``scale_search='features'`` keeps SiamFC's structure (one
template, a search map per scale, the filter on each) but makes the maps from the one map of
the scale-1 crop: map ``k`` is that map zoomed by ``1 / k`` about its centre (separable
bilinear resampling of the cells, zero beyond the map; :func:`zoom_matrix`), what a crop of
side ``s_x k`` gives where the features follow a small change of scale.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, Optional, Sequence, Tuple

import cv2
import numpy as np

from siamsa_core.config import TrackStatus
from siamsa_core.geometry import context_size
from siamsa_core.errors import ConfigError
from siamsa_core.tracking.crop import crop_patch_bgr, to_network_input
from siamsa_core.tracking.tracker import SiamSATracker, TrackResult, blend_features
from siamsa_core.tracking.validation import check_box_xywh, check_image_bgr

# ``features(crops)``: ``(N, 3, S, S)`` float32 BGR 0..255 -> ``(N, C, h, w)`` float32.
FeatureFunction = Callable[[np.ndarray], np.ndarray]
SCALE_SEARCHES = ('search', 'template', 'features')
# The floor's settings over SiamFC-3s's (``siamsa cv --trackers xcorr --xcorr-set ...``).
FLOOR_SETTINGS = {'scale_step': 1.1, 'discriminative': True, 'dcf_blend': 0.5,
                  'template_update_rate': 0.2}


@dataclass(frozen=True)
class CorrelationConfig:
    """SiamFC-3s's hyper-parameters (the paper's; none was tuned here) and the correlation.

    Attributes:
        exemplar_size / instance_size: template / search crop sides, px.
        context_amount: context margin around the target, fraction of ``w + h``.
        stride: output stride of the features on the crops, px.
        scale_step: ratio of neighbouring search scales.
        scale_count: how many search scales, odd (3: ``step ** -1, 1, step``).
        scale_penalty: factor on the peaks of the two changed scales.
        scale_lr: how far the size follows the winning scale per frame (0..1].
        window_influence: weight of the Hanning window in the blended response (0..1).
        template_cells: side of the central part of the template's feature map that is
            correlated, cells (0: all of it). The map's outer cells see the zero padding of the
            network's "same" convolutions, which the search map's border cells see too: kept,
            they pull the peak to the search region's border.
        normalised: correlate by the cosine of template and window (:func:`xcorr`), not the
            plain dot product of SiamFC (whose features were trained for it).
        response_up: upsampling factor of the response before its peak is read.
        min_scale / max_scale: bounds of the size relative to the init size.
        template_update_rate: online adaptation (not in SiamFC; 0 = off): every
            ``template_update_every`` frames whose peak reaches ``template_update_score``, the
            template becomes ``(1 - rate) * first + rate * latest``, ``latest`` the features at
            the new box (the first frame's always kept, as SiamSATracker's
            ``template_update_rate``); one template feature pass per update.
        template_update_score: the peak (cosine with ``normalised``) a frame needs to update.
        template_update_every: frames between updates, >= 1.
        discriminative: a correlation filter learnt online (module docstring) instead of the
            template correlation (not in SiamFC; the template is then unused).
        dcf_lambda: the filter's regularisation, relative to the mean of its denominator.
        dcf_sigma: the label's standard deviation, fraction of the target's side
            ``sqrt(w h)`` on the search map.
        dcf_rate: how far the filter moves towards each new frame's, (0, 1].
        dcf_blend: with ``discriminative``, the filter's weight in a blend with the template
            correlation, ``(1 - b) xcorr + b filter`` on the correlation's grid (the filter's
            response sampled at the same centres); 1: the filter alone, on the whole map.
        scale_search: where the scales are searched: ``search`` (SiamFC: one search crop and
            feature pass per scale), ``template`` (one search crop, the template at every
            scale) or ``features`` (one search crop, its map zoomed per scale; module
            docstring).
    """

    exemplar_size: int = 127
    instance_size: int = 255
    context_amount: float = 0.5
    stride: int = 8
    scale_step: float = 1.0375
    scale_count: int = 3
    scale_penalty: float = 0.9745
    scale_lr: float = 0.59
    window_influence: float = 0.176
    response_up: int = 16
    min_scale: float = 0.2
    max_scale: float = 5.0
    normalised: bool = True
    template_cells: int = 8
    template_update_rate: float = 0.0
    template_update_score: float = 0.6
    template_update_every: int = 5
    discriminative: bool = False
    dcf_lambda: float = 0.01
    dcf_sigma: float = 0.1
    dcf_rate: float = 0.01
    dcf_blend: float = 1.0
    scale_search: str = 'search'

    def __post_init__(self) -> None:
        if not (self.instance_size > self.exemplar_size > 0 and self.stride > 0
                and self.response_up >= 1):
            raise ConfigError('need instance_size > exemplar_size > 0, stride > 0 and '
                              f'response_up >= 1, got {self.instance_size}, '
                              f'{self.exemplar_size}, {self.stride}, {self.response_up}')
        if not (self.scale_count >= 1 and self.scale_count % 2 == 1 and self.scale_step >= 1.0
                and 0 < self.scale_penalty <= 1.0
                and 0 < self.scale_lr <= 1.0 and 0 <= self.window_influence <= 1.0
                and self.context_amount >= 0 and 0 < self.min_scale <= 1.0 <= self.max_scale):
            raise ConfigError(f'CorrelationConfig out of range: {self}')
        if not (0.0 <= self.template_update_rate <= 1.0 and self.template_update_every >= 1
                and np.isfinite(self.template_update_score)):
            raise ConfigError('template_update_rate must be in [0, 1], template_update_every '
                              f'>= 1 and template_update_score finite, got {self}')
        if not (self.dcf_lambda > 0 and self.dcf_sigma > 0 and 0 < self.dcf_rate <= 1.0
                and np.isfinite(self.dcf_lambda) and np.isfinite(self.dcf_sigma)
                and 0.0 <= self.dcf_blend <= 1.0):
            raise ConfigError('need dcf_lambda > 0, dcf_sigma > 0, dcf_rate in (0, 1] and '
                              f'dcf_blend in [0, 1], got {self.dcf_lambda}, {self.dcf_sigma}, '
                              f'{self.dcf_rate}, {self.dcf_blend}')
        if self.scale_search not in SCALE_SEARCHES:
            raise ConfigError(f'scale_search must be one of {SCALE_SEARCHES}, got '
                              f'{self.scale_search!r}')
        if self.scale_search == 'template' and self.discriminative and self.dcf_blend == 1.0:
            raise ConfigError("scale_search='template' searches the scales with the template "
                              'correlation: the filter alone (dcf_blend 1) has no scales')

    @classmethod
    def floor(cls, **changes: Any) -> 'CorrelationConfig':
        """The training-free floor of docs/evaluation.md (*A training-free floor*): SiamFC-3s
        with ``scale_step`` 1.1, the discriminative filter blended half and half with the
        template correlation, and the template memory at rate 0.2; ``changes`` on top. On the
        cross-validation folds (60 tracks, 7 inits) it scores AUC 0.542 +- 0.081 against
        NanoTrack v2's 0.550 +- 0.038, with no trained tracking weight."""
        return cls(**dict(FLOOR_SETTINGS, **changes))

    @property
    def scales(self) -> np.ndarray:
        """The search scale factors ``(scale_count,)``, smallest first (1 in the middle)."""
        half = self.scale_count // 2
        return self.scale_step ** np.arange(-half, half + 1, dtype=np.float64)


@dataclass
class CorrelationState:
    """One target between frames.

    Attributes:
        center_xy: centre ``(cx, cy)``, image px, float64 ``(2,)``.
        size_wh: size ``(w, h)``, image px, float64 ``(2,)``.
        init_size_wh: the size at init, image px ``(2,)`` (bounds the size).
        pad_color_bgr: the init image's per-channel mean ``(3,)``, the fill beyond the image.
        template: the template's features in use ``(T, C, k, k)`` float32: ``T`` 1, or
            with ``scale_search='template'`` one per scale (smallest scale first).
        frame_index: frames tracked since init.
        init_template: the first frame's template features (None: ``template`` is them).
        template_updates: template updates since init (``template_update_rate > 0``).
        filter_num: ``discriminative``: the filter's numerator ``A`` ``(C, H, W // 2 + 1)``
            complex (the search map's real FFT); None otherwise.
        filter_den: its denominator ``B`` ``(H, W // 2 + 1)`` float.
        score: the last frame's score (:class:`TrackResult`'s; 1 at init, the template's
            cosine with itself).
    """

    center_xy: np.ndarray
    size_wh: np.ndarray
    init_size_wh: np.ndarray
    pad_color_bgr: np.ndarray
    template: np.ndarray
    frame_index: int = 0
    init_template: Optional[np.ndarray] = None
    template_updates: int = 0
    filter_num: Optional[np.ndarray] = None
    filter_den: Optional[np.ndarray] = None
    score: float = 1.0

    def copy(self) -> 'CorrelationState':
        """An independent copy (the template is shared: it is never changed in place)."""
        return dataclasses.replace(self, center_xy=self.center_xy.copy(),
                                   size_wh=self.size_wh.copy())

    @property
    def box_xywh(self) -> Tuple[float, float, float, float]:
        """Current box ``(cx - w/2, cy - h/2, w, h)``, image px."""
        (cx, cy), (w, h) = self.center_xy, self.size_wh
        return float(cx - w / 2), float(cy - h / 2), float(w), float(h)


def central_cells(feature_map: np.ndarray, keep: int) -> np.ndarray:
    """The central ``keep x keep`` cells of a ``(N, C, k, k)`` map (contiguous; ``keep`` 0:
    the whole map). Raises ConfigError when they do not centre in it."""
    if not keep:
        return feature_map
    side = feature_map.shape[-1]
    if keep > side or (side - keep) % 2:
        raise ConfigError(f'template_cells {keep} does not centre in a {side}-cell map')
    first = (side - keep) // 2
    return np.ascontiguousarray(feature_map[..., first:first + keep, first:first + keep])


def xcorr(template: np.ndarray, search: np.ndarray, normalised: bool = True) -> np.ndarray:
    """Valid cross-correlation of ``template (1, C, k, k)`` with each of ``search (N, C, H, W)``:
    ``(N, H - k + 1, W - k + 1)`` float32, channels summed. With ``T`` templates
    ``(T, C, k, k)`` and one search map ``(1, C, H, W)``: each template with it, ``(T, ...)``.

    ``normalised``: the cosine of the template with each ``C x k x k`` window (in [-1, 1]);
    else the plain dot product, which frozen features make follow the feature energy rather
    than the match (on real frames the peak ran to the brightest texture).
    """
    t, channels, kh, kw = template.shape
    n, c2, h, w = search.shape
    if c2 != channels or h < kh or w < kw or (t > 1 and n > 1):
        raise ConfigError(f'cannot correlate a {template.shape} template with {search.shape}')
    pairs = [(i if t > 1 else 0, i if n > 1 else 0) for i in range(max(t, n))]
    out = np.zeros((len(pairs), h - kh + 1, w - kw + 1), np.float32)
    for index, (zi, xi) in enumerate(pairs):
        for channel in range(channels):
            out[index] += cv2.matchTemplate(search[xi, channel], template[zi, channel],
                                            cv2.TM_CCORR)
    if not normalised:
        return out
    ones = np.ones((kh, kw), np.float32)
    z_norms = [float(np.sqrt((z * z).sum())) for z in template]  # float32 sums, as before
    x_norms = [np.sqrt(np.maximum(cv2.matchTemplate(
        np.ascontiguousarray((search[xi] ** 2).sum(axis=0)), ones, cv2.TM_CCORR), 0.0))
        for xi in range(n)]
    for index, (zi, xi) in enumerate(pairs):
        out[index] /= x_norms[xi] * z_norms[zi] + 1e-6
    return out


def zoom_matrix(cells: int, factor: float) -> np.ndarray:
    """``(cells, cells)`` float32 ``Z``: ``Z @ v`` samples ``v`` (``cells`` long) bilinearly at
    ``c + (i - c) factor`` for output cell ``i``, ``c = (cells - 1) / 2`` (zero beyond the
    ends). ``Z @ m @ Z.T`` zooms a map out by ``factor`` about its centre (``factor`` > 1: the
    content shrinks, as in a crop ``factor`` times as wide)."""
    centre = (cells - 1) / 2
    where = centre + (np.arange(cells) - centre) * factor
    low = np.floor(where).astype(int)
    weight = where - low
    out = np.zeros((cells, cells), np.float64)
    for index, (cell, w) in enumerate(zip(low, weight)):
        for source, value in ((cell, 1.0 - w), (cell + 1, w)):
            if 0 <= source < cells and value > 0:
                out[index, source] += value
    return out.astype(np.float32)


def gaussian_label(shape_hw: Tuple[int, int], center_yx: Sequence[float],
                   sigma: float) -> np.ndarray:
    """``(H, W)`` float64: ``exp(-d^2 / (2 sigma^2))``, ``d`` the cell distance to
    ``center_yx``, taken circularly (the filter's correlation is circular)."""
    axes = []
    for extent, centre in zip(shape_hw, center_yx):
        offset = (np.arange(extent) - centre + extent / 2) % extent - extent / 2
        axes.append(np.exp(-offset ** 2 / (2 * sigma ** 2)))
    return np.outer(axes[0], axes[1])


def filter_terms(search: np.ndarray, label: np.ndarray, window: np.ndarray
                 ) -> Tuple[np.ndarray, np.ndarray]:
    """The filter's ``(A (C, H, W // 2 + 1) complex, B (H, W // 2 + 1))`` from one search map
    ``(C, H, W)`` and its label ``(H, W)`` (module docstring); the map is windowed first."""
    return spectrum_terms(np.fft.rfft2(search * window), label)


def spectrum_terms(spectrum: np.ndarray, label: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """:func:`filter_terms` from the windowed map's real FFT ``(C, H, W // 2 + 1)``."""
    num = np.conj(np.fft.rfft2(label))[np.newaxis] * spectrum
    den = (spectrum.real ** 2 + spectrum.imag ** 2).sum(axis=0)
    return num, den


def filter_response(num: np.ndarray, den: np.ndarray, search: np.ndarray, window: np.ndarray,
                    regularisation: float, shift: float = 0.0) -> np.ndarray:
    """``(H, W)`` float32: the filter's response on one search map ``(C, H, W)``: the label
    where the target is (on the map it was learnt from, the label itself). ``shift``: the
    response at cell ``(i + shift, j + shift)`` instead (a sub-cell resampling, exact for the
    circular response)."""
    return spectrum_response(num, den, np.fft.rfft2(search * window), search.shape[-2:],
                             regularisation, shift)


def spectrum_response(num: np.ndarray, den: np.ndarray, spectrum: np.ndarray,
                      shape_hw: Tuple[int, int], regularisation: float,
                      shift: float = 0.0) -> np.ndarray:
    """:func:`filter_response` from the windowed map's real FFT ``(C, H, W // 2 + 1)``."""
    total = (np.conj(num) * spectrum).sum(axis=0) / (den + regularisation)
    if shift:
        ky = np.fft.fftfreq(shape_hw[0])[:, None]
        kx = np.fft.rfftfreq(shape_hw[1])[None, :]
        total = total * np.exp(2j * np.pi * shift * (ky + kx))
    return np.fft.irfft2(total, s=tuple(shape_hw)).astype(np.float32)


class CorrelationTracker:
    """The SiamFC-3s tracker (module docstring) over a feature function.

    Args:
        features: ``(N, 3, S, S)`` float32 BGR 0..255 crops -> ``(N, C, h, w)`` float32 maps at
            ``config.stride``; the same function for the template and the search crops.
        config: hyper-parameters (SiamFC-3s's by default).
    """

    def __init__(self, features: FeatureFunction,
                 config: Optional[CorrelationConfig] = None) -> None:
        self.features = features
        self.config = config if config is not None else CorrelationConfig()
        self.state: Optional[CorrelationState] = None
        self._window: Optional[np.ndarray] = None
        self._map_window: Optional[np.ndarray] = None
        self._zooms: Optional[Tuple[Tuple[int, int], list]] = None

    def _hanning(self, side: int) -> np.ndarray:
        if self._window is None or self._window.shape[0] != side:
            hann = np.hanning(side)
            window = np.outer(hann, hann)
            self._window = (window / window.sum()).astype(np.float32)
        return self._window

    def _context_size(self, size_wh: np.ndarray) -> float:
        return float(context_size(size_wh[0], size_wh[1], self.config.context_amount))

    def _filter_window(self, shape_hw: Tuple[int, int]) -> np.ndarray:
        if self._map_window is None or self._map_window.shape != tuple(shape_hw):
            self._map_window = np.outer(np.hanning(shape_hw[0]), np.hanning(shape_hw[1]))
        return self._map_window

    @staticmethod
    def _energy_normalised(maps: np.ndarray) -> np.ndarray:
        """``(N, C, H, W)`` maps each scaled to a mean cell energy ``sum_c f^2`` of 1."""
        energy = (maps.astype(np.float64) ** 2).sum(axis=1).mean(axis=(1, 2))
        return (maps / np.sqrt(np.maximum(energy, 1e-12))[:, None, None, None]).astype(
            np.float32)

    def _zoomed(self, search_map: np.ndarray) -> np.ndarray:
        """``(S, C, H, W)``: the one search map ``(C, H, W)`` zoomed out by every scale."""
        height, width = search_map.shape[-2:]
        key = (height, width)
        if self._zooms is None or self._zooms[0] != key:
            self._zooms = (key, [(zoom_matrix(height, k), zoom_matrix(width, k))
                                 for k in self.config.scales])
        return np.stack([search_map if k == 1.0 else rows @ search_map @ cols.T
                         for k, (rows, cols) in zip(self.config.scales, self._zooms[1])]
                        ).astype(np.float32)

    def _label(self, shape_hw: Tuple[int, int], size_wh: np.ndarray, s_x: float,
               shift_cells: Sequence[float] = (0.0, 0.0)) -> np.ndarray:
        """The Gaussian label on a search map of ``shape_hw`` cells for a target of ``size_wh``
        image px in a crop of side ``s_x`` image px, its centre moved ``shift_cells`` (y, x)
        from the map's centre."""
        cfg = self.config
        side_cells = float(np.sqrt(size_wh[0] * size_wh[1])) * cfg.instance_size / s_x / cfg.stride
        centre = [(n - 1) / 2 + d for n, d in zip(shape_hw, shift_cells)]
        return gaussian_label(shape_hw, centre, max(cfg.dcf_sigma * side_cells, 0.25))

    def _feature_map(self, crops: np.ndarray) -> np.ndarray:
        out = np.asarray(self.features(crops), dtype=np.float32)
        if out.ndim != 4 or out.shape[0] != crops.shape[0]:
            raise ConfigError(f'the feature function returned {out.shape} for {crops.shape} '
                              'crops; need (N, C, h, w)')
        return out

    # -- functional interface -------------------------------------------------------------
    def start(self, image_bgr: np.ndarray, box_xywh: Sequence[float]) -> CorrelationState:
        """Encode the target in ``box_xywh`` ``(x, y, w, h)`` px of ``image_bgr``; its state."""
        image = check_image_bgr(image_bgr)
        x, y, w, h = check_box_xywh(box_xywh, image.shape, 'init box')
        center = np.array([x + (w - 1) / 2, y + (h - 1) / 2])
        size = np.array([w, h], np.float64)
        pad_color = np.mean(image, axis=(0, 1))
        template = self._template(image, center, size, pad_color)
        state = CorrelationState(center, size, size.copy(), pad_color, template,
                                 init_template=template)
        if self.config.discriminative:
            cfg = self.config
            s_x = self._context_size(size) * cfg.instance_size / cfg.exemplar_size
            crop = to_network_input(crop_patch_bgr(image, center, cfg.instance_size,
                                                   max(1, round(s_x)), pad_color))
            search = self._energy_normalised(self._feature_map(crop))[0]
            shape = search.shape[-2:]
            state.filter_num, state.filter_den = filter_terms(
                search, self._label(shape, size, s_x), self._filter_window(shape))
        return state

    def _template(self, image: np.ndarray, center: np.ndarray, size: np.ndarray,
                  pad_color: np.ndarray) -> np.ndarray:
        """The template features ``(T, C, k, k)`` of the target at ``center`` with ``size``
        (image px) in ``image``: their central ``template_cells``; ``T`` 1, or one per scale
        ``k`` (crops of side ``s_z / k``) with ``scale_search='template'``."""
        cfg = self.config
        s_z = self._context_size(size)
        factors = cfg.scales if cfg.scale_search == 'template' else [1.0]
        crops = np.concatenate([to_network_input(crop_patch_bgr(
            image, center, cfg.exemplar_size, max(1, round(s_z / k)), pad_color))
            for k in factors])
        return central_cells(self._feature_map(crops), cfg.template_cells)

    def _updated_template(self, state: CorrelationState, image: np.ndarray,
                          score: float) -> CorrelationState:
        """``state`` with its template blended towards the look at its box in ``image``
        (``template_update_rate``), when this frame qualifies."""
        cfg = self.config
        if not (cfg.template_update_rate > 0 and score >= cfg.template_update_score
                and state.frame_index % cfg.template_update_every == 0
                and state.init_template is not None):
            return state
        latest = self._template(image, state.center_xy, state.size_wh, state.pad_color_bgr)
        blended = blend_features(state.init_template, latest,
                                 cfg.template_update_rate).astype(np.float32)
        return dataclasses.replace(state, template=blended,
                                   template_updates=state.template_updates + 1)

    def _responses(self, state: CorrelationState, maps: np.ndarray
                   ) -> Tuple[np.ndarray, Optional[np.ndarray], Optional[np.ndarray]]:
        """The response per scale on the search maps ``(S, C, H, W)`` (one map with
        ``scale_search='template'``): ``(responses (S, R, R) float32, spectra, peaks)``.

        ``spectra``: with ``discriminative``, the windowed maps' real FFTs ``(S, C, H,
        W // 2 + 1)`` (the winning scale's updates the filter), else None; ``peaks``: with the
        blend, the template correlation's peak per scale ``(S,)`` (the template memory's test),
        else None.
        """
        cfg = self.config
        if not cfg.discriminative:
            return xcorr(state.template, maps, cfg.normalised), None, None
        maps = self._energy_normalised(maps)
        shape = maps.shape[-2:]
        # One FFT per scale: the responses and the update of the winning scale share it.
        spectra = np.fft.rfft2(maps * self._filter_window(shape))
        regularisation = cfg.dcf_lambda * float(state.filter_den.mean())
        if cfg.dcf_blend == 1.0:
            return np.stack([spectrum_response(state.filter_num, state.filter_den, spectrum,
                                               shape, regularisation)
                             for spectrum in spectra]), spectra, None
        # The template correlation's centres: output j is the template centred on map cell
        # j + (k - 1) / 2.
        correlation = xcorr(state.template, maps, cfg.normalised)
        offset = (state.template.shape[-1] - 1) / 2
        first, sub_cell = int(np.floor(offset)), offset - np.floor(offset)
        cells = correlation.shape[-1]
        filtered = np.stack([spectrum_response(
            state.filter_num, state.filter_den, spectrum, shape, regularisation,
            sub_cell)[first:first + cells, first:first + cells] for spectrum in spectra])
        # one search map: its filter response is every template scale's
        filtered = np.broadcast_to(filtered, correlation.shape)
        responses = ((1 - cfg.dcf_blend) * correlation
                     + cfg.dcf_blend * filtered).astype(np.float32)
        return responses, spectra, correlation.reshape(len(correlation), -1).max(axis=1)

    def step(self, state: CorrelationState, image_bgr: np.ndarray
             ) -> Tuple[CorrelationState, TrackResult]:
        """Track ``state``'s target into ``image_bgr``; the new state and the frame's result."""
        cfg = self.config
        image = check_image_bgr(image_bgr)
        scales = cfg.scales
        s_x = self._context_size(state.size_wh) * cfg.instance_size / cfg.exemplar_size
        # Crop side per scale: one crop per scale, or with the scales in the template one crop.
        in_search = cfg.scale_search != 'template'  # a search map per scale
        crop_scales = scales if in_search else np.ones(1)
        crops = np.concatenate([
            to_network_input(crop_patch_bgr(image, state.center_xy, cfg.instance_size,
                                            max(1, round(s_x * k)), state.pad_color_bgr))
            for k in (scales if cfg.scale_search == 'search' else [1.0])])
        maps = self._feature_map(crops)
        if cfg.scale_search == 'features':
            maps = self._zoomed(maps[0])
        responses, spectra, correlation_peaks = self._responses(state, maps)
        side = responses.shape[-1] * cfg.response_up
        up = np.stack([cv2.resize(r, (side, side), interpolation=cv2.INTER_CUBIC)
                       for r in responses])
        peaks = up.reshape(len(scales), -1).max(axis=1)
        penalties = np.where(np.arange(len(scales)) == len(scales) // 2, 1.0, cfg.scale_penalty)
        best = int(np.argmax(peaks * penalties))
        response = up[best] - up[best].min()
        response /= max(float(response.sum()), 1e-12)
        response = ((1 - cfg.window_influence) * response
                    + cfg.window_influence * self._hanning(side))
        row, col = np.unravel_index(int(np.argmax(response)), response.shape)
        centre = (side - 1) / 2
        move_crop_px = (np.array([col, row], np.float64) - centre) / cfg.response_up * cfg.stride
        move_px = move_crop_px * (s_x * crop_scales[best if in_search else 0]
                                  / cfg.instance_size)
        factor = 1.0 + cfg.scale_lr * (scales[best] - 1.0)
        size = np.clip(state.size_wh * factor, cfg.min_scale * state.init_size_wh,
                       cfg.max_scale * state.init_size_wh)
        center = state.center_xy + move_px
        height, width = image.shape[:2]
        center = np.clip(center, [0, 0], [width - 1, height - 1])
        energy = 1.0 if (cfg.normalised or cfg.discriminative) else max(
            float((state.template[best if len(state.template) > 1 else 0] ** 2).sum()), 1e-12)
        new = dataclasses.replace(state, center_xy=center, size_wh=size,
                                  frame_index=state.frame_index + 1,
                                  score=float(peaks[best]) / energy)
        if cfg.discriminative:
            # The winning crop, its label on the new position (cells of that crop's map).
            shift = (np.array([row, col], np.float64) - centre) / cfg.response_up
            # the crop of scale k shows the tracked size as size / k would show in one of s_x
            winner, shown = (best, scales[best]) if in_search else (0, 1.0)
            num, den = spectrum_terms(spectra[winner], self._label(
                maps.shape[-2:], state.size_wh / shown, s_x, shift))
            rate = cfg.dcf_rate
            new.filter_num = (1 - rate) * state.filter_num + rate * num
            new.filter_den = (1 - rate) * state.filter_den + rate * den
        result = TrackResult(new.box_xywh, new.score, TrackStatus.TRACKING, new.frame_index)
        # The template memory's test is the template correlation's cosine, also when blended.
        update_score = result.score if correlation_peaks is None else float(
            correlation_peaks[best])
        return self._updated_template(new, image, update_score), result

    # -- stateful convenience: SiamSATracker's, which only needs start / step / state -----
    init = SiamSATracker.init
    update = SiamSATracker.update
    reset = SiamSATracker.reset
