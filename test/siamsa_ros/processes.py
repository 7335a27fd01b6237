"""Start a node as a real process and always clean it up (SIGINT first, then kill)."""

import os
import signal
import subprocess
import sys

VENV_BIN = os.path.dirname(sys.executable)


def siamsa_command(*args):
    """The venv's ``siamsa`` console script with ``args``."""
    return [os.path.join(VENV_BIN, 'siamsa'), *args]


def stop(proc, timeout_s=30.0):
    """SIGINT to the node ``proc`` and its exit code; if it is still running after
    ``timeout_s``, SIGUSR1 first (the node prints every thread's stack into its log,
    ``siamsa_ros.spin``), then SIGKILL, and the code is then -9."""
    proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGUSR1)
        try:
            return proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            return proc.wait(timeout=30)


class NodeProcess:
    """A node process whose output goes to ``log_path``; use as a context manager."""

    def __init__(self, command, log_path, env=None):
        self.log_path = log_path
        self._log = open(log_path, 'w', encoding='utf-8')
        self.proc = subprocess.Popen(command, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=env, stdin=subprocess.DEVNULL)

    def log(self):
        """Everything the process printed so far."""
        if not self._log.closed:
            self._log.flush()
        with open(self.log_path, encoding='utf-8') as handle:
            return handle.read()

    def interrupt(self, timeout_s=30.0):
        """Send SIGINT (Ctrl-C) and return the exit code; a node still running after
        ``timeout_s`` gets its thread stacks printed into the log (``stop``)."""
        return stop(self.proc, timeout_s)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=30)
        self._log.close()
        return False
