"""The demo approach clip: one fixed simulator config.

``bags/demo_approach/`` is this clip as a bag (``scripts/make_demo_bag.sh`` writes it; a test
checks that the committed bag still is this config's output). ``siamsa bench`` renders it to a
temporary folder when given no dataset.
"""

from __future__ import annotations

import os

from siamsa_core.sim.approach import ApproachConfig, CameraIntrinsics, Disturbances
from siamsa_core.sim.uamt_writer import export_uamt

DEMO_NAME = 'demo_approach'
# Same as: siamsa sim approach --name demo_approach --frames 80 --seed 2022 --start-range 3.0
#          --end-range 0.5   (800x600 at 10 Hz, fx = fy = 620 px, like UAMT100)
DEMO_COMMAND = ('sim', 'approach', '--name', 'demo_approach', '--frames', '80', '--seed', '2022',
                '--start-range', '3.0', '--end-range', '0.5')
DEMO_CONFIG = ApproachConfig(camera=CameraIntrinsics(), frames=80, start_range_m=3.0,
                             end_range_m=0.5, disturbances=Disturbances(), seed=2022)


def render_demo_sequence(root: str) -> str:
    """Render the demo clip into ``root`` (UAMT layout) unless it is there; returns ``root``."""
    from siamsa_core.sim.approach import render_approach

    if not os.path.isfile(os.path.join(root, 'anno', DEMO_NAME + '.txt')):
        export_uamt(render_approach(DEMO_CONFIG), DEMO_CONFIG, root, DEMO_NAME)
    return root
