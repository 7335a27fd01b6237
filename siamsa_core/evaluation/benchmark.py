"""Score result folders against a dataset: per video, per attribute, per dataset.

Result files follow the release: ``<results>/<video>.txt``, one ``x,y,w,h`` line per frame,
line 1 the init box. A results folder holds one tracker's files, or one sub-folder per tracker.
"""

from __future__ import annotations

import os
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from siamsa_core.datasets import Dataset, open_dataset, read_boxes_xywh
from siamsa_core.errors import DatasetError
from siamsa_core.evaluation.metrics import check_mode, evaluate_video, summarize_videos

# The paper's SV profile: 0.1-wide bins of |log2(area_t / area_1)| over [1, 2.5].
SV_BIN_EDGES = np.round(np.arange(1.0, 2.5 + 1e-9, 0.1), 10)


def _as_dataset(dataset):
    if isinstance(dataset, (str, os.PathLike)):
        return open_dataset(os.fspath(dataset))
    return dataset


def annotation(dataset: Dataset, name: str) -> Tuple[np.ndarray, List[str]]:
    """``(gt_xywh, attributes)`` of one video: scoring needs no frames, so none are listed.

    Uses ``dataset.annotation(name)`` where the reader has it, else ``dataset.video(name)``.
    """
    if hasattr(dataset, 'annotation'):
        return dataset.annotation(name)
    video = dataset.video(name)
    return video.gt_xywh, list(video.attributes)


def load_result_boxes(results_dir: str, video: str, frames: int) -> np.ndarray:
    """Read ``results_dir/<video>.txt`` as ``(frames, 4)``; a missing file or count is an error."""
    path = os.path.join(results_dir, video + '.txt')
    if not os.path.isfile(path):
        raise DatasetError(f'result file missing: {path}')
    boxes = read_boxes_xywh(path)
    if len(boxes) != frames:
        raise DatasetError(f'{path}: {len(boxes)} result lines but the video has {frames} '
                           'frames (line 1 must be the init box)')
    return boxes


def find_trackers(results_dir: str, video_names: Sequence[str]) -> Dict[str, str]:
    """Return ``{tracker: folder}`` for a results folder of one tracker or of several.

    A folder with any ``<video>.txt`` of the dataset is one tracker (named after the folder);
    otherwise every sub-folder holding such files is a tracker.
    """
    if not os.path.isdir(results_dir):
        raise DatasetError(f'results folder not found: {results_dir}')

    def holds_results(folder):
        return any(os.path.isfile(os.path.join(folder, v + '.txt')) for v in video_names)

    if holds_results(results_dir):
        return {os.path.basename(os.path.normpath(results_dir)): results_dir}
    trackers = {n: os.path.join(results_dir, n) for n in sorted(os.listdir(results_dir))
                if os.path.isdir(os.path.join(results_dir, n))
                and holds_results(os.path.join(results_dir, n))}
    if not trackers:
        raise DatasetError(f'no result files for this dataset\'s videos in {results_dir} or its '
                           'sub-folders')
    return trackers


def evaluate_results(dataset: Dataset, results_dir: str, mode: str = 'release'
                     ) -> Dict[str, object]:
    """Score one tracker's result folder over a dataset.

    Args:
        dataset: a dataset path, or an object with ``video_names`` and ``annotation(name)``
            (or ``video(name)`` returning a :class:`~siamsa_core.datasets.Video`).
        results_dir: folder of ``<video>.txt`` result files.
        mode: ``'release'`` or ``'matlab'`` (see :mod:`siamsa_core.evaluation.metrics`).

    Returns:
        The dataset figures ``auc``, ``p20``, ``np20``, ``np_auc`` (unweighted means over the
        videos) and mean curves, ``mode``, ``videos`` (per-video figures and curves, by name) and
        ``attributes`` (the same summary over each attribute's videos, with their names).
    """
    check_mode(mode)
    dataset = _as_dataset(dataset)
    per_video: Dict[str, Dict[str, object]] = {}
    attributes: Dict[str, List[str]] = {}
    for name in dataset.video_names:
        gt_xywh, video_attributes = annotation(dataset, name)
        pred = load_result_boxes(results_dir, name, len(gt_xywh))
        per_video[name] = evaluate_video(gt_xywh, pred, mode)
        for attribute in video_attributes:
            attributes.setdefault(attribute, []).append(name)
    summary = summarize_videos(per_video)
    summary['mode'] = mode
    summary['dataset'] = getattr(dataset, 'name', '')
    summary['results_dir'] = os.fspath(results_dir)
    summary['videos'] = per_video
    summary['attributes'] = {}
    for attribute in sorted(attributes):
        names = attributes[attribute]
        figures = summarize_videos({n: per_video[n] for n in names})
        figures['videos'] = names
        summary['attributes'][attribute] = figures
    return summary


def evaluate_trackers(dataset: Dataset, results_dir: str, mode: str = 'release',
                      trackers: Optional[Dict[str, str]] = None) -> Dict[str, Dict[str, object]]:
    """Score every tracker of a results folder (:func:`find_trackers`); ``{tracker: result}``."""
    dataset = _as_dataset(dataset)
    if trackers is None:
        trackers = find_trackers(results_dir, dataset.video_names)
    return {name: evaluate_results(dataset, folder, mode) for name, folder in trackers.items()}


def scale_variation_profile(dataset: Dataset) -> Dict[str, object]:
    """The paper's scale-variation (SV) histogram of a dataset's ground truth.

    ``R_t = area(gt_t) / area(gt_1)``; a frame shows SV when ``|log2 R_t| > 1``. Frames whose gt
    (or first gt) has a NaN or non-positive size are left out. Returns the bin edges, the
    percentage of all counted frames per bin, the share of SV frames (%), the share beyond the
    last edge (%) and the frame counts, pooled over the dataset and per video.
    """
    dataset = _as_dataset(dataset)
    pooled: List[np.ndarray] = []
    per_video = {}
    for name in dataset.video_names:
        gt = annotation(dataset, name)[0]
        area = gt[:, 2] * gt[:, 3]
        valid = np.isfinite(area) & (gt[:, 2] > 0) & (gt[:, 3] > 0)
        if not valid[0]:
            per_video[name] = {'frames': 0, 'sv_percent': 0.0}
            continue
        log_ratio = np.abs(np.log2(area[valid] / area[0]))
        pooled.append(log_ratio)
        per_video[name] = {'frames': int(valid.sum()),
                           'sv_percent': float(100.0 * np.mean(log_ratio > 1))}
    values = np.concatenate(pooled) if pooled else np.zeros(0)
    total = max(len(values), 1)
    counts, _ = np.histogram(values, bins=SV_BIN_EDGES)
    return {
        'bin_edges': SV_BIN_EDGES.tolist(),
        'percent': (100.0 * counts / total).tolist(),
        'sv_percent': float(100.0 * np.sum(values > 1) / total),
        'beyond_percent': float(100.0 * np.sum(values > SV_BIN_EDGES[-1]) / total),
        'frames': int(len(values)),
        'videos': per_video,
    }
