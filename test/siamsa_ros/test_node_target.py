"""The node's ``~/target``: the filtered target state beside the raw ``~/position``."""

import numpy as np
import pytest
from std_srvs.srv import Trigger

from siamsa_core.control import estimator
from siamsa_ros.params import estimator_config, settings_with
from test.siamsa_ros.rostest_utils import make_camera_info, make_roi
from test.siamsa_ros.test_node import (CX, CY, FX, FY, INIT, T0, box_of, feed, frames,
                                       wait_outputs)


def test_target_is_the_filter_of_the_positions_with_the_image_header(env):
    harness = env(object_width_m=0.5, target_child_frame_id='card')
    harness.node._on_camera_info(make_camera_info(FX, FY, CX, CY, 320, 240))
    feed(harness, frames(1))
    harness.node._on_init_roi(make_roi(*INIT))
    feed(harness, frames(5)[1:], start=1)
    targets = wait_outputs(harness, 5, 'target')
    positions = wait_outputs(harness, 5, 'position')
    statuses = wait_outputs(harness, 6, 'status')
    bboxes = wait_outputs(harness, 5)
    rec = harness.recorder
    assert rec.stamps('target') == rec.stamps('position') == [T0 + i * 100_000_000
                                                              for i in range(5)]
    assert {m.header.frame_id for m in targets} == {'camera_optical_frame'}
    assert {m.child_frame_id for m in targets} == {'card'}
    # Replay the same positions through the core filter: the node publishes exactly that.
    config = estimator_config(settings_with(object_width_m=0.5))
    scores = [1.0] + [float({kv.key: kv.value for kv in s.status[0].values}['score'])
                      for s in statuses[2:]]
    state = None
    for index, (position, target) in enumerate(zip(positions, targets)):
        point = position.point
        box_wh = box_of(bboxes[index])[2:]
        meas = estimator.measurement((point.x, point.y, point.z), box_wh, (FX, FY),
                                     scores[index], T0 + index * 100_000_000, config)
        state, _ = estimator.step(state, meas, config)
        expected = estimator.estimate(state, config)
        p = target.pose.pose.position
        assert (p.x, p.y, p.z) == pytest.approx(tuple(expected.position_m), rel=1e-4, abs=1e-6)
        v = target.twist.twist.linear
        assert (v.x, v.y, v.z) == pytest.approx(tuple(expected.velocity_mps), rel=1e-3,
                                                abs=1e-4)
        pose_cov = np.array(target.pose.covariance).reshape(6, 6)
        assert np.all(np.linalg.eigvalsh(pose_cov[:3, :3]) > 0)
        assert pose_cov[3, 3] == 1e9 and target.pose.pose.orientation.w == 1.0
        assert np.all(np.linalg.eigvalsh(np.array(target.twist.covariance).reshape(6, 6)) > 0)
    # the filter settles: the velocity variance shrinks from its initial spread
    first = np.array(targets[0].twist.covariance).reshape(6, 6)[0, 0]
    last = np.array(targets[-1].twist.covariance).reshape(6, 6)[0, 0]
    assert last < first


def test_reset_restarts_the_filter(env):
    harness = env(object_width_m=0.5)
    harness.node._on_camera_info(make_camera_info(FX, FY, CX, CY, 320, 240))
    feed(harness, frames(1))
    harness.node._on_init_roi(make_roi(*INIT))
    feed(harness, frames(3)[1:], start=1)
    wait_outputs(harness, 3, 'target')
    assert harness.node._filter is not None and harness.node._filter.updates == 3
    harness.node._on_reset(Trigger.Request(), Trigger.Response())
    assert harness.node._filter is None
    feed(harness, frames(4)[3:], start=3)  # idle: no target published
    harness.node._on_init_roi(make_roi(*INIT))
    assert harness.node._filter.updates == 1
