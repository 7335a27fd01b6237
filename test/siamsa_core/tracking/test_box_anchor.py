"""``ModelConfig.box_anchor='previous'``: ``loc`` is decoded against the previous box, and the
training geometry (anchors and targets of a pair) is the tracker's."""

import dataclasses

import numpy as np
import pytest
import torch

from siamsa_core.config import ModelConfig
from siamsa_core.errors import ConfigError
from siamsa_core.geometry import context_size
from siamsa_core.tracking.tracker import SiamSATracker
from siamsa_core.training.config import LossConfig
from siamsa_core.training.labels import Grid, build_targets, previous_anchors
from siamsa_core.training.pairs import augmented_crop, previous_anchor_wh


class PreviousAnchorBackend:
    """A test double: a foreground peak at one cell, fixed ``loc``, and a ``shape`` output
    that would give 142 px square anchors (which ``box_anchor='previous'`` must ignore)."""

    variant = 'iros22'
    template_size = 127
    search_size = 287

    def __init__(self, peak=(10, 10), loc=(0.0, 0.0, 0.0, 0.0), box_anchor='previous'):
        self.peak, self.loc, self.box_anchor = peak, loc, box_anchor

    def template(self, z_crop):
        return 'features'

    def track(self, x_crop, features):
        cls = np.zeros((1, 2, 21, 21), np.float32)
        cls[0, 1][self.peak] = 8.0
        loc = np.zeros((1, 4, 21, 21), np.float32) + np.asarray(
            self.loc, np.float32)[None, :, None, None]
        return {'cls1': cls, 'cls2': cls.copy(), 'cls3': np.zeros((1, 1, 21, 21), np.float32),
                'loc': loc, 'shape': np.full((1, 4, 21, 21), 1.0, np.float32)}


def _frame():
    return np.random.default_rng(0).integers(0, 256, (240, 320, 3), dtype=np.uint8)


def test_config_field_is_checked_and_written_only_when_not_the_release():
    config = ModelConfig.preset('iros22', 0.125)
    assert config.box_anchor == 'apn' and 'box_anchor' not in config.to_dict()
    previous = dataclasses.replace(config, box_anchor='previous')
    assert previous.to_dict()['box_anchor'] == 'previous'
    assert ModelConfig.from_dict(previous.to_dict()) == previous
    with pytest.raises(ConfigError, match='box_anchor'):
        dataclasses.replace(config, box_anchor='template')


@pytest.mark.parametrize('box', [(100.0, 80.0, 40.0, 30.0), (150.0, 60.0, 12.0, 50.0),
                                 (60.0, 100.0, 24.0, 23.0)])
def test_zero_offsets_keep_the_previous_size_whatever_the_shape_output(box):
    tracker = SiamSATracker(PreviousAnchorBackend(loc=(0.0, 0.0, 0.0, 0.0)))
    tracker.init(_frame(), box)
    result = tracker.update(_frame())
    # Centre cell, no offset, no size change: the box stays (the APN shape says 142 x 142 crop
    # px); the release's centre convention (cx = x + (w - 1) / 2 at init) moves it by -0.5 px.
    x, y, w, h = box
    np.testing.assert_allclose(result.box_xywh, (x - 0.5, y - 0.5, w, h), atol=1e-3)


def test_offsets_are_relative_to_the_previous_box():
    log_w, dx = np.log(1.2), 0.25
    tracker = SiamSATracker(PreviousAnchorBackend(peak=(10, 12), loc=(dx, 0.0, log_w, 0.0)))
    box = (100.0, 80.0, 40.0, 30.0)
    tracker.init(_frame(), box)
    state = tracker.state
    result = tracker.update(_frame())
    scale_z = 127 / context_size(40.0, 30.0, 0.5)
    # Cell (10, 12) is 16 crop px right of the centre; dx is in units of the anchor width.
    expected_cx = state.center_xy[0] + (16 + dx * 40.0 * scale_z) / scale_z
    cx = result.box_xywh[0] + result.box_xywh[2] / 2
    assert cx == pytest.approx(expected_cx, abs=1e-3)
    # The width moves towards 1.2 x 40 px by the tracker's size learning rate, the height stays.
    assert 40.0 < result.box_xywh[2] < 48.0 and result.box_xywh[3] == pytest.approx(30.0)


def test_the_release_default_still_decodes_the_apn_anchors():
    tracker = SiamSATracker(PreviousAnchorBackend(box_anchor='apn'))
    tracker.init(_frame(), (100.0, 80.0, 40.0, 30.0))
    width = tracker.update(_frame()).box_xywh[2]
    assert width > 40.0  # pulled towards the 142 crop px (78 px) anchor of shape
    with pytest.raises(ConfigError, match='box_anchor'):
        SiamSATracker(PreviousAnchorBackend(box_anchor='shape'))


@pytest.mark.parametrize('box_wh', [(40.0, 30.0), (12.0, 50.0), (90.0, 20.0)])
def test_training_anchor_is_the_trackers_and_the_unjittered_target(box_wh):
    # The tracker's anchor: the previous size in search-crop px.
    w, h = box_wh
    tracker_anchor = np.array(box_wh) * 127 / context_size(w, h, 0.5)
    np.testing.assert_allclose(previous_anchor_wh(box_wh), tracker_anchor, rtol=1e-9)
    # A search crop without scale, shift or aspect jitter shows the target at the anchor size.
    image = np.zeros((300, 400, 3), np.uint8)
    rng = np.random.default_rng(0)
    _, target = augmented_crop(image, (150.0, 120.0, w, h), 287, 0.0, 0.0, 0.0, 0.0, 0.0, rng)
    np.testing.assert_allclose(target[2:], tracker_anchor, rtol=1e-9)


def test_targets_relative_to_the_previous_box():
    grid = Grid.from_config()
    anchor_wh = torch.tensor([[50.0, 40.0]])
    target = torch.tensor([[0.0, 0.0, 60.0, 40.0]])  # on the centre cell, 1.2 x wider
    anchors = previous_anchors(grid, anchor_wh)
    assert anchors.shape == (1, 4, 441)
    centre = 10 * 21 + 10
    assert anchors[0, :, centre].tolist() == [0.0, 0.0, 50.0, 40.0]
    shape = torch.full((1, 4, 21, 21), 0.3)  # would be 42.6 px squares: not used
    targets = build_targets(grid, shape, target, torch.tensor([False]), LossConfig(),
                            torch.Generator().manual_seed(0), anchor_wh)
    np.testing.assert_allclose(targets.loc[0, :, centre].numpy(), [0, 0, np.log(1.2), 0],
                               atol=1e-6)
    # cls1 is a position label: the centre cell is positive although the anchor is 20 % off.
    assert targets.cls1[0, centre] == 1
