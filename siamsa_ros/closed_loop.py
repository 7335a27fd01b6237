"""``siamsa sim closed-loop``: the tracker and the approach controller flying the simulator.

The simulator (:mod:`siamsa_core.sim.closed_loop`) is the camera and the vehicle; the tracker
node (``siamsa node``) and the controller node (``siamsa controller``) run as their own
processes and talk to it over DDS (localhost), as they would on a vehicle. Per frame, in
lockstep with simulated time: the simulator publishes ``/clock``, ``/camera_info`` and the JPEG
image (``/image_raw/compressed``, stamped with the simulated time), waits for the controller's
``~/cmd_vel`` for that stamp, hands it to the vehicle (it acts ``latency_s`` later) and
integrates the vehicle for one frame. Each episode starts with a reset of both nodes and the
released protocol's init box on frame 0 (from the truth box). Everything goes into one MCAP bag
(inputs, every output of both nodes, ``/ground_truth/position``), episodes one after another in
time. The figures come from the simulator's truth (:func:`siamsa_core.sim.closed_loop.
score_episode`); ``~/target``'s 95 % ellipsoid coverage is counted over all tracked frames.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from siamsa_ros.bag import (BagError, COMPRESSED_TOPIC, CAMERA_INFO_TOPIC,
                            GROUND_TRUTH_POSITION_TOPIC, START_STAMP_NS, BagWriter, box_polygon,
                            camera_info_msg, init_topic, output_topic)
from siamsa_ros.bag.sequence import _point
from siamsa_ros.conversions import stamp_to_ns

TRACKER = 'siamsa_tracker'
CONTROLLER = 'siamsa_approach_controller'
EPISODE_SPACING_NS = 1000 * 1_000_000_000
TRACKER_OUTPUTS = {'bbox': 'geometry_msgs/msg/PolygonStamped',
                   'position': 'geometry_msgs/msg/PointStamped',
                   'target': 'nav_msgs/msg/Odometry',
                   'status': 'diagnostic_msgs/msg/DiagnosticArray'}
CONTROLLER_OUTPUTS = {'cmd_vel': 'geometry_msgs/msg/TwistStamped',
                      'status': 'diagnostic_msgs/msg/DiagnosticArray'}


def parse_seeds(text: str) -> List[int]:
    """``0-19`` or ``3`` or ``1,4,9`` to a list of seeds."""
    seeds: List[int] = []
    try:
        for part in text.split(','):
            first, _, last = part.partition('-')
            seeds += list(range(int(first), int(last or first) + 1))
    except ValueError:
        raise BagError(f'--seeds must look like 0-19 or 1,4,9, got {text!r}') from None
    if not seeds:
        raise BagError('--seeds is empty')
    return seeds


# The approach settings the simulator gives the tracker node: the 30 x 20 cm card, the box's
# scale from the flow, the ~/target range term sized for it and the status cues with
# re-acquisition (scripts/closed_loop_in_process.py runs the same).
APPROACH_PARAMS: Dict[str, Any] = {'object_width_m': 0.3, 'object_height_m': 0.2,
                                   'size_rate_gain': 0.5, 'size_source': 'flow',
                                   'target_scale_bias': 0.05,
                                   # knowing when the track is wrong, and re-acquisition
                                   # (docs/closing_the_loop.md, Approach under stress)
                                   'max_jump': 1.5, 'max_scale_jump': 0.2,
                                   'reacquire_score': 0.8,
                                   # the look, patience and growth while lost (issue 35's
                                   # second round: docs/closing_the_loop.md, Knowing when)
                                   'appearance_ratio': 0.85, 'cue_patience': 2,
                                   'reacquire_wide_scales': 3, 'reacquire_frames': 1,
                                   'reacquire_growth_step': 0.4,
                                   'reacquire_max_growth': 1.2,
                                   # the third round (docs/closing_the_loop.md, A held box,
                                   # the scale test's margin and the look in a shadow)
                                   'reacquire_scale_margin': 0.1,
                                   # the fourth round (docs/closing_the_loop.md, Growing
                                   # within the frame)
                                   'reacquire_growth_rounds': 3}


def approach_tracker_settings() -> Dict[str, Any]:
    """Return the settings of :data:`APPROACH_PARAMS` that are ``TrackerConfig``'s.

    The rest are the node's geometry and the ``~/target`` filter's.
    """
    import dataclasses

    from siamsa_core.config import TrackerConfig

    names = {field.name for field in dataclasses.fields(TrackerConfig)}
    return {name: value for name, value in APPROACH_PARAMS.items() if name in names}


def node_commands(python: str, tracker_params: Sequence[str], controller_params: Sequence[str]
                  ) -> Tuple[List[str], List[str]]:
    """The two node processes' command lines (the tracker with the approach settings)."""
    tracker = [python, '-m', 'siamsa_core.cli', 'node', '--ros-args',
               '-p', 'image_transport:=compressed', '-p', 'image_qos:=reliable']
    for name, value in APPROACH_PARAMS.items():
        tracker += ['-p', f'{name}:={value}']
    tracker += ['-p', 'threads:=1', '-p', 'log_throttle_s:=30.0']
    for param in tracker_params:
        tracker += ['-p', param]
    controller = [python, '-m', 'siamsa_core.cli', 'controller', '--ros-args',
                  '-p', 'use_sim_time:=true']
    for param in controller_params:
        controller += ['-p', param]
    return tracker, controller


class _Link:
    """The simulator's ROS side: publishers, the nodes' outputs, reset clients."""

    def __init__(self, record) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import CameraInfo, CompressedImage
        from geometry_msgs.msg import PolygonStamped
        from std_srvs.srv import Trigger

        from siamsa_ros.bag import message_class

        self.record = record
        self.context = rclpy.Context()
        rclpy.init(args=['siamsa_closed_loop'], context=self.context)
        self.node = rclpy.create_node('siamsa_closed_loop', context=self.context)
        qos = QoSProfile(reliability=ReliabilityPolicy.RELIABLE, history=HistoryPolicy.KEEP_LAST,
                         depth=10, durability=DurabilityPolicy.VOLATILE)
        self.clock = self.node.create_publisher(Clock, '/clock', qos)
        self.image = self.node.create_publisher(CompressedImage, COMPRESSED_TOPIC, qos)
        self.info = self.node.create_publisher(CameraInfo, CAMERA_INFO_TOPIC, qos)
        self.init = self.node.create_publisher(PolygonStamped, init_topic(TRACKER), qos)
        self.resets = [self.node.create_client(Trigger, f'/{name}/reset')
                       for name in (TRACKER, CONTROLLER)]
        self.lock = threading.Condition()
        self.commands: Dict[int, np.ndarray] = {}
        self.targets: Dict[int, tuple] = {}
        self.statuses: Dict[int, str] = {}
        self.modes: Dict[int, str] = {}
        for owner, outputs in ((TRACKER, TRACKER_OUTPUTS), (CONTROLLER, CONTROLLER_OUTPUTS)):
            for name, msgtype in outputs.items():
                self.node.create_subscription(
                    message_class(msgtype), output_topic(name, owner),
                    lambda data, o=owner, n=name, t=msgtype: self._on_output(o, n, t, data),
                    qos, raw=True)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_output(self, owner, name, msgtype, data) -> None:
        from rclpy.serialization import deserialize_message

        from siamsa_ros.bag import message_class

        msg = deserialize_message(data, message_class(msgtype))
        stamp = stamp_to_ns(msg.header.stamp)
        with self.lock:
            self.record(output_topic(name, owner), msgtype, stamp, bytes(data))
            if owner == CONTROLLER and name == 'cmd_vel':
                v = msg.twist.linear
                self.commands[stamp] = np.array([v.x, v.y, v.z])
            elif owner == CONTROLLER and name == 'status' and msg.status:
                self.modes[stamp] = msg.status[0].message
            elif name == 'target':
                from siamsa_ros.target_eval import odometry_position

                self.targets[stamp] = odometry_position(msg)
            elif name == 'status' and msg.status:
                self.statuses[stamp] = msg.status[0].message
            self.lock.notify_all()

    def wait_ready(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ready = (self.image.get_subscription_count() > 0
                     and self.init.get_subscription_count() > 0
                     and self.node.count_publishers(output_topic('cmd_vel', CONTROLLER)) > 0
                     and self.node.count_subscribers(output_topic('target', TRACKER)) > 0
                     and all(c.service_is_ready() for c in self.resets))
            if ready:
                time.sleep(0.5)
                return
            time.sleep(0.1)
        raise BagError(f'the tracker and controller nodes did not come up within {timeout_s:g} '
                       's (see their logs)')

    def reset(self) -> None:
        from std_srvs.srv import Trigger

        for client in self.resets:
            future = client.call_async(Trigger.Request())
            deadline = time.monotonic() + 10.0
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.01)

    def wait_command(self, stamp_ns: int, timeout_s: float) -> Optional[np.ndarray]:
        with self.lock:
            self.lock.wait_for(lambda: stamp_ns in self.commands, timeout_s)
            return self.commands.get(stamp_ns)

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.thread.join(timeout=5)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _stamp(msg, stamp_ns: int, frame_id: str = 'camera_optical_frame') -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), 1_000_000_000)
    msg.header.frame_id = frame_id


def run_episode(link: _Link, writer: Any, config: Any, episode_index: int,
                answer_timeout_s: float, log: Callable[[str], None] = print) -> dict:
    """Fly one episode; returns its figures and the per-frame series for the plots."""
    import cv2
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import CompressedImage

    from siamsa_core.control.estimator import CHI2_3DOF_95
    from siamsa_core.runs.ope import release_init_box
    from siamsa_core.sim.closed_loop import ClosedLoopCamera, Vehicle, score_episode

    rng = np.random.default_rng(np.random.SeedSequence([config.seed, 16]))
    vehicle = Vehicle(config, rng)
    camera = ClosedLoopCamera(config)
    cam = config.camera
    base_ns = START_STAMP_NS + episode_index * EPISODE_SPACING_NS
    dt_s = 1.0 / config.rate_hz
    link.reset()
    times, truth, statuses, estimates, inside, commands, modes = [], [], [], [], [], [], []
    for index in range(config.frames):
        stamp_ns = base_ns + round(index * 1e9 / config.rate_hz)
        position = vehicle.position_m.copy()
        image, box = camera.render(index, position)
        jpeg = cv2.imencode('.jpg', image, [cv2.IMWRITE_JPEG_QUALITY, 90])[1].tobytes()
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(stamp_ns, 1_000_000_000)
        info = camera_info_msg(cam.width, cam.height, (cam.fx, cam.fy, cam.cx, cam.cy),
                               stamp_ns)
        msg = CompressedImage(format='jpeg', data=jpeg)
        _stamp(msg, stamp_ns)
        with link.lock:
            writer('/clock', 'rosgraph_msgs/msg/Clock', stamp_ns, serialize_message(clock))
            writer(CAMERA_INFO_TOPIC, 'sensor_msgs/msg/CameraInfo', stamp_ns,
                   serialize_message(info))
            writer(COMPRESSED_TOPIC, 'sensor_msgs/msg/CompressedImage', stamp_ns,
                   serialize_message(msg))
            writer(GROUND_TRUTH_POSITION_TOPIC, 'geometry_msgs/msg/PointStamped', stamp_ns,
                   serialize_message(_point(position, stamp_ns, 'camera_optical_frame')))
        link.clock.publish(clock)
        link.info.publish(info)
        link.image.publish(msg)
        if index == 0:
            if not np.all(np.isfinite(box)):
                raise BagError(f'seed {config.seed}: the target starts out of view')
            init = box_polygon(release_init_box(box), stamp_ns)
            time.sleep(0.05)  # the image first, then its init box
            link.init.publish(init)
            with link.lock:
                writer(init_topic(TRACKER), 'geometry_msgs/msg/PolygonStamped', stamp_ns,
                       serialize_message(init))
        command = link.wait_command(stamp_ns, answer_timeout_s)
        if command is None:
            raise BagError(f'seed {config.seed}: no command from /{CONTROLLER} within '
                           f'{answer_timeout_s:g} s for frame {index} (see the node logs)')
        with link.lock:
            # the command's status follows it on the same topic pair: wait for it briefly
            link.lock.wait_for(lambda: stamp_ns in link.modes, 1.0)
            status = link.statuses.get(stamp_ns, 'none')
            target = link.targets.get(stamp_ns)
            mode = link.modes.get(stamp_ns, 'none')
        times.append(index * dt_s)
        truth.append(position)
        statuses.append(status)
        modes.append(mode)
        if target is not None:
            error = position - target[0]
            inside.append(float(error @ np.linalg.solve(target[1], error)) <= CHI2_3DOF_95)
            estimates.append(target[0])
        else:
            estimates.append(np.full(3, np.nan))
        commands.append(np.asarray(command, np.float64))
        vehicle.command(index * dt_s, command)
        vehicle.advance(dt_s)
    figures = score_episode(config, times, np.array(truth), statuses, modes)
    figures['target_frames'] = len(inside)
    figures['target_inside_95'] = int(sum(inside))
    reached = figures['time_to_standoff_s']
    log(f'seed {config.seed:3d}: {"success" if figures["success"] else "FAILURE"}  final range '
        f'{figures["final_range_m"]:.3f} m (error {100 * figures["final_range_error_m"]:+.1f} '
        f'cm)  lateral {100 * figures["final_lateral_m"]:.1f} cm  min range '
        f'{figures["min_range_m"]:.3f} m  time to standoff '
        f'{"-" if reached is None else f"{reached:.1f} s"}  losses '
        f'{figures["tracking_losses"]}  reacquired {figures["reacquisitions"]}  blind '
        f'{figures["time_without_estimate_s"]:.1f} s  ttc guard {figures["ttc_guard_triggers"]}'
        f'  back-offs {figures["backoffs"]}  ~/target in 95 %: '
        f'{figures["target_inside_95"]}/{figures["target_frames"]}')
    series = {'t_s': times, 'true_m': np.array(truth).tolist(),
              'estimate_m': np.array(estimates).tolist(), 'statuses': statuses,
              'modes': modes, 'command_mps': np.array(commands).tolist()}
    return {'figures': figures, 'series': series}


def plot_run(episodes: Sequence[dict], config: Any, out_png: str, title: str = '') -> None:
    """Plot every episode's range and lateral error, and the first one's estimated X, Y, Z."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(2, 3, figsize=(13, 7))
    marked = {'lost': [], 'reacquired': []}
    for episode in episodes:
        t = np.array(episode['series']['t_s'])
        true = np.array(episode['series']['true_m'])
        colour = 'tab:green' if episode['figures']['success'] else 'tab:red'
        axes[0, 0].plot(t, true[:, 2], color=colour, alpha=0.6, lw=1)
        statuses = episode['series']['statuses']
        for name, frames in marked.items():
            frames += [(t[i], true[i, 2]) for i, s in enumerate(statuses) if s == name]
        axes[0, 1].plot(t, 100 * np.hypot(true[:, 0], true[:, 1]), color=colour, alpha=0.6,
                        lw=1)
        axes[0, 2].plot(100 * true[:, 0], 100 * true[:, 1], color=colour, alpha=0.6, lw=1)
    for axis, level in ((axes[0, 0], config.standoff_m),):
        axis.axhline(level, color='k', ls=':', lw=1)
        axis.axhspan(level - config.range_tolerance_m, level + config.range_tolerance_m,
                     color='k', alpha=0.08)
    axes[0, 1].axhline(100 * config.lateral_tolerance_m, color='k', ls=':', lw=1)
    for (name, frames), style in zip(marked.items(), (dict(marker='x', color='0.3'),
                                                      dict(marker='o', color='tab:blue'))):
        if frames:
            axes[0, 0].scatter(*np.array(frames).T, s=12, label=name, zorder=3, **style)
    if any(marked.values()):
        axes[0, 0].legend(loc='upper right', fontsize=8)
    axes[0, 0].axhline(config.contact_m, color='tab:red', ls='--', lw=1)
    axes[0, 0].set(title='true range Z (green: success; x lost, o reacquired)',
                   xlabel='time (s)', ylabel='Z (m)')
    axes[0, 1].set(title='true lateral error', xlabel='time (s)', ylabel='sqrt(X^2+Y^2) (cm)')
    axes[0, 2].set(title='target in the image plane', xlabel='X (cm)', ylabel='Y (cm)')
    first = episodes[0]['series']
    t = np.array(first['t_s'])
    true, est = np.array(first['true_m']), np.array(first['estimate_m'])
    for axis, index, name in zip(axes[1], range(3), 'XYZ'):
        axis.plot(t, true[:, index], 'k-', label='truth')
        axis.plot(t, est[:, index], 'r--', label='~/target')
        axis.set(title=f'{name}, seed {episodes[0]["figures"]["seed"]}', xlabel='time (s)',
                 ylabel=f'{name} (m)')
    axes[1, 0].legend(loc='best')
    for axis in axes.flat:
        axis.grid(True, alpha=0.3)
    if title:
        figure.suptitle(title)
    figure.tight_layout()
    figure.savefig(out_png, dpi=100)
    plt.close(figure)


def run(seeds: Sequence[int], profile: str, out_dir: str, json_path: Optional[str] = None,
        duration_s: float = 15.0, tracker_params: Sequence[str] = (),
        controller_params: Sequence[str] = (), answer_timeout_s: float = 30.0,
        log: Callable[[str], None] = print) -> dict:
    """Run the episodes of ``seeds`` and write ``out_dir`` (bag, plots, JSON, node logs)."""
    from siamsa_core.sim.closed_loop import ClosedLoopConfig, summarise

    configs = [ClosedLoopConfig(profile=profile, seed=seed, duration_s=duration_s)
               for seed in seeds]
    os.makedirs(out_dir, exist_ok=True)
    bag_path = os.path.join(out_dir, 'closed_loop')
    if os.path.exists(bag_path):
        raise BagError(f'{bag_path} exists already; give a new --out')
    env = dict(os.environ)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE',
                   os.path.join(here, 'config', 'fastdds_large_images.xml'))
    os.environ.update({k: env[k] for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE',
                                           'FASTRTPS_DEFAULT_PROFILES_FILE')})
    tracker_cmd, controller_cmd = node_commands(sys.executable, tracker_params,
                                                controller_params)
    logs = [open(os.path.join(out_dir, f'{name}.log'), 'w', encoding='utf-8')
            for name in ('tracker', 'controller')]
    procs = [subprocess.Popen(cmd, stdout=handle, stderr=subprocess.STDOUT, env=env,
                              stdin=subprocess.DEVNULL)
             for cmd, handle in zip((tracker_cmd, controller_cmd), logs)]
    bag = BagWriter(bag_path)
    link = None
    episodes = []
    try:
        link = _Link(bag.write)
        link.wait_ready(120.0)
        for index, config in enumerate(configs):
            episodes.append(run_episode(link, bag.write, config, index, answer_timeout_s, log))
    finally:
        if link is not None:
            link.close()
        for proc in procs:
            if proc.poll() is None:
                proc.send_signal(2)
        for proc in procs:
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
        for handle in logs:
            handle.close()
        bag.close()
    figures = [e['figures'] for e in episodes]
    summary = summarise(figures)
    frames = sum(f['target_frames'] for f in figures)
    summary['target_coverage_95'] = (sum(f['target_inside_95'] for f in figures) / frames
                                     if frames else None)
    summary.update({'profile': profile, 'seeds': list(seeds), 'duration_s': duration_s,
                    'standoff_m': configs[0].standoff_m, 'bag': bag_path})
    plot_run(episodes, configs[0], os.path.join(out_dir, 'closed_loop.png'),
             title=f'closed loop, {profile} profile, {len(seeds)} seeds: success '
                   f'{100 * summary["success_rate"]:.0f} %')
    result = {'summary': summary, 'episodes': figures}
    series = [dict(e['series'], seed=e['figures']['seed']) for e in episodes]
    with open(os.path.join(out_dir, 'series.json'), 'w', encoding='utf-8') as handle:
        json.dump({'episodes': series}, handle)
    with open(os.path.join(out_dir, 'closed_loop.json'), 'w', encoding='utf-8') as handle:
        json.dump(result, handle, indent=2)
    if json_path:
        with open(json_path, 'w', encoding='utf-8') as handle:
            json.dump(dict(summary, per_episode=figures), handle, indent=2)
    coverage = summary['target_coverage_95']
    log(f'{profile}: success {100 * summary["success_rate"]:.0f} % of {len(figures)} episodes '
        f'({summary["contacts"]} contacts); final range error median '
        f'{100 * summary["final_range_error_median_m"]:.1f} cm (max '
        f'{100 * summary["final_range_error_max_m"]:.1f} cm), lateral median '
        f'{100 * summary["final_lateral_median_m"]:.1f} cm (max '
        f'{100 * summary["final_lateral_max_m"]:.1f} cm); min range '
        f'{summary["min_range_m"]:.3f} m; time to standoff median '
        f'{summary["time_to_standoff_median_s"] or float("nan"):.1f} s; tracking losses '
        f'{summary["tracking_losses"]}; re-acquisitions {summary["reacquisitions"]}; time '
        f'without a valid estimate {summary["time_without_estimate_s"]:.1f} s (max '
        f'{summary["time_without_estimate_max_s"]:.1f} s per episode); ttc guard triggers '
        f'{summary["ttc_guard_triggers"]}; back-offs {summary["backoffs"]}; ~/target 95 % '
        f'ellipsoid coverage {100 * coverage if coverage is not None else float("nan"):.1f} %')
    return result
