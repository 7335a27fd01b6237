"""``siamsa bench``: tracker-step latency on real frames, with the release-style baseline."""

from __future__ import annotations

import argparse
import json

import numpy as np

from siamsa_core.cli.common import (add_model_arguments, add_tracker_arguments, load_cli_backend,
                                    parse_overrides, tracker_config)
from siamsa_core.config import XCORR_RUNTIMES
from siamsa_core.errors import ConfigError


def register(commands: argparse._SubParsersAction) -> None:
    """Add the ``bench`` subcommand."""
    bench = commands.add_parser('bench', help='latency of the tracker step (p50/p90/p99, FPS)')
    bench.add_argument('--dataset', default=None,
                       help='UAMT-layout dataset with the frames (default: the simulated demo '
                       'clip, rendered to a temporary folder)')
    bench.add_argument('--video', help='video of --dataset (default: its first)')
    bench.add_argument('--steps', type=int, default=50, help='timed tracker steps (default 50)')
    bench.add_argument('--warmup-s', type=float, default=1.0,
                       help='untimed warm-up before each timed run, seconds (at least 3 steps; '
                       'default 1)')
    bench.add_argument('--no-baseline', action='store_true', help='skip the release baseline')
    bench.add_argument('--json', help='write the figures as JSON here')
    xcorr = bench.add_argument_group('training-free correlation tracker')
    xcorr.add_argument('--xcorr', action='store_true',
                       help='time the correlation tracker on frozen ImageNet features '
                       '(siamsa_core.tracking.correlation) instead of a SiamSA model')
    xcorr.add_argument('--xcorr-set', action='append', default=[], metavar='KEY=JSON',
                       help='change one CorrelationConfig setting (repeatable)')
    xcorr.add_argument('--xcorr-floor', action='store_true',
                       help='start from the floor\'s settings (CorrelationConfig.floor(); '
                       '--xcorr-set changes go on top)')
    xcorr.add_argument('--xcorr-against', action='append', default=[], metavar='KEY=JSON',
                       help='also time the same settings with this change (repeatable), in '
                       'alternating rounds on the same frames; prints the ratio')
    xcorr.add_argument('--xcorr-runtime', default='auto',
                       choices=XCORR_RUNTIMES,
                       help='runtime of the frozen features (default auto: OpenVINO where '
                       'installed, else ONNX Runtime)')
    xcorr.add_argument('--xcorr-stage', type=int, default=4, choices=(3, 4),
                       help='feature cut: after EfficientNet-Lite0 stage 4 (default) or 3')
    xcorr.add_argument('--xcorr-against-stage', type=int, choices=(3, 4),
                       help='the cut of the --xcorr-against setting (default: --xcorr-stage); '
                       'alone, it times the same settings on that cut')
    xcorr.add_argument('--rounds', type=int, default=3,
                       help='alternating rounds with --xcorr (default 3)')
    add_model_arguments(bench)
    add_tracker_arguments(bench)
    bench.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    from siamsa_core.deploy.bench import run_bench
    from siamsa_core.runs.ope import release_init_box

    if args.steps < 1:
        raise ConfigError('--steps must be >= 1')
    if not args.warmup_s >= 0:
        raise ConfigError('--warmup-s must be >= 0')
    if not args.checkpoint and not args.random_weights:
        # The default model; without one, random weights (speed does not depend on the values).
        from siamsa_core.network.checkpoint import default_checkpoint

        try:
            args.checkpoint = default_checkpoint()
        except ConfigError:
            args.random_weights = True
    if args.xcorr:
        return _run_xcorr(args)
    model, backend = load_cli_backend(args)
    runtime = {'onnx': 'onnxruntime'}.get(args.backend, args.backend)
    label = f'{runtime}-{args.precision}'
    video, frames = _frames(args)
    report = run_bench(model, frames, release_init_box(video.gt_xywh[0]), args.steps, backend,
                       baseline=not args.no_baseline, label=label, warmup_s=args.warmup_s,
                       config=tracker_config(model, args.tracker_set))
    report['video'] = video.name
    report['tracker_overrides'] = parse_overrides(args.tracker_set)
    print(f'{label} {report["variant"]} {report["backbone"]} widths '
          f'{report["backbone_channels"]} on '
          f'{video.name} {report["frame_size"][0]}x{report["frame_size"][1]}, '
          f'{report["steps"]} steps after {args.warmup_s:g} s of warm-up, '
          f'{report["torch_threads"]} threads')
    native = [k for k, v in report['cpu_bf16_native'].items() if v]
    print(f'  CPU {report["cpu_model"]}; native bf16: '
          f'{", ".join(native) if native else "none (bf16 runs at f32 or emulated)"}')
    print(f'  tracker step  p50 {report["ms_p50"]:7.2f} ms  p90 {report["ms_p90"]:7.2f}  '
          f'p99 {report["ms_p99"]:7.2f}  {report["fps"]:6.1f} FPS (mean), '
          f'{report["fps_p50"]:6.1f} FPS (p50)')
    if 'baseline_ms_p50' in report:
        print(f'  release-style p50 {report["baseline_ms_p50"]:7.1f} ms  p90 '
              f'{report["baseline_ms_p90"]:7.1f}  p99 {report["baseline_ms_p99"]:7.1f}  '
              f'{report["baseline_fps"]:6.1f} FPS  -> speed-up {report["speedup_p50"]:.2f}x')
    print(f'  peak RSS {report["peak_rss_mb"]:.0f} MB')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as handle:
            json.dump(report, handle, indent=2)
    return 0


def _frames(args: argparse.Namespace):
    """``(video, frames)``: up to 101 frames of ``--dataset`` / ``--video`` (default: the
    simulated demo clip, rendered to a temporary folder)."""
    from siamsa_core.datasets import UAMTDataset, read_image_bgr

    if args.dataset is None:
        import tempfile

        from siamsa_core.sim.demo import render_demo_sequence

        args.dataset = render_demo_sequence(tempfile.mkdtemp(prefix='siamsa_demo_'))
    dataset = UAMTDataset(args.dataset, [args.video] if args.video else None)
    video = dataset.video(dataset.video_names[0])
    frames = [read_image_bgr(p) for p in video.frame_paths[:min(len(video), 101)]]
    if len(frames) < 2:
        raise ConfigError(f'{video.name} needs at least 2 frames')
    return video, frames


def _run_xcorr(args: argparse.Namespace) -> int:
    """``siamsa bench --xcorr``: the correlation tracker's step, and with ``--xcorr-against``
    a second setting's, timed in alternating rounds on the same frames."""
    from siamsa_core.cli.common import dataclass_overrides, xcorr_floor_items
    from siamsa_core.deploy.bench import cpu_model, summarize, time_tracker
    from siamsa_core.network.frozen import imagenet_features
    from siamsa_core.runs.ope import release_init_box
    from siamsa_core.tracking.correlation import CorrelationConfig, CorrelationTracker

    if args.rounds < 1:
        raise ConfigError('--rounds must be >= 1')
    items = xcorr_floor_items(args.xcorr_set) if args.xcorr_floor else args.xcorr_set
    base = dataclass_overrides(CorrelationConfig, items, 'xcorr setting')
    configs = {'settings': (CorrelationConfig(**base), args.xcorr_stage)}
    if args.xcorr_against or args.xcorr_against_stage is not None:
        changed = dataclass_overrides(CorrelationConfig, args.xcorr_against, 'xcorr setting')
        stage = args.xcorr_stage if args.xcorr_against_stage is None else args.xcorr_against_stage
        configs['against'] = (CorrelationConfig(**dict(base, **changed)), stage)
    video, frames = _frames(args)
    features = {stage: imagenet_features(args.threads, args.xcorr_runtime, stage)
                for _, stage in configs.values()}
    init_box = release_init_box(video.gt_xywh[0])
    times = {name: [] for name in configs}
    for _ in range(args.rounds):
        for name, (config, stage) in configs.items():
            times[name].append(time_tracker(CorrelationTracker(features[stage], config),
                                            frames, init_box, args.steps,
                                            warmup_s=args.warmup_s))
    threads = 'the runtime\'s default' if args.threads is None else args.threads
    runtime = next(iter(features.values())).runtime
    print(f'correlation tracker on {video.name} {frames[0].shape[1]}x{frames[0].shape[0]}, '
          f'{runtime}, threads {threads}, {args.rounds} rounds of {args.steps} steps')
    print(f'  CPU {cpu_model()}')
    report = {'video': video.name, 'runtime': runtime, 'threads': args.threads,
              'cpu_model': cpu_model(), 'rounds': args.rounds, 'steps': args.steps}
    for name, (config, stage) in configs.items():
        figures = summarize(np.concatenate(times[name]))
        rounds_p50 = [float(np.percentile(t, 50)) for t in times[name]]
        changes = {k: v for k, v in config.__dict__.items()
                   if v != getattr(CorrelationConfig, k)}
        if stage != 4:
            changes['features_stage'] = stage
        report[name] = dict(figures, rounds_ms_p50=rounds_p50, changes=changes)
        print(f'  {name:8s} p50 {figures["ms_p50"]:7.2f} ms  p90 {figures["ms_p90"]:7.2f}  '
              f'{figures["fps_p50"]:6.1f} FPS (p50); rounds p50 '
              + ' / '.join(f'{v:.1f}' for v in rounds_p50) + f'  {changes}')
    if 'against' in report:
        ratio = report['against']['ms_p50'] / report['settings']['ms_p50']
        report['ratio_p50'] = ratio
        print(f'  against / settings p50: {ratio:.3f}')
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as handle:
            json.dump(report, handle, indent=2)
    return 0
