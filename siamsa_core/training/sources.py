"""Training data sources: every one becomes a list of :class:`Track` values.

A track is the life of one target: frames (image path + box ``x, y, w, h`` px in that image)
with their index in the stored sequence (frame distances are counted in stored frames).
``video_key`` identifies the video / image a track comes from, so negative pairs can be drawn
from *different* videos.

Readers:
- :func:`uamt_tracks` — the UAMT layout (``data_seq/`` + ``anno/``), e.g. ``datasets/train`` and
  ``datasets/train_extra``; optionally shrinking tracks played backwards as approach tracks.
  Frames may be symlinks (the teacher's pseudo tracks, :mod:`siamsa_core.training.teacher`,
  link the original frames); a video named ``<video>__<piece>`` was made from ``<video>`` and
  shares its ``video_key``, so a negative pair never takes it for another video.
- :func:`image_tracks` — still images with ``boxes.json`` (``{image: [[x, y, w, h, class]...]}``):
  one single-frame track per box, template and search from the same image (COCO-style).
- :func:`got10k_tracks` — GOT-10k's raw layout (``<split>/list.txt``, ``<split>/<seq>/
  00000001.jpg ...``, ``groundtruth.txt``, ``absence.label``, ``cover.label``).
- :func:`patch_tracks` — self-supervised pairs: seeded random boxes (any aspect from 1:3 to 3:1,
  2 to 25 % of the frame area) on the frames of a UAMT-layout dataset, one single-frame track
  each; the augmentation's shift, scale and aspect jitter make the search crop. Generic "find
  this patch again" pairs with no shape prior.
- :func:`crop511_tracks` — pysot's pre-cropped layout: ``<root>/<video>/<frame:06d>.<track:02d>
  .x.jpg`` 511x511 crops centred on the target and a JSON index ``{video: {track: {frame:
  [x1, y1, x2, y2]}}}`` of boxes in the *original* frame; the box in the crop is recovered as
  pysot does (target centred, scaled by ``127 / s_z``).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from siamsa_core import geometry
from siamsa_core.datasets import UAMTDataset
from siamsa_core.errors import DatasetError
from siamsa_core.training.config import UAMT_LAYOUT_KINDS, SourceConfig

CROP511_SIZE = 511
MIN_BOX_PX = 4.0


@dataclass(frozen=True)
class Track:
    """One target's frames.

    Attributes:
        name: ``source/video/track`` (unique).
        video_key: the video or image it comes from (negative pairs use another key).
        frame_indices: stored-frame index of each entry (increasing; reversed tracks count
            their playback order).
        image_paths: image file of each entry.
        boxes_xywh: ``(n, 4)`` float64 box of each entry, px in its image.
        frame_range: largest ``|search index - template index|`` of a positive pair.
        forward_only: search frames only *after* the template (approach tracks: the target grows).
    """

    name: str
    video_key: str
    frame_indices: Tuple[int, ...]
    image_paths: Tuple[str, ...]
    boxes_xywh: np.ndarray
    frame_range: int
    forward_only: bool = False

    def __len__(self) -> int:
        return len(self.frame_indices)


def valid_box(box: Sequence[float]) -> bool:
    """True for a finite box whose sides are at least :data:`MIN_BOX_PX`."""
    return bool(np.all(np.isfinite(box)) and box[2] >= MIN_BOX_PX and box[3] >= MIN_BOX_PX)


def _track(name, key, indices, paths, boxes, frame_range, forward_only=False):
    keep = [i for i, b in enumerate(boxes) if valid_box(b)]
    if not keep:
        return None
    return Track(name, key, tuple(int(indices[i]) for i in keep),
                 tuple(paths[i] for i in keep), np.asarray([boxes[i] for i in keep], np.float64),
                 frame_range, forward_only)


def _reversed_if_shrinking(track: Track, source: SourceConfig,
                           area: Optional[np.ndarray] = None) -> List[Track]:
    """``[track played backwards]`` if ``source.reverse_shrinking`` and its area shrinks.

    ``area`` is the target area per entry in the original frames (default: from the boxes; a
    crop511 track's boxes are normalised to one scale, so its caller passes the originals).
    """
    if not source.reverse_shrinking or len(track) < 2:
        return []
    if area is None:
        area = track.boxes_xywh[:, 2] * track.boxes_xywh[:, 3]
    if area[-1] / area[0] >= source.shrink_ratio:
        return []
    # Played backwards, a shrinking target grows as in a UAM approach; search frames only after
    # the template keep the growth direction of the pair.
    last = track.frame_indices[-1]
    return [Track(f'{track.name}/reversed', track.video_key,
                  tuple(last - i for i in reversed(track.frame_indices)),
                  tuple(reversed(track.image_paths)), track.boxes_xywh[::-1].copy(),
                  track.frame_range, forward_only=True)]


def _uamt_videos(source: SourceConfig, exclude: Sequence[str]):
    """``(dataset name, video name, video)`` of a UAMT-layout source, minus ``exclude`` and the
    source's ``exclude_videos``."""
    dataset = UAMTDataset(source.root, list(source.videos) or None)
    for name in dataset.video_names:
        if name not in exclude and name not in source.exclude_videos:
            yield dataset.name, name, dataset.video(name)


# ``<video>__<piece>``: a video made from another (the teacher's ``<video>__t<NNN>``).
DERIVED_VIDEO_SEPARATOR = '__'


def source_video(name: str) -> str:
    """The video a ``<video>__<piece>`` video was made from (any other name: itself)."""
    return name.split(DERIVED_VIDEO_SEPARATOR, 1)[0] or name


def uamt_tracks(source: SourceConfig, exclude: Sequence[str] = ()) -> List[Track]:
    """Tracks of a UAMT-layout dataset (one per video), minus the ``exclude`` videos."""
    tracks = []
    for prefix, name, video in _uamt_videos(source, exclude):
        indices = list(range(len(video)))
        track = _track(f'{prefix}/{name}', f'{prefix}/{source_video(name)}', indices,
                       video.frame_paths,
                       list(video.gt_xywh), source.frame_range)
        if track is None:
            continue
        tracks.append(track)
        tracks.extend(_reversed_if_shrinking(track, source))
    return tracks


def _json_index(root: str, name: str, what: str):
    """The JSON index ``root/name`` of a source; a clear error when it is missing."""
    path = os.path.join(root, name)
    if not os.path.isfile(path):
        raise DatasetError(f'{root}: no {what}')
    with open(path, encoding='utf-8') as handle:
        return json.load(handle)


def image_tracks(source: SourceConfig) -> List[Track]:
    """One single-frame track per box of a still-image collection (``boxes.json``)."""
    index = _json_index(source.root, 'boxes.json', 'boxes.json')
    prefix = os.path.basename(os.path.normpath(source.root))
    tracks = []
    for image in sorted(index):
        for number, entry in enumerate(index[image]):
            box = [float(v) for v in entry[:4]]
            track = _track(f'{prefix}/{image}/{number}', f'{prefix}/{image}', [0],
                           [os.path.join(source.root, image)], [box], 0)
            if track is not None:
                tracks.append(track)
    return tracks


def crop511_box_xywh(box_xyxy: Sequence[float],
                     context_amount: float = geometry.CONTEXT_AMOUNT,
                     exemplar_size: int = geometry.EXEMPLAR_SIZE) -> List[float]:
    """The target box inside a 511 crop made by pysot's ``par_crop.py`` (pysot ``_get_bbox``).

    The crop is centred on the target and scaled so that the template context ``s_z`` becomes
    ``exemplar_size`` px.
    """
    x1, y1, x2, y2 = (float(v) for v in box_xyxy)
    w, h = x2 - x1, y2 - y1
    scale = exemplar_size / float(geometry.context_size(w, h, context_amount))
    w, h = w * scale, h * scale
    centre = (CROP511_SIZE - 1) / 2
    return [centre - (w - 1) / 2, centre - (h - 1) / 2, w, h]


def crop511_tracks(source: SourceConfig) -> List[Track]:
    """Tracks of a pysot crop511 dataset (VID, YTBB, COCO, GOT-10k, DET as pysot prepares them).

    A track whose frames are ``{'000000': box}`` only (COCO, DET) is a still image.
    """
    index = _json_index(source.root, source.anno_file, f'index {source.anno_file}')
    prefix = os.path.basename(os.path.normpath(source.root))
    tracks = []
    for video in sorted(index):
        if video in source.exclude_videos:
            continue
        for track_id in sorted(index[video]):
            frames = index[video][track_id]
            names = sorted(f for f in frames if f.isdigit())
            boxes, paths, indices, areas = [], [], [], []
            for frame in names:
                box = frames[frame]
                if len(box) != 4:
                    continue
                if box[2] <= box[0] or box[3] <= box[1]:
                    continue
                boxes.append(crop511_box_xywh(box))
                areas.append((box[2] - box[0]) * (box[3] - box[1]))
                paths.append(os.path.join(source.root, video,
                                          f'{frame}.{int(track_id):02d}.x.jpg'))
                indices.append(int(frame))
            track = _track(f'{prefix}/{video}/{track_id}', f'{prefix}/{video}', indices, paths,
                           boxes, source.frame_range)
            if track is not None:
                tracks.append(track)
                kept = [areas[i] for i, b in enumerate(boxes) if valid_box(b)]
                tracks.extend(_reversed_if_shrinking(track, source, np.asarray(kept)))
    return tracks


def _read_labels(path: str, count: int) -> Optional[np.ndarray]:
    if not os.path.isfile(path):
        return None
    values = np.loadtxt(path, dtype=np.int64, ndmin=1)
    if len(values) != count:
        raise DatasetError(f'{path}: {len(values)} labels for {count} boxes')
    return values


def got10k_tracks(source: SourceConfig) -> List[Track]:
    """Tracks of GOT-10k as downloaded: one per sequence of ``root/list.txt``.

    Frames the dataset marks absent (``absence.label`` 1) or fully covered (``cover.label`` 0)
    are left out; so are the ``videos`` not asked for and the ``exclude_videos``.
    """
    list_path = os.path.join(source.root, 'list.txt')
    if not os.path.isfile(list_path):
        raise DatasetError(f'{source.root}: no list.txt (pass the GOT-10k train or val folder)')
    with open(list_path, encoding='utf-8') as handle:
        names = [line.strip() for line in handle if line.strip()]
    if source.videos:
        names = [n for n in names if n in source.videos]
    prefix = os.path.basename(os.path.normpath(source.root))
    tracks = []
    for name in names:
        if name in source.exclude_videos:
            continue
        folder = os.path.join(source.root, name)
        gt_path = os.path.join(folder, 'groundtruth.txt')
        if not os.path.isfile(gt_path):
            raise DatasetError(f'{folder}: no groundtruth.txt')
        boxes = np.loadtxt(gt_path, delimiter=',', dtype=np.float64, ndmin=2)
        if boxes.shape[1] != 4:
            raise DatasetError(f'{gt_path}: expected x,y,w,h lines')
        absent = _read_labels(os.path.join(folder, 'absence.label'), len(boxes))
        cover = _read_labels(os.path.join(folder, 'cover.label'), len(boxes))
        visible = np.ones(len(boxes), bool)
        if absent is not None:
            visible &= absent == 0
        if cover is not None:
            visible &= cover > 0
        keep = np.flatnonzero(visible)
        paths = [os.path.join(folder, f'{i + 1:08d}.jpg') for i in keep]
        track = _track(f'{prefix}/{name}', f'{prefix}/{name}', list(keep), paths,
                       [boxes[i] for i in keep], source.frame_range)
        if track is not None:
            tracks.append(track)
            tracks.extend(_reversed_if_shrinking(track, source))
    return tracks


PATCH_ASPECT_RANGE = (1 / 3, 3.0)
PATCH_AREA_RANGE = (0.02, 0.25)


def _patch_frames(source: SourceConfig, exclude: Sequence[str]):
    """``(track name prefix, video key, frame paths)`` of the frames a patch source draws on.

    A UAMT-layout root gives every ``patch_frame_step``-th frame of each video (minus
    ``exclude``); a still-image root (one with a ``boxes.json``) gives every
    ``patch_frame_step``-th image, each its own "video" (its boxes are not read).
    """
    if os.path.isfile(os.path.join(source.root, 'boxes.json')):
        index = _json_index(source.root, 'boxes.json', 'boxes.json')
        prefix = os.path.basename(os.path.normpath(source.root))
        for image in sorted(index)[::source.patch_frame_step]:
            yield f'{prefix}/{image}', f'{prefix}/{image}', [os.path.join(source.root, image)]
        return
    for prefix, name, video in _uamt_videos(source, exclude):
        yield f'{prefix}/{name}', f'{prefix}/{name}', video.frame_paths[::source.patch_frame_step]


def patch_tracks(source: SourceConfig, exclude: Sequence[str] = ()) -> List[Track]:
    """Random-box single-frame tracks on the frames of a UAMT-layout dataset or on the images
    of a still-image collection (seeded by the frame path, so the boxes do not change between
    runs; each image's own size bounds its boxes)."""
    import zlib

    import cv2

    tracks = []
    for name, key, paths in _patch_frames(source, exclude):
        for index, path in enumerate(paths):
            if index == 0:  # a video's frames share one size; an image is a group of its own
                first = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
                if first is None:
                    raise DatasetError(f'{path}: not a readable image')
                height, width = first.shape
            rng = np.random.default_rng(zlib.crc32(os.path.relpath(path, source.root).encode()))
            for number in range(source.patches_per_frame):
                area = rng.uniform(*PATCH_AREA_RANGE) * width * height
                aspect = math.exp(rng.uniform(*np.log(PATCH_ASPECT_RANGE)))
                w = min(math.sqrt(area * aspect), 0.9 * width)
                h = min(math.sqrt(area / aspect), 0.9 * height)
                box = [rng.uniform(0, width - w), rng.uniform(0, height - h), w, h]
                track = _track(f'{name}/{index}/patch{number}', key, [0], [path], [box], 0)
                if track is not None:
                    tracks.append(track)
    return tracks


# One reader per source kind (SOURCE_KINDS): a new kind is a function here and its name there.
# Readers of UAMT-layout roots (UAMT_LAYOUT_KINDS) also take the held-back videos to leave out.
SOURCE_READERS: Dict[str, Callable[..., List[Track]]] = {
    'uamt': uamt_tracks, 'images': image_tracks, 'crop511': crop511_tracks,
    'got10k': got10k_tracks, 'patches': patch_tracks,
}


def load_tracks(source: SourceConfig, exclude: Sequence[str] = ()) -> List[Track]:
    """Read one source; ``exclude`` names held-back videos (uamt and patches)."""
    reader = SOURCE_READERS[source.kind]
    tracks = (reader(source, exclude) if source.kind in UAMT_LAYOUT_KINDS
              else reader(source))
    if not tracks:
        raise DatasetError(f'source {source.kind} {source.root} has no usable track')
    return tracks
