#!/usr/bin/env python3
"""Which part of a model loses accuracy under bf16: one part at a time in bfloat16 autocast.

The template is cut from the first frame of a held-back training video, search crops around
the truth of every n-th later frame (the tracker's context, a small offset). Each row runs one
part (or all) under torch's bf16 autocast and the rest in fp32, and prints the mean over the
crops of ``max |out - out_fp32| / max |out_fp32|`` per network output. ``datasets/val`` is not
read. Parts: ``stem`` (EfficientNet's first conv), ``block0`` .. ``blockN``, ``neck``, ``apn``,
``psan``, ``prior``, ``template_heads`` (the template kernels), ``all``.

    .venv/bin/python scripts/bf16_sensitivity.py --checkpoint siamsa_core/weights/default.pt \
        --video ../shared/datasets/train/data_seq/UAV123_10fps_car10
"""

import argparse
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


def _run(model, template, searches, parts):
    """Outputs per search crop with ``parts`` under bf16 autocast, the rest in fp32."""
    import torch
    import torch.nn.functional as F
    from siamsa_core.network.efficientnet import INPUT_MEAN, INPUT_STD
    from siamsa_core.network.model import TemplateFeatures, _add_foreground

    def bf16(part):
        return torch.autocast('cpu', dtype=torch.bfloat16,
                              enabled=part in parts or 'all' in parts)

    def backbone(crop, cells):
        net, features = model.backbone, model.backbone.features
        with bf16('stem'):
            x = (crop - INPUT_MEAN) / INPUT_STD
            x = F.relu6(features.stem_bn(features.stem_conv(x, features.stem_conv.weight.flip(1))))
        for index, block in enumerate(features.blocks):
            with bf16(f'block{index}'):
                x = block(x.float())
        conv, norm, relu = net.neck4
        with bf16('neck'):
            x = norm(conv(x.float()))
            if net.upsample > 1:
                x = F.interpolate(x, scale_factor=float(net.upsample), mode='bilinear',
                                  align_corners=False)
            start = (int(x.shape[-1]) - cells) // 2
            f4 = relu(x[:, :, start:start + cells, start:start + cells])
            f5 = net.neck5(f4)
        return f4.float(), f5.float()

    outputs = []
    with torch.no_grad():
        z4, z5 = backbone(torch.from_numpy(template), model.template_cells)
        with bf16('template_heads'):
            kernels = model.apn.template_kernel(z5), model.psan.template_kernel(z5)
        features = TemplateFeatures(z4, *(k.float() for k in kernels))
        for crop in searches:
            x4, x5 = backbone(torch.from_numpy(crop), model.search_cells)
            with bf16('apn'):
                shape, apn = model.apn(x4, x5, features.z4, features.apn_kernel)
            with bf16('psan'):
                out = model.psan(x5, features.psan_kernel, apn.float())
            out = {k: v.float() for k, v in out.items()}
            out['shape'] = shape.float()
            if model.prior is not None:
                with bf16('prior'):
                    prior = model.prior(x4, features.z4).float()
                weight = model.config.head_logit_weight
                out['cls1'] = _add_foreground(out['cls1'], prior, weight)
                out['cls2'] = _add_foreground(out['cls2'], prior, weight)
                out['cls3'] = out['cls3'] * weight
            outputs.append({k: out[k].numpy() for k in OUTPUTS})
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
    rows = [('all',), ('stem',), *[(b,) for b in blocks], ('neck',), ('template_heads',),
            ('apn',), ('psan',), ('prior',), ('stem', 'block0'), tuple(blocks[1:])]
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
