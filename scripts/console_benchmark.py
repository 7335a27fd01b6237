#!/usr/bin/env python3
"""The console's cost: image published -> drawn in the browser (p50 / p90), and the tracker's
step p50 with the console attached (console process + a headless Chromium showing the page)
against without it (no console process).

A camera publishes 800x600 bgr8 frames at ``--rate`` Hz (stamps = the wall clock); the
tracker (``siamsa node``, the bundled model, 1 thread) tracks a target started with an init
ROI; phases without and with the console alternate (``--rounds`` each, ``--phase-s`` seconds
each, the first ``--warmup-s`` of every phase dropped). The latency is measured in the page:
``Date.now()`` after the image is drawn on the canvas minus the image's stamp (one machine,
one clock). The step is the tracker's own ``step_ms`` on ``~/status``.

    .venv/bin/python scripts/console_benchmark.py [--rate 10] [--phase-s 20] [--rounds 2]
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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=10.0)
    parser.add_argument('--phase-s', type=float, default=20.0)
    parser.add_argument('--warmup-s', type=float, default=3.0)
    parser.add_argument('--rounds', type=int, default=2)
    args = parser.parse_args()
    problem = chromium_problem()
    if problem:
        print(f'error: {problem}', file=sys.stderr)
        return 2
    from sensor_msgs.msg import RegionOfInterest

    load_before = os.getloadavg()
    work = tempfile.mkdtemp(prefix='console_bench_')
    ros = RosSide(rate_hz=args.rate)
    steps = {'without': [], 'with': []}
    latencies, drawn, published = [], 0, 0
    cpu = {'console': 0.0, 'browser': 0.0, 'seconds': 0.0}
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
                steps[phase] += [s for _, s in ros.recorder.statuses[first:] if s > 0]
                if console_pid is not None:
                    cpu['seconds'] += time.monotonic() - start
                    cpu['console'] += sum(cpu_s(p) for p in consoles) - sum(before[0])
                    cpu['browser'] += sum(cpu_s(p) for p in browsers) - sum(before[1])

            for _ in range(args.rounds):
                collect('without')
                console_cmd = siamsa_command('console', '--ros-args', '-p', 'port:=0')
                console, url = start_console(console_cmd, os.path.join(work, 'console.log'),
                                             None)
                with console:
                    with chromium_page(os.path.join(work, 'profile')) as page:
                        page.goto(url)
                        ros.wait_for(lambda: page.evaluate('window.siamsaConsole.drawn') > 0,
                                     30)
                        sent_before = ros.camera.sent
                        page.evaluate('window.siamsaConsole.latencies.length = 0; '
                                      'window.siamsaConsole.drawn = 0')
                        collect('with', console.proc.pid)
                        latencies += page.evaluate('window.siamsaConsole.latencies')
                        drawn += page.evaluate('window.siamsaConsole.drawn')
                        published += ros.camera.sent - sent_before
                    console.interrupt()
            statuses = [s for s, _ in ros.recorder.statuses]
            ros.camera.stop()
            tracker.interrupt()
    finally:
        ros.close()
    lat = np.asarray(latencies, float)
    load_after = os.getloadavg()
    print(f'CPU: {cpu_name()} ({os.cpu_count()} cores visible, shared with other work; load '
          f'average {load_before[0]:.1f} before, {load_after[0]:.1f} after)')
    print(f'camera: 800x600 bgr8 at {args.rate:g} Hz; {args.rounds} rounds of '
          f'{args.phase_s:g} s per phase (+{args.warmup_s:g} s warm-up dropped)')
    print(f'image published -> drawn in the browser: p50 {percentile(lat, 50):.1f} ms, '
          f'p90 {percentile(lat, 90):.1f} ms, max {percentile(lat, 100):.1f} ms over '
          f'{len(lat)} frames ({drawn} drawn of {published} published while shown; '
          'target p90 <= 150 ms)')
    without, with_ = np.median(steps['without']), np.median(steps['with'])
    print(f'tracker step p50: {without:.2f} ms without the console ({len(steps["without"])} '
          f'steps), {with_:.2f} ms with it ({len(steps["with"])} steps): '
          f'{100 * (with_ - without) / without:+.1f} % (target within 5 %)')
    print(f'CPU while shown: console process {100 * cpu["console"] / cpu["seconds"]:.0f} % of '
          f'a core, Chromium + Playwright driver {100 * cpu["browser"] / cpu["seconds"]:.0f} %')
    print(f'statuses seen: tracking {statuses.count("tracking")}, low_confidence '
          f'{statuses.count("low_confidence")}, lost {statuses.count("lost")}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
