"""Int8 quantisation of the exported track graph with ONNX Runtime, calibrated on real crops.

Only ``track.onnx`` (run every frame) is quantised; ``template.onnx`` runs once per target and
stays fp32. Weights are int8 per output channel, activations uint8 per tensor with ranges
calibrated (min/max) on template / search crop pairs cut from real sequences around their
ground truth, as the tracker cuts them. The result, ``track_int8.onnx``, is a QDQ graph (the
form TensorRT reads too) carrying the fp32 graph's metadata plus ``siamsa.precision = int8``
and the calibration set; :class:`siamsa_core.deploy.runtimes.OnnxBackend` runs it with
``precision='int8'``.

Int8 changes the outputs (about 1e-2 of their range): measure the tracking accuracy on your data
(``siamsa eval``) before using it; the README gives the figures on ``datasets/val``.
"""

from __future__ import annotations

import json
import os
import tempfile
from typing import Dict, List, Sequence

import numpy as np

from siamsa_core.config import RELEASE_BACKBONE
from siamsa_core.deploy.graphs import (FEATURE_NAMES, MANIFEST_FILE, TEMPLATE_FILE, TRACK_FILE,
                                       TRACK_INT8_FILE, CropPair, model_option,
                                       require_onnx)
from siamsa_core.deploy.onnx_export import real_crop_pairs
from siamsa_core.errors import ExportError
# Quantised op types: every convolution (backbone, SE, heads, the correlations) and the
# attention matrix products.
QUANTIZED_OPS = ('Conv', 'MatMul')
# Node-name prefixes kept in fp32: the pretrained EfficientNet features (depthwise convolutions
# and ReLU6 with per-tensor uint8 activations). Measured on datasets/val with the round-3
# correlation-prior model: ORT int8 of the whole graph 0.293 AUC against fp32 0.414; with these
# nodes in fp32 0.416 (OpenVINO running that graph: 0.394). AlexNet graphs have no such nodes.
FP32_NODE_PREFIXES = ('/backbone/features/',)


def calibration_pairs(dataset_root: str, videos: Sequence[str] = (),
                      pairs_per_video: int = 8) -> List[CropPair]:
    """Template / search crop pairs from real sequences of a UAMT-layout dataset.

    Args:
        dataset_root: dataset folder (``data_seq/`` + ``anno/``).
        videos: videos to cut from (default: all of them).
        pairs_per_video: search crops per video, spread over its frames.

    Returns:
        ``(template (1, 3, 127, 127), search (1, 3, 287, 287))`` float32 BGR 0..255 pairs.
    """
    from siamsa_core.datasets import UAMTDataset

    names = list(videos) or UAMTDataset(dataset_root).video_names
    pairs: List[CropPair] = []
    for name in names:
        pairs += real_crop_pairs(dataset_root, name, pairs_per_video)
    if not pairs:
        raise ExportError(f'no calibration crops in {dataset_root} (videos {names})')
    return pairs


def quantize_track_graph(export_dir: str, pairs: Sequence[CropPair],
                         calibration: str = '') -> str:
    """Write ``export_dir/track_int8.onnx``, calibrated on ``pairs``; returns its path.

    Args:
        export_dir: a folder written by :func:`siamsa_core.deploy.onnx_export.export_onnx`.
        pairs: calibration crop pairs (see :func:`calibration_pairs`); the template features
            fed to the track graph come from ``template.onnx`` on each pair's template crop.
        calibration: a description of the calibration set, stored as metadata.
    """
    onnx, ort = require_onnx()
    from onnxruntime.quantization import (CalibrationDataReader, CalibrationMethod,
                                          QuantFormat, QuantType, quantize_static)
    from onnxruntime.quantization.shape_inference import quant_pre_process

    track_path = os.path.join(export_dir, TRACK_FILE)
    template_path = os.path.join(export_dir, TEMPLATE_FILE)
    for path in (track_path, template_path):
        if not os.path.isfile(path):
            raise ExportError(f'{path} not found: export the model with `siamsa export` first')
    if not pairs:
        raise ExportError('int8 calibration needs at least one crop pair')
    encoder = ort.InferenceSession(template_path, providers=['CPUExecutionProvider'])
    feeds: List[Dict[str, np.ndarray]] = []
    for z_crop, x_crop in pairs:
        features = encoder.run(None, {'template': z_crop})
        feeds.append({'search': x_crop, **dict(zip(FEATURE_NAMES, features))})

    class _Reader(CalibrationDataReader):
        def __init__(self) -> None:
            self._feeds = iter(feeds)

        def get_next(self):
            return next(self._feeds, None)

    out_path = os.path.join(export_dir, TRACK_INT8_FILE)
    metadata = {p.key: p.value for p in onnx.load(track_path).metadata_props}
    with tempfile.TemporaryDirectory(prefix='siamsa_int8_') as work:
        prepared = os.path.join(work, 'track_prepared.onnx')
        quant_pre_process(track_path, prepared)
        keep_fp32 = [node.name for node in onnx.load(prepared).graph.node
                     if node.name.startswith(FP32_NODE_PREFIXES)]
        backbone = str(model_option(metadata, 'backbone'))
        if backbone != RELEASE_BACKBONE and not keep_fp32:
            # The prefixes are module paths: a renamed module would quantise the pretrained
            # features silently (and cost the accuracy measured above).
            raise ExportError(f'{track_path}: no node of the {backbone} backbone matches '
                              f'{FP32_NODE_PREFIXES}, the nodes int8 keeps in fp32')
        quantize_static(prepared, out_path, _Reader(), quant_format=QuantFormat.QDQ,
                        per_channel=True, activation_type=QuantType.QUInt8,
                        weight_type=QuantType.QInt8, op_types_to_quantize=list(QUANTIZED_OPS),
                        nodes_to_exclude=keep_fp32,
                        calibrate_method=CalibrationMethod.MinMax)
    proto = onnx.load(out_path)
    del proto.metadata_props[:]
    metadata.update({'siamsa.precision': 'int8', 'siamsa.calibration': calibration,
                     'siamsa.calibration_pairs': str(len(feeds))})
    for key, value in metadata.items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(proto)
    onnx.save(proto, out_path)
    manifest_path = os.path.join(export_dir, MANIFEST_FILE)
    if os.path.isfile(manifest_path):
        with open(manifest_path, encoding='utf-8') as handle:
            manifest = json.load(handle)
        manifest.setdefault('files', {})['track_int8'] = TRACK_INT8_FILE
        manifest['siamsa.int8_calibration'] = calibration
        with open(manifest_path, 'w', encoding='utf-8') as handle:
            json.dump(manifest, handle, indent=2)
    return out_path
