"""Long-term measures on hand-computed cases: absent frames, confidence thresholds, lost flags."""

import numpy as np
import pytest

from siamsa_core.errors import InvalidInputError
from siamsa_core.evaluation.longterm import (absence_detection, frame_ious, longterm_curves,
                                             truth_present)

NAN = [np.nan] * 4
BOX = [10.0, 10.0, 10.0, 10.0]
HALF = [15.0, 10.0, 10.0, 10.0]  # IoU 1/3 with BOX


def test_truth_present_and_frame_ious():
    gt = np.array([BOX, NAN, [0, 0, 0, 5], BOX])
    pred = np.array([BOX, BOX, BOX, HALF])
    assert truth_present(gt).tolist() == [True, False, False, True]
    assert frame_ious(gt, pred) == pytest.approx([1.0, 0.0, 0.0, 1 / 3])


def test_longterm_precision_recall_f_by_hand():
    # frames: present/perfect, present/third, absent, absent
    gt = np.array([BOX, BOX, NAN, NAN])
    pred = np.array([BOX, HALF, BOX, BOX])
    conf = np.array([0.9, 0.5, 0.4, 0.1])
    out = longterm_curves(gt, pred, conf, thresholds=[0.0, 0.45, 0.6, 1.0])
    # tau 0: all four reported: Pr = (1 + 1/3) / 4, Re = (1 + 1/3) / 2
    assert out['precision'][0] == pytest.approx((4 / 3) / 4)
    assert out['recall'][0] == pytest.approx((4 / 3) / 2)
    # tau 0.45: the two present frames: Pr = Re = 2/3
    assert out['precision'][1] == pytest.approx(2 / 3) and out['recall'][1] == pytest.approx(2 / 3)
    # tau 0.6: the perfect frame alone: Pr 1, Re 1/2, F 2/3
    assert out['precision'][2] == 1.0 and out['recall'][2] == 0.5
    assert out['f_score'][3] == 0.0  # nothing reported
    assert out['f_max'] == pytest.approx(2 / 3) and out['tau'] in (0.45, 0.6)
    assert out['present_frames'] == 2


def test_a_tracker_that_knows_absence_scores_higher_than_one_that_does_not():
    gt = np.array([BOX] * 6 + [NAN] * 4)
    pred = np.array([BOX] * 10)
    knows = np.array([0.9] * 6 + [0.1] * 4)
    blind = np.full(10, 0.9)
    assert longterm_curves(gt, pred, knows)['f_max'] == pytest.approx(1.0)
    assert longterm_curves(gt, pred, blind)['f_max'] == pytest.approx(2 * 0.6 / 1.6)


def test_absence_detection_and_bad_input():
    gt = np.array([BOX, NAN, NAN, BOX])
    lost = np.array([False, True, False, True])
    out = absence_detection(gt, lost)
    assert out == {'hidden_frames': 2, 'lost_frames': 2, 'recall': 0.5, 'precision': 0.5}
    none = absence_detection(np.array([BOX]), np.array([False]))
    assert none['recall'] is None and none['precision'] is None
    sim = absence_detection(gt, lost, hidden=np.array([False, False, False, True]))
    assert sim['recall'] == 1.0 and sim['precision'] == 0.5
    with pytest.raises(InvalidInputError):
        longterm_curves(np.array([NAN]), np.array([BOX]), np.array([1.0]))
    with pytest.raises(InvalidInputError):
        longterm_curves(np.array([BOX]), np.array([BOX, BOX]), np.array([1.0]))
    with pytest.raises(InvalidInputError):
        absence_detection(gt, lost[:2])
