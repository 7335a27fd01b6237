"""The frozen ImageNet features of the correlation tracker: shapes, runtimes agree."""

import numpy as np
import pytest

from siamsa_core.errors import ConfigError, InvalidInputError
from siamsa_core.network.frozen import imagenet_features

RNG = np.random.default_rng(5)


@pytest.fixture(scope='module')
def torch_features():
    return imagenet_features(threads=1, runtime='torch')


def test_stride_8_maps_of_112_channels(torch_features):
    assert torch_features.stride == 8
    template = torch_features(RNG.uniform(0, 255, (1, 3, 127, 127)).astype(np.float32))
    search = torch_features(RNG.uniform(0, 255, (3, 3, 255, 255)).astype(np.float32))
    assert template.shape == (1, 112, 16, 16) and search.shape == (3, 112, 32, 32)
    assert template.dtype == np.float32 and np.isfinite(search).all()
    assert torch_features.provenance()['licence']


@pytest.mark.parametrize('runtime', ['onnx', 'openvino'])
def test_the_exported_runtimes_agree_with_torch(torch_features, runtime):
    pytest.importorskip({'onnx': 'onnxruntime', 'openvino': 'openvino'}[runtime])
    features = imagenet_features(threads=1, runtime=runtime)
    for shape in ((1, 3, 127, 127), (3, 3, 255, 255)):
        crops = RNG.uniform(0, 255, shape).astype(np.float32)
        assert np.abs(features(crops) - torch_features(crops)).max() < 1e-3


def test_bad_runtime_and_crops_are_refused(torch_features):
    with pytest.raises(ConfigError):
        imagenet_features(runtime='tpu')
    with pytest.raises(InvalidInputError):
        torch_features(np.zeros((3, 127, 127), np.float32))


def test_the_stage_3_cut_gives_80_channels_at_stride_8_and_other_cuts_are_refused(
        torch_features):
    cut = imagenet_features(threads=1, runtime='torch', last_stage=3)
    crops = RNG.uniform(0, 255, (1, 3, 127, 127)).astype(np.float32)
    assert cut.stride == 8 and cut(crops).shape == (1, 80, 16, 16)
    assert cut.provenance()['cut'].startswith('stage 3') != torch_features.provenance()[
        'cut'].startswith('stage 3')
    with pytest.raises(ConfigError, match='last_stage'):
        imagenet_features(last_stage=5)
