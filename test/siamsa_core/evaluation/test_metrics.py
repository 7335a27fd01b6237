"""OPE metrics on hand-computed cases, in both modes, and the release's quirks."""

import math

import numpy as np
import pytest

from siamsa_core import InvalidInputError
from siamsa_core.evaluation import evaluate_video, overlap_ratio, summarize_videos
from siamsa_core.evaluation.metrics import (SUCCESS_THRESHOLDS, iou_per_frame, matlab_colon,
                                            repair_predictions_matlab)

BOX = [0.0, 0.0, 10.0, 10.0]
BOX1 = [1.0, 1.0, 10.0, 10.0]      # valid in the MATLAB convention too (x, y > 0)


def test_thresholds_keep_numpys_float_values():
    assert len(SUCCESS_THRESHOLDS) == 21
    assert SUCCESS_THRESHOLDS[3] == 0.15000000000000002


def test_matlab_thresholds_are_built_like_the_colon_operator():
    thresholds = matlab_colon(0, 0.05, 1)
    assert len(thresholds) == 21 and thresholds[12] == 0.6 and thresholds[-1] == 1.0
    assert thresholds[3] == 0.15000000000000002 and thresholds[10] == 0.5
    assert matlab_colon(0, 0.01, 0.5)[20] == 0.2 and len(matlab_colon(0, 0.01, 0.5)) == 51


def test_overlap_ratio_continuous_corners():
    a = np.array([BOX, BOX, BOX])
    b = np.array([[5, 0, 10, 10], [10, 0, 10, 10], [2, 2, 5, 5]], dtype=float)
    np.testing.assert_array_equal(overlap_ratio(a, b), [50 / 150, 0.0, 25 / 100])


def test_hand_computed_two_frames_release():
    gt = np.array([BOX, BOX])
    pred = np.array([BOX, [5, 0, 10, 10]])
    r = evaluate_video(gt, pred)
    # frame 1: iou 1 (> t for every t < 1); frame 2: iou 1/3 (> t up to t = 0.30).
    assert r['success_curve'] == [1.0] * 7 + [0.5] * 13 + [0.0]
    assert r['auc'] == pytest.approx(13.5 / 21, abs=1e-15)
    # centre errors 0 and 5 px.
    assert r['precision_curve'] == [0.5] * 5 + [1.0] * 46
    assert r['p20'] == 1.0
    # normalised centre errors 0 and 0.5.
    assert r['norm_precision_curve'] == [0.5] * 50 + [1.0]
    assert r['np20'] == 0.5
    assert r['np_auc'] == pytest.approx(26 / 51, abs=1e-15)
    assert r['frames'] == 2


def test_nan_gt_row_fails_success_and_passes_precision_in_both_modes():
    gt = np.array([BOX1, [np.nan] * 4])
    pred = np.array([BOX1, [50, 50, 10, 10]])
    for mode in ('release', 'matlab'):
        r = evaluate_video(gt, pred, mode)
        assert r['success_curve'][:20] == pytest.approx([0.5] * 20), mode
        assert r['precision_curve'] == pytest.approx([1.0] * 51), mode
        assert r['norm_precision_curve'] == pytest.approx([1.0] * 51), mode


def test_zero_size_gt_differs_between_modes():
    # gt w = 0: iou -1 in both; the release still measures its centre (9.5, 5.5) > 0.
    gt = np.array([BOX1, [10, 1, 0, 10]])
    pred = np.array([BOX1, [40, 1, 10, 10]])
    release = evaluate_video(gt, pred, 'release')
    assert release['success_curve'][0] == 0.5
    # centre error: (44.5, 5.5) - (9.5, 5.5) = 35 px.
    assert release['precision_curve'][34] == 0.5 and release['precision_curve'][35] == 1.0
    # normalised by (0 + 1e-16): the error is astronomically large, fails every threshold.
    assert release['norm_precision_curve'][-1] == 0.5
    matlab = evaluate_video(gt, pred, 'matlab')
    assert matlab['success_curve'][0] == pytest.approx(0.5)
    assert matlab['precision_curve'] == pytest.approx([1.0] * 51)


def test_x_zero_gt_row_is_valid_in_release_and_invalid_in_matlab():
    gt = np.array([[1, 1, 10, 10], [0, 5, 10, 10]], dtype=float)
    pred = np.array([[1, 1, 10, 10], [30, 5, 10, 10]], dtype=float)
    release = evaluate_video(gt, pred, 'release')
    assert release['success_curve'][0] == 0.5       # iou 0 fails even t = 0 (strict)
    assert release['p20'] == 0.5                     # 30 px error
    matlab = evaluate_video(gt, pred, 'matlab')
    assert matlab['success_curve'][0] == pytest.approx(0.5)
    assert matlab['p20'] == pytest.approx(1.0)       # invalid frame passes precision
    # gt centre on the image edge (x = 0, w = 1 gives centre x 0): release d = -1 passes.
    gt_edge = np.array([[1, 1, 10, 10], [0, 5, 1, 10]], dtype=float)
    assert evaluate_video(gt_edge, pred, 'release')['precision_curve'][0] == 1.0


def test_first_frame_scored_as_written_in_release_replaced_in_matlab():
    gt = np.array([[10, 10, 20, 20]], dtype=float)
    init = np.array([[10.5, 10.5, 20, 20]])
    release = evaluate_video(gt, init, 'release')
    iou = 19.5 * 19.5 / (800 - 19.5 * 19.5)
    expected = [1.0 if iou > t else 0.0 for t in SUCCESS_THRESHOLDS]
    assert release['success_curve'] == expected and expected[-2] == 0.0
    assert release['precision_curve'][0] == 0.0 and release['precision_curve'][1] == 1.0
    matlab = evaluate_video(gt, init, 'matlab')
    assert matlab['success_curve'][19] == pytest.approx(1.0)
    assert matlab['precision_curve'][0] == pytest.approx(1.0)


def test_nan_prediction_fails_in_release_and_repeats_previous_in_matlab():
    gt = np.array([BOX1, BOX1, BOX1])
    pred = np.array([BOX1, [2, 1, 10, 10], [np.nan] * 4])
    release = evaluate_video(gt, pred, 'release')
    assert release['success_curve'][0] == pytest.approx(2 / 3)
    assert release['precision_curve'][-1] == pytest.approx(2 / 3)
    assert release['norm_precision_curve'][-1] == pytest.approx(2 / 3)
    matlab = evaluate_video(gt, pred, 'matlab')
    assert matlab['success_curve'][0] == pytest.approx(1.0)
    assert matlab['precision_curve'][1] == pytest.approx(1.0)   # 1 px errors twice
    assert matlab['precision_curve'][0] == pytest.approx(1 / 3)


def test_negative_and_zero_size_predictions():
    gt = np.array([BOX1, BOX1, BOX1])
    pred = np.array([BOX1, [1, 1, -5, 10], [1, 1, -10, 10]])
    # negative width: intersect 0 -> iou 0 (fails t = 0); -10 x 10 cancels the gt area: 0 / 0 is
    # NaN, which fails too. Centre of (1, 1, -5, 10) is (-2, 5.5): 7.5 px from (5.5, 5.5).
    np.testing.assert_array_equal(iou_per_frame(gt, pred)[:2], [1.0, 0.0])
    assert math.isnan(iou_per_frame(gt, pred)[2])
    release = evaluate_video(gt, pred, 'release')
    assert release['success_curve'][0] == pytest.approx(1 / 3)
    assert release['precision_curve'][7] == pytest.approx(1 / 3)
    assert release['precision_curve'][8] == pytest.approx(2 / 3)
    matlab = evaluate_video(gt, pred, 'matlab')
    assert matlab['success_curve'] == pytest.approx([1.0] * 20 + [0.0])
    np.testing.assert_array_equal(repair_predictions_matlab(gt, pred), gt)


def test_matlab_repair_copies_from_the_original_first_line():
    gt = np.array([BOX, BOX])
    pred = np.array([[2, 2, 10, 10], [0, 0, 0, 0]])
    repaired = repair_predictions_matlab(gt, pred)
    np.testing.assert_array_equal(repaired, [BOX, [2, 2, 10, 10]])


def test_inputs_are_not_mutated_and_checked():
    gt = np.array([BOX, [np.nan] * 4])
    pred = np.array([[np.nan] * 4, [0, 0, -1, 5]])
    gt_copy, pred_copy = gt.copy(), pred.copy()
    for mode in ('release', 'matlab'):
        evaluate_video(gt, pred, mode)
    np.testing.assert_array_equal(gt, gt_copy)
    np.testing.assert_array_equal(pred, pred_copy)
    with pytest.raises(InvalidInputError, match='2 ground-truth rows but 1'):
        evaluate_video(gt, pred[:1])
    with pytest.raises(InvalidInputError, match=r'shape \(n, 4\)'):
        evaluate_video(gt[:, :3], pred[:, :3])
    with pytest.raises(InvalidInputError, match='unknown evaluation mode'):
        evaluate_video(gt, pred, 'otb')


def _release_by_hand(gt, pred):
    """A frame-by-frame scalar transcription of the release's rules (no numpy vector code)."""
    n = len(gt)
    ious, dists, norm_dists = [], [], []
    for g, p in zip(gt.tolist(), pred.tolist()):
        if g[2] > 0 and g[3] > 0:
            inter = (max(0.0, min(g[0] + g[2], p[0] + p[2]) - max(g[0], p[0]))
                     * max(0.0, min(g[1] + g[3], p[1] + p[3]) - max(g[1], p[1])))
            union = g[2] * g[3] + p[2] * p[3] - inter
            iou = inter / union if union != 0 else math.nan
            ious.append(math.nan if math.isnan(iou) else max(min(1.0, iou), 0.0))
        else:
            ious.append(-1.0)
        gc = (g[0] + (g[2] - 1) / 2, g[1] + (g[3] - 1) / 2)
        pc = (p[0] + (p[2] - 1) / 2, p[1] + (p[3] - 1) / 2)
        dists.append(math.sqrt((gc[0] - pc[0]) ** 2 + (gc[1] - pc[1]) ** 2)
                     if gc[0] > 0 and gc[1] > 0 else -1.0)
        scale = (g[2] + 1e-16, g[3] + 1e-16)
        gn = (gc[0] / scale[0], gc[1] / scale[1])
        pn = (pc[0] / scale[0], pc[1] / scale[1])
        norm_dists.append(math.sqrt((gn[0] - pn[0]) ** 2 + (gn[1] - pn[1]) ** 2)
                          if gn[0] > 0 and gn[1] > 0 else -1.0)
    success = [sum(i > t for i in ious) / n for t in SUCCESS_THRESHOLDS.tolist()]
    precision = [sum(d <= t for d in dists) / n for t in range(51)]
    norm_precision = [sum(d <= t / 100 for d in norm_dists) / n for t in range(51)]
    return success, precision, norm_precision


def test_release_matches_a_scalar_transcription_on_random_tracks():
    rng = np.random.default_rng(7)
    for _ in range(20):
        n = int(rng.integers(1, 60))
        gt = np.column_stack([rng.uniform(-5, 200, (n, 2)), rng.uniform(-2, 60, (n, 2))])
        pred = gt + rng.normal(0, 8, (n, 4))
        gt[rng.random(n) < 0.1] = np.nan
        pred[rng.random(n) < 0.1] = np.nan
        gt[rng.random(n) < 0.1, 0] = 0
        gt = np.round(gt, 2)
        r = evaluate_video(gt, pred)
        success, precision, norm_precision = _release_by_hand(gt, pred)
        assert r['success_curve'] == success
        assert r['precision_curve'] == precision
        assert r['norm_precision_curve'] == norm_precision
        assert r['auc'] == float(np.mean(success))


def test_dataset_summary_is_the_unweighted_mean_over_videos():
    a = evaluate_video(np.array([BOX]), np.array([BOX]))
    b = evaluate_video(np.array([BOX] * 3), np.array([BOX, [50, 50, 5, 5], [50, 50, 5, 5]]))
    s = summarize_videos({'a': a, 'b': b})
    assert s['auc'] == pytest.approx((a['auc'] + b['auc']) / 2, abs=1e-15)
    assert s['p20'] == pytest.approx((1 + 1 / 3) / 2, abs=1e-15)
    assert s['success_curve'][0] == pytest.approx((1 + 1 / 3) / 2)
    assert s['num_videos'] == 2 and s['frames'] == 4
    with pytest.raises(InvalidInputError):
        summarize_videos({})


def test_box_error_components_split_centre_scale_and_aspect():
    from siamsa_core.evaluation.metrics import box_error_components

    gt = np.array([[10, 10, 20, 40], [10, 10, 20, 40], [10, 10, 20, 40], [10, 10, 20, 40],
                   [10, 10, np.nan, 40]], dtype=float)
    pred = np.array([[10, 10, 20, 40],            # init box: left out
                     [14, 10, 20, 40],            # shifted 4 px: centre 4 / sqrt(800)
                     [0, -10, 40, 80],            # same centre, twice the size
                     [60, 60, 40, 20],            # far away, transposed aspect
                     [10, 10, 20, 40]], dtype=float)  # truth unusable: left out
    parts = box_error_components(gt, pred)
    size = math.sqrt(800)
    assert parts.shape == (3, 4)
    assert parts[0] == pytest.approx([4 / size, 0.0, 0.0, 1.0])
    assert parts[1] == pytest.approx([0.0, math.log(2), 0.0, 1.0])
    assert parts[2, 2] == pytest.approx(math.log(4)) and parts[2, 3] == 0.0
    with pytest.raises(InvalidInputError, match=r'\(n, 4\)'):
        box_error_components(gt, pred[:, :3])
