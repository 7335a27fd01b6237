"""ONNX export: checked graphs with metadata, parity with torch, the ONNX Runtime backend."""

import dataclasses
import json
import os
import shutil

import numpy as np
import pytest
import torch

import siamsa_core
from siamsa_core import ExportError, SiamSATracker
from siamsa_core.deploy.graphs import MANIFEST_FILE, TEMPLATE_FILE
from siamsa_core.deploy.onnx_export import compare_outputs, export_onnx, real_crop_pairs
from siamsa_core.deploy.runtimes import OnnxBackend
from test.conftest import VAL_DATASET, check_reference_steps, reference_file


@pytest.fixture(scope='module', params=['iros22', 'tii22'])
def exported(request, tmp_path_factory):
    variant = request.param
    model = siamsa_core.load_model(reference_file(variant, '.pth'), variant=variant)
    out = str(tmp_path_factory.mktemp(f'onnx_{variant}'))
    export_onnx(model, out)
    return variant, model, out


def test_graphs_carry_metadata(exported):
    import onnx

    variant, model, out = exported
    with open(os.path.join(out, MANIFEST_FILE)) as handle:
        manifest = json.load(handle)
    assert manifest['siamsa.variant'] == variant
    for name in ('template.onnx', 'track.onnx'):
        proto = onnx.load(os.path.join(out, name))
        onnx.checker.check_model(proto, full_check=True)
        meta = {p.key: p.value for p in proto.metadata_props}
        assert json.loads(meta['siamsa.model_config']) == model.config.to_dict()
        assert meta['siamsa.weights_sha256'] == manifest['siamsa.weights_sha256']
        contract = json.loads(meta['siamsa.input_contract'])
        assert contract['track']['search'] == [1, 3, 287, 287]
        assert proto.opset_import[0].version == 17
        # Static shapes only.
        for value in list(proto.graph.input) + list(proto.graph.output):
            dims = value.type.tensor_type.shape.dim
            assert all(d.dim_value > 0 for d in dims), value.name


def test_parity_on_reference_vectors_and_real_crops(exported):
    variant, model, out = exported
    ref = np.load(reference_file(variant, '_network.npz'))
    pairs = [(ref['template'], ref['search'])] + real_crop_pairs(VAL_DATASET, 'VOT_ball1')
    diffs = compare_outputs(model, OnnxBackend(out), pairs)
    assert max(diffs.values()) <= 1e-4, diffs
    backend = OnnxBackend(out)
    outputs = backend.track(ref['search'], backend.template(ref['template']))
    for name in ('cls1', 'cls2', 'cls3', 'loc', 'shape'):
        np.testing.assert_allclose(outputs[name], ref[name], atol=1e-4, rtol=1e-4)


def test_onnx_tracker_on_the_reference_clip(exported):
    variant, _, out = exported
    clip = np.load(reference_file(variant, '_tracker.npz'))
    tracker = SiamSATracker(OnnxBackend(out))
    assert tracker.config == siamsa_core.TrackerConfig.preset(variant)
    start = tracker.start(clip['frames'][0], clip['init_box'])
    errors = []
    for t in range(1, len(clip['frames'])):
        before = clip['state_before'][t - 1]
        state = dataclasses.replace(start, center_xy=before[:2].copy(),
                                    size_wh=before[2:].copy())
        _, result = tracker.step(state, clip['frames'][t])
        errors.append((np.abs(np.subtract(result.box_xywh, clip['bbox'][t - 1])).max(),
                       abs(result.score - clip['best_score'][t - 1])))
    # Exact but the named near-ties of tii22's reference clip (test/conftest.py).
    check_reference_steps(variant, errors)
    if variant == 'iros22':
        tracker.init(clip['frames'][0], clip['init_box'])
        for t in range(1, len(clip['frames'])):
            result = tracker.update(clip['frames'][t])
            np.testing.assert_allclose(result.box_xywh, clip['bbox'][t - 1], atol=1e-3, rtol=0)


def test_backend_rejects_bad_folders(exported, tmp_path):
    _, _, out = exported
    with pytest.raises(ExportError, match='not found'):
        OnnxBackend(str(tmp_path))
    other = siamsa_core.load_model(reference_file('iros22', '.pth'), variant='iros22')
    with np.errstate(all='ignore'):
        for p in other.parameters():
            p.data.mul_(1.5)
    mixed = str(tmp_path / 'mixed')
    export_onnx(other, mixed)
    shutil.copy(os.path.join(out, TEMPLATE_FILE), os.path.join(mixed, TEMPLATE_FILE))
    with pytest.raises(ExportError, match='different weights'):
        OnnxBackend(mixed)
    with pytest.raises(ExportError, match='not available'):
        OnnxBackend(out, providers=['NoSuchExecutionProvider'])


def test_the_max_over_scales_reduces_a_4d_view(exported):
    # OpenVINO runs a 4-D ReduceMax faster than the 5-D one over the scale axis.
    import onnx

    _, _, out = exported
    graph = onnx.shape_inference.infer_shapes(onnx.load(os.path.join(out, 'track.onnx'))).graph
    ranks = {v.name: len(v.type.tensor_type.shape.dim) for v in graph.value_info}
    reductions = [n for n in graph.node if n.op_type == 'ReduceMax']
    assert len(reductions) == 4 and all(ranks[n.input[0]] == 4 for n in reductions)


@pytest.mark.parametrize('backbone', ['efficientnet_lite0_s4s16',
                                      'efficientnet_lite0_s4s16_skip2',
                                      'efficientnet_lite0_s4s16_skip21'])
def test_correlation_prior_model_exports_with_parity(tmp_path, backbone):
    # The stride-16 EfficientNet cut with the correlation prior: the graphs keep the five
    # outputs (the prior is folded into cls1 / cls2) and match torch on real crops.
    from siamsa_core.config import ModelConfig
    from siamsa_core.network.random_model import build_random_model

    config = dataclasses.replace(ModelConfig.preset('iros22', 0.125, backbone=backbone),
                                 correlation_prior=True)
    model = build_random_model(config)
    for name in ('skip', 'fine_skip'):
        if hasattr(model.backbone, name):  # not the zero start
            torch.nn.init.normal_(getattr(model.backbone, name).weight, std=0.05)
    out = str(tmp_path / 'prior')
    export_onnx(model, out)
    diffs = compare_outputs(model, OnnxBackend(out), real_crop_pairs(VAL_DATASET, 'VOT_ball1', 2))
    assert max(diffs.values()) <= 1e-4, diffs
    # The stride-2 "same" convs are single convs with asymmetric padding in the graph (no
    # padded copies, no stride-1 conv sampled by Slice).
    import onnx
    graph = onnx.load(os.path.join(out, 'track.onnx')).graph
    features = [n for n in graph.node if n.name.startswith('/backbone/features/')]
    conv_outputs = {o for n in features if n.op_type == 'Conv' for o in n.output}
    assert not [n.name for n in features if n.op_type == 'Concat']
    assert not [n.name for n in features if n.op_type == 'Slice' and n.input[0] in conv_outputs]
    assert any(list(a.ints) == [0, 0, 1, 1] for n in graph.node if n.op_type == 'Conv'
               for a in n.attribute if a.name == 'pads')


def test_box_anchor_travels_in_the_graph_metadata(tmp_path):
    # The runtime backends tell the tracker what loc is relative to; old graphs mean 'apn'.
    from siamsa_core.config import ModelConfig
    from siamsa_core.network.random_model import build_random_model
    from siamsa_core.tracking.tracker import SiamSATracker

    config = dataclasses.replace(ModelConfig.preset('iros22', 0.125), box_anchor='previous')
    out = str(tmp_path / 'previous')
    export_onnx(build_random_model(config), out)
    backend = OnnxBackend(out)
    assert backend.box_anchor == 'previous'
    assert SiamSATracker(backend).box_anchor == 'previous'
    from siamsa_core.bundled import bundled_graphs
    assert OnnxBackend(bundled_graphs()).box_anchor == 'apn'


def test_template_context_dim_travels_in_the_graph_metadata(tmp_path):
    from siamsa_core.bundled import bundled_graphs
    from siamsa_core.config import ModelConfig
    from siamsa_core.network.random_model import build_random_model
    from siamsa_core.tracking.tracker import SiamSATracker

    config = dataclasses.replace(ModelConfig.preset('iros22', 0.125), template_context_dim=0.4)
    out = str(tmp_path / 'dimmed')
    export_onnx(build_random_model(config), out)
    assert SiamSATracker(OnnxBackend(out)).template_context_dim == 0.4
    assert OnnxBackend(bundled_graphs()).template_context_dim == 0.0
    from siamsa_core.deploy.graphs import model_option
    assert model_option({}, 'box_anchor') == 'apn'  # ModelConfig's defaults for older graphs
    assert model_option({}, 'template_context_dim') == 0.0
    with pytest.raises(KeyError, match='no field'):
        model_option({}, 'box_anchors')


def test_recorded_tracker_settings_travel_in_the_graph_metadata(tmp_path):
    from siamsa_core.config import ModelConfig
    from siamsa_core.deploy.graphs import graph_tracker_defaults
    from siamsa_core.network.checkpoint import save_checkpoint
    from siamsa_core.network.random_model import build_random_model

    path = str(tmp_path / 'calibrated.pt')
    save_checkpoint(build_random_model(ModelConfig.preset('iros22', 0.125)), path,
                    tracker_defaults={'size_calibration': 0.5, 'size_calibration_fade': 0.7})
    out = str(tmp_path / 'graphs')
    export_onnx(siamsa_core.load_model(path), out)
    backend = OnnxBackend(out)
    assert backend.tracker_defaults == {'size_calibration': 0.5, 'size_calibration_fade': 0.7}
    config = SiamSATracker(backend).config
    assert (config.size_calibration, config.size_calibration_fade) == (0.5, 0.7)
    assert graph_tracker_defaults({}) == {}  # graphs of a model that records none, older graphs
    with pytest.raises(ExportError, match='not JSON'):
        graph_tracker_defaults({'siamsa.tracker_defaults': '{size'})
    with pytest.raises(ExportError, match='unknown tracker settings'):
        graph_tracker_defaults({'siamsa.tracker_defaults': '{"size": 1}'})
