"""The installed node as a real process over DDS on localhost (started the ros2 run way)."""

import signal
import time

import numpy as np
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, RegionOfInterest

from test.siamsa_ros.processes import NodeProcess
from test.siamsa_ros.ros2_run import executable_path
from test.siamsa_ros.rostest_utils import (Recorder, make_camera_info, make_image, make_roi,
                                           textured_frame)
from test.siamsa_ros.conftest import installed_env

T0 = 2_000_000_000_000


def _spin_until(executor, condition, timeout_s):
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.02)
    return True


def test_node_process_tracks_large_raw_images_and_exits_0_on_ctrl_c(
        install_prefix, ros_checkpoint, tmp_path):
    from rclpy.executors import SingleThreadedExecutor

    env = installed_env(install_prefix)
    command = [executable_path('siamsa_ros', 'tracker', env['AMENT_PREFIX_PATH']),
               '--ros-args', '-p', f'checkpoint:={ros_checkpoint}', '-p', 'threads:=1',
               '-p', 'object_width_m:=0.3']
    context = rclpy.Context()
    rclpy.init(context=context)
    peer = Node('peer', context=context)
    recorder = Recorder(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(peer)
    executor.add_node(recorder)
    try:
        with NodeProcess(command, str(tmp_path / 'node.log'), env) as node:
            image_pub = peer.create_publisher(Image, '/image_raw', 10)
            info_pub = peer.create_publisher(CameraInfo, '/camera_info', 10)
            roi_pub = peer.create_publisher(RegionOfInterest, '/siamsa_tracker/init_roi', 10)
            assert _spin_until(executor, lambda: image_pub.get_subscription_count() > 0
                               and roi_pub.get_subscription_count() > 0
                               and recorder.count_publishers('/siamsa_tracker/bbox') > 0,
                               90), node.log()
            # 800x600 rgb8 frames (1.44 MB) need the shipped Fast DDS profile between processes
            images = [textured_frame(600, 800, (300 + 3 * i, 200 + 2 * i), 60, seed=i)
                      for i in range(6)]
            info = make_camera_info(700.0, 700.0, 399.5, 299.5, 800, 600)
            info_pub.publish(info)  # a camera sends one with every image
            image_pub.publish(make_image(images[0], T0, 'rgb8'))
            assert _spin_until(executor, lambda: recorder.received['status'], 30), node.log()
            roi_pub.publish(make_roi(300, 200, 60, 60))
            assert _spin_until(executor, lambda: recorder.received['bbox'], 30), node.log()
            for index in range(1, len(images)):
                info_pub.publish(info)
                image_pub.publish(make_image(images[index], T0 + index * 50_000_000, 'rgb8'))
                assert _spin_until(executor, lambda: len(recorder.received['bbox']) > index,
                                   30), node.log()
            _spin_until(executor, lambda: len(recorder.received['position']) == 6, 5)
            expected = [T0 + i * 50_000_000 for i in range(6)]
            assert recorder.stamps('bbox') == expected
            assert recorder.stamps('position') == expected, node.log()
            first = recorder.received['position'][0].point
            z = 700.0 * 0.3 / 60
            # the ROI covers pixels 300 .. 359: its centre is pixel 329.5 in K's coordinates
            assert (first.x, first.y, first.z) == ((329.5 - 399.5) * z / 700.0,
                                                   (229.5 - 299.5) * z / 700.0, z)
            assert all(np.isfinite([p.point.z for p in recorder.received['position']]))
            # SIGUSR1 prints every thread's stack (for a node that seems stuck) and no more
            node.proc.send_signal(signal.SIGUSR1)
            deadline = time.monotonic() + 10
            while 'most recent call first' not in node.log() and time.monotonic() < deadline:
                time.sleep(0.1)
            assert 'most recent call first' in node.log() and node.proc.poll() is None
            code = node.interrupt()
            log = node.log()
        assert code == 0, log
        assert 'Traceback' not in log and 'tracking from init ROI' in log
    finally:
        executor.shutdown()
        peer.destroy_node()
        recorder.destroy_node()
        rclpy.try_shutdown(context=context)


def test_siamsa_node_with_the_init_box_command_and_sigterm(ros_checkpoint, tmp_path):
    import subprocess

    from rclpy.executors import SingleThreadedExecutor

    from test.siamsa_ros.processes import siamsa_command

    command = siamsa_command('node', '--ros-args', '-p', f'checkpoint:={ros_checkpoint}', '-p',
                             'threads:=1', '-r', '__node:=tracker_b')
    context = rclpy.Context()
    rclpy.init(context=context)
    peer = Node('peer', context=context)
    recorder = Recorder(context, 'tracker_b')
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(peer)
    executor.add_node(recorder)
    try:
        with NodeProcess(command, str(tmp_path / 'node.log')) as node:
            image_pub = peer.create_publisher(Image, '/image_raw', 10)
            assert _spin_until(executor, lambda: image_pub.get_subscription_count() > 0
                               and recorder.count_publishers('/tracker_b/status') > 0, 90)
            for attempt in range(20):  # until the node's answers reach us (discovery settles)
                image_pub.publish(make_image(textured_frame(), T0 + attempt))
                if _spin_until(executor, lambda: recorder.received['status'], 0.5):
                    break
            assert recorder.received['status'], node.log()
            echo = subprocess.Popen(siamsa_command('echo', '--node', 'tracker_b', '--count', '2'),
                                    stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
            assert _spin_until(executor,
                               lambda: recorder.count_subscribers('/tracker_b/status') >= 2, 60)
            time.sleep(1.0)
            proc = subprocess.run(siamsa_command('init-box', '120,90,40,40', '--node',
                                                 'tracker_b'),
                                  capture_output=True, text=True, timeout=120)
            assert proc.returncode == 0, proc.stderr + node.log()
            assert 'first box x,y,w,h: 120.00,90.00,40.00,40.00' in proc.stdout
            image_pub.publish(make_image(textured_frame(), T0 + 1_000_000_000))
            try:
                lines = echo.communicate(timeout=60)[0]
            finally:
                echo.kill()
            assert 'tracking' in lines and 'box 120.0,90.0,40.0,40.0' in lines, lines
            assert len(lines.strip().splitlines()) == 2, lines
            node.proc.send_signal(signal.SIGTERM)
            assert node.proc.wait(timeout=30) == 0, node.log()
        assert 'Traceback' not in node.log()
    finally:
        executor.shutdown()
        peer.destroy_node()
        recorder.destroy_node()
        rclpy.try_shutdown(context=context)
