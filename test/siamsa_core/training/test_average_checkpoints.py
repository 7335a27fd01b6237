"""``scripts/average_checkpoints.py``: weighted means, growing the backbone extended."""

import dataclasses
import os
import subprocess
import sys

import pytest

torch = pytest.importorskip('torch')

SCRIPT = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'scripts',
                      'average_checkpoints.py')


def _average(*args):
    return subprocess.run([sys.executable, SCRIPT, *args], capture_output=True, text=True,
                          timeout=300)


def test_a_weighted_mean_with_a_grown_start(tmp_path):
    import siamsa_core
    from siamsa_core.config import ModelConfig
    from siamsa_core.network.checkpoint import load_model
    from siamsa_core.network.random_model import build_random_model

    def config(backbone):
        return dataclasses.replace(ModelConfig.preset('iros22', 0.125, backbone=backbone),
                                   correlation_prior=True)

    skip = build_random_model(config('efficientnet_lite0_s4s16_skip2'), seed=1)
    torch.nn.init.normal_(skip.backbone.skip.weight)  # a trained skip conv is not zero
    base = build_random_model(config('efficientnet_lite0_s4s16'), seed=2)
    paths = [str(tmp_path / 'skip.pt'), str(tmp_path / 'base.pt')]
    siamsa_core.save_checkpoint(skip, paths[0])
    siamsa_core.save_checkpoint(base, paths[1])
    out = str(tmp_path / 'mean.pt')
    # Another backbone is refused unless it is grown first.
    refused = _average(*paths, '--out', out)
    assert refused.returncode == 2 and 'another model config' in refused.stderr
    done = _average(*paths, '--grow', '--weights', '3,1', '--out', out, '--head-weight', '0.5')
    assert done.returncode == 0, done.stderr
    assert 'skip.pt x 0.75, base.pt x 0.25' in done.stdout
    mean = load_model(out)
    assert mean.config.backbone == 'efficientnet_lite0_s4s16_skip2'
    assert mean.config.head_logit_weight == 0.5
    state, a, b = mean.state_dict(), skip.state_dict(), base.state_dict()
    name = 'backbone.neck4.0.weight'
    torch.testing.assert_close(state[name], 0.75 * a[name] + 0.25 * b[name])
    # The grown start's skip conv is zero: the mean holds 0.75 of the trained one.
    torch.testing.assert_close(state['backbone.skip.weight'], 0.75 * a['backbone.skip.weight'])
    bad = _average(*paths, '--grow', '--weights', '1', '--out', out)
    assert bad.returncode == 2 and '--weights needs 2' in bad.stderr
