"""The tracker: the release's reference clip, the geometry by hand, status, state, bad inputs."""

import dataclasses

import numpy as np
import pytest
import torch

import siamsa_core
from siamsa_core import (ConfigError, InvalidInputError, NotInitializedError, SiamSATracker,
                         TrackerConfig, TrackStatus)
from test.conftest import (EXACT_PX, EXACT_SCORE, NEAR_TIE_FRAMES, NEAR_TIE_PX,
                           NEAR_TIE_SCORE, check_reference_steps, reference_file)


def _reference(variant):
    model = siamsa_core.load_model(reference_file(variant, '.pth'), variant=variant)
    clip = np.load(reference_file(variant, '_tracker.npz'))
    return model, clip


@pytest.mark.parametrize('variant', ['iros22', 'tii22'])
def test_reference_clip_tracked_from_init_box(variant):
    model, clip = _reference(variant)
    tracker = SiamSATracker(model, TrackerConfig.preset(variant))
    tracker.init(clip['frames'][0], clip['init_box'])
    carried = 0.0  # the largest offset a near-tie frame gave the state so far
    for t in range(1, len(clip['frames'])):
        before = np.r_[tracker.state.center_xy, tracker.state.size_wh]
        np.testing.assert_allclose(before, clip['state_before'][t - 1],
                                   atol=carried + EXACT_PX, rtol=0, err_msg=f'frame {t}')
        result = tracker.update(clip['frames'][t])
        near = t in NEAR_TIE_FRAMES[variant]
        error = np.abs(np.subtract(result.box_xywh, clip['bbox'][t - 1])).max()
        assert error <= (NEAR_TIE_PX if near else carried + EXACT_PX), (t, error)
        score_error = abs(result.score - clip['best_score'][t - 1])
        assert score_error <= (NEAR_TIE_SCORE if near else EXACT_SCORE), (t, score_error)
        if near:
            carried = max(carried, error)


@pytest.mark.parametrize('variant', ['iros22', 'tii22'])
def test_reference_clip_each_step_from_state_before(variant):
    model, clip = _reference(variant)
    tracker = SiamSATracker(model)
    assert tracker.config == TrackerConfig.preset(variant)
    start = tracker.start(clip['frames'][0], clip['init_box'])
    errors = []
    for t in range(1, len(clip['frames'])):
        before = clip['state_before'][t - 1]
        state = dataclasses.replace(start, center_xy=before[:2].copy(),
                                    size_wh=before[2:].copy())
        _, result = tracker.step(state, clip['frames'][t])
        errors.append((np.abs(np.subtract(result.box_xywh, clip['bbox'][t - 1])).max(),
                       abs(result.score - clip['best_score'][t - 1])))
    # Every step exact but the named near-ties of tii22 (test/conftest.py).
    check_reference_steps(variant, errors)


def test_release_track_params_are_the_presets():
    import json

    for variant in ('iros22', 'tii22'):
        params = json.loads(str(np.load(reference_file(variant, '_tracker.npz'))['track_params']))
        config = TrackerConfig.preset(variant)
        assert (params['w1'], params['w2'], params['w3']) == config.score_weights
        assert params['PENALTY_K'] == config.penalty_k
        assert params['WINDOW_INFLUENCE'] == config.window_influence
        assert params['LR'] == config.lr and params['CONTEXT_AMOUNT'] == config.context_amount
        assert (params['EXEMPLAR_SIZE'], params['INSTANCE_SIZE'], params['STRIDE']) == (
            config.exemplar_size, config.instance_size, config.stride)
    assert TrackerConfig().score_size == 21 and TrackerConfig().anchor_scale_px == 71


class ScriptedBackend:
    """A test double: fixed anchors (71 px squares on the grid), a foreground peak at one cell."""

    variant = 'iros22'
    template_size = 127
    search_size = 287

    def __init__(self, peak=(10, 10), cls3=0.0, loc=(0.0, 0.0, 0.0, 0.0)):
        self.peak, self.cls3, self.loc = peak, cls3, loc
        self.template_calls = 0

    def template(self, z_crop):
        self.template_calls += 1
        assert z_crop.shape == (1, 3, 127, 127)
        return 'features'

    def track(self, x_crop, features):
        assert x_crop.shape == (1, 3, 287, 287) and features == 'features'
        cls = np.zeros((1, 2, 21, 21), np.float32)
        cls[0, 1][self.peak] = 8.0
        loc = np.zeros((1, 4, 21, 21), np.float32) + np.asarray(
            self.loc, np.float32)[None, :, None, None]
        return {'cls1': cls, 'cls2': cls.copy(),
                'cls3': np.full((1, 1, 21, 21), self.cls3, np.float32),
                'loc': loc, 'shape': np.full((1, 4, 21, 21), 0.5, np.float32)}


def _frame(h=240, w=320):
    return np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)


def test_geometry_by_hand():
    backend = ScriptedBackend(peak=(10, 13), loc=(0.1, 0.0, 0.0, 0.0))
    tracker = SiamSATracker(backend)
    tracker.init(_frame(), (100.0, 80.0, 40.0, 30.0))
    state = tracker.state
    np.testing.assert_allclose(state.center_xy, [119.5, 94.5])
    result = tracker.update(_frame())
    # Anchor at cell (row 10, col 13): centre (8 * 13 - 80, 8 * 10 - 80) = (24, 0), 71 x 71.
    s_z = np.sqrt((40 + 35) * (30 + 35))
    scale_z = 127 / s_z
    dx, dy, pw, ph = 0.1 * 71 + 24, 0.0, 71.0, 71.0
    p1 = np.exp(8.0) / (1 + np.exp(8.0))
    score = (1.7 * p1 + 1.26 * p1 + 0.9 * 0.0) / 3
    assert result.score == pytest.approx(score, rel=1e-6)

    def padded(w, h):
        p = (w + h) / 2
        return np.sqrt((w + p) * (h + p))

    s_c = max(padded(pw, ph) / padded(40 * scale_z, 30 * scale_z),
              1 / (padded(pw, ph) / padded(40 * scale_z, 30 * scale_z) + 1e-5))
    r = (40 / (30 + 1e-5)) / (pw / (ph + 1e-5))
    r_c = max(r, 1 / (r + 1e-5))
    penalty = np.exp(-(r_c * s_c - 1) * 0.079)
    lr = penalty * score * 0.31
    cx, cy = 119.5 + dx / scale_z, 94.5 + dy / scale_z
    w = 40 * (1 - lr) + pw / scale_z * lr
    h = 30 * (1 - lr) + ph / scale_z * lr
    np.testing.assert_allclose(result.box_xywh, [cx - w / 2, cy - h / 2, w, h], rtol=1e-5)
    assert backend.template_calls == 1


def test_box_is_clipped_to_the_image():
    tracker = SiamSATracker(ScriptedBackend(peak=(20, 20), loc=(5.0, 5.0, -5.0, -5.0)))
    tracker.init(_frame(), (300.0, 220.0, 15.0, 15.0))
    for _ in range(3):
        x, y, w, h = tracker.update(_frame()).box_xywh
        cx, cy = x + w / 2, y + h / 2
        assert 0 <= cx <= 320 and 0 <= cy <= 240 and 10 <= w <= 320 and 10 <= h <= 240


def test_status_rule_and_box_independence():
    # score = (1.7 * 0.5 + 1.26 * 0.5 + 0.9 * cls3) / 3 away from the peak; the peak dominates,
    # so a very negative cls3 drives the chosen score down.
    low = ScriptedBackend(peak=(10, 10), cls3=-3.0)
    config = TrackerConfig.preset('iros22', low_confidence_score=0.5, lost_score=0.2,
                                  lost_patience=2)
    tracker = SiamSATracker(low, config)
    tracker.init(_frame(), (100.0, 80.0, 40.0, 30.0))
    statuses = [tracker.update(_frame()).status for _ in range(3)]
    assert statuses == [TrackStatus.LOW_CONFIDENCE, TrackStatus.LOST, TrackStatus.LOST]
    other = SiamSATracker(ScriptedBackend(peak=(10, 10), cls3=-3.0),
                          TrackerConfig.preset('iros22'))
    other.init(_frame(), (100.0, 80.0, 40.0, 30.0))
    for _ in range(3):
        other_result = other.update(_frame())
    assert other_result.box_xywh == tracker.state.box_xywh
    good = SiamSATracker(ScriptedBackend(cls3=3.0))
    good.init(_frame(), (100.0, 80.0, 40.0, 30.0))
    assert good.update(_frame()).status is TrackStatus.TRACKING


def test_clamped_lr_is_optional():
    kwargs = dict(peak=(10, 10), cls3=20.0, loc=(0.0, 0.0, 1.0, 1.0))
    released = SiamSATracker(ScriptedBackend(**kwargs))
    clamped = SiamSATracker(ScriptedBackend(**kwargs),
                            TrackerConfig.preset('iros22', clamp_lr=True))
    for tracker in (released, clamped):
        tracker.init(_frame(), (100.0, 80.0, 40.0, 30.0))
    r1, r2 = released.update(_frame()), clamped.update(_frame())
    # score * penalty * 0.31 > 1 here: released overshoots the predicted size, clamped takes it.
    assert r1.box_xywh[2] > r2.box_xywh[2]
    assert r1.box_xywh[0] + r1.box_xywh[2] / 2 == pytest.approx(r2.box_xywh[0] +
                                                                r2.box_xywh[2] / 2)


def test_state_is_explicit_and_copyable():
    tracker = SiamSATracker(ScriptedBackend(peak=(12, 9)))
    state0 = tracker.start(_frame(), (100.0, 80.0, 40.0, 30.0))
    snapshot = state0.copy()
    state1, result1 = tracker.step(state0, _frame())
    np.testing.assert_array_equal(state0.center_xy, snapshot.center_xy)
    _, again = tracker.step(snapshot, _frame())
    assert again == result1 and state1.frame_index == 1


BAD_IMAGES = [np.zeros((0, 10, 3), np.uint8), np.zeros((10, 10, 3), np.float32),
              np.zeros((10, 10), np.uint8), np.zeros((10, 10, 4), np.uint8), [[1, 2, 3]], None]
BAD_BOXES = [(np.nan, 1, 10, 10), (1, 1, 0, 10), (1, 1, 10, -3), (400, 10, 10, 10),
             (-50, -50, 10, 10), (1, 2, 3), 'box', (1, 1, np.inf, 5)]


@pytest.mark.parametrize('image', BAD_IMAGES)
def test_bad_images_are_rejected(image):
    tracker = SiamSATracker(ScriptedBackend())
    with pytest.raises(InvalidInputError):
        tracker.init(image, (1, 1, 5, 5))
    tracker.init(_frame(), (10, 10, 20, 20))
    with pytest.raises(InvalidInputError):
        tracker.update(image)


@pytest.mark.parametrize('box', BAD_BOXES)
def test_bad_boxes_are_rejected(box):
    with pytest.raises(InvalidInputError):
        SiamSATracker(ScriptedBackend()).init(_frame(), box)


def test_update_before_init():
    with pytest.raises(NotInitializedError):
        SiamSATracker(ScriptedBackend()).update(_frame())


def test_box_partly_outside_and_target_larger_than_image_track():
    tracker = SiamSATracker(ScriptedBackend())
    tracker.init(_frame(60, 80), (-10.0, -10.0, 200.0, 150.0))
    result = tracker.update(_frame(60, 80))
    assert all(np.isfinite(result.box_xywh))


@pytest.mark.parametrize('box', [(0, 0, 100000, 100000), (0, 0, 4294967295, 4294967295),
                                 (-1e300, -1e300, 2e300, 2e300), (0, 0, 3000, 3000),
                                 (0, 0, 1281, 10), (0, 0, 10, 961)])
def test_boxes_far_larger_than_the_image_are_rejected_before_any_crop(box):
    backend = ScriptedBackend()
    with pytest.raises(InvalidInputError, match='larger than 4 times the 320x240 image'):
        SiamSATracker(backend).init(_frame(), box)
    assert backend.template_calls == 0


def test_an_init_box_of_any_accepted_size_costs_about_one_normal_step():
    import time

    from siamsa_core.network.random_model import build_random_model

    model = build_random_model(siamsa_core.ModelConfig.preset('iros22', 0.125), seed=3)
    tracker = SiamSATracker(model)
    image = np.random.default_rng(4).integers(0, 256, (600, 800, 3), dtype=np.uint8)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # two threads beside a busy process inflate every step
    try:
        state = tracker.start(image, (350, 250, 100, 80))
        normal = []
        for _ in range(7):
            start = time.perf_counter()
            state, _ = tracker.step(state, image)
            normal.append(time.perf_counter() - start)
        for box in [(0, 0, 3200, 2400), (-1500, -1100, 3199, 2399), (500, 350, 700, 500)]:
            costs = []
            for _ in range(3):
                start = time.perf_counter()
                big = tracker.start(image, box)
                tracker.step(big, image)
                costs.append(time.perf_counter() - start)
            # init (template) + first step against two normal steps
            assert min(costs) <= 2 * 2 * float(np.median(normal)), (box, costs, normal)
    finally:
        torch.set_num_threads(threads)


class NonFiniteBackend(ScriptedBackend):
    """Scripted outputs with NaN or inf everywhere in one output."""

    def __init__(self, name, value):
        super().__init__()
        self.name, self.value = name, value

    def track(self, x_crop, features):
        outputs = super().track(x_crop, features)
        outputs[self.name] = np.full_like(outputs[self.name], self.value)
        return outputs


@pytest.mark.parametrize('name,value', [('cls1', np.nan), ('cls3', np.nan), ('cls3', np.inf),
                                        ('loc', np.nan), ('shape', np.nan), ('loc', np.inf)])
def test_non_finite_network_outputs_are_lost_never_tracking(name, value):
    tracker = SiamSATracker(NonFiniteBackend(name, value))
    tracker.init(_frame(), (100.0, 80.0, 40.0, 30.0))
    before = tracker.state.box_xywh
    for index in range(1, 3):
        result = tracker.update(_frame())
        assert result.status == TrackStatus.LOST
        # a NaN score is reported as NaN; with only the box non-finite, the finite score
        assert np.isnan(result.score) == name.startswith('cls')
        assert result.box_xywh == before and result.frame_index == index
    assert np.all(np.isfinite(tracker.state.center_xy))


def test_aspect_rate_zero_keeps_the_aspect_and_follows_the_scale():
    box = (100.0, 80.0, 40.0, 30.0)
    # Cell (10, 10) with anchors of the shape output; a wider and a flatter box than that.
    release = SiamSATracker(ScriptedBackend(loc=(0.0, 0.0, 0.4, -0.2)))
    release.init(_frame(), box)
    w1, h1 = release.update(_frame()).box_xywh[2:]
    kept = SiamSATracker(ScriptedBackend(loc=(0.0, 0.0, 0.4, -0.2)),
                         TrackerConfig.preset('iros22', aspect_rate=0.0))
    kept.init(_frame(), box)
    w0, h0 = kept.update(_frame()).box_xywh[2:]
    assert w1 / h1 != pytest.approx(40 / 30, rel=1e-3)  # the release reshapes the box
    assert w0 / h0 == pytest.approx(40 / 30, rel=1e-9)  # aspect_rate 0 keeps it
    assert w0 * h0 == pytest.approx(w1 * h1, rel=1e-9)  # with the release's scale
    half = SiamSATracker(ScriptedBackend(loc=(0.0, 0.0, 0.4, -0.2)),
                         TrackerConfig.preset('iros22', aspect_rate=0.5))
    half.init(_frame(), box)
    wh, hh = half.update(_frame()).box_xywh[2:]
    assert np.log(wh / hh) == pytest.approx((np.log(40 / 30) + np.log(w1 / h1)) / 2)
    with pytest.raises(ConfigError, match='aspect_rate'):
        TrackerConfig(aspect_rate=1.5)


class Uint8Backend(ScriptedBackend):
    """Takes the crops as ``(1, S, S, 3)`` uint8, as the OpenVINO backend does."""

    crop_format = 'nhwc_uint8'

    def template(self, z_crop):
        assert z_crop.shape == (1, 127, 127, 3) and z_crop.dtype == np.uint8
        return super().template(z_crop.transpose(0, 3, 1, 2).astype(np.float32))

    def track(self, x_crop, features):
        assert x_crop.shape == (1, 287, 287, 3) and x_crop.dtype == np.uint8
        return super().track(x_crop.transpose(0, 3, 1, 2).astype(np.float32), features)


def test_the_backends_crop_format_is_what_the_tracker_passes():
    box = (100.0, 80.0, 40.0, 30.0)
    results = []
    for backend in (ScriptedBackend(peak=(9, 12), loc=(0.1, 0.0, 0.2, 0.0)),
                    Uint8Backend(peak=(9, 12), loc=(0.1, 0.0, 0.2, 0.0))):
        tracker = SiamSATracker(backend)
        tracker.init(_frame(), box)
        results.append(tracker.update(_frame()).box_xywh)
    np.testing.assert_array_equal(results[0], results[1])
    bad = ScriptedBackend()
    bad.crop_format = 'nchw_uint16'
    with pytest.raises(ConfigError, match='crop_format'):
        SiamSATracker(bad)
