"""Live replay of a bag into a tracker node running as its own process, with its answers."""

from __future__ import annotations

import logging
import threading
import time
from typing import Callable, Optional

from siamsa_ros.bag.io import (DEFAULT_NODE, GROUND_TRUTH_POSITION_TOPIC, GROUND_TRUTH_TOPIC,
                               IMAGE_TYPES, OUTPUT_TYPES, OUTPUTS, BagError, deserialize,
                               init_topic, message_class, output_topic, polygon_box, read_bag,
                               shift_stamp)
from siamsa_ros.bag.record import ReplayResult, write_record, write_results_file
from siamsa_ros.conversions import stamp_to_ns

_LOG = logging.getLogger(__name__)


def replay(bag: str, rate: Optional[float] = None, lockstep: bool = False,
           record: Optional[str] = None, results_out: Optional[str] = None,
           node_name: str = DEFAULT_NODE, answer_timeout_s: float = 30.0,
           discovery_timeout_s: float = 60.0, allow_missing: bool = False,
           loops: int = 1, grace_s: float = 3.0, annotate: bool = False,
           log: Optional[Callable[[str], None]] = None) -> ReplayResult:
    """Play a bag into live topics for a node running as its own process.

    ``lockstep`` publishes the next image only after the node answered the previous one
    (its ``~/status`` for that stamp; after an init box, its ``~/bbox`` for the init stamp):
    deterministic, for CI. Otherwise messages go out at their bag times divided by ``rate``.
    Ground truth and recorded outputs in the bag are not played. ``loops`` > 1 replays the
    bag again with stamps shifted past the previous pass (soak tests).

    ``log`` receives the progress and summary lines (default: this module's logger at INFO;
    the CLI passes ``print``).

    Raises:
        BagError: unreadable bag, no node listening, or (unless ``allow_missing``) a tracked
            frame without an answer.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    log = log or _LOG.info
    if not lockstep and not (rate is not None and rate > 0):
        raise BagError('give --lockstep or a positive --rate')
    skip = {GROUND_TRUTH_TOPIC, GROUND_TRUTH_POSITION_TOPIC} | {
        output_topic(n, node_name) for n in OUTPUTS}
    everything = read_bag(bag)
    truth = [m for m in everything
             if m.topic in (GROUND_TRUTH_TOPIC, GROUND_TRUTH_POSITION_TOPIC)]
    messages = [m for m in everything if m.topic not in skip
                and not m.topic.endswith(('/bbox_marker', '/image_annotated/compressed'))]
    if not any(m.msgtype in IMAGE_TYPES for m in messages):
        raise BagError(f'bag {bag} holds no sensor_msgs/Image or CompressedImage messages')
    duration_ns = messages[-1].t_ns - messages[0].t_ns + 100_000_000
    result = ReplayResult()
    lock = threading.Condition()

    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('siamsa_replay', context=context)
    reliable = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                          history=HistoryPolicy.KEEP_LAST, depth=10,
                          durability=DurabilityPolicy.VOLATILE)
    publishers = {}
    for message in messages:
        if message.topic not in publishers:
            publishers[message.topic] = node.create_publisher(
                message_class(message.msgtype), message.topic, reliable)

    def on_output(name, data):
        from rclpy.serialization import deserialize_message

        now = time.perf_counter()
        msg = deserialize_message(data, message_class(OUTPUT_TYPES[name]))
        stamp = stamp_to_ns(msg.header.stamp)
        with lock:
            result.outputs.append((name, stamp, bytes(data)))
            if name == 'bbox':
                result.boxes[stamp] = polygon_box(msg)
            elif name == 'status' and msg.status:
                values = {kv.key: kv.value for kv in msg.status[0].values}
                result.statuses[stamp] = values.get('status', '')
                if values.get('status') != 'idle':
                    result.answered_s[stamp] = now
                    result.step_ms[stamp] = float(values.get('step_ms', 'nan'))
                    result.processing_ms[stamp] = float(values.get('processing_ms', 'nan'))
                else:
                    result.answered_s.setdefault(stamp, now)
            lock.notify_all()

    for name in OUTPUTS:
        node.create_subscription(message_class(OUTPUT_TYPES[name]),
                                 output_topic(name, node_name),
                                 lambda data, n=name: on_output(n, data), reliable, raw=True)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    try:
        _wait_for_node(node, publishers, node_name, discovery_timeout_s, log)
        start_s = time.perf_counter()
        first_t = messages[0].t_ns
        for loop in range(loops):
            offset = loop * duration_ns
            for raw_message in messages:
                message = shift_stamp(raw_message, offset)
                is_image = message.msgtype in IMAGE_TYPES
                stamp = None
                if is_image or message.topic == init_topic(node_name):
                    stamp = stamp_to_ns(deserialize(message).header.stamp)
                if not lockstep:
                    due = start_s + (message.t_ns - first_t) / 1e9 / rate
                    delay = due - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                with lock:
                    if is_image:
                        result.image_stamps.append(stamp)
                        result.sent_s[stamp] = time.perf_counter()
                    elif stamp is not None and result.init_stamp is None:
                        result.init_stamp = stamp
                publishers[message.topic].publish(message.data)
                if lockstep and stamp is not None:
                    wanted = result.answered_s if is_image else result.boxes
                    with lock:
                        answered = lock.wait_for(lambda: stamp in wanted, answer_timeout_s)
                    if not answered and not allow_missing:
                        what = 'image' if is_image else 'init box'
                        raise BagError(f'no answer from /{node_name} within '
                                       f'{answer_timeout_s:g} s for the {what} stamped {stamp}')
        if not lockstep:
            deadline = time.perf_counter() + grace_s
            with lock:
                lock.wait_for(lambda: all(s in result.boxes for s in result.tracked_stamps()),
                              max(0.0, deadline - time.perf_counter()))
        else:  # let the last frame's remaining outputs (position, scale) arrive
            time.sleep(0.2)
    finally:
        executor.shutdown()
        spinner.join(timeout=5)
        node.destroy_node()
        rclpy.try_shutdown(context=context)

    summary = result.summary()
    log(_format_summary(summary))
    if record:
        write_record(record, messages + truth, result, node_name, annotate, loops,
                     duration_ns)
        log(f'recorded inputs and outputs to {record}')
    if summary['missing'] and not allow_missing:
        raise BagError(f'{len(summary["missing"])} of {summary["tracked_frames"]} tracked '
                       f'frames got no box (first stamps: {summary["missing"][:5]}); pass '
                       '--allow-missing to accept that')
    if results_out:
        write_results_file(results_out, result)
        log(f'results: {results_out}')
    return result


def _wait_for_node(node, publishers, node_name, timeout_s, log) -> None:
    deadline = time.monotonic() + timeout_s
    image_topics = [t for t, p in publishers.items() if p.msg_type.__name__ in
                    ('Image', 'CompressedImage')]
    needed = list(image_topics)
    if init_topic(node_name) in publishers:
        needed.append(init_topic(node_name))
    while True:
        missing = [t for t in needed if publishers[t].get_subscription_count() == 0]
        missing += [output_topic(n, node_name) for n in ('bbox', 'status')
                    if node.count_publishers(output_topic(n, node_name)) == 0]
        if not missing:
            time.sleep(0.3)  # let both sides finish matching
            return
        if time.monotonic() > deadline:
            hint = ''
            if any(t.endswith('/compressed') for t in missing):
                hint = ' (start the node with -p image_transport:=compressed)'
            raise BagError(f'no tracker node answered within {timeout_s:g} s: nobody on '
                           f'{missing}{hint}; is `siamsa node` / `ros2 run siamsa_ros tracker` '
                           f'running with the same ROS_DOMAIN_ID?')
        time.sleep(0.05)


def _format_summary(summary: dict) -> str:
    def fmt(dist):
        if not dist:
            return 'n/a'
        return (f'p50 {dist["p50"]:.2f} ms, p90 {dist["p90"]:.2f} ms, p99 {dist["p99"]:.2f} ms, '
                f'max {dist["max"]:.2f} ms')

    return (f'answered {summary["answered"]}/{summary["tracked_frames"]} tracked frames '
            f'({summary["images"]} images played)\n'
            f'  end-to-end latency (image sent -> status received): {fmt(summary["latency_ms"])}\n'
            f'  tracker step (node-reported):                       {fmt(summary["step_ms"])}\n'
            f'  node overhead (end-to-end minus step):              '
            f'{fmt(summary["node_overhead_ms"])}')
