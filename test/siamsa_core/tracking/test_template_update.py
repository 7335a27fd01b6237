"""The opt-in online template adaptation (``TrackerConfig.template_update_rate``)."""

import collections

import numpy as np
import pytest

from siamsa_core import SiamSATracker, TrackerConfig
from siamsa_core.errors import ConfigError
from siamsa_core.runs.ope import release_init_box
from siamsa_core.tracking.tracker import blend_features
from test.siamsa_core.tracking.test_box_anchor import PreviousAnchorBackend

BOX = (100.0, 80.0, 40.0, 30.0)


class _CropFeatures(PreviousAnchorBackend):
    """Template features that are the crop itself (two parts), so a blend can be checked."""

    def __init__(self, peak_logit=8.0):
        super().__init__()
        self.peak_logit, self.templates = peak_logit, 0

    def template(self, z_crop):
        self.templates += 1
        crop = np.asarray(z_crop, np.float32)
        return (crop, crop.mean(axis=(2, 3)))

    def track(self, x_crop, features):
        out = super().track(x_crop, features)
        out['cls1'][0, 1][self.peak] = out['cls2'][0, 1][self.peak] = self.peak_logit
        return out


def _frames(n):
    rng = np.random.default_rng(3)
    return [rng.integers(0, 256, (240, 320, 3), dtype=np.uint8) for _ in range(n + 1)]


def _run(config, backend, frames):
    tracker = SiamSATracker(backend, config)
    state = tracker.start(frames[0], BOX)
    states = [state]
    for frame in frames[1:]:
        state, result = tracker.step(state, frame)
        states.append(state)
    return tracker, states, result


def test_off_by_default_the_init_template_is_never_touched():
    backend, frames = _CropFeatures(), _frames(6)
    _, states, _ = _run(TrackerConfig.preset('iros22'), backend, frames)
    assert backend.templates == 1
    assert all(s.features is states[0].init_features for s in states)
    assert states[-1].template_updates == 0


def test_every_nth_confident_frame_blends_the_new_look_with_the_init_template():
    backend, frames = _CropFeatures(), _frames(6)
    config = TrackerConfig.preset('iros22', template_update_rate=0.25,
                                  template_update_every=2, template_update_score=0.5)
    tracker, states, result = _run(config, backend, frames)
    assert result.score >= 0.5 and result.status.value == 'tracking'
    assert backend.templates == 1 + 3 and states[-1].template_updates == 3   # frames 2, 4, 6
    assert states[1].features is states[0].features                          # frame 1: none
    # frame 6's template: the init's at 0.75 and frame 6's own look at its box at 0.25
    last = states[-1]
    latest = tracker._template_features(frames[6], last.center_xy, last.size_wh,
                                        last.pad_color_bgr)
    for got, init, new in zip(last.features, last.init_features, latest):
        np.testing.assert_allclose(got, 0.75 * init + 0.25 * new, rtol=1e-6, atol=1e-4)
    assert last.init_features is states[0].init_features


def test_unconfident_frames_leave_the_template():
    backend = _CropFeatures(peak_logit=0.5)    # foreground probability ~0.6 at the peak
    config = TrackerConfig.preset('iros22', template_update_rate=0.5,
                                  template_update_every=1, template_update_score=0.9)
    _, states, result = _run(config, backend, _frames(4))
    assert result.score < 0.9
    assert backend.templates == 1 and states[-1].features is states[0].init_features


def test_blend_keeps_the_structure():
    point = collections.namedtuple('point', 'a b')
    first = point(np.zeros(2), np.ones(3))
    second = point(np.ones(2), np.full(3, 3.0))
    mixed = blend_features(first, second, 0.25)
    assert isinstance(mixed, point)
    np.testing.assert_allclose(mixed.a, 0.25)
    np.testing.assert_allclose(mixed.b, 1.5)
    assert blend_features({'k': np.zeros(1)}, {'k': np.ones(1)}, 0.5)['k'][0] == 0.5
    assert isinstance(blend_features([np.zeros(1)], [np.ones(1)], 0.5), list)
    with pytest.raises(ValueError):
        blend_features((np.zeros(1),), (np.zeros(1), np.zeros(1)), 0.5)


@pytest.mark.parametrize('field, value', [('template_update_rate', 1.5),
                                          ('template_update_rate', -0.1),
                                          ('template_update_every', 0),
                                          ('template_update_score', float('nan'))])
def test_bad_settings_are_refused(field, value):
    with pytest.raises(ConfigError, match=field):
        TrackerConfig.preset('iros22', **{field: value})


def test_the_bundled_model_adapts_on_an_approach_and_stays_on_the_target(calm_approach,
                                                                         bundled_model):
    frames = calm_approach
    config = TrackerConfig.preset('iros22', template_update_rate=0.3,
                                  template_update_every=3, template_update_score=0.0)
    tracker = SiamSATracker(bundled_model, config)
    state = tracker.start(frames[0].image_bgr, release_init_box(frames[0].box_xywh))
    for frame in frames[1:]:
        state, _ = tracker.step(state, frame.image_bgr)
        x, y, w, h = state.box_xywh
        tx, ty, tw, th = frame.box_xywh
        inter = (max(0.0, min(x + w, tx + tw) - max(x, tx))
                 * max(0.0, min(y + h, ty + th) - max(y, ty)))
        assert inter / (w * h + tw * th - inter) > 0.5
    assert state.template_updates == (len(frames) - 1) // 3
