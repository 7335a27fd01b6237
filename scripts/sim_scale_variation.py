#!/usr/bin/env python3
"""Scale variation of simulated approaches against UAV123@10fps: the paper's SV histogram.

Renders ``--count`` default-profile approaches (seeds ``--first-seed`` ...), computes the SV
profile (``|log2 area_t / area_1|`` per frame, SV when > 1) of them and of a reference dataset
(default: the UAV123@10fps sequences of ``../shared/datasets/val``), prints both and writes an
overlaid histogram PNG::

    .venv/bin/python scripts/sim_scale_variation.py --out results/sim_sv
"""

import argparse
import json
import os
import sys
import tempfile

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--count', type=int, default=10, help='simulated approaches')
    parser.add_argument('--first-seed', type=int, default=500)
    parser.add_argument('--frames', type=int, default=80)
    parser.add_argument('--reference',
                        default=os.path.join(REPO, '..', 'shared', 'datasets', 'val'))
    parser.add_argument('--reference-prefix', default='UAV123_10fps_',
                        help='only reference videos whose name starts with this')
    parser.add_argument('--out', default=os.path.join(REPO, 'results', 'sim_sv'))
    args = parser.parse_args()

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    from siamsa_core.datasets import UAMTDataset
    from siamsa_core.evaluation.benchmark import scale_variation_profile
    from siamsa_core.sim import ApproachConfig, export_uamt, render_approach

    os.makedirs(args.out, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix='siamsa_sv_') as root:
        for seed in range(args.first_seed, args.first_seed + args.count):
            config = ApproachConfig(frames=args.frames, seed=seed)
            export_uamt(render_approach(config), config, root, f'approach_{seed}')
            print(f'rendered approach_{seed}', flush=True)
        sim = scale_variation_profile(UAMTDataset(root))
    names = [n for n in UAMTDataset(args.reference).video_names
             if n.startswith(args.reference_prefix)]
    ref = scale_variation_profile(UAMTDataset(args.reference, names))
    reference = os.path.basename(os.path.normpath(args.reference))
    rows = [('simulated approaches', sim), (f'{args.reference_prefix}* of {reference}', ref)]
    for label, profile in rows:
        print(f'{label:<40} frames {profile["frames"]:5d}  SV frames '
              f'{profile["sv_percent"]:5.1f} %  beyond |log2 R| = {profile["bin_edges"][-1]}: '
              f'{profile["beyond_percent"]:5.1f} %')
    edges = np.asarray(sim['bin_edges'])
    width = np.diff(edges).mean() / 2.4
    figure, axis = plt.subplots(figsize=(7, 3.5))
    for offset, (label, profile) in zip((-0.5, 0.5), rows):
        axis.bar(edges[:-1] + np.diff(edges) / 2 + offset * width, profile['percent'], width,
                 label=f'{label} (SV {profile["sv_percent"]:.1f} %, beyond '
                       f'{profile["bin_edges"][-1]}: {profile["beyond_percent"]:.1f} %)')
    axis.set_xlabel('|log2 (area_t / area_1)|')
    axis.set_ylabel('% of frames')
    axis.set_title('Scale variation: simulated UAM approaches vs UAV123@10fps')
    axis.legend(fontsize=8)
    figure.tight_layout()
    figure.savefig(os.path.join(args.out, 'sv_histogram.png'), dpi=120)
    with open(os.path.join(args.out, 'sv_profiles.json'), 'w', encoding='utf-8') as handle:
        json.dump({'simulated': sim, 'reference': ref, 'reference_videos': names,
                   'seeds': [args.first_seed, args.first_seed + args.count - 1]}, handle,
                  indent=2)
    print(f'wrote {args.out}/sv_histogram.png and sv_profiles.json')
    return 0


if __name__ == '__main__':
    sys.exit(main())
