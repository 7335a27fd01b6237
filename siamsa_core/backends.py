"""Inference backends: the small interface between the tracker and a network implementation.

A backend turns crops (numpy) into network outputs (numpy). The tracker only sees this
interface, so torch and other runtimes (ONNX Runtime) are interchangeable behind it.
"""

from __future__ import annotations

import contextlib
from typing import Any, Dict, Optional, Protocol, Tuple

import numpy as np
import torch

from siamsa_core.config import BACKEND_PRECISIONS
from siamsa_core.network.model import OUTPUT_NAMES, SiamSA


class InferenceBackend(Protocol):
    """What the tracker needs from a network implementation."""

    variant: str
    template_size: int
    search_size: int

    def template(self, z_crop: np.ndarray) -> Any:
        """Encode a ``(1, 3, 127, 127)`` float32 BGR crop into opaque template features."""

    def track(self, x_crop: np.ndarray, features: Any) -> Dict[str, np.ndarray]:
        """Map a ``(1, 3, 287, 287)`` float32 crop to float32 outputs ``cls1..shape``."""


PRECISIONS = BACKEND_PRECISIONS['torch']
ONNX_PRECISIONS = BACKEND_PRECISIONS['onnx']


class TorchBackend:
    """Runs a :class:`SiamSA` module with torch on the model's device, without autograd.

    Args:
        model: the network.
        precision: ``'fp32'`` (default, the release's numbers) or ``'bf16'`` (autocast to
            bfloat16: oneDNN uses AMX / AVX-512-BF16 where the CPU has them; outputs change at
            the 1e-2 level, so measure accuracy before relying on it).
    """

    def __init__(self, model: SiamSA, precision: str = 'fp32') -> None:
        from siamsa_core.errors import ConfigError

        if precision not in PRECISIONS:
            raise ConfigError(f'precision must be one of {PRECISIONS}, got {precision!r}')
        self.model = model.eval()
        self.precision = precision
        self.variant = model.config.variant
        self.template_size = model.template_size
        self.search_size = model.search_size

    @property
    def device(self) -> torch.device:
        """Device of the model's parameters."""
        return next(self.model.parameters()).device

    def _tensor(self, crop: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(crop).to(self.device)

    def _context(self):
        if self.precision == 'bf16':
            return torch.autocast(self.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def template(self, z_crop: np.ndarray):
        with torch.no_grad(), self._context():
            return self.model.template(self._tensor(z_crop))

    def track(self, x_crop: np.ndarray, features) -> Dict[str, np.ndarray]:
        with torch.no_grad(), self._context():
            outputs = self.model.track(self._tensor(x_crop), features)
        return {name: outputs[name].float().cpu().numpy() for name in OUTPUT_NAMES}


def as_backend(model_or_backend) -> InferenceBackend:
    """Wrap a :class:`SiamSA` module in a :class:`TorchBackend`; pass a backend through."""
    if isinstance(model_or_backend, SiamSA):
        return TorchBackend(model_or_backend)
    for attribute in ('template', 'track', 'variant', 'template_size', 'search_size'):
        if not hasattr(model_or_backend, attribute):
            raise TypeError(f'{type(model_or_backend).__name__} is neither a SiamSA model nor '
                            f'an inference backend (no {attribute!r})')
    return model_or_backend


class OnnxBackend:
    """Runs the two exported ONNX graphs with ONNX Runtime.

    Args:
        export_dir: a folder written by :func:`siamsa_core.export.export_onnx`.
        providers: ONNX Runtime execution providers in order of preference; default: CUDA and
            TensorRT when this onnxruntime build has them, then the CPU.
        num_threads: intra-op threads of the CPU provider (default: all cores).
        precision: ``'fp32'`` (``track.onnx``) or ``'int8'`` (``track_int8.onnx`` from
            :func:`siamsa_core.quantize.quantize_track_graph`; the template graph stays fp32).
    """

    def __init__(self, export_dir: str, providers=None, num_threads=None,
                 precision: str = 'fp32') -> None:
        import os

        from siamsa_core.errors import ExportError
        from siamsa_core.export import TEMPLATE_FILE, TRACK_FILE, _require_onnx
        from siamsa_core.quantize import TRACK_INT8_FILE

        if precision not in ONNX_PRECISIONS:
            raise ExportError(f'ONNX precision must be one of {ONNX_PRECISIONS}, got '
                              f'{precision!r}')
        _, ort = _require_onnx()
        available = ort.get_available_providers()
        if providers is None:
            providers = [p for p in ('TensorrtExecutionProvider', 'CUDAExecutionProvider')
                         if p in available] + ['CPUExecutionProvider']
        missing = [p for p in providers if p not in available]
        if missing:
            raise ExportError(f'ONNX Runtime providers not available here: {missing} '
                              f'(available: {available})')
        options = ort.SessionOptions()
        options.intra_op_num_threads = num_threads or (os.cpu_count() or 1)
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        sessions, graphs = {}, {}
        track_file = TRACK_INT8_FILE if precision == 'int8' else TRACK_FILE
        for kind, name in (('template', TEMPLATE_FILE), ('track', track_file)):
            path = os.path.join(export_dir, name)
            if not os.path.isfile(path):
                hint = ' --int8 --calibration-dataset DIR' if name == TRACK_INT8_FILE else ''
                raise ExportError(f'{path} not found: export the model with `siamsa export'
                                  f'{hint}`')
            try:
                sessions[kind] = ort.InferenceSession(path, options, providers=providers)
            except Exception as exc:
                raise ExportError(f'ONNX Runtime cannot load {path}: {exc}') from None
            graphs[kind] = (path, sessions[kind].get_modelmeta().custom_metadata_map)
        self._template, self._track = sessions['template'], sessions['track']
        self.precision = precision
        (self.metadata, self.variant, self.template_size,
         self.search_size) = _graph_pair_contract(export_dir, graphs)
        self.providers = self._track.get_providers()
        self._feature_names = [i.name for i in self._track.get_inputs()][1:]

    def template(self, z_crop: np.ndarray):
        return tuple(self._template.run(None, {'template': z_crop}))

    def track(self, x_crop: np.ndarray, features) -> Dict[str, np.ndarray]:
        feeds = {'search': x_crop, **dict(zip(self._feature_names, features))}
        return dict(zip(OUTPUT_NAMES, self._track.run(list(OUTPUT_NAMES), feeds)))


OPENVINO_PRECISIONS = BACKEND_PRECISIONS['openvino']
OPENVINO_REQUIREMENT = 'openvino==2026.4.1'


def _graph_pair_contract(export_dir: str, graphs) -> Tuple[Dict[str, str], str, int, int]:
    """Check a template / track pair's SiamSA metadata; return the track graph's metadata,
    the variant and the template and search crop sizes.

    Args:
        graphs: ``{'template': (path, metadata), 'track': (path, metadata)}``.
    """
    import json

    from siamsa_core.errors import ExportError

    for kind, (path, meta) in graphs.items():
        if meta.get('siamsa.graph') != kind:
            raise ExportError(f'{path} is not a SiamSA {kind} graph (metadata '
                              f'siamsa.graph={meta.get("siamsa.graph")!r})')
    meta_t, meta_k = graphs['template'][1], graphs['track'][1]
    if meta_t.get('siamsa.weights_sha256') != meta_k.get('siamsa.weights_sha256'):
        raise ExportError(f'{export_dir}: template and track graphs come from different '
                          'weights')
    contract = json.loads(meta_k['siamsa.input_contract'])
    return (dict(meta_k), meta_k['siamsa.variant'], contract['template']['template'][-1],
            contract['track']['search'][-1])


def _graph_metadata(path: str) -> Dict[str, str]:
    from siamsa_core.errors import ExportError
    from siamsa_core.export import _require_onnx

    onnx, _ = _require_onnx()
    try:
        proto = onnx.load(path)
    except Exception as exc:  # onnx raises DecodeError, OSError, ...
        raise ExportError(f'cannot read {path}: {exc}') from None
    return {p.key: p.value for p in proto.metadata_props}


class OpenVinoBackend:
    """Runs the two exported ONNX graphs with OpenVINO on the CPU.

    Args:
        export_dir: a folder written by :func:`siamsa_core.export.export_onnx`.
        precision: ``'fp32'`` or ``'bf16'`` (OpenVINO's inference precision hint: AMX /
            AVX-512-BF16 kernels where the CPU has them, f32 elsewhere; outputs change at the
            1e-2 level, so measure accuracy before relying on it). Both graphs run at it.
        num_threads: inference threads (default: all cores); one stream, latency hint: the
            tracker runs batch 1, one frame at a time.
        cache_dir: OpenVINO's compiled-model cache (a restart then skips compilation);
            None: no cache.
    """

    def __init__(self, export_dir: str, precision: str = 'fp32',
                 num_threads: Optional[int] = None, cache_dir: Optional[str] = None) -> None:
        import os

        from siamsa_core.errors import ExportError
        from siamsa_core.export import TEMPLATE_FILE, TRACK_FILE

        if precision not in OPENVINO_PRECISIONS:
            raise ExportError(f'OpenVINO precision must be one of {OPENVINO_PRECISIONS}, got '
                              f'{precision!r}')
        try:
            import openvino
        except ImportError:
            raise ExportError('the openvino backend needs the openvino package: pip install '
                              f"'{OPENVINO_REQUIREMENT}'") from None
        core = openvino.Core()
        if cache_dir:
            os.makedirs(cache_dir, exist_ok=True)
            core.set_property({'CACHE_DIR': cache_dir})
        config = {'INFERENCE_PRECISION_HINT': 'bf16' if precision == 'bf16' else 'f32',
                  'INFERENCE_NUM_THREADS': int(num_threads or (os.cpu_count() or 1)),
                  'PERFORMANCE_HINT': 'LATENCY', 'NUM_STREAMS': 1}
        compiled, graphs = {}, {}
        for kind, name in (('template', TEMPLATE_FILE), ('track', TRACK_FILE)):
            path = os.path.join(export_dir, name)
            if not os.path.isfile(path):
                raise ExportError(f'{path} not found: export the model with `siamsa export`')
            graphs[kind] = (path, _graph_metadata(path))
            try:
                compiled[kind] = core.compile_model(path, 'CPU', config)
            except RuntimeError as exc:
                raise ExportError(f'OpenVINO cannot compile {path}: {exc}') from None
        (self.metadata, self.variant, self.template_size,
         self.search_size) = _graph_pair_contract(export_dir, graphs)
        self._template = compiled['template'].create_infer_request()
        self._track = compiled['track'].create_infer_request()
        self._track_outputs = [compiled['track'].output(n) for n in OUTPUT_NAMES]
        self._template_outputs = list(compiled['template'].outputs)
        self._feature_names = [i.get_any_name() for i in compiled['track'].inputs][1:]
        self.precision = precision

    def template(self, z_crop: np.ndarray):
        results = self._template.infer({'template': z_crop})
        return tuple(np.array(results[o]) for o in self._template_outputs)

    def track(self, x_crop: np.ndarray, features) -> Dict[str, np.ndarray]:
        feeds = {'search': x_crop, **dict(zip(self._feature_names, features))}
        results = self._track.infer(feeds)
        return {name: np.array(results[o]) for name, o in zip(OUTPUT_NAMES, self._track_outputs)}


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
    from siamsa_core.errors import ConfigError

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
        import tempfile

        from siamsa_core.export import export_onnx

        onnx_dir = tempfile.mkdtemp(prefix='siamsa_onnx_')
        export_onnx(model.cpu(), onnx_dir)
        return _runtime_backend(backend, onnx_dir, precision, num_threads)
    runner = _runtime_backend(backend, onnx_dir, precision, num_threads)
    if model is not None:
        from siamsa_core.export import weights_sha256

        if runner.metadata.get('siamsa.weights_sha256') != weights_sha256(model):
            raise ConfigError(f'the graphs in {onnx_dir} were exported from other weights than '
                              'the selected checkpoint: export it again, or leave the '
                              'checkpoint out to run the graphs alone')
    return runner


def _runtime_backend(backend: str, onnx_dir: str, precision: str, num_threads: Optional[int]):
    if backend == 'openvino':
        return OpenVinoBackend(onnx_dir, precision=precision, num_threads=num_threads)
    return OnnxBackend(onnx_dir, num_threads=num_threads, precision=precision)
