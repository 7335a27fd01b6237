"""The cross-validation protocol: trackers x tracks x init perturbations, scored per fold.

:func:`run_protocol` runs every tracker on every track from every init of
:data:`~siamsa_core.evaluation.folds.INIT_PERTURBATIONS` (each track's frames decoded once, in
memory, for all of them), writes release-format result files
(``<out>/<tracker>/<perturbation>/<collection>/<video>.txt``, so an interrupted run resumes
where it stopped) and returns per-run figures. :func:`summarize_protocol` turns them into the
figures that decide: per track the mean over the inits, per fold the mean over its tracks, the
mean and spread over the folds, per-track wins against a reference tracker, and for a model
that trained or was selected on some tracks (:func:`seen_tracks`) the same figures on the tracks
it never saw, next to the reference on exactly those tracks.

The harness knows no tracker: an entry is a factory of objects with ``init`` / ``update``.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence, Set, Tuple

import numpy as np

from siamsa_core.config import TrackerConfig
from siamsa_core.datasets import list_frames, read_boxes_xywh, read_image_bgr
from siamsa_core.errors import ConfigError
from siamsa_core.evaluation.folds import (TRACK_COLLECTIONS, Fold, InitPerturbation, Track,
                                          fold_summary)
from siamsa_core.evaluation.metrics import evaluate_video
from siamsa_core.runs.ope import release_init_box, track_frames, write_results
from siamsa_core.tracking.correlation import CorrelationConfig

FINGERPRINT_FILE = 'tracker.json'


@dataclass
class ProtocolTracker:
    """One tracker of a protocol run.

    Attributes:
        label: its name in folders and tables (letters, digits, ``._-+@``).
        make: returns a fresh tracker (``init(image_bgr, box_xywh)`` / ``update(image_bgr)``).
        integer_boxes: the tracker takes integer boxes (OpenCV's): each perturbation's rounding
            rule applies.
        fingerprint: what identifies it (model hash, settings); stored with its results, and a
            resumed run with another fingerprint is refused.
        seen: track keys (``collection/name``) it trained or was selected on.
        tracks: the track keys it runs on (None: all); a recipe's fold model runs on its fold.
        folder: where its result files go (None: ``<out>/<label>``).
    """

    label: str
    make: Callable[[], Any]
    integer_boxes: bool = False
    fingerprint: Dict[str, Any] = field(default_factory=dict)
    seen: Set[str] = field(default_factory=set)
    tracks: Optional[Set[str]] = None
    folder: Optional[str] = None

    def __post_init__(self) -> None:
        allowed = set('abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._-+@')
        if not self.label or set(self.label) - allowed:
            raise ConfigError(f'tracker label {self.label!r}: use letters, digits and ._-+@')


# Fingerprint keys that hold a settings dataclass's fields, and that dataclass.
_SETTINGS_KEYS = (('tracker', TrackerConfig), ('config', CorrelationConfig))


def _without_new_defaults(wanted: Dict[str, Any], stored: Dict[str, Any]) -> Dict[str, Any]:
    """``wanted`` without the settings (a SiamSA tracker's, the xcorr tracker's) that ``stored``
    predates and that hold their default: a setting added later is off by default (the earlier
    behaviour), so it does not make the earlier results another tracker's."""
    for key, settings in _SETTINGS_KEYS:
        values, before = wanted.get(key), stored.get(key)
        if not (isinstance(values, dict) and isinstance(before, dict)):
            continue
        defaults = plain_data(settings().__dict__)
        kept = {k: v for k, v in values.items()
                if k in before or k not in defaults or v != defaults[k]}
        wanted = dict(wanted, **{key: kept})
    return wanted


def plain_data(value: Any) -> Any:
    """``value`` as plain JSON data (keys sorted, other objects as text): the form in which
    fingerprints are stored and compared."""
    return json.loads(json.dumps(value, sort_keys=True, default=str))


def fingerprints_match(wanted: Dict[str, Any], stored: Dict[str, Any]) -> bool:
    """Whether results stored under the fingerprint ``stored`` are the tracker ``wanted``'s
    (both plain JSON data), tracker settings added since at their default aside."""
    return _without_new_defaults(wanted, stored) == stored


def _check_fingerprint(folder: str, entry: ProtocolTracker) -> None:
    path = os.path.join(folder, FINGERPRINT_FILE)
    wanted = plain_data(entry.fingerprint)
    if os.path.isfile(path):
        with open(path, encoding='utf-8') as handle:
            stored = json.load(handle)
        if not fingerprints_match(wanted, stored):
            raise ConfigError(f'{folder} holds results of another {entry.label} ({stored}); '
                              f'this one is {wanted}: pass another --out or delete the folder')
        return
    os.makedirs(folder, exist_ok=True)
    with open(path, 'w', encoding='utf-8') as handle:
        json.dump(wanted, handle, indent=1, sort_keys=True)


def _stored(path: str, frames: int) -> Optional[np.ndarray]:
    if not os.path.isfile(path):
        return None
    boxes = read_boxes_xywh(path)
    return boxes if len(boxes) == frames else None


def run_protocol(entries: Sequence[ProtocolTracker], tracks: Sequence[Track],
                 perturbations: Sequence[InitPerturbation], out_dir: str,
                 log: Optional[Callable[[str], None]] = None) -> Dict[str, Any]:
    """Run every tracker on every track from every init; figures per run.

    Returns ``{label: {track key: {perturbation: {'auc', 'p20', 'np20'}}}}`` plus, under
    ``'_step_ms'``, ``{label: mean update time in ms over the runs made now}`` (resumed runs
    are read, not timed).
    """
    if not entries:
        raise ConfigError('no tracker to run')
    labels = [e.label for e in entries]
    if len(set(labels)) != len(labels):
        raise ConfigError(f'two trackers with one label: {labels}')
    folders = {e.label: e.folder or os.path.join(out_dir, e.label) for e in entries}
    for entry in entries:
        _check_fingerprint(folders[entry.label], entry)
    figures: Dict[str, Any] = {e.label: {} for e in entries}
    step_s: Dict[str, List[float]] = {e.label: [] for e in entries}
    started = time.monotonic()
    for number, track in enumerate(tracks, 1):
        gt = read_boxes_xywh(os.path.join(track.root, 'anno', track.name + '.txt'))
        paths = list_frames(os.path.join(track.root, 'data_seq', track.name))
        if len(paths) != len(gt):
            raise ConfigError(f'{track.key}: {len(paths)} frames but {len(gt)} boxes')
        frames: Optional[List[np.ndarray]] = None
        init = release_init_box(gt[0])
        for entry in entries:
            if entry.tracks is not None and track.key not in entry.tracks:
                continue
            made: Dict[Tuple[float, ...], np.ndarray] = {}
            runs = figures[entry.label].setdefault(track.key, {})
            for perturbation in perturbations:
                box = perturbation.box_xywh(init, integer=entry.integer_boxes)
                path = os.path.join(folders[entry.label], perturbation.name, track.collection,
                                    track.name + '.txt')
                boxes = _stored(path, len(gt))
                if boxes is None:
                    key = tuple(box)
                    if key not in made:
                        if frames is None:
                            frames = [read_image_bgr(p) for p in paths]
                        result, steps, _ = track_frames(entry.make(), frames, gt[0], track.key,
                                                        init_box_xywh=box)
                        made[key] = np.asarray(result, dtype=np.float64)
                        step_s[entry.label].extend(steps)
                    boxes = made[key]
                    os.makedirs(os.path.dirname(path), exist_ok=True)
                    write_results(path, boxes)
                scored = evaluate_video(gt, boxes, 'release')
                runs[perturbation.name] = {k: scored[k] for k in ('auc', 'p20', 'np20')}
        if log:
            cells = '  '.join(
                f'{e.label} {track_means({track.key: figures[e.label][track.key]})[track.key]:.3f}'
                for e in entries if track.key in figures[e.label])
            log(f'[{number:>3}/{len(tracks)}] {track.key:<44} {len(gt):>4} frames  {cells}  '
                f'({time.monotonic() - started:.0f} s)')
    figures['_step_ms'] = {label: (1e3 * float(np.mean(s)) if s else None)
                           for label, s in step_s.items()}
    return figures


def merge_fold_entries(figures: Dict[str, Any], entries: Sequence[ProtocolTracker],
                       label: str) -> Tuple[Dict[str, Any], List[ProtocolTracker]]:
    """Join the fold models of one recipe (entries labelled ``<label>@fold<k>``) into one
    tracker ``label`` (their tracks are disjoint), for :func:`summarize_protocol`."""
    prefix = label + '@fold'
    parts = [e for e in entries if e.label.startswith(prefix)]
    if not parts:
        raise ConfigError(f'no fold models of {label} among the trackers')
    merged: Dict[str, Any] = {}
    for entry in parts:
        merged.update(figures[entry.label])
    out = {k: v for k, v in figures.items() if not k.startswith(prefix)}
    out[label] = merged
    steps = [figures.get('_step_ms', {}).get(e.label) for e in parts]
    steps = [s for s in steps if s is not None]
    out['_step_ms'] = dict({k: v for k, v in figures.get('_step_ms', {}).items()
                            if not k.startswith(prefix)},
                           **{label: float(np.mean(steps)) if steps else None})
    kept = [e for e in entries if not e.label.startswith(prefix)]
    # a track counts as seen when the fold model that scored it saw it (never, for a recipe
    # trained without its fold)
    seen = set().union(*(e.seen & (e.tracks if e.tracks is not None else e.seen)
                         for e in parts))
    joined = ProtocolTracker(label, parts[0].make, parts[0].integer_boxes,
                             {'folds': [e.fingerprint for e in parts]}, seen)
    return out, kept + [joined]


def track_means(runs: Mapping[str, Mapping[str, Mapping[str, float]]], metric: str = 'auc'
                ) -> Dict[str, float]:
    """Per track, the mean of ``metric`` over its inits: ``{track key: value}``."""
    return {key: float(np.mean([r[metric] for r in per_init.values()]))
            for key, per_init in runs.items() if per_init}


def summarize_protocol(figures: Mapping[str, Any], entries: Sequence[ProtocolTracker],
                       folds: Sequence[Fold], reference: Optional[str] = None
                       ) -> Dict[str, Any]:
    """The deciding figures of a protocol run (module docstring).

    Args:
        figures: :func:`run_protocol`'s result.
        entries: the trackers (their ``seen`` sets).
        folds: the folds.
        reference: label of the tracker that wins are counted against (e.g. ``nano``).

    Returns:
        ``{label: {...}}`` with, per tracker, ``auc`` / ``p20`` fold summaries over all tracks
        (:func:`~siamsa_core.evaluation.folds.fold_summary`), ``init_release_auc`` (the fold
        mean from the released protocol's init alone), ``val`` (mean AUC / P@20 over the ``val``
        collection), and when it has seen tracks, ``unseen`` (the same over the tracks it never
        saw, with the reference's figures on exactly those tracks); and with a reference,
        ``wins`` / ``losses`` / ``ties`` per track (perturbation-mean AUC, ties within 0.005)
        and the tracks it lost.
    """
    labels = [e.label for e in entries]
    if reference is not None and reference not in labels:
        raise ConfigError(f'reference tracker {reference!r} is not among {labels}')
    means = {e.label: {m: track_means(figures[e.label], m) for m in ('auc', 'p20')}
             for e in entries}
    out: Dict[str, Any] = {}
    for entry in entries:
        label = entry.label
        auc, p20 = means[label]['auc'], means[label]['p20']
        release = {k: v['release']['auc'] for k, v in figures[label].items() if 'release' in v}
        val_keys = [k for k in auc if k.startswith('val/')]
        summary: Dict[str, Any] = {
            'auc': fold_summary(auc, folds), 'p20': fold_summary(p20, folds),
            'init_release_auc': fold_summary(release, folds),
            'val': ({'auc': float(np.mean([auc[k] for k in val_keys])),
                     'p20': float(np.mean([p20[k] for k in val_keys])),
                     'tracks': len(val_keys)} if val_keys else None),
            'per_track_auc': auc, 'seen': sorted(entry.seen),
            'step_ms': figures.get('_step_ms', {}).get(label)}
        if entry.seen:
            unseen = [k for k in auc if k not in entry.seen]
            summary['unseen'] = {
                'tracks': len(unseen),
                'auc': fold_summary({k: auc[k] for k in unseen}, folds),
                'p20': fold_summary({k: p20[k] for k in unseen}, folds),
                'seen_auc': fold_summary({k: auc[k] for k in auc if k in entry.seen}, folds)}
            if reference is not None and reference != label:
                ref = means[reference]
                summary['unseen']['reference_auc'] = fold_summary(
                    {k: ref['auc'][k] for k in unseen if k in ref['auc']}, folds)
                summary['unseen']['reference_p20'] = fold_summary(
                    {k: ref['p20'][k] for k in unseen if k in ref['p20']}, folds)
        if reference is not None and reference != label:
            ref_auc = means[reference]['auc']
            common = [k for k in auc if k in ref_auc]
            diff = {k: auc[k] - ref_auc[k] for k in common}
            summary['wins'] = sum(1 for d in diff.values() if d > 0.005)
            summary['losses'] = sum(1 for d in diff.values() if d < -0.005)
            summary['ties'] = len(diff) - summary['wins'] - summary['losses']
            summary['lost_tracks'] = sorted((k for k, d in diff.items() if d < -0.005),
                                            key=lambda k: diff[k])
            if entry.seen:
                unseen_diff = [diff[k] for k in common if k not in entry.seen]
                summary['unseen']['wins'] = sum(1 for d in unseen_diff if d > 0.005)
                summary['unseen']['losses'] = sum(1 for d in unseen_diff if d < -0.005)
        out[label] = summary
    return out


def _collection_of(root: str) -> Optional[str]:
    name = os.path.basename(os.path.normpath(str(root)))
    return name if name in TRACK_COLLECTIONS else None


def seen_tracks(training_config: Optional[Mapping[str, Any]], tracks: Sequence[Track]
                ) -> Tuple[Set[str], List[str]]:
    """The tracks a model trained or was selected on, from its checkpoint's training config.

    A source whose root folder is named like a track collection (``train``, ``train_extra``,
    ``val``; prepared crop511 copies keep that name) saw every track of it that its ``videos``
    list admits and ``exclude_videos`` does not remove (``patches`` sources saw the frames, which
    counts); the validation videos were used to choose, which counts too. Returns the track keys
    and notes on what cannot be known from the file (an ``init_checkpoint`` whose own data is not
    recorded there).
    """
    seen: Set[str] = set()
    notes: List[str] = []
    if not training_config:
        return seen, notes
    by_collection: Dict[str, List[Track]] = {}
    for track in tracks:
        by_collection.setdefault(track.collection, []).append(track)
    for source in training_config.get('sources', []):
        collection = _collection_of(source.get('root', ''))
        if collection is None:
            continue
        admitted = set(source.get('videos') or [])
        excluded = set(source.get('exclude_videos') or [])
        for track in by_collection.get(collection, []):
            if (not admitted or track.name in admitted) and track.name not in excluded:
                seen.add(track.key)
    validation = training_config.get('validation') or {}
    collection = _collection_of(validation.get('root', ''))
    if collection is not None:
        names = set(validation.get('videos') or [])
        seen.update(t.key for t in by_collection.get(collection, [])
                    if not names or t.name in names)
    if training_config.get('init_checkpoint'):
        notes.append(f'started from {training_config["init_checkpoint"]}, whose own training '
                     'data this file does not record')
    return seen, notes
