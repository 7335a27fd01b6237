"""The OPE runner: release protocol for line 1, file format, speed summary."""

import json
import os

import numpy as np

from siamsa_core.datasets import UAMTDataset, read_boxes_xywh
from siamsa_core.runs.ope import format_box_line, release_init_box, run_ope
from test.siamsa_core.datasets.test_datasets import make_dataset


class IdentityTracker:
    """Returns the init box for every frame (the got-10k toolkit's test double)."""

    def init(self, image, box):
        self.box = list(box)

    def update(self, image):
        return self.box


def test_release_init_box():
    assert release_init_box([10, 20, 30, 40]) == [10.5, 20.5, 30.0, 40.0]
    assert format_box_line([10.5, 20.5, 30.0, 40.0]) == '10.5,20.5,30.0,40.0'
    assert format_box_line(np.array([1 / 3, 2.0, 3.0, 4.0])) == '0.3333333333333333,2.0,3.0,4.0'


def test_run_ope_writes_release_files(tmp_path):
    root = make_dataset(tmp_path / 'data', {'a': 4, 'b': 3})
    out = str(tmp_path / 'results')
    logged = []
    runs = run_ope(IdentityTracker, UAMTDataset(root), out, progress=False, log=logged.append)
    assert set(runs) == {'a', 'b'} and len(logged) == 3
    boxes = read_boxes_xywh(os.path.join(out, 'a.txt'))
    assert boxes.shape == (4, 4)
    assert boxes[0].tolist() == [10.5, 12.5, 16.0, 16.0] and (boxes == boxes[0]).all()
    with open(os.path.join(out, 'speed.json')) as handle:
        speed = json.load(handle)
    assert speed['total_tracked_frames'] == 5 and speed['videos']['b']['frames'] == 3
