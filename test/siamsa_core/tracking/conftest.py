"""Shared by the size-update tests: a calm simulated approach, the bundled model, size errors."""

import numpy as np
import pytest

from siamsa_core.runs.ope import release_init_box
from siamsa_core.sim.approach import ApproachConfig, Disturbances, render_approach


@pytest.fixture(scope='session')
def calm_approach():
    """30 frames from 3.0 to 1.2 m, every disturbance off (seed 11)."""
    config = ApproachConfig(frames=30, start_range_m=3.0, end_range_m=1.2, seed=11,
                            disturbances=Disturbances.none())
    return list(render_approach(config))


@pytest.fixture(scope='session')
def bundled_model():
    from siamsa_core import load_model
    from siamsa_core.network.checkpoint import default_checkpoint

    return load_model(default_checkpoint('the bundled default model is needed'))


def size_log_errors(tracker, frames):
    """Track ``frames`` from the released init box; ``ln`` of the box scale ``sqrt(w h)`` over
    the truth's after each step ``(len(frames) - 1,)``, and the last state."""
    state = tracker.start(frames[0].image_bgr, release_init_box(frames[0].box_xywh))
    errors = []
    for frame in frames[1:]:
        state, _ = tracker.step(state, frame.image_bgr)
        errors.append(np.log(np.sqrt(state.size_wh.prod() / frame.box_xywh[2:].prod())))
    return np.array(errors), state
