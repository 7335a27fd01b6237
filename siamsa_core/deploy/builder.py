"""The one builder of model + inference backend, used by the CLI and the ROS node alike.

:class:`ModelChoice` is what the CLI's model options and the node's parameters select;
:func:`resolve_choice` settles what runs (the ``auto`` backend, the bundled graphs, graphs run
alone); :func:`load_inference` turns it into a loaded model and a backend; :func:`build_backend`
is the backend half alone.

torch is imported only on the paths that need it (the torch backend, loading a checkpoint,
exporting one): the ONNX Runtime / OpenVINO backends over exported graphs, the bundled default
graphs included, run where torch is not installed.
"""

from __future__ import annotations

import dataclasses
import tempfile
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional, Tuple

from siamsa_core.bundled import bundled_graphs, default_overridden
from siamsa_core.config import (AUTO_BACKEND, AUTO_PRECISION, BACKEND_PRECISIONS,
                                RANDOM_MODEL_WIDTH, ModelConfig)
from siamsa_core.deploy.graphs import weights_sha256
from siamsa_core.deploy.runtimes import OnnxBackend, OpenVinoBackend
from siamsa_core.errors import ConfigError
from siamsa_core.runtime import (configure_threads, openvino_available, openvino_cpu_has_bf16,
                                 require_torch, resolve_device, torch_available,
                                 TORCH_EMULATED_BF16, torch_cpu_has_bf16)

if TYPE_CHECKING:  # annotations only: the graphs path loads no torch
    from siamsa_core.network.model import SiamSA
    from siamsa_core.tracking.backend import InferenceBackend


@dataclass(frozen=True)
class ModelChoice:
    """The model and backend to run: a checkpoint (or a seeded untrained model) and a runtime.

    Attributes:
        checkpoint: path of a checkpoint (either layout); None / empty: the default model.
        variant: ``'iros22'`` / ``'tii22'``, needed for release-layout checkpoints.
        device: ``'cpu'``, ``'cuda'``, ``'cuda:N'`` or ``'auto'``.
        threads: torch CPU threads (and ONNX Runtime / OpenVINO threads); None: all cores.
        random_weights: run a seeded UNTRAINED model instead (pipeline checks only).
        random_width: width multiplier of that model.
        random_seed: its seed.
        backend: ``'torch'``, ``'onnx'``, ``'openvino'`` or ``'auto'`` (see
            :func:`resolve_choice`).
        precision: a precision of that backend (:data:`siamsa_core.config.BACKEND_PRECISIONS`)
            or ``'auto'``.
        onnx_dir: graphs from ``siamsa export`` for the onnx / openvino backends; None with
            no checkpoint (the default model): the bundled graphs of the default model.
        cache_dir: OpenVINO's compiled-model cache folder (a restart then skips compilation);
            None: no cache. Other backends ignore it.
    """

    checkpoint: Optional[str] = None
    variant: Optional[str] = None
    device: str = 'cpu'
    threads: Optional[int] = None
    random_weights: bool = False
    random_width: float = RANDOM_MODEL_WIDTH
    random_seed: int = 0
    backend: str = 'torch'
    precision: str = 'fp32'
    onnx_dir: Optional[str] = None
    cache_dir: Optional[str] = None

    def __post_init__(self) -> None:
        if self.checkpoint and self.random_weights:
            raise ConfigError('--checkpoint and --random-weights exclude each other')


@dataclass
class LoadedInference:
    """What :func:`load_inference` built.

    Attributes:
        model: the network (None when exported graphs run alone).
        backend: the inference backend the tracker runs.
        checkpoint: the file the model came from (None: untrained model or graphs alone).
        untrained: the model is the seeded untrained one.
        choice: the resolved choice (:func:`resolve_choice`: no ``'auto'`` backend left).
        graphs: the folder of graphs that run alone (no model loaded), else None.
        note: why the resolution chose what it did (empty when nothing was filled in), for logs.
    """

    model: Optional[SiamSA]
    backend: Optional[InferenceBackend]
    checkpoint: Optional[str]
    untrained: bool
    choice: Optional[ModelChoice] = None
    graphs: Optional[str] = None
    note: str = ''


# Measured with scripts/backend_report.sh accuracy on datasets/val (docs/figures.md).
BUNDLED_BF16_NOTE = ('bf16 on the bundled model: val AUC OpenVINO bf16 0.548, torch bf16 0.551, '
                     'fp32 0.553 (the previous default lost 0.06)')


def resolve_choice(choice: ModelChoice, missing_hint: str = '') -> Tuple[ModelChoice, bool, str]:
    """Settle what ``choice`` runs: ``(resolved choice, graphs alone, note)``.

    Rules, in order:

    - backend ``'auto'``: ``'torch'`` on a GPU device; else ``'openvino'`` where OpenVINO is
      installed, else ``'onnx'`` (ONNX Runtime, a base dependency). Measured on the node end
      to end with the bundled model (docs/ros_node.md, 2-core AMD EPYC): OpenVINO fp32 27.3 ms
      p50, ONNX Runtime fp32 31.8, torch fp32 67.2, all at val AUC 0.553;
    - precision ``'auto'``: ``'fp32'`` on every backend. bf16 is offered, not chosen: a
      model's bf16 accuracy must be measured (the bundled model loses 0.005 val AUC, OpenVINO
      bf16 0.548 against fp32 0.553, for a tracker step of 7.5 instead of 11.3 ms on an AMX
      CPU; the previous default lost 0.06); the note says where OpenVINO's CPU plugin has
      native bf16 (AMX or AVX-512-BF16), and it states the bundled model's figures for the
      bundled model only;
    - backend ``'torch'`` without torch: :class:`ConfigError` saying how to install it;
    - onnx / openvino without ``onnx_dir``, checkpoint or random weights, with the bundled
      default model (``$SIAMSA_DEFAULT_WEIGHTS`` unset): the bundled graphs, run alone;
    - onnx / openvino with ``onnx_dir`` and no checkpoint or random weights: those graphs alone;
    - onnx / openvino that must export a model first: needs torch (:class:`ConfigError` else).

    Raises:
        ConfigError: an unknown backend, a precision the resolved backend does not have, torch
            needed but missing, the bundled graphs missing.
    """
    backend, note = _auto_backend(choice)
    precision = choice.precision
    if backend not in BACKEND_PRECISIONS:
        raise ConfigError(f'backend must be one of {(AUTO_BACKEND,) + tuple(BACKEND_PRECISIONS)}'
                          f', got {choice.backend!r}')
    own_model = bool(choice.checkpoint or choice.random_weights)
    bundled = not own_model and not default_overridden()
    # Whose bf16 figures are known: the bundled model's, not those of the user's own graphs.
    bundled_figures = bundled and not choice.onnx_dir
    if precision == AUTO_PRECISION:
        precision = 'fp32'
        note = ((note + '; ') if note else '') + 'precision auto runs fp32'
        if backend == 'openvino' and openvino_cpu_has_bf16():
            note += (' (this CPU runs bf16 natively: precision bf16 is faster but changes '
                     'the accuracy, measure it'
                     + (f'; {BUNDLED_BF16_NOTE})' if bundled_figures else ')'))
    if precision not in BACKEND_PRECISIONS[backend]:
        raise ConfigError(f'the {backend} backend runs {BACKEND_PRECISIONS[backend]}, not '
                          f'{precision!r}' + (f' ({note})' if note else ''))
    resolved = dataclasses.replace(choice, backend=backend, precision=precision)
    if precision == 'bf16' and bundled_figures:
        note = ((note + '; ') if note else '') + BUNDLED_BF16_NOTE
    if precision == 'bf16':
        slow = _bf16_caveat(backend, choice.device)
        if slow:
            note = ((note + '; ') if note else '') + slow
    if backend == 'torch':
        require_torch('the torch backend')
        return resolved, False, note
    if choice.onnx_dir:
        return resolved, not own_model, note
    if bundled and precision != 'int8':
        graphs = bundled_graphs(missing_hint)
        note = ((note + '; ') if note else '') + 'the bundled default model as exported graphs'
        return dataclasses.replace(resolved, onnx_dir=graphs), True, note
    if precision != 'int8':  # int8 without graphs: build_backend says what to export
        require_torch(f'backend {backend} without onnx_dir (exporting the model at start-up)')
    return resolved, False, note


def _bf16_caveat(backend: str, device: str) -> str:
    """What precision bf16 does on this CPU when it has no bf16 instructions ('' otherwise)."""
    if backend == 'openvino' and not openvino_cpu_has_bf16():
        return ('this CPU has no native bf16 (AMX or AVX-512-BF16): OpenVINO runs the graphs '
                'at f32, so bf16 gives fp32 speed and figures')
    if (backend == 'torch' and torch_available() and resolve_device(device).type == 'cpu'
            and not torch_cpu_has_bf16()):
        return TORCH_EMULATED_BF16
    return ''


def _auto_backend(choice: ModelChoice) -> Tuple[str, str]:
    """``(backend, note)``: ``choice.backend`` with ``'auto'`` settled, and why."""
    if choice.backend != AUTO_BACKEND:
        return choice.backend, ''
    if (choice.device != 'cpu' and torch_available()
            and resolve_device(choice.device).type != 'cpu'):
        return 'torch', 'backend auto runs torch on the GPU device'
    if openvino_available():
        return 'openvino', 'backend auto runs OpenVINO'
    return 'onnx', 'openvino is not installed: backend auto runs ONNX Runtime'


def load_choice_model(choice: ModelChoice, missing_hint: str) -> LoadedInference:
    """Set the thread count and load the network that ``choice`` selects (no backend yet).

    Args:
        missing_hint: what to tell the user when there is no checkpoint and no default model.

    Raises:
        ConfigError: checkpoint and random weights together, no checkpoint and no default,
            bad device or variant.
        ModelLoadError: the checkpoint cannot be loaded.
    """
    configure_threads(choice.threads)
    from siamsa_core.network.checkpoint import default_checkpoint, load_model
    from siamsa_core.network.random_model import build_random_model

    if choice.random_weights:
        variant = choice.variant or 'iros22'
        config = ModelConfig.preset(variant, choice.random_width)
        model = build_random_model(config, choice.random_seed).to(resolve_device(choice.device))
        return LoadedInference(model, None, None, True)
    path = choice.checkpoint or default_checkpoint(missing_hint)
    model = load_model(path, variant=choice.variant or None, device=choice.device)
    return LoadedInference(model, None, path, False)


def load_inference(choice: ModelChoice, missing_hint: str,
                   graphs_alone: bool = False) -> LoadedInference:
    """Load the model and build the backend that ``choice`` selects (:func:`resolve_choice`).

    Args:
        missing_hint: what to tell the user when there is no checkpoint and no default model.
        graphs_alone: run ``choice.onnx_dir``'s graphs without loading any model even when a
            checkpoint is set (their weights are then not checked against it); graphs without
            a checkpoint always run alone.
    """
    resolved, alone, note = resolve_choice(choice, missing_hint)
    alone = alone or bool(graphs_alone and resolved.onnx_dir and resolved.backend != 'torch')
    if alone:
        configure_threads(resolved.threads, torch_threads=False)
        loaded = LoadedInference(None, None, None, False, graphs=resolved.onnx_dir)
    else:
        loaded = load_choice_model(resolved, missing_hint)
    loaded.choice, loaded.note = resolved, note
    loaded.backend = build_backend(loaded.model, resolved.backend, resolved.precision,
                                   resolved.onnx_dir, resolved.threads, resolved.cache_dir)
    return loaded


def build_backend(model: Optional[SiamSA], backend: str = 'torch', precision: str = 'fp32',
                  onnx_dir: Optional[str] = None, num_threads: Optional[int] = None,
                  cache_dir: Optional[str] = None) -> InferenceBackend:
    """The inference backend that the CLI options and node parameters select.

    Args:
        model: the loaded network (None only with ``backend='onnx'`` / ``'openvino'`` and an
            ``onnx_dir``).
        backend: ``'torch'``, ``'onnx'`` (ONNX Runtime) or ``'openvino'``.
        precision: torch: ``'fp32'`` or ``'bf16'``; onnx: ``'fp32'`` or ``'int8'``; openvino:
            ``'fp32'``, ``'bf16'`` or ``'int8'``.
        onnx_dir: graphs from ``siamsa export`` (int8 needs ``--int8``); default for fp32: the
            model exported to a new temporary folder.
        num_threads: ONNX Runtime intra-op threads (default: all cores).
        cache_dir: OpenVINO's compiled-model cache folder (None: none); ignored elsewhere.

    Raises:
        ConfigError: an unknown backend or a precision the backend does not have.
    """
    if backend not in BACKEND_PRECISIONS:
        raise ConfigError(f'backend must be one of {tuple(BACKEND_PRECISIONS)}, got {backend!r}')
    if precision not in BACKEND_PRECISIONS[backend]:
        raise ConfigError(f'the {backend} backend runs {BACKEND_PRECISIONS[backend]}, not '
                          f'{precision!r}')
    if backend == 'torch':
        if model is None:
            raise ConfigError('the torch backend needs a model (checkpoint)')
        from siamsa_core.tracking.backend import TorchBackend

        return TorchBackend(model, precision)
    if onnx_dir is None:
        if precision == 'int8':
            raise ConfigError('int8 needs calibrated graphs: run `siamsa export --int8 '
                              '--calibration-dataset DIR --out DIR` and pass that folder')
        if model is None:
            raise ConfigError('the onnx backend needs a model or an export folder')
        from siamsa_core.deploy.onnx_export import export_onnx

        onnx_dir = tempfile.mkdtemp(prefix='siamsa_onnx_')
        export_onnx(model.cpu(), onnx_dir)
        return _runtime_backend(backend, onnx_dir, precision, num_threads, cache_dir)
    runner = _runtime_backend(backend, onnx_dir, precision, num_threads, cache_dir)
    if model is not None:
        if runner.metadata.get('siamsa.weights_sha256') != weights_sha256(model):
            raise ConfigError(f'the graphs in {onnx_dir} were exported from other weights than '
                              'the selected checkpoint: export it again, or leave the '
                              'checkpoint out to run the graphs alone')
    return runner


def _runtime_backend(backend: str, onnx_dir: str, precision: str, num_threads: Optional[int],
                     cache_dir: Optional[str] = None) -> InferenceBackend:
    if backend == 'openvino':
        return OpenVinoBackend(onnx_dir, precision=precision, num_threads=num_threads,
                               cache_dir=cache_dir)
    return OnnxBackend(onnx_dir, num_threads=num_threads, precision=precision)
