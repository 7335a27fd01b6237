"""Click-to-track in the node: ``~/init_point`` (PointStamped, the image's stamp) and
``~/init_click`` (geometry_msgs/Point, rqt_image_view's click message, latest image)."""

import numpy as np
import pytest
from geometry_msgs.msg import Point, PointStamped

from siamsa_ros.conversions import image_to_bgr
from test.siamsa_ros.rostest_utils import InProcess, make_image, textured_frame

T0 = 1_000_000_000_000
STEP_NS = 100_000_000
TARGET_XY = (120, 90)
CLICK = (140.0, 110.0)  # the centre of the 40 px target of textured_frame


def feed(harness, count, start=0):
    for index in range(start, start + count):
        image = textured_frame(target_xy=(TARGET_XY[0] + 2 * index, TARGET_XY[1] + index))
        harness.node._on_image(make_image(image, T0 + index * STEP_NS), image_to_bgr)


def point_stamped(u, v, stamp_ns):
    msg = PointStamped(point=Point(x=float(u), y=float(v), z=0.0))
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return msg


def bbox_boxes(harness, count):
    assert harness.spin_until(lambda: len(harness.recorder.received['bbox']) >= count), (
        harness.node.last_warning)
    boxes = []
    for msg in harness.recorder.received['bbox']:
        xs = [p.x for p in msg.polygon.points]
        ys = [p.y for p in msg.polygon.points]
        boxes.append((min(xs), min(ys), max(xs) - min(xs), max(ys) - min(ys)))
    return boxes


def contains(box, point):
    x, y, w, h = box
    return x <= point[0] <= x + w and y <= point[1] <= y + h


def test_init_point_starts_on_the_image_with_its_stamp_and_catches_up(env):
    harness = env()
    feed(harness, 5)
    harness.node._on_init_point(point_stamped(*CLICK, T0 + 2 * STEP_NS))
    boxes = bbox_boxes(harness, 3)
    assert harness.recorder.stamps('bbox') == [T0 + i * STEP_NS for i in (2, 3, 4)]
    first = boxes[0]
    assert contains(first, CLICK)
    assert first[0] >= 0 and first[1] >= 0 and first[0] + first[2] <= 320
    assert first[1] + first[3] <= 240
    assert harness.spin_until(lambda: len(harness.recorder.received['status']) >= 8)
    statuses = [m.status[0].message for m in harness.recorder.received['status']]
    assert statuses[:6] == ['idle'] * 5 + ['tracking']  # 5 images answered, then the init


def test_init_point_between_two_stamps_takes_the_nearest_image(env):
    harness = env()
    feed(harness, 4)
    harness.node._on_init_point(point_stamped(*CLICK, T0 + 2 * STEP_NS + STEP_NS // 3))
    bbox_boxes(harness, 2)
    assert harness.recorder.stamps('bbox') == [T0 + 2 * STEP_NS, T0 + 3 * STEP_NS]


def test_init_point_for_a_future_image_waits_for_it(env):
    harness = env()
    feed(harness, 1)
    harness.node._on_init_point(point_stamped(*CLICK, T0 + STEP_NS))
    assert not harness.node.tracking
    feed(harness, 1, start=1)
    bbox_boxes(harness, 1)
    assert harness.recorder.stamps('bbox') == [T0 + STEP_NS]


def test_init_point_older_than_the_buffer_is_rejected(env):
    harness = env(frame_buffer_size=2)
    feed(harness, 4)
    harness.node._on_init_point(point_stamped(*CLICK, T0))
    assert not harness.node.tracking
    assert 'no image with that stamp' in harness.node.last_warning['init']


def test_init_click_is_rqt_image_views_message_on_the_latest_image(env):
    harness = env()
    feed(harness, 3)
    harness.node._on_init_click(Point(x=CLICK[0] + 4, y=CLICK[1] + 2, z=0.0))
    boxes = bbox_boxes(harness, 1)
    assert harness.recorder.stamps('bbox') == [T0 + 2 * STEP_NS]
    assert contains(boxes[0], (CLICK[0] + 4, CLICK[1] + 2))


@pytest.mark.parametrize('u, v, words', [
    (320.0, 10.0, 'outside the 320x240 image'), (-1.0, 10.0, 'outside'),
    (10.0, 240.5, 'outside'), (float('nan'), 10.0, 'not a finite'),
    (10.0, float('inf'), 'not a finite')])
def test_bad_clicks_are_rejected_and_tracking_goes_on(env, u, v, words):
    harness = env()
    feed(harness, 2)
    harness.node._on_init_click(Point(x=CLICK[0], y=CLICK[1], z=0.0))
    bbox_boxes(harness, 1)
    before = harness.node._init_box
    harness.node._on_init_point(point_stamped(u, v, T0 + STEP_NS))
    harness.node._on_init_click(Point(x=u, y=v, z=0.0))
    assert harness.node.rejected['init'] == 2
    assert words in harness.node.last_warning['init']
    assert harness.node.tracking and harness.node._init_box == before


def test_a_click_without_a_confident_box_is_refused_and_nothing_else_changes(env, monkeypatch):
    """A proposal that finds no confident box (NoProposalError, ProposalConfig.min_score) is a
    rejected init with the proposal's reason, not a track from a bad box."""
    import siamsa_ros.node
    from siamsa_core.errors import NoProposalError

    def refuse(image, click, tracker, config=None):
        raise NoProposalError('no confident box around the click: click again or drag a box')

    harness = env()
    feed(harness, 2)
    monkeypatch.setattr(siamsa_ros.node, 'propose_box', refuse)
    harness.node._on_init_click(Point(x=CLICK[0], y=CLICK[1], z=0.0))
    harness.node._on_init_point(point_stamped(*CLICK, T0 + STEP_NS))
    assert not harness.node.tracking
    assert harness.node.rejected['init'] == 2
    assert 'no confident box' in harness.node.last_warning['init']
    feed(harness, 1, start=2)  # the next image is answered as before: idle
    assert harness.spin_until(lambda: len(harness.recorder.received['status']) >= 3)
    assert [m.status[0].message for m in harness.recorder.received['status']][-1] == 'idle'


def test_init_click_over_dds_with_the_rqt_remap(ros_checkpoint):
    """rqt_image_view publishes geometry_msgs/Point on <image topic>_mouse_left: remapping
    ~/init_click to it starts tracking where the operator clicked."""
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Image

    from siamsa_ros.node import TrackerNode

    harness = InProcess.__new__(InProcess)
    harness.context = rclpy.Context()
    rclpy.init(context=harness.context)
    try:
        harness.node = TrackerNode(
            context=harness.context,
            parameter_overrides=[Parameter('checkpoint', value=ros_checkpoint),
                                 Parameter('threads', value=1)],
            cli_args=['--ros-args', '-r', '~/init_click:=/image_raw_mouse_left'])
        from rclpy.executors import SingleThreadedExecutor

        from test.siamsa_ros.rostest_utils import Recorder
        harness.recorder = Recorder(harness.context)
        harness.executor = SingleThreadedExecutor(context=harness.context)
        harness.executor.add_node(harness.node)
        harness.executor.add_node(harness.recorder)
        assert harness.node._click_sub.topic_name == '/image_raw_mouse_left'
        image_pub = harness.publisher(Image, '/image_raw')
        click_pub = harness.publisher(Point, '/image_raw_mouse_left')
        image_pub.publish(make_image(textured_frame(target_xy=TARGET_XY), T0))
        assert harness.spin_until(lambda: harness.recorder.received['status'])
        click_pub.publish(Point(x=CLICK[0], y=CLICK[1], z=0.0))
        boxes = bbox_boxes(harness, 1)
        assert contains(boxes[0], CLICK) and np.all(np.isfinite(boxes[0]))
    finally:
        harness.close()
