"""Pinhole estimates of the target's position and scale from its box (the paper's X, Y, S).

Pixel conventions (``msg_conventions.md``, *Pixel conventions*): a box ``(x, y, w, h)`` is in
continuous image coordinates with pixel edges at integers (pixel ``i`` covers ``[i, i + 1)``),
so it covers ``x .. x + w`` and its centre is ``(x + w / 2, y + h / 2)``; ``CameraInfo``'s
``K`` puts pixel centres at integers (OpenCV, ``cx = (W - 1) / 2`` for a centred principal
point). The pinhole maths therefore use ``u = x + w / 2 - 0.5``, ``v = y + h / 2 - 0.5``
(:func:`box_center_px`). Outputs are in the camera optical frame (REP 103: x right, y down,
z forward), metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional, Sequence, Tuple

import numpy as np

from siamsa_ros.conversions import MessageError

if TYPE_CHECKING:
    from sensor_msgs.msg import CameraInfo

# Distortion models cv2.undistortPoints applies, with the number of D terms each one has.
DISTORTION_TERMS = {'plumb_bob': (5,), 'rational_polynomial': (8,)}
# Plausible intrinsics: a focal length of 1e6 px is a 1000 mm lens on 1 um pixels; a principal
# point more than this many image sides outside the image is no camera's.
MAX_FOCAL_PX = 1e6
MAX_PRINCIPAL_OFFSET = 1.0
MAX_DISTORTION_ABS = 1e4


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics of ``CameraInfo``: focal lengths and principal point in px, distortion."""

    fx: float
    fy: float
    cx: float
    cy: float
    distortion: Tuple[float, ...] = ()
    distortion_model: str = ''

    @classmethod
    def from_camera_info(cls, msg: CameraInfo) -> 'PinholeCamera':
        """Build from a ``sensor_msgs/CameraInfo``, checking that the intrinsics are plausible.

        ``K = [fx, s, cx, 0, fy, cy, 0, 0, 1]``: ``0 < fx, fy <= MAX_FOCAL_PX``, ``|s| <= fx``,
        the principal point within one image side of the image (``width`` / ``height`` of the
        message, when set; else within ``MAX_FOCAL_PX``), the last row ``0, 0, 1``. A non-zero
        ``D`` needs a model of :data:`DISTORTION_TERMS` with that many terms, each at most
        ``MAX_DISTORTION_ABS``. ``K[0] == 0`` (uncalibrated) is an error.
        """
        k = [float(v) for v in msg.k]
        if len(k) != 9 or not all(math.isfinite(v) for v in k):
            raise MessageError(f'camera_info K must be 9 finite numbers, got {k}')
        fx, skew, cx, fy, cy = k[0], k[1], k[2], k[4], k[5]
        if fx <= 0 or fy <= 0:
            raise MessageError(f'camera_info is uncalibrated or invalid: fx={fx}, fy={fy}')
        if fx > MAX_FOCAL_PX or fy > MAX_FOCAL_PX or abs(skew) > fx:
            raise MessageError(f'camera_info K is implausible: fx={fx}, fy={fy}, skew={skew} '
                               f'(focal lengths up to {MAX_FOCAL_PX:g} px, |skew| <= fx)')
        if k[3] != 0 or k[6] != 0 or k[7] != 0 or k[8] != 1:
            raise MessageError(f'camera_info K is not an intrinsic matrix (needs K[3] = K[6] = '
                               f'K[7] = 0 and K[8] = 1), got {k}')
        for name, value, side in (('cx', cx, int(msg.width)), ('cy', cy, int(msg.height))):
            low, high = ((-MAX_PRINCIPAL_OFFSET * side, (1 + MAX_PRINCIPAL_OFFSET) * side)
                         if side > 0 else (-MAX_FOCAL_PX, MAX_FOCAL_PX))
            if not low <= value <= high:
                raise MessageError(f'camera_info {name}={value} is implausible for a '
                                   f'{int(msg.width)}x{int(msg.height)} image (allowed '
                                   f'{low:g} .. {high:g})')
        distortion = tuple(float(v) for v in msg.d)
        if not all(math.isfinite(v) for v in distortion):
            raise MessageError(f'camera_info D has non-finite values: {distortion}')
        model = str(msg.distortion_model)
        if any(distortion):
            if model not in DISTORTION_TERMS:
                raise MessageError(f'unsupported distortion model {model!r} with non-zero D '
                                   f'(supported: {", ".join(DISTORTION_TERMS)})')
            if len(distortion) not in DISTORTION_TERMS[model]:
                raise MessageError(f'camera_info D has {len(distortion)} terms; {model} needs '
                                   f'{" or ".join(map(str, DISTORTION_TERMS[model]))}')
            if max(abs(v) for v in distortion) > MAX_DISTORTION_ABS:
                raise MessageError(f'camera_info D is implausible: {distortion}')
        return cls(fx, fy, cx, cy, distortion, model)

    def undistort_px(self, u: float, v: float) -> Tuple[float, float]:
        """Undistorted pixel position of ``(u, v)`` (the identity when D is all zero)."""
        if not any(self.distortion):
            return u, v
        import cv2

        k = np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], np.float64)
        try:
            point = cv2.undistortPoints(np.array([[[u, v]]], np.float64), k,
                                        np.asarray(self.distortion, np.float64), P=k)
        except cv2.error as exc:
            raise MessageError(f'cannot undistort ({u}, {v}) with D={self.distortion}: '
                               f'{str(exc).strip().splitlines()[-1]}') from None
        return float(point[0, 0, 0]), float(point[0, 0, 1])


# Continuous (pixel edges at integers) to K coordinates (pixel centres at integers).
EDGE_TO_CENTER_PX = -0.5


def box_center_px(box_xywh: Sequence[float]) -> Tuple[float, float]:
    """Centre of a box in ``K``'s pixel coordinates: ``(x + w / 2 - 0.5, y + h / 2 - 0.5)``."""
    x, y, w, h = box_xywh
    return (float(x) + float(w) / 2 + EDGE_TO_CENTER_PX,
            float(y) + float(h) / 2 + EDGE_TO_CENTER_PX)


def relative_scale(box_xywh: Sequence[float], init_box_xywh: Sequence[float]) -> float:
    """Scale ``s = sqrt(w h / (w0 h0))`` of a box relative to the init box (1 at init)."""
    return math.sqrt((box_xywh[2] * box_xywh[3]) / (init_box_xywh[2] * init_box_xywh[3]))


def depth_m(box_xywh: Sequence[float], init_box_xywh: Sequence[float], camera: PinholeCamera,
            object_width_m: Optional[float] = None,
            initial_range_m: Optional[float] = None,
            object_height_m: Optional[float] = None) -> float:
    """Range ``Z`` along the optical axis, m.

    With a known object width ``W``: ``Z = fx W / w``; with its height ``H`` too, from the
    area: ``Z = sqrt(fx fy W H / (w h))`` (a target turned about its vertical axis by ``a``
    looks ``cos a`` narrower, which the width alone reads as range, while its box grows in
    height). With the range at init ``Z0``: ``Z = Z0 / s`` (:func:`relative_scale`). Exactly
    one of ``object_width_m`` and ``initial_range_m`` must be given.
    """
    if (object_width_m is None) == (initial_range_m is None):
        raise ValueError('give exactly one of object_width_m and initial_range_m')
    if object_width_m is not None and object_height_m:
        return math.sqrt(camera.fx * camera.fy * object_width_m * object_height_m
                         / (float(box_xywh[2]) * float(box_xywh[3])))
    if object_width_m is not None:
        return camera.fx * object_width_m / float(box_xywh[2])
    return initial_range_m / relative_scale(box_xywh, init_box_xywh)


def position_m(box_xywh: Sequence[float], init_box_xywh: Sequence[float],
               camera: PinholeCamera, object_width_m: Optional[float] = None,
               initial_range_m: Optional[float] = None,
               object_height_m: Optional[float] = None) -> Tuple[float, float, float]:
    """Target position ``(X, Y, Z)`` in the camera optical frame, m.

    ``X = (u - cx) Z / fx``, ``Y = (v - cy) Z / fy`` with ``(u, v)`` the box centre
    (:func:`box_center_px`, undistorted first when ``D`` is non-zero) and ``Z`` from
    :func:`depth_m`.

    Raises:
        MessageError: the position is not finite (it is then not published).
    """
    z = depth_m(box_xywh, init_box_xywh, camera, object_width_m, initial_range_m,
                object_height_m)
    u, v = camera.undistort_px(*box_center_px(box_xywh))
    position = (u - camera.cx) * z / camera.fx, (v - camera.cy) * z / camera.fy, z
    if not all(math.isfinite(value) for value in position):
        raise MessageError(f'position {position} m is not finite (box {tuple(box_xywh)})')
    return position
