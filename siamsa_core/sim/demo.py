"""The demo approach clip: a fixed simulator config, rendered on demand (never committed)."""

from __future__ import annotations

import os

from siamsa_core.sim.approach import ApproachConfig, CameraIntrinsics, Disturbances
from siamsa_core.sim.export import export_uamt

DEMO_NAME = 'demo_approach'
# Same as: siamsa sim approach --name demo_approach --size 400x300 --frames 40 --seed 2022
#          --start-range 3.0 --end-range 0.6
DEMO_CONFIG = ApproachConfig(camera=CameraIntrinsics(400, 300, 310.0, 310.0, 199.5, 149.5),
                             frames=40, start_range_m=3.0, end_range_m=0.6,
                             disturbances=Disturbances(), seed=2022)


def render_demo_sequence(root: str) -> str:
    """Render the demo clip into ``root`` (UAMT layout) unless it is there; returns ``root``."""
    from siamsa_core.sim.approach import render_approach

    if not os.path.isfile(os.path.join(root, 'anno', DEMO_NAME + '.txt')):
        export_uamt(render_approach(DEMO_CONFIG), DEMO_CONFIG, root, DEMO_NAME)
    return root
