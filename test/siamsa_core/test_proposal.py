"""Click-to-track proposals (siamsa_core.tracking.proposal) with a tracker double whose
"network" regresses part of the way towards a known object box, and the real bundled model on
a synthetic target."""

import numpy as np
import pytest

from siamsa_core.errors import ConfigError, InvalidInputError
from siamsa_core.evaluation.metrics import overlap_ratio
from siamsa_core.tracking.proposal import ProposalConfig, network_box, propose_box

OBJECT_XYWH = np.array([200.0, 100.0, 80.0, 40.0])


class Probe:
    """A state: the tracker's centre (pixel-centre coordinates) and size."""

    def __init__(self, box):
        x, y, w, h = box
        self.center_xy = np.array([x + (w - 1) / 2, y + (h - 1) / 2])
        self.size_wh = np.array([w, h])


class RegressingTracker:
    """Regresses ``keep`` of the template's log-size error (the real network keeps some of
    it too) and the object's centre; ``nan`` makes it answer NaN."""

    def __init__(self, keep=0.5, nan=False):
        self.keep, self.nan, self.calls = keep, nan, 0

    def start(self, image, box):
        return Probe(box)

    def search_box(self, state, image):
        self.calls += 1
        if self.nan:
            return np.full(4, np.nan)
        error_log = np.log(state.size_wh) - np.log(OBJECT_XYWH[2:])
        size = np.exp(np.log(OBJECT_XYWH[2:]) + self.keep * error_log)
        centre = OBJECT_XYWH[:2] + OBJECT_XYWH[2:] / 2 - 0.5
        return np.concatenate([centre - state.center_xy, size])


def iou(box):
    return float(overlap_ratio(np.asarray([box]), OBJECT_XYWH[None])[0])


IMAGE = np.zeros((300, 400, 3), np.uint8)
CLICK = (243.0, 118.0)


def test_iterations_walk_the_box_to_the_object():
    tracker = RegressingTracker(keep=0.5)
    ious = [iou(propose_box(IMAGE, CLICK, tracker, ProposalConfig(iterations=n, gain=1.0)))
            for n in range(5)]
    assert all(b > a for a, b in zip(ious, ious[1:])), ious
    assert ious[-1] > 0.85
    # with keep 0.5 a gain of 2 undoes the damping: exact after one round
    assert iou(propose_box(IMAGE, CLICK, tracker, ProposalConfig(iterations=1, gain=2.0))) \
        == pytest.approx(1.0)
    assert tracker.calls == 1 + 2 + 3 + 4 + 1


def test_zero_iterations_is_the_start_box_on_the_click():
    box = propose_box(IMAGE, CLICK, RegressingTracker(),
                      ProposalConfig(iterations=0, start_frac=0.1))
    assert box == pytest.approx((CLICK[0] - 15, CLICK[1] - 15, 30, 30))


def test_the_click_stays_inside_the_box_and_the_box_inside_the_image():
    corner = (2.0, 297.0)
    box = propose_box(IMAGE, corner, RegressingTracker(keep=0.0), ProposalConfig(gain=1.0))
    x, y, w, h = box
    assert x <= corner[0] <= x + w and y <= corner[1] <= y + h
    assert x >= 0 and y >= 0 and x + w <= 400 and y + h <= 300


def test_a_network_without_an_answer_keeps_the_last_box():
    box = network_box(RegressingTracker(nan=True), IMAGE, CLICK,
                      ProposalConfig(start_frac=0.1))
    assert np.all(np.isfinite(box))
    assert box[2:] == pytest.approx([30.0, 30.0])


@pytest.mark.parametrize('click', [(-1.0, 10.0), (400.0, 10.0), (10.0, 300.0),
                                   (float('nan'), 10.0), (10.0, float('inf'))])
def test_clicks_outside_the_image_are_refused(click):
    with pytest.raises(InvalidInputError, match='outside'):
        propose_box(IMAGE, click, RegressingTracker())


@pytest.mark.parametrize('changes', [{'start_frac': 0.0}, {'start_frac': 1.5},
                                     {'iterations': -1}, {'gain': 0.0}, {'gain': 5.0},
                                     {'refine': 'magic'}, {'min_size_px': 0.5},
                                     {'grabcut_grow': 0.5}])
def test_bad_settings_are_refused(changes):
    with pytest.raises(ConfigError):
        ProposalConfig(**changes)


def test_bundled_model_proposes_boxes_on_real_first_frames():
    """The real network on the first frames of six ``train`` sequences (never ``val``): every
    box holds the click and lies in the image, and most overlap the truth (a regression guard;
    the measured figures come from scripts/click_proposal_report.py)."""
    import os

    import siamsa_core
    from siamsa_core.bundled import bundled_graphs
    from siamsa_core.datasets import UAMTDataset, read_image_bgr
    from siamsa_core.deploy.builder import build_backend
    from test.conftest import SHARED

    root = os.path.join(SHARED, 'datasets', 'train')
    if not os.path.isdir(root):
        raise FileNotFoundError(f'test data missing: {root} (set SIAMSA_SHARED)')
    backend = build_backend(None, 'onnx', 'fp32', onnx_dir=bundled_graphs(), num_threads=1)
    tracker = siamsa_core.SiamSATracker(backend)
    dataset = UAMTDataset(root)
    ious = []
    for name in dataset.video_names[:6]:
        video = dataset.video(name)
        truth = np.asarray(video.gt_xywh[0], float)
        image = read_image_bgr(video.frame_paths[0])
        click = (truth[0] + truth[2] / 2, truth[1] + truth[3] / 2)
        x, y, w, h = propose_box(image, click, tracker)
        assert x <= click[0] <= x + w and y <= click[1] <= y + h, name
        assert x >= 0 and y >= 0 and x + w <= image.shape[1] and y + h <= image.shape[0]
        ious.append(float(overlap_ratio(np.asarray([[x, y, w, h]]), truth[None])[0]))
    assert np.median(ious) > 0.3, ious
