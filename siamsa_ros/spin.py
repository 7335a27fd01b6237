"""Run one node until Ctrl-C: the ``main()`` that the tracker and the controller share."""

from __future__ import annotations

import sys
from typing import Callable, List, Optional

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from siamsa_core.errors import SiamSAError


def spin_node(name: str, make_node: Callable[[], Node],
              on_exit: Optional[Callable[[Node], None]] = None,
              args: Optional[List[str]] = None) -> int:
    """Init rclpy, build the node with ``make_node``, spin it until shutdown; the exit code.

    Ctrl-C or an external shutdown exits 0. A :class:`SiamSAError` (a bad parameter, a model
    that does not load) exits 2 with one line ``name: error: ...`` on stderr. ``on_exit(node)``
    runs before the node is destroyed (the context may already be shut down: print, do not log).
    """
    rclpy.init(args=args)
    node: Optional[Node] = None
    code = 0
    try:
        node = make_node()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SiamSAError as exc:
        print(f'{name}: error: {exc}', file=sys.stderr)
        code = 2
    except RuntimeError:
        # SIGINT shuts the context down from rclpy's signal handler; an executor that was
        # building its wait set, or taking a message, at that moment raises the bindings'
        # RCLError (a RuntimeError subclass, so no private rclpy import is needed) or a plain
        # RuntimeError ("Unable to convert call argument '0' to Python object",
        # seen in the fuzz runs) instead of the exceptions above.
        if rclpy.ok():
            raise
    finally:
        if node is not None:
            if on_exit is not None:
                on_exit(node)
            node.destroy_node()
        rclpy.try_shutdown()
    return code
