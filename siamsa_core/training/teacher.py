"""Teacher pseudo-tracks: NanoTrack v2's outputs on regions that nobody labelled (issue 34).

A data-preparation step, not a training component: the teacher (NanoTrack v2 through OpenCV's
``cv2.TrackerNano``, :func:`siamsa_core.evaluation.peers.peer_factory`) follows seed boxes
through the stored frames of a UAMT-layout collection, and the boxes it is sure of become
pseudo-labelled tracks in the same layout, read back by the ``uamt`` source like any other.
The teacher is never shipped; only its outputs become training labels (NanoTrack v2 is
Apache-2.0: a shipped model trained on them says so in NOTICE and its model card).

Method, per video of the collection:

1. **Seeds.** On every ``seed_frame_step``-th stored frame, ``seeds_per_frame`` random boxes
   (aspect 1:3 to 3:1, 1 to 20 % of the frame area, like
   :func:`~siamsa_core.training.sources.patch_tracks`), drawn from a generator seeded by
   ``(seed, collection/video, frame)`` so the seeds do not depend on the order of the work. A
   box is redrawn (up to ``seed_tries`` times, then the seed is dropped as *flat*) when its
   share of Canny edge pixels is below ``min_edge_density`` (flat sky, water, road: nothing to
   track) or when it overlaps the labelled box of that frame by more than ``max_label_iou``
   (the point is the *other* objects and regions; the labelled target has its track already).
   OpenCV's saliency module is contrib-only, so the edge density is the cheap objectness here.
   ``proposals='mser'`` draws the boxes among the frame's MSER regions (``cv2.MSER``, about
   50 ms per frame: blobs of stable grey level, often whole objects) that pass the same
   size, aspect, edge and label rules instead of uniformly.
2. **Forward.** The teacher starts on the seed and runs forward for up to ``max_length``
   stored frames (the seed frame included), and stops at the first frame whose
   ``getTrackingScore()`` is below ``min_score`` (or whose update fails).
3. **Backward.** From the last kept frame, a fresh teacher starts on its own forward box and
   runs back to the seed frame. The track is kept only if the backward run returns to the seed
   (IoU >= ``min_fb_iou``), and it is truncated before the first frame where the forward and
   backward boxes disagree (IoU < ``min_fb_iou``). When the round trip fails, the forward part
   is halved and tried again (``fb_retries`` times).
4. Tracks shorter than ``min_length`` frames are dropped.

Boxes are ``x, y, w, h`` px in the stored frames (OpenCV's integer rectangles); a track's
``scores`` are the teacher's score per frame, 1 on the seed frame (the box is given there).
:func:`write_pseudo_tracks` writes ``anno/<video>__t<NNN>.txt`` and ``data_seq/<video>__t<NNN>/``
of *symlinks* to the original frames (the benchmark data is never copied), plus
``tracks.json`` (every track's source, frame indices, boxes, scores) and ``teacher.json``
(settings, teacher files, counts).
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
import zlib
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Callable, Dict, Iterator, List, Optional, Sequence, Tuple

import numpy as np

from siamsa_core.errors import ConfigError

if TYPE_CHECKING:
    from siamsa_core.datasets import Video

LOG = logging.getLogger(__name__)

TEACHER = 'nano'
TEACHER_DESCRIPTION = ('NanoTrack v2 (OpenCV TrackerNano, ONNX; Apache-2.0, '
                       'HonglinChu/SiamTrackers)')
SEED_ASPECT_RANGE = (1 / 3, 3.0)
SEED_AREA_RANGE = (0.01, 0.20)
SEED_MIN_SIDE_PX = 8
# Canny thresholds on the grey frame (0-255): edges of texture and object outlines, not of
# JPEG noise on a flat region.
CANNY_LOW, CANNY_HIGH = 50, 150
TRACK_SEPARATOR = '__t'  # a DERIVED_VIDEO_SEPARATOR piece (training.sources)
OUTCOMES = ('kept', 'score', 'round_trip', 'short', 'flat')
PROPOSALS = ('random', 'mser')


@dataclass(frozen=True)
class TeacherConfig:
    """Settings of :func:`pseudo_tracks` (module docstring; frames are stored frames).

    Attributes:
        seeds_per_frame: seed boxes per seed frame (``K``).
        seed_frame_step: seed on every n-th stored frame (``S``).
        max_length: longest pseudo track in stored frames, the seed frame included (``L``).
        min_length: shortest pseudo track kept (>= 2: a template and a search frame).
        min_score: lowest teacher score (``getTrackingScore()``, 0..1) of a kept frame (the
            defaults of both thresholds are the setting chosen in docs/training.md).
        min_fb_iou: lowest IoU of the backward run with the seed, and of the backward with the
            forward box on every kept frame.
        fb_retries: how often a failed round trip is retried on the forward part's first half.
        seed: seed of the seed boxes.
        min_edge_density: lowest share of Canny edge pixels inside a seed box (0: no filter).
        max_label_iou: highest IoU of a seed box with the frame's labelled box (1: no filter).
        seed_tries: random boxes drawn per seed before it is dropped as flat.
        proposals: ``'random'`` boxes or ``'mser'`` region boxes (module docstring).
    """

    seeds_per_frame: int = 2
    seed_frame_step: int = 10
    max_length: int = 20
    min_length: int = 3
    min_score: float = 0.8
    min_fb_iou: float = 0.6
    fb_retries: int = 1
    seed: int = 0
    min_edge_density: float = 0.04
    max_label_iou: float = 0.5
    seed_tries: int = 20
    proposals: str = 'random'

    def __post_init__(self) -> None:
        if self.proposals not in PROPOSALS:
            raise ConfigError(f'proposals must be one of {PROPOSALS}, got {self.proposals!r}')
        for name in ('seeds_per_frame', 'seed_frame_step', 'seed_tries'):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f'{name} must be an integer >= 1, got {value!r}')
        if not isinstance(self.min_length, (int, np.integer)) or self.min_length < 2:
            raise ConfigError(f'min_length must be an integer >= 2, got {self.min_length!r}')
        if not isinstance(self.max_length, (int, np.integer)) or \
                self.max_length < self.min_length:
            raise ConfigError(f'max_length must be an integer >= min_length '
                              f'({self.min_length}), got {self.max_length!r}')
        if not isinstance(self.fb_retries, (int, np.integer)) or self.fb_retries < 0:
            raise ConfigError(f'fb_retries must be an integer >= 0, got {self.fb_retries!r}')
        for name in ('min_score', 'min_fb_iou', 'min_edge_density', 'max_label_iou'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value)
                    and 0.0 <= value <= 1.0):
                raise ConfigError(f'{name} must be a number in [0, 1], got {value!r}')


@dataclass(frozen=True)
class PseudoTrack:
    """One pseudo-labelled track.

    Attributes:
        collection: the source collection's folder name (``train``, ``train_extra``).
        video: the source video's name.
        frame_indices: stored-frame index (0-based, consecutive) in the source video.
        boxes_xywh: ``(n, 4)`` float64 teacher box per frame, px (the seed on the first).
        scores: ``(n,)`` float64 teacher score per frame (1 on the seed frame).
    """

    collection: str
    video: str
    frame_indices: Tuple[int, ...]
    boxes_xywh: np.ndarray
    scores: np.ndarray

    def __len__(self) -> int:
        return len(self.frame_indices)


@dataclass(frozen=True)
class Outcome:
    """What became of one seed: the whole forward run and how much of it was kept.

    Attributes:
        start: stored-frame index of the seed frame.
        seed_xywh: the seed box, px.
        forward_xywh: ``(m, 4)`` forward boxes from the seed frame on (as far as it ran).
        forward_scores: ``(m,)`` teacher scores of those frames (1 on the seed frame).
        kept: frames kept from the start (0 when rejected).
        reason: one of :data:`OUTCOMES`.
    """

    start: int
    seed_xywh: Tuple[float, float, float, float]
    forward_xywh: np.ndarray
    forward_scores: np.ndarray
    kept: int
    reason: str


@dataclass
class TeacherCounts:
    """Counts of a run: seeds per outcome (:data:`OUTCOMES`), tracks and kept frames."""

    outcomes: Dict[str, int] = field(default_factory=lambda: {o: 0 for o in OUTCOMES})
    tracks: int = 0
    frames: int = 0
    videos: int = 0

    @property
    def seeds(self) -> int:
        return sum(self.outcomes.values())

    @property
    def acceptance(self) -> float:
        """Share of the seeds that became a pseudo track (0 when there was none)."""
        return self.outcomes['kept'] / self.seeds if self.seeds else 0.0

    @property
    def mean_length(self) -> float:
        return self.frames / self.tracks if self.tracks else 0.0


def iou_xywh(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of ``(n, 4)`` boxes ``a`` and ``b`` (``x, y, w, h``), row by row; 0 where either is
    empty or not finite."""
    a = np.atleast_2d(np.asarray(a, np.float64))
    b = np.atleast_2d(np.asarray(b, np.float64))
    x1 = np.maximum(a[:, 0], b[:, 0])
    y1 = np.maximum(a[:, 1], b[:, 1])
    x2 = np.minimum(a[:, 0] + a[:, 2], b[:, 0] + b[:, 2])
    y2 = np.minimum(a[:, 1] + a[:, 3], b[:, 1] + b[:, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    union = a[:, 2] * a[:, 3] + b[:, 2] * b[:, 3] - inter
    with np.errstate(invalid='ignore', divide='ignore'):
        out = np.where(union > 0, inter / union, 0.0)
    return np.nan_to_num(out, nan=0.0)


class FrameCache:
    """Decoded frames of one video, by stored-frame index; :meth:`forget_before` drops the
    frames no later seed can use, so memory stays at about ``max_length`` frames."""

    def __init__(self, paths: Sequence[str]) -> None:
        self.paths = list(paths)
        self._frames: Dict[int, np.ndarray] = {}

    def __call__(self, index: int) -> np.ndarray:
        if index not in self._frames:
            from siamsa_core.datasets import read_image_bgr

            self._frames[index] = read_image_bgr(self.paths[index])
        return self._frames[index]

    def forget_before(self, index: int) -> None:
        for key in [k for k in self._frames if k < index]:
            del self._frames[key]


def _follow(make_teacher: Callable[[], object], frame_at: Callable[[int], np.ndarray],
            order: Sequence[int], box_xywh: Sequence[float],
            min_score: Optional[float]) -> Tuple[np.ndarray, np.ndarray]:
    """Start a teacher on ``order[0]`` at ``box_xywh`` and update it on the rest of ``order``.

    Returns ``(boxes (m, 4), scores (m,))`` from ``order[0]`` on (score 1 there). With a
    ``min_score`` the run ends before the first frame below it or whose update fails.
    """
    teacher = make_teacher()
    teacher.init(frame_at(order[0]), box_xywh)
    boxes = [tuple(float(v) for v in box_xywh)]
    scores = [1.0]
    for index in order[1:]:
        result = teacher.update(frame_at(index))
        score = result.score if result.score is not None else (1.0 if result.ok else 0.0)
        if min_score is not None and (not result.ok or score < min_score):
            break
        boxes.append(result.box_xywh)
        scores.append(float(score) if result.ok else 0.0)
    return np.asarray(boxes, np.float64).reshape(-1, 4), np.asarray(scores, np.float64)


def follow_seed(make_teacher: Callable[[], object], frame_at: Callable[[int], np.ndarray],
                start: int, frames: int, seed_xywh: Sequence[float], config: TeacherConfig,
                whole_forward: bool = False,
                forward: Optional[Tuple[np.ndarray, np.ndarray]] = None) -> Outcome:
    """Run the forward-backward procedure (module docstring) on one seed.

    Args:
        make_teacher: ``make_teacher()`` -> a tracker with ``init(image, box)`` and
            ``update(image) -> PeerResult`` (``box_xywh``, ``ok``, ``score``).
        frame_at: ``frame_at(i)`` -> stored frame ``i`` as ``(H, W, 3)`` uint8 BGR.
        start: the seed frame's index.
        frames: number of stored frames of the video.
        seed_xywh: the seed box ``x, y, w, h`` px.
        config: the thresholds.
        whole_forward: run the forward teacher over all ``max_length`` frames even past the
            first low score (the quality check scores every frame; the outcome is the same).
        forward: the whole forward run ``(boxes, scores)`` from this seed if already made
            (:func:`forward_run`; at least ``max_length`` frames or to the video's end): the
            quality check compares settings on one forward run.
    """
    last = min(frames, start + config.max_length) - 1
    order = list(range(start, last + 1))
    seed = tuple(float(v) for v in seed_xywh)
    if forward is None:
        forward, scores = _follow(make_teacher, frame_at, order, seed,
                                  None if whole_forward else config.min_score)
    else:
        forward, scores = forward[0][:len(order)], forward[1][:len(order)]
    below = np.flatnonzero(scores < config.min_score)
    end = int(below[0]) if below.size else len(scores)

    def outcome(kept, reason):
        return Outcome(start, seed, forward, scores, kept, reason)

    if end < config.min_length:
        return outcome(0, 'score')
    for _ in range(config.fb_retries + 1):
        backward, _ = _follow(make_teacher, frame_at, order[:end][::-1], forward[end - 1], None)
        agree = iou_xywh(forward[:end], backward[::-1])
        if agree[0] >= config.min_fb_iou:
            bad = np.flatnonzero(agree < config.min_fb_iou)
            kept = int(bad[0]) if bad.size else end
            if kept < config.min_length:
                return outcome(0, 'short')
            return outcome(kept, 'kept')
        end //= 2
        if end < config.min_length:
            break
    return outcome(0, 'round_trip')


def forward_run(make_teacher: Callable[[], object], frame_at: Callable[[int], np.ndarray],
                start: int, frames: int, seed_xywh: Sequence[float], length: int
                ) -> Tuple[np.ndarray, np.ndarray]:
    """The teacher's forward ``(boxes (m, 4), scores (m,))`` from a seed over ``length``
    stored frames (fewer at the video's end), not stopped by any score."""
    order = list(range(start, min(frames, start + length)))
    return _follow(make_teacher, frame_at, order, seed_xywh, None)


def _edge_integral(image_bgr: np.ndarray) -> np.ndarray:
    """Integral image ``(H + 1, W + 1)`` of the frame's Canny edge map (1 per edge pixel)."""
    import cv2

    grey = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY)
    edges = (cv2.Canny(grey, CANNY_LOW, CANNY_HIGH) > 0).astype(np.uint8)
    return cv2.integral(edges)


def edge_density(integral: np.ndarray, box_xywh: Sequence[float]) -> float:
    """Share of edge pixels inside an integer box, from :func:`_edge_integral`."""
    x, y, w, h = (int(v) for v in box_xywh)
    total = integral[y + h, x + w] - integral[y, x + w] - integral[y + h, x] + integral[y, x]
    return float(total) / float(max(1, w * h))


def _mser_boxes(image_bgr: np.ndarray) -> List[Tuple[float, float, float, float]]:
    """Distinct bounding boxes of the frame's MSER regions within the seed area range."""
    import cv2

    grey = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY)
    mser = cv2.MSER_create()
    mser.setMinArea(max(1, int(SEED_AREA_RANGE[0] * grey.size / 4)))
    mser.setMaxArea(int(SEED_AREA_RANGE[1] * grey.size))
    _, boxes = mser.detectRegions(grey)
    return sorted({tuple(float(v) for v in b) for b in np.asarray(boxes).reshape(-1, 4)})


def seed_boxes(image_bgr: np.ndarray, count: int, rng: np.random.Generator,
               config: TeacherConfig, label_xywh: Optional[Sequence[float]] = None
               ) -> Tuple[List[Tuple[float, float, float, float]], int]:
    """Up to ``count`` integer seed boxes on one frame (module docstring, step 1).

    Returns ``(boxes, flat)``: the boxes found and how many seeds found none (in
    ``config.seed_tries`` random draws, or among the frame's MSER boxes).
    """
    height, width = image_bgr.shape[:2]
    integral = _edge_integral(image_bgr) if config.min_edge_density > 0 else None
    label = None
    if label_xywh is not None and np.all(np.isfinite(label_xywh)) and \
            label_xywh[2] > 0 and label_xywh[3] > 0:
        label = np.asarray(label_xywh, np.float64)

    def sized(box):
        w, h = box[2], box[3]
        return (w >= SEED_MIN_SIDE_PX and h >= SEED_MIN_SIDE_PX
                and SEED_AREA_RANGE[0] <= w * h / (width * height) <= SEED_AREA_RANGE[1]
                and SEED_ASPECT_RANGE[0] <= w / h <= SEED_ASPECT_RANGE[1])

    def usable(box):
        if integral is not None and edge_density(integral, box) < config.min_edge_density:
            return False
        return not (label is not None and config.max_label_iou < 1.0
                    and iou_xywh(np.asarray(box), label)[0] > config.max_label_iou)

    if config.proposals == 'mser':
        candidates = [b for b in _mser_boxes(image_bgr) if sized(b) and usable(b)]
        order = rng.permutation(len(candidates))[:count]
        return [candidates[i] for i in order], count - len(order)
    boxes, flat = [], 0
    for _ in range(count):
        for _ in range(config.seed_tries):
            area = rng.uniform(*SEED_AREA_RANGE) * width * height
            aspect = math.exp(rng.uniform(*np.log(SEED_ASPECT_RANGE)))
            w = int(round(min(math.sqrt(area * aspect), 0.9 * width)))
            h = int(round(min(math.sqrt(area / aspect), 0.9 * height)))
            if w < SEED_MIN_SIDE_PX or h < SEED_MIN_SIDE_PX:
                continue
            box = (float(rng.integers(0, width - w + 1)), float(rng.integers(0, height - h + 1)),
                   float(w), float(h))
            if usable(box):
                boxes.append(box)
                break
        else:
            flat += 1
    return boxes, flat


def _rng(config: TeacherConfig, collection: str, video: str, frame: int) -> np.random.Generator:
    return np.random.default_rng([config.seed, zlib.crc32(f'{collection}/{video}'.encode()),
                                  frame])


def _seed_starts(frames: int, config: TeacherConfig) -> List[int]:
    """Seed frames: every ``seed_frame_step``-th frame that leaves room for ``min_length``."""
    return list(range(0, frames - config.min_length + 1, config.seed_frame_step))


def _dataset(root: str, videos: Optional[Sequence[str]]):
    from siamsa_core.datasets import UAMTDataset

    return UAMTDataset(root, list(videos) if videos else None)


def video_outcomes(make_teacher: Callable[[], object], collection: str, video: 'Video',
                   config: TeacherConfig) -> Iterator[Tuple[int, List[Outcome]]]:
    """``(seed frame, its seeds' outcomes)`` for each seed frame of one video
    (a :class:`~siamsa_core.datasets.Video`); a seed that found no box is ``'flat'``."""
    cache = FrameCache(video.frame_paths)
    frames = len(video.frame_paths)
    for start in _seed_starts(frames, config):
        cache.forget_before(start)
        seeds, flat = seed_boxes(cache(start), config.seeds_per_frame,
                                 _rng(config, collection, video.name, start), config,
                                 video.gt_xywh[start])
        results = [Outcome(start, (0.0, 0.0, 0.0, 0.0), np.zeros((0, 4)), np.zeros(0), 0,
                           'flat') for _ in range(flat)]
        results += [follow_seed(make_teacher, cache, start, frames, seed, config)
                    for seed in seeds]
        yield start, results


def pseudo_tracks(root: str, peers_dir: Optional[str], config: TeacherConfig = TeacherConfig(),
                  videos: Optional[Sequence[str]] = None,
                  progress: Optional[Callable[[int], None]] = None,
                  make_teacher: Optional[Callable[[], object]] = None
                  ) -> Tuple[List[PseudoTrack], TeacherCounts]:
    """Pseudo tracks of a UAMT-layout collection (module docstring).

    Args:
        root: the collection folder (``data_seq/`` + ``anno/``).
        peers_dir: the folder with NanoTrack v2's ONNX files (``../shared/peers``).
        config: the settings.
        videos: a subset of the collection's videos (default: all).
        progress: called with 1 after each seed frame (a progress bar's ``update``).
        make_teacher: a stand-in for the teacher (tests); default NanoTrack v2 from
            ``peers_dir``.

    Raises:
        ConfigError: the teacher's model files are missing, or OpenCV lacks TrackerNano.
        DatasetError: ``root`` is not in the UAMT layout.
    """
    if make_teacher is None:
        make_teacher = teacher_factory(peers_dir)
    dataset = _dataset(root, videos)
    collection = dataset.name
    tracks: List[PseudoTrack] = []
    counts = TeacherCounts()
    for name in dataset.video_names:
        counts.videos += 1
        for start, results in video_outcomes(make_teacher, collection, dataset.video(name),
                                             config):
            for result in results:
                counts.outcomes[result.reason] += 1
                if not result.kept:
                    continue
                n = result.kept
                tracks.append(PseudoTrack(collection, name, tuple(range(start, start + n)),
                                          result.forward_xywh[:n].copy(),
                                          result.forward_scores[:n].copy()))
                counts.tracks += 1
                counts.frames += n
            if progress is not None:
                progress(1)
        LOG.info('%s/%s: %d pseudo tracks so far', collection, name, counts.tracks)
    return tracks, counts


def teacher_factory(peers_dir: Optional[str]) -> Callable[[], object]:
    """``make_teacher()`` for NanoTrack v2 from ``peers_dir`` (a clear ConfigError when its
    files are missing)."""
    from siamsa_core.evaluation.peers import peer_factory

    return peer_factory(TEACHER, peers_dir)


def count_seed_frames(root: str, config: TeacherConfig,
                      videos: Optional[Sequence[str]] = None) -> int:
    """How many seed frames :func:`pseudo_tracks` visits (the progress bar's total)."""
    dataset = _dataset(root, videos)
    total = 0
    for name in dataset.video_names:
        gt, _ = dataset.annotation(name)
        total += len(_seed_starts(len(gt), config))
    return total


def pseudo_video_name(video: str, number: int) -> str:
    """``<video>__t<NNN>``: the pseudo track's video name in the output collection."""
    return f'{video}{TRACK_SEPARATOR}{number:03d}'


def check_output_dir(root: str, out_dir: str) -> None:
    """Raise :class:`ConfigError` unless ``out_dir`` is named like the source collection (so
    the cross-validation folds recognise it) and is not the source itself."""
    collection = os.path.basename(os.path.normpath(root))
    if os.path.basename(os.path.normpath(out_dir)) != collection:
        raise ConfigError(f'the output folder must be named like the source collection '
                          f'({collection!r}, e.g. runs/teacher/{collection}) so that the '
                          f'cross-validation folds leave out its tracks; got {out_dir}')
    if os.path.realpath(out_dir) == os.path.realpath(root):
        raise ConfigError(f'the output folder {out_dir} is the source collection itself')


def write_pseudo_tracks(tracks: Sequence[PseudoTrack], root: str, out_dir: str,
                        settings: Optional[Dict[str, object]] = None,
                        overwrite: bool = False) -> Dict[str, int]:
    """Write pseudo tracks as a UAMT-layout collection at ``out_dir`` (module docstring).

    Frame links are ``data_seq/<video>__t<NNN>/<k:06d><ext>`` (``k`` from 1) pointing at the
    absolute path of the original frame; ``anno/<video>__t<NNN>.txt`` has one ``x,y,w,h`` line
    per link.

    Args:
        tracks: the pseudo tracks, all of the collection at ``root``.
        root: the source collection (its frames are linked, never copied).
        out_dir: the output collection folder, named like ``root`` (:func:`check_output_dir`).
        settings: recorded in ``teacher.json`` next to the counts.
        overwrite: replace an earlier output (its ``anno``, ``data_seq`` and index files).

    Returns:
        ``{'tracks': ..., 'frames': ...}``.
    """
    from siamsa_core.datasets import UAMTDataset

    check_output_dir(root, out_dir)
    anno_dir = os.path.join(out_dir, 'anno')
    seq_dir = os.path.join(out_dir, 'data_seq')
    if os.path.exists(anno_dir) or os.path.exists(seq_dir):
        if not overwrite:
            raise ConfigError(f'{out_dir} already holds pseudo tracks: remove it or overwrite')
        for folder in (anno_dir, seq_dir):
            if os.path.isdir(folder):
                shutil.rmtree(folder)  # links and text files only; the originals stay
    os.makedirs(anno_dir)
    os.makedirs(seq_dir)
    dataset = UAMTDataset(root)
    frame_paths: Dict[str, List[str]] = {}
    numbers: Dict[str, int] = {}
    index = []
    frames = 0
    for track in tracks:
        if track.video not in frame_paths:
            frame_paths[track.video] = [os.path.abspath(p)
                                        for p in dataset.video(track.video).frame_paths]
        numbers[track.video] = numbers.get(track.video, 0) + 1
        name = pseudo_video_name(track.video, numbers[track.video])
        folder = os.path.join(seq_dir, name)
        os.makedirs(folder)
        for k, frame in enumerate(track.frame_indices, 1):
            original = frame_paths[track.video][frame]
            os.symlink(original, os.path.join(folder, f'{k:06d}{os.path.splitext(original)[1]}'))
        with open(os.path.join(anno_dir, name + '.txt'), 'w', encoding='utf-8') as handle:
            for box in track.boxes_xywh:
                handle.write(','.join(f'{v:.2f}' for v in box) + '\n')
        frames += len(track)
        index.append({'name': name, 'collection': track.collection, 'video': track.video,
                      'frame_indices': list(track.frame_indices),
                      'boxes_xywh': [[float(v) for v in b] for b in track.boxes_xywh],
                      'scores': [round(float(s), 4) for s in track.scores]})
    with open(os.path.join(out_dir, 'tracks.json'), 'w', encoding='utf-8') as handle:
        json.dump(index, handle)
    counts = {'tracks': len(index), 'frames': frames}
    with open(os.path.join(out_dir, 'teacher.json'), 'w', encoding='utf-8') as handle:
        json.dump({'teacher': TEACHER_DESCRIPTION, 'source': os.path.abspath(root),
                   'settings': settings or {}, 'counts': counts,
                   'note': 'pseudo labels from NanoTrack v2 (Apache-2.0); a model trained on '
                   'them names it in NOTICE and its model card'}, handle, indent=1)
    return counts


def config_dict(config: TeacherConfig) -> Dict[str, object]:
    """The settings as a plain dict (``teacher.json``)."""
    return asdict(config)


def truth_quality(pairs: Sequence[Tuple[Outcome, np.ndarray]]) -> Dict[str, float]:
    """IoU of teacher boxes with the ground truth, over the kept frames and over every frame.

    Args:
        pairs: ``(outcome, gt)``: a labelled-seed outcome (``whole_forward``) and the ``(n, 4)``
            ground truth of its video. Seed frames are left out (their box is the truth), and
            so are frames without a box.

    Returns:
        ``seeds``, ``kept`` (seeds that became a track), ``median_kept``, ``share50_kept``,
        ``frames_kept`` (over the kept frames), ``median_all``, ``share50_all``,
        ``frames_all`` (over every frame the forward teacher ran), ``mean_length``.
    """
    kept_iou, all_iou, lengths = [], [], []
    for result, gt in pairs:
        n = len(result.forward_xywh)
        if n < 2:
            continue
        frames = np.arange(result.start + 1, result.start + n)
        truth = gt[frames]
        valid = np.all(np.isfinite(truth), axis=1) & (truth[:, 2] > 0) & (truth[:, 3] > 0)
        iou = iou_xywh(result.forward_xywh[1:], np.nan_to_num(truth))
        all_iou.extend(iou[valid])
        if result.kept:
            lengths.append(result.kept)
            m = result.kept - 1
            kept_iou.extend(iou[:m][valid[:m]])

    def stats(values):
        values = np.asarray(values, np.float64)
        if not values.size:
            return float('nan'), float('nan')
        return float(np.median(values)), float(np.mean(values >= 0.5))

    median_kept, share_kept = stats(kept_iou)
    median_all, share_all = stats(all_iou)
    return {'seeds': len(pairs), 'kept': len(lengths),
            'mean_length': float(np.mean(lengths)) if lengths else 0.0,
            'median_kept': median_kept, 'share50_kept': share_kept, 'frames_kept': len(kept_iou),
            'median_all': median_all, 'share50_all': share_all, 'frames_all': len(all_iou)}


def truth_check(root: str, peers_dir: Optional[str], configs: Sequence[TeacherConfig],
                videos: Optional[Sequence[str]] = None,
                progress: Optional[Callable[[int], None]] = None,
                make_teacher: Optional[Callable[[], object]] = None) -> List[Dict[str, float]]:
    """The pseudo labels' quality where truth exists, for several settings at once.

    The teacher is seeded on the *labelled* box of every ``seed_frame_step``-th frame (the
    first ``configs``' step; one seed each) and runs forward once per seed over the longest
    ``max_length``; each setting then applies its own score and forward-backward filter to
    that run. Returns :func:`truth_quality` per setting, in order.
    """
    if not configs:
        raise ConfigError('truth_check needs at least one setting')
    if make_teacher is None:
        make_teacher = teacher_factory(peers_dir)
    dataset = _dataset(root, videos)
    length = max(c.max_length for c in configs)
    pairs: List[List[Tuple[Outcome, np.ndarray]]] = [[] for _ in configs]
    for name in dataset.video_names:
        video = dataset.video(name)
        cache = FrameCache(video.frame_paths)
        frames = len(video.frame_paths)
        for start in _seed_starts(frames, configs[0]):
            cache.forget_before(start)
            label = video.gt_xywh[start]
            if np.all(np.isfinite(label)) and label[2] >= 1 and label[3] >= 1:
                seed = tuple(float(v) for v in label)
                forward = forward_run(make_teacher, cache, start, frames, seed, length)
                for i, config in enumerate(configs):
                    result = follow_seed(make_teacher, cache, start, frames, seed, config,
                                         forward=forward)
                    pairs[i].append((result, video.gt_xywh))
            if progress is not None:
                progress(1)
    return [truth_quality(p) for p in pairs]
