"""ONNX Runtime and OpenVINO inference backends over the two exported graphs.

Both implement :class:`siamsa_core.tracking.backend.InferenceBackend` on a folder written by
:func:`siamsa_core.deploy.onnx_export.export_onnx`; they check its metadata
(:mod:`siamsa_core.deploy.graphs`) and never import the exporter, torch or the ``onnx`` package:
numpy and the runtime are all they need.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Dict, Optional, Sequence, Tuple

import numpy as np

from siamsa_core.config import BACKEND_PRECISIONS
from siamsa_core.deploy.graphs import (graph_pair_contract, graph_pair_paths, model_option,
                                       require_onnxruntime, graph_tracker_defaults)
from siamsa_core.errors import ExportError
from siamsa_core.network_io import OUTPUT_NAMES
from siamsa_core.tracking.crop import CROP_NHWC_UINT8

if TYPE_CHECKING:  # annotations only
    import openvino

ONNX_PRECISIONS = BACKEND_PRECISIONS['onnx']


class OnnxBackend:
    """Runs the two exported ONNX graphs with ONNX Runtime.

    Args:
        export_dir: a folder written by :func:`siamsa_core.deploy.onnx_export.export_onnx`.
        providers: ONNX Runtime execution providers in order of preference; default: CUDA and
            TensorRT when this onnxruntime build has them, then the CPU.
        num_threads: intra-op threads of the CPU provider (default: all cores).
        precision: ``'fp32'`` (``track.onnx``) or ``'int8'`` (``track_int8.onnx`` from
            :func:`siamsa_core.deploy.quantize.quantize_track_graph`; the template graph stays
            fp32).
    """

    def __init__(self, export_dir: str, providers: Optional[Sequence[str]] = None,
                 num_threads: Optional[int] = None,
                 precision: str = 'fp32') -> None:
        if precision not in ONNX_PRECISIONS:
            raise ExportError(f'ONNX precision must be one of {ONNX_PRECISIONS}, got '
                              f'{precision!r}')
        ort = require_onnxruntime()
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
        for kind, path in graph_pair_paths(export_dir, precision).items():
            try:
                sessions[kind] = ort.InferenceSession(path, options, providers=providers)
            except Exception as exc:  # onnxruntime's errors share no base class but Exception
                raise ExportError(f'ONNX Runtime cannot load {path}: {exc}') from None
            graphs[kind] = (path, sessions[kind].get_modelmeta().custom_metadata_map)
        self._template, self._track = sessions['template'], sessions['track']
        self.precision = precision
        (self.metadata, self.variant, self.template_size,
         self.search_size) = graph_pair_contract(export_dir, graphs)
        self.box_anchor = str(model_option(self.metadata, 'box_anchor'))
        self.template_context_dim = float(model_option(self.metadata, 'template_context_dim'))
        self.tracker_defaults = graph_tracker_defaults(self.metadata)
        self.providers = self._track.get_providers()
        self._feature_names = [i.name for i in self._track.get_inputs()][1:]

    def template(self, z_crop: np.ndarray) -> Tuple[np.ndarray, ...]:
        """The three template features of a ``(1, 3, 127, 127)`` crop."""
        return tuple(self._template.run(None, {'template': z_crop}))

    def track(self, x_crop: np.ndarray, features: Sequence[np.ndarray]) -> Dict[str, np.ndarray]:
        """The outputs ``cls1..shape`` for a ``(1, 3, 287, 287)`` crop."""
        feeds = {'search': x_crop, **dict(zip(self._feature_names, features))}
        return dict(zip(OUTPUT_NAMES, self._track.run(list(OUTPUT_NAMES), feeds)))


OPENVINO_PRECISIONS = BACKEND_PRECISIONS['openvino']
OPENVINO_REQUIREMENT = 'openvino==2026.4.1'


class OpenVinoBackend:
    """Runs the two exported ONNX graphs with OpenVINO on the CPU.

    Args:
        export_dir: a folder written by :func:`siamsa_core.deploy.onnx_export.export_onnx`.
        precision: ``'fp32'`` or ``'bf16'`` (OpenVINO's inference precision hint: AMX /
            AVX-512-BF16 kernels where the CPU has them, f32 elsewhere; outputs change at the
            1e-2 level, so measure accuracy before relying on it; both graphs run at it), or
            ``'int8'``: the calibrated QDQ graph ``track_int8.onnx`` of
            :func:`siamsa_core.deploy.quantize.quantize_track_graph` (the same file the ONNX
            backend runs; OpenVINO executes its quantised convolutions with int8 / VNNI / AMX
            kernels and the rest at f32), the template graph at f32.
        num_threads: inference threads (default: all cores); one stream, latency hint: the
            tracker runs batch 1, one frame at a time.
        cache_dir: OpenVINO's compiled-model cache (a restart then skips compilation);
            None: no cache.

    The tracker's crops come as ``(1, S, S, 3)`` uint8 (``crop_format``): the compiled graphs
    take them as they are and convert to float and to the network's layout themselves, which
    is faster than numpy's transpose and float copy and gives the same values. ``(1, 3, S, S)``
    float32 inputs work too (through graphs compiled for them on first use).
    """

    crop_format = CROP_NHWC_UINT8

    def __init__(self, export_dir: str, precision: str = 'fp32',
                 num_threads: Optional[int] = None, cache_dir: Optional[str] = None) -> None:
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
        # f32 is explicit: on AMX CPUs OpenVINO would pick bf16 by itself.
        config = {'INFERENCE_PRECISION_HINT': 'bf16' if precision == 'bf16' else 'f32',
                  'INFERENCE_NUM_THREADS': int(num_threads or (os.cpu_count() or 1)),
                  'PERFORMANCE_HINT': 'LATENCY', 'NUM_STREAMS': 1}
        graphs = {kind: (path, _openvino_metadata(core, path))
                  for kind, path in graph_pair_paths(export_dir, precision).items()}
        (self.metadata, self.variant, self.template_size,
         self.search_size) = graph_pair_contract(export_dir, graphs)
        self.box_anchor = str(model_option(self.metadata, 'box_anchor'))
        self.template_context_dim = float(model_option(self.metadata, 'template_context_dim'))
        self.tracker_defaults = graph_tracker_defaults(self.metadata)
        self.precision = precision
        self._core, self._config = core, config
        self._paths = {kind: path for kind, (path, _) in graphs.items()}
        # Infer requests per (graph, input dtype): uint8 NHWC now, float32 NCHW on first use.
        self._requests: Dict[Tuple[str, str], 'openvino.InferRequest'] = {}
        for kind in self._paths:
            self._request(kind, np.dtype(np.uint8))
        self._feature_names = [i.get_any_name()
                               for i in self._requests['track', 'uint8'].model_inputs][1:]

    def _request(self, kind: str, dtype: np.dtype) -> 'openvino.InferRequest':
        """The infer request of graph ``kind`` for crops of ``dtype`` (compiled on first use)."""
        key = (kind, 'uint8' if dtype == np.uint8 else 'float32')
        if key not in self._requests:
            import openvino
            from openvino.preprocess import PrePostProcessor

            path = self._paths[kind]
            try:
                model = self._core.read_model(path)
                if key[1] == 'uint8':
                    ppp = PrePostProcessor(model)
                    crop = ppp.input(model.inputs[0].get_any_name())
                    crop.tensor().set_element_type(openvino.Type.u8).set_layout(
                        openvino.Layout('NHWC'))
                    crop.model().set_layout(openvino.Layout('NCHW'))
                    model = ppp.build()
                compiled = self._core.compile_model(model, 'CPU', self._config)
            except RuntimeError as exc:
                raise ExportError(f'OpenVINO cannot compile {path}: {exc}') from None
            self._requests[key] = compiled.create_infer_request()
        return self._requests[key]

    def template(self, z_crop: np.ndarray) -> Tuple[np.ndarray, ...]:
        """The three template features of a ``(1, 127, 127, 3)`` uint8 (or NCHW float32) crop."""
        request = self._request('template', z_crop.dtype)
        results = request.infer({0: z_crop}, share_inputs=True)
        return tuple(np.array(results[o]) for o in request.model_outputs)

    def track(self, x_crop: np.ndarray, features: Sequence[np.ndarray]) -> Dict[str, np.ndarray]:
        """The outputs ``cls1..shape`` for a ``(1, 287, 287, 3)`` uint8 (or NCHW float32) crop."""
        request = self._request('track', x_crop.dtype)
        feeds = {0: x_crop, **dict(zip(self._feature_names, features))}
        # Shared, not copied: the crop and the features are contiguous and outlive the call.
        results = request.infer(feeds, share_inputs=True)
        return {name: np.array(results[name]) for name in OUTPUT_NAMES}


def _openvino_metadata(core: 'openvino.Core', path: str) -> Dict[str, str]:
    """The ONNX ``metadata_props`` of ``path`` as OpenVINO reads them (``rt_info['framework']``).

    Raises:
        ExportError: the file cannot be read.
    """
    try:
        rt_info = core.read_model(path).get_rt_info()
    except RuntimeError as exc:
        raise ExportError(f'cannot read {path}: {exc}') from None
    if 'framework' not in rt_info:
        return {}
    return {key: value.astype(str) for key, value in rt_info['framework'].items()}
