"""siamsa_core: the SiamSA tracker (IROS 2022 / TII 2022) as a pure-Python engine.

Never imports ROS. The public API::

    model = siamsa_core.load_model('model.pth', variant='iros22')
    tracker = siamsa_core.SiamSATracker(model, siamsa_core.TrackerConfig.preset('iros22'))
    tracker.init(frame_bgr, (x, y, w, h))
    result = tracker.update(frame_bgr)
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

from siamsa_core.network.checkpoint import (convert_release_checkpoint,  # noqa: E402
                                            load_model, read_checkpoint, save_checkpoint,
                                            to_release_state_dict)
from siamsa_core.config import ModelConfig, TrackerConfig, TrackStatus  # noqa: E402
from siamsa_core.errors import (ConfigError, DatasetError, ExportError,  # noqa: E402
                                InvalidInputError, ModelLoadError, NotInitializedError,
                                SiamSAError)
from siamsa_core.network import SiamSA, TemplateFeatures, build_model  # noqa: E402

__all__ = [
    'ConfigError', 'DatasetError', 'ExportError', 'InvalidInputError', 'ModelConfig',
    'ModelLoadError', 'NotInitializedError', 'SiamSA', 'SiamSAError', 'TemplateFeatures',
    'TrackStatus', 'TrackerConfig', 'build_model', 'convert_release_checkpoint', 'load_model',
    'read_checkpoint', 'save_checkpoint', 'to_release_state_dict',
]

from siamsa_core.tracking.tracker import SiamSATracker, TrackerState, TrackResult  # noqa: E402

__all__ += ['SiamSATracker', 'TrackResult', 'TrackerState']

from siamsa_core import _moved  # noqa: E402

_moved.install()
