"""Pair sampling, data sources, crops, the training config and the LR schedule."""

import json
import os

import cv2
import numpy as np
import pytest

from siamsa_core.errors import ConfigError, DatasetError
from siamsa_core.training.config import SourceConfig, config_from_dict, load_config
from siamsa_core.training.engine import learning_rate
from siamsa_core.training.pairs import PairSampler, crop_around
from siamsa_core.training.sources import (Track, crop511_box_xywh, crop511_tracks, got10k_tracks,
                                          image_tracks, uamt_tracks)
from test.conftest import REPO_ROOT as REPO, SHARED

SHARED_DATASETS = os.path.join(SHARED, 'datasets')


def _track(name, key, n, frame_range, forward_only=False, step=1):
    return Track(name, key, tuple(range(0, n * step, step)), tuple(f'{name}/{i}' for i in
                                                                   range(n)),
                 np.tile([10.0, 10.0, 20.0, 20.0], (n, 1)), frame_range, forward_only)


def _sampler(seed=0, negative=0.2):
    a = [_track('a/1', 'a', 50, 3), _track('a/2', 'a2', 30, 5, forward_only=True)]
    b = [_track('b/1', 'b', 1, 0)]
    return PairSampler([a, b], [3.0, 1.0], negative=negative, seed=seed)


def test_sampler_is_deterministic_per_seed():
    first = [_sampler(1).sample(0, i) for i in range(200)]
    assert first == [_sampler(1).sample(0, i) for i in range(200)]
    assert first != [_sampler(2).sample(0, i) for i in range(200)]
    assert first != [_sampler(1).sample(1, i) for i in range(200)]  # epochs differ


def test_positive_pairs_respect_the_frame_range_and_direction():
    sampler = _sampler(0)
    seen_gap = set()
    for i in range(3000):
        spec = sampler.sample(0, i)
        if spec.negative:
            continue
        assert spec.search_track == spec.template_track
        track = sampler.tracks[spec.template_track]
        gap = track.frame_indices[spec.search_entry] - track.frame_indices[spec.template_entry]
        assert abs(gap) <= track.frame_range
        if track.forward_only:
            assert gap >= 0
        seen_gap.add((track.name, gap))
    assert ('a/1', -3) in seen_gap and ('a/1', 3) in seen_gap


def test_negative_pairs_come_from_different_videos():
    sampler = _sampler(0, negative=0.3)
    specs = [sampler.sample(0, i) for i in range(2000)]
    negatives = [s for s in specs if s.negative]
    assert 0.25 < len(negatives) / len(specs) < 0.35
    for s in negatives:
        assert (sampler.tracks[s.template_track].video_key
                != sampler.tracks[s.search_track].video_key)


def test_negatives_need_two_videos():
    with pytest.raises(ConfigError):
        PairSampler([[_track('a', 'a', 5, 1)]], [1.0], negative=0.05)


def test_crop_puts_the_target_where_it_says():
    image = np.zeros((200, 300, 3), np.uint8)
    image[50:90, 100:160] = 255  # box x=100, y=50, w=60, h=40
    crop, target = crop_around(image, [100, 50, 60, 40], 287, 143.5, (20.0, -10.0), (0, 0, 0))
    assert target.tolist() == [20.0, -10.0, 120.0, 80.0]
    ys, xs = np.nonzero(crop[:, :, 0] > 127)
    centre = (287 - 1) / 2
    assert abs((xs.min() + xs.max()) / 2 - centre - 20) <= 1
    assert abs((ys.min() + ys.max()) / 2 - centre + 10) <= 1
    assert abs(xs.max() - xs.min() + 1 - 120) <= 2 and abs(ys.max() - ys.min() + 1 - 80) <= 2


def test_uamt_reverse_shrinking(tmp_path):
    root = tmp_path / 'seqs'
    (root / 'anno').mkdir(parents=True)
    for name, sizes in (('shrink', [80, 60, 40, 20]), ('steady', [30, 30, 30, 30])):
        (root / 'data_seq' / name).mkdir(parents=True)
        lines = []
        for i, s in enumerate(sizes):
            cv2.imwrite(str(root / 'data_seq' / name / f'{i + 1:06d}.jpg'),
                        np.zeros((120, 120, 3), np.uint8))
            lines.append(f'10,10,{s},{s}')
        lines[1] = 'nan,nan,nan,nan'
        (root / 'anno' / f'{name}.txt').write_text('\n'.join(lines) + '\n')
    source = SourceConfig('uamt', str(root), frame_range=2, reverse_shrinking=True)
    tracks = {t.name: t for t in uamt_tracks(source)}
    assert set(tracks) == {'seqs/shrink', 'seqs/shrink/reversed', 'seqs/steady'}
    assert tracks['seqs/shrink'].frame_indices == (0, 2, 3)  # the nan frame is dropped
    reversed_track = tracks['seqs/shrink/reversed']
    assert reversed_track.forward_only
    assert reversed_track.boxes_xywh[:, 2].tolist() == [20, 40, 80]
    assert uamt_tracks(source, exclude=['steady'])[-1].name != 'seqs/steady'
    source = SourceConfig('uamt', str(root), exclude_videos=['shrink'])
    assert [t.name for t in uamt_tracks(source)] == ['seqs/steady']


def test_image_and_crop511_readers(tmp_path):
    images = tmp_path / 'imgs'
    images.mkdir()
    (images / 'boxes.json').write_text(json.dumps(
        {'g/a.jpg': [[1, 2, 30, 40, 'dog'], [0, 0, 1, 1, 'tiny']],
         'g/b.jpg': [[5, 5, 9, 9, 'x']]}))
    tracks = image_tracks(SourceConfig('images', str(images), frame_range=0))
    assert [t.name for t in tracks] == ['imgs/g/a.jpg/0', 'imgs/g/b.jpg/0']  # tiny box dropped
    assert tracks[0].boxes_xywh.tolist() == [[1, 2, 30, 40]]

    crops = tmp_path / 'crop511'
    crops.mkdir()
    (crops / 'train.json').write_text(json.dumps(
        {'vid1': {'00': {'000000': [10, 10, 50, 30], '000004': [12, 10, 52, 30]},
                  '01': {'000000': [0, 0, 20, 20]}},
         'vid2': {'00': {'000000': [0, 0, 40, 40]}}}))
    tracks = crop511_tracks(SourceConfig('crop511', str(crops), frame_range=100))
    assert [t.name for t in tracks] == ['crop511/vid1/00', 'crop511/vid1/01', 'crop511/vid2/00']
    assert tracks[0].frame_indices == (0, 4)
    assert tracks[0].image_paths[1].endswith(os.path.join('vid1', '000004.00.x.jpg'))
    assert tracks[0].video_key == tracks[1].video_key != tracks[2].video_key
    held_back = crop511_tracks(SourceConfig('crop511', str(crops), exclude_videos=['vid1']))
    assert [t.name for t in held_back] == ['crop511/vid2/00']
    # A 40x40 target: context side sqrt(80 * 80) = 80 -> scale 127 / 80, centred in 511.
    # Shrinking is judged on the original boxes (crop boxes all have one scale).
    (crops / 'shrink.json').write_text(json.dumps(
        {'v': {'00': {'000000': [0, 0, 80, 80], '000001': [0, 0, 50, 50],
                      '000002': [0, 0, 20, 20]}}}))
    tracks = crop511_tracks(SourceConfig('crop511', str(crops), anno_file='shrink.json',
                                         reverse_shrinking=True))
    assert [t.name for t in tracks] == ['crop511/v/00', 'crop511/v/00/reversed']
    assert tracks[1].forward_only and tracks[1].frame_indices == (0, 1, 2)
    x, y, w, h = crop511_box_xywh([0, 0, 40, 40])
    assert abs(w - 63.5) < 1e-9 and abs(x + (w - 1) / 2 - 255) < 1e-9


def test_config_presets_overrides_and_errors(tmp_path):
    cfg = config_from_dict({'preset': 'smoke', 'sources': [{'kind': 'uamt', 'root': 'd'}],
                            'optim': {'base_lr': 0.005}}, str(tmp_path))
    assert cfg.width == 0.25 and cfg.optim.base_lr == 0.005 and cfg.optim.momentum == 0.9
    assert cfg.sources[0].root == str(tmp_path / 'd')
    assert cfg.model_config().head_channels == 64
    with pytest.raises(ConfigError, match='unknown keys'):
        config_from_dict({'sources': [{'kind': 'uamt', 'root': 'd'}], 'epoch': 3})
    with pytest.raises(ConfigError):
        config_from_dict({'sources': [{'kind': 'vot', 'root': 'd'}]})
    with pytest.raises(ConfigError):
        config_from_dict({'sources': []})


def test_a_base_config_is_merged_key_by_key(tmp_path):
    (tmp_path / 'a.json').write_text(json.dumps({
        '_comment': 'the base', 'sources': [{'kind': 'uamt', 'root': 'd'}], 'seed': 3,
        'epochs': 4, 'optim': {'base_lr': 0.005, 'end_lr': 0.0001}}))
    (tmp_path / 'b.json').write_text(json.dumps({'base': 'a.json', 'seed': 4,
                                                 'optim': {'base_lr': 0.002}}))
    cfg = load_config(str(tmp_path / 'b.json'), {'epochs': 6})
    assert (cfg.seed, cfg.epochs, cfg.optim.base_lr, cfg.optim.end_lr) == (4, 6, 0.002, 0.0001)
    assert cfg.sources[0].root == str(tmp_path / 'd')
    (tmp_path / 'a.json').write_text(json.dumps({'base': 'b.json'}))
    with pytest.raises(ConfigError, match='loop: b.json -> a.json -> b.json'):
        load_config(str(tmp_path / 'b.json'))
    (tmp_path / 'c.json').write_text(json.dumps({'base': '../a.json'}))
    with pytest.raises(ConfigError, match='same folder'):
        load_config(str(tmp_path / 'c.json'))
    (tmp_path / 'd.json').write_text(json.dumps({'base': 'missing.json'}))
    with pytest.raises(ConfigError, match='not found'):
        load_config(str(tmp_path / 'd.json'))


@pytest.mark.parametrize('name', sorted(os.listdir(os.path.join(REPO, 'configs'))))
def test_shipped_configs_parse(name):
    cfg = load_config(os.path.join(REPO, 'configs', name))
    assert cfg.sources
    for source in cfg.sources:
        assert os.path.basename(os.path.normpath(source.root)) != 'val'


def test_learning_rate_schedule():
    cfg = config_from_dict({'sources': [{'kind': 'uamt', 'root': 'd'}], 'epochs': 10,
                            'pairs_per_epoch': 320, 'batch_size': 32})
    assert cfg.steps_per_epoch == 10
    lrs = [learning_rate(s, cfg) for s in range(100)]
    assert lrs[0] == pytest.approx(0.001)
    assert lrs[50] == pytest.approx(0.01)  # end of the 5 warm-up epochs
    assert lrs[99] == pytest.approx(0.0005)
    assert all(a < b for a, b in zip(lrs[:50], lrs[1:51]))
    assert all(a > b for a, b in zip(lrs[50:], lrs[51:]))
    # Log decay: the LR halfway through the decay is the geometric mean.
    assert learning_rate(50 + 24.5, cfg) == pytest.approx((0.01 * 0.0005) ** 0.5)


def test_prepare_crop511_round_trip(tmp_path):
    from siamsa_core.training.prepare import prepare_crop511

    root = tmp_path / 'seqs'
    (root / 'anno').mkdir(parents=True)
    (root / 'data_seq' / 'v').mkdir(parents=True)
    lines = []
    for i in range(3):
        image = np.zeros((240, 320, 3), np.uint8)
        x = 100 + 10 * i
        image[60:100, x:x + 50] = 255
        cv2.imwrite(str(root / 'data_seq' / 'v' / f'{i + 1:06d}.png'), image)
        lines.append(f'{x},60,50,40')
    (root / 'anno' / 'v.txt').write_text('\n'.join(lines) + '\n')
    counts = prepare_crop511(SourceConfig('uamt', str(root)), str(tmp_path / 'out'),
                             progress=False)
    assert counts == {'videos': 1, 'crops': 3}
    tracks = crop511_tracks(SourceConfig('crop511', str(tmp_path / 'out'), frame_range=5))
    assert len(tracks) == 1 and tracks[0].frame_indices == (0, 1, 2)
    crop = cv2.imread(tracks[0].image_paths[1])
    assert crop.shape == (511, 511, 3)
    bx, by, bw, bh = tracks[0].boxes_xywh[1]
    ys, xs = np.nonzero(crop[:, :, 0] > 127)
    assert abs(xs.min() - bx) <= 2 and abs(xs.max() + 1 - (bx + bw)) <= 2
    assert abs(ys.min() - by) <= 2 and abs(ys.max() + 1 - (by + bh)) <= 2


def test_cli_registers_train_and_prepare_and_parses_overrides():
    from siamsa_core.cli import build_parser
    from siamsa_core.cli.common import parse_overrides

    args = build_parser().parse_args(['train', '--config', 'c.json', '--resume',
                                      '--set', 'epochs=2', '--set', 'optim.base_lr=0.005'])
    assert args.resume and args.stop_after_epoch is None
    assert build_parser().parse_args(['train', '--config', 'c.json', '--stop-after-epoch',
                                      '3']).stop_after_epoch == 3
    assert parse_overrides(args.set) == {'epochs': 2, 'optim': {'base_lr': 0.005}}
    assert parse_overrides(['output_dir=runs/x']) == {'output_dir': 'runs/x'}
    with pytest.raises(ConfigError):
        parse_overrides(['epochs'])
    assert build_parser().parse_args(['prepare', '--kind', 'uamt', '--root', 'a',
                                      '--out', 'b']).kind == 'uamt'


def test_got10k_raw_layout(tmp_path):
    root = tmp_path / 'got10k' / 'train'
    names = ['GOT-10k_Train_000001', 'GOT-10k_Train_000002']
    for n, name in enumerate(names):
        folder = root / name
        folder.mkdir(parents=True)
        for i in range(4):
            cv2.imwrite(str(folder / f'{i + 1:08d}.jpg'), np.zeros((60, 80, 3), np.uint8))
        (folder / 'groundtruth.txt').write_text(
            '\n'.join(f'{5 + i},{6 + n},20,{20 + i}' for i in range(4)) + '\n')
        (folder / 'absence.label').write_text('0\n1\n0\n0\n')
        (folder / 'cover.label').write_text('8\n0\n8\n0\n')
    (root / 'list.txt').write_text('\n'.join(names) + '\n')
    tracks = got10k_tracks(SourceConfig('got10k', str(root), frame_range=50))
    assert [t.name for t in tracks] == [f'train/{n}' for n in names]
    # frame 2 is absent, frame 4 fully covered: both left out; indices count stored frames
    assert tracks[0].frame_indices == (0, 2)
    assert tracks[0].image_paths[1].endswith(os.path.join(names[0], '00000003.jpg'))
    assert tracks[1].boxes_xywh.tolist() == [[5, 7, 20, 20], [7, 7, 20, 22]]
    held_back = got10k_tracks(SourceConfig('got10k', str(root), exclude_videos=[names[0]]))
    assert [t.name for t in held_back] == [f'train/{names[1]}']
    with pytest.raises(DatasetError, match='list.txt'):
        got10k_tracks(SourceConfig('got10k', str(tmp_path)))
    (root / names[1] / 'cover.label').write_text('8\n')
    with pytest.raises(DatasetError, match='labels'):
        got10k_tracks(SourceConfig('got10k', str(root)))
    from siamsa_core.training.prepare import prepare_crop511

    (root / names[1] / 'cover.label').unlink()
    counts = prepare_crop511(SourceConfig('got10k', str(root)), str(tmp_path / 'c511'),
                             progress=False)
    assert counts == {'videos': 2, 'crops': 5}


def test_flip_mirrors_both_crops_and_the_target(tmp_path):
    from siamsa_core.training.config import AugmentConfig
    from siamsa_core.training.pairs import PairDataset

    image = np.full((120, 160, 3), 40, np.uint8)
    image[30:70, 50:80] = (200, 120, 60)  # box x=50, y=30, w=30, h=40
    image[30:70, 50:55] = 255             # a bright left edge: the flip moves it right
    cv2.imwrite(str(tmp_path / 'f.jpg'), image)
    track = Track('v/1', 'v', (0, 1), (str(tmp_path / 'f.jpg'),) * 2,
                  np.tile([50.0, 30.0, 30.0, 40.0], (2, 1)), 1, False)
    sampler = PairSampler([[track]], [1.0], negative=0.0, seed=3)
    items = [PairDataset(sampler, AugmentConfig(flip=p), 4)[2] for p in (0.0, 1.0)]
    for key in ('template', 'search'):
        assert np.array_equal(items[1][key].numpy(), items[0][key].numpy()[:, :, ::-1])
    plain, mirrored = items[0]['target'].numpy(), items[1]['target'].numpy()
    assert mirrored[0] == -plain[0] and np.array_equal(mirrored[1:], plain[1:])
    # The object in the mirrored search crop sits where the mirrored target says.
    search = items[1]['search'].numpy()
    xs = np.nonzero((search[0] > 100).any(axis=0))[0]
    assert abs((xs.min() + xs.max()) / 2 - (287 - 1) / 2 - mirrored[0]) <= 1.5


def test_stretched_crop_puts_the_target_where_it_says():
    image = np.zeros((200, 300, 3), np.uint8)
    image[50:90, 100:160] = 255  # box x=100, y=50, w=60, h=40
    crop, target = crop_around(image, [100, 50, 60, 40], 287, 143.5, (20.0, -10.0), (0, 0, 0),
                               stretch=2.25)
    assert target.tolist() == pytest.approx([20.0, -10.0, 180.0, 80.0 / 1.5])
    ys, xs = np.nonzero(crop[:, :, 0] > 127)
    centre = (287 - 1) / 2
    assert abs((xs.min() + xs.max()) / 2 - centre - 20) <= 1
    assert abs((ys.min() + ys.max()) / 2 - centre + 10) <= 1
    assert abs(xs.max() - xs.min() + 1 - 180) <= 2 and abs(ys.max() - ys.min() + 1 - 53.3) <= 2


def test_aspect_jitter_spreads_the_target_shapes_and_keeps_old_pairs(tmp_path):
    from siamsa_core.training.config import AugmentConfig
    from siamsa_core.training.pairs import PairDataset

    image = np.full((240, 320, 3), 40, np.uint8)
    image[80:160, 140:180] = (200, 120, 60)  # a tall 40x80 box
    cv2.imwrite(str(tmp_path / 'f.jpg'), image)
    track = Track('v/1', 'v', (0, 1), (str(tmp_path / 'f.jpg'),) * 2,
                  np.tile([140.0, 80.0, 40.0, 80.0], (2, 1)), 1, False)
    sampler = PairSampler([[track]], [1.0], negative=0.0, seed=5)
    plain = PairDataset(sampler, AugmentConfig(), 64)
    jittered = PairDataset(sampler, AugmentConfig(pair_aspect=0.5, search_aspect=0.2), 64)
    ratios = {name: [float(d[i]['target'][2] / d[i]['target'][3]) for i in range(64)]
              for name, d in (('plain', plain), ('jittered', jittered))}
    assert max(ratios['plain']) == pytest.approx(0.5) == min(ratios['plain'])
    # Aspect ratio times exp(U(-0.7, 0.7)): 0.5 spreads over about 0.25 .. 1.0.
    assert max(ratios['jittered']) > 0.85 and min(ratios['jittered']) < 0.3
    # Off by default: the pairs of configs without it are unchanged.
    again = PairDataset(sampler, AugmentConfig(pair_aspect=0.0), 64)
    assert np.array_equal(again[3]['search'].numpy(), plain[3]['search'].numpy())


def test_log_scale_jitter_grows_as_often_as_it_shrinks(tmp_path):
    from siamsa_core.training.pairs import augmented_crop

    image = np.full((240, 320, 3), 40, np.uint8)
    box = (140.0, 80.0, 40.0, 40.0)
    nominal = augmented_crop(image, box, 287, 0.0, 0.0, 0.0, 0.0, 0.0,
                             np.random.default_rng(0))[1][2]
    logs = {}
    for log_scale in (False, True):
        rng = np.random.default_rng(1)
        logs[log_scale] = np.log([augmented_crop(image, box, 287, 0.0, 0.45, 0.0, 0.0, 0.0, rng,
                                                 log_scale=log_scale)[1][2] / nominal
                                  for _ in range(400)])
    # The release's 1 +- 0.45: log scale in [log 0.55, log 1.45] = [-0.60, 0.37], mean below 0.
    assert logs[False].min() < -0.55 and logs[False].max() < 0.38 and logs[False].mean() < -0.02
    # Log-uniform: [-0.37, 0.37], centred.
    assert abs(logs[True].min() + logs[True].max()) < 0.03 and logs[True].max() < 0.38
    assert abs(logs[True].mean()) < 0.03


def test_patch_source_draws_seeded_random_boxes_inside_the_frames():
    from siamsa_core.training.sources import PATCH_ASPECT_RANGE, load_tracks

    root = os.path.join(SHARED_DATASETS, 'train')
    source = SourceConfig('patches', root, patches_per_frame=3, patch_frame_step=5,
                          videos=('OTB_Human3', 'UAV123_10fps_car10'))
    tracks = load_tracks(source, exclude=('UAV123_10fps_car10',))
    assert tracks and all('UAV123_10fps_car10' not in t.name for t in tracks)
    again = load_tracks(source, exclude=('UAV123_10fps_car10',))
    assert all(np.array_equal(a.boxes_xywh, b.boxes_xywh) for a, b in zip(tracks, again))
    frame = cv2.imread(tracks[0].image_paths[0])
    boxes = np.concatenate([t.boxes_xywh for t in tracks])
    assert (boxes[:, 0] >= 0).all() and (boxes[:, 1] >= 0).all()
    assert (boxes[:, 0] + boxes[:, 2] <= frame.shape[1]).all()
    assert (boxes[:, 1] + boxes[:, 3] <= frame.shape[0]).all()
    aspects = boxes[:, 2] / boxes[:, 3]
    assert aspects.min() >= PATCH_ASPECT_RANGE[0] - 1e-6 and aspects.max() > 1.5
    assert len({tuple(b) for b in boxes}) == len(boxes)
    assert all(len(t) == 1 and t.frame_range == 0 for t in tracks)


def test_patch_source_on_a_still_image_collection_bounds_boxes_by_each_image():
    from siamsa_core.training.sources import load_tracks

    root = os.path.join(SHARED_DATASETS, 'train_images')
    source = SourceConfig('patches', root, patches_per_frame=2, patch_frame_step=40)
    tracks = load_tracks(source)
    images = sorted({t.image_paths[0] for t in tracks})
    assert len(tracks) == 2 * len(images) and len(images) >= 20
    assert len({os.path.dirname(p) for p in images}) >= 5   # several groups, not one
    for track in tracks:
        height, width = cv2.imread(track.image_paths[0]).shape[:2]
        x, y, w, h = track.boxes_xywh[0]
        assert x >= 0 and y >= 0 and x + w <= width and y + h <= height
        assert w * h >= 0.02 * width * height - 1e-6
    again = load_tracks(source)
    assert all(np.array_equal(a.boxes_xywh, b.boxes_xywh) for a, b in zip(tracks, again))


def test_paste_distractor_puts_a_look_alike_beside_the_target():
    from siamsa_core.training.pairs import paste_distractor

    search = np.full((287, 287, 3), 40, np.uint8)
    target = np.array([0.0, 0.0, 40.0, 60.0])   # centred 40x60 target
    search[113:173, 123:163] = 200
    other = np.zeros((100, 100, 3), np.uint8)
    other[10:40, 20:40] = (0, 0, 255)            # a 20x30 red object
    rng = np.random.default_rng(0)
    out = paste_distractor(search, target, other, [20, 10, 20, 30], rng)
    assert out is not search and np.array_equal(search[113:173, 123:163], out[113:173, 123:163])
    ys, xs = np.nonzero((out[:, :, 2] > 200) & (out[:, :, 0] < 50))
    height, width = ys.max() - ys.min() + 1, xs.max() - xs.min() + 1
    # At the target's size sqrt(40 * 60) = 49 px times 0.7 .. 1.4, aspect 2:3 kept.
    assert 0.7 * 49 - 2 <= np.sqrt(height * width) <= 1.4 * 49 + 2
    assert width / height == pytest.approx(2 / 3, abs=0.06)
    # No room beside a target that fills the crop: unchanged.
    assert paste_distractor(search, np.array([0.0, 0.0, 287.0, 287.0]), other,
                            [20, 10, 20, 30], rng) is search


def test_distractor_pairs_keep_target_and_labels_and_old_pairs(tmp_path):
    from siamsa_core.training.config import AugmentConfig
    from siamsa_core.training.pairs import PairDataset

    frames = []
    for key, colour in (('a', (200, 120, 60)), ('b', (0, 0, 255))):
        image = np.full((240, 320, 3), 40, np.uint8)
        image[80:140, 140:180] = colour
        cv2.imwrite(str(tmp_path / f'{key}.jpg'), image)
        frames.append(Track(f'{key}/1', key, (0, 1), (str(tmp_path / f'{key}.jpg'),) * 2,
                            np.tile([140.0, 80.0, 40.0, 60.0], (2, 1)), 1, False))
    sampler = PairSampler([frames], [1.0], negative=0.0, seed=2)
    plain = PairDataset(sampler, AugmentConfig(), 16)
    pasted = PairDataset(sampler, AugmentConfig(distractor=1.0), 16)
    changed = 0
    for i in range(16):
        before, after = plain[i], pasted[i]
        assert np.array_equal(before['target'].numpy(), after['target'].numpy())
        assert np.array_equal(before['template'].numpy(), after['template'].numpy())
        changed += not np.array_equal(before['search'].numpy(), after['search'].numpy())
    assert changed >= 12
    # Off by default: the pairs of configs without it are unchanged.
    again = PairDataset(sampler, AugmentConfig(distractor=0.0), 16)
    assert np.array_equal(again[5]['search'].numpy(), plain[5]['search'].numpy())
