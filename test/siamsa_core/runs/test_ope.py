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


class ShiftTracker:
    """A SiamSATracker stand-in: ``step`` moves the state's box 2 px right (the square's motion
    in ``make_dataset``) and records the states it was given."""

    def __init__(self):
        self.states = []

    def start(self, image, box):
        from siamsa_core.tracking.tracker import TrackerState

        x, y, w, h = box
        return TrackerState(np.array([x + (w - 1) / 2, y + (h - 1) / 2]), np.array([w, h]),
                            np.zeros(3), features=('template',))

    def step(self, state, image):
        from siamsa_core.tracking.tracker import TrackResult

        self.states.append(state)
        (cx, cy), (w, h) = state.center_xy, state.size_wh
        return state, TrackResult((cx - w / 2 + 2, cy - h / 2, w, h), 1.0, 'tracking', 1)


def test_step_ious_start_each_frame_from_the_previous_truth(tmp_path):
    from siamsa_core.runs.ope import step_ious_from_truth

    root = make_dataset(tmp_path / 'data', {'a': 6})
    anno = os.path.join(root, 'anno', 'a.txt')
    lines = open(anno).read().split('\n')
    lines[3] = 'nan,nan,nan,nan'   # frame 4: no truth, so steps 3->4 and 4->5 are skipped
    open(anno, 'w').write('\n'.join(lines))
    video = UAMTDataset(root).video('a')
    tracker = ShiftTracker()
    ious = step_ious_from_truth(tracker, video)
    assert ious.shape == (3,) and np.allclose(ious, 1.0)
    # each step started from the truth of the frame before (x = 10 + 2 i, 16 x 16)
    starts = [s.center_xy[0] - 8 for s in tracker.states]
    assert starts == [10.0, 12.0, 18.0]
    assert all(s.features == ('template',) for s in tracker.states)
