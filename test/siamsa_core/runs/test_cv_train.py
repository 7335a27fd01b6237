"""A recipe under the protocol: each fold's run leaves its fold out, and no init leaks."""

import dataclasses

import pytest

from siamsa_core.errors import ConfigError
from siamsa_core.evaluation.folds import Fold, Track
from siamsa_core.runs.cv_train import fold_output_dir, fold_training_config, last_checkpoint
from siamsa_core.training.config import config_from_dict


def _recipe(**overrides):
    data = {'preset': 'smoke', 'output_dir': '/runs/x',
            'sources': [{'kind': 'uamt', 'root': '/d/train', 'exclude_videos': ['K']},
                        {'kind': 'patches', 'root': '/d/train_extra'},
                        {'kind': 'images', 'root': '/d/train_images'},
                        {'kind': 'uamt', 'root': '/runs/sim'}],
            'validation': {'root': '/d/train', 'videos': ['K']}}
    data.update(overrides)
    return config_from_dict(data)


TRACKS = [Track('train', 'A', '/d/train', 3), Track('train', 'K', '/d/train', 3),
          Track('train_extra', 'E', '/d/train_extra', 3), Track('val', 'V', '/d/val', 3)]
FOLD = Fold(1, (TRACKS[0], TRACKS[2], TRACKS[3]))


def test_fold_config_removes_the_folds_tracks_from_every_collection_source():
    config = fold_training_config(_recipe(), FOLD, '/runs/cv/r/fold1', TRACKS)
    by_root = {s.root: s for s in config.sources}
    assert by_root['/d/train'].exclude_videos == ('A', 'K')
    assert by_root['/d/train_extra'].exclude_videos == ('E',)
    assert by_root['/d/train_images'].exclude_videos == ()
    assert by_root['/runs/sim'].exclude_videos == ()
    assert config.validation.root == '' and config.validation.videos == ()
    assert config.output_dir == '/runs/cv/r/fold1'
    recipe = _recipe()
    assert {f.name for f in dataclasses.fields(config)
            if getattr(config, f.name) != getattr(recipe, f.name)} == \
        {'sources', 'validation', 'output_dir'}


def test_an_init_checkpoint_that_saw_the_fold_is_refused():
    recipe = _recipe(init_checkpoint='/w/round6.pt')
    with pytest.raises(ConfigError, match='trained or was selected on 1'):
        fold_training_config(recipe, FOLD, '/o', TRACKS, init_seen=['train/A', 'train/K'])
    ok = fold_training_config(recipe, FOLD, '/o', TRACKS, init_seen=['train/K'])
    assert ok.init_checkpoint == '/w/round6.pt'


def test_fold_paths(tmp_path):
    assert fold_output_dir('/r', 'rec', FOLD) == '/r/rec/fold1'
    assert last_checkpoint(str(tmp_path), 3) is None
    (tmp_path / 'epoch_003.pt').write_bytes(b'')
    assert last_checkpoint(str(tmp_path), 3) == str(tmp_path / 'epoch_003.pt')


def test_pieces_of_a_held_out_video_leave_with_it(tmp_path):
    """A collection-named root's ``<video>__*`` videos (teacher pseudo tracks) go with the
    video they were made from."""
    root = tmp_path / 'teacher' / 'train'
    (root / 'anno').mkdir(parents=True)
    for name in ('A__t001', 'A__t002', 'AB__t001', 'K__t001', 'A', 'A_t003'):
        (root / 'anno' / f'{name}.txt').write_text('1,2,3,4\n')
    recipe = _recipe(sources=[{'kind': 'uamt', 'root': str(root)},
                              {'kind': 'uamt', 'root': '/d/train'}])
    config = fold_training_config(recipe, FOLD, '/o', TRACKS)
    assert config.sources[0].exclude_videos == ('A', 'A__t001', 'A__t002')
    assert config.sources[1].exclude_videos == ('A',)
    other = tmp_path / 'teacher' / 'pseudo'
    (other / 'anno').mkdir(parents=True)
    (other / 'anno' / 'A__t001.txt').write_text('1,2,3,4\n')
    config = fold_training_config(_recipe(sources=[{'kind': 'uamt', 'root': str(other)}]),
                                  FOLD, '/o', TRACKS)
    assert config.sources[0].exclude_videos == ()
