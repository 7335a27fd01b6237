"""Validation of the console's requests: pure Python, no ROS and no web framework.

Every control request is a small JSON object; anything else is refused with a
:class:`RequestError` that carries the HTTP status and a message for the operator, before
anything is sent to the tracker. Boxes and points are in image px of the image the console
last received (pixel edges at integers, ``msg_conventions.md``).
"""

from __future__ import annotations

import json
import math
from typing import Any, Dict, Optional, Sequence, Tuple

# Largest request body accepted (bytes): a box request is under 200 bytes.
MAX_BODY_BYTES = 4096
# Smallest side of a dragged box (px): below it a drag is a click.
MIN_BOX_SIDE_PX = 2.0
MAX_STAMP_NS = 2 ** 63 - 1


class RequestError(Exception):
    """A refused request: ``status`` (HTTP code) and ``message`` (shown to the operator)."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


def parse_body(raw: bytes, content_type: str) -> Dict[str, Any]:
    """The JSON object of a request body; :class:`RequestError` 413 / 415 / 400 otherwise."""
    if len(raw) > MAX_BODY_BYTES:
        raise RequestError(413, f'request body of {len(raw)} bytes; at most {MAX_BODY_BYTES}')
    if content_type != 'application/json':
        raise RequestError(415, f'Content-Type must be application/json, got '
                                f'{content_type or "none"!r}')
    try:
        body = json.loads(raw.decode('utf-8'))
    except (UnicodeDecodeError, ValueError) as exc:
        raise RequestError(400, f'the body is not valid JSON: {exc}') from None
    if not isinstance(body, dict):
        raise RequestError(400, f'the body must be a JSON object, got {type(body).__name__}')
    return body


def _numbers(value: Any, count: int, name: str) -> Tuple[float, ...]:
    if (not isinstance(value, list) or len(value) != count
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)):
        raise RequestError(400, f'{name} must be a list of {count} numbers, got {value!r}'[:200])
    numbers = tuple(float(v) for v in value)
    if not all(math.isfinite(v) for v in numbers):
        raise RequestError(400, f'{name} must be finite, got {numbers}')
    return numbers


def _stamp(body: Dict[str, Any]) -> int:
    # A decimal string too: JavaScript numbers lose the last digits of a stamp in ns.
    stamp = body.get('stamp_ns', 0)
    if isinstance(stamp, str) and stamp.isdigit() and len(stamp) <= 19:
        stamp = int(stamp)
    if isinstance(stamp, bool) or not isinstance(stamp, int) or not 0 <= stamp <= MAX_STAMP_NS:
        raise RequestError(400, f'stamp_ns must be an integer in [0, 2^63), got {stamp!r}'[:200])
    return stamp


def _only(body: Dict[str, Any], allowed: Sequence[str]) -> None:
    unknown = sorted(set(body) - set(allowed))
    if unknown:
        raise RequestError(400, f'unknown field(s) {unknown}; allowed: {list(allowed)}'[:200])


def _image_size(image_wh: Optional[Tuple[int, int]]) -> Tuple[int, int]:
    if image_wh is None:
        raise RequestError(409, 'no image received yet: nothing to start on')
    return image_wh


def box_request(body: Dict[str, Any], image_wh: Optional[Tuple[int, int]]
                ) -> Tuple[Tuple[float, float, float, float], int]:
    """``(box_xywh, stamp_ns)`` of ``{"box": [x, y, w, h], "stamp_ns": n}``.

    The box must lie inside the ``image_wh = (W, H)`` image and be at least
    :data:`MIN_BOX_SIDE_PX` on each side; ``stamp_ns`` (optional, 0 = the latest image) names
    the image it was drawn on (an integer or a decimal string).
    """
    _only(body, ('box', 'stamp_ns'))
    width, height = _image_size(image_wh)
    x, y, w, h = _numbers(body.get('box'), 4, 'box')
    if w < MIN_BOX_SIDE_PX or h < MIN_BOX_SIDE_PX:
        raise RequestError(400, f'box {w:g}x{h:g} px is smaller than {MIN_BOX_SIDE_PX:g} px')
    if x < 0 or y < 0 or x + w > width or y + h > height:
        raise RequestError(422, f'box ({x:g}, {y:g}, {w:g}, {h:g}) is not inside the '
                                f'{width}x{height} image')
    return (x, y, w, h), _stamp(body)


def point_request(body: Dict[str, Any], image_wh: Optional[Tuple[int, int]]
                  ) -> Tuple[Tuple[float, float], int]:
    """``((u, v), stamp_ns)`` of ``{"point": [u, v], "stamp_ns": n}`` inside the image."""
    _only(body, ('point', 'stamp_ns'))
    width, height = _image_size(image_wh)
    u, v = _numbers(body.get('point'), 2, 'point')
    if not (0 <= u < width and 0 <= v < height):
        raise RequestError(422, f'point ({u:g}, {v:g}) is not inside the {width}x{height} '
                                'image')
    return (u, v), _stamp(body)


def empty_request(body: Dict[str, Any]) -> None:
    """A request that takes no fields (reset): ``{}``."""
    _only(body, ())
