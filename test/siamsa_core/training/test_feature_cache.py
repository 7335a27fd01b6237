"""A fixed pair pool with cached frozen-backbone features trains as the same pool without it."""

import csv
import os

import pytest
import torch

from siamsa_core.errors import ConfigError
from siamsa_core.network.efficientnet import EfficientNetLiteFeatures
from siamsa_core.training import pairs
from siamsa_core.training.config import config_from_dict
from siamsa_core.training.engine import Trainer
from siamsa_core.training.feature_cache import PoolIndexSampler, pool_order
from test.conftest import SHARED

TRAIN = os.path.join(SHARED, 'datasets', 'train')


def _config(out_dir, **overrides):
    data = {'preset': 'smoke', 'progress': False, 'output_dir': str(out_dir),
            'backbone': 'efficientnet_lite0', 'width': 0.125, 'epochs': 3,
            'pairs_per_epoch': 8, 'batch_size': 4, 'pair_pool': 8,
            'optim': {'frozen_layers': ['features'], 'freeze_backbone_bn': True,
                      'warmup_epochs': 0},
            'sources': [{'kind': 'uamt', 'root': TRAIN, 'frame_range': 10,
                         'videos': ['UAVDT_S0601', 'UAV123_10fps_truck2']}]}
    data.update(overrides)
    return config_from_dict(data)


def _losses(out_dir):
    with open(os.path.join(out_dir, 'steps.csv'), newline='') as handle:
        return [(int(r['epoch']), float(r['total']), float(r['seconds']))
                for r in csv.DictReader(handle)]


@pytest.fixture(autouse=True)
def _one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_cached_epochs_read_no_image_run_no_frozen_stage_and_match_the_uncached_pool(
        tmp_path, monkeypatch):
    plain = Trainer(_config(tmp_path / 'plain'), log=lambda m: None)
    plain.run()
    plain.close()
    reads, stages = [], []
    read = pairs.read_image_bgr
    monkeypatch.setattr(pairs, 'read_image_bgr', lambda p: reads.append(p) or read(p))
    forward = EfficientNetLiteFeatures.forward
    monkeypatch.setattr(EfficientNetLiteFeatures, 'forward',
                        lambda self, x: stages.append(x.shape[0]) or forward(self, x))
    cached = Trainer(_config(tmp_path / 'cached', feature_cache=True), log=lambda m: None)
    epoch_reads = []
    for epoch in (1, 2, 3):
        before = (len(reads), len(stages))
        cached.run(stop_after_epoch=epoch)
        epoch_reads.append((len(reads) - before[0], len(stages) - before[1]))
    assert cached.cache.pairs == 8
    cached.close()
    assert epoch_reads[0][0] == 16 and epoch_reads[0][1] == 4  # 8 pairs, 2 steps x 2 crops
    assert epoch_reads[1] == (0, 0) and epoch_reads[2] == (0, 0)
    a, b = _losses(tmp_path / 'plain'), _losses(tmp_path / 'cached')
    assert [r[0] for r in a] == [r[0] for r in b] == [1, 1, 2, 2, 3, 3]
    # the same pairs in the same order; the cache stores float16 maps
    for (_, loss_a, _), (_, loss_b, _) in zip(a, b):
        assert loss_b == pytest.approx(loss_a, rel=2e-2, abs=2e-3)
    print('s/step plain', [round(r[2], 3) for r in a], 'cached', [round(r[2], 3) for r in b])
    # the module's own forward is back and the checkpoint keys are the model's
    assert 'forward' not in cached.model.backbone.features.__dict__
    state = torch.load(tmp_path / 'cached' / 'epoch_003.pt', weights_only=False)
    assert not any('cache' in k for k in state['state_dict'])


def test_pool_order_changes_by_epoch_and_covers_the_pool():
    first, second = pool_order(3, 0, 12), pool_order(3, 1, 12)
    assert sorted(first) == list(range(12)) and list(first) != list(second)
    sampler = PoolIndexSampler(first, 3, 4, 0, 1)
    assert sorted(sampler) == list(range(12)) and len(sampler) == 12
    two = [PoolIndexSampler(first, 3, 4, r, 2) for r in (0, 1)]
    assert sorted(list(two[0]) + list(two[1])) == list(range(12))


def test_feature_cache_settings_are_checked(tmp_path):
    with pytest.raises(ConfigError, match='pair_pool = pairs_per_epoch'):
        _config(tmp_path, feature_cache=True, pair_pool=6)
    with pytest.raises(ConfigError, match='pair_pool must be'):
        _config(tmp_path, pair_pool=-1)
    with pytest.raises(ConfigError, match='frozen'):
        Trainer(_config(tmp_path, feature_cache=True,
                        optim={'frozen_layers': ['features.blocks.0'], 'warmup_epochs': 0}),
                log=lambda m: None)
    with pytest.raises(ConfigError, match='EfficientNet'):
        Trainer(_config(tmp_path, feature_cache=True, backbone='alexnet',
                        optim={'frozen_layers': ['layer1'], 'warmup_epochs': 0}),
                log=lambda m: None)
