"""AUC on held-back training videos with each ``TrackerConfig.size_source`` (never val).

Tracks the five train videos that model selection holds back (the ``validation`` videos of the
training configs) with a checkpoint (default: the bundled model), once per size source, and
prints the mean success AUC (release mode) and the per-video AUCs. It answers whether the
optical-flow scale, made for rigid targets on an approach, is fit for general tracking.

    python scripts/heldback_size_source.py [--checkpoint F] [--sources network,flow]
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# The recipe of the bundled model: its ``validation`` videos are the held-back ones.
BUNDLED_RECIPE = os.path.join(REPO, 'configs', 'train_effnet_shapes.json')


def held_back_videos(config_path: str = BUNDLED_RECIPE) -> str:
    """The ``validation`` videos of a training config, comma-separated."""
    import json

    with open(config_path, encoding='utf-8') as handle:
        return ','.join(json.load(handle)['validation']['videos'])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--checkpoint', help='default: the bundled model')
    parser.add_argument('--dataset', default='../shared/datasets/train')
    parser.add_argument('--videos', default=held_back_videos(),
                        help='default: the validation videos of configs/train_effnet_shapes.json')
    parser.add_argument('--sources', default='network,flow')
    args = parser.parse_args()

    import siamsa_core
    from siamsa_core import SiamSATracker
    from siamsa_core.datasets import UAMTDataset
    from siamsa_core.network.checkpoint import default_checkpoint
    from siamsa_core.runs.ope import video_aucs
    from siamsa_core.runtime import configure_threads
    from siamsa_core.tracking.backend import model_tracker_config

    configure_threads(1)
    model = siamsa_core.load_model(args.checkpoint or default_checkpoint('no bundled model'))
    dataset = UAMTDataset(args.dataset)
    for source in args.sources.split(','):
        config = model_tracker_config(model, size_source=source)
        aucs = video_aucs(lambda: SiamSATracker(model, config), dataset,
                          args.videos.split(','))
        per_video = ', '.join(f'{name} {auc:.3f}' for name, auc in aucs.items())
        print(f'size_source {source}: mean AUC {np.mean(list(aucs.values())):.3f} '
              f'({per_video})', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
