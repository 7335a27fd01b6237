#!/usr/bin/env python3
"""Pick the epoch and ``head_logit_weight`` of a correlation-prior run on held-back data only.

Each candidate (epoch checkpoint x head weight) tracks the run's held-back training videos (the
``validation`` videos of its config, never trained on) and held-back simulated approaches
(``scripts/train_recipe.sh render runs/data/sim_select 3000 6 photo``); one line per candidate
with both AUCs and their mean, best last. ``datasets/val`` is never read.

    .venv/bin/python scripts/select_prior.py runs/effnet_prior --epochs 3-8 \
        --weights 0,0.3,1 --sims runs/data/sim_select --json results/select_prior.json

``--backend openvino`` scores each candidate through its exported graphs (the shipped model:
54 s instead of about 3 min, the same 0.520 / 0.661 as torch on the five videos and the 24
approaches of ``runs/data/sim_select24``).
"""

import argparse
import dataclasses
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _epochs(text):
    first, _, last = text.partition('-')
    return list(range(int(first), int(last or first) + 1))


def _ope_auc(model, dataset, names):
    import siamsa_core
    from siamsa_core.runs.ope import video_aucs

    aucs = video_aucs(lambda: siamsa_core.SiamSATracker(model), dataset, names)
    return float(np.mean(list(aucs.values()))), aucs


def _step_iou(model, dataset, names):
    """Mean over the frames of ``names`` of the one-step IoU from the truth."""
    import siamsa_core
    from siamsa_core.runs.ope import step_ious_from_truth

    ious = np.concatenate([step_ious_from_truth(siamsa_core.SiamSATracker(model),
                                                dataset.video(name)) for name in names])
    return float(np.mean(ious))


RANKINGS = ('ope', 'step', 'both')


def _openvino(model, threads):
    """``model`` exported to a temporary folder and compiled by OpenVINO at fp32."""
    from siamsa_core.deploy.builder import build_backend

    return build_backend(model.eval(), 'openvino', 'fp32', num_threads=threads)


def _extra_videos(text, run_config):
    """``ROOT=VIDEO,VIDEO``: held-back tracks of another training root, checked to be left out
    of every source of the run that reads that root (a leak would make the figure a training
    score)."""
    root, _, names = text.partition('=')
    videos = [n for n in names.split(',') if n]
    if not videos:
        raise SystemExit(f'--extra {text}: give ROOT=VIDEO[,VIDEO...]')
    root = os.path.realpath(root)
    for source in run_config['sources']:
        if os.path.realpath(source['root']) == root:
            missing = sorted(set(videos) - set(source.get('exclude_videos') or ()))
            if missing:
                raise SystemExit(f'--extra: the run trains on {missing} ({source["kind"]} '
                                 f'source of {source["root"]}); they are not held back')
    return root, videos


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('run', help='training run folder (config.json, epoch_NNN.pt)')
    parser.add_argument('--epochs', type=_epochs, help='e.g. 3-8')
    parser.add_argument('--checkpoints', nargs='+',
                        help='score these files instead of the run\'s epochs (e.g. weight '
                        'averages); the run gives the held-back videos')
    parser.add_argument('--weights', default='0,0.3,1', help='head_logit_weight values')
    parser.add_argument('--sims', required=True, help='held-back simulated approaches (UAMT)')
    parser.add_argument('--threads', type=int, default=1)
    parser.add_argument('--backend', choices=('torch', 'openvino'), default='torch',
                        help='openvino: each candidate exported to a temporary folder and run '
                        'by OpenVINO fp32 (about 3x faster here; outputs within 1e-4 of '
                        "torch's, so a chaotic track can end differently: compare candidates "
                        'scored with the same backend)')
    parser.add_argument('--extra', metavar='ROOT=VIDEO,VIDEO',
                        help='a third held-back set: these tracks of a UAMT root, which the '
                        "run's sources must exclude (exclude_videos); the mean is then over "
                        'three AUCs')
    parser.add_argument('--json', help='write every candidate here')
    parser.add_argument('--rank-by', choices=RANKINGS, default='ope',
                        help="ope: mean of the success AUCs (default); step: mean of the "
                        "one-step IoUs from the truth of the same sets "
                        "(runs.ope.step_ious_from_truth: no drift, so lower variance, but "
                        "blind to robustness); both: the mean of the two. step and both also "
                        "compute the one-step IoUs")
    parser.add_argument('--write-best', metavar='OUT.pt',
                        help='write the best candidate here (its checkpoint with its '
                        'head_logit_weight)')
    args = parser.parse_args()
    if not (args.epochs or args.checkpoints):
        parser.error('give --epochs or --checkpoints')
    import torch
    from siamsa_core.datasets import UAMTDataset
    from siamsa_core.network.checkpoint import load_model

    torch.set_num_threads(args.threads)
    with open(os.path.join(args.run, 'config.json'), encoding='utf-8') as handle:
        run_config = json.load(handle)
    validation = run_config['validation']
    videos = UAMTDataset(validation['root'], list(validation['videos']))
    sims = UAMTDataset(args.sims)
    extra = UAMTDataset(*_extra_videos(args.extra, run_config)) if args.extra else None
    rows = []
    candidates = ([(0, path) for path in args.checkpoints] if args.checkpoints else
                  [(e, os.path.join(args.run, f'epoch_{e:03d}.pt')) for e in args.epochs])
    for epoch, path in candidates:
        for weight in (float(w) for w in args.weights.split(',')):
            model = load_model(path)
            model.config = dataclasses.replace(model.config, head_logit_weight=weight)
            if args.backend == 'openvino':
                model = _openvino(model, args.threads)
            real, per_video = _ope_auc(model, videos, videos.video_names)
            sim, per_sim = _ope_auc(model, sims, sims.video_names)
            row = {'checkpoint': path, 'epoch': epoch, 'head_logit_weight': weight,
                   'videos_auc': real, 'sims_auc': sim, 'mean': (real + sim) / 2,
                   'per_video': per_video, 'per_sim': per_sim}
            line = (f'{os.path.basename(path)}  weight {weight:4.2f}  held-back videos '
                    f'{real:.3f}  sim approaches {sim:.3f}')
            if extra is not None:
                row['extra_auc'], row['per_extra'] = _ope_auc(model, extra, extra.video_names)
                row['mean'] = (real + sim + row['extra_auc']) / 3
                line += f'  extra tracks {row["extra_auc"]:.3f}'
            line += f'  mean {row["mean"]:.3f}'
            if args.rank_by != 'ope':
                sets = {'videos': videos, 'sims': sims, **({'extra': extra} if extra else {})}
                steps = {key: _step_iou(model, data, data.video_names)
                         for key, data in sets.items()}
                row.update({f'{key}_step_iou': value for key, value in steps.items()})
                row['step_mean'] = float(np.mean(list(steps.values())))
                line += ('  one-step IoU ' + ' '.join(f'{k} {v:.3f}' for k, v in steps.items())
                         + f' mean {row["step_mean"]:.3f}')
            if args.rank_by == 'ope':
                row['rank'] = row['mean']
            elif args.rank_by == 'step':
                row['rank'] = row['step_mean']
            else:
                row['rank'] = (row['mean'] + row['step_mean']) / 2
            rows.append(row)
            print(line, flush=True)
    best = max(rows, key=lambda r: r['rank'])
    print(f'best by {args.rank_by}: {os.path.basename(best["checkpoint"])} weight '
          f'{best["head_logit_weight"]:g} ({best["rank"]:.3f})')
    if args.json:
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, 'w', encoding='utf-8') as handle:
            json.dump({'candidates': rows, 'best': best}, handle, indent=2)
    if args.write_best:
        from siamsa_core.network.checkpoint import save_derived_checkpoint

        save_derived_checkpoint(
            load_model(best['checkpoint']), args.write_best, 'selected_by',
            f'scripts/select_prior.py: {os.path.basename(best["checkpoint"])} at '
            f'head_logit_weight {best["head_logit_weight"]:g}, held-back videos '
            f'{best["videos_auc"]:.3f}, simulated approaches {best["sims_auc"]:.3f}',
            head_logit_weight=best['head_logit_weight'])
        print(f'wrote {args.write_best}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
