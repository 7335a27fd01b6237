"""Tracker hyper-parameter grid search: scores match the OPE harness, grid handling, CLI."""

import json

import numpy as np
import pytest

import siamsa_core
from siamsa_core.network.checkpoint import BUNDLED_WEIGHTS
from siamsa_core.datasets import UAMTDataset
from siamsa_core.errors import ConfigError
from siamsa_core.evaluation import evaluate_video
from siamsa_core.runs.ope import track_video
from siamsa_core.runs.tuning import Clip, load_clips, track_clip, tune_tracker
from test.conftest import VAL_DATASET
from test.siamsa_core.cli.test_cli import siamsa

VIDEO = 'VOT_ball1'
FRAMES = 25


@pytest.fixture(scope='module')
def model():
    return siamsa_core.load_model(BUNDLED_WEIGHTS)


@pytest.fixture(scope='module')
def clips():
    return load_clips(UAMTDataset(VAL_DATASET, [VIDEO]), max_frames=FRAMES)


def test_a_grid_point_scores_what_the_harness_measures(model, clips):
    base = siamsa_core.TrackerConfig.preset('iros22')
    results = tune_tracker(model, base, clips, {'window_influence': [0.3, base.window_influence]})
    assert len(results) == 2 and results[0].mean_auc >= results[1].mean_auc
    release = next(r for r in results if r.settings['window_influence'] == base.window_influence)
    assert release.settings == {'penalty_k': base.penalty_k, 'window_influence': 0.44,
                                'lr': base.lr}

    video = UAMTDataset(VAL_DATASET, [VIDEO]).video(VIDEO)
    video.frame_paths, video.gt_xywh = video.frame_paths[:FRAMES], video.gt_xywh[:FRAMES]
    boxes, _ = track_video(siamsa_core.SiamSATracker(model, base), video)
    harness_auc = evaluate_video(video.gt_xywh, np.asarray(boxes))['auc']
    assert release.auc[VIDEO] == pytest.approx(harness_auc, abs=1e-12)


def test_different_settings_give_different_boxes(model, clips):
    boxes = [track_clip(lambda: siamsa_core.SiamSATracker(
        model, siamsa_core.TrackerConfig.preset('iros22', window_influence=w)), clips[0])
        for w in (0.0, 0.9)]
    assert boxes[0].shape == (FRAMES, 4)
    assert not np.allclose(boxes[0], boxes[1])


def test_grid_errors(model, clips):
    base = siamsa_core.TrackerConfig.preset('iros22')
    with pytest.raises(ConfigError, match='cannot tune'):
        tune_tracker(model, base, clips, {'stride': [8]})
    with pytest.raises(ConfigError, match='at least one clip'):
        tune_tracker(model, base, [], {})
    with pytest.raises(ConfigError, match='window_influence'):
        tune_tracker(model, base, clips, {'window_influence': [1.5]})
    with pytest.raises(ConfigError, match='one box per frame'):
        Clip('x', clips[0].frames[:3], clips[0].gt_xywh[:2])


def test_tune_command_writes_the_grid(tmp_path):
    out = tmp_path / 'grid.json'
    proc = siamsa('tune', '--dataset', VAL_DATASET, '--videos', VIDEO, '--max-frames', '12',
                  '--penalty-k', '0.079', '--window-influence', '0.44', '--lr', '0.2,0.31',
                  '--threads', '1', '--json', str(out))
    assert 'release settings' in proc.stdout
    grid = json.loads(out.read_text())
    assert grid['videos'] == [VIDEO] and len(grid['results']) == 2
    assert {r['lr'] for r in grid['results']} == {0.2, 0.31}
    assert grid['results'][0]['mean_auc'] >= grid['results'][1]['mean_auc']
