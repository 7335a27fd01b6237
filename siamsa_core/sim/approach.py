"""Render a UAM approach: a pinhole camera flying at a textured planar object.

Frames (REP 103 optical frame): X right, Y down, Z forward, metres. Pixel coordinates follow
OpenCV: the centre of pixel (0, 0) is (0, 0), so a projected point is ``u = fx X / Z + cx``.
Boxes are ``(x, y, w, h)`` in the project's convention (a box covers ``x .. x + w`` with pixel
edges at half-integers shifted to integers), so a box's centre in pixel-centre coordinates is
``(x + (w - 1) / 2, y + (h - 1) / 2)`` — the tracker's own centre convention.

Disturbances follow the UAMT attributes: hovering wobble and wind (WD), fast motion (FM) and
motion blur, illumination change (IV) and low light (LI), partial occlusion (POC), the "UAM
attack" stick (UAM-A), out-of-view (OV), similar distractors (SOB) and viewpoint change (VC).
Everything is drawn from generators seeded by ``seed``: the same config gives the same pixels.

Textures (:mod:`siamsa_core.sim.textures`) are real photographs by default: a CC0 grass or
gravel surface behind the object with public-domain / CC0 photo posters on it, a photo print as
the object, prints of the same photo as the distractors and a brick pillar as the occluder, all
read from the files that the scikit-image wheel ships (no download). ``textures='procedural'``
uses colour noise instead.
The camera adds what makes a frame look taken rather than drawn: mipmapped (alias-free)
sampling, anti-aliased object edges, a mild vignette, signal-dependent shot and read noise and
a slight optical blur.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Iterator, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from siamsa_core.errors import ConfigError
from siamsa_core.sim import textures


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
        textures: ``'photo'`` (photographs shipped with scikit-image) or ``'procedural'``.
        full_occlusion_frames: frames of one episode (at a random time, 15 to 85 % of the
            approach) in which the occluder covers the whole target (0: none). Not part of any
            profile, so the profiles' figures stay as they were; for measuring how the tracker
            reports a target that cannot be seen (``SimFrame.visible_fraction`` is 0 then).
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
    textures: str = 'photo'
    full_occlusion_frames: int = 0

    def __post_init__(self) -> None:
        if self.frames < 2:
            raise ConfigError(f'frames must be >= 2, got {self.frames}')
        if not 0 <= self.full_occlusion_frames < self.frames:
            raise ConfigError(f'full_occlusion_frames must be in [0, frames), got '
                              f'{self.full_occlusion_frames}')
        if not 0 < self.end_range_m < self.start_range_m:
            raise ConfigError('need 0 < end_range_m < start_range_m')
        if min(self.object_size_m) <= 0 or self.rate_hz <= 0 or self.background_range_m <= 0:
            raise ConfigError('object size, rate and background range must be positive')
        if self.textures not in textures.TEXTURE_KINDS:
            raise ConfigError(f'textures must be one of {", ".join(textures.TEXTURE_KINDS)}, '
                              f'got {self.textures!r}')


@dataclass
class SimFrame:
    """One rendered frame and its exact truth.

    Attributes:
        index: frame number from 0.
        stamp_s: time since the first frame, s.
        image_bgr: ``(H, W, 3)`` uint8.
        box_xywh: the object's box clipped to the image, px; NaN when it is out of view.
        position_m: object centre ``(X, Y, Z)`` in the camera optical frame, m.
        visible_fraction: share of the object's projected area inside the image (0 while
            the full occlusion hides it; the partial occluder does not count here).
        occluded_fraction: share of the object's box covered by an occluder: the partial
            occluder's (0.25 to 0.6 of its width, the whole height), 1 under the full
            occlusion, else 0.
    """

    index: int
    stamp_s: float
    image_bgr: np.ndarray
    box_xywh: np.ndarray
    position_m: np.ndarray
    visible_fraction: float
    occluded_fraction: float = 0.0


def box_from_position(position_m: Sequence[float], object_size_m: Sequence[float],
                      camera: CameraIntrinsics) -> np.ndarray:
    """Box of a fronto-parallel object centred at ``position_m`` (no clipping), px."""
    x, y, z = (float(v) for v in position_m)
    w_px = camera.fx * object_size_m[0] / z
    h_px = camera.fy * object_size_m[1] / z
    u, v = camera.fx * x / z + camera.cx, camera.fy * y / z + camera.cy
    return np.array([u - (w_px - 1) / 2, v - (h_px - 1) / 2, w_px, h_px])


def position_from_box(box_xywh: Sequence[float], object_width_m: float,
                      camera: CameraIntrinsics) -> np.ndarray:
    """Pinhole estimate of the object centre from its box and known width: ``Z = fx W / w``."""
    x, y, w, h = (float(v) for v in box_xywh)
    z = camera.fx * object_width_m / w
    u, v = x + (w - 1) / 2, y + (h - 1) / 2
    return np.array([(u - camera.cx) * z / camera.fx, (v - camera.cy) * z / camera.fy, z])


def rotation_y(angle: float) -> np.ndarray:
    """``(3, 3)`` rotation about the camera's y axis (down) by ``angle`` rad."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


class Episode:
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
            episode = Episode(rng, n, 3, 5)
            kick = rng.normal(0, 0.25, 2)
            for i in range(episode.start, min(n, episode.stop)):
                x[i] += kick[0] * np.sin(np.pi * episode.phase(i))
                y[i] += kick[1] * np.sin(np.pi * episode.phase(i))
    if dist.out_of_view:
        episode = Episode(rng, n, 6, 10, lo=0.3, hi=0.7)
        side = rng.choice([-1.0, 1.0])
        for i in range(episode.start, min(n, episode.stop)):
            # Drift sideways until the object leaves the view, then come back.
            x[i] += side * 1.4 * np.sin(np.pi * episode.phase(i)) * z[i] * (
                config.camera.width / 2 / config.camera.fx)
    yaw = np.zeros(n)
    if dist.viewpoint:
        yaw = np.deg2rad(35.0) * np.sin(np.pi * s) * rng.choice([-1.0, 1.0])
    return np.stack([x, y, z], axis=1), yaw


class _Mip:
    """A texture, its 2x box-filtered reductions and their coverage masks (mipmapping).

    Warping a photo down with bilinear sampling aliases (shimmer, moire); sampling the level
    whose size is closest above the projected size keeps it as smooth as a camera's pixels.
    """

    def __init__(self, image: np.ndarray, min_side: int = 8, masks: bool = True):
        self.levels = [np.ascontiguousarray(image)]
        while min(self.levels[-1].shape[:2]) >= 2 * min_side:
            h, w = self.levels[-1].shape[:2]
            self.levels.append(cv2.resize(self.levels[-1], (w // 2, h // 2),
                                          interpolation=cv2.INTER_AREA))
        self.masks = ([np.full(level.shape[:2], 255, np.uint8) for level in self.levels]
                      if masks else [])

    def level_for(self, scale: float) -> int:
        """Index of the level to sample at ``scale`` frame px per level-0 px."""
        if scale >= 1.0:
            return 0
        return min(len(self.levels) - 1, int(np.floor(np.log2(1.0 / scale))))


@dataclass
class _Scene:
    """Everything drawn from the texture generator: the wall and the textures of the objects."""

    wall: _Mip
    wall_px_per_m: float
    target: _Mip
    distractors: List[_Mip]
    occluder: np.ndarray


def _wall_size(config: ApproachConfig) -> Tuple[int, int, float]:
    """Wall ``(height_px, width_px, px_per_m)`` for the photo wall.

    Wide enough for the view at the farthest wall distance with 0.5 m to spare for the drift
    (farther out the wall is mirrored), and sharp enough to be magnified at most 1.25 times at
    the nearest one (capped at 4096 px).
    """
    cam = config.camera
    far_m = config.start_range_m + config.background_range_m
    near_m = config.end_range_m + config.background_range_m
    half_w_m = far_m * max(cam.cx + 0.5, cam.width - cam.cx - 0.5) / cam.fx + 0.5
    half_h_m = far_m * max(cam.cy + 0.5, cam.height - cam.cy - 0.5) / cam.fy + 0.5
    px_per_m = 0.8 * max(cam.fx, cam.fy) / near_m
    px_per_m = min(px_per_m, 4096 / (2 * max(half_w_m, half_h_m)))
    return (int(round(2 * half_h_m * px_per_m)), int(round(2 * half_w_m * px_per_m)),
            px_per_m)


def photo_scene(config: ApproachConfig, rng) -> _Scene:
    """Photo wall with posters, a photo print as the target, similar prints as distractors."""
    height, width, px_per_m = _wall_size(config)
    wall_surface = textures.SURFACES[int(rng.integers(len(textures.SURFACES)))]
    wall = textures.surface_texture(rng, wall_surface, height, width, px_per_m)
    target_photo = textures.PRINTS[int(rng.integers(len(textures.PRINTS)))]
    posters = [name for name in textures.POSTERS if name != target_photo]
    # Posters on the wall where the view sees them most of the approach (+-1.8 m x +-1.3 m),
    # apart, and off the patch right behind the object so that the object stays separable
    # from the background (similar objects are the distractors' job).
    placed: List[Tuple[float, float, float, float]] = [(0.0, 0.0, 0.8, 0.6)]
    for name in rng.permutation(posters)[:int(rng.integers(3, 6))]:
        poster_w_m = rng.uniform(0.4, 0.9)
        poster_h_m = poster_w_m * rng.choice([2 / 3, 3 / 4, 1.0, 4 / 3])
        for _ in range(30):
            x_m, y_m = rng.uniform(-1, 1, 2) * (1.8, 1.3)
            if all(abs(x_m - x) > (poster_w_m + w) / 2 + 0.05
                   or abs(y_m - y) > (poster_h_m + h) / 2 + 0.05 for x, y, w, h in placed):
                break
        else:
            continue
        placed.append((x_m, y_m, poster_w_m, poster_h_m))
        card = textures.photo_print(rng, str(name), max(8, int(poster_h_m * px_per_m)),
                                    max(8, int(poster_w_m * px_per_m)), border=0.03)
        textures.paste_poster(wall, card, int(width / 2 + (x_m - poster_w_m / 2) * px_per_m),
                              int(height / 2 + (y_m - poster_h_m / 2) * px_per_m),
                              max(2, int(0.015 * px_per_m)))
    card_h, card_w = _card_size(config.object_size_m)
    target = textures.photo_print(rng, target_photo, card_h, card_w)
    # Similar objects: the same photo, cropped elsewhere, one of them in other colours.
    distractors = [textures.photo_print(rng, target_photo, card_h, card_w,
                                        hue_shift=int(rng.integers(12, 40))),
                   textures.photo_print(rng, target_photo, card_h, card_w)]
    occluder = textures.brick_texture(384, 256, dim=rng.uniform(0.5, 0.9))
    return _Scene(_Mip(wall, masks=False), px_per_m, _Mip(target), [_Mip(d) for d in distractors],
                  occluder)


def _card_size(object_size_m: Tuple[float, float]) -> Tuple[int, int]:
    """Texture size ``(height, width)`` px of a card: 768 px on its long side."""
    scale = 768 / max(object_size_m)
    return (max(16, int(round(object_size_m[1] * scale / 16)) * 16),
            max(16, int(round(object_size_m[0] * scale / 16)) * 16))


def _procedural_scene(rng) -> _Scene:
    """Smooth colour-noise wall (12 m x 9 m at 160 px/m) and synthetic cards."""
    wall = textures.noise_texture(rng, 1440, 1920, octaves=(6, 24, 96, 384), saturation=0.5)
    target = textures.synthetic_card(rng)
    distractor = _Mip(textures.synthetic_card(rng, hue_shift=int(rng.integers(20, 60))))
    occluder = np.full((8, 8, 3), (60, 85, 70), np.uint8)
    return _Scene(_Mip(wall, masks=False), 160.0, _Mip(target), [distractor, distractor],
                  occluder)


def vignette(cam: CameraIntrinsics) -> np.ndarray:
    """Relative illumination ``(H, W, 1)`` float32: a mild cos^4 fall-off (a quarter of it)."""
    u = (np.arange(cam.width, dtype=np.float32) - cam.cx) / cam.fx
    v = (np.arange(cam.height, dtype=np.float32) - cam.cy) / cam.fy
    tan2 = u[None, :] ** 2 + v[:, None] ** 2
    return (0.75 + 0.25 / (1 + tan2) ** 2)[..., None]


def render_approach(config: ApproachConfig) -> Iterator[SimFrame]:
    """Render the approach frame by frame (deterministic for ``config.seed``).

    Motion, textures and sensor noise draw from three generators spawned from the seed, so the
    trajectory and the truth do not depend on ``config.textures``.
    """
    motion_rng, texture_rng, noise_rng = (np.random.default_rng(s) for s in
                                          np.random.SeedSequence(config.seed).spawn(3))
    cam, dist = config.camera, config.disturbances
    scene = (photo_scene(config, texture_rng) if config.textures == 'photo'
             else _procedural_scene(texture_rng))
    positions, yaws = _trajectory(config, motion_rng)
    occlusion = Episode(motion_rng, config.frames, 8, 14) if dist.occlusion else None
    stick = Episode(motion_rng, config.frames, 5, 8) if dist.stick_attack else None
    lights = motion_rng.uniform(0, 2 * np.pi)
    shadow = Episode(motion_rng, config.frames, 10, 20) if dist.low_light else None
    # Its own generator, so that the other disturbances do not change with it.
    full_occlusion = (Episode(np.random.default_rng([config.seed, 35]), config.frames,
                              config.full_occlusion_frames, config.full_occlusion_frames)
                      if config.full_occlusion_frames > 0 else None)
    shading = vignette(cam)
    # Sensor noise: one field of standard normals, read at a random offset each frame (drawing
    # a frame of normals every frame would cost as much as the rest of the rendering).
    margin = 32
    noise_field = noise_rng.standard_normal((cam.height + 2 * margin, cam.width + 2 * margin, 3),
                                            dtype=np.float32)
    previous_corners = None
    half_w, half_h = config.object_size_m[0] / 2, config.object_size_m[1] / 2
    corners_obj = np.array([[-half_w, -half_h, 0], [half_w, -half_h, 0],
                            [half_w, half_h, 0], [-half_w, half_h, 0]])
    for index in range(config.frames):
        position, yaw = positions[index], yaws[index]
        # Background wall, fronto-parallel behind the object; it moves with the object's drift.
        wall_z = position[2] + config.background_range_m
        frame = render_wall(scene, position, wall_z, cam)
        if dist.distractors:
            for offset, mip in zip((-0.55, 0.6), scene.distractors):
                center = np.array([position[0] + offset, position[1] + 0.1 * offset,
                                   wall_z - 0.05])
                composite(frame, mip, project_points(corners_obj + center, cam))
        corners = corners_obj @ rotation_y(yaw).T + position
        projected = project_points(corners, cam)
        composite(frame, scene.target, projected)
        covered = 0.0
        if occlusion is not None and occlusion.phase(index) is not None:
            box = box_from_position(position, config.object_size_m, cam)
            cover = 0.25 + 0.35 * np.sin(np.pi * occlusion.phase(index))
            _paste(frame, scene.occluder, int(box[0] + box[2] * (1 - cover)),
                   int(box[1] - 0.2 * box[3]), int(box[0] + 1.3 * box[2]),
                   int(box[1] + 1.2 * box[3]))
            covered = float(cover)
        hidden = full_occlusion is not None and full_occlusion.phase(index) is not None
        if hidden:
            # A pillar in front of the whole target (and a margin around it).
            x0, y0 = projected.min(axis=0)
            x1, y1 = projected.max(axis=0)
            pad = 0.15 * (x1 - x0)
            _paste(frame, scene.occluder, int(x0 - pad), int(y0 - pad),
                   int(np.ceil(x1 + pad)), int(np.ceil(y1 + pad)))
        if stick is not None and stick.phase(index) is not None:
            _draw_stick(frame, stick.phase(index), cam)
        gain = 1.0
        if dist.illumination:
            gain *= 0.8 + 0.25 * np.sin(2 * np.pi * index / config.frames * 1.5 + lights)
        noise_scale = 1.0
        if shadow is not None and shadow.phase(index) is not None:
            # The UAM flies through a shadow: dark, and noisy from the camera's gain.
            gain *= 0.3 + 0.3 * abs(2 * shadow.phase(index) - 1)
            noise_scale = 2.4
        frame *= shading * np.float32(gain)
        # Shot and read noise: variance 2.25 + 0.05 I DN^2 (sigma 1.5 DN dark, 3 DN at I=128).
        sigma = np.sqrt(frame * np.float32(0.05) + np.float32(2.25)) * np.float32(noise_scale)
        dy, dx = (int(v) for v in noise_rng.integers(0, 2 * margin + 1, 2))
        frame += sigma * noise_field[dy:dy + cam.height, dx:dx + cam.width]
        frame = np.clip(frame, 0, 255).astype(np.uint8)
        if dist.motion_blur and previous_corners is not None:
            # Blur along the largest image motion of the object's corners (drift and zoom).
            moves = projected - previous_corners
            frame = _motion_blur(frame, moves[np.argmax(np.hypot(*moves.T))])
        previous_corners = projected
        frame = cv2.GaussianBlur(frame, (3, 3), 0.5)
        box, visible = _clipped_box(projected, cam)
        if hidden:
            visible, covered = 0.0, 1.0
        yield SimFrame(index, index / config.rate_hz, frame, box, position.copy(), visible,
                       covered)


def render_wall(scene: _Scene, position, wall_z: float, cam: CameraIntrinsics) -> np.ndarray:
    """The wall seen from the camera, ``(H, W, 3)`` float32, sampled from its mip level."""
    scale_x = cam.fx / wall_z / scene.wall_px_per_m
    scale_y = cam.fy / wall_z / scene.wall_px_per_m
    level = scene.wall.level_for(min(scale_x, scale_y))
    full_h, full_w = scene.wall.levels[0].shape[:2]
    image = scene.wall.levels[level]
    k_x, k_y = full_w / image.shape[1], full_h / image.shape[0]
    # Wall pixel centres of level 0 around the point behind the object; a level-l centre x_l
    # lies at k (x_l + 0.5) - 0.5 in level 0 (box-filtered reductions keep the edges).
    u0 = cam.fx * position[0] / wall_z + cam.cx
    v0 = cam.fy * position[1] / wall_z + cam.cy
    matrix = np.array([[scale_x * k_x, 0, u0 + scale_x * (0.5 * k_x - 0.5 - (full_w - 1) / 2)],
                       [0, scale_y * k_y, v0 + scale_y * (0.5 * k_y - 0.5 - (full_h - 1) / 2)]])
    frame = cv2.warpAffine(image, matrix, (cam.width, cam.height), flags=cv2.INTER_LINEAR,
                           borderMode=cv2.BORDER_REFLECT)
    return frame.astype(np.float32)


def project_points(points_m: np.ndarray, cam: CameraIntrinsics) -> np.ndarray:
    """Pinhole projection of ``(N, 3)`` camera-frame points, m, to ``(N, 2)`` image px."""
    return np.stack([cam.fx * points_m[:, 0] / points_m[:, 2] + cam.cx,
                     cam.fy * points_m[:, 1] / points_m[:, 2] + cam.cy], axis=1)


def composite(frame: np.ndarray, mip: _Mip, projected: np.ndarray) -> None:
    """Blend ``mip`` into float32 ``frame`` in place where its corners project to ``projected``.

    Only the bounding box of the projected quad is warped; the coverage mask is warped with
    the texture, so edges are anti-aliased and land exactly on the projected corners.
    """
    height, width = frame.shape[:2]
    x0 = max(0, int(np.floor(projected[:, 0].min())) - 1)
    x1 = min(width, int(np.ceil(projected[:, 0].max())) + 2)
    y0 = max(0, int(np.floor(projected[:, 1].min())) - 1)
    y1 = min(height, int(np.ceil(projected[:, 1].max())) + 2)
    if x1 <= x0 or y1 <= y0:
        return
    edges = np.hypot(*(np.roll(projected, -1, axis=0) - projected).T)  # top, right, bottom, left
    full_h, full_w = mip.levels[0].shape[:2]
    level = mip.level_for(max(edges[0] / full_w, edges[2] / full_w,
                              edges[1] / full_h, edges[3] / full_h))
    texture = mip.levels[level]
    h, w = texture.shape[:2]
    # Texture edges at -0.5 and w - 0.5 (pixel-centre coordinates, as OpenCV's warps use).
    corners = np.float32([[0, 0], [w, 0], [w, h], [0, h]]) - 0.5
    homography = cv2.getPerspectiveTransform(corners, np.float32(projected - (x0, y0)))
    size = (x1 - x0, y1 - y0)
    warped = cv2.warpPerspective(texture, homography, size, flags=cv2.INTER_LINEAR,
                                 borderMode=cv2.BORDER_REPLICATE)
    mask = cv2.warpPerspective(mip.masks[level], homography, size, flags=cv2.INTER_LINEAR)
    mask = mask.astype(np.float32)[..., None] * np.float32(1 / 255)
    roi = frame[y0:y1, x0:x1]
    roi += (warped.astype(np.float32) - roi) * mask


def _paste(frame: np.ndarray, texture: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> None:
    """Cover columns ``x0 .. x1 - 1``, rows ``y0 .. y1 - 1`` of ``frame`` with ``texture``."""
    height, width = frame.shape[:2]
    cx0, cy0, cx1, cy1 = max(0, x0), max(0, y0), min(width, x1), min(height, y1)
    if cx1 <= cx0 or cy1 <= cy0:
        return
    patch = cv2.resize(texture, (x1 - x0, y1 - y0), interpolation=cv2.INTER_LINEAR)
    frame[cy0:cy1, cx0:cx1] = patch[cy0 - y0:cy1 - y0, cx0 - x0:cx1 - x0]


def _draw_stick(frame: np.ndarray, phase: float, cam: CameraIntrinsics) -> None:
    """The "UAM attack" stick sweeping the view: a dark rod with a highlight along it."""
    angle = np.deg2rad(60 + 60 * phase)
    center = np.array([cam.width * (0.1 + 0.8 * phase), cam.height * 0.5])
    direction = np.array([np.cos(angle), np.sin(angle)]) * cam.width
    thickness = int(cam.width * 0.035)
    normal = np.array([-direction[1], direction[0]]) / cam.width
    for colour, width_px, shift in (((25, 25, 35), thickness, 0.0),
                                    ((75, 78, 88), max(1, thickness // 4), -0.2)):
        a = center - direction + normal * shift * thickness
        b = center + direction + normal * shift * thickness
        cv2.line(frame, (int(a[0]), int(a[1])), (int(b[0]), int(b[1])), colour, width_px,
                 cv2.LINE_AA)


def _motion_blur(frame: np.ndarray, motion_px: np.ndarray) -> np.ndarray:
    """Blur ``frame`` along ``motion_px`` over 0.6 of its length (odd, at most 31 px).

    A box filter along rows is exact and cheap; other directions are rotated onto the rows
    and back (two bilinear warps), several times faster than a 2-D line kernel.
    """
    length = float(np.hypot(*motion_px))
    if length < 2.0:
        return frame
    size = int(min(31, length * 0.6)) | 1
    angle = float(np.degrees(np.arctan2(motion_px[1], motion_px[0]))) % 180.0
    if min(angle, 180.0 - angle) < 1.0:
        return cv2.blur(frame, (size, 1), borderType=cv2.BORDER_REFLECT)
    if abs(angle - 90.0) < 1.0:
        return cv2.blur(frame, (1, size), borderType=cv2.BORDER_REFLECT)
    height, width = frame.shape[:2]
    c, s = motion_px / length
    side = int(np.ceil(np.hypot(height, width))) + size
    rotation = np.array([[c, s], [-s, c]])
    offset = (side - 1) / 2 - rotation @ np.array([(width - 1) / 2, (height - 1) / 2])
    matrix = np.hstack([rotation, offset[:, None]])
    rotated = cv2.warpAffine(frame, matrix, (side, side), flags=cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REFLECT)
    rotated = cv2.blur(rotated, (size, 1), borderType=cv2.BORDER_REFLECT)
    return cv2.warpAffine(rotated, matrix, (width, height),
                          flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP)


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
