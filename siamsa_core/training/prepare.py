"""Pre-cropping (``siamsa prepare``): UAMT or still-image sources to pysot's crop511 layout.

Every annotated frame becomes a 511x511 crop centred on the target, scaled so the template
context ``s_z`` is 127 px (pysot ``par_crop.py``: the crop side is ``s_z * 511 / 127``, padded
with the frame's mean colour), written as ``<out>/<video>/<frame:06d>.<track:02d>.x.jpg``, and a
``train.json`` index ``{video: {track: {frame: [x1, y1, x2, y2]}}}`` of the boxes in the
original frame. :func:`siamsa_core.training.sources.crop511_tracks` reads it back. Training from
the crops decodes 511 px JPEGs instead of full frames.
"""

from __future__ import annotations

import json
import os
from typing import Dict, Optional

import cv2

from siamsa_core.datasets import read_image_bgr
from siamsa_core.training.config import SourceConfig
from siamsa_core.training.pairs import TEMPLATE_SIZE, context_size, crop_around
from siamsa_core.training.sources import CROP511_SIZE, load_tracks

JPEG_QUALITY = 90


def prepare_crop511(source: SourceConfig, out_dir: str, progress: bool = True,
                    limit: Optional[int] = None) -> Dict[str, int]:
    """Crop every annotated frame of a uamt or images source; returns counts.

    Args:
        source: the source to crop (``kind`` ``'uamt'``, ``'got10k'`` or ``'images'``).
        out_dir: output folder (created); ``train.json`` is written last.
        progress: show a tqdm progress bar.
        limit: crop at most this many tracks (for tests).
    """
    if source.kind == 'crop511':
        raise ValueError(f'{source.kind} sources are already cropped')
    # Every annotated frame once: no reversed copies, no held-back exclusions.
    tracks = load_tracks(SourceConfig(source.kind, source.root, videos=source.videos))
    tracks = tracks[:limit] if limit else tracks
    jobs = []
    for track in tracks:
        # uamt: one track per video, 'source/video'; images: 'source/group/image.jpg/N'.
        parts = track.name.split('/')
        if source.kind in ('uamt', 'got10k'):
            video, track_id = parts[1], 0
        else:
            video, track_id = '/'.join(parts[1:-1]).replace('.', '_'), int(parts[-1])
        for entry in range(len(track)):
            jobs.append((video, track_id, track, entry))
    iterator = jobs
    if progress:
        from tqdm import tqdm
        iterator = tqdm(jobs, desc=f'crop511 {os.path.basename(source.root)}', unit='crop')
    index: Dict[str, Dict[str, Dict[str, list]]] = {}
    for video, track_id, track, entry in iterator:
        image = read_image_bgr(track.image_paths[entry])
        box = track.boxes_xywh[entry]
        side = context_size(box[2], box[3]) * CROP511_SIZE / TEMPLATE_SIZE
        crop, _ = crop_around(image, box, CROP511_SIZE, side, (0.0, 0.0),
                              image.mean(axis=(0, 1)))
        frame = f'{track.frame_indices[entry]:06d}'
        folder = os.path.join(out_dir, video)
        os.makedirs(folder, exist_ok=True)
        cv2.imwrite(os.path.join(folder, f'{frame}.{track_id:02d}.x.jpg'), crop,
                    [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
        x, y, w, h = (float(v) for v in box)
        frames = index.setdefault(video, {}).setdefault(f'{track_id:02d}', {})
        frames[frame] = [x, y, x + w, y + h]
    with open(os.path.join(out_dir, 'train.json'), 'w', encoding='utf-8') as handle:
        json.dump(index, handle)
    return {'videos': len(index), 'crops': len(jobs)}
