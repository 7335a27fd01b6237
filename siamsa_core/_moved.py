"""Deprecated import paths of modules that moved (0.1.0 -> 0.2.0), kept working for one release.

``import siamsa_core.tracker`` still works and gives the module that now lives at
``siamsa_core.tracking.tracker`` (the same object, so attributes and monkeypatching behave as
before), with a :class:`DeprecationWarning` naming the new path. The old flat modules
``backends``, ``export`` and ``quantize`` were split; their old paths give a module that holds
every name they used to hold. CHANGELOG.md lists the moves.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings
from typing import Dict, Optional, Sequence, Tuple, Union

# old module -> new module, or the new modules whose names the old one held (split modules).
MOVED: Dict[str, Union[str, Tuple[str, ...]]] = {
    'siamsa_core.anchors': 'siamsa_core.tracking.anchors',
    'siamsa_core.crop': 'siamsa_core.tracking.crop',
    'siamsa_core.tracker': 'siamsa_core.tracking.tracker',
    'siamsa_core.validation': 'siamsa_core.tracking.validation',
    'siamsa_core.backends': ('siamsa_core.tracking.backend', 'siamsa_core.deploy.runtimes',
                             'siamsa_core.deploy.builder'),
    'siamsa_core.export': ('siamsa_core.deploy.graphs', 'siamsa_core.deploy.onnx_export'),
    'siamsa_core.quantize': ('siamsa_core.deploy.graphs', 'siamsa_core.deploy.quantize'),
    'siamsa_core.bench': 'siamsa_core.deploy.bench',
    'siamsa_core.checkpoint': 'siamsa_core.network.checkpoint',
    'siamsa_core.random_model': 'siamsa_core.network.random_model',
    'siamsa_core.harness': 'siamsa_core.runs.ope',
    'siamsa_core.tuning': 'siamsa_core.runs.tuning',
    'siamsa_core.sim.export': 'siamsa_core.sim.uamt_writer',
}
# Names the split modules held under their old private spelling.
_RENAMED = {'_require_onnx': 'require_onnx', '_graph_pair_contract': 'graph_pair_contract',
            '_graph_metadata': 'graph_metadata'}


def _merged(old: str, new: Sequence[str]) -> types.ModuleType:
    module = types.ModuleType(old, f'Deprecated: the names of {old}, now in {", ".join(new)}.')
    for name in new:
        source = importlib.import_module(name)
        module.__dict__.update({k: v for k, v in vars(source).items()
                                if not (k.startswith('__') and k.endswith('__'))})
    for old_name, new_name in _RENAMED.items():
        if new_name in module.__dict__:
            setattr(module, old_name, module.__dict__[new_name])
    return module


class _AliasLoader(importlib.abc.Loader):
    def __init__(self, new: Union[str, Tuple[str, ...]]) -> None:
        self.new = new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType:
        targets = (self.new,) if isinstance(self.new, str) else self.new
        warnings.warn(f'{spec.name} moved to {" / ".join(targets)}; the old path goes away in '
                      'the next release', DeprecationWarning, stacklevel=2)
        if isinstance(self.new, str):
            module = importlib.import_module(self.new)
            self._spec = module.__spec__
            return module
        return _merged(spec.name, self.new)

    def exec_module(self, module: types.ModuleType) -> None:
        """Nothing to run: the module is the new one, already imported. The import system set
        its ``__spec__`` to the alias's; give it back its own."""
        if isinstance(self.new, str):
            module.__spec__ = self._spec


class MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Resolves the old paths in :data:`MOVED` to their new modules."""

    def find_spec(self, fullname: str, path: Optional[Sequence[str]] = None,
                  target: Optional[types.ModuleType] = None
                  ) -> Optional[importlib.machinery.ModuleSpec]:
        """A spec for an old path, None for every other name."""
        if fullname not in MOVED:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(MOVED[fullname]))


def install() -> None:
    """Put the finder first on ``sys.meta_path``, once.

    First, so that an old path never finds a stale file of an earlier install (pip leaves none,
    but an editable install of another checkout, or a copied tree, can).
    """
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedModuleFinder())
