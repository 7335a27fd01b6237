"""Helpers shared by the scripts that start the ROS 2 node as a process and watch it."""

import time


def proc_status_kb(pid, field):
    """A ``/proc/<pid>/status`` field (``VmRSS``, ``VmHWM``) in kB; None when it is missing or
    the process is gone."""
    try:
        with open(f'/proc/{pid}/status', encoding='ascii') as handle:
            for line in handle:
                if line.startswith(field + ':'):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def node_pid(pid, timeout_s=10.0):
    """The process that runs the node: the ROS wheels re-execute Python once at start-up, so it
    is ``pid``'s first child, or ``pid`` itself when that already runs ``siamsa`` (or is gone)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            with open(f'/proc/{pid}/task/{pid}/children', encoding='ascii') as handle:
                children = handle.read().split()
            if children:
                return int(children[0])
            with open(f'/proc/{pid}/cmdline', 'rb') as handle:
                if b'siamsa' in handle.read():
                    return pid
        except OSError:
            return pid
        time.sleep(0.05)
    return pid
