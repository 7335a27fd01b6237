"""The bundled default model: its checkpoint, the same model as exported graphs, and the
variable that replaces it. No torch here: the graphs run where torch is not installed.

``weights/default.pt`` is the checkpoint (``weights/MODEL_CARD.md``); ``weights/default_onnx/``
holds what ``siamsa export`` writes from it (``template.onnx``, ``track.onnx``,
``manifest.json``; regenerate with ``make default-onnx``), its metadata linking back to the
checkpoint by SHA-256 (``siamsa.provenance.checkpoint_sha256``).
"""

from __future__ import annotations

import os

from siamsa_core.errors import ConfigError

WEIGHTS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), 'weights')
BUNDLED_WEIGHTS = os.path.join(WEIGHTS_DIR, 'default.pt')
BUNDLED_GRAPHS = os.path.join(WEIGHTS_DIR, 'default_onnx')
DEFAULT_WEIGHTS_ENV = 'SIAMSA_DEFAULT_WEIGHTS'


def default_overridden() -> bool:
    """Whether ``$SIAMSA_DEFAULT_WEIGHTS`` replaces the bundled model."""
    return bool(os.environ.get(DEFAULT_WEIGHTS_ENV))


def default_checkpoint(hint: str = '') -> str:
    """Path of the default model: ``$SIAMSA_DEFAULT_WEIGHTS`` if set, else the bundled one.

    Args:
        hint: what the caller's user can do instead (appended to the error).

    Raises:
        ConfigError: the file does not exist.
    """
    path = os.environ.get(DEFAULT_WEIGHTS_ENV) or BUNDLED_WEIGHTS
    if not os.path.isfile(path):
        where = (f'{DEFAULT_WEIGHTS_ENV}={path} does not exist' if os.environ.get(
            DEFAULT_WEIGHTS_ENV) else f'no default weights are bundled with this installation '
                 f'({path} is missing)')
        raise ConfigError(where + (f': {hint}' if hint else ''))
    return path


def bundled_graphs(hint: str = '') -> str:
    """Folder of the bundled default model's exported graphs (fp32).

    Raises:
        ConfigError: they are not part of this installation.
    """
    for name in ('template.onnx', 'track.onnx'):
        if not os.path.isfile(os.path.join(BUNDLED_GRAPHS, name)):
            raise ConfigError(f'no default graphs are bundled with this installation '
                              f'({os.path.join(BUNDLED_GRAPHS, name)} is missing)'
                              + (f': {hint}' if hint else ''))
    return BUNDLED_GRAPHS
