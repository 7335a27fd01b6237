"""Dataset readers for one-pass evaluation (UAMT100 / UAV123@10fps layout).

Layout::

    <root>/data_seq/<video>/<frame>.jpg    frames, sorted as strings
    <root>/anno/<video>.txt                one ``x,y,w,h`` line per frame (``nan`` allowed)
    <root>/attr/<video>.txt                optional attribute list (names or 0/1 flags)
    <root>/attr/names.txt                  names of the 0/1 flags, in order (default: UAV123's)

Also read: the pysot-toolkit JSON index (:class:`JSONIndexDataset`) and plain image folders with a
``groundtruth_rect.txt`` (:class:`FolderDataset`); :func:`open_dataset` picks the reader from
:data:`READERS`. Every reader has the :class:`Dataset` interface.

Boxes are top-left corner and size in px, used as written (no 1-based shift).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from typing import (Callable, Dict, Iterator, List, Optional, Protocol, Sequence, Tuple,
                    runtime_checkable)

import cv2
import numpy as np

from siamsa_core.errors import DatasetError

IMAGE_EXTENSIONS = ('.jpg', '.jpeg', '.png', '.bmp')
# The order of the 0/1 flags in UAV123's att/<video>.txt files.
UAV123_ATTRIBUTES = ('SV', 'ARC', 'LR', 'FM', 'FOC', 'POC', 'OV', 'BC', 'IV', 'VC', 'CM', 'SOB')
GROUNDTRUTH_FILE = 'groundtruth_rect.txt'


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


@runtime_checkable
class Dataset(Protocol):
    """What every dataset reader offers (evaluation, the OPE runner, training's UAMT sources).

    ``video_names`` in order; ``video(name)`` loads one :class:`Video` (frames stay on disk);
    ``annotation(name)`` gives only its ``(n, 4)`` ``x, y, w, h`` px boxes and attributes.
    """

    root: str
    video_names: List[str]

    def __len__(self) -> int:
        """Number of videos."""

    def __iter__(self) -> Iterator[Video]:
        """The videos in order."""

    def video(self, name: str) -> Video:
        """One video's frame paths, ground truth and attributes."""

    def annotation(self, name: str) -> Tuple[np.ndarray, List[str]]:
        """One video's ground truth ``(n, 4)`` and attribute names."""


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
        gt, attributes = self.annotation(name)
        check_frame_count(name, frames, gt)
        return Video(name, frames, gt, attributes)

    def annotation(self, name: str) -> Tuple[np.ndarray, List[str]]:
        """One video's ground truth ``(n, 4)`` and attributes, without listing its frames."""
        return read_boxes_xywh(os.path.join(self.root, 'anno', name + '.txt')), \
            self._attributes(name)

    def _attributes(self, name: str) -> List[str]:
        path = os.path.join(self.root, 'attr', name + '.txt')
        if not os.path.isfile(path):
            return []
        with open(path, encoding='utf-8') as handle:
            tokens = [t for t in re.split(r'[,\s]+', handle.read()) if t]
        if tokens and all(t in ('0', '1') for t in tokens):
            names = self._flag_names()
            if len(names) != len(tokens):
                raise DatasetError(f'{path}: {len(tokens)} attribute flags but {len(names)} '
                                   'attribute names (attr/names.txt, default: UAV123\'s 12)')
            return [n for n, t in zip(names, tokens) if t == '1']
        return tokens

    def _flag_names(self) -> List[str]:
        path = os.path.join(self.root, 'attr', 'names.txt')
        if not os.path.isfile(path):
            return list(UAV123_ATTRIBUTES)
        with open(path, encoding='utf-8') as handle:
            return [t for t in re.split(r'[,\s]+', handle.read()) if t]

    def describe(self) -> Dict[str, int]:
        """Return ``{video: number of annotation lines}`` without listing frames."""
        return {v: len(read_boxes_xywh(os.path.join(self.root, 'anno', v + '.txt')))
                for v in self.video_names}


def check_frame_count(name: str, frame_paths: Sequence[str], gt_xywh: np.ndarray) -> None:
    """Raise :class:`DatasetError` unless there is one gt row per frame; names a missing frame."""
    if len(gt_xywh) == len(frame_paths):
        return
    message = f'video {name}: {len(frame_paths)} frames but {len(gt_xywh)} ground-truth lines'
    numbers = []
    for path in frame_paths:
        stem = os.path.splitext(os.path.basename(path))[0]
        if not stem.isdigit():
            numbers = []
            break
        numbers.append(int(stem))
    gaps = [a + 1 for a, b in zip(numbers, numbers[1:]) if b != a + 1]
    if gaps:
        message += f' (frame number {gaps[0]} is missing)'
    raise DatasetError(message)


def _select(available: List[str], videos: Optional[Sequence[str]], root: str) -> List[str]:
    if not videos:
        return available
    unknown = [v for v in videos if v not in available]
    if unknown:
        raise DatasetError(f'videos not in {root}: {unknown}; available: {available}')
    return list(videos)


class JSONIndexDataset:
    """A dataset described by a pysot-toolkit JSON index.

    The index is ``{video: {video_dir, init_rect, img_names, gt_rect, attr}}`` with image names
    relative to the dataset root (``root`` is the folder of the JSON file unless given).
    """

    def __init__(self, index_file: str, videos: Optional[Sequence[str]] = None,
                 root: Optional[str] = None) -> None:
        if not os.path.isfile(index_file):
            raise DatasetError(f'JSON index not found: {index_file}')
        try:
            with open(index_file, encoding='utf-8') as handle:
                self._index = json.load(handle)
        except (OSError, ValueError) as exc:
            raise DatasetError(f'cannot read JSON index {index_file}: {exc}') from None
        if not isinstance(self._index, dict) or not self._index:
            raise DatasetError(f'{index_file}: expected a non-empty {{video: {{...}}}} object')
        self.index_file = index_file
        self.root = os.fspath(root) if root else os.path.dirname(os.path.abspath(index_file))
        self.name = os.path.splitext(os.path.basename(index_file))[0]
        self.video_names: List[str] = _select(sorted(self._index), videos, index_file)

    def __len__(self) -> int:
        return len(self.video_names)

    def __iter__(self) -> Iterator[Video]:
        for name in self.video_names:
            yield self.video(name)

    def _entry(self, name: str) -> dict:
        entry = self._index.get(name)
        where = f'{self.index_file}: video {name}'
        if not isinstance(entry, dict):
            raise DatasetError(f'{where}: not in the index or not an object')
        missing = [k for k in ('img_names', 'gt_rect') if k not in entry]
        if missing:
            raise DatasetError(f'{where}: missing keys {missing}')
        return entry

    def annotation(self, name: str) -> Tuple[np.ndarray, List[str]]:
        """One video's ground truth ``(n, 4)`` and attributes, without checking its frames."""
        entry = self._entry(name)
        try:
            gt = np.array([[float(v) for v in row] for row in entry['gt_rect']],
                          dtype=np.float64)
        except (TypeError, ValueError):
            gt = np.zeros((0, 0))
        if gt.ndim != 2 or gt.shape[1:] != (4,):
            raise DatasetError(f'{self.index_file}: video {name}: gt_rect is not a list of '
                               'x,y,w,h boxes')
        return gt, [str(a) for a in entry.get('attr') or []]

    def video(self, name: str) -> Video:
        """Load one video's frame list, ground truth and attributes from the index."""
        gt, attributes = self.annotation(name)
        frames = [os.path.join(self.root, n) for n in self._entry(name)['img_names']]
        absent = [p for p in frames if not os.path.isfile(p)]
        if absent:
            raise DatasetError(f'{self.index_file}: video {name}: {len(absent)} frame(s) '
                               f'missing, e.g. {absent[0]}')
        check_frame_count(name, frames, gt)
        return Video(name, frames, gt, attributes)


class FolderDataset:
    """Plain image folders, each with a ``groundtruth_rect.txt`` (OTB style).

    ``<root>/<video>/groundtruth_rect.txt`` with the frames in ``<root>/<video>/img/`` or in
    ``<root>/<video>/`` itself; an optional ``<root>/<video>/attributes.txt`` lists attributes.
    """

    def __init__(self, root: str, videos: Optional[Sequence[str]] = None) -> None:
        self.root = os.fspath(root)
        self.name = os.path.basename(os.path.normpath(self.root))
        if not os.path.isdir(self.root):
            raise DatasetError(f'dataset folder not found: {self.root}')
        available = sorted(n for n in os.listdir(self.root)
                           if os.path.isfile(os.path.join(self.root, n, GROUNDTRUTH_FILE)))
        if not available:
            raise DatasetError(f'no <video>/{GROUNDTRUTH_FILE} in {self.root}')
        self.video_names: List[str] = _select(available, videos, self.root)

    def __len__(self) -> int:
        return len(self.video_names)

    def __iter__(self) -> Iterator[Video]:
        for name in self.video_names:
            yield self.video(name)

    def annotation(self, name: str) -> Tuple[np.ndarray, List[str]]:
        """One video's ground truth ``(n, 4)`` and attributes, without listing its frames."""
        folder = os.path.join(self.root, name)
        gt = read_boxes_xywh(os.path.join(folder, GROUNDTRUTH_FILE))
        attributes = []
        path = os.path.join(folder, 'attributes.txt')
        if os.path.isfile(path):
            with open(path, encoding='utf-8') as handle:
                attributes = [t for t in re.split(r'[,\s]+', handle.read()) if t]
        return gt, attributes

    def video(self, name: str) -> Video:
        """Load one video's frame list, ground truth and attributes."""
        folder = os.path.join(self.root, name)
        image_dir = os.path.join(folder, 'img')
        frames = list_frames(image_dir if os.path.isdir(image_dir) else folder)
        gt, attributes = self.annotation(name)
        check_frame_count(name, frames, gt)
        return Video(name, frames, gt, attributes)


def _json_file(root: str) -> Optional[str]:
    return root if os.path.isfile(root) and root.endswith('.json') else None


def _uamt_folder(root: str) -> Optional[str]:
    is_uamt = (os.path.isdir(os.path.join(root, 'anno'))
               and os.path.isdir(os.path.join(root, 'data_seq')))
    return root if is_uamt else None


def _folder_with_one_index(root: str) -> Optional[str]:
    if not os.path.isdir(root):
        return None
    indexes = [n for n in os.listdir(root) if n.endswith('.json')]
    return os.path.join(root, indexes[0]) if len(indexes) == 1 else None


def _groundtruth_folders(root: str) -> Optional[str]:
    if not os.path.isdir(root):
        return None
    found = any(os.path.isfile(os.path.join(root, n, GROUNDTRUTH_FILE)) for n in os.listdir(root))
    return root if found else None


# The readers open_dataset tries, in order: (name, probe, reader). A probe returns the path to
# open when the layout is its reader's, else None; a new reader is a class with the Dataset
# interface and one entry here (register_reader).
READERS: List[Tuple[str, Callable[[str], Optional[str]], Callable[..., Dataset]]] = [
    ('pysot-json', _json_file, JSONIndexDataset),
    ('uamt', _uamt_folder, UAMTDataset),
    ('pysot-json-folder', _folder_with_one_index, JSONIndexDataset),
    ('otb-folders', _groundtruth_folders, FolderDataset),
]


def register_reader(name: str, probe: Callable[[str], Optional[str]],
                    reader: Callable[..., Dataset], first: bool = False) -> None:
    """Add a reader to :func:`open_dataset` (tried last, or first with ``first=True``)."""
    entry = (name, probe, reader)
    READERS.insert(0, entry) if first else READERS.append(entry)


def open_dataset(root: str, videos: Optional[Sequence[str]] = None) -> Dataset:
    """Open ``root`` with the reader its layout needs (the first of :data:`READERS` whose
    probe accepts it).

    A ``.json`` file is a pysot-toolkit index; a folder with ``data_seq/`` and ``anno/`` is the
    UAMT layout; a folder holding exactly one ``.json`` index is read through it; a folder of
    ``<video>/groundtruth_rect.txt`` is read as plain image folders.
    """
    root = os.fspath(root)
    for _, probe, reader in READERS:
        target = probe(root)
        if target is not None:
            return reader(target, videos)
    if not os.path.isdir(root):
        raise DatasetError(f'dataset not found: {root}')
    raise DatasetError(f'{root}: unknown dataset layout (expected data_seq/ + anno/, a pysot '
                       f'JSON index, or <video>/{GROUNDTRUTH_FILE} folders)')
