"""The approach simulator: exact pinhole geometry, determinism, switchable disturbances."""

import dataclasses
import json
import os

import cv2
import numpy as np
import pytest

from siamsa_core.datasets import UAMTDataset
from siamsa_core.errors import ConfigError, DatasetError
from siamsa_core.sim import (ApproachConfig, CameraIntrinsics, Disturbances, box_from_position,
                             export_uamt, position_from_box, render_approach, textures)

CAMERA = CameraIntrinsics(320, 240, 250.0, 260.0, 159.5, 119.5)


def _config(**kwargs):
    values = dict(camera=CAMERA, frames=12, disturbances=Disturbances.none(), seed=4)
    values.update(kwargs)
    return ApproachConfig(**values)


@pytest.mark.parametrize('position', [(0.0, 0.0, 2.0), (0.3, -0.1, 1.5), (-0.2, 0.25, 0.8)])
def test_box_and_position_round_trip(position):
    box = box_from_position(position, (0.3, 0.2), CAMERA)
    np.testing.assert_allclose(position_from_box(box, 0.3, CAMERA), position, rtol=1e-12)
    # Centre convention: the box centre x + (w - 1) / 2 is the projected point.
    assert box[0] + (box[2] - 1) / 2 == pytest.approx(CAMERA.fx * position[0] / position[2]
                                                      + CAMERA.cx)


def test_rendered_truth_matches_the_projection():
    frames = list(render_approach(_config()))
    assert len(frames) == 12
    for frame in frames:
        assert frame.image_bgr.shape == (240, 320, 3) and frame.image_bgr.dtype == np.uint8
        if frame.visible_fraction == 1.0:
            # Fronto-parallel, fully visible: the box gives back the exact 3-D position.
            np.testing.assert_allclose(position_from_box(frame.box_xywh, 0.3, CAMERA),
                                       frame.position_m, rtol=1e-9, atol=1e-12)
    ranges = [f.position_m[2] for f in frames]
    assert ranges[0] == pytest.approx(4.0) and ranges[-1] == pytest.approx(0.45)
    assert all(a > b for a, b in zip(ranges, ranges[1:]))
    areas = [f.box_xywh[2] * f.box_xywh[3] for f in frames if f.visible_fraction == 1.0]
    assert areas[-1] / areas[0] > 8  # severe scale variation (|log2 R| > 3)


def test_object_is_drawn_where_the_box_says():
    frame = next(render_approach(_config(frames=2)))
    x, y, w, h = frame.box_xywh
    inside = frame.image_bgr[int(y) + 2:int(y + h) - 2, int(x) + 2:int(x + w) - 2]
    assert inside.size and np.abs(inside.astype(float) - frame.image_bgr.mean()).mean() > 5


@pytest.mark.parametrize('kind', textures.TEXTURE_KINDS)
def test_deterministic_per_seed(kind):
    everything = Disturbances.everything()
    a = [f.image_bgr for f in render_approach(_config(disturbances=everything, textures=kind))]
    b = [f.image_bgr for f in render_approach(_config(disturbances=everything, textures=kind))]
    c = [f.image_bgr for f in render_approach(_config(disturbances=everything, textures=kind,
                                                      seed=5))]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def _mean_abs_laplacian(image_bgr):
    gray = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY)
    return float(np.abs(cv2.Laplacian(gray, cv2.CV_32F)).mean())


@pytest.mark.parametrize('seed', [0, 4, 7])
def test_photo_textures_have_the_fine_detail_of_photographs(seed):
    photo = next(render_approach(_config(frames=2, seed=seed))).image_bgr
    noise = next(render_approach(_config(frames=2, seed=seed, textures='procedural'))).image_bgr
    # Measured on seeds 0-7: 12.6-14.0 (photo) against 3.6-4.0 (procedural, mostly the
    # sensor noise that both share).
    assert _mean_abs_laplacian(photo) > 2.5 * _mean_abs_laplacian(noise)
    assert _mean_abs_laplacian(photo) > 8.0


def test_truth_does_not_depend_on_the_textures():
    config = _config(frames=30, disturbances=Disturbances.everything())
    photo = list(render_approach(config))
    noise = list(render_approach(dataclasses.replace(config, textures='procedural')))
    for a, b in zip(photo, noise):
        np.testing.assert_array_equal(a.box_xywh, b.box_xywh)
        np.testing.assert_array_equal(a.position_m, b.position_m)
        assert not np.array_equal(a.image_bgr, b.image_bgr)


def test_photos_are_bundled_licence_safe_and_documented():
    with open(os.path.join(os.path.dirname(__file__), '..', '..', '..', 'docs', 'simulator.md'),
              encoding='utf-8') as handle:
        readme = handle.read()
    for name, photo in textures.PHOTOS.items():
        image = textures.load_photo(name)
        assert image.dtype == np.uint8 and min(image.shape[:2]) >= 256, name
        assert not image.flags.writeable
        assert photo.licence in ('CC0 1.0', 'public domain'), name
        assert photo.file in readme and photo.file in textures.__doc__, name


def test_photo_textures_fail_clearly_without_their_files(monkeypatch):
    monkeypatch.setattr(textures, 'PHOTO_MODULE', 'skimage_not_installed_here')
    textures.load_photo.cache_clear()
    with pytest.raises(DatasetError, match="scikit-image==0.26.0.*textures='procedural'"):
        next(render_approach(_config(frames=2)))
    monkeypatch.undo()
    monkeypatch.setitem(textures.PHOTOS, 'grass',
                        dataclasses.replace(textures.PHOTOS['grass'], sha256='0' * 64))
    textures.load_photo.cache_clear()
    with pytest.raises(DatasetError, match='SHA-256'):
        textures.load_photo('grass')
    monkeypatch.undo()
    textures.load_photo.cache_clear()
    with pytest.raises(ConfigError, match='textures'):
        _config(textures='photos')


@pytest.mark.parametrize('name', [f.name for f in dataclasses.fields(Disturbances)])
def test_each_disturbance_is_switchable(name):
    base = list(render_approach(_config(frames=40)))
    changed = list(render_approach(_config(
        frames=40, disturbances=dataclasses.replace(Disturbances.none(), **{name: True}))))
    differs = any(not np.array_equal(a.image_bgr, b.image_bgr) for a, b in zip(base, changed))
    assert differs, name


def test_out_of_view_gives_nan_boxes_and_export(tmp_path):
    config = _config(frames=40, disturbances=dataclasses.replace(Disturbances.none(),
                                                                 out_of_view=True))
    frames = list(render_approach(config))
    assert any(f.visible_fraction == 0 and np.isnan(f.box_xywh).all() for f in frames)
    root = str(tmp_path / 'sim')
    assert export_uamt(frames, config, root, 'clip') == 40
    video = UAMTDataset(root).video('clip')
    assert len(video) == 40 and np.isnan(video.gt_xywh).any()
    assert video.attributes == ['SV', 'OV']
    with open(os.path.join(root, 'truth', 'clip.csv')) as handle:
        assert handle.readline().strip() == 'frame,stamp_s,x_m,y_m,z_m,visible_fraction'


def test_sim_command_textures_option(tmp_path):
    from test.siamsa_core.cli.test_cli import siamsa

    root = str(tmp_path / 'sim')
    siamsa('sim', 'approach', '--out', root, '--frames', '3', '--size', '160x120',
           '--textures', 'procedural', '--name', 'p')
    with open(os.path.join(root, 'truth', 'p.json'), encoding='utf-8') as handle:
        assert json.load(handle)['config']['textures'] == 'procedural'


def test_sim_command_feeds_run_ope(tmp_path):
    from test.siamsa_core.cli.test_cli import siamsa

    root = str(tmp_path / 'sim')
    proc = siamsa('sim', 'approach', '--out', root, '--frames', '6', '--size', '160x120',
                  '--profile', 'calm', '--stick-attack', 'on', '--name', 'a')
    assert 'UAM-A' in proc.stdout
    assert len(UAMTDataset(root).video('a')) == 6
    siamsa('run-ope', '--dataset', root, '--out', str(tmp_path / 'r'), '--random-weights',
           '--width', '0.25', '--no-progress')
    assert os.path.isfile(str(tmp_path / 'r' / 'a.txt'))


def test_simulated_approaches_have_more_severe_scale_variation_than_uav123(tmp_path):
    from siamsa_core.evaluation.benchmark import scale_variation_profile
    from test.conftest import VAL_DATASET

    root = str(tmp_path / 'sim')
    camera = CameraIntrinsics(200, 150, 155.0, 155.0, 99.5, 74.5)
    for seed in range(3):
        config = ApproachConfig(camera=camera, frames=40, seed=seed)
        export_uamt(render_approach(config), config, root, f'approach_{seed}')
    sim = scale_variation_profile(UAMTDataset(root))
    val = UAMTDataset(VAL_DATASET)
    uav = scale_variation_profile(UAMTDataset(
        VAL_DATASET, [v for v in val.video_names if v.startswith('UAV123')]))
    # Measured: 72.5 % SV frames (44 % beyond |log2 R| = 2.5) against 17.9 % (1.8 %).
    assert sim['sv_percent'] > 2 * uav['sv_percent']
    assert sim['beyond_percent'] > 10 * uav['beyond_percent']


def test_demo_config_is_the_clip_that_make_demo_renders(tmp_path):
    from siamsa_core.sim.demo import DEMO_COMMAND, DEMO_NAME, render_demo_sequence
    from test.siamsa_core.cli.test_cli import siamsa

    ours = render_demo_sequence(str(tmp_path / 'a'))
    siamsa(*DEMO_COMMAND, '--out', str(tmp_path / 'b'))
    a, b = UAMTDataset(ours).video(DEMO_NAME), UAMTDataset(str(tmp_path / 'b')).video(DEMO_NAME)
    np.testing.assert_array_equal(a.gt_xywh, b.gt_xywh)
    for pa, pb in zip(a.frame_paths[::19], b.frame_paths[::19]):
        with open(pa, 'rb') as fa, open(pb, 'rb') as fb:
            assert fa.read() == fb.read()


def test_full_occlusion_hides_the_target_and_leaves_the_rest_as_it_was():
    base = ApproachConfig(frames=20, start_range_m=3.0, end_range_m=1.5, seed=4,
                          disturbances=Disturbances.none())
    plain = list(render_approach(base))
    hidden = list(render_approach(dataclasses.replace(base, full_occlusion_frames=5)))
    covered = [i for i, f in enumerate(hidden) if f.visible_fraction == 0]
    assert len(covered) == 5 and covered == list(range(covered[0], covered[0] + 5))
    for a, b in zip(plain, hidden):
        np.testing.assert_array_equal(a.box_xywh, b.box_xywh)  # the truth box is kept
        if b.index not in covered:
            np.testing.assert_array_equal(a.image_bgr, b.image_bgr)
    # the whole target box is painted over by the occluder
    frame, before = hidden[covered[2]], plain[covered[2]]
    x, y, w, h = (int(round(v)) for v in frame.box_xywh)
    changed = np.any(frame.image_bgr[y:y + h, x:x + w] != before.image_bgr[y:y + h, x:x + w],
                     axis=2)
    assert changed.mean() > 0.95
    assert [f.occluded_fraction for f in hidden if f.index in covered] == [1.0] * 5
    assert all(f.occluded_fraction == 0 for f in hidden if f.index not in covered)
    with pytest.raises(ConfigError):
        ApproachConfig(frames=10, full_occlusion_frames=10)


def test_the_partial_occluders_cover_is_in_the_truth():
    config = ApproachConfig(frames=40, start_range_m=3.0, end_range_m=1.5, seed=4,
                            disturbances=dataclasses.replace(Disturbances.none(),
                                                             occlusion=True))
    frames = list(render_approach(config))
    covered = [f for f in frames if f.occluded_fraction > 0]
    assert 8 <= len(covered) <= 14  # one episode of 8 to 14 frames
    assert all(0.25 <= f.occluded_fraction <= 0.6 for f in covered)
    assert all(f.visible_fraction == 1.0 for f in covered)  # in view: counted visible
    # the covered share of the box's width is painted over (the occluder's right part)
    clear = list(render_approach(dataclasses.replace(config, disturbances=Disturbances.none())))
    frame = max(covered, key=lambda f: f.occluded_fraction)
    x, y, w, h = (int(round(v)) for v in frame.box_xywh)
    changed = np.any(frame.image_bgr[y:y + h, x:x + w]
                     != clear[frame.index].image_bgr[y:y + h, x:x + w], axis=2)
    assert abs(changed.mean() - frame.occluded_fraction) < 0.1
