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
from typing import Any, Dict, Iterable, List, Optional, Tuple

import numpy as np
import torch
from torch import nn

from siamsa_core import geometry
from siamsa_core.datasets import UAMTDataset, read_image_bgr
from siamsa_core.config import TRACKER_DEFAULTS_KEY, tracker_defaults_as_json
from siamsa_core.deploy.graphs import (FEATURE_NAMES, MANIFEST_FILE, OPSET, TEMPLATE_FILE,
                                       TRACK_FILE, TRACKER_DEFAULTS_METADATA, CropPair,
                                       require_onnx, weights_sha256)
from siamsa_core.errors import ExportError
from siamsa_core.network.model import OUTPUT_NAMES, SiamSA, TemplateFeatures
from siamsa_core.tracking.backend import InferenceBackend, TorchBackend
from siamsa_core.tracking.crop import crop_in_format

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
    """Export ``model`` to ``out_dir/template.onnx`` and ``out_dir/track.onnx`` and check them.

    The metadata carries the model's config, input contract, weights' SHA-256, ``provenance``
    and the tracker settings its checkpoint records (``siamsa.tracker_defaults``, JSON).
    """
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
    tracker_defaults = getattr(model, 'checkpoint_metadata', {}).get(TRACKER_DEFAULTS_KEY)
    if tracker_defaults:
        metadata[TRACKER_DEFAULTS_METADATA] = json.dumps(
            tracker_defaults_as_json(tracker_defaults))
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
        fold_odd_sample_convs(proto.graph)
        drop_unused_constants(proto.graph)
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


_INT64_MAX = 2 ** 63 - 1


def drop_unused_constants(graph: Any) -> int:
    """Remove initializers and ``Constant`` nodes that no node and no graph output reads, in
    place; return how many were removed.

    The folded slices (:func:`fold_odd_sample_convs`) leave their starts / ends / axes / steps
    behind; ONNX Runtime would remove them at every session start with one warning each
    ("Removing initializer ... It is not used by any node"). Graph inputs are left alone.
    """
    removed = 0
    while True:
        used = {name for node in graph.node for name in node.input}
        used |= {o.name for o in graph.output}
        for node in graph.node:  # inputs of subgraphs (If / Loop bodies) count too
            for attribute in node.attribute:
                if attribute.g is not None:
                    used |= {n for sub in attribute.g.node for n in sub.input}
        unused_nodes = [n for n in graph.node if n.op_type == 'Constant'
                        and not any(out in used for out in n.output)]
        unused_inits = [i for i in graph.initializer if i.name not in used]
        if not unused_nodes and not unused_inits:
            return removed
        dropped = {id(n) for n in unused_nodes}
        kept_nodes = [n for n in graph.node if id(n) not in dropped]
        kept_inits = [i for i in graph.initializer if i.name in used]
        del graph.node[:]
        graph.node.extend(kept_nodes)
        del graph.initializer[:]
        graph.initializer.extend(kept_inits)
        removed += len(unused_nodes) + len(unused_inits)


def fold_odd_sample_convs(graph: Any) -> int:
    """Fold ``Conv (stride 1) -> Slice [1::2]`` on a spatial axis into one stride-2 ``Conv``
    with asymmetric padding, in place; return how many axes were folded.

    :class:`~siamsa_core.network.efficientnet.SamePadConv2d` writes TensorFlow's
    ``(k//2 - 1, k//2)`` "same" padding of a stride-2 conv as the stride-1 conv with padding
    ``k // 2`` sampled at odd positions (torch has no asymmetric conv padding); ONNX ``Conv``
    has it, and the folded conv computes a quarter of the outputs. The same windows, so the
    same sums.
    """
    from onnx import numpy_helper

    constants = {i.name: numpy_helper.to_array(i) for i in graph.initializer}
    for node in graph.node:
        if node.op_type == 'Constant' and node.attribute and node.attribute[0].name == 'value':
            constants[node.output[0]] = numpy_helper.to_array(node.attribute[0].t)
    consumers: Dict[str, List[Any]] = {}
    for node in graph.node:
        for name in node.input:
            consumers.setdefault(name, []).append(node)
    graph_outputs = {o.name for o in graph.output}

    def odd_sample_axis(node: Any) -> Optional[int]:
        if node.op_type != 'Slice' or len(node.input) != 5:
            return None
        try:
            starts, ends, axes, steps = (constants[n].tolist() for n in node.input[1:])
        except KeyError:
            return None
        if starts == [1] and ends == [_INT64_MAX] and steps == [2] and axes in ([2], [3]):
            return axes[0]
        return None

    folded, removed = 0, set()
    for conv in list(graph.node):
        if conv.op_type != 'Conv':
            continue
        attrs = {a.name: a for a in conv.attribute}
        if 'strides' not in attrs or 'pads' not in attrs or 'kernel_shape' not in attrs:
            continue
        strides, pads = list(attrs['strides'].ints), list(attrs['pads'].ints)
        kernel = list(attrs['kernel_shape'].ints)
        dilations = list(attrs['dilations'].ints) if 'dilations' in attrs else [1, 1]
        output = conv.output[0]
        while output not in graph_outputs and len(consumers.get(output, [])) == 1:
            slice_node = consumers[output][0]
            axis = odd_sample_axis(slice_node)
            if axis is None:
                break
            a = axis - 2
            if not (strides[a] == 1 and dilations[a] == 1 and kernel[a] % 2 == 1
                    and pads[a] == pads[a + 2] == kernel[a] // 2 >= 1):
                break
            strides[a], pads[a] = 2, pads[a] - 1
            output = slice_node.output[0]
            removed.add(id(slice_node))
            folded += 1
        if output != conv.output[0]:
            attrs['strides'].ints[:] = strides
            attrs['pads'].ints[:] = pads
            conv.output[0] = output
    if removed:
        kept = [n for n in graph.node if id(n) not in removed]
        del graph.node[:]
        graph.node.extend(kept)
    return folded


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
    z_crop = crop_in_format(first, center, exemplar, round(s_z), pad)
    pairs = []
    step = max(1, (len(clip) - 1) // count)
    for index in range(1, len(clip), step)[:count]:
        gx, gy, gw, gh = clip.gt_xywh[index]
        if not np.all(np.isfinite([gx, gy, gw, gh])):
            continue
        frame = read_image_bgr(clip.frame_paths[index])
        x_crop = crop_in_format(frame, (gx + (gw - 1) / 2, gy + (gh - 1) / 2), instance,
                                round(s_z * instance / exemplar), pad)
        pairs.append((z_crop, x_crop))
    return pairs
