"""The training-free correlation tracker (SiamFC-3s over frozen features) on synthetic frames,
with a cheap feature double; the real ImageNet features are in test_frozen.py."""

import cv2
import numpy as np
import pytest

from siamsa_core.errors import ConfigError, InvalidInputError, NotInitializedError
from siamsa_core.tracking.correlation import (CorrelationConfig, CorrelationTracker,
                                              filter_response, filter_terms, gaussian_label,
                                              xcorr)

RNG = np.random.default_rng(3)
# A blocky random texture: the object; the background is flat grey with weak noise.
TEXTURE = cv2.resize(RNG.integers(0, 256, (8, 8, 3), dtype=np.uint8), (64, 64),
                     interpolation=cv2.INTER_NEAREST)


def block_features(crops):
    """A feature double at stride 8: each channel's 8 x 8 block means plus the grey level's
    horizontal and vertical differences, ``(N, 5, ceil(S / 8), ceil(S / 8))``."""
    out = []
    for crop in crops:
        side = -(-crop.shape[-1] // 8)
        image = crop.transpose(1, 2, 0)
        small = cv2.resize(image, (side, side), interpolation=cv2.INTER_AREA)
        grey = small.mean(axis=2)
        dx = np.diff(grey, axis=1, append=grey[:, -1:])
        dy = np.diff(grey, axis=0, append=grey[-1:])
        out.append(np.concatenate([small.transpose(2, 0, 1), dx[None], dy[None]]) / 255.0)
    return np.stack(out).astype(np.float32)


def frame(x, y, side=64):
    image = np.full((480, 640, 3), 110, np.uint8)
    image += RNG.integers(0, 6, image.shape, dtype=np.uint8)
    patch = cv2.resize(TEXTURE, (side, side), interpolation=cv2.INTER_NEAREST)
    image[y:y + side, x:x + side] = patch
    return image


def test_it_follows_a_moving_target():
    tracker = CorrelationTracker(block_features)
    tracker.init(frame(200, 150), (200, 150, 64, 64))
    for k in range(1, 9):
        result = tracker.update(frame(200 + 7 * k, 150 - 4 * k))
        x, y, w, h = result.box_xywh
        assert abs(x - (200 + 7 * k)) <= 4 and abs(y - (150 - 4 * k)) <= 4, (k, result)
        assert result.status.value == 'tracking' and result.frame_index == k
        assert -1.0 <= result.score <= 1.0 + 1e-6


def test_a_still_target_keeps_its_box():
    tracker = CorrelationTracker(block_features)
    state = tracker.start(frame(200, 150), (200, 150, 64, 64))
    still, _ = tracker.step(state, frame(200, 150))
    assert np.allclose(still.center_xy, state.center_xy, atol=1.0)
    assert np.allclose(still.size_wh, state.size_wh)


def test_the_size_follows_a_growing_and_a_shrinking_target():
    # the block double cannot tell 4 % scale steps apart: the real frozen features
    from siamsa_core.network.frozen import imagenet_features

    tracker = CorrelationTracker(imagenet_features(threads=1))
    start = tracker.start(frame(200, 150), (200, 150, 64, 64))
    sizes = {}
    for name, sides in (('grown', (68, 72, 77, 82, 88, 94)),
                        ('shrunk', (60, 56, 52, 48, 45, 42))):
        state = start
        for side in sides:
            state, _ = tracker.step(state, frame(200 + (64 - side) // 2,
                                                 150 + (64 - side) // 2, side))
        sizes[name] = state.size_wh[0] / 64
    # at most 1 + scale_lr (k - 1) per frame for k = scale_step ** +-1
    cfg = tracker.config
    fastest = [(1 + cfg.scale_lr * (k - 1)) ** 6 for k in cfg.scales[[2, 0]]]
    assert 1.05 < sizes['grown'] <= fastest[0] + 1e-9, sizes
    assert fastest[1] - 1e-9 <= sizes['shrunk'] < 0.95, sizes
    assert np.array_equal(start.size_wh, [64, 64])  # steps return new states


@pytest.mark.parametrize('scale_search', ['template', 'features'])
def test_one_feature_pass_a_frame_follows_size_and_position(scale_search):
    from siamsa_core.network.frozen import imagenet_features

    features = imagenet_features(threads=1)
    calls = []

    def counted(crops):
        calls.append(crops.shape)
        return features(crops)

    config = CorrelationConfig(scale_search=scale_search, scale_step=1.1, discriminative=True,
                               dcf_blend=0.5)
    tracker = CorrelationTracker(counted, config)
    start = tracker.start(frame(200, 150), (200, 150, 64, 64))
    # one template per scale, or one template and the search map zoomed per scale
    assert start.template.shape[0] == (3 if scale_search == 'template' else 1)
    calls.clear()
    sizes = {}
    for name, sides in (('grown', (70, 77, 85, 94, 100)), ('shrunk', (58, 53, 48, 44, 41))):
        state = start
        for k, side in enumerate(sides, 1):
            x, y = 200 + 3 * k + (64 - side) // 2, 150 - 2 * k + (64 - side) // 2
            state, result = tracker.step(state, frame(x, y, side))
            bx, by, bw, bh = result.box_xywh
            centre = (bx + bw / 2, by + bh / 2)
            assert abs(centre[0] - (x + side / 2)) <= 8 and abs(centre[1] - (y + side / 2)) <= 8
        sizes[name] = state.size_wh[0] / 64
    assert sizes['grown'] > 1.1 and sizes['shrunk'] < 0.9, sizes
    assert calls == [(1, 3, 255, 255)] * 10  # one search crop a frame, no template pass


def test_the_zoom_matrix_resamples_about_the_centre():
    from siamsa_core.tracking.correlation import zoom_matrix

    assert np.allclose(zoom_matrix(9, 1.0), np.eye(9))
    ramp = np.arange(9, dtype=np.float32)
    zoomed = zoom_matrix(9, 1.5) @ ramp  # samples at 4 + (i - 4) 1.5, zero beyond the ends
    assert np.allclose(zoomed[2:7], 4 + (np.arange(2, 7) - 4) * 1.5)
    assert zoomed[0] == 0 and zoomed[8] == 0  # -2 and 10 lie beyond the map
    square = RNG.random((3, 9, 9)).astype(np.float32)
    rows = zoom_matrix(9, 1.1)
    assert np.allclose(np.einsum('ij,cjk,lk->cil', rows, square, rows)[:, 4, 4],
                       square[:, 4, 4])  # the centre stays


def test_templates_at_several_scales_correlate_with_one_search_map():
    search = RNG.random((1, 4, 12, 12)).astype(np.float32)
    templates = np.stack([search[0, :, 3:8, 5:10], search[0, :, 1:6, 2:7]])
    cosine = xcorr(templates, search)
    assert cosine.shape == (2, 8, 8)
    assert cosine[0, 3, 5] == pytest.approx(1.0, abs=1e-5)
    assert cosine[1, 1, 2] == pytest.approx(1.0, abs=1e-5)
    assert np.allclose(cosine[1], xcorr(templates[1:], search)[0])
    with pytest.raises(ConfigError):
        xcorr(templates, np.concatenate([search, search]))  # T templates need one map
    with pytest.raises(ConfigError):
        CorrelationConfig(scale_search='image')
    with pytest.raises(ConfigError, match='no scales'):
        CorrelationConfig(scale_search='template', discriminative=True)


def test_the_size_stays_within_its_bounds():
    config = CorrelationConfig(min_scale=0.9, max_scale=1.05)
    tracker = CorrelationTracker(block_features, config)
    state = tracker.start(frame(200, 150), (200, 150, 64, 64))
    for side in (72, 82, 94, 108):
        state, _ = tracker.step(state, frame(180, 130, side))
    assert state.size_wh[0] <= 1.05 * 64 + 1e-9


def test_normalised_xcorr_is_one_where_the_window_is_the_template():
    search = RNG.random((2, 4, 12, 12)).astype(np.float32)
    template = search[1:2, :, 3:8, 5:10].copy()
    cosine = xcorr(template, search)
    assert cosine.shape == (2, 8, 8)
    assert cosine[1, 3, 5] == pytest.approx(1.0, abs=1e-5)
    assert cosine.max() <= 1.0 + 1e-5
    plain = xcorr(template, search, normalised=False)
    assert plain[0, 2, 1] == pytest.approx(float((search[0, :, 2:7, 1:6] * template[0]).sum()),
                                           rel=1e-5)


def test_bad_settings_and_inputs_are_refused():
    with pytest.raises(ConfigError):
        CorrelationConfig(scale_lr=0.0)
    with pytest.raises(ConfigError):
        CorrelationConfig(exemplar_size=300)
    with pytest.raises(ConfigError):
        CorrelationConfig(scale_count=4)
    assert np.allclose(CorrelationConfig(scale_count=5, scale_step=1.1).scales,
                       1.1 ** np.arange(-2, 3))
    tracker = CorrelationTracker(block_features)
    with pytest.raises(NotInitializedError):
        tracker.update(frame(0, 0))
    with pytest.raises(InvalidInputError):
        tracker.init(frame(0, 0), (10, 10, 0, 5))
    with pytest.raises(InvalidInputError):
        tracker.init(np.zeros((10, 10), np.uint8), (1, 1, 3, 3))
    with pytest.raises(ConfigError, match='does not centre'):
        CorrelationTracker(block_features, CorrelationConfig(template_cells=7)).init(
            frame(200, 150), (200, 150, 64, 64))
    with pytest.raises(ConfigError, match='feature function'):
        CorrelationTracker(lambda crops: np.zeros((1, 8, 8), np.float32)).init(
            frame(200, 150), (200, 150, 64, 64))
    with pytest.raises(ConfigError):
        xcorr(np.zeros((1, 3, 5, 5), np.float32), np.zeros((1, 4, 9, 9), np.float32))


def test_template_update_blends_the_first_template_with_the_latest():
    config = CorrelationConfig(template_update_rate=0.25, template_update_score=-1.0,
                               template_update_every=2)
    tracker = CorrelationTracker(block_features, config)
    state = tracker.start(frame(200, 150), (200, 150, 64, 64))
    first = state.template.copy()
    updates, images = [], [frame(200 + 3 * index, 150) for index in range(1, 5)]
    for image in images:
        state, _ = tracker.step(state, image)
        updates.append(state.template_updates)
    assert updates == [0, 1, 1, 2]  # frames 2 and 4
    np.testing.assert_array_equal(state.init_template, first)  # the first is always kept
    latest = tracker._template(images[-1], state.center_xy, state.size_wh,
                               state.pad_color_bgr)
    np.testing.assert_allclose(state.template, 0.75 * first + 0.25 * latest, atol=1e-6)
    # off by default; a frame below the score does not update
    plain = CorrelationTracker(block_features)
    still = plain.start(frame(200, 150), (200, 150, 64, 64))
    still, _ = plain.step(still, frame(203, 150))
    assert still.template_updates == 0 and still.template is still.init_template
    strict = CorrelationTracker(block_features, CorrelationConfig(
        template_update_rate=0.25, template_update_score=1.5, template_update_every=1))
    kept = strict.start(frame(200, 150), (200, 150, 64, 64))
    kept, _ = strict.step(kept, frame(203, 150))
    assert kept.template_updates == 0
    with pytest.raises(ConfigError):
        CorrelationConfig(template_update_rate=1.5)
    with pytest.raises(ConfigError):
        CorrelationConfig(template_update_every=0)


def test_the_gaussian_label_peaks_at_its_centre_and_wraps_around():
    label = gaussian_label((8, 10), (3.0, 9.0), 1.0)
    assert np.unravel_index(int(np.argmax(label)), label.shape) == (3, 9) and label[3, 9] == 1
    assert label[3, 0] == pytest.approx(np.exp(-0.5))  # one cell to the right, circularly
    half = gaussian_label((8, 8), (3.5, 3.5), 1.0)
    assert half[3, 3] == pytest.approx(half[4, 4]) == pytest.approx(np.exp(-0.25))


def test_the_filter_answers_its_own_map_with_its_label_and_a_shifted_map_shifted():
    maps = RNG.normal(size=(6, 16, 16))
    window = np.ones((16, 16))
    label = gaussian_label((16, 16), (7.5, 7.5), 2.0)
    num, den = filter_terms(maps, label, window)
    np.testing.assert_allclose(filter_response(num, den, maps, window, 1e-9), label, atol=1e-4)
    moved = filter_response(num, den, np.roll(maps, (3, -2), axis=(1, 2)), window, 1e-9)
    np.testing.assert_allclose(moved, np.roll(label, (3, -2), axis=(0, 1)), atol=1e-4)
    # sampled half a cell on: the label centred half a cell back (a wide label: nearly
    # band-limited, so the Fourier resampling is exact to 1e-3)
    half = filter_response(num, den, maps, window, 1e-9, shift=0.5)
    np.testing.assert_allclose(half, gaussian_label((16, 16), (7.0, 7.0), 2.0), atol=1e-3)


def test_the_discriminative_filter_follows_a_moving_target_and_learns_online():
    config = CorrelationConfig(discriminative=True, dcf_rate=0.5)
    tracker = CorrelationTracker(block_features, config)
    state = tracker.start(frame(200, 150), (200, 150, 64, 64))
    first = state.filter_num.copy()
    assert first.shape[0] == 5 and state.filter_den.shape == first.shape[1:]
    for k in range(1, 7):
        state, result = tracker.step(state, frame(200 + 6 * k, 150 + 3 * k))
        x, y, w, h = result.box_xywh
        assert abs(x - (200 + 6 * k)) <= 4 and abs(y - (150 + 3 * k)) <= 4, (k, result)
        assert 0 < result.score <= 1.5
    assert not np.allclose(state.filter_num, first)  # moved towards the later frames
    assert CorrelationTracker(block_features).start(
        frame(200, 150), (200, 150, 64, 64)).filter_num is None  # off by default
    for bad in ({'dcf_lambda': 0.0}, {'dcf_sigma': -1.0}, {'dcf_rate': 0.0},
                {'dcf_rate': 1.5}, {'dcf_lambda': float('nan')}, {'dcf_blend': 1.5}):
        with pytest.raises(ConfigError):
            CorrelationConfig(**bad)


def test_the_blend_of_filter_and_correlation_follows_and_keeps_the_template_memory():
    config = CorrelationConfig(discriminative=True, dcf_blend=0.5, template_update_rate=0.25,
                               template_update_score=0.5, template_update_every=1)
    tracker = CorrelationTracker(block_features, config)
    state = tracker.start(frame(200, 150), (200, 150, 64, 64))
    for k in range(1, 6):
        state, result = tracker.step(state, frame(200 - 5 * k, 150 + 4 * k))
        x, y, w, h = result.box_xywh
        assert abs(x - (200 - 5 * k)) <= 4 and abs(y - (150 + 4 * k)) <= 4, (k, result)
    # the memory's test is the correlation's cosine (near 1 here), not the blended peak
    assert state.template_updates == 5
    still = tracker.start(frame(200, 150), (200, 150, 64, 64))
    moved, _ = tracker.step(still, frame(200, 150))
    assert np.allclose(moved.center_xy, still.center_xy, atol=1.0)
