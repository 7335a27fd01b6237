#!/usr/bin/env python3
"""The wide search's cost: a tracked step against a lost step (re-acquisition on).

Times 30 steps each on one closed-loop frame (800x600, the card at 2 m): a normal step, a lost
step whose searches find nothing (two network steps: around the loss and one grid window) and
a lost step with a candidate (four: the scale test's two more), with the node's settings of
the closed loop and its default backend, one thread. Prints p50 / p90 in ms and the number of
grid windows for the init box.

    python scripts/reacquire_cost.py [--backend openvino|onnx|torch]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--backend', default='auto')
    parser.add_argument('--steps', type=int, default=30)
    args = parser.parse_args(argv)

    from siamsa_core.runs.ope import release_init_box
    from siamsa_core.runtime import configure_threads
    from siamsa_core.sim.closed_loop import ClosedLoopCamera, ClosedLoopConfig
    from siamsa_ros.closed_loop import APPROACH_PARAMS
    from siamsa_ros.params import build_tracker, settings_with

    configure_threads(1)
    names = ('size_rate_gain', 'size_source', 'max_jump', 'max_scale_jump', 'reacquire_score')
    tracker, description = build_tracker(settings_with(
        backend=args.backend, threads=1, **{n: APPROACH_PARAMS[n] for n in names}))
    print(description.splitlines()[0])
    camera = ClosedLoopCamera(ClosedLoopConfig(profile='default', seed=0))
    position = np.array([0.0, 0.0, 2.0])
    first, box = camera.render(0, position)
    second, _ = camera.render(1, position)
    state = tracker.start(first, release_init_box(box))

    def timed(start):
        times = []
        for _ in range(args.steps):
            begin = time.perf_counter()
            tracker.step(start, second)
            times.append(1e3 * (time.perf_counter() - begin))
        return [float(v) for v in np.percentile(times, [50, 90])]

    nowhere = dataclasses.replace(state, searching=True, lost_center_xy=np.array([50.0, 50.0]),
                                  lost_size_wh=state.size_wh.copy(),
                                  center_xy=np.array([50.0, 50.0]))
    here = dataclasses.replace(state, searching=True, lost_center_xy=state.center_xy.copy(),
                               lost_size_wh=state.size_wh.copy())
    print(json.dumps({'tracked_step_ms_p50_p90': timed(state),
                      'lost_step_no_candidate_ms_p50_p90': timed(nowhere),
                      'lost_step_with_candidate_ms_p50_p90': timed(here),
                      'grid_windows_800x600': len(tracker.search_windows(state.size_wh,
                                                                         (800, 600)))}))
    return 0


if __name__ == '__main__':
    sys.exit(main())
