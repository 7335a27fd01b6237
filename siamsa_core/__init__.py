"""siamsa_core: the SiamSA tracker (IROS 2022 / TII 2022) as a pure-Python engine.

Never imports ROS. The public API::

    model = siamsa_core.load_model('model.pth', variant='iros22')
    tracker = siamsa_core.SiamSATracker(model)  # the variant's preset + what the file records
    tracker.init(frame_bgr, (x, y, w, h))
    result = tracker.update(frame_bgr)

``SiamSATracker(model, TrackerConfig.preset('iros22', size_calibration=0.0))`` chooses the
settings instead (``TrackerConfig.preset(variant)`` alone is the release's).

The torch parts (``load_model``, ``SiamSA``, the checkpoint functions) load torch when first
used; the tracker, the configs and the ONNX Runtime / OpenVINO backends need no torch.
"""

import os as _os

# OpenMP threads that spin for long while waiting starve when other processes share the cores
# (a ROS graph on the robot's computer), and fully passive waits halve the speed of an idle
# machine. Measured here (width-0.25 tracker step, 2 threads, p50): idle 26 ms with a bounded
# spin of 20000 iterations vs 51 ms passive; beside one busy process 108 ms vs 196 ms with
# 200000 spins (worse still with more load). Set before torch loads libgomp; the environment
# wins. On a heavily loaded computer prefer fewer threads (CLI --threads, node param threads).
_os.environ.setdefault('GOMP_SPINCOUNT', '20000')

from siamsa_core._version import __version__  # noqa: E402,F401

import importlib as _importlib  # noqa: E402

from siamsa_core.config import ModelConfig, TrackerConfig, TrackStatus  # noqa: E402
from siamsa_core.errors import (ConfigError, DatasetError, ExportError,  # noqa: E402
                                InvalidInputError, ModelLoadError, NotInitializedError,
                                SiamSAError)
from siamsa_core.network_io import TemplateFeatures  # noqa: E402

# Names whose modules import torch: loaded on first use (PEP 562), so that importing the package
# (the node, the exported-graph path) works where torch is not installed.
_TORCH_NAMES = {
    'convert_release_checkpoint': 'siamsa_core.network.checkpoint',
    'load_model': 'siamsa_core.network.checkpoint',
    'read_checkpoint': 'siamsa_core.network.checkpoint',
    'save_checkpoint': 'siamsa_core.network.checkpoint',
    'to_release_state_dict': 'siamsa_core.network.checkpoint',
    'SiamSA': 'siamsa_core.network.model',
    'build_model': 'siamsa_core.network.model',
}


def __getattr__(name: str) -> object:
    """Load a torch-dependent public name on first use."""
    module = _TORCH_NAMES.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(_importlib.import_module(module), name)
    globals()[name] = value
    return value


__all__ = [
    'ConfigError', 'DatasetError', 'ExportError', 'InvalidInputError', 'ModelConfig',
    'ModelLoadError', 'NotInitializedError', 'SiamSA', 'SiamSAError', 'TemplateFeatures',
    'TrackStatus', 'TrackerConfig', 'build_model', 'convert_release_checkpoint', 'load_model',
    'read_checkpoint', 'save_checkpoint', 'to_release_state_dict',
]

from siamsa_core.tracking.tracker import SiamSATracker, TrackerState, TrackResult  # noqa: E402

__all__ += ['SiamSATracker', 'TrackResult', 'TrackerState']
