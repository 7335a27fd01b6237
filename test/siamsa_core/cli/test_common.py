"""Shared CLI helpers: ``--set`` overrides of the tracker's settings."""

from types import SimpleNamespace

import pytest

from siamsa_core import TrackerConfig
from siamsa_core.cli.common import parse_overrides, tracker_config
from siamsa_core.errors import ConfigError


def backend(variant='iros22', **tracker_defaults):
    """The attributes of an inference backend that tracker_config reads."""
    return SimpleNamespace(template=None, track=None, variant=variant, template_size=127,
                           search_size=287, tracker_defaults=tracker_defaults)


def test_no_overrides_is_the_release_preset():
    assert tracker_config(backend()) == TrackerConfig.preset('iros22')
    assert tracker_config(backend('tii22'), []) == TrackerConfig.preset('tii22')


def test_overrides_of_every_type():
    config = tracker_config(backend(), ['size_source=flow', 'size_rate_gain=0.5', 'lr=1',
                                        'lost_patience=5', 'clamp_lr=true',
                                        'score_weights=[1, 2, 3]'])
    assert config.size_source == 'flow' and config.size_rate_gain == 0.5
    assert config.lr == 1.0 and isinstance(config.lr, float)
    assert config.lost_patience == 5 and config.clamp_lr is True
    assert config.score_weights == (1.0, 2.0, 3.0)
    # the same keys as siamsa train's --set: a later one wins
    assert tracker_config(backend(), ['lr=0.2', 'lr=0.4']).lr == 0.4


@pytest.mark.parametrize('items,message', [
    (['sizesource=flow'], 'not a tracker setting'),
    (['tracker.lr=0.3'], 'not a tracker setting'),
    (['lr=fast'], 'expected float'),
    (['lost_patience=2.5'], 'expected int'),
    (['clamp_lr=1'], 'expected bool'),
    (['size_source=depth'], 'size_source must be one of'),
    (['lr=-1'], 'lr'),
    (['lr'], 'KEY=VALUE'),
])
def test_bad_overrides_are_one_clear_error(items, message):
    with pytest.raises(ConfigError, match=message):
        tracker_config(backend(), items)


def test_parse_overrides_nests_dotted_keys():
    assert parse_overrides(['a.b=1', 'c="x"', 'd=text']) == {'a': {'b': 1}, 'c': 'x',
                                                             'd': 'text'}


def test_settings_the_model_records_apply_and_set_replaces_them(capsys):
    model = backend(size_calibration=0.5, size_calibration_fade=0.7)
    config = tracker_config(model)
    assert (config.size_calibration, config.size_calibration_fade) == (0.5, 0.7)
    assert config.lr == TrackerConfig.preset('iros22').lr
    assert 'size_calibration=0.5' in capsys.readouterr().err
    config = tracker_config(model, ['size_calibration=0'])
    assert (config.size_calibration, config.size_calibration_fade) == (0.0, 0.7)
    err = capsys.readouterr().err
    assert 'size_calibration_fade=0.7' in err and 'size_calibration=0.5' not in err


def test_a_model_that_records_nothing_prints_nothing(capsys):
    tracker_config(backend())
    assert capsys.readouterr().err == ''
