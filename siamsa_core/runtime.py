"""Device selection and thread settings."""

from __future__ import annotations

import os
from typing import Optional, Union

import torch

from siamsa_core.errors import ConfigError


def resolve_device(device: Union[str, torch.device, None] = 'cpu') -> torch.device:
    """Turn ``'cpu'``, ``'cuda'``, ``'cuda:N'`` or ``'auto'`` into a usable ``torch.device``.

    ``'auto'`` picks CUDA when available, else the CPU. Asking for CUDA on a machine without it
    is a :class:`ConfigError`, never a silent fall-back.
    """
    if device is None:
        device = 'cpu'
    if isinstance(device, str) and device == 'auto':
        return torch.device('cuda' if torch.cuda.is_available() else 'cpu')
    try:
        resolved = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise ConfigError(f'invalid device {device!r}: {exc}') from None
    if resolved.type == 'cuda':
        if not torch.cuda.is_available():
            raise ConfigError(f'device {device!r} requested but CUDA is not available here')
        if resolved.index is not None and resolved.index >= torch.cuda.device_count():
            raise ConfigError(f'device {device!r} does not exist '
                              f'({torch.cuda.device_count()} CUDA device(s))')
    elif resolved.type != 'cpu':
        raise ConfigError(f'unsupported device {device!r}; use cpu, cuda, cuda:N or auto')
    return resolved


def configure_threads(num_threads: Optional[int] = None) -> int:
    """Set torch's intra-op threads (default: all cores) and keep OpenCV single-threaded.

    On a 2-core machine the network is the only part worth parallelising; OpenCV's own thread
    pool for a 287 px resize costs more in contention than it saves. Returns the thread count.
    """
    import cv2

    if num_threads is None:
        num_threads = os.cpu_count() or 1
    if num_threads < 1:
        raise ConfigError(f'num_threads must be >= 1, got {num_threads}')
    torch.set_num_threads(num_threads)
    cv2.setNumThreads(1)
    return num_threads
