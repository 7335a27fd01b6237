"""One-pass evaluation (OPE) runner: any tracker over a dataset, release-format result files.

The OPE runner knows nothing of SiamSA: a tracker is anything with ``init(image_bgr, box_xywh)``
and ``update(image_bgr)`` returning an object with ``box_xywh`` or a 4-sequence.
"""

from __future__ import annotations

import json
import logging
import math
import os
import time
from dataclasses import asdict, dataclass
from typing import (TYPE_CHECKING, Any, Callable, Dict, Iterable, List, Optional, Sequence,
                    Tuple)

import numpy as np

from siamsa_core.datasets import UAMTDataset, Video, read_image_bgr
from siamsa_core.errors import DatasetError

if TYPE_CHECKING:
    from siamsa_core.tracking.tracker import SiamSATracker

_LOG = logging.getLogger(__name__)
# Anything with init(image_bgr, box_xywh) and update(image_bgr) (module docstring).
Tracker = Any

SPEED_FILE = 'speed.json'


def release_init_box(gt_first_xywh: Sequence[float]) -> List[float]:
    """The released protocol's init box for a ground-truth first box: ``(x+0.5, y+0.5, w, h)``.

    The release computes it as ``cx - (w - 1) / 2`` from the centre ``x + w / 2``.
    """
    x, y, w, h = (float(v) for v in gt_first_xywh)
    cx, cy = x + w / 2, y + h / 2
    return [cx - (w - 1) / 2, cy - (h - 1) / 2, w, h]


def format_box_line(box_xywh: Sequence[float]) -> str:
    """One result-file line, ``x,y,w,h`` with commas, floats as Python prints them."""
    return ','.join(repr(float(v)) for v in box_xywh)


def write_results(path: str, boxes_xywh: Sequence[Sequence[float]]) -> None:
    """Write a release-format result file (one box a line)."""
    with open(path, 'w', encoding='utf-8') as handle:
        for box in boxes_xywh:
            handle.write(format_box_line(box) + '\n')


@dataclass
class VideoRun:
    """Outcome of one video: frames, tracker-step time and speed.

    ``step_ms_*`` time ``update`` alone (crop + network + post-processing), not image decoding.
    """

    video: str
    frames: int
    init_ms: float
    step_ms_mean: float
    step_ms_p50: float
    fps: float
    result_file: str


def _box_of(result) -> List[float]:
    box = getattr(result, 'box_xywh', result)
    return [float(v) for v in box]


def track_frames(tracker: Tracker, frames_bgr: Iterable[np.ndarray],
                 first_gt_xywh: Sequence[float], name: str = '',
                 init_box_xywh: Optional[Sequence[float]] = None
                 ) -> Tuple[List[List[float]], List[float], float]:
    """OPE on a frame sequence: init on frame 0 from its ground truth, then one update a frame.

    Args:
        tracker: anything with ``init(image_bgr, box_xywh)`` and ``update(image_bgr)``.
        frames_bgr: BGR uint8 images ``(H, W, 3)`` in order (a list or a lazy iterator).
        first_gt_xywh: ground truth of frame 0, ``x, y, w, h`` px.
        name: the sequence's name, for the error message.
        init_box_xywh: the box to start from, ``x, y, w, h`` px (the cross-validation
            protocol's perturbed inits); None: the release's init box of ``first_gt_xywh``.

    Returns:
        ``boxes`` (``x, y, w, h`` px a frame; row 0 = the init box), the seconds of every
        update, and the seconds of the init.
    """
    first_gt = np.asarray(first_gt_xywh, dtype=np.float64)
    if not np.all(np.isfinite(first_gt)) or first_gt[2] <= 0 or first_gt[3] <= 0:
        raise DatasetError(f'video {name}: the first ground-truth box {first_gt} cannot '
                           'initialise a tracker')
    if init_box_xywh is None:
        init_box = release_init_box(first_gt)
    else:
        init_box = [float(v) for v in init_box_xywh]
        if (len(init_box) != 4 or not np.all(np.isfinite(init_box)) or init_box[2] <= 0
                or init_box[3] <= 0):
            raise DatasetError(f'video {name}: init box {init_box_xywh} is not a box of '
                               'positive size')
    boxes, step_s, init_s = [], [], 0.0
    for index, image in enumerate(frames_bgr):
        start = time.perf_counter()
        if index == 0:
            tracker.init(image, init_box)
            init_s = time.perf_counter() - start
            boxes.append(init_box)
            continue
        result = tracker.update(image)
        step_s.append(time.perf_counter() - start)
        boxes.append(_box_of(result))
    return boxes, step_s, init_s


def track_video(tracker: Tracker, video: Video, progress: bool = False
                ) -> Tuple[List[List[float]], VideoRun]:
    """Run OPE on one video; returns the boxes (line 1 = the init box) and the timing."""
    paths = video.frame_paths
    if progress:
        from tqdm import tqdm
        paths = tqdm(paths, desc=video.name, unit='frame', leave=False)
    boxes, step_s, init_s = track_frames(tracker, (read_image_bgr(p) for p in paths),
                                         video.gt_xywh[0], video.name)
    steps = np.asarray(step_s) * 1e3
    mean_ms = float(steps.mean()) if steps.size else math.nan
    run = VideoRun(video.name, len(video.frame_paths), init_s * 1e3, mean_ms,
                   float(np.median(steps)) if steps.size else math.nan,
                   1e3 / mean_ms if steps.size and mean_ms > 0 else math.nan, '')
    return boxes, run


def step_ious_from_truth(tracker: 'SiamSATracker', video: Video) -> np.ndarray:
    """IoU of one tracker step started from the truth, for every frame with a usable truth.

    For frame ``t`` the tracker state is the truth of frame ``t - 1`` (centre and size; the
    template is the first frame's, cut from OPE's init box) and one
    :meth:`SiamSATracker.step` on frame ``t`` is scored against the truth of frame ``t``.
    Unlike OPE, no frame depends on the ones before it, so one lost target cannot decide a
    whole sequence's figure: a
    lower-variance measure of the per-frame box quality (scale, aspect, position) than
    success AUC, and no measure of robustness. Frames whose truth at ``t - 1`` or ``t`` is
    missing, non-finite or under 1 px are skipped. Returns ``(K,)`` float64 IoUs.
    """
    from siamsa_core.evaluation.metrics import overlap_ratio
    from siamsa_core.tracking.tracker import TrackerState

    truth = np.asarray(video.gt_xywh, dtype=np.float64)
    usable = np.all(np.isfinite(truth), axis=1) & (truth[:, 2] >= 1) & (truth[:, 3] >= 1)
    if not usable[0]:
        raise DatasetError(f'{video.name}: the first frame has no usable truth box')
    start = tracker.start(read_image_bgr(video.frame_paths[0]), release_init_box(truth[0]))
    ious = []
    for index in range(1, len(truth)):
        if not (usable[index - 1] and usable[index]):
            continue
        # The centre OPE's init box (x + 0.5, y + 0.5, w, h) gives, so the state's box_xywh
        # is the truth itself.
        x, y, w, h = truth[index - 1]
        state = TrackerState(np.array([x + w / 2, y + h / 2]), np.array([w, h]),
                             start.pad_color_bgr, start.features)
        _, result = tracker.step(state, read_image_bgr(video.frame_paths[index]))
        ious.append(float(overlap_ratio(np.asarray([result.box_xywh]),
                                        truth[index:index + 1])[0]))
    return np.asarray(ious, dtype=np.float64)


def video_aucs(make_tracker: Callable[[], object], dataset: UAMTDataset,
               names: Sequence[str]) -> Dict[str, float]:
    """Success AUC (release mode) of a fresh ``make_tracker()`` on each video of ``names``,
    by name; no result files."""
    from siamsa_core.evaluation import evaluate_video

    aucs = {}
    for name in names:
        clip = dataset.video(name)
        boxes, _ = track_video(make_tracker(), clip)
        aucs[name] = float(evaluate_video(clip.gt_xywh, np.asarray(boxes),
                                          mode='release')['auc'])
    return aucs


def run_ope(make_tracker: Callable[[], object], dataset: UAMTDataset, out_dir: str,
            progress: bool = True, log: Optional[Callable[[str], None]] = _LOG.info
            ) -> Dict[str, VideoRun]:
    """Run one-pass evaluation over ``dataset`` and write ``out_dir/<video>.txt``.

    A fresh tracker from ``make_tracker()`` serves each video. Also writes
    ``out_dir/speed.json`` with per-video step timings. Returns the runs by video name.
    ``log`` gets a line per video and a summary (default: this module's logger; None: silent;
    the CLI passes ``print``); ``progress`` shows a progress bar per video.
    """
    os.makedirs(out_dir, exist_ok=True)
    runs: Dict[str, VideoRun] = {}
    for number, name in enumerate(dataset.video_names, 1):
        video = dataset.video(name)
        boxes, run = track_video(make_tracker(), video, progress=progress)
        run.result_file = os.path.join(out_dir, name + '.txt')
        write_results(run.result_file, boxes)
        runs[name] = run
        if log:
            log(f'[{number:>3}/{len(dataset)}] {name:<32} {run.frames:>5} frames  '
                f'{run.fps:7.1f} fps  (step p50 {run.step_ms_p50:6.1f} ms)')
    total_frames = sum(r.frames - 1 for r in runs.values())
    total_ms = sum(r.step_ms_mean * (r.frames - 1) for r in runs.values() if r.frames > 1)
    summary = {'videos': {n: asdict(r) for n, r in runs.items()},
               'total_tracked_frames': total_frames,
               'mean_fps': total_frames / (total_ms / 1e3) if total_ms > 0 else None}
    with open(os.path.join(out_dir, SPEED_FILE), 'w', encoding='utf-8') as handle:
        json.dump(summary, handle, indent=2)
    if log and summary['mean_fps']:
        log(f'{len(runs)} videos, {total_frames} tracked frames, '
            f'{summary["mean_fps"]:.1f} fps overall; results in {out_dir}')
    return runs
