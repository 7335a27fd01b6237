"""The opt-in approach-aware size update (``TrackerConfig.size_rate_gain``)."""

import numpy as np
import pytest

from siamsa_core import SiamSATracker, TrackerConfig
from siamsa_core.errors import ConfigError
from test.siamsa_core.tracking.conftest import size_log_errors


def test_predicted_size_keeps_up_with_an_approach(calm_approach, bundled_model):
    model = bundled_model
    # The release's settings, not the bundled file's recorded ones (its size calibration).
    release, release_state = size_log_errors(
        SiamSATracker(model, TrackerConfig.preset('iros22')), calm_approach)
    rated, rated_state = size_log_errors(
        SiamSATracker(model, TrackerConfig.preset('iros22', size_rate_gain=0.5)),
        calm_approach)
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
