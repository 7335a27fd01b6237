"""The one builder of model + inference backend, used by the CLI and the ROS node alike.

:class:`ModelChoice` is what the CLI's model options and the node's parameters select;
:func:`load_inference` turns it into a loaded model and a backend; :func:`build_backend` is the
backend half alone.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from typing import Optional

from siamsa_core.config import BACKEND_PRECISIONS, RANDOM_MODEL_WIDTH, ModelConfig
from siamsa_core.deploy.graphs import weights_sha256
from siamsa_core.deploy.onnx_export import export_onnx
from siamsa_core.deploy.runtimes import OnnxBackend, OpenVinoBackend
from siamsa_core.errors import ConfigError
from siamsa_core.network.checkpoint import default_checkpoint, load_model
from siamsa_core.network.model import SiamSA
from siamsa_core.network.random_model import build_random_model
from siamsa_core.runtime import configure_threads, resolve_device
from siamsa_core.tracking.backend import InferenceBackend, TorchBackend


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
        backend: ``'torch'``, ``'onnx'`` or ``'openvino'``.
        precision: a precision of that backend (:data:`siamsa_core.config.BACKEND_PRECISIONS`).
        onnx_dir: graphs from ``siamsa export`` for the onnx / openvino backends.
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


@dataclass
class LoadedInference:
    """What :func:`load_inference` built.

    Attributes:
        model: the network (None when exported graphs run alone).
        backend: the inference backend the tracker runs.
        checkpoint: the file the model came from (None: untrained model or graphs alone).
        untrained: the model is the seeded untrained one.
    """

    model: Optional[SiamSA]
    backend: Optional[InferenceBackend]
    checkpoint: Optional[str]
    untrained: bool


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
    if choice.checkpoint and choice.random_weights:
        raise ConfigError('--checkpoint and --random-weights exclude each other')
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
    """Load the model and build the backend that ``choice`` selects.

    Args:
        missing_hint: what to tell the user when there is no checkpoint and no default model.
        graphs_alone: run ``choice.onnx_dir``'s graphs without loading any model (their
            weights are then not checked against a checkpoint).
    """
    if graphs_alone:
        configure_threads(choice.threads)
        loaded = LoadedInference(None, None, None, False)
    else:
        loaded = load_choice_model(choice, missing_hint)
    loaded.backend = build_backend(loaded.model, choice.backend, choice.precision,
                                   choice.onnx_dir, choice.threads, choice.cache_dir)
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
        return TorchBackend(model, precision)
    if onnx_dir is None:
        if precision == 'int8':
            raise ConfigError('int8 needs calibrated graphs: run `siamsa export --int8 '
                              '--calibration-dataset DIR --out DIR` and pass that folder')
        if model is None:
            raise ConfigError('the onnx backend needs a model or an export folder')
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
