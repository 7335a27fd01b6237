"""Render a UAM approach: a pinhole camera flying at a textured planar object.

Frames (REP 103 optical frame): X right, Y down, Z forward, metres. Pixel coordinates follow
OpenCV: the centre of pixel (0, 0) is (0, 0), so a projected point is ``u = fx X / Z + cx``.
Boxes are ``(x, y, w, h)`` in the project's convention (a box covers ``x .. x + w`` with pixel
edges at half-integers shifted to integers), so a box's centre in pixel-centre coordinates is
``(x + (w - 1) / 2, y + (h - 1) / 2)`` — the tracker's own centre convention.

Disturbances follow the UAMT attributes: hovering wobble and wind (WD), fast motion (FM) and
motion blur, illumination change (IV) and low light (LI), partial occlusion (POC), the "UAM
attack" stick (UAM-A), out-of-view (OV), similar distractors (SOB) and viewpoint change (VC).
Everything is drawn from one seeded generator: the same config gives the same pixels.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Iterator, List, Optional, Tuple

import cv2
import numpy as np

from siamsa_core.errors import ConfigError


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in px (no distortion); defaults match UAMT100's 800x600 frames."""

    width: int = 800
    height: int = 600
    fx: float = 620.0
    fy: float = 620.0
    cx: float = 399.5
    cy: float = 299.5

    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix ``K``."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


@dataclass(frozen=True)
class Disturbances:
    """Which disturbances are on (each can be switched alone)."""

    wobble: bool = True
    wind: bool = True
    fast_motion: bool = False
    motion_blur: bool = True
    illumination: bool = True
    low_light: bool = False
    occlusion: bool = False
    stick_attack: bool = False
    out_of_view: bool = False
    distractors: bool = False
    viewpoint: bool = True

    @classmethod
    def none(cls) -> 'Disturbances':
        """Everything off: a smooth, well-lit, straight approach."""
        return cls(**{f.name: False for f in dataclasses.fields(cls)})

    @classmethod
    def everything(cls) -> 'Disturbances':
        """Everything on."""
        return cls(**{f.name: True for f in dataclasses.fields(cls)})

    def attributes(self) -> List[str]:
        """UAMT attribute names of the disturbances that are on (SV always: it is an approach)."""
        names = {'wind': 'WD', 'fast_motion': 'FM', 'low_light': 'LI', 'occlusion': 'POC',
                 'stick_attack': 'UAM-A', 'out_of_view': 'OV', 'distractors': 'SOB',
                 'viewpoint': 'VC', 'illumination': 'IV'}
        return ['SV'] + [names[k] for k, v in dataclasses.asdict(self).items()
                         if v and k in names]


PROFILES = {
    'calm': Disturbances.none(),
    'default': Disturbances(),
    'stress': Disturbances.everything(),
}


@dataclass(frozen=True)
class ApproachConfig:
    """One simulated approach.

    Attributes:
        camera: intrinsics of the onboard camera.
        frames: number of frames.
        rate_hz: frame rate (UAMT100: 10 Hz).
        start_range_m / end_range_m: object distance along Z at the first / last frame, m.
        object_size_m: width and height of the planar object, m.
        background_range_m: distance of the textured wall behind the object, m.
        disturbances: which disturbances are on.
        seed: seed of every random choice (textures, trajectory, noise).
    """

    camera: CameraIntrinsics = field(default_factory=CameraIntrinsics)
    frames: int = 100
    rate_hz: float = 10.0
    start_range_m: float = 4.0
    end_range_m: float = 0.45
    object_size_m: Tuple[float, float] = (0.30, 0.20)
    background_range_m: float = 1.5
    disturbances: Disturbances = field(default_factory=Disturbances)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.frames < 2:
            raise ConfigError(f'frames must be >= 2, got {self.frames}')
        if not 0 < self.end_range_m < self.start_range_m:
            raise ConfigError('need 0 < end_range_m < start_range_m')
        if min(self.object_size_m) <= 0 or self.rate_hz <= 0 or self.background_range_m <= 0:
            raise ConfigError('object size, rate and background range must be positive')


@dataclass
class SimFrame:
    """One rendered frame and its exact truth.

    Attributes:
        index: frame number from 0.
        stamp_s: time since the first frame, s.
        image_bgr: ``(H, W, 3)`` uint8.
        box_xywh: the object's box clipped to the image, px; NaN when it is out of view.
        position_m: object centre ``(X, Y, Z)`` in the camera optical frame, m.
        visible_fraction: share of the object's projected area inside the image.
    """

    index: int
    stamp_s: float
    image_bgr: np.ndarray
    box_xywh: np.ndarray
    position_m: np.ndarray
    visible_fraction: float


def box_from_position(position_m, object_size_m, camera: CameraIntrinsics) -> np.ndarray:
    """Box of a fronto-parallel object centred at ``position_m`` (no clipping), px."""
    x, y, z = (float(v) for v in position_m)
    w_px = camera.fx * object_size_m[0] / z
    h_px = camera.fy * object_size_m[1] / z
    u, v = camera.fx * x / z + camera.cx, camera.fy * y / z + camera.cy
    return np.array([u - (w_px - 1) / 2, v - (h_px - 1) / 2, w_px, h_px])


def position_from_box(box_xywh, object_width_m: float, camera: CameraIntrinsics) -> np.ndarray:
    """Pinhole estimate of the object centre from its box and known width: ``Z = fx W / w``."""
    x, y, w, h = (float(v) for v in box_xywh)
    z = camera.fx * object_width_m / w
    u, v = x + (w - 1) / 2, y + (h - 1) / 2
    return np.array([(u - camera.cx) * z / camera.fx, (v - camera.cy) * z / camera.fy, z])


def _noise_texture(rng, height, width, octaves=(4, 16, 64), saturation=0.6) -> np.ndarray:
    image = np.zeros((height, width, 3), np.float32)
    for octave in octaves:
        small = rng.random((max(2, height // octave), max(2, width // octave), 3))
        image += cv2.resize(small.astype(np.float32), (width, height),
                            interpolation=cv2.INTER_CUBIC) * octave
    image -= image.min()
    image /= max(float(image.max()), 1e-6)
    gray = image.mean(axis=2, keepdims=True)
    return np.clip((gray + saturation * (image - gray)) * 255, 0, 255).astype(np.uint8)


def _object_texture(rng, height=240, width=360, hue_shift=0) -> np.ndarray:
    """A printed-box look: colour panels, a disc, a label, fine print and a dark rim."""
    tex = _noise_texture(rng, height, width, octaves=(8, 32), saturation=0.9)
    panel = np.array([40, 60, 200], np.float32)
    tex[:, : width // 3] = (tex[:, : width // 3] * 0.4 + panel * 0.6).astype(np.uint8)
    cv2.circle(tex, (2 * width // 3, height // 2), height // 4, (240, 220, 30), -1)
    cv2.putText(tex, 'UAM', (width // 2, height - 24), cv2.FONT_HERSHEY_SIMPLEX, 1.6,
                (20, 20, 20), 3)
    for row in range(12, height // 3, 14):
        cv2.line(tex, (width // 3 + 12, row), (width - 12, row), (30, 30, 30), 1)
    cv2.rectangle(tex, (0, 0), (width - 1, height - 1), (15, 15, 15), 8)
    if hue_shift:
        hsv = cv2.cvtColor(tex, cv2.COLOR_BGR2HSV)
        hsv[..., 0] = (hsv[..., 0].astype(int) + hue_shift) % 180
        tex = cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)
    return tex


def _rot_y(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


class _Episode:
    """A random interval of frames ``[start, stop)``."""

    def __init__(self, rng, frames: int, min_len: int, max_len: int, lo=0.15, hi=0.85):
        length = int(rng.integers(min_len, max_len + 1))
        first = int(lo * frames)
        self.start = int(rng.integers(first, max(first + 1, int(hi * frames) - length)))
        self.stop = self.start + length

    def phase(self, index: int) -> Optional[float]:
        """Progress 0..1 inside the episode, or None outside it."""
        if self.start <= index < self.stop:
            return (index - self.start) / max(1, self.stop - self.start - 1)
        return None


def _trajectory(config: ApproachConfig, rng) -> Tuple[np.ndarray, np.ndarray]:
    """Object centres ``(frames, 3)`` in the camera frame and yaw angles ``(frames,)``."""
    n, dist = config.frames, config.disturbances
    t = np.arange(n) / config.rate_hz
    s = np.linspace(0.0, 1.0, n)
    # Decelerating approach: fast far away, slow near the object.
    z = config.end_range_m + (config.start_range_m - config.end_range_m) * (1 - s) ** 1.4
    x = np.zeros(n)
    y = np.zeros(n)
    if dist.wobble:
        phases = rng.uniform(0, 2 * np.pi, 4)
        x += 0.04 * np.sin(2 * np.pi * 0.35 * t + phases[0]) + 0.015 * np.sin(
            2 * np.pi * 1.1 * t + phases[1])
        y += 0.03 * np.sin(2 * np.pi * 0.27 * t + phases[2]) + 0.01 * np.sin(
            2 * np.pi * 0.9 * t + phases[3])
    if dist.wind:
        gust = np.cumsum(rng.normal(0, 0.012, (n, 2)), axis=0)
        gust -= np.linspace(0, 1, n)[:, None] * gust[-1]  # the controller brings it back
        x += gust[:, 0]
        y += gust[:, 1]
    if dist.fast_motion:
        for _ in range(2):
            episode = _Episode(rng, n, 3, 5)
            kick = rng.normal(0, 0.25, 2)
            for i in range(episode.start, min(n, episode.stop)):
                x[i] += kick[0] * np.sin(np.pi * episode.phase(i))
                y[i] += kick[1] * np.sin(np.pi * episode.phase(i))
    if dist.out_of_view:
        episode = _Episode(rng, n, 6, 10, lo=0.3, hi=0.7)
        side = rng.choice([-1.0, 1.0])
        for i in range(episode.start, min(n, episode.stop)):
            # Drift sideways until the object leaves the view, then come back.
            x[i] += side * 1.4 * np.sin(np.pi * episode.phase(i)) * z[i] * (
                config.camera.width / 2 / config.camera.fx)
    yaw = np.zeros(n)
    if dist.viewpoint:
        yaw = np.deg2rad(35.0) * np.sin(np.pi * s) * rng.choice([-1.0, 1.0])
    return np.stack([x, y, z], axis=1), yaw


def render_approach(config: ApproachConfig) -> Iterator[SimFrame]:
    """Render the approach frame by frame (deterministic for ``config.seed``)."""
    rng = np.random.default_rng(config.seed)
    cam, dist = config.camera, config.disturbances
    # 12 m x 9 m of wall at 160 px/m: wider than the view at the farthest wall distance.
    wall = _noise_texture(rng, 1440, 1920, octaves=(6, 24, 96, 384), saturation=0.5)
    wall_px_per_m = 160.0
    target = _object_texture(rng)
    distractor = _object_texture(rng, hue_shift=int(rng.integers(20, 60)))
    positions, yaws = _trajectory(config, rng)
    occlusion = _Episode(rng, config.frames, 8, 14) if dist.occlusion else None
    stick = _Episode(rng, config.frames, 5, 8) if dist.stick_attack else None
    lights = rng.uniform(0, 2 * np.pi)
    shadow = _Episode(rng, config.frames, 10, 20) if dist.low_light else None
    previous_corners = None
    half_w, half_h = config.object_size_m[0] / 2, config.object_size_m[1] / 2
    corners_obj = np.array([[-half_w, -half_h, 0], [half_w, -half_h, 0],
                            [half_w, half_h, 0], [-half_w, half_h, 0]])
    tex_corners = np.float32([[0, 0], [target.shape[1], 0], [target.shape[1], target.shape[0]],
                              [0, target.shape[0]]])
    for index in range(config.frames):
        position, yaw = positions[index], yaws[index]
        # Background wall, fronto-parallel behind the object; it moves with the object's drift.
        wall_z = position[2] + config.background_range_m
        scale = cam.fx / wall_z / wall_px_per_m
        wall_center = (cam.fx * position[0] / wall_z + cam.cx,
                       cam.fy * position[1] / wall_z + cam.cy)
        matrix = np.array([[scale, 0, wall_center[0] - scale * wall.shape[1] / 2],
                           [0, scale, wall_center[1] - scale * wall.shape[0] / 2]])
        frame = cv2.warpAffine(wall, matrix, (cam.width, cam.height), flags=cv2.INTER_AREA,
                               borderMode=cv2.BORDER_REFLECT).astype(np.float32)
        if dist.distractors:
            for offset in (-0.55, 0.6):
                center = np.array([position[0] + offset, position[1] + 0.1 * offset,
                                   wall_z - 0.05])
                frame = _composite(frame, distractor, tex_corners,
                                   _project(corners_obj + center, cam), cam)
        corners = corners_obj @ _rot_y(yaw).T + position
        projected = _project(corners, cam)
        frame = _composite(frame, target, tex_corners, projected, cam)
        if occlusion is not None and occlusion.phase(index) is not None:
            box = box_from_position(position, config.object_size_m, cam)
            cover = 0.25 + 0.35 * np.sin(np.pi * occlusion.phase(index))
            x0 = int(box[0] + box[2] * (1 - cover))
            cv2.rectangle(frame, (x0, int(box[1] - 0.2 * box[3])),
                          (int(box[0] + 1.3 * box[2]), int(box[1] + 1.2 * box[3])),
                          (60, 85, 70), -1)
        if stick is not None and stick.phase(index) is not None:
            p = stick.phase(index)
            angle = np.deg2rad(60 + 60 * p)
            center = (cam.width * (0.1 + 0.8 * p), cam.height * 0.5)
            length = cam.width
            dx, dy = np.cos(angle) * length, np.sin(angle) * length
            cv2.line(frame, (int(center[0] - dx), int(center[1] - dy)),
                     (int(center[0] + dx), int(center[1] + dy)), (25, 25, 35),
                     int(cam.width * 0.035), cv2.LINE_AA)
        gain = 1.0
        if dist.illumination:
            gain *= 0.8 + 0.25 * np.sin(2 * np.pi * index / config.frames * 1.5 + lights)
        noise_sigma = 2.5
        if shadow is not None and shadow.phase(index) is not None:
            # The UAM flies through a shadow: dark and noisy for a while.
            gain *= 0.3 + 0.3 * abs(2 * shadow.phase(index) - 1)
            noise_sigma = 6.0
        frame = frame * gain + rng.normal(0, noise_sigma, frame.shape)
        frame = np.clip(frame, 0, 255).astype(np.uint8)
        if dist.motion_blur and previous_corners is not None:
            # Blur along the largest image motion of the object's corners (drift and zoom).
            moves = projected - previous_corners
            frame = _motion_blur(frame, moves[np.argmax(np.hypot(*moves.T))])
        previous_corners = projected
        frame = cv2.GaussianBlur(frame, (3, 3), 0.5)
        box, visible = _clipped_box(projected, cam)
        yield SimFrame(index, index / config.rate_hz, frame, box, position.copy(), visible)


def _project(points_m: np.ndarray, cam: CameraIntrinsics) -> np.ndarray:
    return np.stack([cam.fx * points_m[:, 0] / points_m[:, 2] + cam.cx,
                     cam.fy * points_m[:, 1] / points_m[:, 2] + cam.cy], axis=1)


def _composite(frame, texture, tex_corners, projected, cam) -> np.ndarray:
    """Draw ``texture`` onto ``frame`` where its corners project to ``projected`` (px)."""
    # Pixel-centre coordinates to OpenCV's warp convention (the same: centres at integers).
    homography = cv2.getPerspectiveTransform(tex_corners - 0.5, np.float32(projected))
    size = (cam.width, cam.height)
    warped = cv2.warpPerspective(texture, homography, size, flags=cv2.INTER_AREA)
    mask = cv2.warpPerspective(np.full(texture.shape[:2], 255, np.uint8), homography, size,
                               flags=cv2.INTER_LINEAR).astype(np.float32)[..., None] / 255.0
    return frame * (1 - mask) + warped.astype(np.float32) * mask


def _motion_blur(frame: np.ndarray, motion_px: np.ndarray) -> np.ndarray:
    length = float(np.hypot(*motion_px))
    if length < 2.0:
        return frame
    size = int(min(31, length * 0.6)) | 1
    kernel = np.zeros((size, size), np.float32)
    direction = motion_px / length
    for k in np.linspace(-(size // 2), size // 2, 2 * size):
        x, y = int(round(size // 2 + k * direction[0])), int(round(size // 2 + k * direction[1]))
        if 0 <= x < size and 0 <= y < size:
            kernel[y, x] = 1.0
    return cv2.filter2D(frame, -1, kernel / kernel.sum())


def _clipped_box(projected: np.ndarray, cam: CameraIntrinsics) -> Tuple[np.ndarray, float]:
    """Axis-aligned box of the projected corners (pixel-centre coords) clipped to the image."""
    x0, y0 = projected.min(axis=0) + 0.5
    x1, y1 = projected.max(axis=0) + 0.5
    full = max((x1 - x0) * (y1 - y0), 1e-9)
    cx0, cy0 = max(x0, 0.0), max(y0, 0.0)
    cx1, cy1 = min(x1, float(cam.width)), min(y1, float(cam.height))
    if cx1 <= cx0 or cy1 <= cy0:
        return np.full(4, np.nan), 0.0
    visible = (cx1 - cx0) * (cy1 - cy0) / full
    return np.array([cx0, cy0, cx1 - cx0, cy1 - cy0]), float(visible)
