#!/usr/bin/env python3
"""Fuzz the tracking node over DDS: hostile messages on every subscription, valid frames between.

Starts ``siamsa node`` as its own process (once with ``image_transport:=raw``, once with
``compressed``, half of ``--seconds`` each), then repeats rounds until the time is up: one
generated message on each subscribed topic (``image_raw`` or ``image_raw/compressed``,
``camera_info``, ``~/init_roi``, ``~/init_box``; every field generated: encodings, steps, sizes,
data lengths, stamps, boxes, ROI, K / D / distortion models, compressed bytes), then one valid
frame whose ``~/status`` answer it waits for (lockstep). Reports messages sent per type, node
crashes (a node that exits during the run is restarted and counted), internal errors the node
logged, valid frames answered, idle and peak RSS of the node (VmRSS after start-up, VmHWM at the
end) and the node's own count of skipped inputs. Exit code 0 when nothing crashed and every
valid frame was answered, else 1.

Example (from the repository root, in the venv)::

    .venv/bin/python scripts/fuzz_node.py --seconds 600 --seed 1 --json fuzz.json
"""

import argparse
import json
import os
import re
import struct
import subprocess
import sys
import tempfile
import time

import cv2
import numpy as np

from ros_benchmark import node_pid, proc_status_kb  # scripts/ros_benchmark.py

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VALID_T0 = 1_700_000_000_000_000_000
U32 = 2 ** 32 - 1
CHANNELS = {'bgr8': 3, '8UC3': 3, 'rgb8': 3, 'bgra8': 4, '8UC4': 4, 'rgba8': 4, 'mono8': 1,
            '8UC1': 1, 'mono16': 2, '16UC1': 2, 'yuv422': 2, 'uyvy': 2, 'yuv422_yuy2': 2,
            'yuyv': 2, 'bayer_rggb8': 1, 'bayer_bggr8': 1, 'bayer_gbrg8': 1, 'bayer_grbg8': 1}
JUNK_TEXT = ['', 'xyz16', 'BGR8', '32FC1', 'rgb16', '\u00e9\u00e8', 'a' * 300, 'bgr8\x00']


class Generator:
    """Hostile messages from a seeded numpy generator (one method per subscribed type)."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.valid_stamp = VALID_T0

    # -- fields ------------------------------------------------------------------------------
    def _choice(self, options):
        return options[int(self.rng.integers(len(options)))]

    def _size(self):
        kind = self.rng.random()
        if kind < 0.6:
            return int(self.rng.integers(0, 49))
        if kind < 0.8:
            return int(self.rng.integers(4090, 4100))
        return int(self.rng.integers(0, U32, endpoint=True))

    def _stamp(self, msg):
        kind = self.rng.random()
        if kind < 0.2:
            ns = 0
        elif kind < 0.7:  # near the valid frames, so stamped inits hit the frame buffer
            ns = self.valid_stamp + int(self.rng.integers(-3, 4)) * 1_000_000
        else:
            ns = None
        if ns is None:
            msg.header.stamp.sec = int(self.rng.integers(-2 ** 31, 2 ** 31))
            msg.header.stamp.nanosec = int(self.rng.integers(0, U32, endpoint=True))
        else:
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        msg.header.frame_id = self._choice(['camera_optical_frame', '', 'x' * 200, '\u2603'])
        return msg

    def _float(self):
        kind = self.rng.random()
        if kind < 0.15:
            return self._choice([float('nan'), float('inf'), -float('inf'), 1e308, -1e308,
                                 0.0, -0.0, 1e-320, 5e-324])
        if kind < 0.5:
            return float(self.rng.normal(0, 1e6))
        return float(self.rng.uniform(-50, 400))

    # -- messages ----------------------------------------------------------------------------
    def image(self):
        """A ``sensor_msgs/Image`` with any encoding, size, step and data length."""
        from sensor_msgs.msg import Image

        encoding = (self._choice(sorted(CHANNELS)) if self.rng.random() < 0.85
                    else self._choice(JUNK_TEXT))
        height, width = self._size(), self._size()
        row = width * CHANNELS.get(encoding, 1) * (2 if encoding in ('mono16', '16UC1') else 1)
        kind = self.rng.random()
        if kind < 0.6 and row <= U32:
            step = row
        elif kind < 0.8 and row + 16 <= U32:
            step = row + int(self.rng.integers(0, 16))
        else:
            step = int(self.rng.integers(0, U32, endpoint=True))
        wanted = step * height
        kind = self.rng.random()
        size = (min(wanted, 200_000) if kind < 0.7
                else int(self.rng.integers(0, min(wanted, 200_000) + 2)))
        msg = Image(height=height, width=width, encoding=encoding, step=step,
                    is_bigendian=int(self.rng.integers(0, 256)), data=self.rng.bytes(size))
        return self._stamp(msg)

    def compressed(self):
        """A ``sensor_msgs/CompressedImage``: valid, mutated, truncated, forged or random bytes."""
        from sensor_msgs.msg import CompressedImage

        kind = self._choice(['valid', 'mutated', 'truncated', 'random', 'forged'])
        if kind == 'forged':
            data = forged_header(self._choice(['png', 'bmp', 'jpeg']),
                                 int(self.rng.integers(0, 70000)),
                                 int(self.rng.integers(0, 70000)))
        elif kind == 'random':
            data = self.rng.bytes(int(self.rng.integers(0, 4000)))
        else:
            shape = (int(self.rng.integers(1, 64)), int(self.rng.integers(1, 64)), 3)
            pixels = self.rng.integers(0, 256, shape, dtype=np.uint8)
            ext = self._choice(['.jpg', '.png', '.bmp', '.webp', '.ppm', '.tiff'])
            data = bytearray(cv2.imencode(ext, pixels)[1].tobytes())
            if kind == 'mutated':
                for _ in range(int(self.rng.integers(1, 9))):
                    data[int(self.rng.integers(len(data)))] = int(self.rng.integers(256))
            elif kind == 'truncated':
                data = data[:int(self.rng.integers(0, len(data) + 1))]
            data = bytes(data)
        fmt = self._choice(['jpeg', 'png', 'rgb8; jpeg compressed bgr8',
                            '16UC1; compressedDepth png', *JUNK_TEXT])
        return self._stamp(CompressedImage(format=fmt, data=data))

    def camera_info(self):
        """A ``sensor_msgs/CameraInfo`` with any K, D, distortion model and size."""
        from sensor_msgs.msg import CameraInfo

        k = [300.0, 0.0, 160.0, 0.0, 300.0, 120.0, 0.0, 0.0, 1.0]
        if self.rng.random() < 0.3:
            k = [self._float() for _ in range(9)]
        else:
            for _ in range(int(self.rng.integers(0, 4))):
                k[int(self.rng.integers(9))] = self._float()
        terms = int(self.rng.integers(0, 15))
        d = [float(v) for v in self.rng.normal(0, 0.1, terms)]
        if terms and self.rng.random() < 0.3:
            d[int(self.rng.integers(terms))] = self._float()
        msg = CameraInfo(width=self._size(), height=self._size(),
                         distortion_model=self._choice(['plumb_bob', 'rational_polynomial',
                                                        'equidistant', *JUNK_TEXT]))
        msg.k, msg.d = k, d
        return self._stamp(msg)

    def roi(self):
        """A ``sensor_msgs/RegionOfInterest`` with any offsets and size (uint32)."""
        from sensor_msgs.msg import RegionOfInterest

        small = self.rng.random() < 0.6
        values = [int(self.rng.integers(0, 400)) if small else self._size() for _ in range(4)]
        return RegionOfInterest(x_offset=values[0], y_offset=values[1], width=values[2],
                                height=values[3], do_rectify=bool(self.rng.random() < 0.5))

    def polygon(self):
        """A ``geometry_msgs/PolygonStamped`` of 0 .. 8 float32 points (NaN, inf, huge)."""
        from geometry_msgs.msg import Point32, PolygonStamped

        limit = 3.4e38

        def value():
            v = self._float()
            return v if not np.isfinite(v) or abs(v) < limit else float(np.sign(v) * limit)

        msg = PolygonStamped()
        msg.polygon.points = [Point32(x=value(), y=value(), z=value())
                              for _ in range(int(self.rng.integers(0, 9)))]
        return self._stamp(msg)


def forged_header(kind, width, height):
    """The start of a PNG / BMP / JPEG file whose header claims ``width x height`` px."""
    if kind == 'png':
        return (b'\x89PNG\r\n\x1a\n' + struct.pack('>I', 13) + b'IHDR'
                + struct.pack('>IIBBBBB', width, height, 8, 2, 0, 0, 0) + b'\x00' * 8)
    if kind == 'bmp':
        return b'BM' + b'\x00' * 16 + struct.pack('<ii', width, -height) + b'\x00' * 40
    return (b'\xff\xd8\xff\xc0\x00\x11\x08' + struct.pack('>HH', height & 0xFFFF, width & 0xFFFF)
            + b'\x03\x01\x22\x00\x02\x11\x01\x03\x11\x01\xff\xd9')


class Peer:
    """Publishers on every subscription of the node, and the status answers by stamp."""

    def __init__(self, context, node_name, transport):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PolygonStamped
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import CameraInfo, CompressedImage, Image, RegionOfInterest

        from siamsa_ros.conversions import stamp_to_ns
        from siamsa_ros.node import INIT_QOS, OUTPUT_QOS

        self.node = Node('fuzz_peer', context=context)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        sensor = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
        image_type, image_topic = ((CompressedImage, '/image_raw/compressed')
                                   if transport == 'compressed' else (Image, '/image_raw'))
        self.publishers = {
            'image': self.node.create_publisher(image_type, image_topic, sensor),
            'camera_info': self.node.create_publisher(CameraInfo, '/camera_info', sensor),
            'init_roi': self.node.create_publisher(RegionOfInterest,
                                                   f'/{node_name}/init_roi', INIT_QOS),
            'init_box': self.node.create_publisher(PolygonStamped, f'/{node_name}/init_box',
                                                   INIT_QOS)}
        self.answered = set()
        self.node.create_subscription(
            DiagnosticArray, f'/{node_name}/status',
            lambda msg: self.answered.add(stamp_to_ns(msg.header.stamp)), OUTPUT_QOS)
        self.status_topic = f'/{node_name}/status'

    def spin_until(self, condition, timeout_s):
        """Spin until ``condition()`` or the deadline; return whether it held."""
        deadline = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.005)
        return True

    def connected(self):
        """Whether the node subscribes to every topic and publishes its status."""
        return (all(p.get_subscription_count() > 0 for p in self.publishers.values())
                and self.node.count_publishers(self.status_topic) > 0)

    def close(self):
        """Destroy the peer node."""
        self.executor.shutdown()
        self.node.destroy_node()


def start_node(command, log_path):
    """Start the node process with its output in ``log_path``."""
    log = open(log_path, 'a', encoding='utf-8')
    proc = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL)
    return proc, log


def run_phase(transport, seconds, seed, args, work):
    """Fuzz one node process for ``seconds``; return the phase's figures."""
    import rclpy
    from sensor_msgs.msg import CompressedImage

    node_name = f'fuzz_target_{transport}'
    command = [os.path.join(os.path.dirname(sys.executable), 'siamsa'), 'node', '--ros-args',
               '-r', f'__node:={node_name}', '-p', f'threads:={args.threads}', '-p',
               f'image_transport:={transport}', '-p', 'image_qos:=reliable', '-p',
               'object_width_m:=0.3', '-p', 'log_throttle_s:=5.0']
    if args.checkpoint:
        command += ['-p', f'checkpoint:={os.path.abspath(args.checkpoint)}']
    log_path = os.path.join(work, f'node_{transport}.log')
    context = rclpy.Context()
    rclpy.init(context=context)
    peer = Peer(context, node_name, transport)
    gen = Generator(seed)
    make = {'image': gen.compressed if transport == 'compressed' else gen.image,
            'camera_info': gen.camera_info, 'init_roi': gen.roi, 'init_box': gen.polygon}
    sent = {kind: 0 for kind in make}
    figures = {'transport': transport, 'crashes': 0, 'crash_logs': [], 'valid_sent': 0,
               'valid_answered': 0, 'unanswered_stamps': []}
    valid = textured_frame()
    jpeg = cv2.imencode('.jpg', valid)[1].tobytes()
    proc, log = start_node(command, log_path)
    try:
        if not peer.spin_until(lambda: peer.connected() or proc.poll() is not None,
                               args.start_timeout) or proc.poll() is not None:
            raise RuntimeError(f'node did not come up in {args.start_timeout} s:\n'
                               + open(log_path, encoding='utf-8').read()[-3000:])
        pid = node_pid(proc.pid)
        peer.publishers['camera_info'].publish(camera_info_msg())

        def send_valid():
            gen.valid_stamp += 1_000_000
            stamp = gen.valid_stamp
            if transport == 'compressed':
                msg = CompressedImage(format='jpeg', data=jpeg)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
            else:
                msg = valid_image_msg(valid, stamp)
            peer.publishers['image'].publish(msg)
            figures['valid_sent'] += 1
            if peer.spin_until(lambda: stamp in peer.answered or proc.poll() is not None,
                               args.answer_timeout) and stamp in peer.answered:
                figures['valid_answered'] += 1
                peer.answered.discard(stamp)
                return True
            figures['unanswered_stamps'].append(stamp)
            return False

        send_valid()
        figures['rss_idle_mb'] = proc_status_kb(pid, 'VmRSS') / 1024
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if args.per_type and min(sent.values()) >= args.per_type:
                break
            for kind, generate in make.items():
                peer.publishers[kind].publish(generate())
                sent[kind] += 1
            send_valid()
            if proc.poll() is not None:  # a crash: count it, keep its log, start again
                figures['crashes'] += 1
                log.close()
                figures['crash_logs'].append(open(log_path, encoding='utf-8').read()[-3000:])
                proc, log = start_node(command, log_path)
                peer.spin_until(peer.connected, args.start_timeout)
                pid = node_pid(proc.pid)
        figures['rss_peak_mb'] = proc_status_kb(pid, 'VmHWM') / 1024
        figures['rss_end_mb'] = proc_status_kb(pid, 'VmRSS') / 1024
    finally:
        if proc.poll() is None:
            proc.send_signal(2)
            try:
                figures['exit_code'] = proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                figures['exit_code'] = proc.wait()
        else:
            figures['exit_code'] = proc.returncode
        log.close()
        peer.close()
        rclpy.try_shutdown(context=context)
    text = open(log_path, encoding='utf-8').read()
    skipped = re.findall(r'skipped inputs: (.*)', text)
    figures['node_skipped'] = dict(item.split('=') for item in skipped[-1].split(', ')
                                   ) if skipped and skipped[-1] != 'none' else {}
    figures['internal_errors'] = int(figures['node_skipped'].get('internal', 0))
    figures['tracebacks_in_log'] = text.count('Traceback')
    if figures['tracebacks_in_log'] or figures['exit_code'] != 0:
        start = max(0, text.find('Traceback') - 500)
        figures['log_excerpt'] = text[start:start + 4000] if 'Traceback' in text else text[-4000:]
    figures['sent'] = sent
    figures['unanswered'] = figures['valid_sent'] - figures['valid_answered']
    return figures


def camera_info_msg():
    """A valid ``CameraInfo`` for the 320x240 valid frames (no distortion)."""
    from sensor_msgs.msg import CameraInfo

    msg = CameraInfo(width=320, height=240, distortion_model='plumb_bob')
    msg.k = [300.0, 0.0, 159.5, 0.0, 300.0, 119.5, 0.0, 0.0, 1.0]
    msg.d = [0.0] * 5
    return msg


def valid_image_msg(image_bgr, stamp_ns):
    """A ``bgr8`` ``sensor_msgs/Image`` of ``image_bgr`` stamped ``stamp_ns``."""
    from sensor_msgs.msg import Image

    msg = Image(height=image_bgr.shape[0], width=image_bgr.shape[1], encoding='bgr8',
                step=image_bgr.shape[1] * 3, data=image_bgr.tobytes())
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.header.frame_id = 'camera_optical_frame'
    return msg


def textured_frame(height=240, width=320, seed=0):
    """A seeded noise background with a bright square target, ``(H, W, 3)`` uint8 BGR."""
    rng = np.random.default_rng(seed)
    image = rng.integers(0, 80, size=(height, width, 3), dtype=np.uint8)
    image[90:130, 120:160] = (40, 200, 240)
    return image


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--seconds', type=float, default=60.0,
                        help='total fuzzing time, split between the raw and compressed node')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument('--transport', choices=('both', 'raw', 'compressed'), default='both')
    parser.add_argument('--per-type', type=int, default=0,
                        help='stop a phase once every type got this many messages (0: time only)')
    parser.add_argument('--checkpoint', help='default: the default model')
    parser.add_argument('--threads', type=int, default=1, help='torch threads of the node')
    parser.add_argument('--answer-timeout', type=float, default=10.0,
                        help='seconds to wait for the answer to a valid frame')
    parser.add_argument('--start-timeout', type=float, default=90.0)
    parser.add_argument('--json', help='write the summary here')
    args = parser.parse_args()
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(100 + os.getpid() % 50))
    os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                          os.path.join(REPO, 'config', 'fastdds_large_images.xml'))
    transports = ['raw', 'compressed'] if args.transport == 'both' else [args.transport]
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix='siamsa_fuzz_') as work:
        phases = [run_phase(t, args.seconds / len(transports), args.seed + i, args, work)
                  for i, t in enumerate(transports)]
    summary = {'seed': args.seed, 'seconds': round(time.perf_counter() - started, 1),
               'phases': phases,
               'sent': {kind: sum(p['sent'].get(kind, 0) for p in phases)
                        for kind in ('camera_info', 'init_roi', 'init_box')},
               'crashes': sum(p['crashes'] for p in phases),
               'internal_errors': sum(p['internal_errors'] for p in phases),
               'valid_sent': sum(p['valid_sent'] for p in phases),
               'valid_answered': sum(p['valid_answered'] for p in phases),
               'rss_idle_mb': max(p.get('rss_idle_mb', 0) for p in phases),
               'rss_peak_mb': max(p.get('rss_peak_mb', 0) for p in phases)}
    for phase in phases:
        name = 'compressed_image' if phase['transport'] == 'compressed' else 'image'
        summary['sent'][name] = phase['sent']['image']
    summary['unanswered'] = summary['valid_sent'] - summary['valid_answered']
    text = json.dumps(summary, indent=2)
    print(text)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as handle:
            handle.write(text + '\n')
    return 0 if summary['crashes'] == 0 and summary['unanswered'] == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
