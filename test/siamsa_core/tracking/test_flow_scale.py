"""Scale from the target's own image motion (``flow_scale``, ``TrackerConfig.size_source``)."""

import dataclasses
import importlib.util
import os

import cv2
import numpy as np
import pytest

from siamsa_core import SiamSATracker, TrackerConfig
from siamsa_core.errors import ConfigError
from siamsa_core.tracking.flow_scale import (MOTION_MODELS, FlowScaleConfig, measure_scale,
                                             to_gray, window_centroid_offsets)
from test.siamsa_core.tracking.conftest import size_log_errors

DRIFT_SCRIPT = os.path.join(os.path.dirname(__file__), '..', '..', '..', 'scripts',
                            'flow_scale_drift.py')


def _textured(size=(480, 640), seed=0):
    """A smooth random texture with corners at every scale, uint8 ``(H, W)``."""
    rng = np.random.default_rng(seed)
    image = np.zeros(size, np.float32)
    for cell in (4, 9, 23):
        small = rng.uniform(0, 255, (size[0] // cell + 2, size[1] // cell + 2)).astype(np.float32)
        big = cv2.resize(small, (size[1] + 2 * cell, size[0] + 2 * cell),
                         interpolation=cv2.INTER_NEAREST)
        image += big[cell:cell + size[0], cell:cell + size[1]]
    return cv2.GaussianBlur(image / 3, (0, 0), 1.0).astype(np.uint8)


def _zoomed(image, scale, center_xy, shift_xy):
    """``image`` scaled by ``scale`` about ``center_xy`` and moved by ``shift_xy``, px."""
    cx, cy = center_xy
    matrix = np.float32([[scale, 0, (1 - scale) * cx + shift_xy[0]],
                         [0, scale, (1 - scale) * cy + shift_xy[1]]])
    return cv2.warpAffine(image, matrix, image.shape[::-1], flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REFLECT)


@pytest.mark.parametrize('scale,box', [(1.05, (280, 200, 60, 40)), (0.96, (250, 150, 140, 110)),
                                       (1.0, (300, 220, 48, 40)), (1.08, (100, 60, 400, 300))])
@pytest.mark.parametrize('motion_model', MOTION_MODELS)
def test_scale_of_a_known_zoom(scale, box, motion_model):
    prev = _textured()
    x, y, w, h = box
    center = (x + w / 2, y + h / 2)
    shift = (7.0, -4.0)
    cur = _zoomed(prev, scale, center, shift)
    measured = measure_scale(prev, cur, box, shift, FlowScaleConfig(motion_model=motion_model))
    assert measured is not None and measured.inliers >= 8
    assert abs(np.log(measured.scale / scale)) < 0.003


def test_linear_part_of_a_stretch():
    """The fitted map's linear part is returned: 5 % wider, 2 % lower."""
    prev = _textured()
    box = (250, 150, 140, 110)
    cx, cy = 320, 205
    matrix = np.float32([[1.05, 0, -0.05 * cx], [0, 0.98, 0.02 * cy]])
    cur = cv2.warpAffine(prev, matrix, prev.shape[::-1], flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REFLECT)
    measured = measure_scale(prev, cur, box)
    assert measured is not None
    np.testing.assert_allclose(measured.linear, [[1.05, 0], [0, 0.98]], atol=0.004)
    assert abs(measured.scale - np.sqrt(1.05 * 0.98)) < 0.003


def test_window_centroid_of_a_corner():
    """A window whose only edges are a corner 4 px right of and 3 px below the point
    measures the motion there."""
    image = np.zeros((60, 60), np.uint8)
    image[33:, 34:] = 200
    offsets = window_centroid_offsets(image, np.float32([[30, 30], [5, 5]]), 15)
    np.testing.assert_allclose(offsets[0], [4.0, 3.0], atol=0.6)
    np.testing.assert_array_equal(offsets[1], [0, 0])  # window leaves the image


def _framed_picture(box, seed):
    """A dark picture with a few small bright marks in a wide white frame (``box``) on a
    grey wall, uint8 ``(480, 640)``: most strong corners are the frame's inner corners."""
    rng = np.random.default_rng(seed)
    image = cv2.GaussianBlur(rng.uniform(60, 120, (480, 640)).astype(np.float32), (0, 0), 2.0)
    x, y, w, h = box
    frame = int(0.13 * w)
    image[y:y + h, x:x + w] = 245
    image[y + frame:y + h - frame, x + frame:x + w - frame] = 30
    for _ in range(25):
        px = rng.integers(x + frame + 4, x + w - frame - 4)
        py = rng.integers(y + frame + 4, y + h - frame - 4)
        image[py:py + 3, px:px + 3] = 200
    return cv2.GaussianBlur(image, (0, 0), 1.0).astype(np.uint8)


@pytest.mark.parametrize('box', [(240, 180, 160, 110), (280, 200, 80, 56)])
def test_window_centroid_takes_out_the_frame_bias(box):
    """Windows at a frame's inner corners follow the frame's edges, which move more than the
    corner under a zoom: without the window centroid a 4 % zoom reads 0.07 to 0.24 % too much
    (measured, four pictures per box; about +10 % over an 80-frame approach), with it the
    error is less than half of that."""
    errors = {}
    for centroid in (False, True):
        config = FlowScaleConfig(window_centroid=centroid)
        errors[centroid] = []
        for seed in range(4):
            prev = _framed_picture(box, seed)
            cur = _zoomed(prev, 1.04, (box[0] + box[2] / 2, box[1] + box[3] / 2), (0.0, 0.0))
            measured = measure_scale(prev, cur, box, config=config)
            assert measured is not None
            errors[centroid].append(np.log(measured.scale / 1.04))
    assert min(errors[False]) > 0.0005
    assert np.mean(np.abs(errors[True])) < 0.5 * np.mean(errors[False])


@pytest.mark.parametrize('gain', [0.95, 1.05])
def test_a_change_of_brightness_is_no_growth(gain):
    """The same image 5 % darker / brighter, no motion: without the exposure compensation the
    flow reads +0.55 % / -0.44 % of scale (measured), with it within 0.03 %."""
    prev = _textured()
    cur = np.clip(prev.astype(np.float32) * gain, 0, 255).astype(np.uint8)
    box = (280, 200, 60, 40)
    plain = measure_scale(prev, cur, box, config=FlowScaleConfig(exposure_compensation=False))
    compensated = measure_scale(prev, cur, box)
    assert plain is not None and compensated is not None
    assert abs(np.log(plain.scale)) > 0.003
    assert abs(np.log(compensated.scale)) < 0.0005


def test_large_motion_needs_the_seed_shift():
    prev = _textured()
    box = (280, 200, 60, 40)
    cur = _zoomed(prev, 1.03, (310, 220), (45.0, 30.0))
    seeded = measure_scale(prev, cur, box, (45.0, 30.0))
    assert seeded is not None and abs(np.log(seeded.scale / 1.03)) < 0.003


@pytest.mark.parametrize('box', [(280, 200, 60, 40), (-50, -50, 20, 20), (630, 470, 40, 40),
                                 (10, 10, 0, 5), (float('nan'), 0, 10, 10)])
def test_no_measurement_without_texture_or_box(box):
    flat = np.full((480, 640), 128, np.uint8)
    assert measure_scale(flat, flat, box) is None


def test_implausible_scale_is_no_measurement():
    prev = _textured()
    box = (280, 200, 60, 40)
    cur = _zoomed(prev, 1.6, (310, 220), (0.0, 0.0))
    measured = measure_scale(prev, cur, box, config=FlowScaleConfig(max_log_scale=0.3))
    assert measured is None or abs(np.log(measured.scale)) <= 0.3


def test_frames_must_match():
    with pytest.raises(ValueError):
        measure_scale(np.zeros((10, 10), np.uint8), np.zeros((10, 12), np.uint8), (1, 1, 5, 5))


def test_to_gray_accepts_float_images():
    image = np.full((4, 5, 3), 300.0)
    gray = to_gray(image)
    assert gray.dtype == np.uint8 and gray.shape == (4, 5) and gray.max() == 255


@pytest.mark.parametrize('changes', [{'max_points': 2}, {'inner_margin': 0.5},
                                     {'fb_error_px': 0.0}, {'pyramid_levels': -1},
                                     {'work_size_px': float('inf')},
                                     {'motion_model': 'homography'},
                                     {'window_centroid': 'yes'},
                                     {'exposure_compensation': 1}])
def test_bad_flow_settings(changes):
    with pytest.raises(ConfigError):
        FlowScaleConfig(**changes)


def _drift_script():
    """``scripts/flow_scale_drift.py`` as a module."""
    spec = importlib.util.spec_from_file_location('flow_scale_drift', DRIFT_SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize('seed,bound', [(124, 0.12), (127, 0.08)])
def test_similarity_keeps_weak_textures_on_scale(seed, bound):
    """Seed 124's and 127's cards are night photos, mostly plain with thin masts (lines) whose
    points slide along them: summed over the closed-loop camera's approach
    (``scripts/flow_scale_drift.py``, without the window centroid and the exposure
    compensation) the affine map reads the scale 22.7 % and 10.9 % off (measured), the
    similarity (opt-in) 9.5 % and 4.3 %."""
    similarity = FlowScaleConfig(motion_model='similarity', window_centroid=False,
                                 exposure_compensation=False)
    assert abs(_drift_script().summed_log_error(seed, similarity)) < bound


def test_unknown_size_source():
    with pytest.raises(ConfigError, match='size_source'):
        TrackerConfig.preset('iros22', size_source='depth')


def test_flow_size_follows_an_approach(calm_approach, bundled_model):
    """On a calm simulated approach the flow's size stays within 4 % of the truth's; the
    network's size (same tracker otherwise) lags by more than 5 %."""
    def size_errors(source):
        config = TrackerConfig.preset('iros22', size_source=source)
        return size_log_errors(SiamSATracker(bundled_model, config), calm_approach)

    network, network_state = size_errors('network')
    flow, flow_state = size_errors('flow')
    assert network_state.gray is None and network_state.flow_frames == 0
    assert flow_state.gray is not None and flow_state.flow_frames >= 25
    assert np.mean(network[-10:]) < -0.05
    assert np.max(np.abs(flow)) < 0.04  # measured 0.03 (+0.1 % per frame, see flow_scale)
    # a copy shares the grey frame (read-only) but not the arrays it may change
    copy = flow_state.copy()
    assert copy.gray is flow_state.gray


@pytest.fixture(scope='module')
def turning_approach():
    """30 frames from 3.0 to 1.2 m, the card turning (viewpoint changes only, seed 11)."""
    from siamsa_core.sim.approach import ApproachConfig, Disturbances, render_approach

    calm = {name: False for name in dataclasses.asdict(Disturbances())}
    config = ApproachConfig(frames=30, start_range_m=3.0, end_range_m=1.2, seed=11,
                            disturbances=Disturbances(**{**calm, 'viewpoint': True}))
    return list(render_approach(config))


def _range_consistency(tracker, frames):
    """``ln`` of box scale times true range over its value at init, after each step."""
    from siamsa_core.runs.ope import release_init_box

    state = tracker.start(frames[0].image_bgr, release_init_box(frames[0].box_xywh))
    initial = np.sqrt(state.size_wh.prod()) * frames[0].position_m[2]
    errors = []
    for frame in frames[1:]:
        state, _ = tracker.step(state, frame.image_bgr)
        errors.append(np.log(np.sqrt(state.size_wh.prod()) * frame.position_m[2] / initial))
    return np.array(errors)


def test_flow_box_keeps_the_range_of_a_turning_card(turning_approach, bundled_model):
    """The card turns away by up to about 30 degrees: its truth box's scale times the range
    falls by 7.5 %. From the area alone (``flow_turn_frames=0``) the box follows that (down
    to -11.1 %, measured); with the composed shape it stays within 3.2 % (measured)."""
    def errors(frames_kept):
        config = TrackerConfig.preset('iros22', size_source='flow',
                                      flow_turn_frames=frames_kept)
        return _range_consistency(SiamSATracker(bundled_model, config), turning_approach)

    area_only, with_shape = errors(0.0), errors(100.0)
    assert area_only.min() < -0.08
    assert np.max(np.abs(with_shape)) < 0.045


def _shape_after(tracker, maps):
    shape = np.eye(2)
    for linear in maps:
        shape, _ = tracker._next_flow_shape(shape, np.asarray(linear, np.float64))
    return shape


def _anisotropy(shape):
    singular = np.linalg.svd(shape, compute_uv=False)
    return float(np.log(singular[0] / singular[1]))


def test_flow_shape_decays_is_bounded_and_skips_wild_maps(bundled_model):
    def tracker(**changes):
        return SiamSATracker(bundled_model, TrackerConfig.preset('iros22', size_source='flow',
                                                                 **changes))

    narrowing = [[[0.99, 0.0], [0.0, 1.0]]] * 20   # 1 % narrower per frame
    kept = _anisotropy(_shape_after(tracker(flow_turn_frames=1e9), narrowing))
    assert abs(kept - 20 * np.log(1 / 0.99)) < 1e-6
    decayed = _anisotropy(_shape_after(tracker(flow_turn_frames=10.0), narrowing))
    assert 0.05 < decayed < 0.09  # steady state of 0.01 per frame kept at exp(-1/10)
    assert _anisotropy(_shape_after(tracker(flow_turn_frames=0.0), narrowing)) < 1e-9
    bounded = _shape_after(tracker(max_flow_turn=0.1, flow_turn_frames=1e9), narrowing)
    assert abs(_anisotropy(bounded) - 0.1) < 1e-9
    assert abs(np.linalg.det(bounded) - 1) < 1e-9
    wild = [[[0.8, 0.0], [0.0, 1.0]]]  # ln(1 / 0.8) = 0.22 in one frame
    np.testing.assert_allclose(_shape_after(tracker(), wild), np.eye(2))
    # rotation is kept, and does not count as a turn
    rotation = [[[np.cos(0.1), -np.sin(0.1)], [np.sin(0.1), np.cos(0.1)]]]
    rotated = _shape_after(tracker(), rotation)
    assert _anisotropy(rotated) < 1e-9 and abs(rotated[1, 0] - np.sin(0.1)) < 1e-9


@pytest.mark.parametrize('changes', [{'flow_turn_frames': -1.0},
                                     {'max_flow_turn': float('nan')}])
def test_bad_flow_turn_settings(changes):
    with pytest.raises(ConfigError):
        TrackerConfig.preset('iros22', **changes)
