#!/usr/bin/env python3
"""Click-to-track proposals measured: IoU of the proposed box on every first frame, and OPE
success AUC started from a click against started from the true box.

The click is the truth box's centre plus seeded Gaussian noise (``--noise-px``, default 2 px
per axis, kept inside the box): what an operator pointing at the target does. The "first
frame" of a sequence is its first frame with a finite truth box of at least 1 px.

    .venv/bin/python scripts/click_proposal_report.py            # the figures (all splits)
    .venv/bin/python scripts/click_proposal_report.py --tune     # the settings compared
        [--root ../shared/datasets] [--seed 0] [--noise-px 2] [--auc-splits val,train]

``--tune`` compares the candidate settings of :data:`CANDIDATES` on ``train`` and
``train_extra`` only (median IoU over their first frames) and never reads ``val``: it settles
every start size of :data:`START_FRACS` once per frame (kept in ``--cache``) and lets each
setting choose among its subset exactly as ``propose_box`` does; it then compares rejection
thresholds for the chosen setting. The rule is written in docs/operator.md; the defaults of
:class:`~siamsa_core.tracking.proposal.ProposalConfig` are the setting chosen that way.
The proposals and the tracking use the bundled model's graphs on OpenVINO fp32 (the node's
default). The report gives the IoU per split and over all first frames, and the AUC on
the ``--auc-splits``.
"""

from __future__ import annotations

import argparse
import itertools
import os
import pickle
import platform
import subprocess
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from siamsa_core.datasets import UAMTDataset, read_image_bgr  # noqa: E402
from siamsa_core.evaluation.metrics import overlap_ratio  # noqa: E402
from siamsa_core.tracking.proposal import (ProposalConfig, candidates_for, choose,  # noqa: E402
                                           finish, propose_box)

SPLITS = ('val', 'train', 'train_extra')
TUNE_SPLITS = ('train', 'train_extra')
# The start sizes --tune settles on every training frame (once; each candidate setting then
# chooses among a subset of them, exactly as propose_box would).
START_FRACS = (0.03, 0.05, 0.08, 0.12, 0.16, 0.24, 0.35)
START_SETS = [s for n in (1, 2, 3) for s in itertools.combinations(START_FRACS, n)] + [
    START_FRACS]
# (score_weight, agreement_weight, residual_weight); (0, 0, 0) would always take the first.
WEIGHTS = [w for w in itertools.product((0.0, 1.0), (0.0, 0.5, 1.0), (0.0, 0.5, 1.0))
           if any(w)]
# A single start has nothing to choose among: one weight setting for it.
CANDIDATES = [dict(start_fracs=fracs, score_weight=w[0], agreement_weight=w[1],
                   residual_weight=w[2], refine=refine)
              for fracs in START_SETS for w in (WEIGHTS if len(fracs) > 1 else WEIGHTS[-1:])
              for refine in ('none', 'grabcut')]
# The rejection thresholds --tune compares once the setting is chosen: -inf and every score
# the chosen candidates have on the training frames (the fused score lies near 1, above it
# with cls3's raw logit: a fixed 0.1 .. 0.9 grid refused nothing).
# Rule for min_score: the largest that refuses at most this share of the good (IoU >= 0.5)
# training proposals.
MAX_GOOD_REFUSED = 0.05


def cpu_name() -> str:
    """The CPU's model name (lscpu), for every timing."""
    try:
        out = subprocess.run(['lscpu'], capture_output=True, text=True, timeout=10).stdout
        for line in out.splitlines():
            if line.startswith('Model name'):
                return line.split(':', 1)[1].strip()
    except (OSError, subprocess.SubprocessError):
        pass
    return platform.processor() or 'unknown CPU'


def first_frames(root: str, split: str, seed: int, noise_px: float):
    """``[(split, video, frame_index, image, truth_xywh, click_xy)]`` for every sequence."""
    dataset = UAMTDataset(os.path.join(root, split))
    rng = np.random.default_rng([seed, SPLITS.index(split)])
    items = []
    for name in dataset.video_names:
        video = dataset.video(name)
        truth = np.asarray(video.gt_xywh, float)
        usable = np.all(np.isfinite(truth), axis=1) & (truth[:, 2] >= 1) & (truth[:, 3] >= 1)
        index = int(np.argmax(usable))
        x, y, w, h = truth[index]
        noise = rng.normal(0.0, noise_px, 2)
        click = (float(np.clip(x + w / 2 + noise[0], x, x + w - 1e-3)),
                 float(np.clip(y + h / 2 + noise[1], y, y + h - 1e-3)))
        items.append((split, name, index, read_image_bgr(video.frame_paths[index]),
                      truth[index], click))
    return items


def bundled_tracker(threads: int):
    """A tracker on the bundled model's graphs (OpenVINO fp32), as the node runs by default."""
    import siamsa_core
    from siamsa_core.deploy.builder import build_backend

    backend = build_backend(None, 'openvino', 'fp32', onnx_dir=os.path.join(
        'siamsa_core', 'weights', 'default_onnx'), num_threads=threads)
    return siamsa_core.SiamSATracker(backend)


def proposals(items, tracker, config: ProposalConfig):
    """IoU ``(N,)`` of the proposal with the truth on each item, and bool ``(N,)``: whether
    the proposal refuses the click (its IoU is then that of the box it would have given
    without ``min_score``). Exactly :func:`propose_box`, split so that both come from one
    run."""
    values, refuse = [], []
    for _, _, _, image, truth, click in items:
        chosen = choose(candidates_for(image, click, tracker, config), config)
        box = finish(chosen, (image.shape[1], image.shape[0]),
                     config.replace(min_score=float('-inf')))
        values.append(float(overlap_ratio(np.asarray([box]), truth[None])[0]))
        refuse.append(not chosen.score >= config.min_score)
    return np.asarray(values), np.asarray(refuse, bool)


def tune(root: str, seed: int, noise_px: float, tracker, cache: str = '') -> None:
    """Print the median IoU of every candidate setting on train + train_extra, the choice by
    the rule of docs/operator.md, then the rejection thresholds for it."""
    items = [i for split in TUNE_SPLITS for i in first_frames(root, split, seed, noise_px)]
    print(f'{len(CANDIDATES)} candidate settings on {len(items)} first frames of '
          f'{" + ".join(TUNE_SPLITS)} (val not read)', flush=True)
    base = ProposalConfig()
    start = time.perf_counter()
    key = repr((seed, noise_px, START_FRACS, base.iterations, base.gain, base.follow_center,
                base.min_size_px, base.grabcut_grow, base.grabcut_iterations,
                [(i[0], i[1], i[5]) for i in items]))
    settled = None
    if cache and os.path.isfile(cache):
        with open(cache, 'rb') as handle:
            stored = pickle.load(handle)
        if stored.get('key') == key:
            settled = stored['settled']
            print(f'settled starts read from {cache}')
    if settled is None:
        settled = []
        for _, name, _, image, truth, click in items:
            found = candidates_for(image, click, tracker,
                                   base.replace(start_fracs=START_FRACS))
            settled.append({c.start_frac: c for c in found})
        print(f'settled {len(START_FRACS)} starts on each frame in '
              f'{time.perf_counter() - start:.0f} s', flush=True)
        if cache:
            os.makedirs(os.path.dirname(os.path.abspath(cache)), exist_ok=True)
            with open(cache, 'wb') as handle:
                pickle.dump({'key': key, 'settled': settled}, handle)
    results = []
    for changes in CANDIDATES:
        config = base.replace(**changes)
        values = []
        for (_, _, _, image, truth, click), by_frac in zip(items, settled):
            chosen = choose([by_frac[f] for f in config.start_fracs], config)
            box = finish(chosen, (image.shape[1], image.shape[0]), config)
            values.append(float(overlap_ratio(np.asarray([box]), truth[None])[0]))
        values = np.asarray(values)
        results.append((float(np.median(values)), float(np.mean(values)), changes))
    # The rule (docs/operator.md): highest median; within 0.005 of it, highest mean; then
    # fewest starts.
    top = max(r[0] for r in results)
    near = [r for r in results if r[0] >= top - 0.005]
    best = max(near, key=lambda r: (r[1], -len(r[2]['start_fracs'])))
    for median, mean, changes in sorted(results, key=lambda r: -r[0])[:25]:
        print(f'median {median:.3f}  mean {mean:.3f}  {changes}')
    print(f'... {len(results)} in all; single starts:')
    for median, mean, changes in results:
        if len(changes['start_fracs']) == 1:
            print(f'median {median:.3f}  mean {mean:.3f}  {changes}')
    print(f'chosen: median {best[0]:.3f} mean {best[1]:.3f} {best[2]}')
    config = base.replace(**best[2])
    chosen = [choose([by_frac[f] for f in config.start_fracs], config) for by_frac in settled]
    scores = np.asarray([c.score for c in chosen])
    values = np.asarray([float(overlap_ratio(np.asarray([finish(
        c, (i[3].shape[1], i[3].shape[0]), config)]), i[4][None])[0])
        for c, i in zip(chosen, items)])
    good = values >= 0.5
    allowed = []
    for threshold in [float('-inf')] + sorted(set(np.round(scores, 4).tolist())):
        refuse = ~(scores >= threshold)
        share = refuse[good].mean() if good.any() else 0.0
        kept = values[~refuse]
        print(f'min_score {threshold:7.4f}: refuses {refuse[good].sum()} of {good.sum()} good, '
              f'{refuse[~good].sum()} of {(~good).sum()} bad; median IoU of the rest '
              f'{np.median(kept) if len(kept) else float("nan"):.3f}')
        if share <= MAX_GOOD_REFUSED:
            allowed.append(threshold)
    print(f'scores of the chosen candidates: good {np.sort(scores[good]).round(3)}, bad '
          f'{np.sort(scores[~good]).round(3)}')
    print(f'chosen min_score: {max(allowed)} (refuses at most {MAX_GOOD_REFUSED:.0%} of the '
          'good training proposals)')


def ope_auc(tracker, video, init_box) -> float:
    """Success AUC (release mode) of one OPE run started from ``init_box`` on frame 0."""
    from siamsa_core.evaluation import evaluate_video

    boxes = [list(init_box)]
    for number, image in enumerate(video.frames()):
        if number == 0:
            tracker.init(image, init_box)
            continue
        boxes.append(list(tracker.update(image).box_xywh))
    return float(evaluate_video(video.gt_xywh, np.asarray(boxes), mode='release')['auc'])


def auc_report(root: str, split: str, items, config: ProposalConfig, tracker,
               refused_mask) -> None:
    """Print OPE AUC per video and the mean, from the true box and from the click's box (a
    refused click is tracked from the box it would have given, and marked)."""
    import siamsa_core
    from siamsa_core.runs.ope import release_init_box

    backend = tracker.backend
    dataset = UAMTDataset(os.path.join(root, split))
    from_box, from_click, kept = [], [], []
    for (_, name, index, image, truth, click), refuse in zip(items, refused_mask):
        if index != 0:
            print(f'  {name}: frame 0 has no truth box; OPE skipped')
            continue
        video = dataset.video(name)
        proposal = propose_box(image, click, tracker, config.replace(min_score=float('-inf')))
        from_box.append(ope_auc(siamsa_core.SiamSATracker(backend), video,
                                release_init_box(truth)))
        from_click.append(ope_auc(siamsa_core.SiamSATracker(backend), video, proposal))
        kept.append(not refuse)
        print(f'  {name:32s} AUC from box {from_box[-1]:.3f}  from click '
              f'{from_click[-1]:.3f}{"  (click refused)" if refuse else ""}', flush=True)
    from_box, from_click, kept = map(np.asarray, (from_box, from_click, kept))
    gap = from_box.mean() - from_click.mean()
    print(f'{split}: mean AUC from the true box {from_box.mean():.3f}, from a click '
          f'{from_click.mean():.3f} ({len(from_box)} videos; gap {gap:+.3f}, target <= 0.03)')
    if kept.any() and not kept.all():
        print(f'{split}: on the {kept.sum()} videos whose click is not refused: from the box '
              f'{from_box[kept].mean():.3f}, from the click {from_click[kept].mean():.3f} '
              f'(gap {from_box[kept].mean() - from_click[kept].mean():+.3f})')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--root', default=os.path.join('..', 'shared', 'datasets'))
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--noise-px', type=float, default=2.0)
    parser.add_argument('--tune', action='store_true')
    parser.add_argument('--auc-splits', default='val')
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--cache', default=os.path.join('results', 'click_tune_cache.pkl'),
                        help='--tune keeps the settled starts here (empty: not kept)')
    args = parser.parse_args()
    tracker = bundled_tracker(args.threads)
    if args.tune:
        tune(args.root, args.seed, args.noise_px, tracker, args.cache)
        return 0
    config = ProposalConfig()
    print(f'proposal settings: {config}')
    print(f'click = truth centre + N(0, {args.noise_px} px) per axis (seed {args.seed})')
    all_values, per_split, per_refused = [], {}, {}
    for split in SPLITS:
        items = first_frames(args.root, split, args.seed, args.noise_px)
        per_split[split] = items
        start = time.perf_counter()
        values, refuse = proposals(items, tracker, config)
        ms = (time.perf_counter() - start) * 1e3 / len(items)
        per_refused[split] = refuse
        all_values.append(values)
        print(f'{split:12s} {len(values):3d} first frames: IoU median {np.median(values):.3f} '
              f'mean {values.mean():.3f}, >= 0.5 in {np.mean(values >= 0.5):.0%} '
              f'({ms:.0f} ms a proposal on {cpu_name()}, 1 thread); refused '
              f'{refuse.sum()} (IoU >= 0.5 among them: {(values[refuse] >= 0.5).sum()})')
    values = np.concatenate(all_values)
    print(f'all          {len(values):3d} first frames: IoU median {np.median(values):.3f} '
          f'mean {values.mean():.3f} (target median >= 0.6)')
    for split in filter(None, args.auc_splits.split(',')):
        auc_report(args.root, split, per_split[split], config, tracker,
                   per_refused[split])
    return 0


if __name__ == '__main__':
    sys.exit(main())
