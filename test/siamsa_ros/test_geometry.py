"""Pinhole X / Y / Z and scale against hand-computed values."""

import dataclasses
import math

import cv2
import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo

from siamsa_ros.conversions import MessageError
from siamsa_ros.geometry import (PinholeCamera, box_center_px, depth_m, position_m,
                                 relative_scale)
from test.siamsa_ros.rostest_utils import make_camera_info


def test_exact_values_from_object_width():
    camera = PinholeCamera.from_camera_info(make_camera_info(800.0, 600.0, 400.0, 300.0))
    box = (440.5, 250.5, 80.0, 40.0)  # covers 440.5 .. 520.5: centre (480, 270) in K's pixels
    assert box_center_px(box) == (480.0, 270.0)
    # Z = 800 * 0.4 / 80 = 4; X = 80 * 4 / 800 = 0.4; Y = -30 * 4 / 600 = -0.2
    assert position_m(box, box, camera, object_width_m=0.4) == (0.4, -0.2, 4.0)


def test_exact_values_from_initial_range_and_scale():
    camera = PinholeCamera(500.0, 500.0, 320.0, 240.0)
    init = (300.0, 220.0, 40.0, 40.0)
    box = (330.5, 230.5, 80.0, 80.0)  # twice as large: s = 2, Z = 6 / 2 = 3
    assert relative_scale(box, init) == 2.0
    assert depth_m(box, init, camera, initial_range_m=6.0) == 3.0
    # centre (370, 270): X = 50 * 3 / 500 = 0.3, Y = 30 * 3 / 500 = 0.18
    x, y, z = position_m(box, init, camera, initial_range_m=6.0)
    assert (x, y, z) == (0.3, pytest.approx(0.18, abs=1e-15), 3.0)
    with pytest.raises(ValueError):
        depth_m(box, init, camera)


def test_distortion_undistorts_the_centre_first():
    info = make_camera_info(500.0, 500.0, 320.0, 240.0)
    info.d = [-0.2, 0.05, 0.001, 0.0, 0.0]
    camera = PinholeCamera.from_camera_info(info)
    box = (500.5, 400.5, 40.0, 40.0)
    k = np.array([[500, 0, 320], [0, 500, 240], [0, 0, 1]], np.float64)
    u, v = cv2.undistortPoints(np.array([[[520.0, 420.0]]]), k, np.array(info.d), P=k)[0, 0]
    x, y, z = position_m(box, box, camera, object_width_m=0.2)
    assert z == 2.5 and math.isclose(x, (u - 320) * z / 500) and math.isclose(
        y, (v - 240) * z / 500)
    assert abs(u - 520.0) > 1.0  # the distortion matters here


@pytest.mark.parametrize('k,d,model,message', [
    ([0.0] * 9, [0.0] * 5, 'plumb_bob', 'uncalibrated'),
    ([500.0, 0, 1, 0, 500, 1, 0, 0], [], 'plumb_bob', '9 finite'),
    ([500.0, 0, 1, 0, 500, 1, 0, 0, 1], [float('nan')], 'plumb_bob', 'non-finite'),
    ([500.0, 0, 1, 0, 500, 1, 0, 0, 1], [0.1, 0.2, 0.3, 0.4], 'equidistant', 'unsupported'),
])
def test_bad_camera_info(k, d, model, message):
    msg = CameraInfo(distortion_model=model)
    msg.k = np.zeros(9) if len(k) != 9 else k
    if len(k) != 9:
        # CameraInfo.k is fixed-size; a short K can only come from a hand-built message object
        msg = type('Fake', (), {'k': k, 'd': d, 'distortion_model': model})()
    else:
        msg.d = d
    with pytest.raises(MessageError, match=message):
        PinholeCamera.from_camera_info(msg)


@pytest.mark.parametrize('model,terms,ok', [
    ('plumb_bob', 3, False), ('plumb_bob', 4, False), ('plumb_bob', 5, True),
    ('plumb_bob', 8, False), ('rational_polynomial', 5, False),
    ('rational_polynomial', 8, True), ('equidistant', 4, False)])
def test_distortion_is_validated_by_model_and_length(model, terms, ok):
    msg = make_camera_info(500.0, 500.0, 320.0, 240.0)
    msg.distortion_model, msg.d = model, [0.01] * terms
    if ok:
        camera = PinholeCamera.from_camera_info(msg)
        assert math.isfinite(position_m((300, 200, 40, 40), (300, 200, 40, 40), camera,
                                        object_width_m=0.5)[0])
    else:
        with pytest.raises(MessageError, match='terms|unsupported distortion model'):
            PinholeCamera.from_camera_info(msg)


def test_all_zero_d_of_any_length_means_no_distortion():
    msg = make_camera_info(500.0, 500.0, 320.0, 240.0)
    msg.d = [0.0] * 3
    camera = PinholeCamera.from_camera_info(msg)
    assert camera.undistort_px(10.0, 20.0) == (10.0, 20.0)


@pytest.mark.parametrize('index,value', [(0, 1e308), (4, 1e308), (0, 2e6), (1, 600.0),
                                         (2, 1e308), (5, -1e9), (2, 2000.0), (8, 0.0),
                                         (6, 1.0)])
def test_implausible_intrinsics_are_rejected(index, value):
    msg = make_camera_info(500.0, 500.0, 320.0, 240.0, 640, 480)
    msg.k[index] = value
    with pytest.raises(MessageError, match='implausible|intrinsic matrix'):
        PinholeCamera.from_camera_info(msg)


def test_a_non_finite_position_is_an_error_not_a_message():
    camera = PinholeCamera(500.0, 500.0, 320.0, 240.0)
    with pytest.raises(MessageError, match='not finite'):
        position_m((0.0, 0.0, 1e-320, 10.0), (0.0, 0.0, 10.0, 10.0), camera,
                   object_width_m=1.0)


def test_area_range_reads_a_turned_target_better_than_its_width():
    camera = PinholeCamera(620.0, 620.0, 399.5, 299.5)
    # 0.30 x 0.20 m at 2 m, turned by 30 deg about its vertical axis: narrower, a bit taller.
    from siamsa_core.sim.approach import (CameraIntrinsics, _clipped_box, project_points,
                                          rotation_y)

    half = np.array([[-0.15, -0.1, 0], [0.15, -0.1, 0], [0.15, 0.1, 0], [-0.15, 0.1, 0]])
    corners = half @ rotation_y(np.deg2rad(30)).T + (0.0, 0.0, 2.0)
    box, _ = _clipped_box(project_points(corners, CameraIntrinsics()), CameraIntrinsics())
    width_only = depth_m(box, box, camera, object_width_m=0.3)
    area = depth_m(box, box, camera, object_width_m=0.3, object_height_m=0.2)
    assert abs(width_only - 2.0) > 0.25 and abs(area - 2.0) < 0.4 * abs(width_only - 2.0)
    assert area == pytest.approx(math.sqrt(620 * 620 * 0.06 / (box[2] * box[3])))


def test_simulator_truth_boxes_project_to_the_truth_within_005_px():
    """One convention end to end: truth box, pinhole projection with K, the node's maths."""
    from siamsa_core.sim.approach import (ApproachConfig, CameraIntrinsics, Disturbances,
                                          box_from_position, render_approach)

    intrinsics = CameraIntrinsics()
    camera = PinholeCamera(intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy)
    config = ApproachConfig(frames=6, start_range_m=3.0, end_range_m=1.0, seed=4,
                            disturbances=dataclasses.replace(Disturbances.none(), wobble=True,
                                                             wind=True),
                            textures='procedural')
    for frame in render_approach(config):
        x, y, z = frame.position_m
        u, v = box_center_px(frame.box_xywh)
        assert abs(u - (intrinsics.fx * x / z + intrinsics.cx)) < 0.05
        assert abs(v - (intrinsics.fy * y / z + intrinsics.cy)) < 0.05
        assert np.allclose(frame.box_xywh, box_from_position(frame.position_m, (0.3, 0.2),
                                                             intrinsics),
                           atol=0.05)
        estimate = position_m(frame.box_xywh, frame.box_xywh, camera, object_width_m=0.3,
                              object_height_m=0.2)
        # 0.05 px at range z is 0.05 z / fx metres.
        assert abs(estimate[0] - x) < 0.05 * z / intrinsics.fx + 1e-9
        assert abs(estimate[1] - y) < 0.05 * z / intrinsics.fy + 1e-9
        assert estimate[2] == pytest.approx(z, rel=1e-3)
