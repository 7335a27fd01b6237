"""The network against the release's reference outputs, every preset, the template cache."""

import numpy as np
import pytest
import torch

import siamsa_core
from siamsa_core import InvalidInputError, ModelConfig
from siamsa_core.network.random_model import build_random_model
from test.conftest import reference_file

OUTPUTS = ('cls1', 'cls2', 'cls3', 'loc', 'shape')


@pytest.mark.parametrize('variant', ['iros22', 'tii22'])
def test_reference_network_outputs(variant):
    model = siamsa_core.load_model(reference_file(variant, '.pth'), variant=variant)
    ref = np.load(reference_file(variant, '_network.npz'))
    z, x = torch.from_numpy(ref['template']), torch.from_numpy(ref['search'])
    with torch.no_grad():
        z4, z5 = model.backbone(z)
        out = model.track(x, model.template(z))
    np.testing.assert_allclose(z4.numpy(), ref['zf4'], rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(z5.numpy(), ref['zf5'], rtol=1e-4, atol=1e-4)
    for name in OUTPUTS:
        assert out[name].shape == ref[name].shape
        np.testing.assert_allclose(out[name].numpy(), ref[name], rtol=1e-4, atol=1e-4,
                                   err_msg=name)


@pytest.mark.parametrize('variant', ['iros22', 'tii22'])
@pytest.mark.parametrize('width', [1.0, 0.5, 0.25])
def test_every_preset_builds_and_runs(variant, width):
    config = ModelConfig.preset(variant, width)
    model = build_random_model(config)
    with torch.no_grad():
        features = model.template(torch.rand(1, 3, 127, 127) * 255)
        out = model.track(torch.rand(1, 3, 287, 287) * 255, features)
    channels = {'cls1': 2, 'cls2': 2, 'cls3': 1, 'loc': 4, 'shape': 4}
    for name, c in channels.items():
        assert out[name].shape == (1, c, 21, 21)
        assert torch.isfinite(out[name]).all()
    assert features.z4.shape == (1, config.backbone_channels[3], 8, 8)
    assert features.apn_kernel.shape == (1, config.head_channels, 6, 6)


def test_track_does_not_recompute_template_branches():
    model = build_random_model(ModelConfig.preset('iros22', 0.25))
    calls = []
    for block in (model.apn.template_f5_block, model.psan.template_f5_block):
        block.register_forward_hook(lambda *args: calls.append(1))
    with torch.no_grad():
        features = model.template(torch.rand(1, 3, 127, 127) * 255)
        assert len(calls) == 2
        for _ in range(3):
            model.track(torch.rand(1, 3, 287, 287) * 255, features)
    assert len(calls) == 2


def test_spatial_attention_only_in_tii22():
    iros = build_random_model(ModelConfig.preset('iros22', 0.25), seed=3)
    tii = build_random_model(ModelConfig.preset('tii22', 0.25), seed=3)
    z, x = torch.rand(1, 3, 127, 127) * 255, torch.rand(1, 3, 287, 287) * 255
    with torch.no_grad():
        for model in (iros, tii):
            model.psan.spatial_attention.gamma.fill_(0.0)
        base = {m: m.track(x, m.template(z))['cls1'] for m in (iros, tii)}
        torch.testing.assert_close(base[iros], base[tii])
        for model in (iros, tii):
            model.psan.spatial_attention.gamma.fill_(0.7)
        assert torch.equal(iros.track(x, iros.template(z))['cls1'], base[iros])
        assert not torch.allclose(tii.track(x, tii.template(z))['cls1'], base[tii])


@pytest.mark.parametrize('bad', [torch.rand(1, 3, 100, 127), torch.rand(3, 127, 127),
                                 torch.zeros(1, 3, 127, 127, dtype=torch.uint8),
                                 np.zeros((1, 3, 127, 127), np.float32)])
def test_template_input_contract(bad):
    model = build_random_model(ModelConfig.preset('iros22', 0.25))
    with pytest.raises(InvalidInputError):
        model.template(bad)


def test_model_config_validation():
    with pytest.raises(siamsa_core.ConfigError):
        ModelConfig.preset('siamrpn')
    with pytest.raises(siamsa_core.ConfigError):
        ModelConfig.preset('iros22', width=0)
    with pytest.raises(siamsa_core.ConfigError):
        ModelConfig(head_channels=100, group_norm_groups=32)
    config = ModelConfig.preset('tii22', 0.25)
    assert ModelConfig.from_dict(config.to_dict()) == config
    assert config.group_norm_groups == 16 and config.backbone_channels == (24, 64, 96, 96, 64)
