#!/usr/bin/env python3
"""The console's cost: image published -> drawn in the browser (p50 / p90), and the tracker's
step p50 without the console, with the console server only, and with the console + a headless
Chromium showing the page, all in one run.

A camera publishes 800x600 bgr8 frames at ``--rate`` Hz (stamps = the wall clock); the
tracker (``siamsa node``, the bundled model, 1 thread) tracks a target started with an init
ROI; the four phases alternate (``--rounds`` each, ``--phase-s`` seconds each, the first
``--warmup-s`` of every phase dropped; odd rounds in reverse order, so that the figures paired
by round cancel a drift within a round):

- ``without``: no console process;
- ``idle``: the console running with no viewer (it subscribes to the camera only while a page
  is connected, so it receives no image);
- ``server``: the console with one viewer that is not a browser: a WebSocket client in this
  script that receives every image and acks it as the page does, without decoding or drawing
  (what the robot carries when the browser runs on the ground station);
- ``browser``: the console and headless Chromium showing the page, both on this machine.

The latency is measured in the page: ``Date.now()`` after the image is drawn on the canvas
minus the image's stamp (one machine, one clock); in the ``server`` phase the client's receive
time minus the stamp. The step is the tracker's own ``step_ms`` on ``~/status``.
``--console-args`` passes ``-p`` settings to the console (``max_fps:=15 max_width_px:=0``:
the settings before issue 36's second round). ``--compressed``: the camera also publishes
JPEG on ``image_raw/compressed`` while it has a subscriber (as image_transport's compressed
plugin) and the console reads that (``image_transport:=compressed``); the tracker stays on the
raw topic.

    .venv/bin/python scripts/console_benchmark.py [--rate 10] [--phase-s 20] [--rounds 2]
        [--console-args "max_fps:=15 max_width_px:=0"] [--compressed]
    .venv/bin/python scripts/console_benchmark.py --stages [--repeat 50]   # per-image stages
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', '87')
os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'config',
    'fastdds_large_images.xml'))

from scripts.click_proposal_report import cpu_name  # noqa: E402
from test.siamsa_ros.browser import chromium_page, chromium_problem  # noqa: E402
from test.siamsa_ros.console_rig import TARGET_SIZE_PX, RosSide, start_console  # noqa: E402
from test.siamsa_ros.processes import NodeProcess, siamsa_command  # noqa: E402


def cpu_s(pid):
    """User + system CPU seconds of one process (0 when it is gone)."""
    try:
        with open(f'/proc/{pid}/stat', encoding='ascii') as handle:
            fields = handle.read().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')
    except (OSError, IndexError, ValueError):
        return 0.0


def process_tree(pid):
    """``pid`` and all its descendants (from /proc)."""
    children = {}
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                with open(f'/proc/{entry}/stat', encoding='ascii') as handle:
                    parent = int(handle.read().rsplit(')', 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(parent, []).append(int(entry))
    found, todo = [], [pid]
    while todo:
        current = todo.pop()
        found.append(current)
        todo += children.get(current, [])
    return found


def percentile(values, q):
    """The ``q``-th percentile of ``values`` (nan when empty)."""
    return float(np.percentile(values, q)) if len(values) else float('nan')


class SocketViewer:
    """A WebSocket viewer in a thread: receives the console's images and acks each (no decode,
    no drawing); ``latencies_ms``: receive time minus the image's stamp."""

    def __init__(self, url: str) -> None:
        import threading

        self.url = url.rstrip('/') + '/ws'
        self.latencies_ms, self.received = [], 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name='viewer')

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(timeout=10)

    def _run(self) -> None:
        import asyncio
        import json
        import struct

        import aiohttp

        async def view() -> None:
            async with aiohttp.ClientSession() as session:
                async with session.ws_connect(self.url) as socket:
                    while not self._stop.is_set():
                        try:
                            message = await socket.receive(timeout=0.5)
                        except asyncio.TimeoutError:
                            continue
                        if message.type == aiohttp.WSMsgType.BINARY:
                            length = struct.unpack('>I', message.data[:4])[0]
                            header = json.loads(message.data[4:4 + length])
                            self.latencies_ms.append(time.time_ns() / 1e6
                                                     - int(header['stamp_ns']) / 1e6)
                            self.received += 1
                            await socket.send_str('{"type": "ack"}')
                        elif message.type in (aiohttp.WSMsgType.CLOSED,
                                              aiohttp.WSMsgType.ERROR):
                            return
        asyncio.run(view())


PHASES = ('without', 'idle', 'server', 'browser')


def paired_change(without, phase):
    """``(mean, standard error, per round)`` of each round's step p50 change in %, that
    round's phase against the same round's "without" (rounds with no steps dropped); None
    with fewer than two rounds. Pairing by round takes out a load that drifts between rounds."""
    each = [100.0 * (np.median(b) - np.median(a)) / np.median(a)
            for a, b in zip(without, phase) if len(a) and len(b)]
    if len(each) < 2:
        return None
    return float(np.mean(each)), float(np.std(each, ddof=1) / np.sqrt(len(each))), each


def median_ms(function, repeat: int) -> float:
    """Median wall time of ``function()`` over ``repeat`` calls, ms."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append((time.perf_counter() - start) * 1e3)
    return float(np.median(times))


def stages(repeat: int) -> int:
    """What one camera image costs the console process, stage by stage (ms, median of
    ``repeat``): DDS deserialisation into ``sensor_msgs/Image`` (rclpy), the numpy view, the
    display shrink (``display_image``) and JPEG encoding, at full size and shrunk; OpenCV on 1
    thread."""
    import cv2
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import Image

    from siamsa_ros.console.bridge import display_image
    from siamsa_ros.conversions import image_to_bgr
    from test.siamsa_ros.console_rig import camera_frame
    from test.siamsa_ros.rostest_utils import make_image

    cv2.setNumThreads(1)
    rng = np.random.default_rng(0)
    noise = rng.normal(0.0, 1.0, size=(600, 800, 3)).astype(np.float32)
    blurred = cv2.GaussianBlur(noise, (0, 0), 12)
    background = np.clip(60 + blurred * (25 / blurred.std()), 0, 255).astype(np.uint8)
    image = camera_frame(1.0, background)
    serialized = serialize_message(make_image(image, 1))
    message = deserialize_message(serialized, Image)
    small = display_image(image, 640)
    quality = [cv2.IMWRITE_JPEG_QUALITY, 80]
    rows = [
        ('deserialise sensor_msgs/Image (rclpy)',
         lambda: deserialize_message(serialized, Image)),
        ('image_to_bgr (numpy view)', lambda: image_to_bgr(message)),
        ('display_image 800 -> 400 (whole factor, INTER_AREA)',
         lambda: display_image(image, 640)),
        ('cv2.resize 800 -> 640 (INTER_AREA, not used)',
         lambda: cv2.resize(image, (640, 480), interpolation=cv2.INTER_AREA)),
        ('JPEG q80 800x600', lambda: cv2.imencode('.jpg', image, quality)),
        (f'JPEG q80 {small.shape[1]}x{small.shape[0]}', lambda: cv2.imencode('.jpg', small,
                                                                             quality)),
    ]
    print(f'CPU: {cpu_name()} ({os.cpu_count()} cores visible; load average '
          f'{os.getloadavg()[0]:.1f}); median of {repeat}')
    for name, function in rows:
        print(f'{median_ms(function, repeat):7.2f} ms  {name}')
    print(f'JPEG bytes: {len(cv2.imencode(".jpg", image, quality)[1])} at 800x600, '
          f'{len(cv2.imencode(".jpg", small, quality)[1])} at {small.shape[1]}x{small.shape[0]}')
    return 0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=10.0)
    parser.add_argument('--phase-s', type=float, default=20.0)
    parser.add_argument('--warmup-s', type=float, default=3.0)
    parser.add_argument('--rounds', type=int, default=2)
    parser.add_argument('--console-args', default='',
                        help='console parameters, e.g. "max_fps:=15 max_width_px:=0"')
    parser.add_argument('--compressed', action='store_true',
                        help='the camera also publishes JPEG on image_raw/compressed (while '
                        'subscribed) and the console reads that (image_transport:=compressed); '
                        'the tracker keeps the raw topic')
    parser.add_argument('--stages', action='store_true',
                        help='only time the console\'s per-image stages (no ROS graph)')
    parser.add_argument('--repeat', type=int, default=50, help='--stages: calls per stage')
    args = parser.parse_args()
    if args.stages:
        return stages(args.repeat)
    problem = chromium_problem()
    if problem:
        print(f'error: {problem}', file=sys.stderr)
        return 2
    from sensor_msgs.msg import RegionOfInterest

    load_before = os.getloadavg()
    work = tempfile.mkdtemp(prefix='console_bench_')
    ros = RosSide(rate_hz=args.rate, compressed=args.compressed)
    steps = {phase: [] for phase in PHASES}
    round_steps = {phase: [] for phase in PHASES}  # each round's steps, for paired figures
    latencies = {'server': [], 'browser': []}
    shown = {'server': [0, 0], 'browser': [0, 0]}  # images drawn / received, published
    cpu = {phase: {'console': 0.0, 'browser': 0.0, 'seconds': 0.0} for phase in PHASES[1:]}
    console_params = ['-p', 'image_transport:=compressed'] if args.compressed else []
    for item in args.console_args.split():
        console_params += ['-p', item]
    try:
        tracker_cmd = siamsa_command('node', '--ros-args', '-p', 'threads:=1')
        with NodeProcess(tracker_cmd, os.path.join(work, 'tracker.log')) as tracker:
            roi_pub = ros.node.create_publisher(RegionOfInterest, '/siamsa_tracker/init_roi', 1)
            ros.camera.start()
            if not ros.wait_for(lambda: ros.recorder.latest() == 'idle', 120):
                print('the tracker did not answer:\n' + tracker.log(), file=sys.stderr)
                return 1
            x, y = ros.camera.current_target_xy()
            roi_pub.publish(RegionOfInterest(x_offset=x, y_offset=y, width=TARGET_SIZE_PX,
                                             height=TARGET_SIZE_PX))
            if not ros.wait_for(lambda: ros.recorder.latest() not in (None, 'idle'), 30):
                print('tracking did not start:\n' + tracker.log(), file=sys.stderr)
                return 1

            def collect(phase, console_pid=None):
                ros.wait_for(lambda: False, args.warmup_s)
                first = len(ros.recorder.statuses)
                if console_pid is not None:
                    mine = process_tree(os.getpid())
                    consoles = process_tree(console_pid)
                    browsers = [p for p in mine if p != os.getpid() and p not in consoles]
                    before = ([cpu_s(p) for p in consoles], [cpu_s(p) for p in browsers])
                    start = time.monotonic()
                ros.wait_for(lambda: False, args.phase_s)
                taken = [s for _, s in ros.recorder.statuses[first:] if s > 0]
                steps[phase] += taken
                round_steps[phase].append(taken)
                if console_pid is not None:
                    cpu[phase]['seconds'] += time.monotonic() - start
                    cpu[phase]['console'] += sum(cpu_s(p) for p in consoles) - sum(before[0])
                    cpu[phase]['browser'] += sum(cpu_s(p) for p in browsers) - sum(before[1])

            def run_phase(phase):
                if phase == 'without':
                    collect(phase)
                    return
                console_cmd = siamsa_command('console', '--ros-args', '-p', 'port:=0',
                                             *console_params)
                console, url = start_console(console_cmd,
                                             os.path.join(work, 'console.log'), None)
                with console:
                    if phase == 'idle':
                        collect(phase, console.proc.pid)
                    elif phase == 'server':
                        with SocketViewer(url) as viewer:
                            ros.wait_for(lambda: viewer.received > 0, 30)
                            sent_before, got_before = ros.camera.sent, viewer.received
                            del viewer.latencies_ms[:]
                            collect(phase, console.proc.pid)
                            latencies[phase] += viewer.latencies_ms
                            shown[phase][0] += viewer.received - got_before
                            shown[phase][1] += ros.camera.sent - sent_before
                    else:
                        with chromium_page(os.path.join(work, 'profile')) as page:
                            page.goto(url)
                            ros.wait_for(
                                lambda: page.evaluate('window.siamsaConsole.drawn') > 0, 30)
                            sent_before = ros.camera.sent
                            page.evaluate('window.siamsaConsole.latencies.length = 0; '
                                          'window.siamsaConsole.drawn = 0')
                            collect(phase, console.proc.pid)
                            latencies[phase] += page.evaluate(
                                'window.siamsaConsole.latencies')
                            shown[phase][0] += page.evaluate('window.siamsaConsole.drawn')
                            shown[phase][1] += ros.camera.sent - sent_before
                    console.interrupt()

            # Odd rounds run the phases in reverse (ABBA): a drift within a round (load,
            # the scene) then cancels in the round-paired figures.
            for index in range(args.rounds):
                for phase in (PHASES if index % 2 == 0 else PHASES[::-1]):
                    run_phase(phase)
            statuses = [s for s, _ in ros.recorder.statuses]
            ros.camera.stop()
            tracker.interrupt()
    finally:
        ros.close()
    load_after = os.getloadavg()
    print(f'CPU: {cpu_name()} ({os.cpu_count()} cores visible, shared with other work; load '
          f'average {load_before[0]:.1f} before, {load_after[0]:.1f} after)')
    print(f'camera: 800x600 bgr8 at {args.rate:g} Hz; {args.rounds} rounds of '
          f'{args.phase_s:g} s per phase (+{args.warmup_s:g} s warm-up dropped); console '
          f'parameters: {args.console_args or "defaults"}'
          + (', image_transport:=compressed' if args.compressed else ''))
    if args.compressed:
        encoded = max(ros.camera.encoded, 1)
        print(f'camera: JPEG for image_raw/compressed {1000 * ros.camera.encode_s / encoded:.2f} '
              f'ms per image ({ros.camera.encoded} images, in the camera process: a driver\'s '
              'cost, not the console\'s)')
    for phase, what in (('server', 'received by the socket viewer'),
                        ('browser', 'drawn in the browser')):
        lat = np.asarray(latencies[phase], float)
        print(f'{phase}: image published -> {what}: p50 {percentile(lat, 50):.1f} ms, '
              f'p90 {percentile(lat, 90):.1f} ms, max {percentile(lat, 100):.1f} ms over '
              f'{len(lat)} frames ({shown[phase][0]} of {shown[phase][1]} published while '
              'shown; target p90 <= 150 ms in the browser)')
    without = np.median(steps['without'])
    print(f'tracker step p50 without the console: {without:.2f} ms '
          f'({len(steps["without"])} steps)')
    for phase in PHASES[1:]:
        median = np.median(steps[phase])
        print(f'tracker step p50 with the console, {phase}: {median:.2f} ms '
              f'({len(steps[phase])} steps): {100 * (median - without) / without:+.1f} % '
              '(target within 5 %)')
        paired = paired_change(round_steps['without'], round_steps[phase])
        if paired is not None:
            mean, error, each = paired
            print(f'  paired by round (that round\'s p50 against its own "without"): '
                  f'{mean:+.1f} +- {error:.1f} % (mean +- standard error over '
                  f'{len(each)} rounds: ' + ', '.join(f'{v:+.1f}' for v in each) + ')')
        seconds = max(cpu[phase]['seconds'], 1e-9)
        line = (f'  CPU in that phase: console process '
                f'{100 * cpu[phase]["console"] / seconds:.0f} % of a core')
        if phase == 'browser':
            line += f', Chromium + Playwright driver {100 * cpu[phase]["browser"] / seconds:.0f} %'
        print(line)
    print(f'statuses seen: tracking {statuses.count("tracking")}, low_confidence '
          f'{statuses.count("low_confidence")}, lost {statuses.count("lost")}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
