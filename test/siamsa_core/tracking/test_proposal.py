"""Click-to-track proposals (siamsa_core.tracking.proposal) with a tracker double whose
"network" regresses part of the way towards a known object box, and the real bundled model on
a synthetic target."""

import numpy as np
import pytest

from siamsa_core.errors import ConfigError, InvalidInputError, NoProposalError
from siamsa_core.evaluation.metrics import overlap_ratio
from siamsa_core.tracking.proposal import (Candidate, ProposalConfig, candidates_for, choose,
                                           finish, network_box, propose_box)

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
        self.keep, self.nan, self.calls, self.steps = keep, nan, 0, 0

    def start(self, image, box):
        return Probe(box)

    def target_xywh(self, state):
        return OBJECT_XYWH

    def search_box(self, state, image):
        self.calls += 1
        if self.nan:
            return np.full(4, np.nan)
        target = self.target_xywh(state)
        error_log = np.log(state.size_wh) - np.log(target[2:])
        size = np.exp(np.log(target[2:]) + self.keep * error_log)
        centre = target[:2] + target[2:] / 2 - 0.5
        return np.concatenate([centre - state.center_xy, size])

    def step(self, state, image):
        """Only the score is read: the IoU of the template's box with the object."""
        self.steps += 1
        x, y = state.center_xy - (state.size_wh - 1) / 2
        return state, Result(float('nan') if self.nan else iou((x, y, *state.size_wh)))


class Result:
    def __init__(self, score):
        self.score = score


class TwoBasinTracker(RegressingTracker):
    """A network with two fixed points: a template over twice the object's size regresses
    onto a 300 x 240 background patch around it, a smaller one onto the object; the score is
    the template's IoU with the object, so only the object's fixed point scores high."""

    BACKGROUND_XYWH = np.array([90.0, 30.0, 300.0, 240.0])

    def target_xywh(self, state):
        big = np.all(state.size_wh > 2 * OBJECT_XYWH[2:])
        return self.BACKGROUND_XYWH if big else OBJECT_XYWH


def iou(box):
    return float(overlap_ratio(np.asarray([box]), OBJECT_XYWH[None])[0])


IMAGE = np.zeros((300, 400, 3), np.uint8)
CLICK = (243.0, 118.0)


def test_iterations_walk_the_box_to_the_object():
    tracker = RegressingTracker(keep=0.5)
    single = ProposalConfig(start_fracs=(0.16,), refine='none')
    ious = [iou(propose_box(IMAGE, CLICK, tracker, single.replace(iterations=n, gain=1.0)))
            for n in range(5)]
    assert all(b > a for a, b in zip(ious, ious[1:])), ious
    assert ious[-1] > 0.85
    # with keep 0.5 a gain of 2 undoes the damping: exact after one round
    assert iou(propose_box(IMAGE, CLICK, tracker, single.replace(iterations=1, gain=2.0))) \
        == pytest.approx(1.0)
    # each proposal: its rounds, then one search and one step at the settled box
    assert tracker.calls == (0 + 1 + 2 + 3 + 4 + 1) + 6
    assert tracker.steps == 6


def test_zero_iterations_is_the_start_box_on_the_click():
    box = propose_box(IMAGE, CLICK, RegressingTracker(),
                      ProposalConfig(iterations=0, start_fracs=(0.1,), refine='none'))
    assert box == pytest.approx((CLICK[0] - 15, CLICK[1] - 15, 30, 30))


def test_the_click_stays_inside_the_box_and_the_box_inside_the_image():
    corner = (2.0, 297.0)
    box = propose_box(IMAGE, corner, RegressingTracker(keep=0.0), ProposalConfig(gain=1.0))
    x, y, w, h = box
    assert x <= corner[0] <= x + w and y <= corner[1] <= y + h
    assert x >= 0 and y >= 0 and x + w <= 400 and y + h <= 300


def test_a_network_without_an_answer_keeps_the_last_box():
    box = network_box(RegressingTracker(nan=True), IMAGE, CLICK,
                      ProposalConfig(start_fracs=(0.1,)))
    assert np.all(np.isfinite(box))
    assert box[2:] == pytest.approx([30.0, 30.0])


@pytest.mark.parametrize('click', [(-1.0, 10.0), (400.0, 10.0), (10.0, 300.0),
                                   (float('nan'), 10.0), (10.0, float('inf'))])
def test_clicks_outside_the_image_are_refused(click):
    with pytest.raises(InvalidInputError, match='outside'):
        propose_box(IMAGE, click, RegressingTracker())


@pytest.mark.parametrize('changes', [{'start_fracs': (0.0,)}, {'start_fracs': (0.1, 1.5)},
                                     {'start_fracs': ()}, {'start_fracs': (0.1,) * 13},
                                     {'score_weight': -1.0}, {'agreement_weight': 101.0},
                                     {'residual_weight': float('nan')},
                                     {'min_score': float('nan')}, {'min_score': float('inf')},
                                     {'iterations': -1}, {'gain': 0.0}, {'gain': 5.0},
                                     {'refine': 'magic'}, {'min_size_px': 0.5},
                                     {'grabcut_grow': 0.5}])
def test_bad_settings_are_refused(changes):
    with pytest.raises(ConfigError):
        ProposalConfig(**changes)


def test_a_large_start_settles_on_the_background_and_the_choice_finds_the_object():
    tracker = TwoBasinTracker(keep=0.3)
    large = ProposalConfig(start_fracs=(0.6,), refine='none')
    small = ProposalConfig(start_fracs=(0.1,), refine='none')
    assert iou(propose_box(IMAGE, CLICK, tracker, large)) < 0.2
    assert iou(propose_box(IMAGE, CLICK, tracker, small)) > 0.85
    both = ProposalConfig(start_fracs=(0.6, 0.1), refine='none')
    candidates = candidates_for(IMAGE, CLICK, tracker, both)
    assert [c.start_frac for c in candidates] == [0.6, 0.1]
    assert candidates[1].score > candidates[0].score
    assert iou(propose_box(IMAGE, CLICK, tracker, both)) > 0.85
    # weights zero but the residual's: the large start's fixed point is as self-consistent
    residual_only = both.replace(score_weight=0.0, residual_weight=1.0)
    assert abs(candidates[0].residual_log - candidates[1].residual_log) < 0.5
    assert choose(candidates, residual_only) in candidates


def _candidate(frac, score, residual=0.0, agreement=0.0, grabcut=None):
    return Candidate(frac, OBJECT_XYWH.copy(), score, residual, grabcut, agreement)


def test_choose_weighs_score_agreement_and_residual():
    a = _candidate(0.05, score=0.9, residual=0.5, agreement=0.1)
    b = _candidate(0.16, score=0.8, residual=0.0, agreement=0.9)
    score = ProposalConfig(score_weight=1.0, agreement_weight=0.0, residual_weight=0.0)
    assert choose([a, b], score) is a
    assert choose([a, b], score.replace(score_weight=0.0, agreement_weight=1.0)) is b
    assert choose([a, b], score.replace(score_weight=0.0, residual_weight=1.0)) is b
    assert choose([a, b], score.replace(residual_weight=0.1)) is a
    # the default weighs all three: 0.9 + 0.1 - 0.5 against 0.8 + 0.9 - 0
    assert choose([a, b], ProposalConfig()) is b
    # NaN scores lose; equal merits keep the earlier start
    nan = _candidate(0.08, score=float('nan'))
    assert choose([nan, b], ProposalConfig()) is b
    assert choose([b, _candidate(0.2, score=0.8, agreement=0.9)], ProposalConfig()) is b
    with pytest.raises(InvalidInputError):
        choose([], ProposalConfig())


def test_low_scores_are_refused_and_grabcut_replaces_only_plausible_boxes():
    config = ProposalConfig(min_score=0.5, refine='grabcut')
    with pytest.raises(NoProposalError, match='no confident box'):
        finish(_candidate(0.1, score=0.4), (400, 300), config)
    with pytest.raises(NoProposalError):
        finish(_candidate(0.1, score=float('nan')), (400, 300), config)
    near = np.array([205.0, 102.0, 70.0, 38.0])
    assert finish(_candidate(0.1, 0.6, grabcut=near), (400, 300), config) \
        == pytest.approx(tuple(near))
    tiny = np.array([230.0, 110.0, 5.0, 5.0])  # 0.8 % of the network's area: ignored
    assert finish(_candidate(0.1, 0.6, grabcut=tiny), (400, 300), config) \
        == pytest.approx(tuple(OBJECT_XYWH))
    assert finish(_candidate(0.1, 0.6, grabcut=near), (400, 300),
                  config.replace(refine='none')) == pytest.approx(tuple(OBJECT_XYWH))
    # the node's path: propose_box raises on the refused click
    with pytest.raises(NoProposalError):
        propose_box(IMAGE, CLICK, RegressingTracker(nan=True), config)


def test_the_default_chooses_among_several_starts_and_never_refuses():
    config = ProposalConfig()
    assert len(config.start_fracs) > 1 and config.min_score == float('-inf')
    assert config.replace(start_fracs=[0.1, 0.2]).start_fracs == (0.1, 0.2)
    # the default's starts include one over twice the object (the double's background basin)
    # and one under it: the choice takes the object's fixed point
    tracker = TwoBasinTracker(keep=0.3)
    image = np.zeros((800, 1000, 3), np.uint8)
    assert max(config.start_fracs) * 800 > 2 * OBJECT_XYWH[2]
    assert iou(propose_box(image, CLICK, tracker, config)) > 0.85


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
