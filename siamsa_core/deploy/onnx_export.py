"""ONNX export of SiamSA as two static-shape graphs, and their parity check against torch.

- ``template.onnx``: ``template (1, 3, 127, 127)`` -> ``z4``, ``apn_kernel``, ``psan_kernel``.
- ``track.onnx``: ``search (1, 3, 287, 287)`` + the three template features -> ``cls1``,
  ``cls2``, ``cls3``, ``loc``, ``shape`` (the outputs of :meth:`SiamSA.track`).

Both carry the model config, the input contract, the weights' checksum and the package version
as ONNX metadata, and a ``manifest.json`` beside them says the same. The graphs are plain ONNX
(the depthwise correlation is a grouped ``Conv`` whose weight is a graph input), ready for ONNX
Runtime and TensorRT.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass
from typing import Dict, Iterable, List, Optional, Tuple

import numpy as np
import torch
from torch import nn

from siamsa_core import geometry
from siamsa_core.datasets import UAMTDataset, read_image_bgr
from siamsa_core.deploy.graphs import (FEATURE_NAMES, MANIFEST_FILE, OPSET, TEMPLATE_FILE,
                                       TRACK_FILE, CropPair, require_onnx, weights_sha256)
from siamsa_core.errors import ExportError
from siamsa_core.network.model import OUTPUT_NAMES, SiamSA, TemplateFeatures
from siamsa_core.tracking.backend import InferenceBackend, TorchBackend
from siamsa_core.tracking.crop import crop_subwindow

PARITY_TOLERANCE = 1e-4


class _TemplateGraph(nn.Module):
    def __init__(self, model: SiamSA) -> None:
        super().__init__()
        self.model = model

    def forward(self, template: torch.Tensor) -> Tuple[torch.Tensor, ...]:
        return tuple(self.model.template(template))


class _TrackGraph(nn.Module):
    def __init__(self, model: SiamSA) -> None:
        super().__init__()
        self.model = model

    def forward(self, search, z4, apn_kernel, psan_kernel) -> Tuple[torch.Tensor, ...]:
        outputs = self.model.track(search, TemplateFeatures(z4, apn_kernel, psan_kernel))
        return tuple(outputs[name] for name in OUTPUT_NAMES)


@dataclass
class ExportedModel:
    """Paths and metadata of an export folder."""

    directory: str
    template_path: str
    track_path: str
    metadata: Dict[str, str]


def _contract(model: SiamSA, features: TemplateFeatures) -> Dict[str, object]:
    shapes = {name: list(t.shape) for name, t in zip(FEATURE_NAMES, features)}
    return {
        'template': {'template': [1, 3, model.template_size, model.template_size]},
        'track': {'search': [1, 3, model.search_size, model.search_size], **shapes},
        'dtype': 'float32',
        'pixels': 'BGR, raw 0..255, no normalisation',
        'outputs': list(OUTPUT_NAMES),
    }


def export_onnx(model: SiamSA, out_dir: str, provenance: Optional[Dict[str, str]] = None
                ) -> ExportedModel:
    """Export ``model`` to ``out_dir/template.onnx`` and ``out_dir/track.onnx`` and check them."""
    onnx, _ = require_onnx()
    from siamsa_core._version import __version__

    model = model.eval().cpu()
    os.makedirs(out_dir, exist_ok=True)
    template = torch.zeros(1, 3, model.template_size, model.template_size)
    search = torch.zeros(1, 3, model.search_size, model.search_size)
    with torch.no_grad():
        features = model.template(template)
    metadata = {
        'siamsa.version': __version__,
        'siamsa.variant': model.config.variant,
        'siamsa.model_config': json.dumps(model.config.to_dict()),
        'siamsa.input_contract': json.dumps(_contract(model, features)),
        'siamsa.weights_sha256': weights_sha256(model),
        'siamsa.opset': str(OPSET),
    }
    for key, value in (provenance or {}).items():
        metadata[f'siamsa.provenance.{key}'] = str(value)
    paths = {'template': os.path.join(out_dir, TEMPLATE_FILE),
             'track': os.path.join(out_dir, TRACK_FILE)}
    graphs = {'template': (_TemplateGraph(model), (template,), ['template'],
                           list(FEATURE_NAMES)),
              'track': (_TrackGraph(model), (search, *features),
                        ['search', *FEATURE_NAMES], list(OUTPUT_NAMES))}
    for kind, (module, args, inputs, outputs) in graphs.items():
        try:
            with torch.no_grad(), warnings.catch_warnings():
                # The input checks read static shapes while tracing: expected, shapes are fixed.
                warnings.simplefilter('ignore', torch.jit.TracerWarning)
                # The TorchScript-based exporter is deprecated in favour of torch.export; it is
                # used because it needs no extra packages and gives the same static graph.
                warnings.simplefilter('ignore', DeprecationWarning)
                torch.onnx.export(module, args, paths[kind], dynamo=False, opset_version=OPSET,
                                  input_names=inputs, output_names=outputs,
                                  do_constant_folding=True)
        except Exception as exc:  # the exporter raises many types
            raise ExportError(f'exporting the {kind} graph failed: {exc}') from None
        proto = onnx.load(paths[kind])
        del proto.metadata_props[:]
        for key, value in {**metadata, 'siamsa.graph': kind}.items():
            entry = proto.metadata_props.add()
            entry.key, entry.value = key, value
        try:
            onnx.checker.check_model(proto, full_check=True)
        except Exception as exc:  # the checker raises ValidationError, InferenceError, ...
            raise ExportError(f'the exported {kind} graph fails the ONNX checker: {exc}') from None
        onnx.save(proto, paths[kind])
    manifest = {'files': {k: os.path.basename(v) for k, v in paths.items()}, **metadata}
    with open(os.path.join(out_dir, MANIFEST_FILE), 'w', encoding='utf-8') as handle:
        json.dump(manifest, handle, indent=2)
    return ExportedModel(out_dir, paths['template'], paths['track'], metadata)


def compare_outputs(model: SiamSA, backend: InferenceBackend,
                    pairs: Iterable[Tuple[np.ndarray, np.ndarray]]
                    ) -> Dict[str, float]:
    """Largest absolute difference per output between torch and ``backend`` over crop pairs.

    Args:
        pairs: ``(template crop (1,3,127,127), search crop (1,3,287,287))`` float32 arrays.
    """
    reference = TorchBackend(model)
    worst = {name: 0.0 for name in OUTPUT_NAMES}
    worst.update({name: 0.0 for name in FEATURE_NAMES})
    for z_crop, x_crop in pairs:
        ref_features = reference.template(z_crop)
        features = backend.template(z_crop)
        for name, ref, got in zip(FEATURE_NAMES, ref_features, features):
            worst[name] = max(worst[name], float(np.abs(ref.numpy() - np.asarray(got)).max()))
        ref_out = reference.track(x_crop, ref_features)
        out = backend.track(x_crop, features)
        for name in OUTPUT_NAMES:
            worst[name] = max(worst[name], float(np.abs(ref_out[name] - out[name]).max()))
    return worst


def real_crop_pairs(dataset_root: str, video: str, count: int = 4) -> List[CropPair]:
    """Template / search crops from a real sequence: frame 0's target, later frames' targets."""
    clip = UAMTDataset(dataset_root, [video]).video(video)
    first = read_image_bgr(clip.frame_paths[0])
    x, y, w, h = clip.gt_xywh[0]
    pad = first.mean(axis=(0, 1))
    exemplar, instance = geometry.EXEMPLAR_SIZE, geometry.INSTANCE_SIZE
    s_z = float(geometry.context_size(w, h))
    center = (x + (w - 1) / 2, y + (h - 1) / 2)
    z_crop = crop_subwindow(first, center, exemplar, round(s_z), pad)
    pairs = []
    step = max(1, (len(clip) - 1) // count)
    for index in range(1, len(clip), step)[:count]:
        gx, gy, gw, gh = clip.gt_xywh[index]
        if not np.all(np.isfinite([gx, gy, gw, gh])):
            continue
        frame = read_image_bgr(clip.frame_paths[index])
        x_crop = crop_subwindow(frame, (gx + (gw - 1) / 2, gy + (gh - 1) / 2), instance,
                                round(s_z * instance / exemplar), pad)
        pairs.append((z_crop, x_crop))
    return pairs
