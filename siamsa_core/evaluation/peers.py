"""Peer trackers from OpenCV's tracking API, behind the OPE runner's ``init`` / ``update``
protocol.

Benchmark-only extras, never needed by the product: NanoTrack and VitTrack (ONNX models in the
folder that ``--peers DIR`` or ``$SIAMSA_PEERS`` names) and MIL come with
``opencv-python-headless``; CSRT and KCF only with ``opencv-contrib-python-headless`` and are
reported as unavailable otherwise.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from siamsa_core.errors import ConfigError

NANO_FILES = ('nanotrack_backbone_sim.onnx', 'nanotrack_head_sim.onnx')
VIT_FILE = 'vitTracker.onnx'


class PeerUnavailableError(ConfigError):
    """This OpenCV build lacks a peer tracker (CSRT / KCF need the contrib modules)."""


@dataclass
class PeerResult:
    """One frame of a peer tracker: ``box_xywh`` px, OpenCV's success flag and, for trackers
    that report one (NanoTrack, VitTrack: ``getTrackingScore()``), the score (else None)."""

    box_xywh: Tuple[float, float, float, float]
    ok: bool
    score: Optional[float] = None


def _to_rect(box_xywh: Sequence[float]) -> Tuple[int, int, int, int]:
    """Round a float box to the integer ``cv::Rect`` OpenCV trackers take (half up)."""
    x, y, w, h = (float(v) for v in box_xywh)
    return (int(math.floor(x + 0.5)), int(math.floor(y + 0.5)),
            max(1, int(math.floor(w + 0.5))), max(1, int(math.floor(h + 0.5))))


class OpenCVTracker:
    """Adapter of a ``cv2.Tracker`` to ``init(image_bgr, box_xywh)`` / ``update(image_bgr)``.

    OpenCV takes integer boxes, so the init box is rounded. When OpenCV returns an empty box the
    previous box is kept (its ``ok`` flag is passed on in the result).
    """

    def __init__(self, create: Callable[[], object]) -> None:
        self._create = create
        self._tracker = None
        self._last: Tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def init(self, image_bgr: np.ndarray, box_xywh: Sequence[float]) -> None:
        """Start tracking the target ``box_xywh`` (px, top-left corner and size)."""
        self._tracker = self._create()
        rect = _to_rect(box_xywh)
        self._tracker.init(image_bgr, rect)
        self._last = tuple(float(v) for v in box_xywh)

    def update(self, image_bgr: np.ndarray) -> PeerResult:
        """Track one frame; returns the box and OpenCV's success flag."""
        if self._tracker is None:
            raise ConfigError('peer tracker updated before init')
        ok, rect = self._tracker.update(image_bgr)
        box = tuple(float(v) for v in rect)
        if box[2] > 0 and box[3] > 0:
            self._last = box
        score = getattr(self._tracker, 'getTrackingScore', None)
        return PeerResult(self._last, bool(ok), float(score()) if score is not None else None)


def _model_path(peers_dir: Optional[str], name: str, tracker: str) -> str:
    if not peers_dir:
        raise ConfigError(f'{tracker} needs its model files: pass --peers DIR (the folder with '
                          f'{name}, e.g. ../shared/peers) or set SIAMSA_PEERS')
    path = os.path.join(peers_dir, name)
    if not os.path.isfile(path):
        raise ConfigError(f'{tracker}: model file not found: {path}')
    return path


def _cv2():
    import cv2

    return cv2


def _nano(peers_dir):
    cv2 = _cv2()
    backbone = _model_path(peers_dir, NANO_FILES[0], 'nano')
    head = _model_path(peers_dir, NANO_FILES[1], 'nano')

    def create():
        params = cv2.TrackerNano_Params()
        params.backbone, params.neckhead = backbone, head
        return cv2.TrackerNano_create(params)
    return create


def _vit(peers_dir):
    cv2 = _cv2()
    net = _model_path(peers_dir, VIT_FILE, 'vit')

    def create():
        params = cv2.TrackerVit_Params()
        params.net = net
        return cv2.TrackerVit_create(params)
    return create


def _mil(peers_dir):
    return _cv2().TrackerMIL_create


def _contrib(factory_name, tracker):
    def make(peers_dir):
        cv2 = _cv2()
        factory = getattr(cv2, factory_name, None)
        if factory is None:
            raise PeerUnavailableError(
                f'{tracker} needs OpenCV\'s contrib modules (cv2.{factory_name} is missing): '
                'pip install opencv-contrib-python-headless in place of '
                'opencv-python-headless (benchmark-only extra)')
        return factory
    return make


PEERS: Dict[str, Callable[[Optional[str]], Callable[[], object]]] = {
    'nano': _nano,
    'vit': _vit,
    'mil': _mil,
    'csrt': _contrib('TrackerCSRT_create', 'csrt'),
    'kcf': _contrib('TrackerKCF_create', 'kcf'),
}
PEER_DESCRIPTIONS = {
    'nano': 'NanoTrack v2 (OpenCV TrackerNano, ONNX)',
    'vit': 'VitTrack (OpenCV TrackerVit, ONNX)',
    'mil': 'MIL (OpenCV TrackerMIL)',
    'csrt': 'CSRT (OpenCV contrib)',
    'kcf': 'KCF (OpenCV contrib)',
}


def peer_factory(name: str, peers_dir: Optional[str] = None) -> Callable[[], OpenCVTracker]:
    """Return ``make_tracker()`` for a peer (``nano``, ``vit``, ``mil``, ``csrt``, ``kcf``).

    Raises :class:`ConfigError` when the peer is unknown or its model file is missing, and
    :class:`PeerUnavailableError` (a ``ConfigError``) when this OpenCV build lacks it.
    """
    if name not in PEERS:
        raise ConfigError(f'unknown peer tracker {name!r}; known: {sorted(PEERS)}')
    create = PEERS[name](peers_dir)
    return lambda: OpenCVTracker(create)


def available_peers(peers_dir: Optional[str] = None) -> List[str]:
    """The peers that can run here (model files present, OpenCV has the tracker)."""
    names = []
    for name in PEERS:
        try:
            PEERS[name](peers_dir)
        except ConfigError:
            continue
        names.append(name)
    return names
