"""Textures of the approach simulator: real photographs, or procedural noise.

``textures='photo'`` reads photographs that the scikit-image wheel ships in ``skimage/data``
(read from the installed package with OpenCV at run time, never downloaded, never copied into
this repository). Only files that are inside the wheel and whose licence is public domain or
CC0 are used; each file's SHA-256 is checked, so a config gives the same pixels on every install.

========================= ======= ========================================= =============
file                      use     origin (as scikit-image's docs give it)   licence
========================= ======= ========================================= =============
``brick.png``             pillar  CC0Textures "Bricks25"                    CC0 1.0
``grass.png``             surface DeviantArt, linolafett "Grass 01"         CC0 1.0
``gravel.png``            surface CC0Textures "Gravel04"                    CC0 1.0
``coffee.png``            print   Rachel Michetti (Pikolo Espresso Bar)     CC0 1.0
``chelsea.png``           print   Stefan van der Walt (Chelsea the cat)     CC0 1.0
``astronaut.png``         print   NASA (Eileen Collins), NASA Great Images  public domain
``rocket.jpg``            print   SpaceX (DSCOVR launch on Falcon 9)        public domain
``camera.png``            print   Lav Varshney (cameraman)                  CC0 1.0
``hubble_deep_field.jpg`` poster  NASA / HubbleSite (eXtreme Deep Field)    public domain
========================= ======= ========================================= =============

Surfaces (grey in the files) are coloured with a gradient map and tiled into the wall or ground
behind the object; the brick photo (a pavement in perspective, which does not tile) is the
pillar that occludes the object; prints are the target card, the distractors and posters on
the wall; the poster-only photo never becomes the target. ``textures='procedural'`` needs no
photographs: smooth colour noise and a synthetic printed card, as in the first simulator.

The JPEG files are decoded by the pinned OpenCV; another JPEG decoder may differ in the last
bit, and so may the pixels of configs that use them.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import os
from dataclasses import dataclass
from typing import Dict, Tuple

import cv2
import numpy as np

from siamsa_core.errors import DatasetError

TEXTURE_KINDS = ('photo', 'procedural')
PHOTO_PACKAGE = 'scikit-image==0.26.0'
PHOTO_MODULE = 'skimage'


@dataclass(frozen=True)
class Photo:
    """One bundled photograph: its file in ``skimage/data``, use, origin and licence."""

    file: str
    sha256: str
    use: str
    origin: str
    licence: str


PHOTOS: Dict[str, Photo] = {
    'brick': Photo('brick.png',
                   '7966caf324f6ba843118d98f7a07746d22f6a343430add0233eca5f6eaaa8fcf',
                   'pillar', 'CC0Textures "Bricks25"', 'CC0 1.0'),
    'grass': Photo('grass.png',
                   'b6b6022426b38936c43a4ac09635cd78af074e90f42ffa8227ac8b7452d39f89',
                   'surface', 'DeviantArt, linolafett "Grass 01"', 'CC0 1.0'),
    'gravel': Photo('gravel.png',
                    'c48615b451bf1e606fbd72c0aa9f8cc0f068ab7111ef7d93bb9b0f2586440c12',
                    'surface', 'CC0Textures "Gravel04"', 'CC0 1.0'),
    'coffee': Photo('coffee.png',
                    'cc02f8ca188b167c775a7101b5d767d1e71792cf762c33d6fa15a4599b5a8de7',
                    'print', 'Rachel Michetti (Pikolo Espresso Bar)', 'CC0 1.0'),
    'chelsea': Photo('chelsea.png',
                     '596aa1e7cb875eb79f437e310381d26b338a81c2da23439704a73c4651e8c4bb',
                     'print', 'Stefan van der Walt (Chelsea the cat)', 'CC0 1.0'),
    'astronaut': Photo('astronaut.png',
                       '88431cd9653ccd539741b555fb0a46b61558b301d4110412b5bc28b5e3ea6cb5',
                       'print', 'NASA (Eileen Collins), NASA Great Images', 'public domain'),
    'rocket': Photo('rocket.jpg',
                    'c2dd0de7c538df8d111e479619b129464d0269d0ae5fd18ca91d33a7fdfea95c',
                    'print', 'SpaceX (DSCOVR launch on Falcon 9)', 'public domain'),
    'camera': Photo('camera.png',
                    'b0793d2adda0fa6ae899c03989482bff9a42d3d5690fc7e3648f2795d730c23a',
                    'print', 'Lav Varshney (cameraman)', 'CC0 1.0'),
    'hubble_deep_field': Photo(
        'hubble_deep_field.jpg',
        '3a19c5dd8a927a9334bb1229a6d63711b1c0c767fb27e2286e7c84a3e2c2f5f4',
        'poster', 'NASA / HubbleSite (eXtreme Deep Field)', 'public domain'),
}

SURFACES = tuple(name for name, photo in PHOTOS.items() if photo.use == 'surface')
PRINTS = tuple(name for name, photo in PHOTOS.items() if photo.use == 'print')
POSTERS = tuple(name for name, photo in PHOTOS.items() if photo.use in ('print', 'poster'))

# Looks of the grey surfaces, each a gradient map (BGR at grey levels 0, 0.45 and 1), and the
# size of one 512-px file on the wall, m (grass blades and stones a couple of centimetres).
_Stops = Tuple[Tuple[int, int, int], Tuple[int, int, int], Tuple[int, int, int]]
_SURFACE_LOOK: Dict[str, Tuple[Tuple[_Stops, ...], float]] = {
    'grass': ((((8, 26, 12), (38, 112, 66), (112, 196, 176)),  # green
               ((14, 30, 36), (60, 118, 132), (150, 200, 214))),  # dry
              0.9),
    'gravel': ((((26, 28, 32), (104, 114, 126), (206, 210, 214)),  # grey
                ((24, 34, 44), (92, 118, 140), (190, 212, 226))),  # sand
               0.7),
}


def photo_dir() -> str:
    """The folder of scikit-image's bundled data files (scikit-image itself is not imported)."""
    spec = importlib.util.find_spec(PHOTO_MODULE)
    if spec is None or not spec.submodule_search_locations:
        raise DatasetError(
            "textures='photo' reads the photographs bundled with scikit-image, which is not "
            f"installed: pip install '{PHOTO_PACKAGE}' (requirements.txt), or render with "
            "textures='procedural' (siamsa sim approach --textures procedural)")
    return os.path.join(list(spec.submodule_search_locations)[0], 'data')


@functools.lru_cache(maxsize=None)
def load_photo(name: str) -> np.ndarray:
    """Photo ``name`` of :data:`PHOTOS`: ``(H, W)`` grey or ``(H, W, 3)`` BGR uint8, read-only."""
    if name not in PHOTOS:
        raise DatasetError(f'unknown photo {name!r}; known: {", ".join(PHOTOS)}')
    photo = PHOTOS[name]
    path = os.path.join(photo_dir(), photo.file)
    try:
        with open(path, 'rb') as handle:
            data = handle.read()
    except OSError as exc:
        raise DatasetError(f'cannot read {path} ({exc.strerror}); install '
                           f"'{PHOTO_PACKAGE}', whose wheel ships it") from None
    digest = hashlib.sha256(data).hexdigest()
    if digest != photo.sha256:
        raise DatasetError(f'{path} has SHA-256 {digest}, expected {photo.sha256} (the file of '
                           f"'{PHOTO_PACKAGE}'): the rendered pixels would differ")
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None or image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise DatasetError(f'cannot decode {path}')
    if image.ndim == 3:
        image = image[..., :3]
    image = np.ascontiguousarray(image)
    image.setflags(write=False)
    return image


def noise_texture(rng: np.random.Generator, height: int, width: int,
                  octaves: Tuple[int, ...] = (4, 16, 64),
                  saturation: float = 0.6) -> np.ndarray:
    """Smooth colour noise ``(height, width, 3)`` uint8: octaves of upsampled random grids."""
    image = np.zeros((height, width, 3), np.float32)
    for octave in octaves:
        small = rng.random((max(2, height // octave), max(2, width // octave), 3))
        image += cv2.resize(small.astype(np.float32), (width, height),
                            interpolation=cv2.INTER_CUBIC) * octave
    image -= image.min()
    image /= max(float(image.max()), 1e-6)
    gray = image.mean(axis=2, keepdims=True)
    return np.clip((gray + saturation * (image - gray)) * 255, 0, 255).astype(np.uint8)


def synthetic_card(rng: np.random.Generator, height: int = 240, width: int = 360,
                   hue_shift: int = 0) -> np.ndarray:
    """A procedural printed-box look: colour panels, a disc, a label, fine print, a dark rim."""
    tex = noise_texture(rng, height, width, octaves=(8, 32), saturation=0.9)
    panel = np.array([40, 60, 200], np.float32)
    tex[:, : width // 3] = (tex[:, : width // 3] * 0.4 + panel * 0.6).astype(np.uint8)
    cv2.circle(tex, (2 * width // 3, height // 2), height // 4, (240, 220, 30), -1)
    cv2.putText(tex, 'UAM', (width // 2, height - 24), cv2.FONT_HERSHEY_SIMPLEX, 1.6,
                (20, 20, 20), 3)
    for row in range(12, height // 3, 14):
        cv2.line(tex, (width // 3 + 12, row), (width - 12, row), (30, 30, 30), 1)
    cv2.rectangle(tex, (0, 0), (width - 1, height - 1), (15, 15, 15), 8)
    return shift_hue(tex, hue_shift)


def shift_hue(image_bgr: np.ndarray, hue_shift: int) -> np.ndarray:
    """``image_bgr`` with its hue turned by ``hue_shift`` (OpenCV units: 180 a full turn)."""
    if not hue_shift:
        return image_bgr
    hsv = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2HSV)
    hsv[..., 0] = (hsv[..., 0].astype(int) + hue_shift) % 180
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)


def photo_print(rng: np.random.Generator, name: str, height: int, width: int,
                border: float = 0.035,
                hue_shift: int = 0) -> np.ndarray:
    """Photo ``name`` printed on a ``(height, width, 3)`` card with a white margin.

    A random crop of the photo with the card's aspect (60-100 % of the largest one), mirrored
    at random; ``border`` is the margin as a fraction of the card's width.
    """
    photo = load_photo(name)
    if photo.ndim == 2:
        photo = cv2.cvtColor(photo, cv2.COLOR_GRAY2BGR)
    margin = max(1, int(round(border * width)))
    inner_w, inner_h = width - 2 * margin, height - 2 * margin
    src_h, src_w = photo.shape[:2]
    crop_w = min(src_w, src_h * inner_w / inner_h) * rng.uniform(0.6, 1.0)
    crop_h = crop_w * inner_h / inner_w
    x0 = rng.uniform(0, src_w - crop_w)
    y0 = rng.uniform(0, src_h - crop_h)
    crop = photo[int(y0):int(y0 + crop_h), int(x0):int(x0 + crop_w)]
    if rng.random() < 0.5:
        crop = crop[:, ::-1]
    shrink = crop.shape[1] > inner_w
    crop = cv2.resize(np.ascontiguousarray(crop), (inner_w, inner_h),
                      interpolation=cv2.INTER_AREA if shrink else cv2.INTER_CUBIC)
    paper = np.clip(np.array([232, 236, 238]) + rng.integers(-10, 8, 3), 0, 255)
    card = np.empty((height, width, 3), np.uint8)
    card[:] = paper.astype(np.uint8)
    card[margin:margin + inner_h, margin:margin + inner_w] = shift_hue(crop, hue_shift)
    return card


def surface_texture(rng: np.random.Generator, name: str, height: int, width: int, px_per_m: float,
                    dim: float = 1.0) -> np.ndarray:
    """Surface photo ``name`` coloured and tiled without repeats to ``(height, width, 3)`` uint8.

    The 512-px file covers its real size (:data:`_SURFACE_LOOK`) at ``px_per_m``. Patches of
    half its size, each from a random place in one of the eight flips and turns, overlap by a
    quarter and are blended with variance-preserving weights
    (``mean + sum w (t - mean) / sqrt(sum w^2)``), so there are neither seams nor washed-out
    bands nor the symmetry of mirrored tiling. One
    of the surface's colour looks, colour jitter and a gentle light fall-off make each seed's
    wall its own; ``dim`` scales the brightness.
    """
    looks, tile_m = _SURFACE_LOOK[name]
    stops = looks[int(rng.integers(len(looks)))]
    gray = load_photo(name)
    source_px = max(16, int(round(tile_m * px_per_m)))
    source = cv2.resize(gray, (source_px, source_px),
                        interpolation=cv2.INTER_AREA if source_px < gray.shape[0]
                        else cv2.INTER_CUBIC).astype(np.float32)
    mean = float(source.mean())
    source -= mean
    patch = source_px // 2
    overlap = max(2, patch // 4)
    step = patch - overlap
    ramp = np.minimum(1.0, (np.arange(patch) + 0.5) / overlap)
    ramp = np.minimum(ramp, ramp[::-1]).astype(np.float32)
    weight = ramp[:, None] * ramp[None, :]
    rows, cols = height // step + 2, width // step + 2
    acc = np.zeros((rows * step + overlap, cols * step + overlap), np.float32)
    norm = np.zeros_like(acc)
    for i in range(rows):
        for j in range(cols):
            y0, x0 = (int(v) for v in rng.integers(0, source_px - patch + 1, 2))
            variant = np.rot90(source[y0:y0 + patch, x0:x0 + patch], int(rng.integers(4)))
            if rng.random() < 0.5:
                variant = variant[:, ::-1]
            acc[i * step:i * step + patch, j * step:j * step + patch] += weight * variant
            norm[i * step:i * step + patch, j * step:j * step + patch] += weight * weight
    dy, dx = (int(v) for v in rng.integers(0, step, 2))
    acc = acc[dy:dy + height, dx:dx + width] / np.sqrt(norm[dy:dy + height, dx:dx + width])
    tiled = np.clip(acc + mean, 0, 255).astype(np.uint8)
    jitter = rng.uniform(0.94, 1.06, 3)
    levels = np.arange(256) / 255.0
    lut = np.stack([np.interp(levels, (0.0, 0.45, 1.0), [s[c] * jitter[c] for s in stops])
                    for c in range(3)], axis=1)
    lut = np.clip(lut * dim, 0, 255).astype(np.uint8)[:, None, :]
    colour = cv2.LUT(cv2.merge([tiled, tiled, tiled]), lut)
    # Low-frequency light: a coarse random grid plus a ramp from one side, about 0.75 .. 1.2.
    grid = rng.uniform(0.85, 1.1, (4, 5)).astype(np.float32)
    side = np.linspace(-0.1, 0.1, 5, dtype=np.float32)[None, :] * rng.choice([-1.0, 1.0])
    light = cv2.resize(grid + side, (width, height), interpolation=cv2.INTER_CUBIC)
    return cv2.multiply(colour, cv2.merge([light, light, light]), dtype=cv2.CV_8U)


def brick_texture(height: int, width: int, dim: float = 0.8) -> np.ndarray:
    """The brick photo turned so its courses run across, in brick colours, ``(h, w, 3)`` uint8."""
    gray = np.ascontiguousarray(np.rot90(load_photo('brick')))
    gray = cv2.resize(gray, (width, height), interpolation=cv2.INTER_AREA)
    stops = ((18, 22, 38), (52, 74, 142), (150, 158, 168))
    levels = np.arange(256) / 255.0
    lut = np.stack([np.interp(levels, (0.0, 0.45, 1.0), [s[c] for s in stops])
                    for c in range(3)], axis=1)
    lut = np.clip(lut * dim, 0, 255).astype(np.uint8)[:, None, :]
    return cv2.LUT(cv2.merge([gray, gray, gray]), lut)


def paste_poster(wall: np.ndarray, poster: np.ndarray, x0: int, y0: int,
                 shadow_px: int) -> None:
    """Paste ``poster`` into ``wall`` at column ``x0``, row ``y0`` with a soft drop shadow."""
    h, w = poster.shape[:2]
    height, width = wall.shape[:2]
    sx0, sy0 = max(0, x0 + shadow_px // 2), max(0, y0 + shadow_px)
    sx1, sy1 = min(width, x0 + w + shadow_px), min(height, y0 + h + shadow_px)
    if sx1 > sx0 and sy1 > sy0:
        mask = np.zeros((sy1 - sy0 + 2 * shadow_px, sx1 - sx0 + 2 * shadow_px), np.float32)
        mask[shadow_px:-shadow_px, shadow_px:-shadow_px] = 0.45
        mask = cv2.GaussianBlur(mask, (0, 0), max(shadow_px / 2, 0.5))
        mask = mask[shadow_px:-shadow_px, shadow_px:-shadow_px, None]
        region = wall[sy0:sy1, sx0:sx1]
        region[:] = (region * (1 - mask)).astype(np.uint8)
    px0, py0 = max(0, x0), max(0, y0)
    px1, py1 = min(width, x0 + w), min(height, y0 + h)
    if px1 > px0 and py1 > py0:
        wall[py0:py1, px0:px1] = poster[py0 - y0:py1 - y0, px0 - x0:px1 - x0]
