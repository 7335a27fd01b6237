"""Checkpoint loading, strict, for the authors' release layout and the project's own format.

The release names modules ``grader`` (SA-APN) and ``new`` (PSAN) and numbers the layers of its
``nn.Sequential`` blocks; :data:`RELEASE_NAME_TABLE` maps those names to this package's readable
module names in one place, so the rest of the code never sees them.

The project's own format is a ``torch.save`` of plain data (loadable with
``weights_only=True``, so no pickled code): the state dict in readable names plus the model
config and provenance as metadata, and optionally the tracker settings the model was validated
with (``tracker_defaults``).
"""

from __future__ import annotations

import dataclasses
import datetime
import hashlib
import os
from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional, Tuple, Union

import torch

# The bundled default model (weights/MODEL_CARD.md) and the variable that replaces it live in a
# torch-free module (the exported-graph path needs them too); re-exported here.
from siamsa_core.bundled import BUNDLED_WEIGHTS, DEFAULT_WEIGHTS_ENV, default_checkpoint  # noqa
from siamsa_core.config import (TRACKER_DEFAULTS_KEY, ModelConfig, check_tracker_defaults,
                                default_group_norm_groups, tracker_defaults_as_json)
from siamsa_core.errors import ConfigError, ModelLoadError
from siamsa_core.network.model import SiamSA
from siamsa_core.runtime import resolve_device

# Written into every checkpoint: the format's name, which is the module's path before 0.2.0.
FORMAT_NAME = 'siamsa_core.checkpoint'
FORMAT_VERSION = 1


def _release_name_table() -> List[Tuple[str, str]]:
    """Return ``(release prefix, internal prefix)`` pairs; a prefix may be a whole key."""
    pairs = []
    for k in range(1, 6):
        pairs += [(f'backbone.layer{k}.0.', f'backbone.layer{k}.conv.'),
                  (f'backbone.layer{k}.1.', f'backbone.layer{k}.bn.')]

    def se_blocks(release: str, internal: str, names: Mapping[int, str]) -> None:
        for index, name in names.items():
            pairs.extend([(f'{release}.conv{index}.0.', f'{internal}.{name}.conv.'),
                          (f'{release}.conv{index}.1.', f'{internal}.{name}.bn.')])

    def attention(release: str, internal: str, hw_name: str) -> None:
        pairs.extend([
            (f'{release}.SC_att_gen.gamma', f'{internal}.attention_map.gamma_unused'),
            (f'{release}.SC_att_gen.query_conv.', f'{internal}.attention_map.query.'),
            (f'{release}.SC_att_gen.key_conv.', f'{internal}.attention_map.key.'),
            (f'{release}.SC_att.gamma', f'{internal}.attention.gamma'),
            (f'{release}.SC_att.value_conv.', f'{internal}.attention.value.'),
            (f'{release}.HW_att.gamma', f'{internal}.{hw_name}.gamma'),
            (f'{release}.HW_att.query_conv.', f'{internal}.{hw_name}.query.'),
            (f'{release}.HW_att.key_conv.', f'{internal}.{hw_name}.key.'),
            (f'{release}.HW_att.value_conv.', f'{internal}.{hw_name}.value.'),
            (f'{release}.add.', f'{internal}.fusion.proj.'),
            (f'{release}.gamma1', f'{internal}.gamma_cross'),
            (f'{release}.gamma2', f'{internal}.gamma_fusion'),
        ])

    # SA-APN ('grader' in the release).
    se_blocks('grader', 'apn', {1: 'f4_corr_block', 2: 'search_f5_block',
                                3: 'template_f5_block', 4: 'f5_corr_block'})
    attention('grader', 'apn', 'spatial_attention_unused')
    pairs += [('grader.conv_shape.0.', 'apn.shape_tower.conv.'),
              ('grader.conv_shape.1.', 'apn.shape_tower.norm.'),
              ('grader.anchor.', 'apn.shape_out.')]
    # PSAN ('new' in the release).
    se_blocks('new', 'psan', {1: 'search_f5_block', 2: 'template_f5_block', 3: 'corr_block',
                              4: 'apn_block', 5: 'corr_self_block', 6: 'corr_cross_block',
                              7: 'apn_self_block'})
    attention('new', 'psan', 'spatial_attention')
    for tower, layers in (('cls', 2), ('loc', 4)):
        for i in range(layers):
            pairs += [(f'new.conv{tower}.{3 * i}.', f'psan.{tower}_tower.{i}.conv.'),
                      (f'new.conv{tower}.{3 * i + 1}.', f'psan.{tower}_tower.{i}.norm.')]
    pairs.append(('new.convloc.12.', 'psan.loc_out.'))
    pairs += [(f'new.cls{i}.', f'psan.cls{i}_out.') for i in (1, 2, 3)]
    return pairs


RELEASE_NAME_TABLE: Tuple[Tuple[str, str], ...] = tuple(_release_name_table())


def _rename(key: str, table: List[Tuple[str, str]]) -> Optional[str]:
    """Rename ``key`` by the longest matching prefix of ``table``; None if none matches."""
    best = None
    for old, new in table:
        if key.startswith(old) and (best is None or len(old) > len(best[0])):
            best = (old, new)
    if best is None:
        return None
    return best[1] + key[len(best[0]):]


def release_to_internal_name(key: str) -> Optional[str]:
    """Map a release checkpoint key to this package's key (None for an unknown key)."""
    return _rename(key, list(RELEASE_NAME_TABLE))


def internal_to_release_name(key: str) -> Optional[str]:
    """Map this package's key to the release checkpoint key (None for an unknown key)."""
    return _rename(key, [(new, old) for old, new in RELEASE_NAME_TABLE])


def to_release_state_dict(model: SiamSA) -> Dict[str, torch.Tensor]:
    """Return the model's state dict in the release's naming (what a released .pth holds)."""
    out = {}
    for key, value in model.state_dict().items():
        release_key = internal_to_release_name(key)
        if release_key is None:
            raise ModelLoadError(f'no release name for parameter {key!r}')
        out[release_key] = value
    return out


@dataclass
class CheckpointContents:
    """What a checkpoint file holds, after reading but before loading into a model.

    Attributes:
        layout: ``'release'`` (the authors' layout) or ``'siamsa'`` (this project's format).
        state_dict: tensors keyed in the release's naming (release layout) or this package's.
        model_config: the stored architecture (own format only).
        metadata: provenance and other stored metadata (own format only).
    """

    layout: str
    state_dict: Dict[str, torch.Tensor]
    model_config: Optional[ModelConfig] = None
    metadata: Dict[str, object] = field(default_factory=dict)


def file_sha256(path: str) -> str:
    """Return the hex SHA-256 of a file."""
    digest = hashlib.sha256()
    with open(path, 'rb') as handle:
        for block in iter(lambda: handle.read(1 << 20), b''):
            digest.update(block)
    return digest.hexdigest()


def _strip_module_prefix(state: Mapping[str, object]) -> Dict[str, object]:
    keys = list(state)
    if keys and all(k.startswith('module.') for k in keys):
        return {k[len('module.'):]: v for k, v in state.items()}
    return dict(state)


def read_checkpoint(path: str) -> CheckpointContents:
    """Read a checkpoint file of either layout without building a model.

    Accepts ``{'state_dict': ...}`` or a bare state dict, with or without a ``module.`` prefix
    (DataParallel), and the project's own format.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ModelLoadError(f'checkpoint not found: {path}')
    try:
        raw = torch.load(path, map_location='cpu', weights_only=True)
    except Exception as exc:  # torch raises many types for corrupt or unsafe files
        reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelLoadError(f'cannot read checkpoint {path}: {reason} '
                             '(not a PyTorch checkpoint, truncated, or it holds pickled code)'
                             ) from None
    if not isinstance(raw, dict):
        raise ModelLoadError(f'checkpoint {path} holds a {type(raw).__name__}, not a dict')
    if raw.get('format') == FORMAT_NAME:
        version = raw.get('format_version')
        if version != FORMAT_VERSION:
            raise ModelLoadError(f'checkpoint {path} has format version {version}; this '
                                 f'siamsa_core reads version {FORMAT_VERSION}')
        try:
            config = ModelConfig.from_dict(raw['model_config'])
        except (KeyError, TypeError, ConfigError) as exc:
            raise ModelLoadError(f'checkpoint {path} has an invalid model_config: {exc}') from None
        state = raw.get('state_dict')
        metadata = {k: v for k, v in raw.items() if k not in ('state_dict', 'model_config')}
        if TRACKER_DEFAULTS_KEY in metadata:
            try:
                metadata[TRACKER_DEFAULTS_KEY] = check_tracker_defaults(
                    metadata[TRACKER_DEFAULTS_KEY], f'checkpoint {path}')
            except ConfigError as exc:
                raise ModelLoadError(str(exc)) from None
        layout = 'siamsa'
    else:
        state = raw.get('state_dict', raw)
        config, metadata, layout = None, {}, 'release'
    if not isinstance(state, dict) or not state:
        raise ModelLoadError(f'checkpoint {path} holds no state dict')
    state = _strip_module_prefix(state)
    bad = sorted(k for k, v in state.items() if not isinstance(v, torch.Tensor))
    if bad:
        raise ModelLoadError(f'checkpoint {path}: entries that are not tensors: {bad[:10]}')
    return CheckpointContents(layout, state, config, metadata)


def infer_release_config(state: Mapping[str, torch.Tensor], variant: str,
                         group_norm_groups: Optional[int] = None) -> ModelConfig:
    """Infer the channel widths of a release-layout state dict from its tensor shapes.

    Scales come from the preset (the stored basis is checked against them on load); the GroupNorm
    group count cannot be read from shapes and follows :func:`default_group_norm_groups` unless
    given. Missing keys fall back to the full-size preset, so the strict check names them.
    """
    preset = ModelConfig.preset(variant)
    try:
        backbone = tuple(int(state[f'backbone.layer{k}.0.weight'].shape[0]) for k in range(1, 6))
        head = int(state['grader.conv1.0.weight'].shape[0])
        basis = state['grader.conv1.0.basis']
        kernel_size = int(basis.shape[-1])
        effective_size = int(round(basis.shape[0] ** 0.5))
    except (KeyError, IndexError):
        return preset
    groups = group_norm_groups or default_group_norm_groups(head)
    try:
        return ModelConfig(variant=variant, backbone_channels=backbone, head_channels=head,
                           group_norm_groups=groups, scales=preset.scales,
                           kernel_size=kernel_size, effective_size=effective_size)
    except ConfigError as exc:
        raise ModelLoadError(f'checkpoint shapes give an invalid architecture: {exc}') from None


def _describe(keys, limit: int = 20) -> str:
    keys = sorted(keys)
    text = ', '.join(keys[:limit])
    return text + (f' ... ({len(keys) - limit} more)' if len(keys) > limit else '')


def load_state_strict(model: SiamSA, state: Mapping[str, torch.Tensor],
                      release_names: bool, source: str = 'checkpoint') -> None:
    """Load ``state`` into ``model``; any missing, unexpected or mis-shaped tensor is an error.

    Errors name keys as the file names them. Stored SE bases must equal the recomputed ones.
    """
    expected = model.state_dict()
    mapped: Dict[str, torch.Tensor] = {}
    unexpected, file_name = [], {}
    for key, value in state.items():
        internal = release_to_internal_name(key) if release_names else key
        if internal is None or internal not in expected:
            unexpected.append(key)
            continue
        mapped[internal] = value
        file_name[internal] = key
    name_of = internal_to_release_name if release_names else (lambda k: k)
    missing = [name_of(k) or k for k in expected if k not in mapped]
    wrong_shape = [f'{file_name[k]} {tuple(v.shape)} (model expects {tuple(expected[k].shape)})'
                   for k, v in mapped.items() if v.shape != expected[k].shape]
    problems = []
    if missing:
        problems.append(f'missing keys: {_describe(missing)}')
    if unexpected:
        problems.append(f'unexpected keys: {_describe(unexpected)}')
    if wrong_shape:
        problems.append(f'wrong shapes: {_describe(wrong_shape)}')
    if problems:
        raise ModelLoadError(f'{source} does not match the {model.config.variant} model '
                             f'(widths {model.config.backbone_channels}, head '
                             f'{model.config.head_channels}): ' + '; '.join(problems))
    for key, value in mapped.items():
        if key.endswith('.basis'):
            recomputed = expected[key]
            if not torch.allclose(value.float(), recomputed, rtol=1e-5, atol=1e-6):
                diff = (value.float() - recomputed).abs().max().item()
                raise ModelLoadError(
                    f'{source}: stored SE basis {file_name[key]} differs from the basis '
                    f'recomputed for scales {model.config.scales} (max diff {diff:.3g}); the '
                    'checkpoint was made with another scale list or kernel size')
    _check_finite(mapped, file_name, source)
    model.load_state_dict(mapped, strict=True)


def _check_finite(state: Mapping[str, torch.Tensor], file_name: Mapping[str, str],
                  source: str) -> None:
    """Refuse NaN / inf in floating-point tensors: they make every score NaN at run time."""
    bad = [file_name.get(k, k) for k, v in state.items()
           if v.is_floating_point() and not bool(torch.isfinite(v).all())]
    if bad:
        raise ModelLoadError(f'{source} has non-finite (NaN / inf) values in: {_describe(bad)}')


def load_model(path: str, variant: Optional[str] = None,
               device: Union[str, torch.device, None] = 'cpu',
               group_norm_groups: Optional[int] = None) -> SiamSA:
    """Load a SiamSA model from a checkpoint, strictly, in eval mode.

    Args:
        path: a released ``model.pth`` (``{'state_dict': ...}`` or bare, ``module.`` prefix or
            not) or a checkpoint in this project's format.
        variant: ``'iros22'`` or ``'tii22'``. Required for release checkpoints, whose layout is
            the same for both variants; for own-format checkpoints it must match the stored one
            if given.
        device: ``'cpu'`` (default), ``'cuda'``, ``'cuda:N'`` or ``'auto'``.
        group_norm_groups: GroupNorm groups of a width-reduced release checkpoint, if it does
            not follow :func:`siamsa_core.config.default_group_norm_groups`.
    """
    target = resolve_device(device)
    contents = read_checkpoint(path)
    if contents.layout == 'siamsa':
        config = contents.model_config
        if variant is not None and variant != config.variant:
            raise ModelLoadError(f'checkpoint {path} is a {config.variant} model, but variant '
                                 f'{variant!r} was requested')
    else:
        if variant is None:
            raise ConfigError(f'{path} is in the release layout, which is the same for both '
                              "variants: pass variant='iros22' or variant='tii22'")
        config = infer_release_config(contents.state_dict, variant, group_norm_groups)
    model = SiamSA(config)
    load_state_strict(model, contents.state_dict, release_names=contents.layout == 'release',
                      source=f'checkpoint {path}')
    model.checkpoint_metadata = dict(contents.metadata)
    return model.to(target).eval()


def save_checkpoint(model: SiamSA, path: str, provenance: Optional[Mapping] = None,
                    tracker_defaults: Optional[Mapping[str, Any]] = None) -> None:
    """Write ``model`` in the project's format, with its config and provenance as metadata.

    Args:
        tracker_defaults: tracker settings the model was validated with
            (:func:`siamsa_core.config.check_tracker_defaults`; every tracker that runs the
            file uses them unless its caller sets them); None / empty: none recorded.
    """
    from siamsa_core._version import __version__

    info = {'siamsa_core_version': __version__,
            'created_utc': datetime.datetime.now(datetime.timezone.utc).isoformat(
                timespec='seconds')}
    info.update(provenance or {})
    payload = {
        'format': FORMAT_NAME,
        'format_version': FORMAT_VERSION,
        'model_config': model.config.to_dict(),
        'provenance': info,
        'state_dict': {k: v.detach().cpu().clone() for k, v in model.state_dict().items()},
    }
    if tracker_defaults:
        payload[TRACKER_DEFAULTS_KEY] = tracker_defaults_as_json(
            check_tracker_defaults(tracker_defaults, path))
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    torch.save(payload, path)


def save_derived_checkpoint(model: SiamSA, path: str, note_key: str, note: str,
                            tracker_defaults: Optional[Mapping[str, Any]] = None,
                            **config_changes) -> SiamSA:
    """Write ``model`` with some of its config's parameter-free fields changed.

    For copies that keep the weights of a loaded checkpoint (or their average) and change
    only how they are used, such as ``head_logit_weight``: the new config is validated, the
    loaded file's provenance is kept and ``note_key: note`` is added to it.

    Args:
        model: a model from :func:`load_model` (its ``checkpoint_metadata`` gives the
            provenance).
        path: output file.
        note_key: provenance key saying what was derived (e.g. ``'averaged_from'``).
        note: its value.
        tracker_defaults: tracker settings to record instead of the loaded file's (which
            are kept when None; ``{}`` records none).
        config_changes: :class:`ModelConfig` fields to replace.

    Returns:
        ``model``, with the new config.

    Raises:
        ConfigError: a changed field is invalid for this model.
    """
    import dataclasses

    model.config = dataclasses.replace(model.config, **config_changes)
    provenance = dict(model.checkpoint_metadata.get('provenance', {}))
    provenance[note_key] = note
    save_checkpoint(model, path, provenance, tracker_defaults if tracker_defaults is not None
                    else model.checkpoint_metadata.get(TRACKER_DEFAULTS_KEY))
    return model


def convert_release_checkpoint(source: str, destination: str, variant: str,
                               group_norm_groups: Optional[int] = None,
                               note: Optional[str] = None) -> SiamSA:
    """Convert a released checkpoint to the project's format (validating it strictly)."""
    model = load_model(source, variant=variant, group_norm_groups=group_norm_groups)
    provenance = {'source_file': os.path.basename(source),
                  'source_sha256': file_sha256(source),
                  'source_layout': 'release',
                  'variant': variant}
    if note:
        provenance['note'] = note
    save_checkpoint(model, destination, provenance)
    return model


def grown_model(model: SiamSA, backbone: str) -> SiamSA:
    """A copy of ``model`` with backbone ``backbone``, which extends ``model``'s backbone.

    Every tensor of ``model`` loads strictly into the new network (an unexpected or mis-shaped
    one is an error); the tensors the new backbone adds (its new skip conv) keep their zero
    start, so the grown model computes exactly what ``model`` does until it is trained.

    Raises:
        ModelLoadError: ``backbone`` does not extend ``model``'s backbone.
    """
    from siamsa_core.config import backbone_spec

    if backbone_spec(backbone).extends != model.config.backbone:
        raise ModelLoadError(f'backbone {backbone} does not extend {model.config.backbone}')
    grown = SiamSA(dataclasses.replace(model.config, backbone=backbone))
    state = dict(model.state_dict())
    added = {k: v for k, v in grown.state_dict().items() if k not in state}
    load_state_strict(grown, {**state, **added}, release_names=False, source='grown checkpoint')
    grown.checkpoint_metadata = dict(model.checkpoint_metadata)
    return grown.train(model.training)
