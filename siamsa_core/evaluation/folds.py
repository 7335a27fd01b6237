"""Leave-sequences-out folds over labelled tracks, grouped by source, and init perturbations.

The cross-validation protocol (``siamsa cv``, docs/evaluation.md) scores a tracker on ``k``
folds of tracks; every choice is made on the mean over the folds. Two things keep it honest:

* **Groups.** Tracks that share a source (pieces of one recording, such as UAV123's
  ``group1_1`` .. ``group1_4``, or one benchmark family shot on the same day, such as UAV123's
  ``wakeboard3`` .. ``wakeboard7``) sit in the same fold, so a model that trained on one never
  meets its sibling as unseen data. :func:`source_group` derives the group from the name;
  :data:`SAME_SOURCE` adds the pairs a name cannot tell.
* **Perturbed inits.** A tracker is started from several init boxes around the released
  protocol's box (:data:`INIT_PERTURBATIONS`: sub-pixel, +-3 % shifts, +-5 % scales; integer-
  only peers get the box rounded half up or floored), and the mean over them is the figure that
  decides, so no result rests on one knife-edge init (a peer's UAV123 wakeboard3 moves from 0.64
  to 0.14 AUC when its init box is rounded the other way).

Pure Python and numpy: no tracker, no frames.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from siamsa_core.errors import ConfigError, DatasetError

# Collections of ../shared/datasets that hold labelled tracks, in the order they are listed.
TRACK_COLLECTIONS = ('train', 'train_extra', 'val')

# Names whose source a suffix rule cannot tell: ``{name: group}`` (none known today; a
# near-duplicate found later goes here, with the reason in a comment).
SAME_SOURCE: Dict[str, str] = {}

# UAV123 names a recording by a family word and a number (``wakeboard3``), and splits long
# recordings into pieces (``group1_2``); the family's recordings were shot at one place and
# time, often of the same people, so the whole family is one group. OTB's piece suffix is
# ``-N`` (``Skating2-1``).
_UAV123 = re.compile(r'^(UAV123(?:_10fps)?_)([a-z]+)\d*(?:_\d+)?$')
_PIECE = re.compile(r'^(.*?)(?:[-_]\d+)$')
# DAVIS names a clip ``subject-detail`` (``drift-chicane``, ``drift-straight``: one car, one
# track day): clips of one subject are one group.
_DAVIS = re.compile(r'^(DAVIS\d*[a-z]*_[a-z]+)-[a-z-]+$')


def source_group(name: str) -> str:
    """The source group of a track name (module docstring).

    ``UAV123_10fps_group1_3`` -> ``UAV123_10fps_group``; ``OTB_Skating2-1`` -> ``OTB_Skating2``;
    any other name is its own group.
    """
    if name in SAME_SOURCE:
        return SAME_SOURCE[name]
    match = _UAV123.match(name)
    if match:
        return match.group(1) + match.group(2)
    match = _PIECE.match(name)
    if match and name.startswith('OTB_'):
        return match.group(1)
    match = _DAVIS.match(name)
    if match:
        return match.group(1)
    return name


@dataclass(frozen=True)
class Track:
    """One labelled track: its collection (``train``, ``train_extra``, ``val``), its name, the
    collection's root folder and its number of frames."""

    collection: str
    name: str
    root: str
    frames: int

    @property
    def key(self) -> str:
        """``collection/name``: unique over the collections."""
        return f'{self.collection}/{self.name}'

    @property
    def group(self) -> str:
        return source_group(self.name)


def list_tracks(datasets_root: str, collections: Sequence[str] = TRACK_COLLECTIONS
                ) -> List[Track]:
    """Every labelled track of ``datasets_root/<collection>/anno/*.txt`` (frames not listed).

    Raises:
        DatasetError: a collection folder or its ``anno`` folder is missing, or empty.
    """
    from siamsa_core.datasets import read_boxes_xywh

    tracks = []
    for collection in collections:
        root = os.path.join(datasets_root, collection)
        anno = os.path.join(root, 'anno')
        if not os.path.isdir(anno):
            raise DatasetError(f'{root}: no anno/ folder (expected the UAMT layout of '
                               f'../shared/datasets/{collection})')
        names = sorted(n[:-4] for n in os.listdir(anno) if n.endswith('.txt'))
        if not names:
            raise DatasetError(f'{anno}: no annotation files')
        for name in names:
            frames = len(read_boxes_xywh(os.path.join(anno, name + '.txt')))
            tracks.append(Track(collection, name, root, frames))
    return tracks


@dataclass(frozen=True)
class Fold:
    """One fold: its index and the tracks it holds out (``keys``: ``collection/name``)."""

    index: int
    tracks: Tuple[Track, ...]

    @property
    def keys(self) -> List[str]:
        return [t.key for t in self.tracks]

    @property
    def frames(self) -> int:
        return sum(t.frames for t in self.tracks)


def make_folds(tracks: Sequence[Track], k: int = 5, seed: int = 0) -> List[Fold]:
    """Split tracks into ``k`` folds, whole source groups at a time, balanced by frames.

    Groups are visited largest first (ties broken by a seeded shuffle) and each goes to the fold
    with the fewest frames so far (greedy balancing), so the split depends on the track list,
    ``k`` and ``seed`` only.

    Raises:
        ConfigError: ``k < 2`` or fewer groups than folds, or two tracks with one key.
    """
    if k < 2:
        raise ConfigError(f'cross-validation needs k >= 2 folds, got {k}')
    keys = [t.key for t in tracks]
    if len(set(keys)) != len(keys):
        raise ConfigError('a track is listed twice')
    groups: Dict[str, List[Track]] = {}
    for track in tracks:
        groups.setdefault(track.group, []).append(track)
    if len(groups) < k:
        raise ConfigError(f'{len(groups)} source groups cannot fill {k} folds')
    names = sorted(groups)
    order = np.random.default_rng(seed).permutation(len(names))
    ranked = sorted(range(len(names)), key=lambda i: (-sum(t.frames for t in groups[names[i]]),
                                                      int(order[i])))
    members: List[List[Track]] = [[] for _ in range(k)]
    load = [0] * k
    for i in ranked:
        target = min(range(k), key=lambda f: (load[f], len(members[f]), f))
        members[target].extend(groups[names[i]])
        load[target] += sum(t.frames for t in groups[names[i]])
    return [Fold(i, tuple(sorted(m, key=lambda t: t.key))) for i, m in enumerate(members)]


def check_folds(folds: Sequence[Fold]) -> None:
    """Raise :class:`ConfigError` if a track sits in two folds or a group spans two."""
    where: Dict[str, int] = {}
    group_of: Dict[str, int] = {}
    for fold in folds:
        for track in fold.tracks:
            if track.key in where:
                raise ConfigError(f'{track.key} is in folds {where[track.key]} and {fold.index}')
            where[track.key] = fold.index
            if group_of.setdefault(track.group, fold.index) != fold.index:
                raise ConfigError(f'source group {track.group} spans folds '
                                  f'{group_of[track.group]} and {fold.index}')


@dataclass(frozen=True)
class InitPerturbation:
    """One init box of the protocol, relative to the released protocol's init box.

    Attributes:
        name: short label used in result folders and reports.
        shift_xy: centre shift as a fraction of the box's width / height.
        scale: factor on width and height, about the centre.
        offset_px: extra shift of the corner in px (sub-pixel moves).
        rounding: how an integer-only tracker (OpenCV's) gets the box: ``'round'`` (half up)
            or ``'floor'``; float trackers take the float box.
    """

    name: str
    shift_xy: Tuple[float, float] = (0.0, 0.0)
    scale: float = 1.0
    offset_px: Tuple[float, float] = (0.0, 0.0)
    rounding: str = 'round'

    def __post_init__(self) -> None:
        if self.rounding not in ('round', 'floor'):
            raise ConfigError(f'rounding must be round or floor, got {self.rounding!r}')
        if not (self.scale > 0 and math.isfinite(self.scale)):
            raise ConfigError(f'scale must be a positive number, got {self.scale}')

    def box_xywh(self, init_xywh: Sequence[float], integer: bool = False) -> List[float]:
        """The perturbed box of an init box ``x, y, w, h`` px; integers when ``integer``."""
        x, y, w, h = (float(v) for v in init_xywh)
        cx = x + w / 2 + self.shift_xy[0] * w + self.offset_px[0]
        cy = y + h / 2 + self.shift_xy[1] * h + self.offset_px[1]
        w, h = w * self.scale, h * self.scale
        box = [cx - w / 2, cy - h / 2, w, h]
        if not integer:
            return box
        if self.rounding == 'floor':
            out = [math.floor(v) for v in box]
        else:
            out = [math.floor(v + 0.5) for v in box]
        return [float(out[0]), float(out[1]), float(max(1, out[2])), float(max(1, out[3]))]


# The protocol's inits (module docstring). ``release`` is the released protocol's box itself.
INIT_PERTURBATIONS: Tuple[InitPerturbation, ...] = (
    InitPerturbation('release'),
    InitPerturbation('release_floor', rounding='floor'),
    InitPerturbation('subpx', offset_px=(0.5, -0.5), rounding='floor'),
    InitPerturbation('shift+3', shift_xy=(0.03, 0.03)),
    InitPerturbation('shift-3', shift_xy=(-0.03, -0.03), rounding='floor'),
    InitPerturbation('scale+5', scale=1.05),
    InitPerturbation('scale-5', scale=0.95, rounding='floor'),
)


def perturbations_by_name(names: Optional[Sequence[str]] = None) -> List[InitPerturbation]:
    """The named perturbations of :data:`INIT_PERTURBATIONS` (all when ``names`` is None)."""
    table = {p.name: p for p in INIT_PERTURBATIONS}
    if names is None:
        return list(INIT_PERTURBATIONS)
    unknown = [n for n in names if n not in table]
    if unknown:
        raise ConfigError(f'unknown init perturbations {unknown}; known: {sorted(table)}')
    return [table[n] for n in names]


def fold_summary(per_track: Mapping[str, float], folds: Sequence[Fold]) -> Dict[str, object]:
    """Mean of a per-track figure (``{key: value}``) over each fold and over the folds.

    Tracks missing from ``per_track`` are left out of their fold (a fold with none is None).
    Returns ``folds`` (one mean or None each), ``mean`` (mean over the folds that have one),
    ``std`` (population std over them) and ``tracks`` (how many counted).
    """
    means: List[Optional[float]] = []
    for fold in folds:
        values = [per_track[k] for k in fold.keys if k in per_track]
        means.append(float(np.mean(values)) if values else None)
    present = [m for m in means if m is not None]
    return {'folds': means,
            'mean': float(np.mean(present)) if present else None,
            'std': float(np.std(present)) if present else None,
            'tracks': sum(1 for f in folds for k in f.keys if k in per_track)}
