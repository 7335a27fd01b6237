"""Dataset readers for one-pass evaluation (UAMT100 / UAV123@10fps layout).

Layout::

    <root>/data_seq/<video>/<frame>.jpg    frames, sorted as strings
    <root>/anno/<video>.txt                one ``x,y,w,h`` line per frame (``nan`` allowed)
    <root>/attr/<video>.txt                optional attribute list (names or 0/1 flags)

Boxes are top-left corner and size in px, used as written (no 1-based shift).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from typing import Dict, Iterator, List, Optional, Sequence

import cv2
import numpy as np

from siamsa_core.errors import DatasetError

IMAGE_EXTENSIONS = ('.jpg', '.jpeg', '.png', '.bmp')


def read_boxes_xywh(path: str) -> np.ndarray:
    """Read a box file: one ``x,y,w,h`` line per frame (commas, tabs or spaces).

    Returns:
        ``(n, 4)`` float64 array; ``nan`` entries are kept.
    """
    if not os.path.isfile(path):
        raise DatasetError(f'annotation file not found: {path}')
    rows = []
    with open(path, encoding='utf-8') as handle:
        for number, line in enumerate(handle, 1):
            text = line.strip()
            if not text:
                continue
            parts = [p for p in re.split(r'[,\s]+', text) if p]
            try:
                values = [float(p) for p in parts]
            except ValueError:
                raise DatasetError(f'{path}:{number}: cannot parse box {text!r}') from None
            if len(values) != 4:
                raise DatasetError(f'{path}:{number}: expected 4 values (x,y,w,h), '
                                   f'got {len(values)}')
            rows.append(values)
    if not rows:
        raise DatasetError(f'annotation file is empty: {path}')
    return np.asarray(rows, dtype=np.float64)


def list_frames(folder: str) -> List[str]:
    """Return the image files of a folder, sorted by name as strings."""
    if not os.path.isdir(folder):
        raise DatasetError(f'frame folder not found: {folder}')
    names = sorted(n for n in os.listdir(folder) if n.lower().endswith(IMAGE_EXTENSIONS))
    if not names:
        raise DatasetError(f'no images ({", ".join(IMAGE_EXTENSIONS)}) in {folder}')
    return [os.path.join(folder, n) for n in names]


def read_image_bgr(path: str) -> np.ndarray:
    """Read an image file as ``(H, W, 3)`` uint8 BGR."""
    image = cv2.imread(path, cv2.IMREAD_COLOR)
    if image is None:
        raise DatasetError(f'cannot read image {path}')
    return image


@dataclass
class Video:
    """One sequence: frame paths and ground-truth boxes ``(n, 4)`` ``x, y, w, h`` px."""

    name: str
    frame_paths: List[str]
    gt_xywh: np.ndarray
    attributes: List[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.frame_paths)

    def frames(self) -> Iterator[np.ndarray]:
        """Yield the frames as BGR uint8 images, in order."""
        for path in self.frame_paths:
            yield read_image_bgr(path)


class UAMTDataset:
    """A dataset in the UAMT100 / UAV123@10fps layout (see the module docstring)."""

    def __init__(self, root: str, videos: Optional[Sequence[str]] = None) -> None:
        self.root = os.fspath(root)
        self.name = os.path.basename(os.path.normpath(self.root))
        anno_dir = os.path.join(self.root, 'anno')
        seq_dir = os.path.join(self.root, 'data_seq')
        for folder in (anno_dir, seq_dir):
            if not os.path.isdir(folder):
                raise DatasetError(f'{self.root} is not in the UAMT layout: missing {folder}')
        available = sorted(n[:-4] for n in os.listdir(anno_dir) if n.endswith('.txt'))
        if not available:
            raise DatasetError(f'no annotation files in {anno_dir}')
        if videos:
            unknown = [v for v in videos if v not in available]
            if unknown:
                raise DatasetError(f'videos not in {self.root}: {unknown}; available: '
                                   f'{available}')
            available = list(videos)
        self.video_names: List[str] = available

    def __len__(self) -> int:
        return len(self.video_names)

    def __iter__(self) -> Iterator[Video]:
        for name in self.video_names:
            yield self.video(name)

    def video(self, name: str) -> Video:
        """Load one video's frame list, ground truth and attributes (frames stay on disk)."""
        frames = list_frames(os.path.join(self.root, 'data_seq', name))
        gt = read_boxes_xywh(os.path.join(self.root, 'anno', name + '.txt'))
        if len(gt) != len(frames):
            raise DatasetError(f'video {name}: {len(frames)} frames but {len(gt)} '
                               'ground-truth lines')
        return Video(name, frames, gt, self._attributes(name))

    def _attributes(self, name: str) -> List[str]:
        path = os.path.join(self.root, 'attr', name + '.txt')
        if not os.path.isfile(path):
            return []
        with open(path, encoding='utf-8') as handle:
            tokens = [t for t in re.split(r'[,\s]+', handle.read()) if t]
        return tokens

    def describe(self) -> Dict[str, int]:
        """Return ``{video: number of annotation lines}`` without listing frames."""
        return {v: len(read_boxes_xywh(os.path.join(self.root, 'anno', v + '.txt')))
                for v in self.video_names}
