"""Scoring result folders: per video, per attribute, several trackers, SV profile, bad files."""

import os

import numpy as np
import pytest

from siamsa_core import DatasetError
from siamsa_core.datasets import UAMTDataset
from siamsa_core.evaluation import (evaluate_results, evaluate_trackers, evaluate_video,
                                    find_trackers, scale_variation_profile)
from siamsa_core.runs.ope import release_init_box, write_results
from test.siamsa_core.datasets.test_datasets import make_dataset


def write_tracker(folder, dataset, shift_px=0.0):
    """Result files of a tracker that reports the gt shifted right, line 1 the init box."""
    os.makedirs(folder, exist_ok=True)
    for video in dataset:
        boxes = video.gt_xywh.copy()
        boxes[:, 0] += shift_px
        boxes[0] = release_init_box(video.gt_xywh[0])
        write_results(os.path.join(folder, video.name + '.txt'), boxes)
    return folder


@pytest.fixture
def tiny(tmp_path):
    root = make_dataset(tmp_path / 'data', {'a': 5, 'b': 3})
    os.makedirs(os.path.join(root, 'attr'))
    with open(os.path.join(root, 'attr', 'a.txt'), 'w') as handle:
        handle.write('SV,FM\n')
    with open(os.path.join(root, 'attr', 'b.txt'), 'w') as handle:
        handle.write('FM\n')
    return UAMTDataset(root)


def test_evaluate_results_means_over_videos(tiny, tmp_path):
    folder = write_tracker(str(tmp_path / 'res' / 'shift4'), tiny, 4.0)
    for mode in ('release', 'matlab'):
        result = evaluate_results(tiny, folder, mode)
        per_video = {v.name: evaluate_video(v.gt_xywh, np.loadtxt(
            os.path.join(folder, v.name + '.txt'), delimiter=','), mode) for v in tiny}
        assert result['mode'] == mode and result['num_videos'] == 2 and result['frames'] == 8
        for key in ('auc', 'p20', 'np20', 'np_auc'):
            assert result[key] == pytest.approx(np.mean([r[key] for r in per_video.values()]),
                                                abs=1e-15)
            assert result['videos']['a'][key] == per_video['a'][key]
        assert set(result['attributes']) == {'FM', 'SV'}
        assert result['attributes']['FM']['videos'] == ['a', 'b']
        assert result['attributes']['SV']['auc'] == per_video['a']['auc']
        assert len(result['success_curve']) == 21 and len(result['precision_curve']) == 51


def test_release_dataset_auc_is_the_mean_of_the_stacked_curves(tiny, tmp_path):
    folder = write_tracker(str(tmp_path / 'r'), tiny, 3.3)
    result = evaluate_results(tiny.root, folder)
    curves = [np.asarray(result['videos'][n]['success_curve']) for n in tiny.video_names]
    assert result['auc'] == float(np.mean(curves))
    precision = [np.asarray(result['videos'][n]['precision_curve']) for n in tiny.video_names]
    assert result['p20'] == float(np.mean(precision, axis=0)[20])


def test_a_shift_of_four_px_gives_hand_computed_figures(tiny, tmp_path):
    # 16 x 16 boxes shifted by 4 px: iou 12*16 / (2*256 - 192) = 0.6; centre error 4 px.
    folder = write_tracker(str(tmp_path / 'r'), tiny, 4.0)
    result = evaluate_results(tiny, folder, 'matlab')   # frame 1 is the gt in this mode
    assert result['p20'] == pytest.approx(1.0)
    assert result['precision_curve'][3] == pytest.approx((1 / 5 + 1 / 3) / 2)
    # MATLAB's 0:0.05:1 holds exactly 0.6, so iou 0.6 fails there (strict) and passes at 0.55.
    assert result['success_curve'][11] == pytest.approx(1.0)
    assert result['success_curve'][12] == pytest.approx((1 / 5 + 1 / 3) / 2)


def test_find_trackers_one_or_many(tiny, tmp_path):
    one = write_tracker(str(tmp_path / 'res' / 'good'), tiny)
    write_tracker(str(tmp_path / 'res' / 'bad'), tiny, 8.0)
    os.makedirs(tmp_path / 'res' / 'unrelated')
    assert find_trackers(one, tiny.video_names) == {'good': one}
    assert list(find_trackers(str(tmp_path / 'res'), tiny.video_names)) == ['bad', 'good']
    results = evaluate_trackers(tiny, str(tmp_path / 'res'))
    assert results['good']['auc'] > results['bad']['auc']
    with pytest.raises(DatasetError, match='no result files'):
        find_trackers(str(tmp_path / 'res' / 'unrelated'), tiny.video_names)
    with pytest.raises(DatasetError, match='results folder not found'):
        find_trackers(str(tmp_path / 'nothing'), tiny.video_names)


def test_bad_result_files(tiny, tmp_path):
    folder = write_tracker(str(tmp_path / 'r'), tiny)
    os.remove(os.path.join(folder, 'b.txt'))
    with pytest.raises(DatasetError, match=r'result file missing: .*b.txt'):
        evaluate_results(tiny, folder)
    with open(os.path.join(folder, 'b.txt'), 'w') as handle:
        handle.write('1,2,3,4\n1,2,3,4\n')
    with pytest.raises(DatasetError, match='2 result lines but the video has 3 frames'):
        evaluate_results(tiny, folder)
    with open(os.path.join(folder, 'b.txt'), 'w') as handle:
        handle.write('1,2,3,4\n1,2,three,4\n1,2,3,4\n')
    with pytest.raises(DatasetError, match=r'b.txt:2: cannot parse'):
        evaluate_results(tiny, folder)


def test_nan_result_rows_are_scored_not_rejected(tiny, tmp_path):
    folder = write_tracker(str(tmp_path / 'r'), tiny)
    with open(os.path.join(folder, 'b.txt'), 'w') as handle:
        handle.write('10.5,12.5,16,16\nnan,nan,nan,nan\n14,12,16,16\n')
    result = evaluate_results(tiny, folder)
    assert result['videos']['b']['precision_curve'][-1] == pytest.approx(2 / 3)


def test_scale_variation_profile(tmp_path):
    root = make_dataset(tmp_path / 'sv', {'a': 4})
    # areas 256, 256, 256 * 2.5 (|log2| 1.32), 256 / 8 (|log2| 3): one frame per case.
    with open(os.path.join(root, 'anno', 'a.txt'), 'w') as handle:
        handle.write('10,12,16,16\n10,12,16,16\n10,12,40,16\n10,12,2,16\n')
    profile = scale_variation_profile(root)
    assert profile['frames'] == 4 and profile['sv_percent'] == 50.0
    assert profile['beyond_percent'] == 25.0
    assert len(profile['bin_edges']) == 16 and profile['bin_edges'][3] == 1.3
    assert profile['percent'][3] == 25.0 and sum(profile['percent']) == 25.0


def test_scoring_reads_annotations_only(tiny, tmp_path):
    # Frames play no part in scoring (as in the release): a removed frame does not stop eval.
    folder = write_tracker(str(tmp_path / 'r'), tiny)
    os.remove(os.path.join(tiny.root, 'data_seq', 'a', '000002.jpg'))
    with pytest.raises(DatasetError, match='frame number 2 is missing'):
        tiny.video('a')
    assert evaluate_results(tiny, folder)['p20'] == 1.0
