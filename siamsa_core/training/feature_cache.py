"""A fixed pool of training pairs whose frozen-backbone features are computed once.

With a frozen pretrained backbone (``optim.frozen_layers: ["features"]`` and frozen batch
norms) the EfficientNet stages compute the same maps for the same crop in every epoch, and they
are most of a step's time (measured: 75 % of a batch-16 step of the bundled recipe on one CPU
thread). ``pair_pool: N`` makes every epoch draw its pairs (augmentation included) from one
fixed pool of ``N`` pairs, in a new seeded order each epoch; ``feature_cache: true`` then keeps
the frozen part's outputs of every pool pair in memory (float16, about 0.21 MB a pair for the
stride-16 + stage-2 EfficientNet-Lite0 cut) after the first epoch, so later epochs neither read
nor crop images nor run the frozen stages. Fewer distinct pairs is the price: it is a recipe
choice, measured like any other.

The cache replaces the frozen module's ``forward`` on the instance (the module, its parameters
and the checkpoint keys stay as they are) and :meth:`FeatureCache.close` puts it back.
"""

from __future__ import annotations

import contextlib
from typing import Dict, Iterator, List, Optional, Sequence, Tuple

import numpy as np
import torch

from siamsa_core.errors import ConfigError
from siamsa_core.geometry import EXEMPLAR_SIZE as TEMPLATE_SIZE
from siamsa_core.geometry import INSTANCE_SIZE as SEARCH_SIZE

SMALL_FIELDS = ('target', 'negative', 'anchor_wh')


def pool_order(seed: int, epoch: int, pool: int) -> np.ndarray:
    """The order in which epoch ``epoch`` (0-based) visits the ``pool`` pairs."""
    return np.random.default_rng([int(seed), 7919, int(epoch)]).permutation(int(pool))


class PoolIndexSampler(torch.utils.data.Sampler):
    """Pool indices of one process for one epoch: step ``s`` takes entries
    ``s * batch_size + rank :: world`` of :func:`pool_order` (the pool repeats if an epoch has
    more pairs than the pool)."""

    def __init__(self, order: np.ndarray, steps: int, batch_size: int, rank: int,
                 world: int) -> None:
        self.order, self.steps = order, steps
        self.batch_size, self.rank, self.world = batch_size, rank, world

    def step_indices(self, step: int) -> List[int]:
        """This process's pool indices of step ``step`` of the epoch."""
        base = step * self.batch_size
        return [int(self.order[i % len(self.order)])
                for i in range(base + self.rank, base + self.batch_size, self.world)]

    def __iter__(self) -> Iterator[int]:
        for step in range(self.steps):
            yield from self.step_indices(step)

    def __len__(self) -> int:
        return self.steps * len(range(self.rank, self.batch_size, self.world))


class FeatureCache:
    """The frozen ``model.backbone.features`` outputs of each pool pair, in memory.

    Args:
        model: a SiamSA model whose backbone has a ``features`` module (EfficientNet backbones)
            that is entirely frozen (no parameter trains) and in eval mode while training.

    Raises:
        ConfigError: the backbone has no ``features`` module, or some of it trains.
    """

    def __init__(self, model: torch.nn.Module) -> None:
        features = getattr(getattr(model, 'backbone', None), 'features', None)
        if features is None:
            raise ConfigError('feature_cache needs a backbone with a frozen "features" module '
                              '(an EfficientNet backbone)')
        training = [n for n, p in features.named_parameters() if p.requires_grad]
        if training:
            raise ConfigError('feature_cache needs the whole backbone "features" frozen, but '
                              f'{len(training)} of its parameters train (e.g. {training[0]}): '
                              'set optim.frozen_layers ["features"] and no unfreeze schedule')
        self.features = features
        self._features: Dict[Tuple[str, int], Tuple[torch.Tensor, ...]] = {}
        self._small: Dict[int, Dict[str, torch.Tensor]] = {}
        self._expected: Optional[List[int]] = None
        self._tuple = True
        original = type(features).forward

        def forward(module_self, x):
            return self._forward(original, module_self, x)

        features.forward = forward.__get__(features)  # the instance's, not the class's

    def close(self) -> None:
        """Give the module its own ``forward`` back (the cached maps stay until dropped)."""
        self.features.__dict__.pop('forward', None)

    @property
    def pairs(self) -> int:
        """Pool pairs whose features and labels are all stored."""
        return len(self._small)

    def has(self, indices: Sequence[int]) -> bool:
        """Whether every pair of ``indices`` is stored."""
        return all(int(i) in self._small for i in indices)

    @contextlib.contextmanager
    def expecting(self, indices: Sequence[int]):
        """Inside, ``features(crops)`` serves (or stores) the pairs ``indices`` in order."""
        self._expected = [int(i) for i in indices]
        try:
            yield
        finally:
            self._expected = None

    def remember(self, batch: Dict[str, torch.Tensor]) -> None:
        """Store a batch's labels (``target``, ``negative``, ``anchor_wh``) by pool index."""
        for row, index in enumerate(batch['pair_index'].tolist()):
            self._small[int(index)] = {k: batch[k][row].detach().cpu().clone()
                                       for k in SMALL_FIELDS}

    def batch(self, indices: Sequence[int]) -> Dict[str, torch.Tensor]:
        """A training batch of stored pairs: their labels, ``pair_index`` and crops of the
        right shape that the cached ``features`` never reads (zero-stride views)."""
        rows = [self._small[int(i)] for i in indices]
        count = len(rows)
        out = {k: torch.stack([r[k] for r in rows]) for k in SMALL_FIELDS}
        out['pair_index'] = torch.tensor([int(i) for i in indices])
        zero = torch.zeros(1, dtype=torch.float32)
        out['template'] = zero.expand(count, 3, TEMPLATE_SIZE, TEMPLATE_SIZE)
        out['search'] = zero.expand(count, 3, SEARCH_SIZE, SEARCH_SIZE)
        return out

    def _forward(self, original, module, x: torch.Tensor):
        indices = self._expected
        if indices is None:  # validation, export: the frozen stages as they are
            return original(module, x)
        if len(indices) != int(x.shape[0]):
            raise ConfigError(f'feature cache expected {len(indices)} crops, got {x.shape[0]}')
        kind = 'template' if int(x.shape[-1]) == TEMPLATE_SIZE else 'search'
        keys = [(kind, i) for i in indices]
        if all(k in self._features for k in keys):
            parts = list(zip(*(self._features[k] for k in keys)))
            maps = tuple(torch.stack(p).to(x.device, torch.float32) for p in parts)
        else:
            with torch.no_grad():
                out = original(module, x)
            self._tuple = isinstance(out, tuple)
            maps = out if self._tuple else (out,)
            stored = [m.detach().to('cpu', torch.float16) for m in maps]
            for row, key in enumerate(keys):
                self._features[key] = tuple(m[row].clone() for m in stored)
            # what later epochs will read: the float16 maps, so every epoch sees the same
            maps = tuple(m.to(x.device, torch.float32) for m in stored)
        return maps if self._tuple else maps[0]
