"""The bundled default model: loads, is small, documented, and really tracks."""

import dataclasses
import os

import numpy as np
import pytest
import torch

import siamsa_core
from siamsa_core.network.checkpoint import BUNDLED_WEIGHTS, default_checkpoint
from siamsa_core.datasets import UAMTDataset, read_image_bgr
from siamsa_core.errors import ConfigError
from siamsa_core.evaluation import evaluate_video
from siamsa_core.runs.ope import release_init_box
from test.conftest import VAL_DATASET

CARD = os.path.join(os.path.dirname(BUNDLED_WEIGHTS), 'MODEL_CARD.md')


def test_default_weights_are_bundled_small_and_documented():
    assert os.path.getsize(BUNDLED_WEIGHTS) <= 20 * 2 ** 20
    model = siamsa_core.load_model(BUNDLED_WEIGHTS)
    # The pretrained-backbone model of the accuracy issue (MODEL_CARD.md).
    assert model.config == dataclasses.replace(
        siamsa_core.ModelConfig.preset('iros22', 0.125,
                                       backbone='efficientnet_lite0_s4s16_skip2'),
        correlation_prior=True, head_logit_weight=0.7)
    # The tracker settings chosen on held-back training videos and checked once on val
    # (docs/training.md), recorded so every tracker of the file starts from them.
    assert model.checkpoint_metadata['tracker_defaults'] == {'size_calibration': 0.5,
                                                             'size_calibration_fade': 0.7}
    provenance = model.checkpoint_metadata['provenance']
    assert provenance['source_layout'] == 'trained'
    assert provenance['pretrained']['backbone_licence'].startswith('Apache-2.0')
    sources = provenance['training_config']['sources']
    assert all(os.path.basename(os.path.normpath(s['root'])) != 'val' for s in sources)
    with open(CARD, encoding='utf-8') as handle:
        card = handle.read()
    for needed in ('datasets/val', 'nano', 'scripts/train_bundled.sh', 'Wall time',
                   'Apache-2.0', 'held-back'):
        assert needed in card


def test_the_environment_variable_replaces_the_default(monkeypatch, tmp_path):
    monkeypatch.delenv('SIAMSA_DEFAULT_WEIGHTS', raising=False)
    assert default_checkpoint() == BUNDLED_WEIGHTS
    monkeypatch.setenv('SIAMSA_DEFAULT_WEIGHTS', str(tmp_path / 'other.pt'))
    with pytest.raises(ConfigError, match='other.pt does not exist: do this'):
        default_checkpoint('do this')
    (tmp_path / 'other.pt').write_bytes(b'')
    assert default_checkpoint() == str(tmp_path / 'other.pt')


# Floors a little under what this test measures, which is what the model card reports for these
# val videos (torch fp32 with the recorded tracker settings, release mode): VOT_ball1 0.733,
# DTB70_MountainBike6 0.560 (measured 0.7333 / 0.5597 here at 2 threads, AMD EPYC, 2026-12-24).
@pytest.mark.parametrize('video,minimum_auc', [('VOT_ball1', 0.70), ('DTB70_MountainBike6', 0.53)])
def test_default_model_tracks_real_sequences(video, minimum_auc):
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        clip = UAMTDataset(VAL_DATASET, [video]).video(video)
        tracker = siamsa_core.SiamSATracker(siamsa_core.load_model(BUNDLED_WEIGHTS))
        boxes = [release_init_box(clip.gt_xywh[0])]
        tracker.init(read_image_bgr(clip.frame_paths[0]), boxes[0])
        boxes += [tracker.update(read_image_bgr(p)).box_xywh for p in clip.frame_paths[1:]]
    finally:
        torch.set_num_threads(threads)
    auc = evaluate_video(clip.gt_xywh, np.asarray(boxes), mode='release')['auc']
    assert auc >= minimum_auc, auc
