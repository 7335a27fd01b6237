"""``ros2 run siamsa_ros console`` / ``siamsa console``: the bridge node and the web server.

The ROS executor spins the bridge in a thread of its own; the web server runs in the main
thread's event loop. Ctrl-C (SIGINT) or SIGTERM stops both and exits 0; bad parameters exit 2
with one line on stderr. The process lowers its own CPU priority first (``nice``, 10 by
default), so that on a saturated robot CPU the tracker's step is not the one that waits.
"""

from __future__ import annotations

import os
import sys
import threading
from typing import Any, List, Optional

from siamsa_core.errors import SiamSAError
from siamsa_ros.console.bridge import CONSOLE_NODE_NAME


def lower_priority(increment: int, logger: Any) -> int:
    """Add ``increment`` to this process's niceness (``os.nice``); return the niceness after.

    0 leaves it. Raising it needs no privilege; where the OS refuses, a warning, and it runs
    on.
    """
    if increment <= 0 or not hasattr(os, 'nice'):
        return os.nice(0) if hasattr(os, 'nice') else 0
    try:
        niceness = os.nice(increment)
    except OSError as exc:
        logger.warning(f'could not lower the console\'s priority (nice {increment}): {exc}')
        return os.nice(0)
    logger.info(f'running at niceness {niceness}: the tracker\'s step comes first on a busy CPU')
    return niceness


def main(args: Optional[List[str]] = None) -> int:
    """Run the console until SIGINT / SIGTERM; the exit code."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from siamsa_ros.console.bridge import ConsoleBridge
    from siamsa_ros.console.server import ConsoleServer, run_server

    # The web server's event loop handles SIGINT / SIGTERM and stops the ROS side after it.
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    spinner = None
    try:
        node = ConsoleBridge()
        settings = node.settings
        lower_priority(settings.nice, node.get_logger())
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spinner = threading.Thread(target=executor.spin, name='ros-spin', daemon=True)
        spinner.start()
        server = ConsoleServer(node, settings.token, settings.history_s)
        node.get_logger().info(f'talking to the tracker {settings.tracker!r}; image from '
                               f'{node.image_topic} (while a browser is connected)')

        def announce(text: str) -> None:
            node.get_logger().info(text)
            print(f'{CONSOLE_NODE_NAME}: {text}', flush=True)
        run_server(server, settings.host, settings.port, announce)
    except SiamSAError as exc:
        print(f'{CONSOLE_NODE_NAME}: error: {exc}', file=sys.stderr)
        return 2
    except OSError as exc:  # the port is taken, the address does not exist
        print(f'{CONSOLE_NODE_NAME}: error: cannot listen: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        pass
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        if spinner is not None:
            spinner.join(timeout=5.0)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def console_main() -> None:
    """Console-script entry point ``console`` (``ros2 run siamsa_ros console``)."""
    sys.exit(main())


if __name__ == '__main__':
    console_main()
