"""The opt-in size calibration at init (``TrackerConfig.size_calibration``)."""

import math

import numpy as np
import pytest

from siamsa_core import SiamSATracker, TrackerConfig
from siamsa_core.errors import ConfigError
from test.siamsa_core.tracking.test_box_anchor import PreviousAnchorBackend, _frame

BOX = (100.0, 80.0, 40.0, 30.0)
# A network that reads every target 1.3x too wide and 0.8x too tall, relative to the box it
# searched at (box_anchor='previous', the peak cell at the crop centre).
BIASED = (0.0, 0.0, math.log(1.3), math.log(0.8))


def _tracked_sizes(config, steps=6):
    tracker = SiamSATracker(PreviousAnchorBackend(loc=BIASED), config)
    state = tracker.start(_frame(), BOX)
    sizes = []
    for _ in range(steps):
        state, _ = tracker.step(state, _frame())
        sizes.append(state.size_wh.copy())
    return state, np.array(sizes)


def test_the_bias_measured_at_init_is_taken_out_of_every_step():
    release_state, release = _tracked_sizes(TrackerConfig.preset('iros22'))
    assert np.all(release_state.size_bias_log == 0)  # off: nothing measured
    assert release[-1, 0] > 1.3 * 40 and release[-1, 1] < 0.85 * 30  # the bias compounds
    state, calibrated = _tracked_sizes(TrackerConfig.preset(
        'iros22', size_calibration=1.0, size_calibration_fade=math.inf))
    np.testing.assert_allclose(state.size_bias_log, BIASED[2:], atol=1e-6)
    np.testing.assert_allclose(calibrated, np.tile([40.0, 30.0], (6, 1)), rtol=1e-5)
    assert state.init_scale == pytest.approx(math.sqrt(40 * 30))
    half_state, half = _tracked_sizes(TrackerConfig.preset(
        'iros22', size_calibration=0.5, size_calibration_fade=math.inf))
    np.testing.assert_allclose(half_state.size_bias_log, BIASED[2:], atol=1e-6)
    # half the bias left: the box still drifts, less than the release's
    assert 40 < half[-1, 0] < release[-1, 0] and release[-1, 1] < half[-1, 1] < 30


def test_search_box_is_one_search_without_a_state_change():
    tracker = SiamSATracker(PreviousAnchorBackend(loc=BIASED))
    state = tracker.start(_frame(), BOX)
    before = state.copy()
    box = tracker.search_box(state, _frame(), (20.0, 60.0))
    np.testing.assert_allclose(box, [0.0, 0.0, 20.0 * 1.3, 60.0 * 0.8], atol=1e-4)
    np.testing.assert_allclose(tracker.search_box(state, _frame())[2:], [40 * 1.3, 30 * 0.8],
                               rtol=1e-5)
    assert np.array_equal(state.size_wh, before.size_wh) and state.frame_index == 0


def test_the_correction_fades_with_the_distance_from_the_init_scale():
    config = TrackerConfig.preset('iros22', size_calibration=0.5, size_calibration_fade=0.7)
    tracker = SiamSATracker(PreviousAnchorBackend(loc=BIASED), config)
    state = tracker.start(_frame(), BOX)
    bias = np.asarray(BIASED[2:])
    np.testing.assert_allclose(tracker._size_correction_log(state, state.size_wh), 0.5 * bias,
                               atol=1e-6)
    for factor in (2.0, 0.5):  # twice as large or as small: exp(-ln 2 / 0.7) of it
        np.testing.assert_allclose(tracker._size_correction_log(state, factor * state.size_wh),
                                   0.5 * bias * math.exp(-math.log(2) / 0.7), atol=1e-6)
    copy = state.copy()
    copy.size_bias_log[0] = 9.0
    assert state.size_bias_log[0] != 9.0


@pytest.mark.parametrize('changes', [{'size_calibration': -0.1}, {'size_calibration': 1.5},
                                     {'size_calibration': math.nan},
                                     {'size_calibration_fade': 0.0},
                                     {'size_calibration_fade': -1.0}])
def test_bad_size_calibration_settings(changes):
    with pytest.raises(ConfigError, match='size_calibration'):
        TrackerConfig.preset('iros22', **changes)
