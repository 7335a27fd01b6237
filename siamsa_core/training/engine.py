"""The training loop: optimiser and schedule, (distributed) steps, checkpoints, resume, validation.

Run one process (``siamsa train``) or several (``torchrun --nproc_per_node N -m siamsa_core.cli
train ...``): with ``WORLD_SIZE > 1`` the model is wrapped in DistributedDataParallel (``nccl`` on
GPUs, ``gloo`` on CPUs) and each process takes ``batch_size / N`` pairs of every global batch.
Pairs depend on ``(seed, epoch, index)`` only, so a run gives the same batches whatever ``N``.

Files in ``output_dir``: ``epoch_XXX.pt`` (the model in the project's checkpoint format with the
training provenance), ``train_state.pt`` (optimiser, step, epoch: what ``--resume`` needs),
``config.json``, ``steps.csv`` (one row per step), ``log.json`` (per-epoch summary and
validation), ``val/epoch_XXX/`` (OPE result files).
"""

from __future__ import annotations

import contextlib
import dataclasses
import csv
import json
import logging
import math
import os
import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch
import torch.distributed as dist
from torch import nn

from siamsa_core.datasets import UAMTDataset, Video
from siamsa_core.errors import ConfigError, ModelLoadError
from siamsa_core.config import TRACKER_DEFAULTS_KEY, backbone_spec
from siamsa_core.network.checkpoint import (grown_model, load_model, load_state_strict,
                                            save_checkpoint)
from siamsa_core.network.model import SiamSA
from siamsa_core.network.random_model import build_random_model
from siamsa_core.runtime import TORCH_EMULATED_BF16, resolve_device, torch_cpu_has_bf16
from siamsa_core.training.config import UAMT_LAYOUT_KINDS, TrainConfig
from siamsa_core.training.feature_cache import FeatureCache, PoolIndexSampler, pool_order
from siamsa_core.training.labels import Grid, build_targets
from siamsa_core.training.losses import compute_losses
from siamsa_core.training.pairs import PairDataset, PairSampler
from siamsa_core.training.sources import load_tracks

_LOG = logging.getLogger(__name__)

STATE_FILE = 'train_state.pt'
# seconds: the optimiser step (forward, labels, backward, update); data_seconds: waiting for
# the batch (decoding, cropping, augmentation); prior: the correlation prior's loss (empty for
# a model without one).
STEP_FIELDS = ('step', 'epoch', 'lr', 'total', 'cls1', 'cls2', 'cls3', 'l1', 'iou', 'shape',
               'grad_norm', 'seconds', 'data_seconds', 'prior')


def learning_rate(step: int, config: TrainConfig) -> float:
    """LR of optimiser step ``step`` (0-based).

    Warm-up: linear from ``warmup_lr`` to ``base_lr`` over ``warmup_epochs``; then log-decay
    (geometric) from ``base_lr`` to ``end_lr`` at the last step. Per step rather than per epoch
    (pysot's LogScheduler) so short runs see the schedule too.
    """
    opt = config.optim
    per_epoch = config.steps_per_epoch
    warm = min(opt.warmup_epochs, config.epochs) * per_epoch
    if step < warm:
        return opt.warmup_lr + (opt.base_lr - opt.warmup_lr) * step / warm
    decay_steps = config.epochs * per_epoch - warm
    progress = (step - warm) / max(1, decay_steps - 1)
    progress = min(max(progress, 0.0), 1.0)
    return opt.base_lr * (opt.end_lr / opt.base_lr) ** progress


def in_layers(name: str, layers: Sequence[str]) -> bool:
    """True if parameter ``name`` lies in one of the backbone submodules ``layers``."""
    return any(name.startswith(f'backbone.{layer}.') for layer in layers)


def frozen_parameter(name: str, model: SiamSA, frozen_layers: Sequence[str],
                     frozen_modules: Sequence[str] = ()) -> bool:
    """True for parameters that are not trained: the frozen backbone layers and model modules,
    and those that never receive a gradient (``*_unused`` ones; the HW attention of an iros22
    model)."""
    if in_layers(name, frozen_layers) or any(name.startswith(f'{m}.') for m in frozen_modules):
        return True
    if '_unused' in name:
        return True
    return not model.config.spatial_attention and name.startswith('psan.spatial_attention.')


def set_train_mode(model: SiamSA, frozen_layers: Sequence[str],
                   freeze_backbone_bn: bool = False, frozen_modules: Sequence[str] = ()) -> None:
    """Train mode, but frozen backbone layers and model modules keep their batch-norm
    statistics (eval), and so does every batch norm of a pretrained backbone's ``features`` with
    ``freeze_backbone_bn``.
    """
    model.train()
    for name in frozen_modules:
        try:
            model.get_submodule(name).eval()
        except AttributeError:
            raise ConfigError(f'frozen module {name!r} is not a submodule of the model') from None
    for layer in frozen_layers:
        try:
            model.backbone.get_submodule(layer).eval()
        except AttributeError:
            raise ConfigError(f'frozen layer {layer!r} is not a submodule of the '
                              f'{model.config.backbone} backbone') from None
    if freeze_backbone_bn and hasattr(model.backbone, 'features'):
        for module in model.backbone.features.modules():
            if isinstance(module, nn.modules.batchnorm._BatchNorm):
                module.eval()


class StepIndexSampler(torch.utils.data.Sampler):
    """Pair indices of one process: for each step, its share of the global batch."""

    def __init__(self, first_step: int, steps: int, batch_size: int, rank: int,
                 world: int) -> None:
        self.first_step, self.steps = first_step, steps
        self.batch_size, self.rank, self.world = batch_size, rank, world

    def __iter__(self):
        for step in range(self.first_step, self.first_step + self.steps):
            base = step * self.batch_size
            yield from range(base + self.rank, base + self.batch_size, self.world)

    def __len__(self) -> int:
        return self.steps * len(range(self.rank, self.batch_size, self.world))


class _CachedLoader:
    """An epoch of a pool whose features are all cached: the batches, no image read."""

    def __init__(self, cache: FeatureCache, sampler: PoolIndexSampler) -> None:
        self.cache, self.sampler = cache, sampler

    def __len__(self) -> int:
        return self.sampler.steps

    def __iter__(self):
        for step in range(self.sampler.steps):
            yield self.cache.batch(self.sampler.step_indices(step))


class _TruncatedDataset(UAMTDataset):
    """A UAMT dataset whose videos stop after ``max_frames`` frames (0: whole videos)."""

    def __init__(self, root: str, videos, max_frames: int) -> None:
        super().__init__(root, list(videos) or None)
        self.max_frames = max_frames

    def video(self, name: str) -> Video:
        video = super().video(name)
        if self.max_frames:
            video = Video(video.name, video.frame_paths[:self.max_frames],
                          video.gt_xywh[:self.max_frames], video.attributes)
        return video


def success_auc(gt_xywh: np.ndarray, pred_xywh: np.ndarray) -> float:
    """Success AUC of one video (evaluation.md, release mode)."""
    from siamsa_core.evaluation import evaluate_video

    return float(evaluate_video(gt_xywh, pred_xywh, mode='release')['auc'])


class Trainer:
    """Trains a SiamSA model as ``config`` says; :meth:`run` does every remaining epoch.

    Args:
        config: the training config.
        resume: continue from ``output_dir/train_state.pt`` (error if it does not exist).
        log: where messages go (rank 0 only; default: this module's logger, the CLI passes
            ``print``).
    """

    def __init__(self, config: TrainConfig, resume: bool = False,
                 log: Callable[[str], None] = _LOG.info) -> None:
        self.config = config
        self.world = int(os.environ.get('WORLD_SIZE', '1'))
        self.rank = int(os.environ.get('RANK', '0'))
        self.local_rank = int(os.environ.get('LOCAL_RANK', '0'))
        if config.batch_size % self.world:
            raise ConfigError(f'batch_size {config.batch_size} is not a multiple of the '
                              f'{self.world} processes')
        self.device = self._device(config.device)
        if self.world > 1 and not dist.is_initialized():
            dist.init_process_group('nccl' if self.device.type == 'cuda' else 'gloo')
        self.log = log if self.rank == 0 else (lambda message: None)
        if config.threads:
            torch.set_num_threads(config.threads)
        if config.bf16 and self.device.type == 'cuda' and not torch.cuda.is_bf16_supported():
            raise ConfigError('bf16 was requested but this GPU does not support bfloat16')
        if config.bf16 and self.device.type == 'cpu' and not torch_cpu_has_bf16():
            self.log(f'warning: bf16 was requested but {TORCH_EMULATED_BF16}; set "bf16": '
                     'false in the config')
        torch.manual_seed(config.seed)
        np.random.seed(config.seed)

        self.model = self._build_model()
        opt = config.optim
        # A misspelt name is one error now, not an epoch-start surprise or a module trained.
        set_train_mode(self.model, opt.frozen_layers, opt.freeze_backbone_bn, opt.frozen_modules)
        self.trainable, self.unfreezable = [], []
        for name, param in self.model.named_parameters():
            frozen = frozen_parameter(name, self.model, opt.frozen_layers, opt.frozen_modules)
            param.requires_grad_(not frozen)
            if not frozen:
                self.trainable.append(param)
            elif opt.unfreeze_epoch and in_layers(name, opt.unfreeze_layers):
                self.unfreezable.append(param)
        if opt.unfreeze_epoch and not self.unfreezable:
            raise ConfigError(f'unfreeze_layers {opt.unfreeze_layers} name no frozen parameter')
        self.model.to(self.device)
        groups = [{'params': self.trainable, 'lr_scale': 1.0}]
        if self.unfreezable:
            groups.append({'params': self.unfreezable, 'lr_scale': opt.unfreeze_lr_scale})
        self.optimizer = torch.optim.SGD(groups, lr=opt.base_lr, momentum=opt.momentum,
                                         weight_decay=opt.weight_decay)
        self.step = 0
        self.epoch = 0
        self.history: List[Dict] = []
        if resume:
            self._load_state()
        self.network = self.model
        self._wrap()
        self.grid = Grid.from_config(device=self.device)
        self.dataset = PairDataset(self._sampler(), config.augment, config.pairs_per_epoch,
                                   self.model.config.template_context_dim, config.pair_pool)
        self.cache: Optional[FeatureCache] = None
        if config.feature_cache:
            if self.unfreezable:
                raise ConfigError('feature_cache needs the backbone features frozen in every '
                                  'epoch: drop the unfreeze schedule')
            self.cache = FeatureCache(self.model)

    # -- setup ----------------------------------------------------------------------------
    def _wrap(self) -> None:
        """(Re)wrap the model in DDP: needed again when the set of trained parameters grows."""
        if self.world > 1:
            ids = [self.device.index] if self.device.type == 'cuda' else None
            self.network = nn.parallel.DistributedDataParallel(self.model, device_ids=ids)

    @property
    def frozen_now(self) -> Tuple[str, ...]:
        """Backbone layers frozen in the coming epoch (the unfreeze schedule applied)."""
        opt = self.config.optim
        if opt.unfreeze_epoch and self.epoch + 1 >= opt.unfreeze_epoch:
            return tuple(layer for layer in opt.frozen_layers
                         if layer not in opt.unfreeze_layers)
        return opt.frozen_layers

    def _apply_unfreeze(self) -> None:
        opt = self.config.optim
        unfrozen = bool(opt.unfreeze_epoch) and self.epoch + 1 >= opt.unfreeze_epoch
        changed = any(p.requires_grad != unfrozen for p in self.unfreezable)
        for param in self.unfreezable:
            param.requires_grad_(unfrozen)
        if changed and unfrozen:
            self.log(f'epoch {self.epoch + 1}: training {list(opt.unfreeze_layers)} at '
                     f'{opt.unfreeze_lr_scale} x LR')
            self._wrap()

    def _device(self, name: str) -> torch.device:
        """``resolve_device(name)``; under DDP on CUDA without an index, this rank's GPU."""
        device = resolve_device(name)
        if device.type == 'cuda':
            if device.index is None:
                device = torch.device('cuda', self.local_rank)
            torch.cuda.set_device(device)
        return device

    def _build_model(self) -> SiamSA:
        cfg = self.config
        if cfg.init_checkpoint:
            model = load_model(cfg.init_checkpoint, variant=cfg.variant)
            # box_anchor, head_logit_weight and template_context_dim own no parameters: the
            # recipe's values apply.
            wanted = cfg.model_config()
            stored = model.config.backbone
            if stored != wanted.backbone and backbone_spec(wanted.backbone).extends == stored:
                model = grown_model(model, wanted.backbone)  # raises where it cannot grow
                self.log(f'init: {cfg.init_checkpoint} ({stored}) grown to {wanted.backbone}, '
                         'the new skip conv at zero')
            if dataclasses.replace(model.config, box_anchor=wanted.box_anchor,
                                   head_logit_weight=wanted.head_logit_weight,
                                   template_context_dim=wanted.template_context_dim) != wanted:
                raise ConfigError(f'init_checkpoint {cfg.init_checkpoint} holds another '
                                  f'architecture than {cfg.variant} width {cfg.width} '
                                  f'backbone {cfg.backbone}')
            model.config = wanted
            # Tracker settings a file records were validated for its weights, not for the ones
            # this run trains: its held-back validation runs without them, as its files record
            # none (siamsa set-defaults records settings after a check).
            if model.checkpoint_metadata.pop(TRACKER_DEFAULTS_KEY, None):
                self.log(f'init: {cfg.init_checkpoint} records tracker settings; this run '
                         'validates and saves without them (the release\'s)')
            # Keep the backbone's origin in the provenance of what this run writes.
            pretrained = model.checkpoint_metadata.get('provenance', {}).get('pretrained')
            if pretrained:
                model.checkpoint_metadata['pretrained'] = pretrained
            return model
        # Calibrated batch norms and near-zero heads: an untrained net fed 0..255 pixels would
        # otherwise start with overflowing boxes.
        model = build_random_model(cfg.model_config(), seed=cfg.seed,
                                   pretrained_backbone=cfg.pretrained_backbone)
        if cfg.pretrained_backbone:
            self.log('backbone: ImageNet weights from '
                     + model.checkpoint_metadata['pretrained']['backbone_weights'])
        return model

    def _sampler(self) -> PairSampler:
        cfg = self.config
        held_back = set(cfg.validation.videos)
        val_root = os.path.normpath(cfg.validation.root) if cfg.validation.root else None
        groups = []
        for source in cfg.sources:
            exclude = held_back if (source.kind in UAMT_LAYOUT_KINDS and val_root
                                    and os.path.normpath(source.root) == val_root) else ()
            groups.append(load_tracks(source, exclude))
        self.log('training data: ' + ', '.join(
            f'{s.kind}:{os.path.basename(s.root)} {len(g)} tracks'
            for s, g in zip(cfg.sources, groups)))
        return PairSampler(groups, [s.weight for s in cfg.sources], cfg.augment.negative,
                           cfg.seed)

    # -- state ----------------------------------------------------------------------------
    def checkpoint_path(self, epoch: int) -> str:
        """Model checkpoint written after ``epoch`` (1-based)."""
        return os.path.join(self.config.output_dir, f'epoch_{epoch:03d}.pt')

    def _save(self) -> None:
        cfg = self.config
        path = self.checkpoint_path(self.epoch)
        save_checkpoint(self.model, path, {
            'source_layout': 'trained', 'variant': cfg.variant, 'width': cfg.width,
            'epoch': self.epoch, 'step': self.step, 'seed': cfg.seed,
            'processes': self.world, 'training_config': cfg.to_dict(),
            'validation': self.history[-1].get('validation') if self.history else None,
            'pretrained': self.model.checkpoint_metadata.get('pretrained')})
        state = {'epoch': self.epoch, 'step': self.step, 'checkpoint': os.path.basename(path),
                 'optimizer': self.optimizer.state_dict(), 'history': self.history,
                 'model_config': self.model.config.to_dict(),
                 'torch_rng': torch.get_rng_state()}
        tmp = os.path.join(cfg.output_dir, STATE_FILE + '.tmp')
        torch.save(state, tmp)
        os.replace(tmp, os.path.join(cfg.output_dir, STATE_FILE))

    def _load_state(self) -> None:
        path = os.path.join(self.config.output_dir, STATE_FILE)
        if not os.path.isfile(path):
            raise ConfigError(f'--resume: no {STATE_FILE} in {self.config.output_dir}')
        try:
            state = torch.load(path, map_location='cpu', weights_only=True)
        except Exception as exc:  # torch raises many types for corrupt or truncated files
            raise ModelLoadError(f'--resume: cannot read {path}: {exc}') from None
        if state['model_config'] != self.model.config.to_dict():
            raise ConfigError(f'--resume: {path} was written for another model architecture')
        model = load_model(os.path.join(self.config.output_dir, state['checkpoint']))
        load_state_strict(self.model, model.state_dict(), release_names=False,
                          source=state['checkpoint'])
        self.optimizer.load_state_dict(state['optimizer'])
        self.epoch, self.step = int(state['epoch']), int(state['step'])
        self.history = list(state['history'])
        torch.set_rng_state(state['torch_rng'])
        if self.rank == 0:
            self._truncate_step_log()
        self.log(f'resumed after epoch {self.epoch} (step {self.step}) from {path}')

    def _truncate_step_log(self) -> None:
        """Drop step rows after the resumed step (a run stopped inside an epoch logged them)."""
        path = os.path.join(self.config.output_dir, 'steps.csv')
        if not os.path.isfile(path):
            return
        with open(path, newline='', encoding='utf-8') as handle:
            rows = [r for r in csv.DictReader(handle) if int(r['step']) <= self.step]
        with open(path, 'w', newline='', encoding='utf-8') as handle:
            writer = csv.DictWriter(handle, fieldnames=STEP_FIELDS)
            writer.writeheader()
            writer.writerows(rows)

    # -- loop -----------------------------------------------------------------------------
    def _autocast(self):
        if self.config.bf16:
            return torch.autocast(self.device.type, dtype=torch.bfloat16)
        return contextlib.nullcontext()

    def train_step(self, batch: Dict[str, torch.Tensor]) -> Dict[str, float]:
        """One optimiser step on a batch; returns the (process-averaged) losses and LR."""
        cfg = self.config
        lr = learning_rate(self.step, cfg)
        for group in self.optimizer.param_groups:
            group['lr'] = lr * group.get('lr_scale', 1.0)
        batch = {k: v.to(self.device, non_blocking=True) for k, v in batch.items()}
        cached = (self.cache.expecting(batch['pair_index'].tolist()) if self.cache is not None
                  else contextlib.nullcontext())
        with self._autocast(), cached:
            outputs = self.network(batch['template'], batch['search'])
        if self.cache is not None:
            self.cache.remember(batch)
        generator = torch.Generator().manual_seed(
            (cfg.seed * 1_000_003 + self.step) * 64 + self.rank)
        anchor_wh = batch['anchor_wh'] if self.model.config.box_anchor == 'previous' else None
        targets = build_targets(self.grid, outputs['shape'], batch['target'],
                                batch['negative'], cfg.loss, generator, anchor_wh)
        losses = compute_losses(outputs, targets, batch['target'], cfg.loss)
        self.optimizer.zero_grad(set_to_none=True)
        losses['total'].backward()
        grad_norm = nn.utils.clip_grad_norm_(self.trainable + self.unfreezable,
                                             cfg.optim.grad_clip)
        self.optimizer.step()
        names = ('total', 'cls1', 'cls2', 'cls3', 'l1', 'iou', 'shape') + (
            ('prior',) if 'prior' in losses else ())
        values = torch.stack([losses[n].detach().float() for n in names])
        if self.world > 1:
            dist.all_reduce(values)
            values /= self.world
        row = {n: float(v) for n, v in zip(names, values.cpu())}
        row.update(lr=lr, grad_norm=float(grad_norm))
        self.step += 1
        return row

    def _loader(self, epoch_index: int):
        cfg = self.config
        self.dataset.set_epoch(epoch_index)
        first = epoch_index * cfg.steps_per_epoch
        if cfg.pair_pool:
            sampler = PoolIndexSampler(pool_order(cfg.seed, epoch_index, cfg.pair_pool),
                                       cfg.steps_per_epoch, cfg.batch_size, self.rank,
                                       self.world)
            if self.cache is not None and self.cache.has(list(sampler)):
                return _CachedLoader(self.cache, sampler)
        else:
            sampler = StepIndexSampler(first, cfg.steps_per_epoch, cfg.batch_size, self.rank,
                                       self.world)
        return torch.utils.data.DataLoader(
            self.dataset, batch_size=cfg.batch_size // self.world, sampler=sampler,
            num_workers=cfg.num_workers, pin_memory=self.device.type == 'cuda',
            persistent_workers=False, drop_last=True)

    def run(self, stop_after_epoch: Optional[int] = None) -> List[Dict]:
        """Train every epoch not done yet (or up to ``stop_after_epoch``); returns the history.
        """
        cfg = self.config
        last = cfg.epochs if stop_after_epoch is None else min(stop_after_epoch, cfg.epochs)
        os.makedirs(cfg.output_dir, exist_ok=True)
        if self.rank == 0:
            with open(os.path.join(cfg.output_dir, 'config.json'), 'w', encoding='utf-8') as f:
                json.dump(cfg.to_dict(), f, indent=2)
        while self.epoch < last:
            self._run_epoch()
        return self.history

    def _run_epoch(self) -> None:
        cfg = self.config
        epoch_index = self.epoch
        self._apply_unfreeze()
        set_train_mode(self.model, self.frozen_now, cfg.optim.freeze_backbone_bn,
                       cfg.optim.frozen_modules)
        loader = self._loader(epoch_index)
        if cfg.progress and self.rank == 0:
            from tqdm import tqdm
            loader = tqdm(loader, desc=f'epoch {epoch_index + 1}/{cfg.epochs}', unit='step')
        rows = []
        steps_path = os.path.join(cfg.output_dir, 'steps.csv')
        log_file = None
        if self.rank == 0:
            new_file = not os.path.isfile(steps_path)
            log_file = open(steps_path, 'a', newline='', encoding='utf-8')
            writer = csv.DictWriter(log_file, fieldnames=STEP_FIELDS)
            if new_file:
                writer.writeheader()
        started = time.perf_counter()
        waited_from = started
        try:
            for batch in loader:
                tick = time.perf_counter()
                row = self.train_step(batch)
                done = time.perf_counter()
                row.update(step=self.step, epoch=epoch_index + 1, seconds=done - tick,
                           data_seconds=tick - waited_from)
                waited_from = done
                rows.append(row)
                if log_file is not None:
                    writer.writerow({k: row.get(k, '') for k in STEP_FIELDS})
                    log_file.flush()
                if not math.isfinite(row['total']):
                    raise FloatingPointError(f'loss is {row["total"]} at step {self.step}')
                if hasattr(loader, 'set_postfix'):
                    loader.set_postfix(loss=f'{row["total"]:.3f}', lr=f'{row["lr"]:.2e}')
        finally:
            if log_file is not None:
                log_file.close()
        self.epoch = epoch_index + 1
        summary = {'epoch': self.epoch, 'step': self.step,
                   'seconds': time.perf_counter() - started,
                   'loss': float(np.mean([r['total'] for r in rows])) if rows else None,
                   'lr_last': rows[-1]['lr'] if rows else None}
        if self.rank == 0:
            summary['validation'] = self.validate()
            self.history.append(summary)
            self._save()
            with open(os.path.join(cfg.output_dir, 'log.json'), 'w', encoding='utf-8') as f:
                json.dump({'config': cfg.to_dict(), 'epochs': self.history}, f, indent=2)
            val = summary['validation']
            self.log(f'epoch {self.epoch}: mean loss {summary["loss"]:.4f}, '
                     f'{summary["seconds"]:.1f} s' +
                     (f', validation AUC {val["auc"]:.3f}' if val else ''))
        else:
            self.history.append(summary)
        if self.world > 1:
            dist.barrier()

    def validate(self) -> Optional[Dict]:
        """OPE on the held-back sequences with the current weights; None if none configured."""
        from siamsa_core.runs.ope import run_ope
        from siamsa_core.tracking.tracker import SiamSATracker

        cfg = self.config.validation
        if not cfg.root or not cfg.videos:
            return None
        dataset = _TruncatedDataset(cfg.root, cfg.videos, cfg.max_frames)
        self.model.eval()
        out_dir = os.path.join(self.config.output_dir, 'val', f'epoch_{self.epoch:03d}')
        try:
            runs = run_ope(lambda: SiamSATracker(self.model), dataset, out_dir,
                           progress=False, log=None)
        finally:
            set_train_mode(self.model, self.frozen_now, self.config.optim.freeze_backbone_bn,
                           self.config.optim.frozen_modules)
        per_video = {}
        for name, run in runs.items():
            pred = np.loadtxt(run.result_file, delimiter=',', ndmin=2)
            per_video[name] = success_auc(dataset.video(name).gt_xywh, pred)
        return {'auc': float(np.mean(list(per_video.values()))), 'videos': per_video,
                'fps': float(np.mean([r.fps for r in runs.values()]))}

    def close(self) -> None:
        """Leave the process group (distributed runs) and give back the cached module."""
        if self.cache is not None:
            self.cache.close()
        if self.world > 1 and dist.is_initialized():
            dist.destroy_process_group()
