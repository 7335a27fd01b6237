"""Write simulated approaches in the UAMT layout, with their 3-D truth beside the boxes.

``<root>/data_seq/<name>/000001.jpg ...``, ``<root>/anno/<name>.txt`` (``x,y,w,h``, ``nan``
when out of view), ``<root>/attr/<name>.txt`` (UAMT attribute names), and
``<root>/truth/<name>.csv`` (``frame,stamp_s,x_m,y_m,z_m,visible_fraction``) plus
``<root>/truth/<name>.json`` (intrinsics, object size, the whole config). The same folder
feeds ``siamsa run-ope`` and training.
"""

from __future__ import annotations

import dataclasses
import json
import os
from typing import Iterable, Optional

import cv2

from siamsa_core.sim.approach import ApproachConfig, SimFrame


def export_uamt(frames: Iterable[SimFrame], config: ApproachConfig, root: str, name: str,
                jpeg_quality: int = 90, progress: Optional[object] = None) -> int:
    """Write ``frames`` under ``root`` as video ``name``; returns the number of frames."""
    folder = os.path.join(root, 'data_seq', name)
    for sub in ('anno', 'attr', 'truth'):
        os.makedirs(os.path.join(root, sub), exist_ok=True)
    os.makedirs(folder, exist_ok=True)
    count = 0
    with open(os.path.join(root, 'anno', name + '.txt'), 'w', encoding='utf-8') as anno, \
            open(os.path.join(root, 'truth', name + '.csv'), 'w', encoding='utf-8') as truth:
        truth.write('frame,stamp_s,x_m,y_m,z_m,visible_fraction\n')
        for frame in frames:
            path = os.path.join(folder, f'{frame.index + 1:06d}.jpg')
            if not cv2.imwrite(path, frame.image_bgr, [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality]):
                raise OSError(f'cannot write {path}')
            anno.write(','.join(f'{v:.4f}' if v == v else 'nan' for v in frame.box_xywh)
                       + '\n')
            x, y, z = frame.position_m
            truth.write(f'{frame.index},{frame.stamp_s:.6f},{x:.6f},{y:.6f},{z:.6f},'
                        f'{frame.visible_fraction:.6f}\n')
            count += 1
            if progress is not None:
                progress.update(1)
    with open(os.path.join(root, 'attr', name + '.txt'), 'w', encoding='utf-8') as handle:
        handle.write(','.join(config.disturbances.attributes()) + '\n')
    meta = {'name': name, 'frames': count, 'camera': dataclasses.asdict(config.camera),
            'object_size_m': list(config.object_size_m), 'config': dataclasses.asdict(config)}
    with open(os.path.join(root, 'truth', name + '.json'), 'w', encoding='utf-8') as handle:
        json.dump(meta, handle, indent=2)
    return count
