"""The UAMT-layout reader on small fixtures, including every malformed case."""

import json
import os

import cv2
import numpy as np
import pytest

from siamsa_core import DatasetError
from siamsa_core.datasets import (FolderDataset, JSONIndexDataset, UAMTDataset, open_dataset,
                                  read_boxes_xywh)


def make_dataset(root, videos=None, frames=4, size=(48, 64)):
    """Write a tiny UAMT-layout dataset with a bright square moving right; returns root."""
    videos = videos or {'seq_a': frames}
    for name, count in videos.items():
        folder = os.path.join(root, 'data_seq', name)
        os.makedirs(folder, exist_ok=True)
        os.makedirs(os.path.join(root, 'anno'), exist_ok=True)
        lines = []
        for i in range(count):
            image = np.full(size + (3,), 40, np.uint8)
            x, y = 10 + 2 * i, 12
            image[y:y + 16, x:x + 16] = 220
            cv2.imwrite(os.path.join(folder, f'{i + 1:06d}.jpg'), image)
            lines.append(f'{x},{y},16,16')
        with open(os.path.join(root, 'anno', name + '.txt'), 'w') as handle:
            handle.write('\n'.join(lines) + '\n')
    return str(root)


def test_reads_videos_and_boxes(tmp_path):
    root = make_dataset(tmp_path, {'b': 3, 'a': 5})
    dataset = UAMTDataset(root)
    assert dataset.video_names == ['a', 'b']
    video = dataset.video('a')
    assert len(video) == 5 and video.gt_xywh.shape == (5, 4)
    assert [os.path.basename(p) for p in video.frame_paths][:2] == ['000001.jpg', '000002.jpg']
    frame = next(video.frames())
    assert frame.dtype == np.uint8 and frame.shape == (48, 64, 3)
    assert UAMTDataset(root, ['b']).video_names == ['b']


def test_nan_rows_and_separators(tmp_path):
    path = tmp_path / 'gt.txt'
    path.write_text('1,2,3,4\nnan,nan,nan,nan\n5\t6\t7\t8\n\n9 10 11 12\n')
    boxes = read_boxes_xywh(str(path))
    assert boxes.shape == (4, 4) and np.isnan(boxes[1]).all()
    assert boxes[3].tolist() == [9, 10, 11, 12]


def test_errors(tmp_path):
    with pytest.raises(DatasetError, match='not in the UAMT layout'):
        UAMTDataset(str(tmp_path))
    root = make_dataset(tmp_path / 'd', {'a': 3})
    with pytest.raises(DatasetError, match='not in'):
        UAMTDataset(root, ['zzz'])
    anno = os.path.join(root, 'anno', 'a.txt')
    with open(anno, 'a') as handle:
        handle.write('1,2,3,4\n')
    with pytest.raises(DatasetError, match='3 frames but 4 ground-truth lines'):
        UAMTDataset(root).video('a')
    with open(anno, 'w') as handle:
        handle.write('1,2,3,4\n1,2,x,4\n1,2,3,4\n')
    with pytest.raises(DatasetError, match=r'a.txt:2: cannot parse'):
        UAMTDataset(root).video('a')
    with open(anno, 'w') as handle:
        handle.write('1,2,3\n')
    with pytest.raises(DatasetError, match='expected 4 values'):
        UAMTDataset(root).video('a')
    for name in os.listdir(os.path.join(root, 'data_seq', 'a')):
        os.remove(os.path.join(root, 'data_seq', 'a', name))
    with pytest.raises(DatasetError, match='no images'):
        UAMTDataset(root).video('a')


def test_attributes_are_optional(tmp_path):
    root = make_dataset(tmp_path, {'a': 2})
    assert UAMTDataset(root).video('a').attributes == []
    os.makedirs(os.path.join(root, 'attr'))
    with open(os.path.join(root, 'attr', 'a.txt'), 'w') as handle:
        handle.write('SV,FM\n')
    assert UAMTDataset(root).video('a').attributes == ['SV', 'FM']


def test_attribute_flags_use_names(tmp_path):
    root = make_dataset(tmp_path, {'a': 2})
    os.makedirs(os.path.join(root, 'attr'))
    flags = os.path.join(root, 'attr', 'a.txt')
    with open(flags, 'w') as handle:
        handle.write('1,0,0,1,0,0,0,0,0,0,0,1\n')
    assert UAMTDataset(root).video('a').attributes == ['SV', 'FM', 'SOB']
    with open(os.path.join(root, 'attr', 'names.txt'), 'w') as handle:
        handle.write('SV\nWD\n')
    with pytest.raises(DatasetError, match='12 attribute flags but 2 attribute names'):
        UAMTDataset(root).video('a')
    with open(flags, 'w') as handle:
        handle.write('0,1\n')
    assert UAMTDataset(root).video('a').attributes == ['WD']
    assert UAMTDataset(root).video_names == ['a']


def test_missing_frame_is_named(tmp_path):
    root = make_dataset(tmp_path, {'a': 4})
    os.remove(os.path.join(root, 'data_seq', 'a', '000003.jpg'))
    with pytest.raises(DatasetError, match='frame number 3 is missing'):
        UAMTDataset(root).video('a')


def write_json_index(root, attributes=('SV',)):
    """Write a pysot-toolkit JSON index over a make_dataset() folder; returns its path."""
    index = {}
    for name in sorted(os.listdir(os.path.join(root, 'data_seq'))):
        frames = sorted(os.listdir(os.path.join(root, 'data_seq', name)))
        gt = read_boxes_xywh(os.path.join(root, 'anno', name + '.txt')).tolist()
        index[name] = {'video_dir': name, 'init_rect': gt[0], 'attr': list(attributes),
                       'img_names': [f'data_seq/{name}/{f}' for f in frames], 'gt_rect': gt}
    path = os.path.join(root, 'tiny.json')
    with open(path, 'w') as handle:
        json.dump(index, handle)
    return path


def test_json_index(tmp_path):
    root = make_dataset(tmp_path / 'd', {'a': 3, 'b': 2})
    path = write_json_index(root)
    dataset = JSONIndexDataset(path)
    assert dataset.name == 'tiny' and dataset.video_names == ['a', 'b']
    video = dataset.video('a')
    np.testing.assert_array_equal(video.gt_xywh, UAMTDataset(root).video('a').gt_xywh)
    assert video.attributes == ['SV'] and len(video) == 3
    assert os.path.isfile(video.frame_paths[0])
    assert JSONIndexDataset(path, ['b']).video_names == ['b']
    with open(path) as handle:
        index = json.load(handle)
    index['a']['img_names'][1] = 'data_seq/a/missing.jpg'
    del index['b']['gt_rect']
    with open(path, 'w') as handle:
        json.dump(index, handle)
    with pytest.raises(DatasetError, match=r'1 frame\(s\) missing, e.g. .*missing.jpg'):
        JSONIndexDataset(path).video('a')
    with pytest.raises(DatasetError, match=r"missing keys \['gt_rect'\]"):
        JSONIndexDataset(path).video('b')
    index['b']['gt_rect'] = [[1, 2, 3]]
    with open(path, 'w') as handle:
        json.dump(index, handle)
    with pytest.raises(DatasetError, match='gt_rect is not a list of x,y,w,h boxes'):
        JSONIndexDataset(path).annotation('b')
    with open(path, 'w') as handle:
        handle.write('{not json')
    with pytest.raises(DatasetError, match='cannot read JSON index'):
        JSONIndexDataset(path)


def make_folder_dataset(root, videos, with_img_dir=True):
    """Write OTB-style folders <root>/<video>/[img/]*.jpg + groundtruth_rect.txt."""
    source = make_dataset(os.path.join(root, '_uamt'), videos)
    for name in videos:
        folder = os.path.join(root, 'otb', name)
        image_dir = os.path.join(folder, 'img') if with_img_dir else folder
        os.makedirs(image_dir)
        for frame in os.listdir(os.path.join(source, 'data_seq', name)):
            os.rename(os.path.join(source, 'data_seq', name, frame),
                      os.path.join(image_dir, frame))
        os.rename(os.path.join(source, 'anno', name + '.txt'),
                  os.path.join(folder, 'groundtruth_rect.txt'))
    return os.path.join(root, 'otb')


def test_folder_dataset(tmp_path):
    root = make_folder_dataset(str(tmp_path), {'x': 3, 'y': 2})
    dataset = FolderDataset(root)
    assert dataset.video_names == ['x', 'y']
    assert len(dataset.video('x')) == 3
    assert dataset.video('x').gt_xywh[0].tolist() == [10, 12, 16, 16]
    flat = make_folder_dataset(str(tmp_path / 'flat'), {'z': 2}, with_img_dir=False)
    assert len(FolderDataset(flat).video('z')) == 2
    with open(os.path.join(root, 'y', 'groundtruth_rect.txt'), 'a') as handle:
        handle.write('1,2,3,4\n')
    with pytest.raises(DatasetError, match='2 frames but 3 ground-truth lines'):
        FolderDataset(root).video('y')


def test_open_dataset_picks_the_reader(tmp_path):
    uamt = make_dataset(tmp_path / 'u', {'a': 2})
    assert isinstance(open_dataset(uamt), UAMTDataset)
    index = write_json_index(uamt)
    assert isinstance(open_dataset(index), JSONIndexDataset)
    folder = make_folder_dataset(str(tmp_path / 'f'), {'x': 2})
    assert isinstance(open_dataset(folder), FolderDataset)
    os.makedirs(tmp_path / 'j')
    os.rename(index, tmp_path / 'j' / 'index.json')
    assert isinstance(open_dataset(str(tmp_path / 'j')), JSONIndexDataset)
    os.makedirs(tmp_path / 'empty')
    with pytest.raises(DatasetError, match='unknown dataset layout'):
        open_dataset(str(tmp_path / 'empty'))
    with pytest.raises(DatasetError, match='dataset not found'):
        open_dataset(str(tmp_path / 'nope'))
