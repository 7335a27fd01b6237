"""Grid search of the tracker hyper-parameters that the release tunes per model.

``penalty_k``, ``window_influence`` and ``lr`` (spec section 7) are the three values pysot-style
trackers ship next to each model. :func:`tune_tracker` scores every combination with a one-pass
evaluation (release-mode AUC) on sequences held in memory, so a grid costs network time only.
Tune on sequences the model did not train on and that you do not report: tuning on the
benchmark makes its figures meaningless.
"""

from __future__ import annotations

import dataclasses
import itertools
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence

import numpy as np

from siamsa_core.config import TrackerConfig
from siamsa_core.datasets import Dataset
from siamsa_core.errors import ConfigError
from siamsa_core.evaluation.metrics import evaluate_video
from siamsa_core.runs.ope import track_frames
from siamsa_core.tracking.backend import InferenceBackend
from siamsa_core.tracking.tracker import SiamSATracker

TUNED_FIELDS = ('penalty_k', 'window_influence', 'lr')


@dataclass(frozen=True)
class Clip:
    """One tuning sequence in memory: BGR uint8 frames and ``(n, 4)`` ``x, y, w, h`` px truth."""

    name: str
    frames: Sequence[np.ndarray]
    gt_xywh: np.ndarray

    def __post_init__(self) -> None:
        if len(self.frames) < 2 or len(self.frames) != len(self.gt_xywh):
            raise ConfigError(f'clip {self.name}: needs >= 2 frames and one box per frame, got '
                              f'{len(self.frames)} frames and {len(self.gt_xywh)} boxes')


@dataclass
class GridResult:
    """One grid point: its settings, per-clip AUC and their mean."""

    settings: Dict[str, float]
    auc: Dict[str, float] = field(default_factory=dict)

    @property
    def mean_auc(self) -> float:
        return float(np.mean(list(self.auc.values())))

    def to_dict(self) -> Dict[str, object]:
        return dict(self.settings, mean_auc=self.mean_auc, auc=dict(self.auc))


def load_clips(dataset: Dataset, max_frames: int = 0) -> List[Clip]:
    """Decode every video of a :class:`~siamsa_core.datasets.UAMTDataset` into memory.

    Args:
        dataset: the tuning sequences.
        max_frames: keep only the first ``max_frames`` frames of each (0: all).
    """
    from siamsa_core.datasets import read_image_bgr

    clips = []
    for name in dataset.video_names:
        video = dataset.video(name)
        count = len(video) if max_frames <= 0 else min(max_frames, len(video))
        clips.append(Clip(name, [read_image_bgr(p) for p in video.frame_paths[:count]],
                          np.asarray(video.gt_xywh[:count], dtype=np.float64)))
    return clips


def track_clip(make_tracker: Callable[[], object], clip: Clip) -> np.ndarray:
    """OPE on one clip, as the OPE runner runs it; returns ``(n, 4)`` boxes (row 0 = init box)."""
    boxes, _, _ = track_frames(make_tracker(), clip.frames, clip.gt_xywh[0], clip.name)
    return np.asarray(boxes, dtype=np.float64)


def tune_tracker(backend: InferenceBackend, base: TrackerConfig, clips: Sequence[Clip],
                 grid: Dict[str, Sequence[float]],
                 log: Optional[Callable[[str], None]] = None) -> List[GridResult]:
    """Score every combination of ``grid`` on ``clips``; best mean AUC first.

    Args:
        backend: a model or inference backend that :class:`~siamsa_core.SiamSATracker` takes.
        base: the tracker settings the grid overrides (the variant's preset, usually).
        clips: tuning sequences (:func:`load_clips`).
        grid: values to try per field of :data:`TUNED_FIELDS`; a missing field keeps ``base``.
        log: called with one progress line per grid point.
    """
    unknown = sorted(set(grid) - set(TUNED_FIELDS))
    if unknown:
        raise ConfigError(f'cannot tune {unknown}: the grid takes {TUNED_FIELDS}')
    if not clips:
        raise ConfigError('tuning needs at least one clip')
    axes = {name: [float(v) for v in grid.get(name, ())] or [float(getattr(base, name))]
            for name in TUNED_FIELDS}
    points = list(itertools.product(*axes.values()))
    results, start = [], time.perf_counter()
    for number, values in enumerate(points, 1):
        settings = dict(zip(TUNED_FIELDS, values))
        config = dataclasses.replace(base, **settings)
        point = GridResult(settings)
        for clip in clips:
            boxes = track_clip(lambda: SiamSATracker(backend, config), clip)
            point.auc[clip.name] = float(evaluate_video(clip.gt_xywh, boxes)['auc'])
        results.append(point)
        if log:
            text = '  '.join(f'{k} {v:g}' for k, v in settings.items())
            log(f'[{number:>3}/{len(points)}] {text}  AUC {point.mean_auc:.3f}  '
                f'({time.perf_counter() - start:.0f} s)')
    results.sort(key=lambda r: -r.mean_auc)
    return results
