"""Start a node as a real process and always clean it up (SIGINT first, then kill)."""

import os
import signal
import subprocess
import sys

VENV_BIN = os.path.dirname(sys.executable)


def siamsa_command(*args):
    """The venv's ``siamsa`` console script with ``args``."""
    return [os.path.join(VENV_BIN, 'siamsa'), *args]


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
        """Send SIGINT (Ctrl-C) and return the exit code."""
        self.proc.send_signal(signal.SIGINT)
        return self.proc.wait(timeout=timeout_s)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=30)
        self._log.close()
        return False
