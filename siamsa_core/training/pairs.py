"""Siamese pair sampling and crop augmentation (spec section 8, pysot's recipe).

:class:`PairSampler` maps ``(epoch, index)`` to a pair deterministically (a numpy generator seeded
with ``(seed, epoch, index)``), so every process of a distributed run and every resumed run sees
the same pairs. :class:`PairDataset` crops and augments them on the fly from the stored frames
(no pre-cropping needed; crop511 sources are read as stored).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np
import torch

from siamsa_core import geometry
from siamsa_core.datasets import read_image_bgr
from siamsa_core.errors import ConfigError
from siamsa_core.training.config import AugmentConfig
from siamsa_core.training.sources import Track
from siamsa_core.tracking.crop import dim_outside_box

MIN_PASTE_PX = 4
TEMPLATE_SIZE = geometry.EXEMPLAR_SIZE
SEARCH_SIZE = geometry.INSTANCE_SIZE
CONTEXT_AMOUNT = geometry.CONTEXT_AMOUNT
# pysot's colour PCA (ImageNet RGB eigenvectors scaled by their eigenvalues), used reversed as BGR.
_RGB_VAR = np.array([[-0.55919361, 0.98062831, -0.41940627],
                     [1.72091413, 0.19879334, -1.82968581],
                     [4.64467907, 4.73710203, 4.88324118]], dtype=np.float32)


@dataclass(frozen=True)
class PairSpec:
    """One sampled pair: track and entry of the template and of the search frame."""

    template_track: int
    template_entry: int
    search_track: int
    search_entry: int
    negative: bool


class PairSampler:
    """Draws template/search pairs from tracks of several sources.

    Args:
        sources: one list of tracks per source.
        weights: relative share of each source.
        negative: probability of a negative pair (search frame from a different video).
        seed: base seed.
    """

    def __init__(self, sources: Sequence[Sequence[Track]], weights: Sequence[float],
                 negative: float = 0.05, seed: int = 0) -> None:
        if not sources or len(sources) != len(weights) or any(not s for s in sources):
            raise ConfigError('PairSampler needs one non-empty track list per weight')
        self.tracks: List[Track] = [t for s in sources for t in s]
        starts = np.cumsum([0] + [len(s) for s in sources])
        self._ranges = [(int(starts[i]), int(starts[i + 1])) for i in range(len(sources))]
        w = np.asarray(weights, np.float64)
        self._probs = w / w.sum()
        self.negative = float(negative)
        self.seed = int(seed)
        keys = sorted({t.video_key for t in self.tracks})
        self._key_of = np.array([keys.index(t.video_key) for t in self.tracks])
        if self.negative > 0 and len(keys) < 2:
            raise ConfigError('negative pairs need tracks from at least two videos')

    def rng(self, epoch: int, index: int) -> np.random.Generator:
        """The generator of pair ``index`` of ``epoch`` (also drives its augmentation)."""
        return np.random.default_rng([self.seed, int(epoch), int(index)])

    def sample(self, epoch: int, index: int,
               rng: Optional[np.random.Generator] = None) -> PairSpec:
        """Pair ``index`` of ``epoch``."""
        rng = rng if rng is not None else self.rng(epoch, index)
        source = int(rng.choice(len(self._ranges), p=self._probs))
        lo, hi = self._ranges[source]
        t_track = int(rng.integers(lo, hi))
        track = self.tracks[t_track]
        t_entry = int(rng.integers(len(track)))
        if rng.random() < self.negative:
            return PairSpec(t_track, t_entry, *self.other_video_entry(t_track, rng), True)
        return PairSpec(t_track, t_entry, t_track, self._search_entry(track, t_entry, rng),
                        False)

    def other_video_entry(self, track: int, rng: np.random.Generator) -> Tuple[int, int]:
        """A ``(track, entry)`` from another video than track ``track``'s."""
        others = np.flatnonzero(self._key_of != self._key_of[track])
        other = int(rng.choice(others))
        return other, int(rng.integers(len(self.tracks[other])))

    @staticmethod
    def _search_entry(track: Track, t_entry: int, rng: np.random.Generator) -> int:
        frames = np.asarray(track.frame_indices)
        centre = frames[t_entry]
        low = centre if track.forward_only else centre - track.frame_range
        allowed = np.flatnonzero((frames >= low) & (frames <= centre + track.frame_range))
        return int(rng.choice(allowed))


def context_size(w: float, h: float, context_amount: float = CONTEXT_AMOUNT) -> float:
    """Template context side (:func:`siamsa_core.geometry.context_size`) as a float, px."""
    return float(geometry.context_size(w, h, context_amount))


def crop_around(image_bgr: np.ndarray, box_xywh: Sequence[float], out_size: int,
                crop_side: float, shift_px: Tuple[float, float], pad_color: Sequence[float],
                stretch: float = 1.0) -> Tuple[np.ndarray, np.ndarray]:
    """Crop a ``crop_side`` square around the target (moved by ``shift_px``), resized.

    The pixel mapping equals ``cv2.resize`` of the window (half-pixel centres), pixels beyond
    the image take ``pad_color``.

    Args:
        image_bgr: ``(H, W, 3)`` uint8.
        box_xywh: target box, image px (``cx = x + (w - 1) / 2`` as the tracker uses).
        out_size: side of the output crop, px.
        crop_side: side of the window in image px.
        shift_px: ``(sx, sy)`` displacement of the target from the crop centre, output px.
        pad_color: BGR fill colour.
        stretch: aspect change: x is scaled by ``sqrt(stretch)`` and y by its inverse (1: none).

    Returns:
        ``(out_size, out_size, 3)`` uint8 crop and the target ``(cx, cy, w, h)`` relative to
        the crop centre, output px (the tracker's search-crop frame).
    """
    x, y, w, h = (float(v) for v in box_xywh)
    cx, cy = x + (w - 1) / 2, y + (h - 1) / 2
    scale = out_size / crop_side
    scale_x, scale_y = scale * np.sqrt(stretch), scale / np.sqrt(stretch)
    centre_out = (out_size - 1) / 2
    # Output pixel of image pixel u: scale * (u - cx) + centre_out + shift.
    matrix = np.array([[scale_x, 0, centre_out + shift_px[0] - scale_x * cx],
                       [0, scale_y, centre_out + shift_px[1] - scale_y * cy]], np.float64)
    crop = cv2.warpAffine(image_bgr, matrix, (out_size, out_size), flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_CONSTANT,
                          borderValue=tuple(float(c) for c in pad_color))
    target = np.array([shift_px[0], shift_px[1], w * scale_x, h * scale_y], np.float64)
    return crop, target


def previous_anchor_wh(box_wh: Sequence[float], stretch: float = 1.0) -> np.ndarray:
    """The tracker's previous-box anchor ``(w, h)`` in search-crop px for a target of size
    ``box_wh`` (image px) seen with the aspect change ``stretch``.

    The tracker cuts its search crop around the previous box, so that box always appears at
    ``size * 127 / context_size(size)`` px: its context square is the template side. The
    anchor is the target before the search crop's scale and aspect jitter, so ``loc`` learns
    to undo exactly that jitter (``ModelConfig.box_anchor='previous'``).
    """
    w = float(box_wh[0]) * np.sqrt(stretch)
    h = float(box_wh[1]) / np.sqrt(stretch)
    return np.array([w, h]) * TEMPLATE_SIZE / context_size(w, h)


def _augment_colour(crop: np.ndarray, rng: np.random.Generator, cfg_color: float,
                    blur: float, gray: float) -> np.ndarray:
    out = crop
    if cfg_color > rng.random():
        offset = (_RGB_VAR @ rng.standard_normal(3).astype(np.float32))[::-1]
        out = np.clip(out.astype(np.float32) - offset, 0, 255).astype(np.uint8)
    if blur > rng.random():
        sigma = float(rng.uniform(0.5, 2.5))
        out = cv2.GaussianBlur(out, (0, 0), sigma)
    if gray > rng.random():
        out = cv2.cvtColor(cv2.cvtColor(out, cv2.COLOR_BGR2GRAY), cv2.COLOR_GRAY2BGR)
    return out


def augmented_crop(image_bgr: np.ndarray, box_xywh: Sequence[float], out_size: int,
                   shift: float, scale: float, color: float, blur: float, gray: float,
                   rng: np.random.Generator, stretch: float = 1.0, aspect: float = 0.0,
                   log_scale: bool = False) -> Tuple[np.ndarray, np.ndarray]:
    """Template (``out_size`` 127) or search (287) crop with the release's jitter.

    The crop side is the context square scaled to ``out_size / 127`` and jittered by
    ``1 +- scale`` (the release: uniform in linear terms, so with ``scale`` 0.45 the target
    shrinks down to 0.55x but grows only up to 1.45x), or with ``log_scale`` by
    ``exp(U(-log(1 + scale), log(1 + scale)))``, as likely to grow as to shrink; the target
    moves up to ``shift`` output px from the centre (kept inside).
    The crop is stretched by ``stretch`` times ``exp(U(-aspect, aspect))`` (drawn only when
    ``aspect > 0``, so configs without it keep their pairs).
    """
    w, h = float(box_xywh[2]), float(box_xywh[3])
    side = context_size(w, h) * out_size / TEMPLATE_SIZE
    if log_scale and scale > 0:
        bound = float(np.log1p(scale))
        side /= float(np.exp(rng.uniform(-bound, bound)))
    else:
        side /= 1.0 + float(rng.uniform(-scale, scale))
    limit = out_size / 2 - 1
    shift_xy = tuple(float(np.clip(rng.uniform(-shift, shift), -limit, limit)) for _ in 'xy')
    if aspect > 0:
        stretch *= float(np.exp(rng.uniform(-aspect, aspect)))
    pad = image_bgr.mean(axis=(0, 1))
    crop, target = crop_around(image_bgr, box_xywh, out_size, side, shift_xy, pad, stretch)
    return _augment_colour(crop, rng, color, blur, gray), target


DISTRACTOR_SIZE_RANGE = (0.7, 1.4)


def paste_distractor(search: np.ndarray, target: np.ndarray, image_bgr: np.ndarray,
                     box_xywh: Sequence[float], rng: np.random.Generator,
                     tries: int = 10) -> np.ndarray:
    """``search`` with the object in ``box_xywh`` of ``image_bgr`` pasted in as a distractor.

    The object is resized to the target's size ``sqrt(w h)`` times ``U(0.7, 1.4)`` (log-uniform;
    its own aspect kept, at most half the crop a side) and placed at a random position where its
    rectangle does not overlap the target's (``target``: ``(cx, cy, w, h)`` relative to the
    crop centre, px). After ``tries`` positions that all overlap, or for an object under
    ``MIN_PASTE_PX``, ``search`` is returned unchanged. Returns a new ``(S, S, 3)`` uint8 array.
    """
    side = search.shape[0]
    x, y, w, h = (float(v) for v in box_xywh)
    x0, y0 = max(int(np.floor(x)), 0), max(int(np.floor(y)), 0)
    x1 = min(int(np.ceil(x + w)), image_bgr.shape[1])
    y1 = min(int(np.ceil(y + h)), image_bgr.shape[0])
    if x1 - x0 < MIN_PASTE_PX or y1 - y0 < MIN_PASTE_PX:
        return search
    low, high = np.log(DISTRACTOR_SIZE_RANGE)
    ratio = float(np.sqrt(target[2] * target[3]) / np.sqrt((x1 - x0) * (y1 - y0))
                  * np.exp(rng.uniform(low, high)))
    ratio = min(ratio, side / 2 / (x1 - x0), side / 2 / (y1 - y0))
    paste_w, paste_h = int(round((x1 - x0) * ratio)), int(round((y1 - y0) * ratio))
    if paste_w < MIN_PASTE_PX or paste_h < MIN_PASTE_PX:
        return search
    centre = (side - 1) / 2
    t_x0, t_y0 = centre + target[0] - target[2] / 2, centre + target[1] - target[3] / 2
    t_x1, t_y1 = t_x0 + target[2], t_y0 + target[3]
    for _ in range(tries):
        px, py = int(rng.integers(0, side - paste_w + 1)), int(rng.integers(0, side - paste_h + 1))
        if px >= t_x1 or px + paste_w <= t_x0 or py >= t_y1 or py + paste_h <= t_y0:
            out = search.copy()
            out[py:py + paste_h, px:px + paste_w] = cv2.resize(
                image_bgr[y0:y1, x0:x1], (paste_w, paste_h), interpolation=cv2.INTER_LINEAR)
            return out
    return search


class PairDataset(torch.utils.data.Dataset):
    """``pairs_per_epoch`` augmented pairs of one epoch; call :meth:`set_epoch` between epochs.

    Items are dicts: ``template (3, 127, 127)`` and ``search (3, 287, 287)`` float32 BGR 0..255,
    ``target (4,)`` float32 ``(cx, cy, w, h)`` relative to the search-crop centre, px, and
    ``negative`` (bool; its target is that of the other video's object and carries no label)
    and ``anchor_wh (2,)`` float32, the previous-box anchor of :func:`previous_anchor_wh`.
    A mirrored pair (``augment.flip``) has both crops flipped and ``cx`` negated. With
    ``template_context_dim`` (the model's :attr:`siamsa_core.config.ModelConfig.
    template_context_dim`) the template's pixels outside its target box are dimmed as the
    tracker dims them. With ``pool`` > 0 (``TrainConfig.pair_pool``) an index is a pool index:
    pair ``i`` is epoch 0's pair ``i`` whatever the epoch (the pool's sampler orders them), and
    items also carry ``pair_index`` (int64).
    """

    def __init__(self, sampler: PairSampler, augment: AugmentConfig,
                 pairs_per_epoch: int, template_context_dim: float = 0.0,
                 pool: int = 0) -> None:
        self.sampler = sampler
        self.augment = augment
        self.pairs_per_epoch = int(pairs_per_epoch)
        self.template_context_dim = float(template_context_dim)
        self.pool = int(pool)
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        """Select the epoch whose pairs ``__getitem__`` returns."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return self.pairs_per_epoch

    def __getitem__(self, index: int) -> Dict[str, torch.Tensor]:
        epoch = 0 if self.pool else self.epoch
        rng = self.sampler.rng(epoch, index)
        spec = self.sampler.sample(epoch, index, rng)
        aug = self.augment
        t_track = self.sampler.tracks[spec.template_track]
        s_track = self.sampler.tracks[spec.search_track]
        t_image = read_image_bgr(t_track.image_paths[spec.template_entry])
        s_image = read_image_bgr(s_track.image_paths[spec.search_entry])
        stretch = (float(np.exp(rng.uniform(-aug.pair_aspect, aug.pair_aspect)))
                   if aug.pair_aspect > 0 else 1.0)
        template, t_target = augmented_crop(t_image, t_track.boxes_xywh[spec.template_entry],
                                            TEMPLATE_SIZE, aug.template_shift,
                                            aug.template_scale, aug.template_color,
                                            aug.template_blur, aug.gray, rng, stretch)
        if self.template_context_dim > 0:
            template = dim_outside_box(template, t_target, self.template_context_dim)
        s_box = s_track.boxes_xywh[spec.search_entry]
        anchor_wh = previous_anchor_wh(s_box[2:], stretch)
        search, target = augmented_crop(s_image, s_box,
                                        SEARCH_SIZE, aug.search_shift, aug.search_scale,
                                        aug.search_color, aug.search_blur, aug.gray, rng,
                                        stretch, aug.search_aspect, aug.search_log_scale)
        # Drawn last and only when enabled, so the pairs of flip-free configs stay the same.
        if aug.flip > 0 and aug.flip > rng.random():
            template, search = template[:, ::-1], search[:, ::-1]
            target = target * np.array([-1.0, 1.0, 1.0, 1.0])
        if aug.distractor > 0 and not spec.negative and aug.distractor > rng.random():
            d_track, d_entry = self.sampler.other_video_entry(spec.search_track, rng)
            other = self.sampler.tracks[d_track]
            search = paste_distractor(np.ascontiguousarray(search),
                                      target, read_image_bgr(other.image_paths[d_entry]),
                                      other.boxes_xywh[d_entry], rng)
        item = {'template': torch.from_numpy(template.transpose(2, 0, 1).astype(np.float32)),
                'search': torch.from_numpy(search.transpose(2, 0, 1).astype(np.float32)),
                'target': torch.from_numpy(target.astype(np.float32)),
                'negative': torch.tensor(spec.negative),
                'anchor_wh': torch.from_numpy(anchor_wh.astype(np.float32))}
        if self.pool:
            item['pair_index'] = torch.tensor(int(index))
        return item
