"""The opt-in approach-aware size update (``TrackerConfig.size_rate_gain``)."""

import numpy as np
import pytest

from siamsa_core import SiamSATracker, TrackerConfig
from siamsa_core.errors import ConfigError
from siamsa_core.runs.ope import release_init_box
from siamsa_core.sim.approach import ApproachConfig, Disturbances, render_approach


@pytest.fixture(scope='module')
def approach():
    config = ApproachConfig(frames=30, start_range_m=3.0, end_range_m=1.2, seed=11,
                            disturbances=Disturbances.none())
    return list(render_approach(config))


def _size_errors(tracker, frames):
    state = tracker.start(frames[0].image_bgr, release_init_box(frames[0].box_xywh))
    errors = []
    for frame in frames[1:]:
        state, _ = tracker.step(state, frame.image_bgr)
        errors.append(np.log(np.sqrt(state.size_wh.prod() / frame.box_xywh[2:].prod())))
    return np.array(errors), state


def test_predicted_size_keeps_up_with_an_approach(approach):
    from siamsa_core.network.checkpoint import default_checkpoint
    from siamsa_core import load_model

    model = load_model(default_checkpoint('the bundled default model is needed'))
    release, release_state = _size_errors(SiamSATracker(model), approach)
    rated, rated_state = _size_errors(
        SiamSATracker(model, TrackerConfig.preset('iros22', size_rate_gain=0.5)), approach)
    assert np.all(release_state.size_rate == 0)
    assert np.all(rated_state.size_rate > 0)  # the box grows: the rate found it
    # the release's box lags (too small); the predicted size lags less
    assert np.mean(release[-10:]) < -0.05
    # measured: 0.83 with the bundled model (EfficientNet), 0.71 with the previous (AlexNet)
    assert np.mean(np.abs(rated[-10:])) < 0.9 * np.mean(np.abs(release[-10:]))
    copy = rated_state.copy()
    copy.size_rate[0] = 9.0
    assert rated_state.size_rate[0] != 9.0


@pytest.mark.parametrize('changes', [{'size_rate_gain': -0.1}, {'size_rate_gain': 1.5},
                                     {'max_size_rate': -1.0}])
def test_bad_size_rate_settings(changes):
    with pytest.raises(ConfigError):
        TrackerConfig.preset('iros22', **changes)
