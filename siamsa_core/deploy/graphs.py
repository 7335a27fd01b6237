"""The exported-graph contract: file names, metadata checks and weight checksums.

Everything the exporter, the quantiser and the ONNX Runtime / OpenVINO backends agree on lives
here, so none of them imports another (the export folder is the only thing they share).
Nothing here imports torch: the runtime backends read graphs where torch is not installed.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import json
from typing import TYPE_CHECKING, Any, Dict, Tuple

import numpy as np

from siamsa_core.config import TRACKER_DEFAULTS_KEY, ModelConfig, check_tracker_defaults
from siamsa_core.errors import ConfigError, ExportError
from siamsa_core.network_io import TemplateFeatures

if TYPE_CHECKING:  # annotations only
    from siamsa_core.network.model import SiamSA

OPSET = 17
TEMPLATE_FILE = 'template.onnx'
TRACK_FILE = 'track.onnx'
TRACK_INT8_FILE = 'track_int8.onnx'
MANIFEST_FILE = 'manifest.json'
TRACKER_DEFAULTS_METADATA = f'siamsa.{TRACKER_DEFAULTS_KEY}'
FEATURE_NAMES = TemplateFeatures._fields

# A template crop (1, 3, 127, 127) and a search crop (1, 3, 287, 287), float32 BGR 0..255.
CropPair = Tuple[np.ndarray, np.ndarray]


def require_onnx() -> Tuple[Any, Any]:
    """Import and return ``(onnx, onnxruntime)``, or raise :class:`ExportError` naming them."""
    try:
        import onnx
        import onnxruntime
    except ImportError as exc:
        raise ExportError(f'ONNX support needs the onnx and onnxruntime packages ({exc}); '
                          'install the pinned versions from requirements.txt') from None
    return onnx, onnxruntime


def require_onnxruntime() -> Any:
    """Import and return ``onnxruntime`` (all that running graphs needs; no ``onnx``), or
    raise :class:`ExportError` naming it."""
    try:
        import onnxruntime
    except ImportError as exc:
        raise ExportError(f'the onnx backend needs the onnxruntime package ({exc}): pip '
                          'install onnxruntime (the pinned version is in requirements.txt)'
                          ) from None
    return onnxruntime


def weights_sha256(model: SiamSA) -> str:
    """SHA-256 over the model's state dict (names, shapes and float32 bytes, in order)."""
    digest = hashlib.sha256()
    for name, tensor in model.state_dict().items():
        digest.update(name.encode())
        digest.update(str(tuple(tensor.shape)).encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return digest.hexdigest()


def graph_pair_contract(export_dir: str, graphs: Dict[str, Tuple[str, Dict[str, str]]]
                        ) -> Tuple[Dict[str, str], str, int, int]:
    """Check a template / track pair's SiamSA metadata; return the track graph's metadata,
    the variant and the template and search crop sizes.

    Args:
        graphs: ``{'template': (path, metadata), 'track': (path, metadata)}``.
    """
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


def model_config_of(metadata: Dict[str, str]) -> Dict[str, object]:
    """The ``siamsa.model_config`` of a graph's metadata as a dict (empty when absent)."""
    try:
        return json.loads(metadata.get('siamsa.model_config', '{}'))
    except ValueError:
        raise ExportError('graph metadata siamsa.model_config is not JSON') from None


def model_option(metadata: Dict[str, str], name: str) -> Any:
    """Field ``name`` of the :class:`~siamsa_core.config.ModelConfig` a graph was exported
    from, or that field's default where its ``siamsa.model_config`` does not name it (every
    graph written before the field existed, and the fields ``to_dict`` leaves out at their
    release values, e.g. ``box_anchor`` 'apn', ``template_context_dim`` 0)."""
    defaults = {f.name: f.default for f in dataclasses.fields(ModelConfig)}
    if name not in defaults:
        raise KeyError(f'ModelConfig has no field {name!r}')
    return model_config_of(metadata).get(name, defaults[name])


def graph_tracker_defaults(metadata: Dict[str, str]) -> Dict[str, Any]:
    """The tracker settings a graph's model records (``siamsa.tracker_defaults``; empty when
    absent), checked (:func:`siamsa_core.config.check_tracker_defaults`).

    Raises:
        ExportError: not JSON, or not valid tracker settings.
    """
    text = metadata.get(TRACKER_DEFAULTS_METADATA)
    if text is None:
        return {}
    try:
        data = json.loads(text)
    except ValueError:
        raise ExportError(f'graph metadata {TRACKER_DEFAULTS_METADATA} is not JSON') from None
    try:
        return check_tracker_defaults(data, 'graph metadata')
    except ConfigError as exc:
        raise ExportError(str(exc)) from None


def graph_pair_paths(export_dir: str, precision: str = 'fp32') -> Dict[str, str]:
    """``{'template': path, 'track': path}`` of a runtime backend's graphs in ``export_dir``.

    ``precision='int8'`` selects ``track_int8.onnx`` (the template graph stays fp32).

    Raises:
        ExportError: a graph is missing (the message says which ``siamsa export`` writes it).
    """
    track_file = TRACK_INT8_FILE if precision == 'int8' else TRACK_FILE
    paths = {}
    for kind, name in (('template', TEMPLATE_FILE), ('track', track_file)):
        path = os.path.join(export_dir, name)
        if not os.path.isfile(path):
            hint = ' --int8 --calibration-dataset DIR' if name == TRACK_INT8_FILE else ''
            raise ExportError(f'{path} not found: export the model with `siamsa export{hint}`')
        paths[kind] = path
    return paths


def graph_metadata(path: str) -> Dict[str, str]:
    """The ``metadata_props`` of the ONNX file at ``path`` as a dict."""
    onnx, _ = require_onnx()
    try:
        proto = onnx.load(path)
    except Exception as exc:  # onnx raises DecodeError, OSError, ...
        raise ExportError(f'cannot read {path}: {exc}') from None
    return {p.key: p.value for p in proto.metadata_props}
