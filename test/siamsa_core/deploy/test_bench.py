"""The benchmark: the release-style baseline computes the same boxes; the report has its keys."""

import time

import numpy as np

from siamsa_core import ModelConfig, SiamSATracker
from siamsa_core.tracking.backend import TorchBackend
from siamsa_core.deploy.bench import ReleaseStyleBackend, run_bench, time_tracker
from siamsa_core.datasets import UAMTDataset
from siamsa_core.network.random_model import build_random_model
from test.conftest import VAL_DATASET


def _frames(count=6):
    video = UAMTDataset(VAL_DATASET, ['VOT_ball1']).video('VOT_ball1')
    return list(video.frames())[:count], video.gt_xywh[0]


def test_baseline_and_fast_path_give_identical_results():
    model = build_random_model(ModelConfig.preset('tii22', 0.25), seed=2)
    frames, box = _frames()
    fast, slow = SiamSATracker(TorchBackend(model)), SiamSATracker(ReleaseStyleBackend(model))
    fast.init(frames[0], box)
    slow.init(frames[0], box)
    for frame in frames[1:]:
        a, b = fast.update(frame), slow.update(frame)
        np.testing.assert_array_equal(a.box_xywh, b.box_xywh)
        assert a.score == b.score


def test_bench_report_keys():
    model = build_random_model(ModelConfig.preset('iros22', 0.25))
    frames, box = _frames(4)
    report = run_bench(model, frames, box, steps=3, warmup=1, warmup_s=0.0)
    for key in ('ms_p50', 'ms_p90', 'ms_p99', 'fps', 'fps_p50', 'baseline_ms_p50', 'peak_rss_mb',
                'speedup_p50'):
        assert report[key] > 0, key
    assert report['ms_p50'] <= report['ms_p99']
    # Figures depend on the CPU: the report names it and its native bf16 paths.
    assert isinstance(report['cpu_model'], str) and report['cpu_model']
    assert report['machine'] and 'cpu' not in report
    assert set(report['cpu_bf16_native']) == {'openvino', 'torch'}
    assert all(isinstance(v, bool) for v in report['cpu_bf16_native'].values())


def test_bf16_backend_runs_close_to_fp32():
    model = build_random_model(ModelConfig.preset('iros22', 0.25))
    frames, box = _frames(3)
    results = {}
    for precision in ('fp32', 'bf16'):
        tracker = SiamSATracker(TorchBackend(model, precision))
        tracker.init(frames[0], box)
        results[precision] = [tracker.update(f).box_xywh for f in frames[1:]]
    assert np.isfinite(results['bf16']).all()
    assert np.abs(np.subtract(results['fp32'], results['bf16'])).max() < 20.0


def test_the_warm_up_runs_its_steps_and_seconds_untimed():
    class Sleeper:
        """10 ms per update, counted."""

        updates = 0

        def init(self, frame, box):
            self.updates = 0

        def update(self, frame):
            self.updates += 1
            time.sleep(0.01)

    tracker = Sleeper()
    times = time_tracker(tracker, [None] * 3, (0, 0, 1, 1), steps=4, warmup=2, warmup_s=0.1)
    assert len(times) == 4 and (times >= 9.0).all()
    assert tracker.updates - 4 >= 8  # about 0.1 s of 10 ms steps, more than the 2 asked
    time_tracker(tracker, [None] * 3, (0, 0, 1, 1), steps=4, warmup=2, warmup_s=0.0)
    assert tracker.updates == 6
