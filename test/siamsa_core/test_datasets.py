"""The UAMT-layout reader on small fixtures, including every malformed case."""

import os

import cv2
import numpy as np
import pytest

from siamsa_core import DatasetError
from siamsa_core.datasets import UAMTDataset, read_boxes_xywh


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
