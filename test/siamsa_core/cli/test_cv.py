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
    assert main(base + ['--trackers', 'nano', '--recipe', str(tmp_path / 'none.json')]) == 2
    assert main(base + ['--trackers', 'nano', '--inits', 'wobble', '--peers', PEERS]) == 2
    assert main(base + ['--trackers', 'nano', '--tracks', 'train/nope']) == 2
    with pytest.raises(SystemExit):
        main(base + ['--folds', 'x'])
