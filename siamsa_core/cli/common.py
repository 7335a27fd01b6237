"""Arguments and helpers shared by the ``siamsa`` subcommands."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Sequence, Tuple

from siamsa_core.config import (BACKEND_PRECISIONS, RANDOM_MODEL_WIDTH, RUNTIME_PRECISIONS,
                                TRACKER_KINDS, VARIANTS, XCORR_RUNTIMES)

if TYPE_CHECKING:  # torch-free at import: the CLI registers its commands fast
    from siamsa_core.config import TrackerConfig
    from siamsa_core.deploy.builder import ModelChoice
    from siamsa_core.network.model import SiamSA
    from siamsa_core.tracking.backend import InferenceBackend


def parse_box(text: str) -> List[float]:
    """Parse ``x,y,w,h`` into four floats (an argparse type)."""
    try:
        values = [float(v) for v in text.replace(' ', '').split(',')]
    except ValueError:
        raise argparse.ArgumentTypeError(f'box must be x,y,w,h numbers, got {text!r}') from None
    if len(values) != 4:
        raise argparse.ArgumentTypeError(f'box must be 4 numbers x,y,w,h, got {text!r}')
    return values


def video_list(text: Optional[str]) -> Optional[List[str]]:
    """``--videos a,b`` as a list of names, or None (every video) when the option is unset."""
    return [v for v in text.split(',') if v] if text else None


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options that choose the model (checkpoint, variant, device, threads)."""
    group = parser.add_argument_group('model')
    group.add_argument('--checkpoint', help='checkpoint: the authors\' release layout (needs '
                       '--variant) or this project\'s format; default: the bundled weights')
    group.add_argument('--variant', choices=VARIANTS,
                       help='SiamSA variant (required for release-layout checkpoints)')
    group.add_argument('--device', default='cpu', help='cpu (default), cuda, cuda:N or auto')
    group.add_argument('--threads', type=int, default=None,
                       help='torch CPU threads (default: all cores)')
    group.add_argument('--random-weights', action='store_true',
                       help='use a seeded UNTRAINED model (pipeline check only: its boxes '
                       'mean nothing)')
    group.add_argument('--width', type=float, default=RANDOM_MODEL_WIDTH,
                       help='width multiplier of the --random-weights model (default '
                       f'{RANDOM_MODEL_WIDTH}; 1.0: the paper-size network)')
    group.add_argument('--seed', type=int, default=0, help='seed of the --random-weights model')
    group.add_argument('--backend', choices=tuple(BACKEND_PRECISIONS), default='torch',
                       help='inference backend (default torch; onnx = ONNX Runtime; openvino '
                       '= OpenVINO on the CPU, needs the openvino package)')
    group.add_argument('--precision', choices=RUNTIME_PRECISIONS, default='fp32',
                       help='fp32 (default, the release\'s numbers); bf16 (torch / openvino '
                       'backends, AMX/AVX-512); int8 (onnx / openvino backends, graphs from '
                       '`siamsa export --int8`)')
    group.add_argument('--onnx-dir', help='graphs from `siamsa export` for --backend onnx / '
                       'openvino '
                       '(default: export the selected model to a temporary folder)')
    group.add_argument('--cache-dir', help='OpenVINO compiled-model cache folder (a second '
                       'start skips compilation; default: none)')


def model_choice(args: argparse.Namespace) -> ModelChoice:
    """The :class:`~siamsa_core.deploy.builder.ModelChoice` of the model options."""
    from siamsa_core.deploy.builder import ModelChoice

    return ModelChoice(checkpoint=args.checkpoint, variant=args.variant, device=args.device,
                       threads=args.threads, random_weights=args.random_weights,
                       random_width=args.width, random_seed=args.seed,
                       backend=getattr(args, 'backend', 'torch'),
                       precision=getattr(args, 'precision', 'fp32'),
                       onnx_dir=getattr(args, 'onnx_dir', None),
                       cache_dir=getattr(args, 'cache_dir', None))


MISSING_MODEL_HINT = ('pass --checkpoint PATH (e.g. the authors\' model.pth with --variant '
                      'iros22|tii22), or --random-weights for an untrained pipeline check')


def _report(loaded, args: argparse.Namespace) -> None:
    if loaded.untrained:
        print(f'WARNING: untrained {loaded.model.config.variant} model (width {args.width}, '
              f'seed {args.seed}): boxes are meaningless; this only checks the pipeline.',
              file=sys.stderr)
    elif loaded.model is not None:
        print(f'model: {loaded.model.config.variant} from {loaded.checkpoint}', file=sys.stderr)


def load_cli_model(args: argparse.Namespace) -> SiamSA:
    """Return the model that the model arguments select, explaining what was chosen."""
    from siamsa_core.deploy.builder import load_choice_model

    loaded = load_choice_model(model_choice(args), MISSING_MODEL_HINT)
    _report(loaded, args)
    return loaded.model


def load_cli_backend(args: argparse.Namespace
                     ) -> Tuple[Optional[SiamSA], InferenceBackend]:
    """Return ``(model, backend)`` for the model and backend options.

    ``model`` is None when ``--backend onnx --onnx-dir`` runs exported graphs alone.
    """
    from siamsa_core.deploy.builder import load_inference

    graphs_alone = bool(args.backend == 'onnx' and args.onnx_dir
                        and not (args.checkpoint or args.random_weights))
    loaded = load_inference(model_choice(args), MISSING_MODEL_HINT, graphs_alone)
    _report(loaded, args)
    if loaded.note:  # what auto chose, the bundled graphs, bf16 on a CPU without it
        print(f'backend: {loaded.note}', file=sys.stderr)
    return loaded.model, loaded.backend


def parse_overrides(items: Optional[Sequence[str]]) -> dict:
    """``['a.b=1', 'c="x"']`` -> ``{'a': {'b': 1}, 'c': 'x'}`` (values are JSON, else text)."""
    from siamsa_core.errors import ConfigError

    out: dict = {}
    for item in items or ():
        key, sep, text = item.partition('=')
        if not sep or not key:
            raise ConfigError(f'--set expects KEY=VALUE, got {item!r}')
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        node = out
        parts = key.split('.')
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return out


def add_tracker_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--set KEY=JSON``: overrides of the tracker's settings (``TrackerConfig``)."""
    parser.add_argument('--set', dest='tracker_set', action='append', default=[],
                        metavar='KEY=JSON',
                        help='change one tracker setting of siamsa_core.TrackerConfig '
                        '(repeatable; values are JSON, else text), e.g. --set '
                        'size_source=flow --set size_rate_gain=0.5; default: the release '
                        'settings of the model\'s variant')


def dataclass_overrides(cls: type, items: Optional[Sequence[str]], what: str
                        ) -> Dict[str, Any]:
    """``KEY=JSON`` items as keyword arguments of the config dataclass ``cls``, each checked
    to be one of its fields (``what`` names them in the error) with its default's type (an int
    is taken for a float).

    Raises:
        ConfigError: an unknown field or a value of the wrong type.
    """
    from siamsa_core.errors import ConfigError

    defaults = {f.name: f.default for f in dataclasses.fields(cls)}
    overrides: Dict[str, Any] = {}
    for key, value in parse_overrides(items).items():
        if key not in defaults or isinstance(value, dict):
            raise ConfigError(f'{key}: not a {what} (one of '
                              f'{", ".join(sorted(defaults))})')
        default = defaults[key]
        if isinstance(default, tuple) and isinstance(value, list):
            value = tuple(value)
        number = (isinstance(default, float) and isinstance(value, (int, float))
                  and not isinstance(value, bool))
        if not (number or type(value) is type(default)):
            raise ConfigError(f'{key}: expected {type(default).__name__} like '
                              f'{json.dumps(default)}, got {json.dumps(value)}')
        overrides[key] = float(value) if number else value
    return overrides


def tracker_config(model: Any, items: Optional[Sequence[str]] = None) -> 'TrackerConfig':
    """The tracker settings for ``model`` (a :class:`siamsa_core.SiamSA` or an inference
    backend): its variant's release settings, then those its checkpoint or graphs record
    (``tracker_defaults``, named on standard error), then the ``--set`` overrides ``items``.

    Raises:
        ConfigError: an unknown setting, a value of the wrong type, or one out of its range.
    """
    from siamsa_core.config import TrackerConfig, tracker_defaults_as_json
    from siamsa_core.tracking.backend import as_backend, model_tracker_config, tracker_defaults_of

    backend = as_backend(model)
    overrides = dataclass_overrides(TrackerConfig, items, 'tracker setting')
    recorded = tracker_defaults_as_json({k: v for k, v in tracker_defaults_of(backend).items()
                                         if k not in overrides})
    if recorded:
        print('tracker settings recorded with the model (--set KEY=VALUE replaces them): '
              + ', '.join(f'{k}={json.dumps(v)}' for k, v in sorted(recorded.items())),
              file=sys.stderr)
    return model_tracker_config(backend, **overrides)


def add_tracker_kind_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--tracker-kind siamsa|xcorr`` and ``--xcorr-runtime`` (``run-ope``, ``track``)."""
    group = parser.add_argument_group('training-free tracker')
    group.add_argument('--tracker-kind', default='siamsa', choices=TRACKER_KINDS,
                       help='siamsa (a SiamSA model, default) or xcorr: the training-free '
                       'correlation tracker on frozen ImageNet features '
                       '(CorrelationConfig.floor(); needs torch and onnx; model options and '
                       '--set do not apply, --threads does)')
    group.add_argument('--xcorr-runtime', default='auto',
                       choices=XCORR_RUNTIMES,
                       help='with --tracker-kind xcorr: the features\' runtime (default auto: '
                       'OpenVINO where installed, else ONNX Runtime)')


def tracker_factory(args: argparse.Namespace) -> Tuple[Any, str]:
    """``(make_tracker, description)`` for ``--tracker-kind``: a SiamSA tracker on the model
    options and ``--set``, or the training-free correlation tracker (one shared feature
    network, a new tracker per call).

    Raises:
        ConfigError: a model option or ``--set`` given with ``--tracker-kind xcorr``.
    """
    if getattr(args, 'tracker_kind', 'siamsa') == 'xcorr':
        from siamsa_core.errors import ConfigError

        given = [name for name, value in (('--checkpoint', args.checkpoint),
                                          ('--random-weights', args.random_weights),
                                          ('--onnx-dir', args.onnx_dir),
                                          ('--set', args.tracker_set)) if value]
        if given:
            raise ConfigError(f'--tracker-kind xcorr runs no SiamSA model: {", ".join(given)} '
                              'do not apply to it')
        from siamsa_core.network.frozen import imagenet_features
        from siamsa_core.tracking.correlation import CorrelationConfig, CorrelationTracker

        features = imagenet_features(args.threads, args.xcorr_runtime)
        config = CorrelationConfig.floor()
        return (lambda: CorrelationTracker(features, config),
                f'the training-free correlation tracker ({features.runtime})')
    import siamsa_core

    _, backend = load_cli_backend(args)
    config = tracker_config(backend, args.tracker_set)
    return lambda: siamsa_core.SiamSATracker(backend, config), f'SiamSA {backend.variant}'


def xcorr_floor_items(items: Optional[Sequence[str]] = None) -> List[str]:
    """``--xcorr-floor``: the floor's settings (:data:`FLOOR_SETTINGS
    <siamsa_core.tracking.correlation.FLOOR_SETTINGS>`) as ``KEY=JSON`` items, each one that
    ``items`` also sets left to ``items`` (appended after them). Written as
    ``--xcorr-set`` would write them, so ``siamsa cv`` labels the floor as before
    (``xcorr+fe152793d7``)."""
    from siamsa_core.tracking.correlation import FLOOR_SETTINGS

    items = list(items or [])
    given = {item.partition('=')[0].strip() for item in items}
    return [f'{key}={json.dumps(value)}' for key, value in FLOOR_SETTINGS.items()
            if key not in given] + items
