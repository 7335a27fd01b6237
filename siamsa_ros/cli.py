"""``siamsa`` subcommands of the ROS package: ``node``, ``console``, ``init-box``, ``bag ...``.

Registered through the ``siamsa.commands`` entry point (setup.py), so ``siamsa_core`` never
imports this module; ROS modules are imported only when a command runs.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Optional, Sequence

from siamsa_core.cli.common import parse_box
from siamsa_ros.params import NODE_NAME


def register(commands: argparse._SubParsersAction) -> None:
    """Add ``node``, ``init-box`` and ``bag`` to the ``siamsa`` command."""
    node = commands.add_parser('node', help='run the ROS 2 tracking node (same as ros2 run '
                               'siamsa_ros tracker)', add_help=False,
                               description='Run the siamsa_tracker node; topics and parameters: '
                               'msg_conventions.md.')
    node.add_argument('-h', '--help', action='help', help='show this help and exit')
    node.add_argument('--ros-args', dest='ros_args', nargs=argparse.REMAINDER, default=None,
                      help='ROS arguments, as for ros2 run: --ros-args -p name:=value '
                      '-r from:=to ...')
    node.set_defaults(func=run_node)

    controller = commands.add_parser(
        'controller', help='run the reference approach controller node (same as ros2 run '
        'siamsa_ros approach_controller)', add_help=False,
        description='Run the siamsa_approach_controller node; topics and parameters: '
        'msg_conventions.md.')
    controller.add_argument('-h', '--help', action='help', help='show this help and exit')
    controller.add_argument('--ros-args', dest='ros_args', nargs=argparse.REMAINDER,
                            default=None, help='ROS arguments: --ros-args -p name:=value ...')
    controller.set_defaults(func=run_controller)

    console = commands.add_parser(
        'console', help='run the browser console (same as ros2 run siamsa_ros console)',
        add_help=False, description='Run the siamsa_console node: a web page on '
        'http://127.0.0.1:8080/ that shows the tracker and starts / resets it; '
        'docs/operator.md.')
    console.add_argument('-h', '--help', action='help', help='show this help and exit')
    console.add_argument('--ros-args', dest='ros_args', nargs=argparse.REMAINDER,
                         default=None, help='ROS arguments: --ros-args -p port:=8080 ...')
    console.set_defaults(func=run_console)

    init = commands.add_parser('init-box', help='send an init box x,y,w,h to a running node')
    init.add_argument('box', type=parse_box, help='x,y,w,h in px of the image')
    init.add_argument('--node', default=NODE_NAME, help='node name (default '
                      f'{NODE_NAME})')
    init.add_argument('--stamp-ns', type=int, default=0,
                      help='stamp of the image the box belongs to (default 0: the latest '
                      'image the node received)')
    init.add_argument('--timeout', type=float, default=15.0,
                      help='seconds to wait for the node (default 15)')
    init.add_argument('--no-wait-box', action='store_true',
                      help='do not wait for and print the first box the node publishes')
    init.set_defaults(func=run_init_box)

    echo = commands.add_parser('echo', help='print a running node\'s results, one line a frame')
    echo.add_argument('--node', default=NODE_NAME, help='node name (default '
                      f'{NODE_NAME})')
    echo.add_argument('--count', type=int, default=0,
                      help='stop after this many frames (default 0: until Ctrl-C)')
    echo.set_defaults(func=run_echo)

    _register_closed_loop(commands)

    bag = commands.add_parser('bag', help='rosbag2 (MCAP) tools: from-sequence, replay, eval')
    tools = bag.add_subparsers(dest='bag_command', metavar='TOOL', required=True)
    convert = tools.add_parser('from-sequence', help='convert a UAMT-layout sequence to a bag')
    convert.add_argument('--dataset', required=True, help='dataset root (data_seq/, anno/)')
    convert.add_argument('--video', required=True, help='sequence name')
    convert.add_argument('--out', required=True, help='bag directory to create')
    convert.add_argument('--raw', action='store_true',
                         help='write sensor_msgs/Image bgr8 instead of the JPEG bytes')
    convert.add_argument('--rate', type=float, default=10.0,
                         help='frame rate of the stamps, Hz (default 10)')
    convert.add_argument('--camera-info', help='intrinsics fx,fy,cx,cy in px (default: fx = fy '
                         '= image width, principal point at the image centre)')
    convert.set_defaults(func=run_from_sequence)

    play = tools.add_parser('replay', help='play a bag to a running node and record answers')
    play.add_argument('bag', help='bag directory')
    mode = play.add_mutually_exclusive_group(required=True)
    mode.add_argument('--rate', type=float, help='speed factor of the bag clock (1 = real time)')
    mode.add_argument('--lockstep', action='store_true',
                      help='send each image only after the node answered the previous one')
    play.add_argument('--record', help='bag to write: the played messages, the node\'s outputs '
                      'and box markers')
    play.add_argument('--annotate', action='store_true',
                      help='with --record: also write images with the box drawn in')
    play.add_argument('--results-out', help='release-format results file (one x,y,w,h line '
                      'per frame from the init frame on)')
    play.add_argument('--node', default=NODE_NAME, help='node name (default '
                      f'{NODE_NAME})')
    play.add_argument('--allow-missing', action='store_true',
                      help='accept frames without an answer (NaN lines in --results-out)')
    play.add_argument('--timeout', type=float, default=30.0,
                      help='lockstep: seconds to wait for each answer (default 30)')
    play.add_argument('--wait-node', type=float, default=60.0,
                      help='seconds to wait for the node to appear (default 60)')
    play.add_argument('--loop', type=int, default=1,
                      help='play the bag N times, stamps shifted each time (soak tests)')
    play.add_argument('--summary-json', help='write the counts and latency distribution here')
    play.set_defaults(func=run_replay)

    score = tools.add_parser('eval', help='score recorded outputs against the ground truth')
    score.add_argument('recorded', help='bag written by replay --record')
    score.add_argument('--gt', help='bag holding /ground_truth/bbox (default: the recorded bag)')
    score.add_argument('--node', default=NODE_NAME, help='node name (default '
                       f'{NODE_NAME})')
    score.add_argument('--allow-missing', action='store_true',
                       help='score frames without a box as failures instead of refusing')
    score.add_argument('--json', help='write the scores to this JSON file')
    score.add_argument('--plot', help='PNG of estimated vs true X, Y, Z and scale over time '
                       '(bags with 3-D truth, e.g. simulated approaches)')
    score.add_argument('--title', help='the plot\'s title: what ran (default: the recorded '
                       'bag\'s file name); a second line gives the AUC and X / Y / Z errors')
    score.set_defaults(func=run_eval)


def _register_closed_loop(commands) -> None:
    """Add ``closed-loop`` to siamsa_core's ``sim`` group (it needs DDS, so it lives here)."""
    sim = commands.choices.get('sim')
    kinds = [a for a in getattr(sim, '_actions', ()) if isinstance(a, argparse._SubParsersAction)]
    if not kinds:
        return
    loop = kinds[0].add_parser('closed-loop', help='fly the simulator with the tracker and the '
                               'approach controller nodes in the loop (over DDS)')
    loop.add_argument('--seeds', default='0-19', help='episodes: 0-19, 3 or 1,4,9 (default '
                      '0-19)')
    loop.add_argument('--profile', choices=('calm', 'default', 'stress'), default='default')
    loop.add_argument('--out', required=True, help='output folder (bag, plot, JSON, node logs)')
    loop.add_argument('--json', help='also write the figures here (success_rate in 0..1)')
    loop.add_argument('--duration', type=float, default=15.0, help='episode length, s '
                      '(default 15)')
    loop.add_argument('--tracker-param', action='append', default=[], metavar='NAME:=VALUE',
                      help='extra tracker node parameter (repeatable)')
    loop.add_argument('--controller-param', action='append', default=[], metavar='NAME:=VALUE',
                      help='extra controller node parameter (repeatable)')
    loop.set_defaults(func=run_closed_loop)


def run_closed_loop(args: argparse.Namespace) -> int:
    """``siamsa sim closed-loop``."""
    from siamsa_ros.closed_loop import parse_seeds, run

    run(parse_seeds(args.seeds), args.profile, args.out, args.json, args.duration,
        args.tracker_param, args.controller_param, log=lambda text: print(text, flush=True))
    return 0


def run_node(args: argparse.Namespace) -> int:
    """``siamsa node [--ros-args ...]``: the node's ``main()``."""
    from siamsa_ros.node import main

    ros_args = [] if args.ros_args is None else ['--ros-args'] + list(args.ros_args)
    return main(['siamsa_node'] + ros_args)


def run_controller(args: argparse.Namespace) -> int:
    """``siamsa controller [--ros-args ...]``: the approach controller's ``main()``."""
    from siamsa_ros.approach_controller import main

    ros_args = [] if args.ros_args is None else ['--ros-args'] + list(args.ros_args)
    return main(['siamsa_controller'] + ros_args)


def run_console(args: argparse.Namespace) -> int:
    """``siamsa console [--ros-args ...]``: the browser console's ``main()``."""
    from siamsa_ros.console.main import main

    ros_args = [] if args.ros_args is None else ['--ros-args'] + list(args.ros_args)
    return main(['siamsa_console'] + ros_args)


def run_init_box(args: argparse.Namespace) -> int:
    """Publish one ``PolygonStamped`` init box to ``/<node>/init_box`` and print the answer."""
    import time

    import rclpy
    from geometry_msgs.msg import PolygonStamped

    from siamsa_core.errors import ConfigError
    from siamsa_ros.bag import box_polygon, polygon_box
    from siamsa_ros.node import INIT_QOS, OUTPUT_QOS

    rclpy.init()
    node = rclpy.create_node('siamsa_init_box')
    boxes = []
    try:
        node.create_subscription(PolygonStamped, f'/{args.node}/bbox', boxes.append, OUTPUT_QOS)
        pub = node.create_publisher(PolygonStamped, f'/{args.node}/init_box', INIT_QOS)
        deadline = time.monotonic() + args.timeout
        while (pub.get_subscription_count() == 0
               or node.count_publishers(f'/{args.node}/bbox') == 0):
            if time.monotonic() > deadline:
                raise ConfigError(f'no node subscribes to /{args.node}/init_box after '
                                  f'{args.timeout:g} s (is it running, same ROS_DOMAIN_ID?)')
            rclpy.spin_once(node, timeout_sec=0.05)
        end = time.monotonic() + 0.3  # let the box subscription finish matching
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        msg = box_polygon(args.box, args.stamp_ns, '')
        pub.publish(msg)
        pub.wait_for_all_acked(rclpy.duration.Duration(seconds=5))
        print(f'sent init box {tuple(args.box)} to /{args.node}/init_box')
        if not args.no_wait_box:
            while not boxes and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
            if not boxes:
                raise ConfigError(f'the node published no box within {args.timeout:g} s (has '
                                  'it received an image? see its log)')
            box = polygon_box(boxes[0])
            print('first box x,y,w,h: ' + ','.join(f'{v:.2f}' for v in box))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def run_from_sequence(args: argparse.Namespace) -> int:
    """``siamsa bag from-sequence``."""
    from siamsa_ros.bag import from_sequence, parse_camera_info

    intrinsics = parse_camera_info(args.camera_info) if args.camera_info else None
    summary = from_sequence(args.dataset, args.video, args.out, raw=args.raw,
                            rate_hz=args.rate, intrinsics=intrinsics)
    print(f'wrote {summary["frames"]} frames of {summary["video"]} to {summary["bag"]} '
          f'({summary["image_topic"]}); init box {summary["init_box_xywh"]}')
    return 0


def run_replay(args: argparse.Namespace) -> int:
    """``siamsa bag replay``."""
    from siamsa_ros.bag import replay

    log = (lambda text: print(text, flush=True))
    result = replay(args.bag, rate=args.rate, lockstep=args.lockstep, record=args.record,
                    results_out=args.results_out, node_name=args.node,
                    answer_timeout_s=args.timeout, discovery_timeout_s=args.wait_node,
                    allow_missing=args.allow_missing, loops=args.loop, annotate=args.annotate,
                    log=log)
    if args.summary_json:
        with open(args.summary_json, 'w', encoding='utf-8') as handle:
            json.dump(result.summary(), handle, indent=2)
    return 0


def run_eval(args: argparse.Namespace) -> int:
    """``siamsa bag eval``."""
    from siamsa_ros.bag import evaluate

    scores = evaluate(args.recorded, gt_bag=args.gt, node_name=args.node,
                      allow_missing=args.allow_missing)
    if getattr(args, 'plot', None):
        from siamsa_ros.bag import plot_position_errors, position_errors
        from siamsa_ros.bag.plot import error_line

        errors = position_errors(args.gt or args.recorded, args.recorded, args.node)
        if errors is None:
            from siamsa_ros.bag import BagError

            raise BagError('--plot needs 3-D truth (/ground_truth/position) in the bag')
        title = getattr(args, 'title', None) or os.path.basename(args.recorded)
        plot_position_errors(errors['series'], args.plot, title=title,
                             subtitle=error_line(errors['summary'], scores.get('auc')))
        print(f'wrote {args.plot}', file=sys.stderr)
    text = json.dumps(scores, indent=2, default=float)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as handle:
            handle.write(text + '\n')
    sys.stdout.write(text + '\n')
    return 0


def format_result_line(stamp_ns: int, box: Optional[Sequence[float]],
                       position: Optional[Sequence[float]], status: dict) -> str:
    """One ``siamsa echo`` line: stamp, status, score, box (px) and position (m) of a frame."""
    parts = [f'{stamp_ns / 1e9:.3f}', f'{status.get("status", "?"):<14}',
             f'score {float(status.get("score", "nan")):7.3f}']
    if box is not None:
        parts.append('box ' + ','.join(f'{v:.1f}' for v in box))
    if position is not None:
        parts.append('XYZ ' + ','.join(f'{v:.3f}' for v in position) + ' m')
    return '  '.join(parts)


def run_echo(args: argparse.Namespace) -> int:
    """Print the node's status, score, box and position, one line a frame, until Ctrl-C."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, PolygonStamped
    from rclpy.executors import ExternalShutdownException

    from siamsa_ros.bag import polygon_box
    from siamsa_ros.conversions import stamp_to_ns
    from siamsa_ros.node import OUTPUT_QOS

    rclpy.init()
    node = rclpy.create_node('siamsa_echo')
    boxes, positions, printed = {}, {}, []

    def on_status(msg):
        stamp = stamp_to_ns(msg.header.stamp)
        values = {kv.key: kv.value for kv in msg.status[0].values} if msg.status else {}
        print(format_result_line(stamp, boxes.pop(stamp, None), positions.pop(stamp, None),
                                 values), flush=True)
        printed.append(stamp)

    node.create_subscription(
        PolygonStamped, f'/{args.node}/bbox',
        lambda m: boxes.__setitem__(stamp_to_ns(m.header.stamp), polygon_box(m)), OUTPUT_QOS)
    node.create_subscription(
        PointStamped, f'/{args.node}/position',
        lambda m: positions.__setitem__(stamp_to_ns(m.header.stamp),
                                        (m.point.x, m.point.y, m.point.z)), OUTPUT_QOS)
    node.create_subscription(DiagnosticArray, f'/{args.node}/status', on_status, OUTPUT_QOS)
    try:
        while rclpy.ok() and not (args.count and len(printed) >= args.count):
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
