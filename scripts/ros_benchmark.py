#!/usr/bin/env python3
"""Benchmark the node as a process: latency at a camera rate, and a memory soak.

Writes a synthetic approach bag (a textured target moving and growing over a textured
background, JPEG ``CompressedImage`` or raw ``Image``), starts ``siamsa node`` as its own process,
replays the bag into it with ``siamsa_ros.bag.replay`` and reports frames answered, end-to-end
latency, the node-reported tracker step, the node's overhead (end to end minus step) and the
node's resident memory (VmRSS) at the start and the end.

Examples (from the repository root, in the venv)::

    # 1,000 frames of 800x600 at 10 Hz, real time
    .venv/bin/python scripts/ros_benchmark.py --frames 1000 --size 800x600 --rate-hz 10
    # soak: 20,000 frames (1,000-frame bag played 20 times), as fast as the node answers
    .venv/bin/python scripts/ros_benchmark.py --frames 1000 --size 800x600 --loop 20 --lockstep

Without ``--checkpoint`` the bundled default model is used (a checkout without it: a seeded
UNTRAINED width-0.25 model; timings of the pipeline and a small network, not of the paper-size
model).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time

import cv2
import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


# Helpers shared with scripts/fuzz_node.py (both start the node as a process and watch it).
def proc_status_kb(pid, field):
    """A ``/proc/<pid>/status`` field (``VmRSS``, ``VmHWM``) in kB; None when it is missing or
    the process is gone."""
    try:
        with open(f'/proc/{pid}/status', encoding='ascii') as handle:
            for line in handle:
                if line.startswith(field + ':'):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def node_pid(pid, timeout_s=10.0):
    """The process that runs the node: the ROS wheels re-execute Python once at start-up, so it
    is ``pid``'s first child, or ``pid`` itself when that already runs ``siamsa`` (or is gone)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with open(f'/proc/{pid}/task/{pid}/children', encoding='ascii') as handle:
                children = handle.read().split()
            if children:
                return int(children[0])
            with open(f'/proc/{pid}/cmdline', 'rb') as handle:
                if b'siamsa' in handle.read():
                    return pid
        except OSError:
            return pid
        time.sleep(0.05)
    return pid


def synthetic_frames(count, width, height, seed=0):
    """Yield ``(image_bgr, box_xywh)``: a textured target on a Lissajous path, growing 2x."""
    rng = np.random.default_rng(seed)
    background = cv2.resize(rng.integers(0, 255, (height // 8, width // 8, 3), np.uint8),
                            (width, height), interpolation=cv2.INTER_CUBIC)
    texture = rng.integers(0, 255, (64, 64, 3), np.uint8)
    texture[16:48, 16:48] = (30, 200, 250)
    for index in range(count):
        t = index / max(1, count - 1)
        size = int(round(40 + 40 * t))
        cx = width / 2 + 0.3 * width * np.sin(2 * np.pi * 3 * t)
        cy = height / 2 + 0.3 * height * np.sin(2 * np.pi * 2 * t)
        x, y = int(round(cx - size / 2)), int(round(cy - size / 2))
        image = background.copy()
        image[y:y + size, x:x + size] = cv2.resize(texture, (size, size))
        yield image, (float(x), float(y), float(size), float(size))


def write_bag(path, frames, width, height, rate_hz, raw):
    """Write the synthetic sequence as a bag with the topics of ``siamsa bag from-sequence``."""
    from sensor_msgs.msg import CompressedImage, Image

    from siamsa_ros import bag
    from siamsa_ros.conversions import bgr_to_image_fields

    writer = bag.BagWriter(path)
    intrinsics = bag.default_intrinsics(width, height)
    for index, (image, box) in enumerate(synthetic_frames(frames, width, height)):
        stamp = bag.START_STAMP_NS + round(index * 1e9 / rate_hz)
        if raw:
            msg = Image(**bgr_to_image_fields(image))
            topic, msgtype = bag.IMAGE_TOPIC, 'sensor_msgs/msg/Image'
        else:
            msg = CompressedImage(format='jpeg',
                                  data=cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY,
                                                                    90])[1].tobytes())
            topic, msgtype = bag.COMPRESSED_TOPIC, 'sensor_msgs/msg/CompressedImage'
        bag.set_stamp(msg.header, stamp)
        writer.write(topic, msgtype, stamp, msg)
        writer.write(bag.CAMERA_INFO_TOPIC, 'sensor_msgs/msg/CameraInfo', stamp,
                     bag.camera_info_msg(width, height, intrinsics, stamp))
        if index == 0:
            writer.write(bag.init_topic(), 'geometry_msgs/msg/PolygonStamped', stamp,
                         bag.box_polygon(box, stamp))
        writer.write(bag.GROUND_TRUTH_TOPIC, 'geometry_msgs/msg/PolygonStamped', stamp,
                     bag.box_polygon(box, stamp))
    writer.close()


def rss_mb(pid):
    """Resident memory of a process, MB (VmRSS); NaN when it is gone."""
    kb = proc_status_kb(pid, 'VmRSS')
    return float('nan') if kb is None else kb / 1024


def make_checkpoint(folder):
    """A converted random width-0.25 iros22 checkpoint (UNTRAINED)."""
    import torch

    from siamsa_core import ModelConfig
    from siamsa_core.network.checkpoint import convert_release_checkpoint, to_release_state_dict
    from siamsa_core.network.random_model import build_random_model

    release = os.path.join(folder, 'model.pth')
    model = build_random_model(ModelConfig.preset('iros22', 0.25), seed=5)
    torch.save({'state_dict': to_release_state_dict(model)}, release)
    out = os.path.join(folder, 'model.pt')
    convert_release_checkpoint(release, out, 'iros22')
    return out


def main():
    """Run the benchmark and print a JSON summary."""
    from siamsa_core.config import BACKEND_PRECISIONS, PRECISION_CHOICES, TRACKER_KINDS

    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--frames', type=int, default=1000)
    parser.add_argument('--size', default='800x600', help='WxH px')
    parser.add_argument('--rate-hz', type=float, default=10.0, help='camera rate of the bag')
    parser.add_argument('--lockstep', action='store_true', help='lockstep instead of real time')
    parser.add_argument('--loop', type=int, default=1, help='play the bag N times')
    parser.add_argument('--raw', action='store_true', help='raw bgr8 Image instead of JPEG')
    parser.add_argument('--checkpoint', help='default: the default model ($SIAMSA_DEFAULT_WEIGHTS '
                        'or the bundled one), else an UNTRAINED width-0.25 model')
    parser.add_argument('--threads', type=int, default=1, help='torch threads of the node')
    parser.add_argument('--backend', default='torch', choices=tuple(BACKEND_PRECISIONS))
    parser.add_argument('--precision', default='fp32', choices=PRECISION_CHOICES)
    parser.add_argument('--onnx-dir', help='graphs from siamsa export (int8 needs one)')
    parser.add_argument('--qos', default='sensor_data', choices=('sensor_data', 'reliable'))
    parser.add_argument('--json', help='write the summary here')
    parser.add_argument('--tracker-kind', default='siamsa', choices=TRACKER_KINDS,
                        help='the node\'s tracker_kind (xcorr: the training-free correlation '
                        'tracker; --backend is then its features\' runtime, no checkpoint)')
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.lower().split('x'))
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(150 + os.getpid() % 50))
    os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                          os.path.join(REPO, 'config', 'fastdds_large_images.xml'))
    from siamsa_ros.bag import replay

    with tempfile.TemporaryDirectory(prefix='siamsa_bench_') as work:
        bag_path = os.path.join(work, 'bench_bag')
        started = time.perf_counter()
        write_bag(bag_path, args.frames, width, height, args.rate_hz, args.raw)
        kind = 'raw' if args.raw else 'jpeg'
        print(f'bag: {args.frames} frames {width}x{height} at {args.rate_hz:g} Hz ({kind}) '
              f'written in {time.perf_counter() - started:.1f} s', flush=True)
        from siamsa_core.network.checkpoint import default_checkpoint
        from siamsa_core.errors import ConfigError

        checkpoint, untrained = args.checkpoint, False
        if not checkpoint and args.tracker_kind == 'siamsa':
            try:
                checkpoint = default_checkpoint()
            except ConfigError:  # no default model installed: speed needs no trained weights
                checkpoint, untrained = make_checkpoint(work), True
        model = (['-p', f'checkpoint:={checkpoint}', '-p', f'precision:={args.precision}']
                 if args.tracker_kind == 'siamsa' else ['-p', 'tracker_kind:=xcorr'])
        command = [os.path.join(os.path.dirname(sys.executable), 'siamsa'), 'node',
                   '--ros-args', *model, '-p',
                   f'threads:={args.threads}', '-p', f'image_qos:={args.qos}', '-p',
                   f'backend:={args.backend}', '-p',
                   'object_width_m:=0.3', '-p',
                   f'image_transport:={"raw" if args.raw else "compressed"}']
        if args.onnx_dir:
            command += ['-p', f'onnx_dir:={os.path.abspath(args.onnx_dir)}']
        log = open(os.path.join(work, 'node.log'), 'w', encoding='utf-8')
        node = subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
        samples = []
        stop = threading.Event()

        def sample():
            pid = node_pid(node.pid)
            while not stop.is_set() and node.poll() is None:
                samples.append((time.perf_counter(), rss_mb(pid)))
                stop.wait(1.0)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        replay_started = time.perf_counter()
        try:
            result = replay(bag_path, rate=None if args.lockstep else 1.0,
                            lockstep=args.lockstep, allow_missing=True, loops=args.loop,
                            grace_s=5.0, log=lambda text: print(text, flush=True))
            rss_end = rss_mb(node_pid(node.pid))
        finally:
            stop.set()
            node.send_signal(2)
            code = node.wait(timeout=60)
            log.close()
        summary = result.summary()
        summary.pop('missing')
        tracked = [s for _, s in samples]
        # "start": 10 s into the replay (model loaded, first frames through, buffers allocated)
        before = [s for t, s in samples if t < replay_started]
        first = next((s for t, s in samples if t >= replay_started + 10), float('nan'))
        every = max(1, len(tracked) // 20)
        summary.update({'frames_per_pass': args.frames, 'passes': args.loop,
                        'size': args.size, 'rate_hz': None if args.lockstep else args.rate_hz,
                        'transport': 'raw' if args.raw else 'compressed', 'qos': args.qos,
                        'node_threads': args.threads, 'node_exit_code': code,
                        'backend': args.backend, 'precision': args.precision,
                        'rss_mb_loaded': before[-1] if before else None,
                        'rss_mb_start': first, 'rss_mb_end': rss_end,
                        'rss_mb_series': [round(v, 1) for v in tracked[::every]],
                        'rss_mb_max': max(tracked) if tracked else None,
                        'tracker_kind': args.tracker_kind,
                        'model': ('xcorr (no trained weights)' if args.tracker_kind == 'xcorr'
                                  else 'UNTRAINED iros22 w0.25' if untrained else checkpoint)})
        text = json.dumps(summary, indent=2)
        print(text)
        if args.json:
            with open(args.json, 'w', encoding='utf-8') as handle:
                handle.write(text + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
