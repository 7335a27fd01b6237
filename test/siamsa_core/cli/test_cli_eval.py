"""``siamsa eval`` and ``siamsa compare`` end to end, in subprocesses."""

import json
import os

import cv2
import numpy as np
import pytest

from siamsa_core.datasets import UAMTDataset
from siamsa_core.evaluation import evaluate_results
from test.conftest import SHARED
from test.siamsa_core.cli.test_cli import siamsa
from test.siamsa_core.datasets.test_datasets import make_dataset
from test.siamsa_core.evaluation.test_benchmark import write_tracker

PEERS = os.path.join(SHARED, 'peers')


def test_eval_several_trackers_json_and_report(tmp_path):
    root = make_dataset(tmp_path / 'data', {'a': 5, 'b': 3})
    dataset = UAMTDataset(root)
    write_tracker(str(tmp_path / 'res' / 'near'), dataset, 1.0)
    write_tracker(str(tmp_path / 'res' / 'far'), dataset, 7.0)
    out_json, report = str(tmp_path / 'eval.json'), str(tmp_path / 'report')
    proc = siamsa('eval', '--dataset', root, '--results', str(tmp_path / 'res'), '--mode',
                  'matlab', '--json', out_json, '--report', report)
    lines = proc.stdout.splitlines()
    assert 'mode matlab' in lines[0]
    assert lines[1].split() == ['tracker', 'AUC', 'P@20', 'NP@0.2', 'NP-AUC']
    assert [line.split()[0] for line in lines[3:5]] == ['near', 'far']
    with open(out_json) as handle:
        document = json.load(handle)
    expected = evaluate_results(dataset, str(tmp_path / 'res' / 'near'), 'matlab')
    assert document['mode'] == 'matlab'
    for key in ('auc', 'p20', 'np20', 'np_auc'):
        assert document['trackers']['near'][key] == expected[key]
    assert set(document['trackers']['near']['videos']) == {'a', 'b'}
    assert 'scale_variation' in document
    assert os.path.isfile(os.path.join(report, 'success.png'))


def test_eval_of_one_folder_on_the_val_set(val_dataset_root, tmp_path):
    dataset = UAMTDataset(val_dataset_root)
    folder = write_tracker(str(tmp_path / 'gt_tracker'), dataset)
    out_json = str(tmp_path / 'eval.json')
    proc = siamsa('eval', '--dataset', val_dataset_root, '--results', folder, '--json', out_json)
    assert 'gt_tracker' in proc.stdout
    with open(out_json) as handle:
        document = json.load(handle)
    assert document['tracker'] == 'gt_tracker' and len(document['videos']) == 8
    # gt boxes as results: every valid frame passes; group3_2's NaN rows fail success only.
    assert document['p20'] == 1.0 and document['np20'] == 1.0
    nan_rows = int(np.isnan(dataset.video('UAV123_10fps_group3_2').gt_xywh[:, 0]).sum())
    assert document['videos']['UAV123_10fps_group3_2']['success_curve'][0] == pytest.approx(
        1 - nan_rows / 421)


def test_eval_errors_are_one_line(tmp_path):
    root = make_dataset(tmp_path / 'data', {'a': 3})
    proc = siamsa('eval', '--dataset', root, '--results', str(tmp_path / 'none'), check=False)
    assert proc.returncode == 2 and 'results folder not found' in proc.stderr
    assert 'Traceback' not in proc.stderr


def test_compare_mil_and_nano_on_a_tiny_dataset(tmp_path):
    root = make_dataset(tmp_path / 'data', {'a': 6, 'b': 4}, size=(96, 128))
    out_json, report = str(tmp_path / 'cmp.json'), str(tmp_path / 'report')
    proc = siamsa('compare', '--dataset', root, '--trackers', 'mil,nano,csrt', '--peers', PEERS,
                  '--out', str(tmp_path / 'res'), '--json', out_json, '--report', report,
                  '--no-progress')
    rows = {line.split()[0]: line.split() for line in proc.stdout.splitlines()[3:]
            if line.split()}
    assert {'mil', 'nano'} <= set(rows)
    for name in ('mil', 'nano'):
        boxes = np.loadtxt(os.path.join(tmp_path, 'res', name, 'a.txt'), delimiter=',')
        assert boxes.shape == (6, 4) and boxes[0].tolist() == [10.5, 12.5, 16, 16]
        assert float(rows[name][-1]) > 0            # frames/s column
    with open(out_json) as handle:
        document = json.load(handle)
    assert document['trackers']['nano']['speed']['tracked_frames'] == 8
    assert os.path.isfile(os.path.join(report, 'precision.png'))
    if not hasattr(cv2, 'TrackerCSRT_create'):
        assert 'skipping csrt' in proc.stderr and 'opencv-contrib-python-headless' in proc.stderr
        assert 'csrt: not run' in proc.stdout


def test_compare_errors(tmp_path):
    root = make_dataset(tmp_path / 'data', {'a': 3})
    proc = siamsa('compare', '--dataset', root, '--trackers', 'nano', '--peers',
                  str(tmp_path), check=False)
    assert proc.returncode == 2 and 'nano: model file not found' in proc.stderr
    proc = siamsa('compare', '--dataset', root, '--trackers', 'siamsa', check=False,
                  env={'SIAMSA_DEFAULT_WEIGHTS': str(tmp_path / 'none.pt')})
    assert proc.returncode == 2 and 'SIAMSA_DEFAULT_WEIGHTS' in proc.stderr
    proc = siamsa('compare', '--dataset', root, '--trackers', 'foo', check=False)
    assert proc.returncode == 2 and 'unknown peer tracker' in proc.stderr
    assert 'Traceback' not in proc.stderr
