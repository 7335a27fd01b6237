#!/usr/bin/env python3
"""Write the bundled model's card from the files that measured it (nothing typed by hand).

Inputs: the training run folder (``log.json``: per-epoch loss, wall time, held-back validation),
the ``siamsa compare --json`` of ``datasets/val`` (SiamSA next to the peers) and any number of
``siamsa bench --json`` files (``scripts/backend_report.sh speed`` writes them). How the
bundled card was made (round 11 with its recorded tracker settings, 2026-12-22;
``--data-note`` is the paragraph under *Training data*; the inputs are kept in
``archive/effnet_skip2/card/``)::

    .venv/bin/siamsa compare --dataset ../shared/datasets/val --trackers siamsa,nano,vit,mil \
        --peers ../shared/peers --threads 1 --json runs/card/val_compare.json
    .venv/bin/siamsa export --out runs/card/onnx --int8 \
        --calibration-dataset ../shared/datasets/train --calibration-pairs 4 \
        --calibration-videos UAV123_10fps_bike1 UAVDT_S1606 other_Biker OTB_MotorRolling
    # per backend B and precision P (openvino fp32 / int8 / bf16, onnx fp32 / int8):
    .venv/bin/siamsa bench --steps 200 --threads 2 --dataset ../shared/datasets/val \
        --video UAV123_10fps_building4 --no-baseline --backend B --precision P \
        --onnx-dir runs/card/onnx --json runs/card/default_B_P.json
    .venv/bin/python scripts/model_card.py \
        --run archive/effnet_prior archive/effnet_shapes archive/effnet_skip2 \
        --checkpoint siamsa_core/weights/default.pt \
        --compare runs/card/val_compare.json --bench runs/card/default_*.json \
        --notes siamsa_core/weights/MODEL_CARD_NOTES.md \
        --recipe 'scripts/train_bundled.sh   # stage 3 ...' --data-note '...' \
        --out siamsa_core/weights/MODEL_CARD.md
"""

import argparse
import json
import os
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)


def _table(rows, header):
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
    lines += ['| ' + ' | '.join(str(c) for c in row) + ' |' for row in rows]
    return '\n'.join(lines)


def _freezing(optim) -> str:
    frozen = optim.get('frozen_layers') or []
    text = f'backbone parts frozen: {", ".join(frozen)}' if frozen else 'nothing frozen'
    if optim.get('freeze_backbone_bn'):
        text += ' (backbone batch norms frozen throughout)'
    if optim.get('unfreeze_epoch'):
        text += (f', from epoch {optim["unfreeze_epoch"]} {", ".join(optim["unfreeze_layers"])}'
                 f' train at {optim["unfreeze_lr_scale"]} x LR')
    return text


def _augmentation(aug) -> str:
    return (f'search shift {aug["search_shift"]} px, scale +-{aug["search_scale"]}, aspect '
            f'exp(+-{aug.get("pair_aspect", 0.0)}) on both crops and exp(+-'
            f'{aug.get("search_aspect", 0.0)}) on the search crop, mirror {aug.get("flip", 0.0)}'
            f', grey {aug["gray"]}, blur {aug["search_blur"]}, negatives {aug["negative"]}')


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--run', required=True, nargs='+',
                        help='training run folder(s) (log.json), in stage order')
    parser.add_argument('--checkpoint', required=True, help='the bundled checkpoint')
    parser.add_argument('--compare', required=True, help='siamsa compare --json of val')
    parser.add_argument('--bench', nargs='*', default=(), help='siamsa bench --json files')
    parser.add_argument('--stage-names', default='',
                        help='comma-separated labels of the --run stages (default 1,2,...)')
    parser.add_argument('--tried', nargs='*', default=(), metavar='LABEL=DIR',
                        help='training runs that continued from the shipped model but were not '
                        'shipped (their per-epoch log is listed)')
    parser.add_argument('--notes', default='', help='a markdown file appended as is')
    parser.add_argument('--recipe', default='scripts/train_bundled.sh',
                        help='the command that reproduces the model (shown in the card)')
    parser.add_argument('--data-note', default='',
                        help='a sentence on how the training folders were made')
    parser.add_argument('--out', required=True)
    args = parser.parse_args()

    import siamsa_core

    logs = []
    for run in args.run:
        with open(os.path.join(run, 'log.json'), encoding='utf-8') as handle:
            logs.append(json.load(handle))
    with open(args.compare, encoding='utf-8') as handle:
        compare = json.load(handle)
    from siamsa_core.config import backbone_spec

    model = siamsa_core.load_model(args.checkpoint)
    meta = model.checkpoint_metadata.get('provenance', {})
    spec = backbone_spec(model.config.backbone)
    pretrained = meta.get('pretrained') or {}
    config = logs[-1]['config']
    names = [n for n in args.stage_names.split(',') if n] or [str(n + 1) for n in range(len(logs))]
    if len(names) != len(logs):
        parser.error('--stage-names needs one label per --run folder')
    epochs = [dict(e, stage=names[n]) for n, log in enumerate(logs) for e in log['epochs']]
    wall_h = sum(e['seconds'] for e in epochs) / 3600
    params = sum(p.numel() for p in model.parameters())
    recorded = model.checkpoint_metadata.get('tracker_defaults') or {}
    tracker_text = f'the released `{model.config.variant}` preset'
    val_use = 'is never read in training or model selection.'
    if recorded:
        tracker_text += (', with ' + ', '.join(f'`{k}` {v}' for k, v in sorted(recorded.items()))
                         + ' recorded in the file (`tracker_defaults`: every tracker of it '
                         'starts from them)')
        val_use = ('is never read in training or in choosing the weights; the recorded tracker '
                   'settings were chosen on held-back data and then admitted by a val run under '
                   'a rule written before it ran (`docs/training.md`).')
    size_mb = os.path.getsize(args.checkpoint) / 2 ** 20

    out = ['# Model card: the bundled default SiamSA model', '',
           'Generated by `scripts/model_card.py` from the training log, `siamsa compare` and '
           '`siamsa bench` outputs; every figure below was measured, none typed in.', '',
           '## Model', '',
           f'- File: `siamsa_core/weights/{os.path.basename(args.checkpoint)}` '
           f'({size_mb:.2f} MB, {params:,} parameters).',
           f'- Architecture: SiamSA `{model.config.variant}` at width {config["width"]}: '
           f'{spec.description} (`{spec.name}`, channels {list(model.config.backbone_channels)}'
           f'), SE convolutions at scales {list(model.config.scales)}, SA-APN and PSAN heads '
           f'with {model.config.head_channels} channels. Tracker settings: {tracker_text}.',
           (f'- Backbone initialised from {pretrained["backbone_origin"]}: '
            f'`{pretrained["backbone_weights"]}` (SHA-256 '
            f'`{pretrained["backbone_weights_sha256"][:16]}...`), licence '
            f'{pretrained["backbone_licence"]}. The wheel is read at training start only; '
            'this checkpoint carries the backbone.' if pretrained else
            '- Trained from scratch (no pretrained backbone).'),
           f'- Trained in {len(logs)} stage(s) ({", ".join(names)}); this file is stage '
           f'{names[-1]}, epoch {meta.get("epoch")} of {config["epochs"]}, step '
           f'{meta.get("step")}.',
           '', '## Training data', '']
    for source in config['sources']:
        extra = ''
        if source.get('exclude_videos'):
            extra = f'; held back for validation: {", ".join(source["exclude_videos"])}'
        if source.get('reverse_shrinking'):
            extra += '; shrinking tracks also played backwards (approach data)'
        out.append(f'- `{source["kind"]}` `{os.path.relpath(source["root"], REPO)}` '
                   f'(weight {source["weight"]}, frame range {source["frame_range"]}{extra})')
    out += ['', f'{args.data_note} `datasets/val` {val_use}', '', '## Recipe', '', '```bash',
            args.recipe, '```', '']
    for n, log in zip(names, logs):
        stage = log['config']
        start = os.path.relpath(stage['init_checkpoint'], REPO) if stage.get(
            'init_checkpoint') else 'a seeded random model'
        out.append(f'- Stage {n}: {stage["epochs"]} epochs of {stage["pairs_per_epoch"]:,} '
                   f'pairs, batch {stage["batch_size"]}, from {start}; SGD (lr '
                   f'{stage["optim"]["base_lr"]} after {stage["optim"]["warmup_epochs"]} warm-up '
                   f'epoch(s), log decay to '
                   f'{stage["optim"]["end_lr"]}), {_freezing(stage["optim"])}; augmentation '
                   f'{_augmentation(stage["augment"])}; bf16 autocast '
                   f'{"on" if stage["bf16"] else "off"}, {stage["threads"]} torch thread(s), seed '
                   f'{stage["seed"]}.')
    out += ['', f'Wall time: {wall_h:.2f} h on this project\'s 2-core CPU (shared with other '
            'work), no GPU.', '',
            '## Training log (validation: held-back train videos, release-mode AUC)', '',
            _table([(e['stage'], e['epoch'], f'{e["loss"]:.3f}', f'{e["seconds"] / 60:.1f}',
                     f'{e["validation"]["auc"]:.3f}' if e.get('validation') else '-')
                    for e in epochs], ['stage', 'epoch', 'mean loss', 'minutes',
                                       'validation AUC']), '',
            ]
    if args.tried:
        rows = []
        for item in args.tried:
            label, sep, run = item.partition('=')
            if not sep:
                parser.error(f'--tried expects LABEL=DIR, got {item!r}')
            with open(os.path.join(run, 'log.json'), encoding='utf-8') as handle:
                tried = json.load(handle)
            optim = tried['config']['optim']
            aug = tried['config']['augment']
            what = (f'lr {optim["base_lr"]} to {optim["end_lr"]}, seed {tried["config"]["seed"]}'
                    f', negatives {aug["negative"]}, grey {aug["gray"]}, mirror '
                    f'{aug.get("flip", 0.0)}')
            rows += [(label, e['epoch'], f'{tried["config"]["epochs"]}', what,
                      f'{e["loss"]:.3f}', f'{e["seconds"] / 60:.1f}',
                      f'{e["validation"]["auc"]:.3f}' if e.get('validation') else '-')
                     for e in tried['epochs']]
        out += ['## Stages tried after it, not shipped (same held-back videos)', '',
                _table(rows, ['stage', 'epoch', 'of', 'settings', 'mean loss', 'minutes',
                              'validation AUC']), '']
    out += [f'## Accuracy on `datasets/val` ({compare["dataset"]}, {compare["mode"]} mode, '
            'one `siamsa compare` run)', '']
    rows = []
    for name, result in sorted(compare['trackers'].items(), key=lambda kv: -kv[1]['auc']):
        fps = result.get('speed', {}).get('fps')
        rows.append((name, f'{result["auc"]:.3f}', f'{result["p20"]:.3f}',
                     f'{result["np20"]:.3f}', f'{result["np_auc"]:.3f}',
                     f'{fps:.1f}' if fps else '-'))
    out += [_table(rows, ['tracker', 'AUC', 'P@20', 'NP@0.2', 'NP-AUC', 'frames/s']), '']
    siamsa_rows = [n for n in compare['trackers'] if n.startswith('siamsa')]
    if siamsa_rows:
        videos = compare['trackers'][siamsa_rows[0]]['videos']
        out += ['Per video (SiamSA AUC): ' + ', '.join(
            f'{v} {r["auc"]:.3f}' for v, r in sorted(videos.items())) + '.', '']
    if args.bench:
        out += ['## Speed (`siamsa bench`, tracker step = crop + network + post-processing)', '']
        rows = []
        for path in args.bench:
            with open(path, encoding='utf-8') as handle:
                bench = json.load(handle)
            rows.append((bench.get('backend', os.path.basename(path)),
                         f'{bench["ms_p50"]:.1f}', f'{bench["ms_p90"]:.1f}',
                         f'{bench["ms_p99"]:.1f}', f'{bench["fps"]:.0f}',
                         f'{bench["frame_size"][0]}x{bench["frame_size"][1]}',
                         bench.get('torch_threads', '-'),
                         # Reports before 2026-12-19 named only the architecture ('cpu').
                         bench.get('cpu_model', bench.get('cpu', '-'))))
        out += [_table(rows, ['path', 'p50 ms', 'p90 ms', 'p99 ms', 'FPS', 'frames',
                              'threads', 'CPU']), '']
    if args.notes:
        with open(args.notes, encoding='utf-8') as handle:
            out += [handle.read().rstrip(), '']
    with open(args.out, 'w', encoding='utf-8') as handle:
        handle.write('\n'.join(out))
    print(f'wrote {args.out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
