"""``siamsa track``: track one image folder or video file from an init box."""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Iterator, Optional, Tuple

import numpy as np

from siamsa_core.cli.common import (add_model_arguments, add_tracker_arguments,
                                    add_tracker_kind_arguments, parse_box, tracker_factory)
from siamsa_core.errors import ConfigError


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``track`` subcommand."""
    track = commands.add_parser('track', help='track one image folder or video file')
    track.add_argument('--input', required=True, help='image folder or video file')
    track.add_argument('--init', required=True, type=parse_box,
                       help='init box x,y,w,h in px of the first frame')
    track.add_argument('--out', help='box file to write (default: stdout)')
    track.add_argument('--video-out', help='annotated video to write (.mp4)')
    track.add_argument('--fps', type=float, default=10.0, help='fps of --video-out')
    add_model_arguments(track)
    add_tracker_arguments(track)
    add_tracker_kind_arguments(track)
    track.set_defaults(func=run)


def open_frames(source: str) -> Tuple[Iterator[np.ndarray], Optional[float]]:
    """Yield BGR frames of an image folder or a video file."""
    import cv2

    from siamsa_core.datasets import list_frames, read_image_bgr

    if os.path.isdir(source):
        for path in list_frames(source):
            yield read_image_bgr(path)
        return
    if not os.path.isfile(source):
        raise ConfigError(f'input not found: {source}')
    capture = cv2.VideoCapture(source)
    if not capture.isOpened():
        raise ConfigError(f'cannot open video file {source}')
    try:
        while True:
            ok, frame = capture.read()
            if not ok:
                break
            yield frame
    finally:
        capture.release()


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    import cv2

    from siamsa_core.runs.ope import format_box_line

    make_tracker, _ = tracker_factory(args)
    tracker = make_tracker()
    writer = None
    lines, step_s = [], []
    colors = {'tracking': (0, 255, 0), 'low_confidence': (0, 200, 255), 'lost': (0, 0, 255)}
    for index, frame in enumerate(open_frames(args.input)):
        if index == 0:
            tracker.init(frame, args.init)
            box, label = list(args.init), 'init'
        else:
            start = time.perf_counter()
            result = tracker.update(frame)
            step_s.append(time.perf_counter() - start)
            box, label = list(result.box_xywh), result.status.value
            label = f'{label} {result.score:.2f}'
        lines.append(format_box_line(box))
        if args.video_out:
            if writer is None:
                height, width = frame.shape[:2]
                writer = cv2.VideoWriter(args.video_out, cv2.VideoWriter_fourcc(*'mp4v'),
                                         args.fps, (width, height))
                if not writer.isOpened():
                    raise ConfigError(f'cannot write video {args.video_out}')
            x, y, w, h = (int(round(v)) for v in box)
            color = colors.get(label.split()[0], (255, 255, 0))
            cv2.rectangle(frame, (x, y), (x + w, y + h), color, 2)
            cv2.putText(frame, f'#{index} {label}', (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6,
                        color, 2)
            writer.write(frame)
    if writer is not None:
        writer.release()
    if not lines:
        raise ConfigError(f'no frames in {args.input}')
    text = '\n'.join(lines) + '\n'
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, 'w', encoding='utf-8') as handle:
            handle.write(text)
    else:
        sys.stdout.write(text)
    if step_s:
        mean_ms = 1e3 * sum(step_s) / len(step_s)
        print(f'{len(lines)} frames, tracker step {mean_ms:.1f} ms mean '
              f'({1e3 / mean_ms:.1f} fps)', file=sys.stderr)
    return 0
