"""Typed training configuration, loaded from JSON (or YAML when PyYAML is installed).

A config file names a ``preset`` (``paper`` or ``smoke``) and overrides any field of it; nested
sections are merged key by key, unknown keys are an error. The model comes from
:meth:`siamsa_core.config.ModelConfig.preset` (``variant``, ``width``).
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass, field
from typing import Any, Dict, Mapping, Optional, Tuple

from siamsa_core.config import ModelConfig
from siamsa_core.errors import ConfigError

SOURCE_KINDS = ('uamt', 'images', 'crop511', 'got10k', 'patches')
# Kinds that read a UAMT-layout root: validation videos held back from the same root leave them.
UAMT_LAYOUT_KINDS = ('uamt', 'patches')
# Kinds that `siamsa prepare` crops to the crop511 layout (crop511 is that layout already,
# patches are drawn at training time).
PREPARE_KINDS = ('uamt', 'got10k', 'images')


@dataclass(frozen=True)
class SourceConfig:
    """One training data source.

    Attributes:
        kind: ``'uamt'`` (``data_seq/`` + ``anno/`` sequences), ``'images'`` (still images and a
            ``boxes.json`` of ``[x, y, w, h, class]`` lists: template and search from the same
            image, as the release does with COCO), ``'crop511'`` (pysot pre-cropped layout) or
            ``'got10k'`` (GOT-10k as downloaded: ``root`` is its ``train`` or ``val`` folder) or
            ``'patches'`` (self-supervised: random boxes on the frames of a UAMT-layout
            ``root`` or on the images of a still-image ``root`` with a ``boxes.json``,
            template and search from the same frame; no labels are read).
        root: dataset folder.
        frame_range: largest frame distance between template and search, in stored frames
            (the release: VID 100, YTBB 3, COCO 1, GOT 50).
        weight: relative share of the pairs drawn from this source.
        reverse_shrinking: (uamt, crop511) also play every track whose area shrinks by more than
            ``shrink_ratio`` backwards, as an extra approach (growing target) track.
        shrink_ratio: area ratio last / first below which a track counts as shrinking.
        anno_file: (crop511) name of the JSON index in ``root`` (default ``train.json``).
        videos: optional subset of video names (uamt, got10k).
        exclude_videos: video names left out (uamt, crop511, got10k, patches): validation
            sequences held back from a pre-cropped copy of a training set, for example.
        patches_per_frame: (patches) random boxes drawn on each used frame.
        patch_frame_step: (patches) use every n-th stored frame (or image).
    """

    kind: str
    root: str
    frame_range: int = 100
    weight: float = 1.0
    reverse_shrinking: bool = False
    shrink_ratio: float = 0.5
    anno_file: str = 'train.json'
    videos: Tuple[str, ...] = ()
    exclude_videos: Tuple[str, ...] = ()
    patches_per_frame: int = 2
    patch_frame_step: int = 2

    def __post_init__(self) -> None:
        if self.patches_per_frame < 1 or self.patch_frame_step < 1:
            raise ConfigError('patches_per_frame and patch_frame_step must be >= 1')
        if self.kind not in SOURCE_KINDS:
            raise ConfigError(f'source kind {self.kind!r} is not one of {SOURCE_KINDS}')
        if self.frame_range < 0 or self.weight <= 0:
            raise ConfigError('frame_range must be >= 0 and weight > 0')
        object.__setattr__(self, 'videos', tuple(self.videos))
        object.__setattr__(self, 'exclude_videos', tuple(self.exclude_videos))


@dataclass(frozen=True)
class AugmentConfig:
    """Crop augmentation of the release (pysot ``Augmentation``): shift in output px, scale as
    a relative jitter ``1 +- scale``, blur and colour probabilities.

    ``flip`` (not in the iros22 recipe, default 0) is the probability of mirroring a pair:
    template and search crops flipped left-right together, the target with them.

    Aspect jitter (default 0, off) against a training set's shape prior: ``pair_aspect``
    stretches template and search alike by ``exp(U(-a, a))`` in x (and its inverse in y), so the
    targets' aspect ratios spread while template and target still agree; ``search_aspect``
    stretches the search crop alone on top, so the box head must read the box from the search
    region instead of copying the template's shape.

    ``search_log_scale`` (default False, the release) draws the search crop's scale jitter
    uniformly in log terms (``exp(U(-log(1 + s), log(1 + s)))``): the release's ``1 +- s`` makes
    a target smaller than its template more often and by more than larger, a prior towards
    small boxes that grows with ``s``.

    ``distractor`` (default 0, off) is the probability of pasting another video's object into
    a positive pair's search crop, at about the target's size (``x U(0.7, 1.4)``) and where it
    does not overlap the target: an unlabelled look-alike the classification must reject (the
    held-back videos lose their target to similar objects, e.g. people among people).
    """

    template_shift: float = 4
    template_scale: float = 0.05
    template_blur: float = 0.0
    template_color: float = 1.0
    search_shift: float = 64
    search_scale: float = 0.18
    search_blur: float = 0.2
    search_color: float = 1.0
    gray: float = 0.0
    negative: float = 0.05
    flip: float = 0.0
    pair_aspect: float = 0.0
    search_aspect: float = 0.0
    search_log_scale: bool = False
    distractor: float = 0.0


@dataclass(frozen=True)
class LossConfig:
    """Label thresholds and loss weights (iros22 release values).

    ``total = loc_weight * (l1_weight * L1 + iou_weight * IoU) + cls_weight * (cls1_weight *
    cls1 + cls2_weight * cls2 + cls3_weight * cls3) + shape_weight * shape``, plus
    ``prior_weight * prior`` for a model with a correlation prior (the balanced CE of the prior
    map alone against the ``cls1`` labels, so it stays a localiser by itself).
    """

    positive_iou: float = 0.86
    negative_iou: float = 0.6
    positives: int = 16
    negatives: int = 48
    center_region: float = 0.5
    shape_region: float = 1.0
    loc_weight: float = 2.2
    cls_weight: float = 1.0
    shape_weight: float = 1.8
    cls1_weight: float = 0.8
    cls2_weight: float = 1.3
    cls3_weight: float = 1.1
    l1_weight: float = 1.5
    iou_weight: float = 1.0
    prior_weight: float = 1.0


@dataclass(frozen=True)
class OptimConfig:
    """SGD with a warm-up then a log-decaying learning rate (per step), gradient clipping.

    ``frozen_layers`` are backbone submodule names (``layer1`` for AlexNet; ``features``,
    ``features.blocks.3`` for EfficientNet) whose parameters are not trained and whose batch
    norms stay in eval mode; ``frozen_modules`` the same for modules of the whole model
    (``apn``, ``psan``, ``prior``, ``backbone.neck4``: train one new part alone).
    ``freeze_backbone_bn`` keeps every batch norm of a pretrained
    backbone's ``features`` in eval mode (pysot's practice). From epoch ``unfreeze_epoch``
    (1-based; 0 never) the ``unfreeze_layers`` train, at ``unfreeze_lr_scale`` times the LR.
    """

    base_lr: float = 0.01
    end_lr: float = 0.0005
    warmup_lr: float = 0.001
    warmup_epochs: int = 5
    momentum: float = 0.9
    weight_decay: float = 1e-4
    grad_clip: float = 10.0
    frozen_layers: Tuple[str, ...] = ('layer1', 'layer2')
    frozen_modules: Tuple[str, ...] = ()
    freeze_backbone_bn: bool = False
    unfreeze_epoch: int = 0
    unfreeze_layers: Tuple[str, ...] = ()
    unfreeze_lr_scale: float = 0.1

    def __post_init__(self) -> None:
        object.__setattr__(self, 'frozen_layers', tuple(self.frozen_layers))
        object.__setattr__(self, 'frozen_modules', tuple(self.frozen_modules))
        object.__setattr__(self, 'unfreeze_layers', tuple(self.unfreeze_layers))
        if self.unfreeze_epoch < 0 or self.unfreeze_lr_scale <= 0:
            raise ConfigError('unfreeze_epoch must be >= 0 and unfreeze_lr_scale > 0')


@dataclass(frozen=True)
class ValidationConfig:
    """Held-back sequences scored with an OPE after every epoch (never ``datasets/val``).

    ``videos`` are taken out of the uamt training source with the same ``root``.
    """

    root: str = ''
    videos: Tuple[str, ...] = ()
    max_frames: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, 'videos', tuple(self.videos))


@dataclass(frozen=True)
class TrainConfig:
    """Everything ``siamsa train`` needs; see ``configs/train_uamt.json``.

    ``pair_pool`` > 0 draws every epoch's pairs from one fixed pool of that many pairs (in a new
    seeded order each epoch); ``feature_cache`` keeps the frozen backbone's outputs of the pool
    in memory after the first epoch (:mod:`siamsa_core.training.feature_cache`).
    """

    variant: str = 'iros22'
    width: float = 1.0
    backbone: str = 'alexnet'
    correlation_prior: bool = False
    box_anchor: str = 'apn'
    template_context_dim: float = 0.0
    pretrained_backbone: bool = False
    init_checkpoint: str = ''
    sources: Tuple[SourceConfig, ...] = ()
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    validation: ValidationConfig = field(default_factory=ValidationConfig)
    epochs: int = 10
    pairs_per_epoch: int = 600000
    batch_size: int = 32
    num_workers: int = 4
    seed: int = 0
    device: str = 'auto'
    bf16: bool = False
    threads: int = 0
    output_dir: str = 'runs/train'
    progress: bool = True
    pair_pool: int = 0
    feature_cache: bool = False

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.pairs_per_epoch < 1 or self.batch_size < 1:
            raise ConfigError('epochs, pairs_per_epoch and batch_size must be >= 1')
        if self.pair_pool < 0:
            raise ConfigError(f'pair_pool must be >= 0, got {self.pair_pool}')
        if self.feature_cache and not (self.pair_pool and self.pair_pool == self.pairs_per_epoch
                                       and self.pair_pool % self.batch_size == 0):
            raise ConfigError('feature_cache needs pair_pool = pairs_per_epoch, a multiple of '
                              f'batch_size (got pair_pool {self.pair_pool}, pairs_per_epoch '
                              f'{self.pairs_per_epoch}, batch_size {self.batch_size}), so that '
                              'every epoch visits the whole pool')
        if not self.sources:
            raise ConfigError('a training config needs at least one source')
        self.model_config()

    def model_config(self) -> ModelConfig:
        """The network architecture: the variant's preset at ``width`` on ``backbone``, with
        the correlation prior when ``correlation_prior``, ``box_anchor`` and
        ``template_context_dim`` (:class:`siamsa_core.config.ModelConfig`)."""
        config = ModelConfig.preset(self.variant, self.width, self.backbone)
        if self.correlation_prior:
            config = dataclasses.replace(config, correlation_prior=True)
        return dataclasses.replace(config, box_anchor=self.box_anchor,
                                   template_context_dim=self.template_context_dim)

    @property
    def steps_per_epoch(self) -> int:
        """Optimiser steps per epoch (global batch = ``batch_size`` over all processes)."""
        return max(1, self.pairs_per_epoch // self.batch_size)

    def to_dict(self) -> Dict[str, Any]:
        """Plain JSON-compatible data (written to the run folder and the checkpoints)."""
        return json.loads(json.dumps(dataclasses.asdict(self)))


PRESETS: Dict[str, Dict[str, Any]] = {
    # The iros22 release recipe (section 8): 10 epochs of 600k pairs, batch 32.
    'paper': {},
    # A few tiny steps for tests and pipeline checks.
    'smoke': {'width': 0.25, 'epochs': 1, 'pairs_per_epoch': 40, 'batch_size': 2,
              'num_workers': 0, 'device': 'cpu', 'threads': 1,
              'optim': {'warmup_epochs': 0}},
}

_NESTED = {'augment': AugmentConfig, 'loss': LossConfig, 'optim': OptimConfig,
           'validation': ValidationConfig}


def _merge(base: Dict[str, Any], override: Mapping[str, Any]) -> Dict[str, Any]:
    out = dict(base)
    for key, value in override.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def _build(cls, data: Mapping[str, Any], where: str):
    # Keys starting with '_' are comments (JSON has none).
    data = {k: v for k, v in data.items() if not str(k).startswith('_')}
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f'unknown keys in {where}: {unknown}')
    try:
        return cls(**data)
    except TypeError as exc:
        raise ConfigError(f'bad {where}: {exc}') from None


def config_from_dict(data: Mapping[str, Any], base_dir: str = '') -> TrainConfig:
    """Build a :class:`TrainConfig` from plain data (``preset`` + overrides).

    Relative paths (sources, validation root, output folder, init checkpoint) are taken relative
    to ``base_dir`` (the config file's folder).
    """
    data = {k: v for k, v in data.items() if not str(k).startswith('_')}
    preset = data.pop('preset', 'paper')
    if preset not in PRESETS:
        raise ConfigError(f'unknown training preset {preset!r}; expected one of {list(PRESETS)}')
    merged = _merge(PRESETS[preset], data)

    def path(value: str) -> str:
        return value if not value or os.path.isabs(value) else os.path.normpath(
            os.path.join(base_dir, value))

    values: Dict[str, Any] = {}
    for key, value in merged.items():
        if key in _NESTED:
            value = _build(_NESTED[key], value, key)
        elif key == 'sources':
            value = tuple(_build(SourceConfig, dict(s, root=path(s.get('root', ''))),
                                 f'sources[{i}]') for i, s in enumerate(value))
        values[key] = value
    if 'validation' in values and values['validation'].root:
        values['validation'] = dataclasses.replace(values['validation'],
                                                   root=path(values['validation'].root))
    for key in ('output_dir', 'init_checkpoint'):
        if key in values:
            values[key] = path(values[key])
    return _build(TrainConfig, values, 'training config')


def load_config(path: str, overrides: Optional[Mapping[str, Any]] = None) -> TrainConfig:
    """Read a training config file (``.json``; ``.yaml``/``.yml`` needs PyYAML).

    A ``base`` key names another config file in the same folder whose values this one changes
    (merged key by key, nested sections too), so a recipe that differs in a few values is not a
    copy of the file it differs from.
    """
    data = _read_config(path, ())
    data = _merge(data, overrides or {})
    return config_from_dict(data, os.path.dirname(os.path.abspath(path)))


def _read_config(path: str, seen: Tuple[str, ...]) -> Dict[str, Any]:
    """The mapping of config file ``path`` with its ``base`` chain merged in."""
    data = _read_config_file(path)
    base = data.pop('base', None)
    if base is None:
        return data
    if not isinstance(base, str) or os.path.dirname(base):
        raise ConfigError(f'{path}: base must name a config file in the same folder, got '
                          f'{base!r}')
    base_path = os.path.join(os.path.dirname(os.path.abspath(path)), base)
    chain = seen + (os.path.abspath(path),)
    if os.path.abspath(base_path) in chain:
        raise ConfigError(f'{path}: base configs form a loop: '
                          + ' -> '.join(os.path.basename(p) for p in chain + (base_path,)))
    # Comments of the base describe the base, not this recipe.
    inherited = {k: v for k, v in _read_config(base_path, chain).items()
                 if not str(k).startswith('_')}
    return _merge(inherited, data)


def _read_config_file(path: str) -> Dict[str, Any]:
    if not os.path.isfile(path):
        raise ConfigError(f'training config not found: {path}')
    with open(path, encoding='utf-8') as handle:
        text = handle.read()
    if path.endswith(('.yaml', '.yml')):
        try:
            import yaml
        except ImportError:
            raise ConfigError('YAML configs need PyYAML (pip install pyyaml); or use JSON'
                              ) from None
        data = yaml.safe_load(text)
    else:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise ConfigError(f'{path}: invalid JSON: {exc}') from None
    if not isinstance(data, dict):
        raise ConfigError(f'{path}: a training config is a mapping')
    return data
