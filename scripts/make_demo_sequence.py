#!/usr/bin/env python3
"""Render the bundled demo approach sequence (bags/demo_sequence, UAMT layout).

A pinhole camera (fx = fy = 400 px, 400x300 px) approaches a 0.30 m x 0.20 m textured planar
object from 3.0 m to 0.6 m at 10 fps with hovering wobble; the background is a textured wall
1 m behind the object. Deterministic for a seed. The synthetic textures are procedural, so the
sequence can ship with the repository (benchmark data never does). The full simulator with
exact 3-D truth and disturbances is a later issue; this is only the short demo clip.
"""

import argparse
import os

import cv2
import numpy as np

WIDTH, HEIGHT, FOCAL_PX = 400, 300, 400.0
OBJECT_SIZE_M = (0.30, 0.20)


def texture(rng, height, width, octaves=(4, 16, 64), saturation=0.6):
    """Smooth multi-scale colour noise, uint8 BGR."""
    image = np.zeros((height, width, 3), np.float32)
    for octave in octaves:
        small = rng.random((max(2, height // octave), max(2, width // octave), 3))
        image += cv2.resize(small.astype(np.float32), (width, height),
                            interpolation=cv2.INTER_CUBIC) * octave
    image -= image.min()
    image /= image.max()
    gray = image.mean(axis=2, keepdims=True)
    image = gray + saturation * (image - gray)
    return np.clip(image * 255, 0, 255).astype(np.uint8)


def object_texture(rng, height=200, width=300):
    """A printed-box look: coloured panels, a logo disc and fine noise."""
    tex = texture(rng, height, width, octaves=(8, 32), saturation=0.9)
    tex[:, : width // 3] = (tex[:, : width // 3] * 0.4 + np.array([40, 60, 200]) * 0.6)
    cv2.circle(tex, (2 * width // 3, height // 2), height // 4, (240, 220, 30), -1)
    cv2.putText(tex, 'UAM', (width // 2, height - 20), cv2.FONT_HERSHEY_SIMPLEX, 1.4,
                (20, 20, 20), 3)
    cv2.rectangle(tex, (0, 0), (width - 1, height - 1), (10, 10, 10), 6)
    return tex


def render(seed, frames):
    rng = np.random.default_rng(seed)
    wall = texture(rng, 3 * HEIGHT, 3 * WIDTH)
    obj = object_texture(rng)
    distances = np.linspace(3.0, 0.6, frames)
    images, boxes = [], []
    for index, z in enumerate(distances):
        # Wobble of the hovering UAM: the object drifts a few cm in the camera frame.
        x_m = 0.05 * np.sin(index / 5.0) + 0.01 * rng.standard_normal()
        y_m = 0.03 * np.cos(index / 7.0) + 0.01 * rng.standard_normal()
        # Background wall 1 m behind the object, seen through the same pinhole.
        wall_scale = FOCAL_PX / (z + 1.0) / 150.0
        matrix = np.array([[wall_scale, 0, WIDTH / 2 - wall_scale * wall.shape[1] / 2],
                           [0, wall_scale, HEIGHT / 2 - wall_scale * wall.shape[0] / 2]])
        frame = cv2.warpAffine(wall, matrix, (WIDTH, HEIGHT), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REFLECT)
        w_px = FOCAL_PX * OBJECT_SIZE_M[0] / z
        h_px = FOCAL_PX * OBJECT_SIZE_M[1] / z
        cx = WIDTH / 2 + FOCAL_PX * x_m / z
        cy = HEIGHT / 2 + FOCAL_PX * y_m / z
        sx, sy = w_px / obj.shape[1], h_px / obj.shape[0]
        matrix = np.array([[sx, 0, cx - w_px / 2], [0, sy, cy - h_px / 2]])
        warped = cv2.warpAffine(obj, matrix, (WIDTH, HEIGHT), flags=cv2.INTER_AREA)
        mask = cv2.warpAffine(np.full(obj.shape[:2], 255, np.uint8), matrix, (WIDTH, HEIGHT),
                              flags=cv2.INTER_LINEAR)[..., None] / 255.0
        frame = (frame * (1 - mask) + warped * mask).astype(np.float32)
        frame *= 0.9 + 0.1 * np.sin(index / 9.0)  # slow illumination change
        frame += rng.normal(0, 3.0, frame.shape)  # sensor noise
        frame = cv2.GaussianBlur(np.clip(frame, 0, 255).astype(np.uint8), (3, 3), 0.6)
        images.append(frame)
        x0, y0 = max(cx - w_px / 2, 0), max(cy - h_px / 2, 0)
        x1, y1 = min(cx + w_px / 2, WIDTH), min(cy + h_px / 2, HEIGHT)
        boxes.append((x0, y0, x1 - x0, y1 - y0))
    return images, boxes


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--out', default='bags/demo_sequence')
    parser.add_argument('--name', default='demo_approach')
    parser.add_argument('--seed', type=int, default=2022)
    parser.add_argument('--frames', type=int, default=40)
    args = parser.parse_args()
    images, boxes = render(args.seed, args.frames)
    folder = os.path.join(args.out, 'data_seq', args.name)
    os.makedirs(folder, exist_ok=True)
    os.makedirs(os.path.join(args.out, 'anno'), exist_ok=True)
    for index, image in enumerate(images, 1):
        cv2.imwrite(os.path.join(folder, f'{index:06d}.jpg'), image,
                    [cv2.IMWRITE_JPEG_QUALITY, 85])
    with open(os.path.join(args.out, 'anno', args.name + '.txt'), 'w') as handle:
        for box in boxes:
            handle.write(','.join(f'{v:.2f}' for v in box) + '\n')
    print(f'wrote {len(images)} frames to {folder}')


if __name__ == '__main__':
    main()
