"""Run one node until Ctrl-C: the ``main()`` that the tracker and the controller share."""

from __future__ import annotations

import faulthandler
import signal
import sys
from typing import Callable, List, Optional

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

from siamsa_core.errors import SiamSAError


def ignore_rclpy_teardown_artefact(unraisable: 'sys.UnraisableHookArgs') -> None:
    """``sys.unraisablehook`` that drops two known SIGINT teardown artefacts, reports the rest.

    A SIGINT that lands while the executor constructs a callback ``Task`` leaves a half-built
    object, and its ``Future.__del__`` then raises ``AttributeError: ... '_exception'`` during
    garbage collection. A SIGINT that lands while a ``Future.__del__`` runs raises the
    ``KeyboardInterrupt`` inside it (one CI fuzz run, 2026-12-25). Either is printed as
    "Exception ignored in ..." with a traceback. Nothing is lost: rclpy's SIGINT handler has
    already shut the context down, so the node stops all the same. Everything else goes to
    the default hook.
    """
    function = getattr(unraisable.object, '__qualname__', '')
    if function == 'Future.__del__':
        if (isinstance(unraisable.exc_value, AttributeError)
                and "'_exception'" in str(unraisable.exc_value)):
            return
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            return
    sys.__unraisablehook__(unraisable)


def _spin_until_shutdown(node: Node, poll_s: float = 0.5) -> None:
    """``rclpy.spin(node)``, but the wait returns every ``poll_s`` s to check the context.

    With the OpenVINO backend loaded, a SIGTERM sometimes shut the context down without
    waking an executor blocked in an unbounded wait, and the node never stopped (about 2 of
    5 runs of ``test_process.py``'s SIGTERM case, none of 5 with ONNX Runtime); a bounded
    wait sees the shutdown within ``poll_s``.
    """
    from rclpy.executors import SingleThreadedExecutor

    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while node.context.ok():
            executor.spin_once(timeout_sec=poll_s)
    finally:
        executor.shutdown()


def spin_node(name: str, make_node: Callable[[], Node],
              on_exit: Optional[Callable[[Node], None]] = None,
              args: Optional[List[str]] = None) -> int:
    """Init rclpy, build the node with ``make_node``, spin it until shutdown; the exit code.

    Ctrl-C or an external shutdown exits 0. A :class:`SiamSAError` (a bad parameter, a model
    that does not load) exits 2 with one line ``name: error: ...`` on stderr. ``on_exit(node)``
    runs before the node is destroyed (the context may already be shut down: print, do not log).
    Installs :func:`ignore_rclpy_teardown_artefact` as the process's unraisable hook where the
    default one is in place, and (POSIX) makes ``SIGUSR1`` print every thread's Python stack
    to stderr without stopping the node (``kill -USR1 <pid>``: where a node that seems stuck,
    or slow to stop, is).
    """
    if sys.unraisablehook is sys.__unraisablehook__:  # not where a host (pytest) set its own
        sys.unraisablehook = ignore_rclpy_teardown_artefact
    if hasattr(signal, 'SIGUSR1') and sys.stderr is not None:
        try:
            faulthandler.register(signal.SIGUSR1, file=sys.stderr, all_threads=True)
        except (RuntimeError, ValueError, OSError, AttributeError):
            pass  # no usable stderr file descriptor (e.g. a host that replaced it)
    rclpy.init(args=args)
    node: Optional[Node] = None
    code = 0
    try:
        node = make_node()
        _spin_until_shutdown(node)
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
