"""Synthetic UAM approach sequences with exact 3-D ground truth (numpy / OpenCV).

Textures are photographs that scikit-image ships (read as files, see :mod:`.textures`) or
procedural noise.
"""

from siamsa_core.sim.approach import (ApproachConfig, CameraIntrinsics, Disturbances, SimFrame,
                                      box_from_position, position_from_box, render_approach)
from siamsa_core.sim.uamt_writer import export_uamt

__all__ = ['ApproachConfig', 'CameraIntrinsics', 'Disturbances', 'SimFrame',
           'box_from_position', 'export_uamt', 'position_from_box', 'render_approach']
