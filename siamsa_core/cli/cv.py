"""``siamsa cv``: the cross-validation protocol that every choice is made on.

Leave-sequences-out folds over every labelled track (``train``, ``train_extra``, ``val``),
grouped by source; every tracker (SiamSA checkpoints and OpenCV peers) started from every init
perturbation; per-fold and mean AUC / P@20 with their spread, per-track wins against a
reference, and a model's figures on the tracks it never trained or was selected on.
docs/evaluation.md, *Cross-validation*, has the rules.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import os
import sys
from typing import Any, Dict, List, Optional

from siamsa_core.cli.common import add_tracker_arguments, parse_overrides, xcorr_floor_items
from siamsa_core.config import BACKEND_PRECISIONS, RUNTIME_PRECISIONS
from siamsa_core.errors import ConfigError

SIAMSA_PREFIX = 'siamsa'
# The training-free correlation tracker (siamsa_core.tracking.correlation): a floor candidate.
XCORR = 'xcorr'


def _default_datasets() -> str:
    shared = os.environ.get('SIAMSA_SHARED') or os.path.join('..', 'shared')
    return os.path.join(shared, 'datasets')


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``cv`` subcommand."""
    parser = commands.add_parser(
        'cv', help='cross-validation folds over all labelled tracks, with perturbed inits',
        description='Score trackers on leave-sequences-out folds of every labelled track '
        '(source groups never split), each started from several perturbed init boxes; the '
        'fold mean over the inits is the figure that decides. Result files go under --out so '
        'an interrupted run resumes. Rules: docs/evaluation.md, Cross-validation.')
    parser.add_argument('--datasets', default=_default_datasets(),
                        help='folder holding the track collections (default: '
                        '$SIAMSA_SHARED/datasets or ../shared/datasets)')
    parser.add_argument('--collections', default='train,train_extra,val',
                        help='comma-separated collections (default train,train_extra,val)')
    parser.add_argument('--folds', type=int, default=5, help='number of folds (default 5)')
    parser.add_argument('--fold-seed', type=int, default=0,
                        help='tie-break seed of the fold assignment (default 0)')
    parser.add_argument('--trackers', default='siamsa,nano',
                        help='comma-separated: siamsa (the bundled model, or --checkpoint), '
                        'siamsa@PATH (another checkpoint; label: the file name), '
                        'siamsa@PATH=LABEL, xcorr (SiamFC-3s on frozen ImageNet '
                        'features, no trained weights; --set does not apply to it) and '
                        'peers nano, vit, mil, csrt, kcf (default siamsa,nano)')
    parser.add_argument('--reference', default='nano',
                        help='tracker that wins are counted against (default nano; "" none)')
    parser.add_argument('--inits', default='all',
                        help='comma-separated init perturbations, or all (default); '
                        'release alone is the released protocol')
    parser.add_argument('--tracks', help='comma-separated collection/name subset (tests, '
                        'quick looks; the figures are then not the protocol\'s)')
    parser.add_argument('--checkpoint', help='checkpoint of the plain "siamsa" entry '
                        '(default: the bundled model)')
    parser.add_argument('--backend', choices=('auto',) + tuple(BACKEND_PRECISIONS),
                        default='auto', help='SiamSA inference backend (default auto: '
                        'OpenVINO where installed, else ONNX Runtime)')
    parser.add_argument('--precision', choices=RUNTIME_PRECISIONS, default='fp32',
                        help='SiamSA precision (default fp32)')
    parser.add_argument('--threads', type=int, default=2,
                        help='threads of every tracker\'s network (default 2)')
    parser.add_argument('--peers', default=os.environ.get('SIAMSA_PEERS'),
                        help='folder with the peer model files (default $SIAMSA_PEERS)')
    parser.add_argument('--out', default=os.path.join('runs', 'cv'),
                        help='folder of result files, one sub-folder per tracker (default '
                        'runs/cv)')
    parser.add_argument('--json', help='write the figures here')
    parser.add_argument('--plot', help='write a PNG of per-fold AUC here')
    parser.add_argument('--recipe', action='append', default=[], metavar='CONFIG[=LABEL]',
                        help='a training recipe (siamsa train config): one model per fold, '
                        'trained without that fold\'s tracks, scored on it (repeatable; '
                        'label: the file name)')
    parser.add_argument('--train', action='store_true',
                        help='train (or resume) the recipes\' missing fold models first; '
                        'without it only finished folds are scored')
    parser.add_argument('--train-folds', help='comma-separated fold indices to train '
                        '(default: all)')
    parser.add_argument('--stop-after-epoch', type=int, metavar='N',
                        help='with --train: stop each fold run after epoch N (resume later)')
    parser.add_argument('--train-root', default=os.path.join('runs', 'cv_train'),
                        help='folder of the fold runs (default runs/cv_train)')
    parser.add_argument('--xcorr-set', action='append', default=[], metavar='KEY=JSON',
                        help='change one setting of the xcorr tracker (siamsa_core.tracking.'
                        'correlation.CorrelationConfig; repeatable); its label becomes '
                        'xcorr+<hash of the settings>, so variants keep their own results')
    parser.add_argument('--xcorr-floor', action='store_true',
                        help='the xcorr tracker with the floor\'s settings '
                        '(CorrelationConfig.floor(); --xcorr-set changes go on top)')
    parser.add_argument('--xcorr-stage', type=int, default=4, choices=(3, 4),
                        help='the xcorr tracker\'s feature cut: after EfficientNet-Lite0 stage '
                        '4 (112 channels, default) or stage 3 (80; cheaper); 3 is part of the '
                        'label\'s hash')
    parser.add_argument('--generic-prior', type=float, metavar='W',
                        help='score SiamSA models (checkpoints and recipe fold models) with '
                        'the frozen-feature correlation mixed into their foreground scores at '
                        'weight W in [0, 1] (siamsa_core.tracking.generic_prior); the box stays '
                        'the network\'s')
    parser.add_argument('--head-weight', type=float, metavar='W',
                        help='score the recipes\' fold models as copies with this '
                        'head_logit_weight (a correlation-prior recipe\'s post-training '
                        'choice, in [0, 1]; the copies sit beside the fold models)')
    parser.add_argument('--fold-scores', metavar='DIR',
                        help='folder of finished scores (small JSON: a recipe\'s per fold, '
                        'written once a fold model is scored on all its tracks and inits and '
                        'read when that model is gone; a fixed tracker\'s once it ran on every '
                        'track and init, read while its fingerprint is the same), so a '
                        'cross-validation carries over to another machine; default: none)')
    parser.add_argument('--list-folds', action='store_true',
                        help='print the folds and exit (runs nothing)')
    add_tracker_arguments(parser)
    parser.set_defaults(func=run)


def _xcorr_suffix(items: Optional[List[str]], stage: int = 4) -> str:
    """``''``, or ``+<hash>`` of the ``--xcorr-set`` options and a cut other than stage 4 (a
    variant's label; the default cut adds nothing, so earlier labels stay)."""
    items = list(items or []) + ([f'features_stage={stage}'] if stage != 4 else [])
    if not items:
        return ''
    return '+' + hashlib.sha256(json.dumps(sorted(items)).encode('utf-8')).hexdigest()[:10]


def _tracker_specs(text: str, checkpoint: Optional[str],
                   xcorr_set: Optional[List[str]] = None, xcorr_stage: int = 4
                   ) -> List[Dict[str, Any]]:
    specs = []
    for item in (t.strip() for t in text.split(',')):
        if not item:
            continue
        if item == SIAMSA_PREFIX:
            specs.append({'kind': 'siamsa', 'label': 'siamsa', 'checkpoint': checkpoint})
        elif item.startswith(SIAMSA_PREFIX + '@'):
            path, _, label = item[len(SIAMSA_PREFIX) + 1:].partition('=')
            if not path:
                raise ConfigError(f'--trackers {item!r}: siamsa@ needs a checkpoint path')
            label = label or os.path.splitext(os.path.basename(path))[0]
            specs.append({'kind': 'siamsa', 'label': label, 'checkpoint': path})
        elif item == XCORR:
            specs.append({'kind': XCORR, 'label': item + _xcorr_suffix(xcorr_set, xcorr_stage)})
        else:
            specs.append({'kind': 'peer', 'label': item})
    if not specs:
        raise ConfigError('--trackers lists no tracker')
    return specs


def _siamsa_entry(spec: Dict[str, Any], args: argparse.Namespace, tracks):
    import siamsa_core
    from siamsa_core.bundled import default_checkpoint
    from siamsa_core.cli.common import MISSING_MODEL_HINT, tracker_config
    from siamsa_core.deploy.builder import ModelChoice, load_inference
    from siamsa_core.network.checkpoint import file_sha256, read_checkpoint
    from siamsa_core.runs.cv import ProtocolTracker, seen_tracks

    path = spec['checkpoint'] or default_checkpoint(MISSING_MODEL_HINT)
    if not os.path.isfile(path):
        raise ConfigError(f'{spec["label"]}: checkpoint not found: {path}')
    loaded = load_inference(ModelChoice(checkpoint=spec['checkpoint'], backend=args.backend,
                                        precision=args.precision, threads=args.threads),
                            MISSING_MODEL_HINT)
    config = tracker_config(loaded.backend, args.tracker_set)
    contents = read_checkpoint(path)
    provenance = contents.metadata.get('provenance') or {}
    seen, notes = seen_tracks(provenance.get('training_config')
                              if isinstance(provenance, dict) else None, tracks)
    for note in notes:
        print(f'{spec["label"]}: {note}', file=sys.stderr)
    print(f'{spec["label"]}: {path}, backend {loaded.choice.backend} {loaded.choice.precision}; '
          f'trained or selected on {len(seen)} of the {len(tracks)} tracks', file=sys.stderr)
    fingerprint = {'checkpoint_sha256': file_sha256(path), 'backend': loaded.choice.backend,
                   'precision': loaded.choice.precision,
                   'tracker': json.loads(json.dumps(config.__dict__, default=str))}
    backend, fingerprint = _with_generic_prior(loaded.backend, fingerprint, args)
    return ProtocolTracker(spec['label'], lambda: siamsa_core.SiamSATracker(backend, config),
                           False, fingerprint, seen)


@functools.lru_cache(maxsize=None)
def _shared_features(threads: Optional[int], runtime: str, last_stage: int = 4):
    """One frozen ImageNet feature network per (threads, runtime, cut) for the whole run
    (:func:`siamsa_core.network.frozen.imagenet_features`; its graphs are built per crop shape
    and kept)."""
    from siamsa_core.network.frozen import imagenet_features

    return imagenet_features(threads, runtime, last_stage)


def _with_generic_prior(backend, fingerprint: Dict[str, Any], args: argparse.Namespace):
    """``(backend, fingerprint)``, wrapped by :class:`GenericPriorBackend` with
    ``--generic-prior`` (one frozen feature network per run, shared)."""
    if args.generic_prior is None:
        return backend, fingerprint
    from siamsa_core.tracking.generic_prior import GenericPriorBackend

    features = _shared_features(args.threads, args.backend)
    wrapped = GenericPriorBackend(backend, features, args.generic_prior)
    return wrapped, dict(fingerprint, generic_prior={
        'weight': args.generic_prior, 'template_cells': wrapped.template_cells,
        'runtime': features.runtime, 'features': features.provenance()})


def _xcorr_entry(spec: Dict[str, Any], args: argparse.Namespace):
    from siamsa_core.runs.cv import ProtocolTracker, plain_data
    from siamsa_core.tracking.correlation import CorrelationConfig, CorrelationTracker

    from siamsa_core.cli.common import dataclass_overrides

    config = CorrelationConfig(**dataclass_overrides(CorrelationConfig, args.xcorr_set,
                                                     'xcorr setting'))
    features = _shared_features(args.threads, args.backend, args.xcorr_stage)
    fingerprint = {'tracker': XCORR, 'runtime': features.runtime,
                   'config': plain_data(config.__dict__), 'features': features.provenance()}
    print(f'{spec["label"]}: SiamFC-3s on frozen ImageNet features ({features.runtime}), no '
          'trained weights: every track is unseen', file=sys.stderr)
    return ProtocolTracker(spec['label'], lambda: CorrelationTracker(features, config), False,
                           fingerprint, set())


def _peer_entry(spec: Dict[str, Any], args: argparse.Namespace):
    import cv2

    from siamsa_core.evaluation.peers import NANO_FILES, VIT_FILE, peer_factory
    from siamsa_core.network.checkpoint import file_sha256
    from siamsa_core.runs.cv import ProtocolTracker

    name = spec['label']
    factory = peer_factory(name, args.peers)
    files = {'nano': NANO_FILES, 'vit': (VIT_FILE,)}.get(name, ())
    fingerprint = {'peer': name, 'opencv': cv2.__version__,
                   'files': {f: file_sha256(os.path.join(args.peers, f)) for f in files}}
    return ProtocolTracker(name, factory, True, fingerprint, set())


def _recipe_specs(items: List[str]) -> List[Dict[str, str]]:
    specs = []
    for item in items:
        path, _, label = item.partition('=')
        if not os.path.isfile(path):
            raise ConfigError(f'--recipe {path}: no such file')
        specs.append({'config': path,
                      'label': label or os.path.splitext(os.path.basename(path))[0]})
    return specs


def _train_recipes(recipes, folds, tracks, args) -> None:
    from siamsa_core.runs.cv_train import fold_output_dir, fold_training_config, train_fold
    from siamsa_core.training.config import load_config

    wanted = ({int(v) for v in args.train_folds.split(',') if v} if args.train_folds
              else {f.index for f in folds})
    unknown = wanted - {f.index for f in folds}
    if unknown:
        raise ConfigError(f'--train-folds: no fold {sorted(unknown)}')
    for recipe in recipes:
        config = load_config(recipe['config'])
        for fold in folds:
            if fold.index not in wanted:
                continue
            fold_config = fold_training_config(
                config, fold, fold_output_dir(args.train_root, recipe['label'], fold), tracks)
            print(f'== {recipe["label"]} fold {fold.index}: training without its '
                  f'{len(fold.tracks)} tracks -> {fold_config.output_dir}', file=sys.stderr)
            train_fold(fold_config, log=lambda text: print(text, file=sys.stderr),
                       stop_after_epoch=args.stop_after_epoch)


def _scores_path(args: argparse.Namespace, recipe, fold) -> Optional[str]:
    """``DIR/<recipe>/fold<k>.json``; with ``--set`` options ``fold<k>+<their hash>.json``."""
    if not args.fold_scores:
        return None
    return os.path.join(args.fold_scores, recipe['label'],
                        f'fold{fold.index}{_settings_suffix(args)}.json')


def _settings_suffix(args: argparse.Namespace) -> str:
    """``''``, or ``+<hash>`` of the ``--set`` options and ``--head-weight``: each setting scored
    on one fold model keeps its own result files and stored scores."""
    items = sorted(args.tracker_set or [])
    if args.head_weight is not None:
        items.append(f'head_logit_weight={args.head_weight:g}')
    if args.generic_prior is not None:
        items.append(f'generic_prior={args.generic_prior:g}')
    if not items:
        return ''
    text = json.dumps(items).encode('utf-8')
    return '+' + hashlib.sha256(text).hexdigest()[:10]


def _scores_key(args: argparse.Namespace, recipe, fold) -> Dict[str, Any]:
    """What a stored fold score must agree with to stand in for its (absent) fold model."""
    from siamsa_core.network.checkpoint import file_sha256

    return {'recipe_sha256': file_sha256(recipe['config']), 'fold_tracks': list(fold.keys),
            'backend': args.backend, 'precision': args.precision,
            'tracker_set': list(args.tracker_set or []), 'head_weight': args.head_weight,
            **({} if args.generic_prior is None else {'generic_prior': args.generic_prior})}


def _read_record(path: Optional[str]) -> Optional[Dict[str, Any]]:
    """A stored scores record (``--fold-scores``), or None when there is none."""
    if path is None or not os.path.isfile(path):
        return None
    with open(path, encoding='utf-8') as handle:
        return json.load(handle)


def _complete_runs(runs: Dict[str, Any], keys) -> bool:
    """Whether ``runs`` holds every track of ``keys`` from every init of the protocol."""
    from siamsa_core.evaluation.folds import perturbations_by_name

    every_init = {p.name for p in perturbations_by_name(None)}
    return all(set(runs.get(key, {})) == every_init for key in keys)


def _write_record(path: str, record: Dict[str, Any], what: str) -> None:
    """Write a stored scores record (its fingerprint as plain data) and say so."""
    from siamsa_core.evaluation.folds import perturbations_by_name
    from siamsa_core.runs.cv import plain_data

    os.makedirs(os.path.dirname(path), exist_ok=True)
    record = dict(record, fingerprint=plain_data(record['fingerprint']),
                  inits=[p.name for p in perturbations_by_name(None)])
    with open(path, 'w', encoding='utf-8') as handle:
        json.dump(record, handle, indent=1, sort_keys=True)
    print(f'{what}: scores stored in {path}', file=sys.stderr)


def _stored_fold_scores(args, recipe, fold, perturbations) -> Optional[Dict[str, Any]]:
    """The stored scores of a fold whose model is gone, if they match this run, else None."""
    path = _scores_path(args, recipe, fold)
    record = _read_record(path)
    if record is None:
        return None
    key = _scores_key(args, recipe, fold)
    wanted = [p.name for p in perturbations]
    if any(record.get(k) != v for k, v in key.items()) or not set(wanted) <= set(
            record.get('inits', [])):
        print(f'{recipe["label"]} fold {fold.index}: {path} was made with another recipe, '
              'fold, backend or init set; not used', file=sys.stderr)
        return None
    runs = {track: {name: per_init[name] for name in wanted}
            for track, per_init in record['runs'].items()}
    return {'runs': runs, 'fingerprint': record['fingerprint']}


def _write_fold_scores(args, recipe, fold, entry, runs, perturbations) -> None:
    """Store a fold model's scores once it has run on all its tracks from every init."""
    path = _scores_path(args, recipe, fold)
    if path is None or args.tracks or set(runs) != set(fold.keys) or not _complete_runs(
            runs, fold.keys):
        return
    _write_record(path, dict(_scores_key(args, recipe, fold), fingerprint=entry.fingerprint,
                             runs=runs), f'{recipe["label"]} fold {fold.index}')


def _fixed_scores_path(args: argparse.Namespace, label: str) -> Optional[str]:
    """``DIR/fixed/<label>.json``: a fixed tracker's (checkpoint or peer) stored scores."""
    return os.path.join(args.fold_scores, 'fixed', f'{label}.json') if args.fold_scores else None


def _stored_fixed_scores(args, entry, tracks, perturbations) -> Optional[Dict[str, Any]]:
    """A fixed tracker's stored scores on ``tracks`` from ``perturbations``, if a record of the
    same tracker (its fingerprint: checkpoint hash, settings, OpenCV version) covers them."""
    from siamsa_core.runs.cv import fingerprints_match, plain_data

    path = _fixed_scores_path(args, entry.label)
    record = _read_record(path)
    if record is None:
        return None
    wanted = [p.name for p in perturbations]
    if not fingerprints_match(plain_data(entry.fingerprint), record.get('fingerprint') or {}):
        print(f'{entry.label}: {path} holds another tracker\'s scores; it is run',
              file=sys.stderr)
        return None
    runs = record.get('runs', {})
    if not all(t.key in runs and set(wanted) <= set(runs[t.key]) for t in tracks):
        print(f'{entry.label}: {path} does not cover every track and init; it is run',
              file=sys.stderr)
        return None
    print(f'{entry.label}: its stored scores are used ({path})', file=sys.stderr)
    return {t.key: {name: runs[t.key][name] for name in wanted} for t in tracks}


def _write_fixed_scores(args, entry, runs, tracks) -> None:
    """Store a fixed tracker's scores once it has run on every track from every init."""
    path = _fixed_scores_path(args, entry.label)
    if path is None or args.tracks or not _complete_runs(runs, [t.key for t in tracks]):
        return
    _write_record(path, {'fingerprint': entry.fingerprint, 'runs': runs}, entry.label)


def _head_weight_copy(path: str, weight: float) -> str:
    """``<model>_w<weight>.pt`` beside the fold model ``path``: its weights with another
    ``head_logit_weight`` (made once)."""
    from siamsa_core.network.checkpoint import load_model, save_derived_checkpoint

    copy = f'{os.path.splitext(path)[0]}_w{weight:g}.pt'
    if not os.path.isfile(copy):
        save_derived_checkpoint(load_model(path), copy, 'head_logit_weight_from', path,
                                head_logit_weight=weight)
    return copy


def _recipe_entries(recipe, folds, args, perturbations):
    """The recipe's fold models as trackers, and the stored scores of folds whose model is
    gone: ``(entries to run, {label: (entry, runs)})``."""
    import siamsa_core
    from siamsa_core.cli.common import MISSING_MODEL_HINT, tracker_config
    from siamsa_core.deploy.builder import ModelChoice, load_inference
    from siamsa_core.network.checkpoint import file_sha256
    from siamsa_core.runs.cv import ProtocolTracker
    from siamsa_core.runs.cv_train import fold_output_dir, last_checkpoint
    from siamsa_core.training.config import load_config

    config = load_config(recipe['config'])
    entries, stored = [], {}
    for fold in folds:
        label = f'{recipe["label"]}@fold{fold.index}'
        folder = fold_output_dir(args.train_root, recipe['label'], fold)
        path = last_checkpoint(folder, config.epochs)
        if path is None:
            record = _stored_fold_scores(args, recipe, fold, perturbations)
            if record is not None:
                print(f'{recipe["label"]} fold {fold.index}: no model in {folder}; its stored '
                      'scores are used', file=sys.stderr)
                stored[label] = (ProtocolTracker(label, lambda: None, False,
                                                 record['fingerprint'], set(),
                                                 tracks=set(fold.keys)), record['runs'])
                continue
            print(f'{recipe["label"]} fold {fold.index}: not trained yet ({folder}); its '
                  'tracks are left out of this recipe\'s figures', file=sys.stderr)
            continue
        if args.head_weight is not None:
            path = _head_weight_copy(path, args.head_weight)
        loaded = load_inference(ModelChoice(checkpoint=path, backend=args.backend,
                                            precision=args.precision, threads=args.threads),
                                MISSING_MODEL_HINT)
        tracker = tracker_config(loaded.backend, args.tracker_set)
        fingerprint = {'checkpoint_sha256': file_sha256(path), 'backend': loaded.choice.backend,
                       'precision': loaded.choice.precision,
                       'tracker': json.loads(json.dumps(tracker.__dict__, default=str))}
        backend, fingerprint = _with_generic_prior(loaded.backend, fingerprint, args)
        entries.append(ProtocolTracker(
            label, (lambda b=backend, c=tracker: siamsa_core.SiamSATracker(b, c)), False,
            fingerprint, set(), tracks=set(fold.keys),
            folder=os.path.join(folder, 'cv' + _settings_suffix(args))))
    return entries, stored


def _select_tracks(tracks, wanted: Optional[str]):
    if not wanted:
        return list(tracks)
    names = [w for w in wanted.split(',') if w]
    table = {t.key: t for t in tracks}
    unknown = [n for n in names if n not in table]
    if unknown:
        raise ConfigError(f'--tracks: unknown {unknown}; use collection/name, e.g. '
                          f'{next(iter(table))}')
    return [table[n] for n in names]


def _fmt(summary: Optional[Dict[str, Any]]) -> str:
    if not summary or summary.get('mean') is None:
        return '   n/a        '
    return f'{summary["mean"]:.3f} +- {summary["std"]:.3f}'


def _num(value: Optional[float]) -> str:
    return 'n/a' if value is None else f'{value:.3f}'


def _print_report(summary: Dict[str, Any], folds, reference: Optional[str]) -> None:
    header = f'{"tracker":<20} {"CV AUC (mean+-sd)":>18} {"CV P@20":>16} {"release-init":>14}'
    header += ' ' + ' '.join(f'{"fold" + str(f.index):>6}' for f in folds)
    header += f' {"val AUC":>8} {"wins/losses":>12}'
    print(header)
    for label, figures in summary.items():
        per_fold = ' '.join(f'{v:6.3f}' if v is not None else '   n/a'
                            for v in figures['auc']['folds'])
        val = figures['val']['auc'] if figures['val'] else None
        wins = (f'{figures["wins"]}/{figures["losses"]}' if 'wins' in figures else '-')
        print(f'{label:<20} {_fmt(figures["auc"]):>18} {_fmt(figures["p20"]):>16} '
              f'{_num(figures["init_release_auc"]["mean"]):>14} {per_fold} '
              f'{_num(val):>8} {wins:>12}')
    for label, figures in summary.items():
        unseen = figures.get('unseen')
        if not unseen:
            continue
        line = (f'{label}: trained or selected on {len(figures["seen"])} tracks; on the '
                f'{unseen["tracks"]} it never saw: AUC {_fmt(unseen["auc"])}')
        if 'reference_auc' in unseen:
            line += (f' against {reference} {_fmt(unseen["reference_auc"])} on the same tracks '
                     f'(wins {unseen["wins"]}, losses {unseen["losses"]})')
        line += f'; on the tracks it saw: {_fmt(unseen["seen_auc"])}'
        print(line)


def _plot(path: str, summary: Dict[str, Any], folds) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    labels = list(summary)
    width = 0.8 / max(len(labels), 1)
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(folds), 3.6))
    for i, label in enumerate(labels):
        values = [v if v is not None else np.nan for v in summary[label]['auc']['folds']]
        ax.bar(np.arange(len(folds)) + i * width - 0.4 + width / 2, values, width,
               label=f'{label} ({summary[label]["auc"]["mean"]:.3f})')
    ax.set_xticks(np.arange(len(folds)), [f'fold {f.index}\n{len(f.tracks)} tracks'
                                          for f in folds])
    ax.set_ylabel('success AUC (mean over inits)')
    ax.set_title('Cross-validation folds: every labelled track, perturbed inits')
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    import cv2

    from siamsa_core.evaluation.folds import check_folds, list_tracks, make_folds, \
        perturbations_by_name
    from siamsa_core.runs.cv import merge_fold_entries, run_protocol, summarize_protocol
    from siamsa_core.runtime import configure_threads

    parse_overrides(args.tracker_set)  # a malformed --set fails before any work
    if args.xcorr_floor:
        args.xcorr_set = xcorr_floor_items(args.xcorr_set)
    collections = [c for c in args.collections.split(',') if c]
    all_tracks = list_tracks(args.datasets, collections)
    folds = make_folds(all_tracks, args.folds, args.fold_seed)
    check_folds(folds)
    for fold in folds:
        print(f'fold {fold.index}: {len(fold.tracks)} tracks, {fold.frames} frames: '
              + ', '.join(fold.keys), file=sys.stderr if not args.list_folds else sys.stdout)
    if args.list_folds:
        return 0
    tracks = _select_tracks(all_tracks, args.tracks)
    perturbations = perturbations_by_name(None if args.inits == 'all'
                                          else [n for n in args.inits.split(',') if n])
    specs = (_tracker_specs(args.trackers, args.checkpoint, args.xcorr_set, args.xcorr_stage)
             if args.trackers
             else [])
    recipes = _recipe_specs(args.recipe)
    labels = [s['label'] for s in specs] + [r['label'] for r in recipes]
    if len(set(labels)) != len(labels):
        raise ConfigError(f'two trackers or recipes with one label: {labels}')
    reference = args.reference or None
    if reference is not None and reference not in labels:
        raise ConfigError(f'--reference {reference!r} is not among --trackers')
    if args.train and not recipes:
        raise ConfigError('--train needs a --recipe')
    if args.head_weight is not None and not (recipes and 0.0 <= args.head_weight <= 1.0):
        raise ConfigError('--head-weight needs a --recipe and a value in [0, 1]')
    if args.generic_prior is not None and not 0.0 <= args.generic_prior <= 1.0:
        raise ConfigError('--generic-prior needs a value in [0, 1]')
    if args.train:
        _train_recipes(recipes, folds, all_tracks, args)
    threads = configure_threads(args.threads)
    cv2.setNumThreads(threads)
    makers = {'siamsa': lambda s: _siamsa_entry(s, args, all_tracks),
              XCORR: lambda s: _xcorr_entry(s, args), 'peer': lambda s: _peer_entry(s, args)}
    entries = [makers[s['kind']](s) for s in specs]
    stored: Dict[str, Any] = {}
    for entry in list(entries):
        runs = _stored_fixed_scores(args, entry, tracks, perturbations)
        if runs is not None:
            stored[entry.label] = (entry, runs)
            entries.remove(entry)
    recipe_folds = {}
    for recipe in recipes:
        fold_entries, fold_stored = _recipe_entries(recipe, folds, args, perturbations)
        entries.extend(fold_entries)
        stored.update(fold_stored)
        recipe_folds.update({f'{recipe["label"]}@fold{f.index}': (recipe, f) for f in folds})
    if not entries and not stored:
        raise ConfigError('no tracker to run: the recipes have no trained or stored fold')
    print(f'{len(tracks)} tracks, {len(perturbations)} inits '
          f'({", ".join(p.name for p in perturbations)}), {len(entries)} trackers, '
          f'OpenCV {cv2.__version__}, {threads} threads', file=sys.stderr)
    figures = (run_protocol(entries, tracks, perturbations, args.out,
                            log=lambda text: print(text, file=sys.stderr))
               if entries else {'_step_ms': {}})
    for entry in entries:
        if entry.label in recipe_folds:
            recipe, fold = recipe_folds[entry.label]
            _write_fold_scores(args, recipe, fold, entry, figures[entry.label], perturbations)
        else:
            _write_fixed_scores(args, entry, figures[entry.label], tracks)
    wanted_keys = {t.key for t in tracks}
    for label, (entry, runs) in stored.items():
        figures[label] = {k: v for k, v in runs.items() if k in wanted_keys}
        entries.append(entry)
    for recipe in recipes:
        if any(e.label.startswith(recipe['label'] + '@fold') for e in entries):
            figures, entries = merge_fold_entries(figures, entries, recipe['label'])
    summary = summarize_protocol(figures, entries, folds, reference)
    print(f'cross-validation: {len(folds)} folds, {len(tracks)} tracks, {len(perturbations)} '
          f'inits, OpenCV {cv2.__version__}')
    _print_report(summary, folds, reference)
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, 'w', encoding='utf-8') as handle:
            json.dump({'folds': [{'index': f.index, 'tracks': f.keys, 'frames': f.frames}
                                 for f in folds],
                       'inits': [p.name for p in perturbations], 'opencv': cv2.__version__,
                       'threads': threads, 'trackers': summary, 'runs': figures}, handle,
                      indent=1)
    if args.plot:
        _plot(args.plot, summary, folds)
        print(f'plot written to {args.plot}', file=sys.stderr)
    return 0
