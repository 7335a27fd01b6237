"""``siamsa cv`` end to end: folds, a peer from perturbed inits, a recipe trained per fold."""

import json
import os

import pytest

from siamsa_core.cli import main
from siamsa_core.evaluation.folds import list_tracks, make_folds
from test.conftest import SHARED

DATASETS = os.path.join(SHARED, 'datasets')
PEERS = os.path.join(SHARED, 'peers')


def test_list_folds(capsys):
    assert main(['cv', '--datasets', DATASETS, '--list-folds']) == 0
    out = capsys.readouterr().out.splitlines()
    assert len(out) == 5 and all(line.startswith(f'fold {i}:') for i, line in enumerate(out))


def test_recipe_trained_per_fold_and_scored_on_its_fold_beside_a_peer(tmp_path, capsys):
    folds = make_folds(list_tracks(DATASETS, ['train']), 2)
    short = sorted(folds[0].tracks, key=lambda t: t.frames)[:1]
    recipe = tmp_path / 'smoke.json'
    recipe.write_text(json.dumps({
        'preset': 'smoke', 'progress': False, 'pairs_per_epoch': 8,
        'sources': [{'kind': 'uamt', 'root': os.path.join(DATASETS, 'train'),
                     'frame_range': 10}]}))
    args = ['cv', '--datasets', DATASETS, '--collections', 'train', '--folds', '2',
            '--trackers', 'nano', '--peers', PEERS, '--recipe', f'{recipe}=tiny', '--train',
            '--train-folds', '0', '--train-root', str(tmp_path / 'runs'),
            '--tracks', ','.join(t.key for t in short), '--inits', 'release,subpx',
            '--backend', 'torch', '--threads', '1', '--out', str(tmp_path / 'cv'),
            '--json', str(tmp_path / 'cv.json')]
    assert main(args) == 0
    fold_run = tmp_path / 'runs' / 'tiny' / 'fold0'
    config = json.loads((fold_run / 'config.json').read_text())
    excluded = set(config['sources'][0]['exclude_videos'])
    assert excluded == {t.name for t in folds[0].tracks}
    assert (fold_run / 'cv' / 'release' / 'train' / f'{short[0].name}.txt').is_file()
    report = json.loads((tmp_path / 'cv.json').read_text())
    tiny, nano = report['trackers']['tiny'], report['trackers']['nano']
    assert set(tiny['per_track_auc']) == {short[0].key} and tiny['seen'] == []
    assert tiny['auc']['folds'][1] is None and tiny['auc']['folds'][0] is not None
    assert tiny['wins'] + tiny['losses'] + tiny['ties'] == 1
    assert 0 <= nano['auc']['mean'] <= 1
    assert 'cross-validation: 2 folds' in capsys.readouterr().out


def test_bad_arguments_fail_before_any_run(tmp_path):
    base = ['cv', '--datasets', DATASETS, '--out', str(tmp_path)]
    assert main(base + ['--trackers', 'nano', '--reference', 'vit']) == 2
    assert main(base + ['--trackers', 'nano', '--train']) == 2
    assert main(base + ['--trackers', 'nano', '--head-weight', '0.5']) == 2
    assert main(base + ['--trackers', 'nano', '--generic-prior', '1.5']) == 2
    assert main(base + ['--trackers', 'nano', '--recipe', str(tmp_path / 'none.json')]) == 2
    assert main(base + ['--trackers', 'nano', '--inits', 'wobble', '--peers', PEERS]) == 2
    assert main(base + ['--trackers', 'nano', '--tracks', 'train/nope']) == 2
    with pytest.raises(SystemExit):
        main(base + ['--folds', 'x'])


def _synthetic_collection(root, names, frames=6):
    """Tracks of moving grey squares on noise (one source group each), 64x80 px."""
    import cv2
    import numpy as np

    rng = np.random.default_rng(0)
    os.makedirs(os.path.join(root, 'anno'), exist_ok=True)
    for name in names:
        os.makedirs(os.path.join(root, 'data_seq', name))
        boxes = []
        for i in range(frames):
            image = rng.integers(0, 80, (64, 80, 3), dtype=np.uint8)
            x, y = 20 + 2 * i, 20 + i
            image[y:y + 16, x:x + 16] = 220
            cv2.imwrite(os.path.join(root, 'data_seq', name, f'{i + 1:06d}.jpg'), image)
            boxes.append(f'{x},{y},16,16')
        with open(os.path.join(root, 'anno', name + '.txt'), 'w') as handle:
            handle.write('\n'.join(boxes) + '\n')


def test_fold_scores_stand_in_for_a_gone_fold_model_only_for_the_same_recipe(tmp_path,
                                                                             capsys):
    datasets = tmp_path / 'datasets'
    _synthetic_collection(str(datasets / 'train'), ['alpha', 'bravo', 'charlie', 'delta'])
    recipe = tmp_path / 'smoke.json'
    recipe.write_text(json.dumps({
        'preset': 'smoke', 'progress': False, 'pairs_per_epoch': 4, 'correlation_prior': True,
        'sources': [{'kind': 'uamt', 'root': str(datasets / 'train'), 'frame_range': 3}]}))
    base = ['cv', '--datasets', str(datasets), '--collections', 'train', '--folds', '2',
            '--trackers', '', '--reference', '', '--recipe', f'{recipe}=tiny',
            '--backend', 'torch', '--threads', '1', '--train-root', str(tmp_path / 'runs'),
            '--fold-scores', str(tmp_path / 'scores')]
    first = base + ['--train', '--train-folds', '0', '--out', str(tmp_path / 'cv1'),
                    '--json', str(tmp_path / 'first.json')]
    assert main(first) == 0
    stored = tmp_path / 'scores' / 'tiny' / 'fold0.json'
    record = json.loads(stored.read_text())
    assert len(record['inits']) == 7 and record['fingerprint']['checkpoint_sha256']
    assert not (tmp_path / 'scores' / 'tiny' / 'fold1.json').exists()   # never trained
    # a tracker setting scored on the same fold model keeps its own record
    assert main(base + ['--out', str(tmp_path / 'cv1'), '--set', 'template_update_rate=0.5',
                        '--set', 'template_update_score=0']) == 0
    variants = sorted(p.name for p in (tmp_path / 'scores' / 'tiny').iterdir())
    assert len(variants) == 2 and 'fold0.json' in variants
    assert any(v.startswith('fold0+') for v in variants)
    assert json.loads(stored.read_text()) == record
    # so does a head weight (a copy of the fold model beside it)
    assert main(base + ['--out', str(tmp_path / 'cv1'), '--head-weight', '0.5']) == 0
    assert (tmp_path / 'runs' / 'tiny' / 'fold0' / 'epoch_001_w0.5.pt').is_file()
    weighted = [p for p in (tmp_path / 'scores' / 'tiny').iterdir() if p.name not in variants]
    assert len(weighted) == 1 and json.loads(weighted[0].read_text())['head_weight'] == 0.5
    # the fold model is gone (another machine): the stored scores give the same figures
    import shutil
    shutil.rmtree(tmp_path / 'runs')
    assert main(base + ['--out', str(tmp_path / 'cv2'), '--json',
                        str(tmp_path / 'second.json')]) == 0
    assert 'its stored scores are used' in capsys.readouterr().err
    one = json.loads((tmp_path / 'first.json').read_text())['trackers']['tiny']
    two = json.loads((tmp_path / 'second.json').read_text())['trackers']['tiny']
    assert one['per_track_auc'] == two['per_track_auc'] and len(one['per_track_auc']) == 2
    # a changed recipe is another model: its stored scores no longer count
    recipe.write_text(recipe.read_text().replace('"pairs_per_epoch": 4', '"pairs_per_epoch": 5'))
    assert main(base + ['--out', str(tmp_path / 'cv3')]) == 2
    assert 'was made with another recipe' in capsys.readouterr().err


def test_a_fixed_trackers_scores_are_stored_and_read_while_it_is_the_same(tmp_path, capsys):
    datasets = tmp_path / 'datasets'
    _synthetic_collection(str(datasets / 'train'), ['alpha', 'bravo'], frames=4)
    base = ['cv', '--datasets', str(datasets), '--collections', 'train', '--folds', '2',
            '--trackers', 'mil', '--reference', '', '--peers', PEERS,
            '--fold-scores', str(tmp_path / 'scores')]
    assert main(base + ['--out', str(tmp_path / 'cv1'), '--json', str(tmp_path / 'a.json')]) == 0
    record = json.loads((tmp_path / 'scores' / 'fixed' / 'mil.json').read_text())
    assert set(record['runs']) == {'train/alpha', 'train/bravo'}
    assert all(len(per_init) == 7 for per_init in record['runs'].values())
    assert record['fingerprint']['peer'] == 'mil'
    capsys.readouterr()
    # another machine: no result files, the same tracker: its scores are read, not run
    assert main(base + ['--out', str(tmp_path / 'cv2'), '--json', str(tmp_path / 'b.json')]) == 0
    assert 'its stored scores are used' in capsys.readouterr().err
    assert not (tmp_path / 'cv2' / 'mil' / 'release').exists()
    one = json.loads((tmp_path / 'a.json').read_text())['trackers']['mil']['per_track_auc']
    two = json.loads((tmp_path / 'b.json').read_text())['trackers']['mil']['per_track_auc']
    assert one == two
    # a record of another OpenCV (or model) is not this tracker's: it runs again
    record['fingerprint']['opencv'] = '0.0.0'
    (tmp_path / 'scores' / 'fixed' / 'mil.json').write_text(json.dumps(record))
    assert main(base + ['--out', str(tmp_path / 'cv3')]) == 0
    assert "holds another tracker's scores" in capsys.readouterr().err
    assert (tmp_path / 'cv3' / 'mil' / 'release').is_dir()


def test_the_training_free_correlation_tracker_runs_on_every_track_as_unseen(tmp_path, capsys):
    datasets = tmp_path / 'datasets'
    _synthetic_collection(str(datasets / 'train'), ['alpha', 'bravo'], frames=4)
    args = ['cv', '--datasets', str(datasets), '--collections', 'train', '--folds', '2',
            '--trackers', 'xcorr', '--reference', '', '--inits', 'release,shift+3',
            '--threads', '1', '--out', str(tmp_path / 'cv'), '--json', str(tmp_path / 'x.json')]
    assert main(args) == 0
    assert 'no trained weights: every track is unseen' in capsys.readouterr().err
    report = json.loads((tmp_path / 'x.json').read_text())['trackers']['xcorr']
    assert report['seen'] == [] and set(report['per_track_auc']) == {'train/alpha',
                                                                     'train/bravo'}
    assert all(0.0 <= v <= 1.0 for v in report['per_track_auc'].values())
    assert (tmp_path / 'cv' / 'xcorr' / 'shift+3' / 'train' / 'alpha.txt').is_file()


def test_an_xcorr_variant_gets_its_own_label_and_bad_settings_fail(tmp_path):
    datasets = tmp_path / 'datasets'
    _synthetic_collection(str(datasets / 'train'), ['alpha', 'bravo'], frames=3)
    base = ['cv', '--datasets', str(datasets), '--collections', 'train', '--folds', '2',
            '--trackers', 'xcorr', '--reference', '', '--inits', 'release', '--threads', '1',
            '--out', str(tmp_path / 'cv')]
    assert main(base + ['--xcorr-set', 'scale_step=1.1', '--json', str(tmp_path / 'v.json')]) == 0
    (label,) = json.loads((tmp_path / 'v.json').read_text())['trackers']
    assert label.startswith('xcorr+') and (tmp_path / 'cv' / label / 'release').is_dir()
    assert main(base + ['--xcorr-set', 'wobble=1']) == 2
    assert main(base + ['--xcorr-set', 'scale_lr=0']) == 2
    assert main(base + ['--xcorr-floor', '--json', str(tmp_path / 'f.json')]) == 0
    assert list(json.loads((tmp_path / 'f.json').read_text())['trackers']) == \
        ['xcorr+fe152793d7']


def test_xcorr_floor_is_the_floor_under_its_stored_label_and_takes_changes():
    from siamsa_core.cli.common import dataclass_overrides, xcorr_floor_items
    from siamsa_core.cli.cv import _xcorr_suffix
    from siamsa_core.tracking.correlation import CorrelationConfig

    items = xcorr_floor_items([])
    # the label of the floor's stored scores (archive/cv_scores/fixed/xcorr+fe152793d7.json)
    assert _xcorr_suffix(items) == '+fe152793d7'
    assert CorrelationConfig(**dataclass_overrides(CorrelationConfig, items, 'x')) == \
        CorrelationConfig.floor()
    changed = xcorr_floor_items(['dcf_blend=0.3'])
    assert dataclass_overrides(CorrelationConfig, changed, 'x')['dcf_blend'] == 0.3
    written_out = ['scale_step=1.1', 'discriminative=true', 'dcf_blend=0.3',
                   'template_update_rate=0.2']
    assert _xcorr_suffix(changed) == _xcorr_suffix(written_out)


def test_the_xcorr_label_keeps_earlier_results_and_names_another_cut():
    from siamsa_core.cli.cv import _tracker_specs, _xcorr_suffix

    assert _xcorr_suffix([]) == '' and _xcorr_suffix(None, 4) == ''
    floor = ['scale_step=1.1', 'discriminative=true']
    assert _xcorr_suffix(floor) == _xcorr_suffix(list(reversed(floor)), 4)
    assert _xcorr_suffix(floor, 3) != _xcorr_suffix(floor)
    labels = [s['label'] for s in _tracker_specs('xcorr', None, floor, 3)]
    assert labels == ['xcorr' + _xcorr_suffix(floor, 3)]
