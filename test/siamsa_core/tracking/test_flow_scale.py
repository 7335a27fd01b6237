"""Scale from the target's own image motion (``flow_scale``, ``TrackerConfig.size_source``)."""

import importlib.util
import os

import cv2
import numpy as np
import pytest

from siamsa_core import SiamSATracker, TrackerConfig
from siamsa_core.errors import ConfigError
from siamsa_core.tracking.flow_scale import (MOTION_MODELS, FlowScaleConfig, measure_scale,
                                             to_gray)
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
                                     {'motion_model': 'homography'}])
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
    (``scripts/flow_scale_drift.py``) the affine map reads the scale 22.7 % and 10.9 % off
    (measured), the similarity (opt-in) 9.5 % and 4.3 %."""
    similarity = FlowScaleConfig(motion_model='similarity')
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
