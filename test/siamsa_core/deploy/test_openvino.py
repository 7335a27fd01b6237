"""The OpenVINO backend: parity with torch, bf16, int8, the reference clip, errors."""

import dataclasses
import os

import numpy as np
import pytest

import siamsa_core
import siamsa_core.tracking.backend
from siamsa_core import ConfigError, ExportError, SiamSATracker
from siamsa_core.deploy.builder import build_backend
from siamsa_core.deploy.onnx_export import compare_outputs, export_onnx, real_crop_pairs
from siamsa_core.deploy.quantize import calibration_pairs, quantize_track_graph
from siamsa_core.deploy.runtimes import OnnxBackend, OpenVinoBackend
from siamsa_core.network.checkpoint import BUNDLED_WEIGHTS
from siamsa_core.tracking.backend import TorchBackend
from test.conftest import SHARED, VAL_DATASET, reference_file

TRAIN_DATASET = os.path.join(SHARED, 'datasets', 'train')

pytest.importorskip('openvino')


@pytest.fixture(scope='module')
def exported(tmp_path_factory):
    model = siamsa_core.load_model(reference_file('iros22', '.pth'), variant='iros22')
    out = str(tmp_path_factory.mktemp('onnx_iros22'))
    export_onnx(model, out)
    return model, out


def test_fp32_matches_torch_on_reference_vectors_and_real_crops(exported, tmp_path):
    model, out = exported
    ref = np.load(reference_file('iros22', '_network.npz'))
    pairs = [(ref['template'], ref['search'])] + real_crop_pairs(VAL_DATASET, 'VOT_ball1', 2)
    backend = OpenVinoBackend(out, num_threads=2, cache_dir=str(tmp_path / 'cache'))
    diffs = compare_outputs(model, backend, pairs)
    assert max(diffs.values()) <= 1e-4, diffs
    # A second backend reads the compiled-model cache.
    assert any((tmp_path / 'cache').iterdir())
    again = OpenVinoBackend(out, num_threads=2, cache_dir=str(tmp_path / 'cache'))
    assert max(compare_outputs(model, again, pairs[:1]).values()) <= 1e-4


@pytest.mark.parametrize('precision', ['fp32', 'bf16'])
def test_uint8_crops_give_the_float_crops_outputs_exactly(exported, precision):
    # The tracker's crops (crop_format): uint8 NHWC, converted inside the compiled graph.
    _, out = exported
    backend = OpenVinoBackend(out, precision=precision, num_threads=2)
    assert SiamSATracker(backend).crop_format == 'nhwc_uint8'
    z_crop, x_crop = real_crop_pairs(VAL_DATASET, 'VOT_ball1', 1)[0]
    as_uint8 = [np.ascontiguousarray(c.transpose(0, 2, 3, 1).astype(np.uint8))
                for c in (z_crop, x_crop)]
    assert np.array_equal(as_uint8[1].transpose(0, 3, 1, 2), x_crop)
    features = backend.template(z_crop)
    for a, b in zip(features, backend.template(as_uint8[0])):
        np.testing.assert_array_equal(a, b)
    want = backend.track(x_crop, features)
    got = backend.track(as_uint8[1], features)
    for name in want:
        np.testing.assert_array_equal(got[name], want[name])


def test_fp32_reproduces_the_reference_clip(exported):
    _, out = exported
    clip = np.load(reference_file('iros22', '_tracker.npz'))
    tracker = SiamSATracker(OpenVinoBackend(out, num_threads=2))
    start = tracker.start(clip['frames'][0], clip['init_box'])
    for t in range(1, len(clip['frames'])):
        before = clip['state_before'][t - 1]
        state = dataclasses.replace(start, center_xy=before[:2].copy(),
                                    size_wh=before[2:].copy())
        _, result = tracker.step(state, clip['frames'][t])
        assert np.abs(np.subtract(result.box_xywh, clip['bbox'][t - 1])).max() <= 1e-3
        assert abs(result.score - clip['best_score'][t - 1]) <= 1e-5


def test_bf16_runs_close_to_fp32(exported):
    model, out = exported
    pairs = real_crop_pairs(VAL_DATASET, 'VOT_ball1', 2)
    backend = OpenVinoBackend(out, precision='bf16', num_threads=2)
    diffs = compare_outputs(model, backend, pairs)
    reference = siamsa_core.tracking.backend.TorchBackend(model)
    z_crop, x_crop = pairs[0]
    outputs = reference.track(x_crop, reference.template(z_crop))
    spread = max(float(np.ptp(v)) for v in outputs.values())
    assert 0.0 < max(diffs[n] for n in ('cls1', 'cls2', 'loc')) < 0.2 * spread, diffs


def test_int8_runs_the_calibrated_graph_close_to_fp32(tmp_path):
    # Trained weights: an untrained net's near-zero outputs say nothing about quantisation.
    model = siamsa_core.load_model(BUNDLED_WEIGHTS)
    out = str(tmp_path)
    export_onnx(model, out)
    quantize_track_graph(out, calibration_pairs(
        TRAIN_DATASET, ['UAV123_10fps_bike1', 'UAVDT_S1606'], 2), 'two train videos')
    int8 = OpenVinoBackend(out, precision='int8', num_threads=2)
    assert int8.precision == 'int8' and int8.metadata['siamsa.graph'] == 'track'
    ort_int8 = OnnxBackend(out, precision='int8', num_threads=2)
    pairs = real_crop_pairs(VAL_DATASET, 'VOT_ball1', 2)
    # Quantised, so not equal to fp32, but close (measured: loc up to 0.27 of its spread, a
    # little more than ONNX Runtime's kernels on the same graph), and the most confident cell
    # stays put. Tracking accuracy is measured by scripts/backend_report.sh accuracy.
    fp32 = TorchBackend(model)
    for z_crop, x_crop in pairs:
        got = int8.track(x_crop, int8.template(z_crop))
        want = fp32.track(x_crop, fp32.template(z_crop))
        ort = ort_int8.track(x_crop, ort_int8.template(z_crop))
        for name, value in want.items():
            spread = float(np.ptp(value))
            assert 0.0 < np.abs(got[name] - value).max() < 0.35 * spread, name
            assert np.abs(got[name] - ort[name]).max() < 0.35 * spread, name
        best = [np.unravel_index(np.argmax(o['cls2'][0, 1]), o['cls2'].shape[2:])
                for o in (got, want)]
        assert max(abs(a - b) for a, b in zip(*best)) <= 1


def test_build_backend_and_errors(exported, tmp_path, monkeypatch):
    model, out = exported
    assert isinstance(build_backend(model, 'openvino', 'fp32', out), OpenVinoBackend)
    cache = tmp_path / 'ov_cache'
    build_backend(model, 'openvino', 'fp32', out, num_threads=1, cache_dir=str(cache))
    assert any(cache.iterdir())
    with pytest.raises(ConfigError, match='runs'):
        build_backend(model, 'openvino', 'fp16', out)
    with pytest.raises(ConfigError, match='calibrated'):
        build_backend(model, 'openvino', 'int8')
    with pytest.raises(ExportError, match='--int8'):
        build_backend(model, 'openvino', 'int8', out)
    with pytest.raises(ExportError, match='not found'):
        OpenVinoBackend(str(tmp_path))
    import builtins

    real_import = builtins.__import__

    def no_openvino(name, *args, **kwargs):
        if name == 'openvino':
            raise ImportError('no openvino')
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, '__import__', no_openvino)
    with pytest.raises(ExportError, match='pip install'):
        OpenVinoBackend(out)


def test_recorded_tracker_settings_reach_the_openvino_tracker(tmp_path):
    from siamsa_core.config import ModelConfig
    from siamsa_core.network.checkpoint import save_checkpoint
    from siamsa_core.network.random_model import build_random_model

    path = str(tmp_path / 'calibrated.pt')
    save_checkpoint(build_random_model(ModelConfig.preset('iros22', 0.125)), path,
                    tracker_defaults={'size_calibration': 0.25})
    out = str(tmp_path / 'graphs')
    export_onnx(siamsa_core.load_model(path), out)
    assert SiamSATracker(OpenVinoBackend(out)).config.size_calibration == 0.25
