"""The report folder: tables, JSON document and readable PNG plots."""

import json
import os

import numpy as np
import pytest

from siamsa_core.datasets import UAMTDataset
from siamsa_core.evaluation import evaluate_trackers, scale_variation_profile
from siamsa_core.evaluation.report import format_table, results_document, write_report
from test.siamsa_core.datasets.test_datasets import make_dataset
from test.siamsa_core.evaluation.test_benchmark import write_tracker

matplotlib = pytest.importorskip('matplotlib')


@pytest.fixture
def two_trackers(tmp_path):
    root = make_dataset(tmp_path / 'data', {'a': 5, 'b': 4})
    os.makedirs(os.path.join(root, 'attr'))
    for name, attrs in (('a', 'SV OV'), ('b', 'SV')):
        with open(os.path.join(root, 'attr', name + '.txt'), 'w') as handle:
            handle.write(attrs + '\n')
    dataset = UAMTDataset(root)
    write_tracker(str(tmp_path / 'res' / 'near'), dataset, 1.0)
    write_tracker(str(tmp_path / 'res' / 'far'), dataset, 9.0)
    return dataset, evaluate_trackers(dataset, str(tmp_path / 'res'))


def test_table_ranks_by_auc(two_trackers):
    _, results = two_trackers
    table = format_table(results, {'near': {'fps': 12.5}}, [('fps', 'frames/s', '8.1f')])
    lines = table.splitlines()
    assert lines[0].split() == ['tracker', 'AUC', 'P@20', 'NP@0.2', 'NP-AUC', 'frames/s']
    assert lines[2].split()[0] == 'near' and lines[2].split()[-1] == '12.5'
    assert lines[3].split()[0] == 'far' and lines[3].split()[-1] == '-'
    assert f'{results["near"]["auc"]:.3f}' in lines[2]


def test_report_folder_is_complete(two_trackers, tmp_path):
    dataset, results = two_trackers
    out = str(tmp_path / 'report')
    written = write_report(results, out, scale_variation_profile(dataset), dataset.name)
    for name in ('success.png', 'precision.png', 'norm_precision.png', 'sv_histogram.png',
                 'attributes/SV_success.png', 'attributes/OV_precision.png', 'README.md',
                 'attributes.csv', 'sv_histogram.csv', 'results.json'):
        assert os.path.isfile(os.path.join(out, name)), name
    image = matplotlib.image.imread(written['success'])
    assert image.ndim == 3 and image.shape[0] >= 400 and image.shape[1] >= 600
    assert np.std(image) > 0.05                     # not a blank canvas
    with open(written['summary']) as handle:
        summary = handle.read()
    assert '| SV (2) |' in summary and '| OV (1) |' in summary and 'Mode `release`' in summary
    with open(written['attributes_csv']) as handle:
        rows = handle.read().splitlines()
    assert rows[0] == 'attribute,videos,tracker,auc,p20,np20,np_auc' and len(rows) == 5


def test_json_document_single_and_several(two_trackers):
    _, results = two_trackers
    several = results_document(results, 'release', 'data')
    assert set(several['trackers']) == {'near', 'far'} and 'auc' not in several
    one = results_document({'near': results['near']}, 'release', 'data')
    for key in ('auc', 'p20', 'np20', 'np_auc', 'videos'):
        assert one[key] == results['near'][key]
    assert one['tracker'] == 'near' and one['mode'] == 'release'
    json.dumps(one, allow_nan=False)
