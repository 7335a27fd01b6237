"""Device selection and thread settings; torch is imported only where a torch setting is made.

The ONNX Runtime / OpenVINO inference path calls :func:`configure_threads` with
``torch_threads=False`` and never loads torch, so it runs where torch is not installed.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any, Optional, Union

from siamsa_core.errors import ConfigError

if TYPE_CHECKING:  # annotations only
    import torch

# What to do when torch is missing: the torch backend and checkpoint loading need it, the
# exported graphs (`backend onnx` / `openvino`) do not. The `torch` extra of setup.py names
# the package; the CPU build comes from PyTorch's own index (PyPI's default build is CUDA).
TORCH_INSTALL_HINT = ("install the 'torch' extra (pip install '.[torch]' in the source tree; "
                      'better the CPU build: pip install torch --index-url '
                      'https://download.pytorch.org/whl/cpu), or run exported graphs without '
                      'torch: backend onnx (or openvino) with the bundled graphs or an '
                      'onnx_dir from `siamsa export`')


def torch_available() -> bool:
    """Whether ``import torch`` succeeds here (imports it when it does)."""
    try:
        import torch  # noqa: F401
    except ImportError:
        return False
    return True


def openvino_available() -> bool:
    """Whether the ``openvino`` package is installed (not imported)."""
    import importlib.util
    try:
        return importlib.util.find_spec('openvino') is not None
    except (ImportError, ValueError):  # a blocking import hook, or a broken install
        return False


def openvino_cpu_has_bf16() -> bool:
    """Whether OpenVINO's CPU plugin runs bf16 natively here (AMX or AVX-512-BF16)."""
    try:
        import openvino
        capabilities = openvino.Core().get_property('CPU', 'OPTIMIZATION_CAPABILITIES')
    except (ImportError, RuntimeError):  # no openvino, or no CPU plugin: run fp32
        return False
    return 'BF16' in [str(c).upper() for c in capabilities]


# What bf16 costs torch where :func:`torch_cpu_has_bf16` is False (said by the backend note and
# the trainer's warning).
TORCH_EMULATED_BF16 = ('this CPU has no bf16 kernels (AVX-512 or AMX): torch emulates bf16, '
                       'about 4x slower than fp32 (a training step of the bundled recipe: 12.6 '
                       'against 3.3 s on one thread of an AMD EPYC without AVX-512)')


def torch_cpu_has_bf16() -> bool:
    """Whether torch's CPU kernels have a bf16 path here (oneDNN: AVX-512 or AMX).

    False without torch, and on CPUs without AVX-512 (e.g. AVX2 only), where bf16 autocast is
    emulated (:data:`TORCH_EMULATED_BF16`).
    """
    try:
        import torch
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (ImportError, AttributeError, RuntimeError):
        return False


def require_torch(what: str) -> Any:
    """Import and return torch, or raise one :class:`ConfigError` saying how to get it.

    Args:
        what: what needs torch, for the message (e.g. ``'the torch backend'``).
    """
    try:
        import torch
    except ImportError as exc:
        raise ConfigError(f'{what} needs PyTorch, which is not importable here ({exc}): '
                          f'{TORCH_INSTALL_HINT}') from None
    return torch


def resolve_device(device: Union[str, 'torch.device', None] = 'cpu') -> 'torch.device':
    """Turn ``'cpu'``, ``'cuda'``, ``'cuda:N'`` or ``'auto'`` into a usable ``torch.device``.

    ``'auto'`` picks CUDA when available, else the CPU. Asking for CUDA on a machine without it
    is a :class:`ConfigError`, never a silent fall-back.
    """
    torch = require_torch('choosing a torch device')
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


def configure_threads(num_threads: Optional[int] = None, torch_threads: bool = True) -> int:
    """Set torch's intra-op threads (default: all cores) and keep OpenCV single-threaded.

    On a 2-core machine the network is the only part worth parallelising; OpenCV's own thread
    pool for a 287 px resize costs more in contention than it saves. Returns the thread count.

    Args:
        num_threads: threads, >= 1; None: all cores.
        torch_threads: also set torch's count (imports torch); False for the runtime backends,
            which take their thread count themselves and must not need torch.
    """
    import cv2

    if num_threads is None:
        num_threads = os.cpu_count() or 1
    if num_threads < 1:
        raise ConfigError(f'num_threads must be >= 1, got {num_threads}')
    if torch_threads:
        require_torch('setting torch threads').set_num_threads(num_threads)
    cv2.setNumThreads(1)
    return num_threads
