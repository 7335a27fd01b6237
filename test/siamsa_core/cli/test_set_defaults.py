"""``siamsa set-defaults`` and ``siamsa teacher-check`` (the former scripts)."""

import os

import pytest

from siamsa_core.cli import main
from siamsa_core.config import ModelConfig, TRACKER_DEFAULTS_KEY
from siamsa_core.network.checkpoint import load_model, save_checkpoint
from siamsa_core.network.random_model import build_random_model
from test.conftest import SHARED


@pytest.fixture
def checkpoint(tmp_path):
    path = str(tmp_path / 'model.pt')
    save_checkpoint(build_random_model(ModelConfig.preset('iros22', 0.25), seed=3), path)
    return path


def test_set_defaults_records_settings_and_clears_them(checkpoint, tmp_path, capsys):
    out = str(tmp_path / 'with.pt')
    assert main(['set-defaults', checkpoint, out, '--set', 'size_calibration=0.5']) == 0
    assert 'size_calibration=0.5 (were: none)' in capsys.readouterr().out
    assert load_model(out).checkpoint_metadata[TRACKER_DEFAULTS_KEY] == {'size_calibration': 0.5}
    cleared = str(tmp_path / 'without.pt')
    assert main(['set-defaults', out, cleared, '--clear']) == 0
    assert not load_model(cleared).checkpoint_metadata.get(TRACKER_DEFAULTS_KEY)


def test_set_defaults_refuses_bad_requests(checkpoint, tmp_path):
    out = str(tmp_path / 'x.pt')
    assert main(['set-defaults', checkpoint, out]) == 2
    assert main(['set-defaults', checkpoint, out, '--clear', '--set', 'lr=0.3']) == 2
    assert main(['set-defaults', checkpoint, out, '--set', 'no_such=1']) == 2
    assert not os.path.exists(out)


def test_teacher_check_prints_a_row_per_setting_and_refuses_val(capsys):
    args = ['teacher-check', '--root', os.path.join(SHARED, 'datasets', 'train'),
            '--peers', os.path.join(SHARED, 'peers'), '--videos', 'UAVDT_S0601',
            '--settings', '0.5:0.5', '0.8:0.6']
    assert main(args) == 0
    out = capsys.readouterr().out.splitlines()
    assert '2 settings compared' in out[0] and len(out) == 4
    assert main(['teacher-check', '--root', os.path.join(SHARED, 'datasets', 'val'),
                 '--peers', os.path.join(SHARED, 'peers')]) == 2
