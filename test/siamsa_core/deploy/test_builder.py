"""The model + backend builder's choice object."""

import pytest

from siamsa_core.deploy.builder import ModelChoice
from siamsa_core.errors import ConfigError


def test_a_checkpoint_and_random_weights_exclude_each_other():
    with pytest.raises(ConfigError, match='exclude each other'):
        ModelChoice(checkpoint='model.pt', random_weights=True)
    assert ModelChoice(random_weights=True).random_weights


def _resolve(**fields):
    from siamsa_core.deploy.builder import resolve_choice
    return resolve_choice(ModelChoice(**fields))


def test_auto_runs_openvino_fp32_where_installed_and_names_native_bf16(monkeypatch):
    # bf16 must be measured per model (the previous default lost 0.06 val AUC): offered,
    # never chosen by auto.
    from siamsa_core.deploy import builder

    monkeypatch.delenv('SIAMSA_DEFAULT_WEIGHTS', raising=False)
    monkeypatch.setattr(builder, 'openvino_available', lambda: True)
    monkeypatch.setattr(builder, 'openvino_cpu_has_bf16', lambda: True)
    resolved, alone, note = _resolve(backend='auto', precision='auto')
    assert (resolved.backend, resolved.precision, alone) == ('openvino', 'fp32', True)
    assert 'backend auto runs OpenVINO' in note and 'precision auto runs fp32' in note
    assert 'runs bf16 natively' in note
    assert builder.BUNDLED_BF16_NOTE in note
    # The bundled model's bf16 figures are not quoted for someone else's model.
    for own in ({'checkpoint': 'model.pt'}, {'onnx_dir': 'graphs'}):
        note = _resolve(backend='auto', precision='auto', **own)[2]
        assert 'runs bf16 natively' in note and builder.BUNDLED_BF16_NOTE not in note, own
    monkeypatch.setattr(builder, 'openvino_cpu_has_bf16', lambda: False)
    resolved, _, note = _resolve(backend='auto', precision='auto')
    assert resolved.precision == 'fp32' and 'bf16' not in note
    assert _resolve(backend='auto', precision='bf16')[0].precision == 'bf16'
    # An explicit precision is kept; one the resolved backend lacks is an error.
    assert _resolve(backend='auto', precision='int8', onnx_dir='g')[0].precision == 'int8'


def test_auto_without_openvino_runs_onnx_runtime_fp32(monkeypatch):
    from siamsa_core.deploy import builder

    monkeypatch.setattr(builder, 'openvino_available', lambda: False)
    resolved, _, note = _resolve(backend='auto', precision='auto')
    assert (resolved.backend, resolved.precision) == ('onnx', 'fp32')
    assert 'openvino is not installed: backend auto runs ONNX Runtime' in note
    with pytest.raises(ConfigError, match='runs'):
        _resolve(backend='auto', precision='bf16')


def test_precision_auto_on_a_named_backend():
    assert _resolve(backend='torch', precision='auto')[0].precision == 'fp32'
    assert _resolve(backend='onnx', precision='auto')[0].precision == 'fp32'


def test_the_cpu_check_reads_openvino():
    pytest.importorskip('openvino')
    from siamsa_core.runtime import openvino_available, openvino_cpu_has_bf16
    assert openvino_available()
    assert isinstance(openvino_cpu_has_bf16(), bool)


def test_bf16_on_the_bundled_model_states_its_measured_loss(monkeypatch):
    from siamsa_core.deploy import builder

    monkeypatch.delenv('SIAMSA_DEFAULT_WEIGHTS', raising=False)
    for backend in ('openvino', 'torch'):
        if backend == 'openvino':
            pytest.importorskip('openvino')
        else:
            pytest.importorskip('torch')
        note = _resolve(backend=backend, precision='bf16')[2]
        assert builder.BUNDLED_BF16_NOTE in note, (backend, note)
    # Other models' bf16 loss is not known: no such note.
    assert builder.BUNDLED_BF16_NOTE not in _resolve(backend='openvino', precision='bf16',
                                                     onnx_dir='graphs')[2]
    assert builder.BUNDLED_BF16_NOTE not in _resolve(backend='torch', precision='bf16',
                                                     checkpoint='model.pt')[2]
    assert builder.BUNDLED_BF16_NOTE not in _resolve(backend='openvino', precision='fp32')[2]


def test_bf16_on_a_cpu_without_bf16_says_what_runs(monkeypatch):
    # An AVX2-only CPU (e.g. AMD EPYC Zen 3): OpenVINO quietly runs f32, torch emulates bf16.
    pytest.importorskip('torch')
    from siamsa_core.deploy import builder

    monkeypatch.setattr(builder, 'openvino_cpu_has_bf16', lambda: False)
    monkeypatch.setattr(builder, 'torch_cpu_has_bf16', lambda: False)
    note = _resolve(backend='openvino', precision='bf16', onnx_dir='graphs')[2]
    assert 'no native bf16' in note and 'runs the graphs at f32' in note
    note = _resolve(backend='torch', precision='bf16', checkpoint='model.pt')[2]
    assert 'torch emulates bf16' in note
    monkeypatch.setattr(builder, 'openvino_cpu_has_bf16', lambda: True)
    monkeypatch.setattr(builder, 'torch_cpu_has_bf16', lambda: True)
    for backend in ('openvino', 'torch'):
        assert 'bf16' not in _resolve(backend=backend, precision='bf16', checkpoint='m.pt')[2]
    # Nothing is said where bf16 was not asked for.
    monkeypatch.setattr(builder, 'torch_cpu_has_bf16', lambda: False)
    assert 'emulates' not in _resolve(backend='torch', precision='fp32')[2]


def test_the_torch_cpu_check_returns_a_bool():
    pytest.importorskip('torch')
    from siamsa_core.runtime import torch_cpu_has_bf16
    assert isinstance(torch_cpu_has_bf16(), bool)
