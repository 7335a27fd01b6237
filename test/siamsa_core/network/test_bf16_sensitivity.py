"""``scripts/bf16_sensitivity.py``: one part of the bundled model at a time in bf16."""

import importlib.util
import os

import numpy as np
import pytest

torch = pytest.importorskip('torch')

SCRIPT = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'scripts',
                      'bf16_sensitivity.py')


def _script():
    spec = importlib.util.spec_from_file_location('bf16_sensitivity', SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_each_part_runs_the_models_own_forward_in_bf16_and_is_restored():
    from siamsa_core.network.checkpoint import default_checkpoint, load_model

    script = _script()
    model = load_model(default_checkpoint())
    rng = np.random.default_rng(0)
    template = rng.uniform(0, 255, (1, 3, 127, 127)).astype(np.float32)
    search = rng.uniform(0, 255, (1, 3, 287, 287)).astype(np.float32)
    with torch.no_grad():
        expected = model.track(torch.from_numpy(search), model.template(
            torch.from_numpy(template)))
    (fp32,) = script._run(model, template, [search], ())
    for name in script.OUTPUTS:
        np.testing.assert_array_equal(fp32[name], expected[name].numpy())
    # The bundled backbone's stage-2 skip is a part of its own: bf16 there moves the outputs.
    parts = script._part_calls(model)
    assert 'skip' in parts and 'prior' in parts
    (skip,) = script._run(model, template, [search], ('skip',))
    assert 0 < np.abs(skip['loc'] - fp32['loc']).max() < 0.1 * np.abs(fp32['loc']).max()
    # Every wrapped method is the class's again afterwards.
    for calls in parts.values():
        for owner, method in calls:
            assert method not in vars(owner), (type(owner).__name__, method)
    (again,) = script._run(model, template, [search], ())
    np.testing.assert_array_equal(again['cls1'], fp32['cls1'])
