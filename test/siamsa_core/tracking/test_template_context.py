"""``ModelConfig.template_context_dim``: the template crop's context outside the target box is
dimmed, by the tracker and in training alike; 0 (the release) leaves every crop as it was."""

import dataclasses

import cv2
import numpy as np
import pytest

from siamsa_core.config import ModelConfig
from siamsa_core.errors import ConfigError
from siamsa_core.tracking.crop import dim_outside_box
from siamsa_core.tracking.tracker import SiamSATracker
from test.siamsa_core.tracking.test_tracker import ScriptedBackend


def test_dimming_moves_only_the_pixels_outside_the_box_towards_the_mean():
    patch = np.random.default_rng(1).integers(0, 256, (127, 127, 3), dtype=np.uint8)
    out = dim_outside_box(patch, (10.0, -20.0, 31.0, 41.0), 0.5)
    mean = patch.reshape(-1, 3).mean(axis=0)
    c = 63  # pixel 63 is the patch centre: (127 - 1) / 2
    inside = (slice(c - 20 - 20, c - 20 + 21), slice(c + 10 - 15, c + 10 + 16))
    assert np.array_equal(out[inside], patch[inside])
    outside = np.ones((127, 127), bool)
    outside[inside] = False
    expected = np.rint(patch[outside] + 0.5 * (mean - patch[outside]))
    assert np.abs(out[outside].astype(float) - expected).max() <= 1
    # just outside the box's edges: dimmed
    assert not np.array_equal(out[c - 20 - 21], patch[c - 20 - 21])
    assert not np.array_equal(out[:, c + 10 + 16], patch[:, c + 10 + 16])
    assert np.array_equal(dim_outside_box(patch, (0, 0, 10, 10), 0.0), patch)


def test_config_field_is_checked_and_written_only_when_on():
    config = ModelConfig.preset('iros22', 0.125)
    assert config.template_context_dim == 0 and 'template_context_dim' not in config.to_dict()
    dimmed = dataclasses.replace(config, template_context_dim=0.5)
    assert dimmed.to_dict()['template_context_dim'] == 0.5
    assert ModelConfig.from_dict(dimmed.to_dict()) == dimmed
    for bad in (-0.1, 1.0, float('nan'), 'half'):
        with pytest.raises(ConfigError, match='template_context_dim'):
            dataclasses.replace(config, template_context_dim=bad)


class RecordingBackend(ScriptedBackend):
    """Keeps the template crop it was given; names a ``template_context_dim``."""

    def __init__(self, template_context_dim):
        super().__init__()
        self.template_context_dim = template_context_dim

    def template(self, z_crop):
        self.z_crop = z_crop[0].transpose(1, 2, 0).copy()
        return super().template(z_crop)


def test_the_tracker_dims_the_template_context_the_backend_names():
    image = np.full((240, 320, 3), 30, np.uint8)
    image[100:130, 150:170] = 220  # the target: x 150, y 100, 20 x 30 px
    box = (150.0, 100.0, 20.0, 30.0)
    plain, dimmed = RecordingBackend(0.0), RecordingBackend(0.6)
    SiamSATracker(plain).init(image, box)
    SiamSATracker(dimmed).init(image, box)
    # the target is untouched, the context around it (here dark) moves to the crop's mean
    assert np.array_equal(dimmed.z_crop[63, 63], plain.z_crop[63, 63])
    assert dimmed.z_crop[5, 5, 0] > plain.z_crop[5, 5, 0] + 20
    # the undimmed part of the centre column is the target's height in crop px
    kept = np.all(dimmed.z_crop[:, 63] == plain.z_crop[:, 63], axis=1)
    scale = 127 / np.sqrt((20 + 25) * (30 + 25))
    assert abs(int(kept.sum()) - 30 * scale) <= 2
    with pytest.raises(ConfigError, match='template_context_dim'):
        SiamSATracker(RecordingBackend(1.5))


def test_training_templates_are_dimmed_around_their_own_box(tmp_path):
    from siamsa_core.training.config import AugmentConfig
    from siamsa_core.training.pairs import PairDataset, PairSampler
    from siamsa_core.training.sources import Track

    image = np.full((120, 160, 3), 40, np.uint8)
    image[30:70, 50:80] = (200, 120, 60)  # box x=50, y=30, w=30, h=40
    cv2.imwrite(str(tmp_path / 'f.png'), image)
    track = Track('v/1', 'v', (0, 1), (str(tmp_path / 'f.png'),) * 2,
                  np.tile([50.0, 30.0, 30.0, 40.0], (2, 1)), 1, False)
    sampler = PairSampler([[track]], [1.0], negative=0.0, seed=3)
    augment = AugmentConfig(template_shift=0, template_scale=0, template_color=0)
    plain = PairDataset(sampler, augment, 4)[1]
    dimmed = PairDataset(sampler, augment, 4, template_context_dim=0.5)[1]
    assert np.array_equal(plain['search'].numpy(), dimmed['search'].numpy())
    a, b = plain['template'].numpy(), dimmed['template'].numpy()
    assert np.array_equal(a[:, 63, 63], b[:, 63, 63])  # the target
    assert b[0, 2, 2] > a[0, 2, 2] + 10  # the dark context moved towards the mean
