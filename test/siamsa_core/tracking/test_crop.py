"""Crops at every border and for targets larger than the image, against the release's method."""

import cv2
import numpy as np
import pytest

from siamsa_core.tracking.crop import (CROP_NCHW_FLOAT32, CROP_NHWC_UINT8, crop_in_format,
                                       crop_window_px)


def release_subwindow(im, pos, model_sz, original_sz, avg_chans):
    """The release's algorithm, written out: pad the whole image, then slice and resize."""
    sz = original_sz
    im_sz = im.shape
    c = (original_sz + 1) / 2
    context_xmin = np.floor(pos[0] - c + 0.5)
    context_xmax = context_xmin + sz - 1
    context_ymin = np.floor(pos[1] - c + 0.5)
    context_ymax = context_ymin + sz - 1
    left_pad = int(max(0., -context_xmin))
    top_pad = int(max(0., -context_ymin))
    right_pad = int(max(0., context_xmax - im_sz[1] + 1))
    bottom_pad = int(max(0., context_ymax - im_sz[0] + 1))
    context_xmin += left_pad
    context_xmax += left_pad
    context_ymin += top_pad
    context_ymax += top_pad
    r, c, k = im.shape
    if any([top_pad, bottom_pad, left_pad, right_pad]):
        te_im = np.zeros((r + top_pad + bottom_pad, c + left_pad + right_pad, k), np.uint8)
        te_im[top_pad:top_pad + r, left_pad:left_pad + c, :] = im
        if top_pad:
            te_im[0:top_pad, left_pad:left_pad + c, :] = avg_chans
        if bottom_pad:
            te_im[r + top_pad:, left_pad:left_pad + c, :] = avg_chans
        if left_pad:
            te_im[:, 0:left_pad, :] = avg_chans
        if right_pad:
            te_im[:, c + left_pad:, :] = avg_chans
        patch = te_im[int(context_ymin):int(context_ymax + 1),
                      int(context_xmin):int(context_xmax + 1), :]
    else:
        patch = im[int(context_ymin):int(context_ymax + 1),
                   int(context_xmin):int(context_xmax + 1), :]
    if not np.array_equal(model_sz, original_sz):
        patch = cv2.resize(patch, (model_sz, model_sz))
    return patch.transpose(2, 0, 1)[np.newaxis].astype(np.float32)


@pytest.fixture(scope='module')
def image():
    rng = np.random.default_rng(7)
    return rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)


CENTERS = [(80.0, 60.0), (0.0, 0.0), (159.0, 119.0), (0.0, 119.0), (159.0, 0.0), (80.0, -5.5),
           (-30.2, 60.7), (190.0, 60.0), (80.0, 150.3), (-500.0, -500.0), (3.49, 117.51)]


@pytest.mark.parametrize('center', CENTERS)
@pytest.mark.parametrize('crop_size,out_size', [(31, 127), (127, 127), (200, 287), (287, 287),
                                                (517, 287), (1000, 127)])
def test_crop_matches_the_release(image, center, crop_size, out_size):
    pad = np.mean(image, axis=(0, 1))
    ours = crop_in_format(image, center, out_size, crop_size, pad)
    theirs = release_subwindow(image, center, out_size, crop_size, pad)
    assert ours.shape == (1, 3, out_size, out_size) and ours.dtype == np.float32
    np.testing.assert_array_equal(ours, theirs)


@pytest.mark.parametrize('center', CENTERS[:4])
@pytest.mark.parametrize('crop_size,out_size', [(127, 127), (517, 287)])
def test_the_uint8_crop_format_holds_the_same_values(image, center, crop_size, out_size):
    pad = np.mean(image, axis=(0, 1))
    nhwc = crop_in_format(image, center, out_size, crop_size, pad, CROP_NHWC_UINT8)
    nchw = crop_in_format(image, center, out_size, crop_size, pad, CROP_NCHW_FLOAT32)
    assert nhwc.shape == (1, out_size, out_size, 3) and nhwc.dtype == np.uint8
    assert nhwc.flags['C_CONTIGUOUS']
    np.testing.assert_array_equal(nchw, crop_in_format(image, center, out_size, crop_size, pad))
    np.testing.assert_array_equal(nhwc.transpose(0, 3, 1, 2).astype(np.float32), nchw)


def test_pad_colour_is_truncated_to_uint8(image):
    pad = np.array([12.7, 200.2, 3.99])
    crop = crop_in_format(image, (-1000.0, -1000.0), 20, 20, pad)
    assert crop[0, :, 0, 0].tolist() == [12.0, 200.0, 3.0]


def test_window_rounding():
    # c = (4 + 1) / 2 = 2.5, xmin = floor(10 - 2.5 + 0.5) = 8, xmax = 11.
    assert crop_window_px((10.0, 20.0), 4) == (8, 18, 11, 21)


@pytest.mark.parametrize('center,crop_size', [((80.0, 60.0), 1100), ((10.0, 100.0), 1500),
                                              ((-30.0, 60.0), 2001)])
def test_crops_beyond_the_canvas_cap_are_resampled_like_the_release(image, center, crop_size):
    pad = np.mean(image, axis=(0, 1))
    smooth = cv2.GaussianBlur(image, (9, 9), 3)  # camera-like: no pixel-to-pixel noise
    for picture, max_diff, mean_diff in ((smooth, 1.0, 0.05), (image, 8.0, 0.5)):
        ours = crop_in_format(picture, center, 255, crop_size, pad)
        theirs = release_subwindow(picture, center, 255, crop_size, pad)
        # bilinear weights rounded differently (warpAffine vs resize), nothing else
        difference = np.abs(ours - theirs)
        assert difference.max() <= max_diff and difference.mean() < mean_diff


def test_a_crop_of_any_size_costs_no_more_than_its_output(image):
    import time

    pad = np.mean(image, axis=(0, 1))

    def cost_s(crop_size):  # the fastest of five: a busy machine only ever adds time
        times = []
        for _ in range(5):
            start = time.perf_counter()
            crop = crop_in_format(image, (80.0, 60.0), 127, crop_size, pad)
            times.append(time.perf_counter() - start)
        assert crop.shape == (1, 3, 127, 127)
        return min(times), crop

    normal, _ = cost_s(255)  # the same-run baseline: an ordinary crop of the same output size
    for crop_size in (10 ** 5, 10 ** 7, 4294967295):  # the release would pad a 10^19 px canvas
        huge, crop = cost_s(crop_size)
        assert huge <= 50 * normal, (crop_size, huge, normal)
    # nearly all the crop is padding; the image shrinks to a few px in its centre
    assert crop[0, :, 0, 0].tolist() == [float(int(v)) for v in pad]


def test_an_unknown_crop_format_is_an_error(image):
    with pytest.raises(ValueError, match='crop_format'):
        crop_in_format(image, (80.0, 60.0), 127, 127, np.zeros(3), 'nchw_uint8')


@pytest.mark.parametrize('crop_format', [CROP_NCHW_FLOAT32, CROP_NHWC_UINT8])
def test_a_gain_scales_the_crop_and_its_padding(image, crop_format):
    pad = np.array([100.4, 20.0, 250.0])
    plain = crop_in_format(image, (10.0, 60.0), 127, 63, pad, CROP_NHWC_UINT8)[0]
    gained = crop_in_format(image, (10.0, 60.0), 127, 63, pad, crop_format, gain=2.0)
    gained = gained[0].transpose(1, 2, 0) if crop_format == CROP_NCHW_FLOAT32 else gained[0]
    np.testing.assert_array_equal(gained, np.clip(plain.astype(np.float32) * 2, 0, 255))
    assert plain[0, 0].tolist() == [100, 20, 250]  # the pad (off the image's left edge) too
    assert gained[0, 0].tolist() == [200, 40, 255]
    for bad in (0.0, -1.0, float('nan'), float('inf')):
        with pytest.raises(ValueError, match='gain'):
            crop_in_format(image, (80.0, 60.0), 127, 63, pad, crop_format, gain=bad)
