"""Int8 quantisation of the track graph: calibrated on real crops, run by the ONNX backend."""

import json
import os

import numpy as np
import pytest

import siamsa_core
from siamsa_core import ConfigError, ExportError, SiamSATracker
from siamsa_core.deploy.builder import build_backend
from siamsa_core.deploy.runtimes import OnnxBackend
from siamsa_core.tracking.backend import TorchBackend
from siamsa_core.network.backbone import BACKBONES
from siamsa_core.network.checkpoint import BUNDLED_WEIGHTS
from siamsa_core.deploy.graphs import MANIFEST_FILE, TRACK_INT8_FILE
from siamsa_core.deploy.onnx_export import export_onnx, real_crop_pairs
from siamsa_core.deploy.quantize import calibration_pairs, quantize_track_graph
from test.conftest import SHARED, VAL_DATASET, reference_file

TRAIN_DATASET = os.path.join(SHARED, 'datasets', 'train')


@pytest.fixture(scope='module')
def quantized(tmp_path_factory):
    # Trained weights (the release's): an untrained net's near-zero outputs say nothing.
    model = siamsa_core.load_model(reference_file('iros22', '.pth'), variant='iros22')
    out = str(tmp_path_factory.mktemp('int8'))
    export_onnx(model, out)
    pairs = calibration_pairs(TRAIN_DATASET, ['UAV123_10fps_bike1', 'OTB_Human3'], 2)
    path = quantize_track_graph(out, pairs, 'two train videos')
    return model, out, path


def test_int8_graph_is_written_with_metadata(quantized):
    import onnx

    _, out, path = quantized
    assert os.path.basename(path) == TRACK_INT8_FILE
    proto = onnx.load(path)
    meta = {p.key: p.value for p in proto.metadata_props}
    assert meta['siamsa.precision'] == 'int8' and meta['siamsa.graph'] == 'track'
    assert meta['siamsa.calibration'] == 'two train videos'
    assert meta['siamsa.calibration_pairs'] == '4'
    ops = {node.op_type for node in proto.graph.node}
    assert {'QuantizeLinear', 'DequantizeLinear'} <= ops
    with open(os.path.join(out, MANIFEST_FILE)) as handle:
        assert json.load(handle)['files']['track_int8'] == TRACK_INT8_FILE


def test_int8_outputs_follow_fp32_on_the_bundled_model(tmp_path):
    # The trained default model (an untrained or random net's near-zero outputs say nothing).
    model = siamsa_core.load_model(BUNDLED_WEIGHTS)
    export_onnx(model, str(tmp_path))
    quantize_track_graph(str(tmp_path), calibration_pairs(
        TRAIN_DATASET, ['UAV123_10fps_bike1', 'UAVDT_S1606'], 2), 'two train videos')
    int8, fp32 = OnnxBackend(str(tmp_path), precision='int8'), TorchBackend(model)
    for z_crop, x_crop in real_crop_pairs(VAL_DATASET, 'VOT_ball1', 2):
        got = int8.track(x_crop, int8.template(z_crop))
        want = fp32.track(x_crop, fp32.template(z_crop))
        for name, value in want.items():
            spread = float(value.max() - value.min())
            assert 0.0 < float(np.abs(got[name] - value).max()) < 0.25 * spread, name
        # The most confident cell (what the tracker picks, before its window) stays put.
        best = [np.unravel_index(np.argmax(o['cls2'][0, 1]), o['cls2'].shape[2:])
                for o in (got, want)]
        assert max(abs(a - b) for a, b in zip(*best)) <= 1


def test_int8_backend_tracks(quantized):
    _, out, _ = quantized
    tracker = SiamSATracker(build_backend(None, 'onnx', 'int8', out, num_threads=1))
    frame = np.full((240, 320, 3), 90, np.uint8)
    frame[100:140, 140:180] = 200
    tracker.init(frame, (140, 100, 40, 40))
    box = tracker.update(frame).box_xywh
    assert np.all(np.isfinite(box))


def test_errors_say_what_to_do(quantized, tmp_path):
    model, _, _ = quantized
    export_onnx(model, str(tmp_path))
    with pytest.raises(ExportError, match='--int8'):
        OnnxBackend(str(tmp_path), precision='int8')
    with pytest.raises(ExportError, match='precision'):
        OnnxBackend(str(tmp_path), precision='fp16')
    with pytest.raises(ConfigError, match='calibrated'):
        build_backend(model, 'onnx', 'int8')
    with pytest.raises(ConfigError, match='torch backend runs'):
        build_backend(model, 'torch', 'int8')
    with pytest.raises(ConfigError, match='onnx backend runs'):
        build_backend(model, 'onnx', 'bf16')
    with pytest.raises(ConfigError, match='backend must be'):
        build_backend(model, 'tensorrt')
    with pytest.raises(ExportError, match='at least one'):
        quantize_track_graph(str(tmp_path), [])


def test_int8_keeps_pretrained_features_in_fp32_and_quantises_alexnet(tmp_path):
    # The EfficientNet features stay fp32 (int8 there cost 0.12 val AUC); the heads and every
    # AlexNet layer are quantised.
    import dataclasses

    import onnx

    from siamsa_core.config import ModelConfig
    from siamsa_core.network.random_model import build_random_model

    def quantised_convs(model, name):
        out = str(tmp_path / name)
        export_onnx(model, out)
        quantize_track_graph(out, real_crop_pairs(VAL_DATASET, 'VOT_ball1', 1))
        graph = onnx.load(os.path.join(out, TRACK_INT8_FILE)).graph
        dequantised = {n.output[0] for n in graph.node if n.op_type == 'DequantizeLinear'}
        convs = [n for n in graph.node if n.op_type == 'Conv']
        return {n.name for n in convs if n.input[0] in dequantised}, {n.name for n in convs}

    effnet = build_random_model(dataclasses.replace(
        ModelConfig.preset('iros22', 0.125, backbone='efficientnet_lite0_s4s16'),
        correlation_prior=True))
    quantised, convs = quantised_convs(effnet, 'effnet')
    features = {n for n in convs if n.startswith('/backbone/features/')}
    assert features and not quantised & features
    assert any(n.startswith('/psan/') for n in quantised)
    alexnet = build_random_model(ModelConfig.preset('iros22', 0.125))
    quantised, _ = quantised_convs(alexnet, 'alexnet')
    assert any(n.startswith('/backbone/layer1/') for n in quantised)


def test_pretrained_features_matching_no_fp32_prefix_are_an_error(tmp_path, monkeypatch):
    # The kept-fp32 nodes are found by module path; a renamed module must not quantise the
    # pretrained features silently.
    import dataclasses

    from siamsa_core.config import ModelConfig
    from siamsa_core.deploy import quantize
    from siamsa_core.network.random_model import build_random_model

    model = build_random_model(dataclasses.replace(
        ModelConfig.preset('iros22', 0.125, backbone='efficientnet_lite0_s4s16'),
        correlation_prior=True))
    out = str(tmp_path / 'effnet')
    export_onnx(model, out)
    monkeypatch.setattr(quantize, 'FP32_NODE_PREFIXES', ('/backbone/renamed/',))
    with pytest.raises(ExportError, match='efficientnet_lite0_s4s16 backbone matches'):
        quantize_track_graph(out, real_crop_pairs(VAL_DATASET, 'VOT_ball1', 1))


@pytest.mark.parametrize('backbone', [name for name, spec in sorted(BACKBONES.items())
                                      if spec.pretrained])
def test_every_pretrained_feature_conv_carries_the_fp32_prefix(tmp_path, backbone):
    # int8 keeps nodes named under FP32_NODE_PREFIXES in fp32: every conv of the pretrained
    # features must be named there in the graph, whichever way the backbone calls them.
    import dataclasses

    import onnx
    import torch

    from siamsa_core.config import ModelConfig
    from siamsa_core.deploy.quantize import FP32_NODE_PREFIXES
    from siamsa_core.network.random_model import build_random_model

    model = build_random_model(dataclasses.replace(
        ModelConfig.preset('iros22', 0.125, backbone=backbone), correlation_prior=True))
    out = str(tmp_path / backbone)
    export_onnx(model, out)
    graph = onnx.load(os.path.join(out, 'track.onnx')).graph
    kept = [n for n in graph.node if n.op_type == 'Conv' and n.name.startswith(FP32_NODE_PREFIXES)]
    wanted = sum(isinstance(m, torch.nn.Conv2d) for m in model.backbone.features.modules())
    assert len(kept) == wanted
