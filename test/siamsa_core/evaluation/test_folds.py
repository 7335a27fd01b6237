"""Cross-validation folds: source groups, balance, determinism, init perturbations."""

import os

import numpy as np
import pytest

from siamsa_core.errors import ConfigError, DatasetError
from siamsa_core.evaluation.folds import (INIT_PERTURBATIONS, Fold, InitPerturbation, Track,
                                          check_folds, fold_summary, list_tracks, make_folds,
                                          perturbations_by_name, source_group)
from test.conftest import SHARED


@pytest.mark.parametrize('name, group', [
    ('UAV123_10fps_group1_3', 'UAV123_10fps_group'),
    ('UAV123_10fps_group3_2', 'UAV123_10fps_group'),
    ('UAV123_10fps_wakeboard3', 'UAV123_10fps_wakeboard'),
    ('UAV123_10fps_person12_1', 'UAV123_10fps_person'),
    ('UAV123_10fps_bike1', 'UAV123_10fps_bike'),
    ('OTB_Skating2-1', 'OTB_Skating2'),
    ('OTB_Human3', 'OTB_Human3'),
    ('DAVIS2016val_drift-chicane', 'DAVIS2016val_drift'),
    ('DAVIS2016val_drift-straight', 'DAVIS2016val_drift'),
    ('DAVIS2016val_blackswan', 'DAVIS2016val_blackswan'),
    ('LaSOT_airplane-1', 'LaSOT_airplane-1'),
    ('UAVDT_S1301', 'UAVDT_S1301'),
])
def test_source_group(name, group):
    assert source_group(name) == group


def _tracks(spec):
    return [Track(c, n, '/nowhere', f) for c, n, f in spec]


def test_folds_keep_groups_whole_and_balance_frames():
    tracks = _tracks([('train', f'UAV123_10fps_group1_{i}', 100) for i in range(1, 5)]
                     + [('val', 'UAV123_10fps_group3_2', 100)]
                     + [('train', f'OTB_T{i}', 50 + 10 * i) for i in range(12)])
    folds = make_folds(tracks, k=3, seed=0)
    check_folds(folds)
    assert sorted(k for f in folds for k in f.keys) == sorted(t.key for t in tracks)
    holding = [f.index for f in folds for t in f.tracks if t.group == 'UAV123_10fps_group']
    assert len(set(holding)) == 1 and len(holding) == 5
    frames = [f.frames for f in folds]
    assert max(frames) - min(frames) <= 110  # greedy balance: within the largest single group
    assert [f.keys for f in make_folds(tracks, k=3, seed=0)] == [f.keys for f in folds]


def test_folds_refuse_too_few_groups_and_duplicates():
    tracks = _tracks([('train', 'UAV123_10fps_group1_1', 10),
                      ('train', 'UAV123_10fps_group1_2', 10)])
    with pytest.raises(ConfigError, match='groups'):
        make_folds(tracks, k=2)
    with pytest.raises(ConfigError, match='k >= 2'):
        make_folds(tracks, k=1)
    with pytest.raises(ConfigError, match='twice'):
        make_folds(tracks + tracks[:1], k=2)


def test_check_folds_catches_a_split_group():
    a, b = _tracks([('train', 'UAV123_10fps_car10', 5), ('train', 'UAV123_10fps_car14', 5)])
    with pytest.raises(ConfigError, match='spans'):
        check_folds([Fold(0, (a,)), Fold(1, (b,))])
    with pytest.raises(ConfigError, match='folds 0 and 1'):
        check_folds([Fold(0, (a,)), Fold(1, (a,))])


def test_shared_tracks_fill_five_folds_without_a_split_source():
    tracks = list_tracks(os.path.join(SHARED, 'datasets'))
    assert len(tracks) == 60
    folds = make_folds(tracks, 5)
    check_folds(folds)
    assert all(f.tracks for f in folds)
    # every fold holds a fifth of the frames, within 10 %
    frames = np.array([f.frames for f in folds])
    assert frames.max() < 1.1 * frames.mean() and frames.min() > 0.9 * frames.mean()


def test_list_tracks_names_a_missing_collection(tmp_path):
    with pytest.raises(DatasetError, match='anno'):
        list_tracks(str(tmp_path), ['train'])


def test_perturbations_move_the_box_as_named():
    init = [10.5, 20.5, 40.0, 20.0]
    table = {p.name: p for p in INIT_PERTURBATIONS}
    assert table['release'].box_xywh(init) == init
    assert table['release'].box_xywh(init, integer=True) == [11.0, 21.0, 40.0, 20.0]
    assert table['release_floor'].box_xywh(init, integer=True) == [10.0, 20.0, 40.0, 20.0]
    assert table['subpx'].box_xywh(init) == [11.0, 20.0, 40.0, 20.0]
    shifted = table['shift+3'].box_xywh(init)
    assert shifted == pytest.approx([10.5 + 1.2, 20.5 + 0.6, 40.0, 20.0])
    scaled = table['scale-5'].box_xywh(init)
    assert scaled[2:] == pytest.approx([38.0, 19.0])
    # the centre stays where it was
    assert scaled[0] + scaled[2] / 2 == pytest.approx(init[0] + init[2] / 2)
    assert InitPerturbation('tiny', scale=0.01).box_xywh([0, 0, 10, 10], integer=True)[2:] == \
        [1.0, 1.0]


def test_perturbation_checks():
    with pytest.raises(ConfigError, match='rounding'):
        InitPerturbation('x', rounding='ceil')
    with pytest.raises(ConfigError, match='scale'):
        InitPerturbation('x', scale=0.0)
    with pytest.raises(ConfigError, match='unknown'):
        perturbations_by_name(['release', 'nope'])
    assert [p.name for p in perturbations_by_name(['subpx'])] == ['subpx']


def test_fold_summary_means_and_missing_tracks():
    a, b, c = _tracks([('train', 'A', 1), ('train', 'B', 1), ('val', 'C', 1)])
    folds = [Fold(0, (a, b)), Fold(1, (c,))]
    summary = fold_summary({a.key: 0.2, b.key: 0.4, c.key: 0.9}, folds)
    assert summary['folds'] == pytest.approx([0.3, 0.9])
    assert summary['mean'] == pytest.approx(0.6) and summary['std'] == pytest.approx(0.3)
    partial = fold_summary({a.key: 0.2}, folds)
    assert partial['folds'] == [0.2, None] and partial['mean'] == 0.2 and partial['tracks'] == 1
