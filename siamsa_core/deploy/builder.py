"""The one factory of inference backends, used by the CLI and the ROS node alike."""

from __future__ import annotations

import tempfile
from typing import Optional

from siamsa_core.config import BACKEND_PRECISIONS
from siamsa_core.deploy.graphs import weights_sha256
from siamsa_core.deploy.onnx_export import export_onnx
from siamsa_core.deploy.runtimes import OnnxBackend, OpenVinoBackend
from siamsa_core.errors import ConfigError
from siamsa_core.network.model import SiamSA
from siamsa_core.tracking.backend import TorchBackend


def build_backend(model: Optional[SiamSA], backend: str = 'torch', precision: str = 'fp32',
                  onnx_dir: Optional[str] = None, num_threads: Optional[int] = None):
    """The inference backend that the CLI options and node parameters select.

    Args:
        model: the loaded network (None only with ``backend='onnx'`` / ``'openvino'`` and an
            ``onnx_dir``).
        backend: ``'torch'``, ``'onnx'`` (ONNX Runtime) or ``'openvino'``.
        precision: torch: ``'fp32'`` or ``'bf16'``; onnx: ``'fp32'`` or ``'int8'``; openvino:
            ``'fp32'`` or ``'bf16'``.
        onnx_dir: graphs from ``siamsa export`` (int8 needs ``--int8``); default for fp32: the
            model exported to a new temporary folder.
        num_threads: ONNX Runtime intra-op threads (default: all cores).

    Raises:
        ConfigError: an unknown backend or a precision the backend does not have.
    """
    if backend not in BACKEND_PRECISIONS:
        raise ConfigError(f'backend must be one of {tuple(BACKEND_PRECISIONS)}, got {backend!r}')
    if precision not in BACKEND_PRECISIONS[backend]:
        raise ConfigError(f'the {backend} backend runs {BACKEND_PRECISIONS[backend]}, not '
                          f'{precision!r}')
    if backend == 'torch':
        if model is None:
            raise ConfigError('the torch backend needs a model (checkpoint)')
        return TorchBackend(model, precision)
    if onnx_dir is None:
        if precision == 'int8':
            raise ConfigError('int8 needs calibrated graphs: run `siamsa export --int8 '
                              '--calibration-dataset DIR --out DIR` and pass that folder')
        if model is None:
            raise ConfigError('the onnx backend needs a model or an export folder')
        onnx_dir = tempfile.mkdtemp(prefix='siamsa_onnx_')
        export_onnx(model.cpu(), onnx_dir)
        return _runtime_backend(backend, onnx_dir, precision, num_threads)
    runner = _runtime_backend(backend, onnx_dir, precision, num_threads)
    if model is not None:
        if runner.metadata.get('siamsa.weights_sha256') != weights_sha256(model):
            raise ConfigError(f'the graphs in {onnx_dir} were exported from other weights than '
                              'the selected checkpoint: export it again, or leave the '
                              'checkpoint out to run the graphs alone')
    return runner


def _runtime_backend(backend: str, onnx_dir: str, precision: str, num_threads: Optional[int]):
    if backend == 'openvino':
        return OpenVinoBackend(onnx_dir, precision=precision, num_threads=num_threads)
    return OnnxBackend(onnx_dir, num_threads=num_threads, precision=precision)
