"""A training recipe under the cross-validation protocol: one model per fold.

For fold ``f``, :func:`fold_training_config` takes the recipe and removes fold ``f``'s tracks
from every source that reads a track collection (``uamt``, ``crop511``, ``patches`` sources
whose root is named ``train``, ``train_extra`` or ``val``), so the model trained for fold ``f``
never saw the tracks it is scored on. Such a source also leaves out every video of its root's
``anno/`` folder named ``<held-out video>__<anything>``: the teacher's pseudo tracks of a video
(``runs/teacher/train/anno/<video>__t001.txt``, :mod:`siamsa_core.training.teacher`) go with
that video. The epoch is not chosen: the last one is the fold's model
(a choice among epochs would need an inner split; recipes compare by their last epoch), and the
in-training validation is switched off (it would read tracks of other folds to no purpose).

A recipe that starts from a trained checkpoint (``init_checkpoint``) is refused when that
checkpoint trained or was selected on any track of the fold, since its knowledge of them would
leak into the fold's figure; the ImageNet backbone (``pretrained_backbone``) is not a track.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Callable, Dict, List, Optional, Sequence

from siamsa_core.errors import ConfigError
from siamsa_core.evaluation.folds import TRACK_COLLECTIONS, Fold, Track
from siamsa_core.runs.cv import seen_tracks
from siamsa_core.training.sources import DERIVED_VIDEO_SEPARATOR

_COLLECTION_KINDS = ('uamt', 'crop511', 'patches')


def fold_training_config(config, fold: Fold, output_dir: str, tracks: Sequence[Track],
                         init_seen: Optional[Sequence[str]] = None):
    """The recipe ``config`` (a :class:`~siamsa_core.training.config.TrainConfig`) for ``fold``.

    Args:
        config: the recipe.
        fold: the fold held out.
        output_dir: where this fold's run writes.
        tracks: every track of the protocol (to name what a source would read).
        init_seen: track keys the recipe's ``init_checkpoint`` trained or was selected on
            (:func:`~siamsa_core.runs.cv.seen_tracks` of its provenance); None: read them.

    Raises:
        ConfigError: the init checkpoint saw a track of the fold; a source reads the ``val``
            collection of another layout than tracks (nothing to exclude by name).
    """
    held_out: Dict[str, List[str]] = {}
    for track in fold.tracks:
        held_out.setdefault(track.collection, []).append(track.name)
    if config.init_checkpoint:
        if init_seen is None:
            init_seen = checkpoint_seen_tracks(config.init_checkpoint, tracks)
        leaked = sorted(set(init_seen) & set(fold.keys))
        if leaked:
            raise ConfigError(f'fold {fold.index}: init_checkpoint {config.init_checkpoint} '
                              f'trained or was selected on {len(leaked)} of its tracks '
                              f'({", ".join(leaked[:4])}...): start the recipe from weights '
                              'that saw none of them (e.g. the ImageNet backbone alone)')
    sources = []
    for source in config.sources:
        collection = os.path.basename(os.path.normpath(source.root))
        if source.kind in _COLLECTION_KINDS and collection in TRACK_COLLECTIONS:
            names = held_out.get(collection, [])
            excluded = tuple(sorted(set(source.exclude_videos) | set(names)
                                    | set(derived_videos(source.root, names))))
            source = dataclasses.replace(source, exclude_videos=excluded)
        sources.append(source)
    validation = dataclasses.replace(config.validation, root='', videos=())
    return dataclasses.replace(config, sources=tuple(sources), validation=validation,
                               output_dir=output_dir)


def derived_videos(root: str, videos: Sequence[str]) -> List[str]:
    """Videos of ``root/anno/`` named ``<video>__<anything>`` for one of ``videos`` (pieces
    made from those videos, such as teacher pseudo tracks); none when ``root`` has no
    ``anno/`` folder."""
    anno = os.path.join(root, 'anno')
    if not videos or not os.path.isdir(anno):
        return []
    prefixes = tuple(f'{v}{DERIVED_VIDEO_SEPARATOR}' for v in videos)
    return sorted(n[:-4] for n in os.listdir(anno)
                  if n.endswith('.txt') and n.startswith(prefixes))


def checkpoint_seen_tracks(path: str, tracks: Sequence[Track]) -> List[str]:
    """Track keys a checkpoint trained or was selected on, from its provenance (none for the
    authors' checkpoints, which record nothing)."""
    from siamsa_core.network.checkpoint import read_checkpoint

    provenance = read_checkpoint(path).metadata.get('provenance') or {}
    training = provenance.get('training_config') if isinstance(provenance, dict) else None
    return sorted(seen_tracks(training, tracks)[0])


def fold_output_dir(root: str, recipe_name: str, fold: Fold) -> str:
    """``<root>/<recipe>/fold<k>``: one fold's training run."""
    return os.path.join(root, recipe_name, f'fold{fold.index}')


def last_checkpoint(output_dir: str, epochs: int) -> Optional[str]:
    """The fold model (the recipe's last epoch) if that run has finished, else None."""
    path = os.path.join(output_dir, f'epoch_{epochs:03d}.pt')
    return path if os.path.isfile(path) else None


def train_fold(config, log: Callable[[str], None] = print,
               stop_after_epoch: Optional[int] = None) -> Optional[str]:
    """Train (or resume) one fold's run; returns its last checkpoint once every epoch is done.

    A run folder with ``train_state.pt`` is resumed, so a fold can be trained over several
    sessions, ``stop_after_epoch`` at a time.
    """
    from siamsa_core.training.engine import STATE_FILE, Trainer

    done = last_checkpoint(config.output_dir, config.epochs)
    if done:
        return done
    resume = os.path.isfile(os.path.join(config.output_dir, STATE_FILE))
    trainer = Trainer(config, resume=resume, log=log)
    try:
        trainer.run(stop_after_epoch=stop_after_epoch)
    finally:
        trainer.close()
    return last_checkpoint(config.output_dir, config.epochs)
