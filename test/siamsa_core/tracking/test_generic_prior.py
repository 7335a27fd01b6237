"""SiamSA with the frozen correlation mixed into its scores: the mix, the cut and the box."""

import numpy as np
import pytest

from siamsa_core.errors import ConfigError
from siamsa_core.tracking.generic_prior import GenericPriorBackend

RNG = np.random.default_rng(8)


class FlatNetwork:
    """A SiamSA backend double: the same outputs for every crop (foreground 0.25 everywhere,
    a centre-ness logit of 0.4, recognisable boxes)."""

    variant, template_size, search_size = 'iros22', 127, 287
    crop_format = 'nhwc_uint8'

    def __init__(self):
        self.templates = []

    def template(self, z_crop):
        self.templates.append(z_crop.shape)
        return 'network template'

    def track(self, x_crop, features):
        assert features == 'network template'
        cls = np.zeros((1, 2, 21, 21), np.float32)
        cls[0, 1] = np.log(0.25 / 0.75)
        return {'cls1': cls, 'cls2': cls.copy(), 'cls3': np.full((1, 1, 21, 21), 0.4, np.float32),
                'loc': RNG.random((1, 4, 21, 21)).astype(np.float32),
                'shape': RNG.random((1, 4, 21, 21)).astype(np.float32)}


def peak_features(crops):
    """Stride-8 maps with one bright cell where the crop's red channel is brightest."""
    out = []
    for crop in crops:
        side = -(-crop.shape[-1] // 8)
        fmap = np.full((3, side, side), 0.1, np.float32)
        red = crop[2]
        row, col = np.unravel_index(int(np.argmax(red)), red.shape)
        fmap[:, row // 8, col // 8] = 1.0
        out.append(fmap)
    return np.stack(out)


def crops(size, spot_rc):
    crop = np.zeros((1, size, size, 3), np.uint8)
    crop[0, spot_rc[0], spot_rc[1], 2] = 255
    return crop


def test_weight_one_puts_the_peak_where_the_frozen_correlation_matches():
    inner = FlatNetwork()
    backend = GenericPriorBackend(inner, peak_features, 1.0)
    assert backend.crop_format == 'nhwc_uint8' and backend.variant == 'iros22'
    features = backend.template(crops(127, (63, 63)))  # the spot in the template's centre
    assert inner.templates == [(1, 127, 127, 3)] and features[1].shape == (1, 3, 8, 8)
    # the spot 3 cells right and 2 down of the search crop's centre (143 px)
    out = backend.track(crops(287, (143 + 16, 143 + 24)), features)
    fg = 1 / (1 + np.exp(out['cls1'][0, 0] - out['cls1'][0, 1]))
    row, col = np.unravel_index(int(np.argmax(fg)), fg.shape)
    assert (row, col) == (10 + 2, 10 + 3)
    assert fg.max() == pytest.approx(1.0, abs=1e-5) and np.all(out['cls3'] == 0)
    reference = inner.track(None, 'network template')
    assert out['loc'].shape == reference['loc'].shape  # the box stays the network's


def test_weight_zero_is_the_network_alone_and_a_half_mixes():
    inner = FlatNetwork()
    plain = GenericPriorBackend(inner, peak_features, 0.0)
    features = plain.template(crops(127, (63, 63)))
    out = plain.track(crops(287, (150, 150)), features)
    assert np.allclose(out['cls1'][0, 1], np.log(0.25 / 0.75)) and np.allclose(out['cls3'], 0.4)
    half = GenericPriorBackend(inner, peak_features, 0.5)
    out = half.track(crops(287, (143, 143)), half.template(crops(127, (63, 63))))
    fg = 1 / (1 + np.exp(out['cls2'][0, 0] - out['cls2'][0, 1]))
    assert fg.max() == pytest.approx(0.5 * 0.25 + 0.5, abs=1e-5)
    assert fg.min() == pytest.approx(0.5 * 0.25, abs=1e-5)
    assert np.allclose(out['cls3'], 0.2)


def test_the_tracker_runs_on_the_wrapped_bundled_model():
    from siamsa_core import SiamSATracker, load_model
    from siamsa_core.network.checkpoint import default_checkpoint
    from siamsa_core.tracking.backend import as_backend

    backend = GenericPriorBackend(as_backend(load_model(default_checkpoint('bundled'))),
                                  peak_features, 0.5)
    image = np.full((240, 320, 3), 90, np.uint8)
    image[100:140, 150:190] = (20, 40, 250)
    tracker = SiamSATracker(backend)
    tracker.init(image, (150, 100, 40, 40))
    result = tracker.update(image)
    x, y, w, h = result.box_xywh
    assert abs(x + w / 2 - 170) < 6 and abs(y + h / 2 - 120) < 6


def test_bad_settings_are_refused():
    with pytest.raises(ConfigError):
        GenericPriorBackend(FlatNetwork(), peak_features, 1.5)
    with pytest.raises(ConfigError, match='does not centre'):
        GenericPriorBackend(FlatNetwork(), peak_features, 0.5, template_cells=7).template(
            crops(127, (63, 63)))


def test_only_the_named_network_attributes_pass_through():
    inner = FlatNetwork()
    inner.unrelated = 'not forwarded'
    backend = GenericPriorBackend(inner, peak_features, 0.5)
    assert backend.crop_format == 'nhwc_uint8'
    assert not hasattr(backend, 'box_anchor')  # the inner backend has none: the tracker's default
    with pytest.raises(AttributeError):
        backend.unrelated
