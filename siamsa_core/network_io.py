"""The network's tensor interface as plain names, importable without torch.

The torch network (:mod:`siamsa_core.network.model`), the exported graphs
(:mod:`siamsa_core.deploy.graphs`) and the runtime backends all speak in these names; keeping
them here lets the ONNX Runtime / OpenVINO inference path run where torch is not installed.
"""

from __future__ import annotations

from typing import Any, NamedTuple

# The per-frame outputs, in graph order: cls1 (N, 2, 21, 21) and cls2 (N, 2, 21, 21) two-class
# logits (channel 1 = foreground), cls3 (N, 1, 21, 21) a logit, loc (N, 4, 21, 21) the box
# offsets (dx, dy, log dw, log dh) and shape (N, 4, 21, 21) the SA-APN anchor distances.
OUTPUT_NAMES = ('cls1', 'cls2', 'cls3', 'loc', 'shape')


class TemplateFeatures(NamedTuple):
    """Everything the per-frame step needs from the template, computed once per target.

    Torch tensors from the torch network, numpy arrays from the exported graphs.

    Attributes:
        z4: backbone layer4 features of the template, ``(N, c4, 8, 8)``.
        apn_kernel: SA-APN template branch ``maxproj(conv(z5))``, ``(N, Cr, 6, 6)``.
        psan_kernel: PSAN template branch ``maxproj(conv(z5))``, ``(N, Cr, 6, 6)``.
    """

    z4: Any
    apn_kernel: Any
    psan_kernel: Any
