"""Strict checkpoint loading: release layout, the project's format, and every failure mode."""

import json
import os

import pytest
import torch

import siamsa_core
from siamsa_core import ConfigError, ModelConfig, ModelLoadError
from siamsa_core.network.checkpoint import (RELEASE_NAME_TABLE, internal_to_release_name,
                                            read_checkpoint, release_to_internal_name,
                                            to_release_state_dict)
from siamsa_core.network.random_model import build_random_model
from test.conftest import REFERENCE, reference_file


@pytest.fixture(scope='module')
def full_model():
    return build_random_model(ModelConfig.preset('iros22'), seed=1, calibration_batches=1)


@pytest.mark.parametrize('variant,name', [('iros22', 'iros'), ('tii22', 'tii')])
def test_full_preset_has_the_release_keys_and_shapes(variant, name):
    with open(os.path.join(REFERENCE, f'official_{name}_state_dict.json')) as handle:
        official = json.load(handle)
    state = to_release_state_dict(siamsa_core.build_model(ModelConfig.preset(variant)))
    assert sorted(state) == sorted(official)
    for key, shape in official.items():
        assert list(state[key].shape) == shape, key


def test_name_table_round_trips_every_key(full_model):
    for key in full_model.state_dict():
        release = internal_to_release_name(key)
        assert release is not None and release_to_internal_name(release) == key
    # Readable internal names: the release's opaque module names never leak into the model.
    assert not any(internal.startswith(('grader.', 'new.')) for _, internal in RELEASE_NAME_TABLE)
    assert release_to_internal_name('nonsense.weight') is None


def _save(tmp_path, name, payload):
    path = str(tmp_path / name)
    torch.save(payload, path)
    return path


@pytest.mark.parametrize('layout', ['wrapped', 'bare', 'module_prefix'])
def test_random_full_size_release_checkpoint_round_trips(tmp_path, full_model, layout):
    state = to_release_state_dict(full_model)
    if layout == 'module_prefix':
        state = {'module.' + k: v for k, v in state.items()}
    payload = {'epoch': 3, 'state_dict': state} if layout == 'wrapped' else state
    path = _save(tmp_path, 'model.pth', payload)
    loaded = siamsa_core.load_model(path, variant='iros22')
    assert not loaded.training
    expected = full_model.state_dict()
    for key, value in loaded.state_dict().items():
        assert torch.equal(value, expected[key]), key


def _release_state(full_model):
    return dict(to_release_state_dict(full_model))


def test_missing_key_is_named(tmp_path, full_model):
    state = _release_state(full_model)
    del state['new.cls3.bias']
    with pytest.raises(ModelLoadError, match=r'missing keys: new\.cls3\.bias'):
        siamsa_core.load_model(_save(tmp_path, 'm.pth', {'state_dict': state}), 'iros22')


def test_unexpected_key_is_named(tmp_path, full_model):
    state = _release_state(full_model)
    state['new.cls4.weight'] = torch.zeros(1)
    with pytest.raises(ModelLoadError, match=r'unexpected keys: new\.cls4\.weight'):
        siamsa_core.load_model(_save(tmp_path, 'm.pth', state), 'iros22')


def test_wrong_shape_is_named(tmp_path, full_model):
    state = _release_state(full_model)
    state['new.cls1.weight'] = torch.zeros(3, 256, 3, 3)
    with pytest.raises(ModelLoadError, match=r'wrong shapes: new\.cls1\.weight \(3, 256, 3, 3\)'):
        siamsa_core.load_model(_save(tmp_path, 'm.pth', state), 'iros22')


def test_wrong_basis_is_rejected(tmp_path, full_model):
    state = _release_state(full_model)
    state['grader.conv2.0.basis'] = state['grader.conv2.0.basis'] * 1.01
    with pytest.raises(ModelLoadError, match=r'basis grader\.conv2\.0\.basis'):
        siamsa_core.load_model(_save(tmp_path, 'm.pth', state), 'iros22')


def test_width_reduced_release_checkpoint_infers_widths():
    model = siamsa_core.load_model(reference_file('iros22', '.pth'), variant='iros22')
    assert model.config.backbone_channels == (24, 64, 96, 96, 64)
    assert model.config.head_channels == 64 and model.config.group_norm_groups == 16


def test_release_checkpoint_needs_a_variant():
    with pytest.raises(ConfigError, match='variant'):
        siamsa_core.load_model(reference_file('iros22', '.pth'))


def test_bad_files(tmp_path):
    with pytest.raises(ModelLoadError, match='not found'):
        siamsa_core.load_model(str(tmp_path / 'nope.pth'), 'iros22')
    garbage = tmp_path / 'garbage.pth'
    garbage.write_bytes(os.urandom(4096))
    with pytest.raises(ModelLoadError, match='cannot read'):
        siamsa_core.load_model(str(garbage), 'iros22')
    with open(reference_file('iros22', '.pth'), 'rb') as handle:
        data = handle.read()
    truncated = tmp_path / 'truncated.pth'
    truncated.write_bytes(data[:len(data) // 2])
    with pytest.raises(ModelLoadError, match='cannot read'):
        siamsa_core.load_model(str(truncated), 'iros22')
    pickled = _save(tmp_path, 'code.pth', {'state_dict': {}, 'hook': ModelConfig()})
    with pytest.raises(ModelLoadError, match='cannot read'):
        siamsa_core.load_model(pickled, 'iros22')
    not_dict = _save(tmp_path, 'list.pth', [torch.zeros(1)])
    with pytest.raises(ModelLoadError, match='not a dict'):
        siamsa_core.load_model(not_dict, 'iros22')
    empty = _save(tmp_path, 'empty.pth', {'state_dict': {}})
    with pytest.raises(ModelLoadError, match='no state dict'):
        siamsa_core.load_model(empty, 'iros22')


def test_convert_to_own_format_and_back(tmp_path):
    source = reference_file('tii22', '.pth')
    out = str(tmp_path / 'tii.pt')
    siamsa_core.convert_release_checkpoint(source, out, 'tii22', note='test')
    raw = torch.load(out, weights_only=True)  # plain data only: no pickled code
    assert raw['format'] == 'siamsa_core.checkpoint'
    assert raw['model_config']['variant'] == 'tii22'
    assert raw['provenance']['source_file'] == 'tii_small.pth'
    assert len(raw['provenance']['source_sha256']) == 64
    assert not any(k.startswith(('grader.', 'new.')) for k in raw['state_dict'])
    converted = siamsa_core.load_model(out)
    original = siamsa_core.load_model(source, variant='tii22')
    assert converted.config == original.config
    for key, value in original.state_dict().items():
        assert torch.equal(value, converted.state_dict()[key])
    assert converted.checkpoint_metadata['provenance']['note'] == 'test'
    with pytest.raises(ModelLoadError, match='tii22 model'):
        siamsa_core.load_model(out, variant='iros22')
    assert read_checkpoint(out).layout == 'siamsa'


def test_cuda_request_without_cuda_is_a_config_error():
    if torch.cuda.is_available():
        pytest.skip('this machine has CUDA')
    with pytest.raises(ConfigError, match='CUDA'):
        siamsa_core.load_model(reference_file('iros22', '.pth'), 'iros22', device='cuda')


@pytest.mark.parametrize('value', [float('nan'), float('inf')])
def test_non_finite_weights_are_refused_at_load(tmp_path, value):
    from siamsa_core.network.checkpoint import save_checkpoint

    model = build_random_model(ModelConfig.preset('iros22', 0.125), seed=2)
    with torch.no_grad():
        model.state_dict()['psan.cls1_out.weight'].view(-1)[3] = value
    path = str(tmp_path / 'bad.pt')
    save_checkpoint(model, path)
    with pytest.raises(ModelLoadError, match=r'non-finite .*psan\.cls1_out\.weight'):
        siamsa_core.load_model(path)


def test_tracker_defaults_round_trip_and_reach_the_tracker(tmp_path):
    from siamsa_core.network.checkpoint import save_checkpoint, save_derived_checkpoint

    model = build_random_model(ModelConfig.preset('iros22', 0.125), seed=2)
    path = str(tmp_path / 'calibrated.pt')
    save_checkpoint(model, path, tracker_defaults={'size_calibration': 0.5,
                                                   'score_weights': (1.0, 2.0, 3.0)})
    loaded = siamsa_core.load_model(path)
    assert loaded.checkpoint_metadata['tracker_defaults'] == {
        'size_calibration': 0.5, 'score_weights': (1.0, 2.0, 3.0)}
    config = siamsa_core.SiamSATracker(loaded).config
    assert config.size_calibration == 0.5 and config.score_weights == (1.0, 2.0, 3.0)
    # the caller's config replaces them; a derived file keeps them unless told otherwise
    explicit = siamsa_core.TrackerConfig.preset('iros22')
    assert siamsa_core.SiamSATracker(loaded, explicit).config.size_calibration == 0.0
    kept = str(tmp_path / 'kept.pt')
    save_derived_checkpoint(loaded, kept, 'note', 'test')
    assert siamsa_core.load_model(kept).checkpoint_metadata['tracker_defaults'][
        'size_calibration'] == 0.5
    cleared = str(tmp_path / 'cleared.pt')
    save_derived_checkpoint(siamsa_core.load_model(path), cleared, 'note', 'test',
                            tracker_defaults={})
    assert 'tracker_defaults' not in siamsa_core.load_model(cleared).checkpoint_metadata
    assert siamsa_core.SiamSATracker(siamsa_core.load_model(cleared)).config == explicit


def test_release_checkpoints_record_no_tracker_settings():
    model = siamsa_core.load_model(reference_file('iros22', '.pth'), 'iros22')
    assert 'tracker_defaults' not in model.checkpoint_metadata
    assert siamsa_core.SiamSATracker(model).config == siamsa_core.TrackerConfig.preset('iros22')


@pytest.mark.parametrize('recorded,message', [
    ({'size_calibrate': 0.5}, 'unknown tracker settings'),
    ({'size_calibration': 2.0}, 'size_calibration'),
    ([0.5], 'must be a mapping'),
])
def test_bad_tracker_defaults_are_refused_at_load(tmp_path, recorded, message):
    from siamsa_core.network.checkpoint import save_checkpoint

    model = build_random_model(ModelConfig.preset('iros22', 0.125), seed=2)
    path = str(tmp_path / 'bad.pt')
    save_checkpoint(model, path)
    raw = torch.load(path, weights_only=True)
    raw['tracker_defaults'] = recorded
    torch.save(raw, path)
    with pytest.raises(ModelLoadError, match=message):
        siamsa_core.load_model(path)
    with pytest.raises(ConfigError, match=message):
        save_checkpoint(model, str(tmp_path / 'refused.pt'), tracker_defaults=recorded)
