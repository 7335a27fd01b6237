"""``spin_node``: the exit codes and the clean-up that the tracker and the controller share."""

import pytest
import rclpy
from rclpy.node import Node

from siamsa_core.errors import ConfigError
from siamsa_ros.spin import spin_node


class RaisingNode(Node):
    """Raises ``error`` from a timer callback, optionally after shutting the context down."""

    def __init__(self, error, shut_down_first=False):
        super().__init__('spin_test')
        self.error, self.shut_down_first = error, shut_down_first
        self.create_timer(0.01, self._fire)

    def _fire(self):
        if self.shut_down_first:
            rclpy.shutdown()
        raise self.error


def test_ctrl_c_exits_0_and_runs_on_exit_before_destroying_the_node():
    seen = []
    code = spin_node('spin_test', lambda: RaisingNode(KeyboardInterrupt()),
                     on_exit=lambda node: seen.append(node.get_name()), args=[])
    assert code == 0 and seen == ['spin_test']
    assert not rclpy.ok()


def test_a_siamsa_error_exits_2_with_one_line(capsys):
    def make():
        raise ConfigError('threads must be at least 1, got 0')

    assert spin_node('tracker', make, args=[]) == 2
    assert capsys.readouterr().err == 'tracker: error: threads must be at least 1, got 0\n'
    assert not rclpy.ok()


def test_a_runtime_error_after_shutdown_is_the_ctrl_c_race_and_exits_0():
    assert spin_node('spin_test', lambda: RaisingNode(RuntimeError('RCLError'), True),
                     args=[]) == 0


def test_a_runtime_error_while_running_is_not_swallowed():
    with pytest.raises(RuntimeError, match='boom'):
        spin_node('spin_test', lambda: RaisingNode(RuntimeError('boom')), args=[])
    assert not rclpy.ok()


def test_only_the_rclpy_teardown_artefact_is_silenced(monkeypatch):
    import sys
    import types

    from rclpy.task import Future

    from siamsa_ros.spin import ignore_rclpy_teardown_artefact

    def unraisable(function, error):
        return types.SimpleNamespace(exc_type=type(error), exc_value=error, exc_traceback=None,
                                     err_msg=None, object=function)

    reported = []
    monkeypatch.setattr(sys, '__unraisablehook__', reported.append)  # the default hook
    artefact = unraisable(Future.__del__,
                          AttributeError("'Task' object has no attribute '_exception'"))
    ignore_rclpy_teardown_artefact(artefact)
    interrupted = unraisable(Future.__del__, KeyboardInterrupt())
    ignore_rclpy_teardown_artefact(interrupted)
    assert reported == []
    assert Future.__del__.__qualname__ == 'Future.__del__'  # what the filter matches
    other = unraisable(Future.__del__, ValueError('something else'))
    ignore_rclpy_teardown_artefact(other)
    elsewhere = unraisable(test_only_the_rclpy_teardown_artefact_is_silenced,
                           AttributeError("'Task' object has no attribute '_exception'"))
    ignore_rclpy_teardown_artefact(elsewhere)
    interrupted_elsewhere = unraisable(test_only_the_rclpy_teardown_artefact_is_silenced,
                                       KeyboardInterrupt())
    ignore_rclpy_teardown_artefact(interrupted_elsewhere)
    assert reported == [other, elsewhere, interrupted_elsewhere]
