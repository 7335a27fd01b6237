"""The cross-validation runner: runs, resume, fingerprints, summaries, seen tracks."""

import os

import cv2
import numpy as np
import pytest

from siamsa_core.errors import ConfigError
from siamsa_core.evaluation.folds import Fold, Track, perturbations_by_name
from siamsa_core.runs.cv import (ProtocolTracker, run_protocol, seen_tracks,
                                 summarize_protocol, track_means)


def _write_track(root, name, boxes):
    os.makedirs(os.path.join(root, 'data_seq', name), exist_ok=True)
    os.makedirs(os.path.join(root, 'anno'), exist_ok=True)
    for i in range(len(boxes)):
        cv2.imwrite(os.path.join(root, 'data_seq', name, f'{i + 1:06d}.jpg'),
                    np.full((48, 64, 3), 40 * i % 255, np.uint8))
    with open(os.path.join(root, 'anno', name + '.txt'), 'w') as handle:
        for box in boxes:
            handle.write(','.join(str(v) for v in box) + '\n')
    return Track(os.path.basename(root), name, root, len(boxes))


class _Still:
    """Keeps the init box (the got-10k toolkit's identity tracker)."""

    calls = []

    def init(self, image, box):
        self.box = list(box)
        _Still.calls.append(tuple(box))

    def update(self, image):
        return self.box


class _Drifting(_Still):
    def update(self, image):
        self.box = [self.box[0] + 6, self.box[1], self.box[2], self.box[3]]
        return self.box


@pytest.fixture
def tracks(tmp_path):
    still = [[10, 10, 20, 10]] * 4
    moving = [[10 + 3 * i, 10, 20, 10] for i in range(4)]
    return [_write_track(str(tmp_path / 'train'), 'A', still),
            _write_track(str(tmp_path / 'train'), 'B', moving),
            _write_track(str(tmp_path / 'val'), 'C', still)]


def test_runs_every_init_resumes_and_refuses_another_tracker(tmp_path, tracks):
    inits = perturbations_by_name(['release', 'release_floor', 'scale+5'])
    entries = [ProtocolTracker('still', _Still, fingerprint={'v': 1}),
               ProtocolTracker('peer', _Still, integer_boxes=True, fingerprint={'v': 1})]
    _Still.calls = []
    figures = run_protocol(entries, tracks, inits, str(tmp_path / 'out'))
    # float tracker: release and release_floor give one box, run once; integer tracker: two
    assert len(_Still.calls) == 3 * (2 + 3)
    assert set(figures['still']) == {t.key for t in tracks}
    for key in figures['still']:
        assert set(figures['still'][key]) == {'release', 'release_floor', 'scale+5'}
    path = tmp_path / 'out' / 'peer' / 'release_floor' / 'train' / 'A.txt'
    assert path.read_text().splitlines()[0] == '10.0,10.0,20.0,10.0'
    # a still tracker on a still target: every frame overlaps, a moving target is lost
    assert figures['still']['train/A']['release']['auc'] > 0.8
    assert figures['still']['train/B']['release']['auc'] < figures['still']['train/A'][
        'release']['auc']
    _Still.calls = []
    again = run_protocol(entries, tracks, inits, str(tmp_path / 'out'))
    assert _Still.calls == []  # every result read back
    assert track_means(again['still']) == track_means(figures['still'])
    changed = [ProtocolTracker('still', _Still, fingerprint={'v': 2})]
    with pytest.raises(ConfigError, match='another still'):
        run_protocol(changed, tracks, inits, str(tmp_path / 'out'))


def test_summary_wins_unseen_and_val(tmp_path, tracks):
    inits = perturbations_by_name(['release', 'subpx'])
    seen = {'train/A', 'train/B'}
    entries = [ProtocolTracker('good', _Still, seen=seen),
               ProtocolTracker('drift', _Drifting)]
    figures = run_protocol(entries, tracks, inits, str(tmp_path / 'out'))
    folds = [Fold(0, (tracks[0], tracks[1])), Fold(1, (tracks[2],))]
    summary = summarize_protocol(figures, entries, folds, reference='drift')
    good, drift = summary['good'], summary['drift']
    assert good['wins'] + good['losses'] + good['ties'] == 3
    assert 'val/C' not in good['lost_tracks'] and good['wins'] >= 2
    assert good['val']['tracks'] == 1
    assert good['val']['auc'] == pytest.approx(good['per_track_auc']['val/C'])
    unseen = good['unseen']
    assert unseen['tracks'] == 1 and unseen['auc']['folds'] == [None, good['val']['auc']]
    assert unseen['reference_auc']['mean'] == pytest.approx(drift['per_track_auc']['val/C'])
    assert 'wins' not in drift and 'unseen' not in drift
    with pytest.raises(ConfigError, match='reference'):
        summarize_protocol(figures, entries, folds, reference='nope')


def test_bad_entries():
    with pytest.raises(ConfigError, match='label'):
        ProtocolTracker('a/b', _Still)
    with pytest.raises(ConfigError, match='no tracker'):
        run_protocol([], [], [], '/tmp')
    with pytest.raises(ConfigError, match='two trackers'):
        run_protocol([ProtocolTracker('a', _Still), ProtocolTracker('a', _Still)], [], [], '/x')


def test_seen_tracks_from_a_training_config():
    tracks = [Track('train', n, '/d/train', 5) for n in ('A', 'B', 'H')] + \
        [Track('train_extra', 'E', '/d/train_extra', 5), Track('val', 'V', '/d/val', 5)]
    config = {'sources': [
        {'kind': 'uamt', 'root': '/x/datasets/train', 'exclude_videos': ['B', 'H']},
        {'kind': 'crop511', 'root': '/runs/c511/train_extra/', 'videos': []},
        {'kind': 'images', 'root': '/x/datasets/train_images'},
        {'kind': 'uamt', 'root': '/runs/sim_photo'}],
        'validation': {'root': '/x/datasets/train', 'videos': ['H']},
        'init_checkpoint': 'round6.pt'}
    seen, notes = seen_tracks(config, tracks)
    assert seen == {'train/A', 'train/H', 'train_extra/E'}
    assert notes and 'round6.pt' in notes[0]
    assert seen_tracks(None, tracks) == (set(), [])
    only = {'sources': [{'kind': 'uamt', 'root': 'train', 'videos': ['B']}]}
    assert seen_tracks(only, tracks)[0] == {'train/B'}


def test_a_setting_added_later_at_its_default_keeps_earlier_results(tmp_path, tracks):
    inits = perturbations_by_name(['release'])
    old = {'tracker': {'lr': 0.31}}
    run_protocol([ProtocolTracker('t', _Still, fingerprint=old)], tracks, inits, str(tmp_path))
    _Still.calls = []
    added = {'tracker': {'lr': 0.31, 'template_update_rate': 0.0}}      # new field, off
    run_protocol([ProtocolTracker('t', _Still, fingerprint=added)], tracks, inits, str(tmp_path))
    assert _Still.calls == []                                               # read, not run
    changed = {'tracker': {'lr': 0.31, 'template_update_rate': 0.2}}    # new field, on
    with pytest.raises(ConfigError, match='holds results of another'):
        run_protocol([ProtocolTracker('t', _Still, fingerprint=changed)], tracks, inits,
                     str(tmp_path))


def test_an_xcorr_setting_added_later_at_its_default_keeps_earlier_results():
    from siamsa_core.runs.cv import fingerprints_match

    stored = {'tracker': 'xcorr', 'config': {'scale_step': 1.0375}}
    assert fingerprints_match({'tracker': 'xcorr', 'config': {'scale_step': 1.0375,
                                                              'scale_count': 3}}, stored)
    assert not fingerprints_match({'tracker': 'xcorr', 'config': {'scale_step': 1.0375,
                                                                  'scale_count': 5}}, stored)
    assert not fingerprints_match({'tracker': 'xcorr', 'config': {'scale_step': 1.1}}, stored)
