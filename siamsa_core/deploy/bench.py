"""Latency benchmark of the whole tracker step (crop + network + post-processing) on real frames.

In the same run it measures a baseline that behaves like the authors' release: eager fp32,
the template branches of SA-APN and PSAN recomputed every frame from the stored template
features, and the SE kernels recombined from the basis every frame. The speed-up is then a
ratio of two numbers from one run on one machine.
"""

from __future__ import annotations

import platform
import resource
import time
from typing import Any, Dict, List, Optional, Sequence

import numpy as np
import torch

from siamsa_core.config import TrackerConfig
from siamsa_core.runtime import openvino_cpu_has_bf16, torch_cpu_has_bf16
from siamsa_core.tracking.backend import InferenceBackend, TorchBackend, model_tracker_config
from siamsa_core.network.model import OUTPUT_NAMES, SiamSA, TemplateFeatures
from siamsa_core.network.se_conv import kernel_cache
from siamsa_core.tracking.tracker import SiamSATracker


class ReleaseStyleBackend:
    """The release's per-frame behaviour, for the baseline: nothing cached beyond ``z4, z5``."""

    def __init__(self, model: SiamSA) -> None:
        self.model = model.eval()
        self.variant = model.config.variant
        self.template_size = model.template_size
        self.search_size = model.search_size

    def template(self, z_crop: np.ndarray) -> Any:
        with torch.no_grad():
            return self.model.backbone(torch.from_numpy(z_crop), self.model.template_cells)

    def track(self, x_crop: np.ndarray, features: Any) -> Dict[str, np.ndarray]:
        z4, z5 = features
        with torch.no_grad(), kernel_cache(False):
            full = TemplateFeatures(z4, self.model.apn.template_kernel(z5),
                                    self.model.psan.template_kernel(z5))
            outputs = self.model.track(torch.from_numpy(x_crop), full)
        return {name: outputs[name].numpy() for name in OUTPUT_NAMES}


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def time_tracker(tracker: SiamSATracker, frames: Sequence[np.ndarray], init_box: Sequence[float],
                 steps: int, warmup: int = 3, warmup_s: float = 0.0) -> np.ndarray:
    """Time ``steps`` tracker updates over ``frames`` (cycled), after a warm-up.

    The warm-up is ``warmup`` updates and at least ``warmup_s`` seconds of them: a runtime's
    first inferences allocate memory and fill caches (OpenVINO's first 50 or so steps of the
    bundled model run about 25 % slower than its steady state), so a fast model needs more
    than a few steps. Returns the per-step latencies in ms.
    """
    tracker.init(frames[0], init_box)
    times: List[float] = []
    index = 0
    warm_until = time.perf_counter() + warmup_s
    while index < warmup or time.perf_counter() < warm_until:
        tracker.update(frames[1 + index % (len(frames) - 1)])
        index += 1
    for index in range(index, index + steps):
        frame = frames[1 + index % (len(frames) - 1)]
        start = time.perf_counter()
        tracker.update(frame)
        times.append((time.perf_counter() - start) * 1e3)
    return np.asarray(times)


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux), else ``platform.processor()``."""
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as handle:
            for line in handle:
                if line.startswith('model name'):
                    return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def summarize(times_ms: np.ndarray, prefix: str = '') -> Dict[str, float]:
    """p50 / p90 / p99 / mean in ms, FPS from the mean and from the p50."""
    mean = float(times_ms.mean())
    p50, p90, p99 = (float(v) for v in np.percentile(times_ms, [50, 90, 99]))
    return {f'{prefix}ms_p50': p50, f'{prefix}ms_p90': p90, f'{prefix}ms_p99': p99,
            f'{prefix}ms_mean': mean, f'{prefix}fps': 1e3 / mean, f'{prefix}fps_p50': 1e3 / p50}


def run_bench(model: SiamSA, frames: Sequence[np.ndarray], init_box: Sequence[float],
              steps: int = 50,
              backend: Optional[InferenceBackend] = None, baseline: bool = True, warmup: int = 3,
              label: Optional[str] = None, warmup_s: float = 1.0,
              config: Optional[TrackerConfig] = None) -> Dict[str, object]:
    """Benchmark ``backend`` (default: torch fp32) and, if asked, the release-style baseline.

    Each is timed after ``warmup`` steps and at least ``warmup_s`` seconds of warm-up steps;
    both run the tracker settings ``config`` (default: the model's variant preset with the
    settings ``backend``'s model records, ``tracker_defaults``).
    """
    backend = backend or TorchBackend(model)
    if config is None:
        config = model_tracker_config(backend)
    report: Dict[str, object] = {
        'backend': label or type(backend).__name__,
        'variant': model.config.variant,
        'backbone': model.config.backbone,
        'backbone_channels': list(model.config.backbone_channels),
        'frame_size': list(frames[0].shape[:2][::-1]),
        'steps': steps,
        'warmup_s': warmup_s,
        'torch_threads': torch.get_num_threads(),
        # Figures differ a lot by CPU (an AMX Xeon runs bf16 natively, an AVX2 EPYC does not).
        'cpu_model': cpu_model(),
        'machine': platform.machine(),
        'cpu_bf16_native': {'openvino': openvino_cpu_has_bf16(), 'torch': torch_cpu_has_bf16()},
    }
    report.update(summarize(time_tracker(SiamSATracker(backend, config), frames, init_box,
                                         steps, warmup, warmup_s)))
    report['peak_rss_mb'] = _peak_rss_mb()
    if baseline:
        base = time_tracker(SiamSATracker(ReleaseStyleBackend(model), config), frames,
                            init_box, steps, warmup, warmup_s)
        report.update(summarize(base, 'baseline_'))
        report['speedup_p50'] = report['baseline_ms_p50'] / report['ms_p50']
    return report
