#!/usr/bin/env python3
"""Which part of a model loses accuracy under bf16: one part at a time in bfloat16 autocast.

The template is cut from the first frame of a held-back training video, search crops around
the truth of every n-th later frame (the tracker's context, a small offset). Each row runs one
part (or all) under torch's bf16 autocast and the rest in fp32, and prints the mean over the
crops of ``max |out - out_fp32| / max |out_fp32|`` per network output. ``datasets/val`` is not
read. Parts: ``stem`` (EfficientNet's first conv), ``block0`` .. ``blockN``, ``neck``, ``apn``,
``skip`` (the stage-2 skip conv, where the backbone has one), ``psan``, ``prior``,
``template_heads`` (the template kernels), ``all``. The model's own forward runs; each part's
modules are wrapped for the row, so the figures follow whatever the backbone computes.

    .venv/bin/python scripts/bf16_sensitivity.py --checkpoint siamsa_core/weights/default.pt \
        --video ../shared/datasets/train/data_seq/UAV123_10fps_car10
"""

import argparse
import contextlib
import glob
import os
import sys

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

OUTPUTS = ('cls1', 'cls2', 'cls3', 'loc', 'shape')


def _crops(video_dir, every):
    """Template ``(1, 3, 127, 127)`` and search crops ``(1, 3, 287, 287)``, float32 BGR."""
    from siamsa_core.geometry import context_size
    from siamsa_core.tracking.crop import crop_in_format

    anno = os.path.join(os.path.dirname(os.path.dirname(video_dir.rstrip('/'))), 'anno',
                        os.path.basename(video_dir.rstrip('/')) + '.txt')
    truth = np.loadtxt(anno, delimiter=',', ndmin=2)
    frames = sorted(glob.glob(os.path.join(video_dir, '*.jpg')))
    first = cv2.imread(frames[0])
    x, y, w, h = truth[0]
    s_z = context_size(w, h)
    pad = first.mean(axis=(0, 1))
    template = crop_in_format(first, (x + (w - 1) / 2, y + (h - 1) / 2), 127, round(s_z), pad)
    searches = []
    for index in range(every, len(frames), every):
        x, y, w, h = truth[index]
        if not np.all(np.isfinite(truth[index])):
            continue
        centre = (x + (w - 1) / 2 + 5, y + (h - 1) / 2 - 3)
        searches.append(crop_in_format(cv2.imread(frames[index]), centre, 287,
                                       round(context_size(w, h) * 287 / 127), pad))
    return template, searches


def _part_calls(model):
    """Part name -> ``(object, method name)`` pairs whose calls that part covers.

    The model's own forward runs (whatever its backbone computes, the stage-2 skip included);
    a part's methods run under bf16 autocast and hand fp32 back, as the rest runs in fp32.
    """
    net = model.backbone
    features = net.features
    conv, norm, relu = net.neck4
    parts = {'stem': [(features.stem_conv, 'forward'), (features.stem_bn, 'forward')]}
    parts.update({f'block{i}': [(block, 'forward')] for i, block in enumerate(features.blocks)})
    parts['neck'] = [(m, 'forward') for m in (conv, norm, relu, net.neck5)]
    if getattr(net, 'skip', None) is not None:
        parts['skip'] = [(net.skip, 'forward')]
    parts['template_heads'] = [(model.apn, 'template_kernel'), (model.psan, 'template_kernel')]
    parts['apn'] = [(model.apn, 'forward')]
    parts['psan'] = [(model.psan, 'forward')]
    if model.prior is not None:
        parts['prior'] = [(model.prior, 'forward')]
    return parts


def _as_fp32(value):
    """``value`` with every tensor in it (tuples, lists, dicts) cast to float32."""
    import torch

    if isinstance(value, torch.Tensor):
        return value.float()
    if isinstance(value, (tuple, list)):
        return type(value)(_as_fp32(v) for v in value)
    if isinstance(value, dict):
        return {k: _as_fp32(v) for k, v in value.items()}
    return value


@contextlib.contextmanager
def _in_bf16(calls):
    """While inside, each ``(object, method)`` of ``calls`` runs under bf16 autocast."""
    import torch

    def wrapped(method):
        def call(*args, **kwargs):
            with torch.autocast('cpu', dtype=torch.bfloat16):
                return _as_fp32(method(*args, **kwargs))
        return call

    for owner, name in calls:
        setattr(owner, name, wrapped(getattr(owner, name)))
    try:
        yield
    finally:
        for owner, name in calls:
            delattr(owner, name)  # the class's method again


def _run(model, template, searches, parts):
    """Outputs per search crop with ``parts`` under bf16 autocast, the rest in fp32."""
    import torch

    table = _part_calls(model)
    calls = [call for part in parts if part != 'all' for call in table[part]]
    outputs = []
    with torch.no_grad(), _in_bf16(calls), torch.autocast('cpu', dtype=torch.bfloat16,
                                                          enabled='all' in parts):
        features = model.template(torch.from_numpy(template))
        for crop in searches:
            out = model.track(torch.from_numpy(crop), features)
            outputs.append({k: out[k].float().numpy() for k in OUTPUTS})
    return outputs


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--checkpoint', default='siamsa_core/weights/default.pt',
                        help='an EfficientNet-backbone checkpoint')
    parser.add_argument('--video', required=True, help='a UAMT-layout data_seq/<video> folder')
    parser.add_argument('--every', type=int, default=6, help='search crop every n-th frame')
    args = parser.parse_args()
    import torch
    from siamsa_core.network.checkpoint import load_model

    torch.set_num_threads(1)
    model = load_model(args.checkpoint)
    if not hasattr(model.backbone, 'features'):
        print(f'{args.checkpoint}: not an EfficientNet backbone', file=sys.stderr)
        return 2
    template, searches = _crops(args.video, args.every)
    reference = _run(model, template, searches, ())
    blocks = [f'block{i}' for i in range(len(model.backbone.features.blocks))]
    known = _part_calls(model)
    rows = [('all',), ('stem',), *[(b,) for b in blocks],
            *[(p,) for p in ('neck', 'skip', 'template_heads', 'apn', 'psan', 'prior')
              if p in known], ('stem', 'block0'), tuple(blocks[1:])]
    print(f'{len(searches)} search crops; mean over crops of max |bf16 - fp32| / max |fp32|')
    print(f'{"bf16 part":24s} ' + ' '.join(f'{o:>7s}' for o in OUTPUTS))
    for parts in rows:
        run = _run(model, template, searches, parts)
        errors = [np.mean([np.abs(a[o] - b[o]).max() / (np.abs(b[o]).max() + 1e-9)
                           for a, b in zip(run, reference)]) for o in OUTPUTS]
        name = '+'.join(parts) if len(parts) < 4 else f'{parts[0]}..{parts[-1]}'
        print(f'{name:24s} ' + ' '.join(f'{e:7.4f}' for e in errors), flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
