"""Teacher pseudo-tracks: NanoTrack v2 on a synthetic clip, the filters, the written layout."""

import os

import cv2
import numpy as np
import pytest

from siamsa_core.cli import main
from siamsa_core.datasets import UAMTDataset
from siamsa_core.errors import ConfigError
from siamsa_core.training import teacher
from siamsa_core.training.config import SourceConfig
from siamsa_core.training.sources import uamt_tracks
from test.conftest import SHARED

PEERS = os.path.join(SHARED, 'peers')
FRAMES = 12
SIDE = 32
FLAT_X = 200  # columns from here on are one flat grey


def _clip(root, frames=FRAMES):
    """A textured square moving 4, 2 px per frame on a noisy background with a flat band on
    the right; ``root`` in the UAMT layout. Returns the square's boxes ``(frames, 4)``."""
    rng = np.random.default_rng(0)
    cells = (rng.integers(0, 2, (SIDE // 4, SIDE // 4)) * 255).astype(np.uint8)
    cells = cv2.resize(cells, (SIDE, SIDE), interpolation=cv2.INTER_NEAREST)
    texture = cv2.merge([cells, 255 - cells, cells // 2])
    folder = os.path.join(root, 'data_seq', 'square')
    os.makedirs(folder)
    os.makedirs(os.path.join(root, 'anno'))
    boxes = []
    for i in range(frames):
        image = np.clip(rng.normal(110, 25, (192, 256, 3)), 0, 255).astype(np.uint8)
        image[:, FLAT_X:] = 90
        x, y = 30 + 4 * i, 60 + 2 * i
        image[y:y + SIDE, x:x + SIDE] = texture
        cv2.imwrite(os.path.join(folder, f'{i + 1:06d}.jpg'), image)
        boxes.append((x, y, SIDE, SIDE))
    with open(os.path.join(root, 'anno', 'square.txt'), 'w', encoding='utf-8') as handle:
        handle.writelines(','.join(str(v) for v in b) + '\n' for b in boxes)
    return np.asarray(boxes, np.float64)


@pytest.fixture(scope='module')
def clip(tmp_path_factory):
    root = str(tmp_path_factory.mktemp('teacher') / 'train')
    return root, _clip(root)


@pytest.fixture(scope='module')
def make_teacher():
    cv2.setNumThreads(1)
    return teacher.teacher_factory(PEERS)


def _follow(root, make_teacher, seed, **settings):
    video = UAMTDataset(root).video('square')
    config = teacher.TeacherConfig(max_length=FRAMES, **settings)
    return teacher.follow_seed(make_teacher, teacher.FrameCache(video.frame_paths), 0,
                               len(video), seed, config)


def test_the_teachers_pseudo_track_follows_the_square(clip, make_teacher):
    root, truth = clip
    result = _follow(root, make_teacher, truth[0])
    assert result.reason == 'kept' and result.kept == FRAMES
    iou = teacher.iou_xywh(result.forward_xywh[:result.kept], truth[:result.kept])
    assert iou.min() > 0.6
    assert np.all(result.forward_scores[:result.kept] >= 0.5)


def test_forward_backward_rejects_a_seed_on_a_flat_region(clip, make_teacher):
    root, _ = clip
    # The teacher is confident on the flat band (scores > 0.9), but its box wanders and the
    # backward run does not come back to the seed.
    result = _follow(root, make_teacher, (FLAT_X + 5, 40, 40, 40))
    assert result.kept == 0 and result.reason in ('round_trip', 'short')


def test_seed_boxes_skip_flat_regions_and_the_labelled_box(clip):
    root, truth = clip
    image = cv2.imread(UAMTDataset(root).video('square').frame_paths[0])
    config = teacher.TeacherConfig(min_edge_density=0.05, max_label_iou=0.1)
    boxes, flat = teacher.seed_boxes(image, 30, np.random.default_rng(1), config, truth[0])
    assert len(boxes) + flat == 30 and len(boxes) > 20
    integral = teacher._edge_integral(image)
    for box in boxes:
        assert box[0] + box[2] <= image.shape[1] and box[1] + box[3] <= image.shape[0]
        assert teacher.edge_density(integral, box) >= 0.05
        assert teacher.iou_xywh(np.asarray(box), truth[0])[0] <= 0.1
        assert not (box[0] >= FLAT_X)  # a box inside the flat band has no edges
    again, _ = teacher.seed_boxes(image, 30, np.random.default_rng(1), config, truth[0])
    assert again == boxes
    mser = teacher.TeacherConfig(proposals='mser', max_label_iou=1.0)
    proposed, flat = teacher.seed_boxes(image, 3, np.random.default_rng(1), mser, truth[0])
    assert len(proposed) + flat == 3 and proposed
    assert max(teacher.iou_xywh(np.asarray(proposed), np.tile(truth[0], (len(proposed), 1))))\
        > 0.5  # the square is a stable region


def _written(tmp_path, root):
    tracks = [teacher.PseudoTrack('train', 'square', (2, 3, 4),
                                  np.array([[1, 2, 30, 40], [2, 3, 30, 40], [3, 4, 31, 41]],
                                           np.float64), np.array([1.0, 0.9, 0.8])),
              teacher.PseudoTrack('train', 'square', (0, 1),
                                  np.array([[5, 6, 20, 20], [6, 6, 20, 21]], np.float64),
                                  np.array([1.0, 0.95]))]
    out = str(tmp_path / 'teacher' / 'train')
    counts = teacher.write_pseudo_tracks(tracks, root, out, {'seed': 0})
    return out, tracks, counts


def test_written_tracks_link_the_original_frames(clip, tmp_path):
    root, _ = clip
    out, tracks, counts = _written(tmp_path, root)
    assert counts == {'tracks': 2, 'frames': 5}
    originals = UAMTDataset(root).video('square').frame_paths
    names = sorted(os.listdir(os.path.join(out, 'anno')))
    assert names == ['square__t001.txt', 'square__t002.txt']
    for name, track in zip(('square__t001', 'square__t002'), tracks):
        folder = os.path.join(out, 'data_seq', name)
        links = sorted(os.listdir(folder))
        assert links == [f'{k:06d}.jpg' for k in range(1, len(track) + 1)]
        for link, frame in zip(links, track.frame_indices):
            path = os.path.join(folder, link)
            assert os.path.islink(path)
            assert os.readlink(path) == os.path.abspath(originals[frame])
        with open(os.path.join(out, 'anno', name + '.txt'), encoding='utf-8') as handle:
            lines = handle.read().splitlines()
        assert len(lines) == len(track)
        np.testing.assert_allclose([[float(v) for v in line.split(',')] for line in lines],
                                   track.boxes_xywh)
    with pytest.raises(ConfigError, match='already holds'):
        teacher.write_pseudo_tracks(tracks, root, out)
    assert teacher.write_pseudo_tracks(tracks[:1], root, out, overwrite=True)['tracks'] == 1
    assert sorted(os.listdir(os.path.join(out, 'anno'))) == ['square__t001.txt']
    assert len(os.listdir(os.path.join(root, 'data_seq', 'square'))) == FRAMES


def test_the_uamt_reader_reads_the_written_tracks(clip, tmp_path):
    root, _ = clip
    out, tracks, _ = _written(tmp_path, root)
    read = uamt_tracks(SourceConfig('uamt', out))
    assert [t.name for t in read] == ['train/square__t001', 'train/square__t002']
    assert {t.video_key for t in read} == {'train/square'}  # never each other's negatives
    originals = UAMTDataset(root).video('square').frame_paths
    for got, track in zip(read, tracks):
        np.testing.assert_allclose(got.boxes_xywh, track.boxes_xywh)
        assert [os.path.realpath(p) for p in got.image_paths] == \
            [os.path.realpath(originals[i]) for i in track.frame_indices]
        assert cv2.imread(got.image_paths[0]) is not None
    assert uamt_tracks(SourceConfig('uamt', out), exclude=['square__t001'])[0].name == \
        'train/square__t002'


def test_pseudo_tracks_end_to_end_and_the_cli(clip, make_teacher, tmp_path, capsys):
    root, _ = clip
    config = teacher.TeacherConfig(seeds_per_frame=2, seed_frame_step=6, max_length=6)
    tracks, counts = teacher.pseudo_tracks(root, PEERS, config, make_teacher=make_teacher)
    assert counts.seeds == 4 and counts.tracks == len(tracks) == counts.outcomes['kept']
    assert counts.frames == sum(len(t) for t in tracks)
    for track in tracks:
        assert track.collection == 'train' and track.video == 'square'
        assert len(track.boxes_xywh) == len(track.scores) == len(track) >= config.min_length
        assert list(track.frame_indices) == list(range(track.frame_indices[0],
                                                       track.frame_indices[0] + len(track)))
    out = str(tmp_path / 'cli' / 'train')
    assert main(['prepare', '--kind', 'teacher', '--root', root, '--peers', PEERS, '--out', out,
                 '--seeds-per-frame', '2', '--seed-frame-step', '6', '--max-length', '6',
                 '--no-progress']) == 0
    summary = capsys.readouterr().out
    assert f'{counts.tracks} pseudo tracks, {counts.frames} frames' in summary
    assert 'acceptance' in summary
    assert len(os.listdir(os.path.join(out, 'anno'))) == counts.tracks


def test_truth_check_scores_the_labelled_seeds(clip, make_teacher):
    root, _ = clip
    strict = teacher.TeacherConfig(seed_frame_step=6, max_length=6, min_fb_iou=0.6)
    loose = teacher.TeacherConfig(seed_frame_step=6, max_length=6, min_fb_iou=0.0)
    results = teacher.truth_check(root, PEERS, [strict, loose], make_teacher=make_teacher)
    for result in results:
        assert result['seeds'] == 2 and result['kept'] == 2
        assert result['frames_all'] == 10 and result['median_all'] > 0.6
        assert result['share50_kept'] == 1.0


@pytest.mark.parametrize('settings', [
    {'seeds_per_frame': 0}, {'seed_frame_step': 0}, {'max_length': 1}, {'min_length': 1},
    {'min_score': 1.5}, {'min_fb_iou': -0.1}, {'min_score': float('nan')},
    {'max_label_iou': 2.0}, {'fb_retries': -1}, {'seeds_per_frame': 1.5},
    {'proposals': 'saliency'}])
def test_bad_settings_raise_config_errors(settings):
    with pytest.raises(ConfigError):
        teacher.TeacherConfig(**settings)


def test_bad_paths_raise_config_errors(clip, tmp_path, capsys):
    root, _ = clip
    with pytest.raises(ConfigError, match='model file not found'):
        teacher.teacher_factory(str(tmp_path))
    with pytest.raises(ConfigError, match='--peers'):
        teacher.teacher_factory(None)
    with pytest.raises(ConfigError, match='named like the source collection'):
        teacher.check_output_dir(root, str(tmp_path / 'pseudo'))
    with pytest.raises(ConfigError, match='source collection itself'):
        teacher.check_output_dir(root, root)
    base = ['prepare', '--kind', 'teacher', '--root', root, '--out', str(tmp_path / 'train')]
    assert main(base + ['--peers', str(tmp_path), '--no-progress']) == 2
    assert 'model file not found' in capsys.readouterr().err
    assert main(base + ['--peers', PEERS, '--min-fb-iou', '1.5']) == 2
    assert 'min_fb_iou must be a number in [0, 1]' in capsys.readouterr().err
