"""Typed configuration of the SiamSA network and tracker, with the released presets.

Variants are presets of one config (never copied code): ``iros22`` is the seed paper's model,
``tii22`` its journal version with spatial (HW) attention in the PSAN head. A width multiplier
derives width-reduced models from either preset.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import Enum
from typing import Any, Dict, Mapping, Optional, Tuple

from siamsa_core.errors import ConfigError
from siamsa_core import geometry

VARIANTS = ('iros22', 'tii22')
# Width multiplier of the seeded UNTRAINED model (``--random-weights``, node parameter
# ``random_width``): small, so a pipeline check runs fast; its boxes mean nothing at any width.
RANDOM_MODEL_WIDTH = 0.25
# The numeric precisions each inference backend runs (siamsa_core.tracking.backend,
# siamsa_core.deploy.runtimes); CLI options and node parameters take their choices from here.
BACKEND_PRECISIONS = {'torch': ('fp32', 'bf16'), 'onnx': ('fp32', 'int8'),
                      'openvino': ('fp32', 'bf16', 'int8')}
# 'auto' (backend and precision): the fastest measured choice on this machine (OpenVINO bf16
# where OpenVINO is installed and the CPU runs bf16 natively; siamsa_core.deploy.builder).
AUTO_BACKEND = 'auto'
# The trackers a node / run-ope / track can run: a SiamSA model, or the training-free
# correlation tracker (siamsa_core.tracking.correlation), whose frozen features run in one
# of XCORR_RUNTIMES (siamsa_core.network.frozen; 'auto': OpenVINO, else ONNX Runtime).
TRACKER_KINDS = ('siamsa', 'xcorr')
XCORR_RUNTIMES = ('auto', 'openvino', 'onnx', 'torch')
AUTO_PRECISION = 'auto'
# Every precision some backend runs (the CLI's choices), and with 'auto' (the node's).
RUNTIME_PRECISIONS = tuple(dict.fromkeys(p for ps in BACKEND_PRECISIONS.values() for p in ps))
PRECISION_CHOICES = (AUTO_PRECISION,) + RUNTIME_PRECISIONS
BACKEND_CHOICES = (AUTO_BACKEND,) + tuple(BACKEND_PRECISIONS)

# AlexNet channel plan of the release (conv1..conv5 outputs) at width 1.
_FULL_BACKBONE_CHANNELS = (96, 256, 384, 384, 256)
_FULL_HEAD_CHANNELS = 256
# Scales of the scale-equivariant convolutions as released.
_RELEASE_SCALES = (0.833, 1.0, 1.2)
# Score-fusion weights (w1, w2, w3) of the released tracker configs.
_SCORE_WEIGHTS = {'iros22': (1.7, 1.26, 0.9), 'tii22': (1.8, 1.3, 1.1)}


def backbone_spec(name: str) -> Any:
    """The registry entry of backbone ``name`` (:data:`siamsa_core.network.backbone.BACKBONES`).
    """
    from siamsa_core.network.backbone import BACKBONES

    if name not in BACKBONES:
        raise ConfigError(f'unknown backbone {name!r}; expected one of {tuple(BACKBONES)}')
    return BACKBONES[name]


def _check_variant(variant: str) -> str:
    if variant not in VARIANTS:
        raise ConfigError(f'unknown SiamSA variant {variant!r}; expected one of {VARIANTS}')
    return variant


def require_finite_non_negative(config: Any, names: Tuple[str, ...] = ()) -> None:
    """Raise :class:`ConfigError` unless every field of the dataclass ``config`` (or only
    ``names``) is a finite number >= 0; the configs then add their own stricter bounds."""
    for name in names or tuple(f.name for f in dataclasses.fields(config)):
        value = getattr(config, name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ConfigError(f'{name} must be a finite non-negative number, got {value!r}')


def default_group_norm_groups(head_channels: int) -> int:
    """Return the GroupNorm group count used for a head width.

    The release uses 32 groups at 256 channels and its width-reduced reference model 16 groups at
    64 channels; ``min(32, C // 4)`` gives both and keeps at least four channels per group.
    """
    return max(1, min(32, head_channels // 4))


# What ``loc`` is decoded against (:attr:`ModelConfig.box_anchor`); ``'apn'`` is the release.
BOX_ANCHORS = ('apn', 'previous')

# Where the tracker's box scale comes from (:attr:`TrackerConfig.size_source`); ``'network'``
# is the release.
SIZE_SOURCES = ('network', 'flow')

# The release's backbone (AlexNet-BN): :attr:`ModelConfig.backbone`'s default, and what a
# checkpoint or graph that names no backbone was built with.
RELEASE_BACKBONE = 'alexnet'


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of a SiamSA network.

    Attributes:
        variant: ``'iros22'`` (scale-channel attention only) or ``'tii22'`` (adds HW attention).
        backbone: a name in :data:`siamsa_core.network.backbone.BACKBONES`: ``'alexnet'`` (the
            release) or a pretrained EfficientNet-Lite0 cut (``'efficientnet_lite0'``,
            ``'efficientnet_lite0_s4'``).
        backbone_channels: the backbone's channel counts, as its registry entry names them:
            AlexNet layer1..layer5 (layer4 gives ``f4``, layer5 ``f5``); for EfficientNet the
            neck's ``f4`` and ``f5`` channels.
        head_channels: channels of the SA-APN and PSAN feature maps (``Cr`` in the spec).
        group_norm_groups: groups of the GroupNorm layers in the classification and regression
            towers.
        scales: scales of the scale-equivariant convolutions (``S = len(scales)``).
        kernel_size: spatial size of the SE convolution kernels.
        effective_size: effective size of the Hermite-Gaussian basis (``F = effective_size**2``).
        correlation_prior: add the two-parameter normalised-correlation prior of ``f4`` to the
            foreground logits (:class:`siamsa_core.network.model.CorrelationPrior`); False for
            the release. Written to checkpoints only when True, so older files stay as they were.
        head_logit_weight: (with ``correlation_prior``) weight of the trained classification
            heads' evidence next to the prior: ``cls1`` / ``cls2`` foreground probability
            ``sigmoid(w (fg - bg) + prior)`` and ``cls3`` times ``w``. Training uses 1; a
            smaller value, chosen on held-back training videos, leans on the generic prior.
        box_anchor: what the ``loc`` offsets are relative to. ``'apn'`` (the release): the
            SA-APN anchors decoded from ``shape``. ``'previous'``: the tracker's previous box,
            in search-crop px, centred on every cell; ``shape`` is still computed (and trained)
            but not used for boxes. Regressing a change of the previous box instead of an
            absolute shape keeps the training set's shape prior (mostly tall people) out of the
            boxes. Written to checkpoints only when not ``'apn'``.
        template_context_dim: how far the template crop's pixels outside the target box are
            moved to the crop's mean colour before the network sees them (not in the release;
            0 = off; 0 <= value < 1), in training and by the tracker alike
            (:func:`siamsa_core.tracking.crop.dim_outside_box`): the template then shows which
            part of its context square is the target, which it otherwise shows only through
            the crop's geometry. Owns no parameters. Written to checkpoints only when not 0.
    """

    variant: str = 'iros22'
    backbone_channels: Tuple[int, ...] = _FULL_BACKBONE_CHANNELS
    head_channels: int = _FULL_HEAD_CHANNELS
    group_norm_groups: int = 32
    scales: Tuple[float, ...] = _RELEASE_SCALES
    kernel_size: int = 3
    effective_size: int = 3
    backbone: str = RELEASE_BACKBONE
    correlation_prior: bool = False
    head_logit_weight: float = 1.0
    box_anchor: str = 'apn'
    template_context_dim: float = 0.0

    def __post_init__(self) -> None:
        _check_variant(self.variant)
        if self.box_anchor not in BOX_ANCHORS:
            raise ConfigError(f'box_anchor must be one of {BOX_ANCHORS}, got '
                              f'{self.box_anchor!r}')
        if not (isinstance(self.template_context_dim, (int, float))
                and 0.0 <= self.template_context_dim < 1.0):
            raise ConfigError(f'template_context_dim must be in [0, 1), got '
                              f'{self.template_context_dim!r}')
        object.__setattr__(self, 'template_context_dim', float(self.template_context_dim))
        spec = backbone_spec(self.backbone)
        channels = tuple(int(c) for c in self.backbone_channels)
        object.__setattr__(self, 'backbone_channels', channels)
        object.__setattr__(self, 'scales', tuple(float(s) for s in self.scales))
        count = len(spec.channel_names)
        if len(self.backbone_channels) != count or min(self.backbone_channels) < 1:
            raise ConfigError(
                f'backbone_channels of {self.backbone} must be {count} positive ints '
                f'({", ".join(spec.channel_names)}), got {self.backbone_channels}')
        if self.head_channels < 1:
            raise ConfigError(f'head_channels must be positive, got {self.head_channels}')
        groups = self.group_norm_groups
        if groups < 1 or self.head_channels % groups:
            raise ConfigError(
                f'group_norm_groups={groups} does not divide head_channels={self.head_channels}')
        if not isinstance(self.correlation_prior, bool):
            raise ConfigError(
                f'correlation_prior must be true or false, got {self.correlation_prior!r}')
        weight = self.head_logit_weight
        if not (isinstance(weight, (int, float)) and math.isfinite(weight) and 0 <= weight <= 1):
            raise ConfigError(f'head_logit_weight must be in [0, 1], got {weight!r}')
        if weight != 1.0 and not self.correlation_prior:
            raise ConfigError('head_logit_weight other than 1 needs correlation_prior')
        object.__setattr__(self, 'head_logit_weight', float(weight))
        if not self.scales or any(not math.isfinite(s) or s <= 0 for s in self.scales):
            raise ConfigError(f'scales must be positive finite numbers, got {self.scales}')
        if self.kernel_size < 1 or self.kernel_size % 2 == 0:
            raise ConfigError(f'kernel_size must be odd and positive, got {self.kernel_size}')
        if not 1 <= self.effective_size <= self.kernel_size:
            raise ConfigError(
                f'effective_size must be in [1, kernel_size], got {self.effective_size}')

    @property
    def f4_channels(self) -> int:
        """Channels of the backbone's ``f4`` output (the SA-APN f4 correlation)."""
        return self.backbone_channels[-2]

    @property
    def f5_channels(self) -> int:
        """Channels of the backbone's ``f5`` output (both heads' template and search branch)."""
        return self.backbone_channels[-1]

    @property
    def spatial_attention(self) -> bool:
        """Whether the PSAN head applies the HW (spatial) attention step (tii22 only)."""
        return self.variant == 'tii22'

    @property
    def num_scales(self) -> int:
        """Number of scales ``S`` on the scale axis of the SE feature maps."""
        return len(self.scales)

    @property
    def num_basis_functions(self) -> int:
        """Number ``F`` of Hermite-Gaussian basis functions per SE kernel."""
        return self.effective_size ** 2

    @classmethod
    def preset(cls, variant: str, width: float = 1.0, backbone: str = RELEASE_BACKBONE
               ) -> 'ModelConfig':
        """Build the released architecture of ``variant``, optionally width-reduced.

        Args:
            variant: ``'iros22'`` or ``'tii22'``.
            width: multiplier of every channel count (truncated to int, as the release does for
                the backbone); 1.0 gives the paper-size model.
            backbone: a registered backbone name; the EfficientNet ones get a neck as wide as
                the heads (``f4`` and ``f5`` of ``int(256 * width)`` channels).
        """
        _check_variant(variant)
        spec = backbone_spec(backbone)
        if not (isinstance(width, (int, float)) and math.isfinite(width) and width > 0):
            raise ConfigError(f'width must be a positive number, got {width!r}')
        head = int(_FULL_HEAD_CHANNELS * width)
        if spec.name == RELEASE_BACKBONE:
            channels = tuple(int(c * width) for c in _FULL_BACKBONE_CHANNELS)
        else:
            channels = (head,) * len(spec.channel_names)
        if min(channels) < 1 or head < 4:
            raise ConfigError(f'width {width} leaves a layer without channels')
        return cls(variant=variant, backbone_channels=channels, head_channels=head,
                   group_norm_groups=default_group_norm_groups(head), backbone=spec.name)

    def to_dict(self) -> dict:
        """Return the config as JSON-compatible plain data (for checkpoint metadata)."""
        data = dataclasses.asdict(self)
        data['backbone_channels'] = list(self.backbone_channels)
        data['scales'] = list(self.scales)
        if not self.correlation_prior:
            del data['correlation_prior']
            del data['head_logit_weight']
        if self.box_anchor == 'apn':
            del data['box_anchor']
        if not self.template_context_dim:
            del data['template_context_dim']
        return data

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> 'ModelConfig':
        """Rebuild a config written by :meth:`to_dict`; unknown keys are an error."""
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(f'unknown model config keys: {unknown}')
        values = dict(data)
        for key in ('backbone_channels', 'scales'):
            if key in values:
                values[key] = tuple(values[key])
        return cls(**values)


class TrackStatus(str, Enum):
    """Tracking status reported with every box (the box itself is never changed by it)."""

    TRACKING = 'tracking'
    LOW_CONFIDENCE = 'low_confidence'
    LOST = 'lost'
    # The frame on which a lost target was found again by the wide search and verified
    # (TrackerConfig.reacquire_score); the box is a new one, not a continuation.
    REACQUIRED = 'reacquired'


@dataclass(frozen=True)
class TrackerConfig:
    """Hyper-parameters of the SiamSA tracker (section 7 of the spec).

    Attributes:
        exemplar_size: side of the template crop, px.
        instance_size: side of the search-region crop, px.
        context_amount: context margin added around the target when cropping, fraction of
            ``w + h``.
        stride: stride of the score map on the search crop, px.
        penalty_k: strength of the scale / aspect-ratio change penalty.
        window_influence: weight of the cosine window in the final score.
        lr: size-update rate as released (multiplied by penalty * score of the chosen anchor).
        score_weights: weights ``(w1, w2, w3)`` of ``cls1``, ``cls2`` and ``cls3`` in the score.
        clamp_lr: clamp the size-update rate to [0, 1]. Off by default: the release lets it
            leave that range (``cls3`` is a raw logit), and an exact reproduction must too.
        min_size_px: smallest box side after clipping, px.
        low_confidence_score: a score below this makes the status ``low_confidence``.
        lost_score: a score below this for ``lost_patience`` consecutive frames makes the status
            ``lost``.
        lost_patience: consecutive frames below ``lost_score`` before the status is ``lost``.
        size_rate_gain: approach-aware size update (not in the release; 0 = off, the release's
            update bit for bit). The size is predicted one frame ahead by its growth rate
            (log size per frame, a running mean with this gain of the growth the tracker
            measured) before the search crop, the penalty and the size update use it. The
            release's size update alone follows a steadily growing target with a lag (its
            regression moves only part of the way from the current size, and ``lr`` smooths
            that again); with the predicted size the lag of a steady approach goes to zero.
        max_size_rate: bound of that growth rate, log size per frame (0.2: 22 % per frame).
        size_source: where the box's scale ``sqrt(w h)`` comes from (not in the release; one
            of :data:`SIZE_SOURCES`). ``'network'``: the release's size update. ``'flow'``: the
            previous scale times the target's own image expansion, measured by optical flow
            inside the box (:mod:`siamsa_core.tracking.flow_scale`), whenever that measurement
            succeeds and the score is at least ``low_confidence_score``; the network's update
            otherwise, and for the aspect ratio always. For rigid targets on an approach: the
            flow has no learnt size prior, so the range from the box does not inherit the
            model's size bias; it costs about 2-5 ms per frame.
        flow_turn_frames: memory of the target's foreshortening, frames (``'flow'`` only; 0 =
            off: the box's scale is the flow's area scale). A card that turns away by ``t``
            shrinks along one axis only (its area by ``cos t``), so from its area alone the
            range reads ``1 / sqrt(cos t)`` too far (10 % at 35 degrees). The tracker composes
            the flow's maps since init (``TrackerState.flow_shape``) and scales the box by the
            growth of their larger singular value, the scale of the unforeshortened side. A
            map whose own anisotropy ``ln(s1 / s2)`` exceeds 0.1 (a turn of more than about
            8 degrees in one frame at 35 degrees) changes the scale but not the shape; the
            shape's anisotropy is bounded by ``max_flow_turn`` and decays by ``exp(-1 /
            flow_turn_frames)`` per frame, so that the noise of the composed maps cannot
            build up over a long hold.
        max_flow_turn: bound of that anisotropy ``ln(s1 / s2)`` of the shape (0.3: a turn of
            42 degrees; the box then at most ``exp(0.15) = 1.16`` times the area's).
        aspect_rate: share of each size update that may change the box's aspect ratio (not in
            the release; 1 = the release's independent ``w`` / ``h`` update, bit for bit; 0 =
            the init box's aspect ratio is kept and only the scale ``sqrt(w h)`` follows the
            regression). For rigid objects whose aspect barely changes, a regression head
            that learned the training set's shapes then cannot reshape the box.
        size_calibration: share of the network's own size bias on this target that is taken
            out of every later box (not in the release; 0 = off, the release bit for bit). At
            init the tracker runs one search step on the init frame around the init box, where
            the true size is known, and keeps ``log(regressed / true)`` of ``w`` and ``h``
            (``TrackerState.size_bias_log``); each step divides the regressed sizes by ``exp``
            of this share of it, before the penalty and the size update. A regression that
            reads a target too tall every frame otherwise compounds that error through the
            size update until the box holds the background. Costs one search step at init.
        size_calibration_fade: the correction falls off as the box's scale ``sqrt(w h)``
            leaves the init scale: it is multiplied by ``exp(-|ln(scale / init scale)| /
            fade)`` (0.7: half at 1.6x, a fifth at 3x), since the bias measured on the init
            view says less about a much nearer or farther one. Positive.
        template_update_rate: online template adaptation (not in the release; 0 = off, the
            release's fixed template bit for bit). Every ``template_update_every`` frames whose
            status is ``tracking`` and whose score is at least ``template_update_score``, the
            tracker encodes the target again at its new box and tracks with
            ``(1 - rate) * init features + rate * new features`` (each of the network's template
            outputs blended). The init template keeps the weight ``1 - rate``, so a wrong box can
            pull the template at most that far from the target the user gave. In [0, 1].
        template_update_score: the least score of a frame whose box updates the template.
        template_update_every: frames between template updates (each costs one template
            forward); >= 1.
        max_jump: the box is taken as wrong (status ``lost``, the box stays where it was) when
            its centre moves by more than this many box sides ``sqrt(w h)`` of the previous
            box in one frame (not in the release; 0 = off). A Siamese tracker that slides to a
            similar object or the background does so in a jump with a high score, which the
            score alone does not see.
        max_scale_jump: the same for a change of the box's scale ``|ln(s / s_prev)|`` in one
            frame beyond this (0 = off); with ``size_rate_gain`` the previous scale is the
            predicted one.
        cue_patience: consecutive frames ``max_jump``, ``max_scale_jump`` or
            ``appearance_ratio`` must find the box wrong before the status is ``lost``; on the
            frames before, the box is held where it was and the status is
            ``low_confidence`` (a single frame of blur or a passing occluder does not start a
            search); >= 1 (1: ``lost`` at once).
        reacquire_score: re-acquisition (not in the release; 0 = off, ``lost`` is the score
            rule's and ends when the score recovers). When positive, ``lost`` holds until the
            target is found again: each lost frame searches around the box at its loss and in
            one more window of a grid over the whole image (a window per frame, in turn), at
            the size the target had at its loss, and re-locks when a candidate scores at least
            this, with a regressed scale within ``reacquire_size_tolerance`` of that size,
            ``reacquire_frames`` frames in a row at the same place; that frame's status is
            ``reacquired``.
        reacquire_size_tolerance: ``|ln(candidate scale / scale at loss)|`` a candidate may
            have, ln.
        reacquire_frames: consecutive frames a candidate must pass the verifier.
        reacquire_scale_step: the verifier's scale test, ln (0 = off): a candidate must not
            score higher in searches around it at the size at the loss times ``exp(-step)``
            and ``exp(+step)`` (a similar object at another range scores best at its own
            size; the network's regressed size follows a size change only part of the way).
            Two more network steps on a frame with a candidate.
        reacquire_scale_margin: how much higher (score units) a probe of the scale test
            must score to refuse the candidate (0: any higher). The score is nearly the same
            over a scale step (the scale-equivariant network), so the probe one step smaller
            often wins by a hundredth on the target itself.
        reacquire_max_growth: a candidate that scores higher at the larger size grows the
            searched size by half a step (the target grew while lost: the vehicle drifts on),
            up to this, ln, over the size at the loss (0: never).
        reacquire_growth_step: a candidate that scores at least ``reacquire_score`` with a
            regressed scale larger than the searched one by more than
            ``reacquire_size_tolerance`` is the target grown while lost (the vehicle flies on;
            the network's regression follows a size change only part of the way): the search
            moves to it and its size grows towards the regressed one by at most this, ln, per
            frame, up to ``reacquire_max_growth`` over the size at the loss; it re-locks once a
            search at the grown size passes the verifier. 0: such a candidate is refused.
        reacquire_growth_rounds: growths of ``reacquire_growth_step`` per lost frame: after a
            growth the search is repeated at once around the candidate at the grown size (one
            network step and one template forward more each), up to this many growths in the
            frame, so that a target that grew by several steps while hidden re-locks on the
            frame it reappears instead of a step a frame; >= 1 (1: one growth a frame, the
            grown size searched on the next).
        reacquire_wide_scales: sizes the wide search's grid passes cycle over: the size
            searched for, then sizes up to ``reacquire_max_growth`` over the size at the loss
            in equal steps (the target may have grown while lost: an open-loop approach flies
            on); >= 1 (1: the size searched for only).
        reacquire_windows: windows of the wide search's grid searched per lost frame (in
            turn, after the search around the loss); >= 1. Each is one network step more.
        appearance_ratio: the appearance cue (0 = off): the cosine similarity of the backbone
            template features (the first part of the backend's) at the box to the init's, on
            every tracked frame (one template forward more per frame). Its reference is its
            mean over the first ``appearance_frames`` tracked frames; a frame below this times
            the reference is ``lost`` (the box stays, as for ``max_jump``), and with
            re-acquisition a candidate below it is refused. A Siamese score stays high on an
            occluder or a look-alike that has taken the box's place; the look does not.
        appearance_frames: tracked frames after the init that set the appearance reference
            (the cue decides nothing before); >= 1.
        reacquire_rescale: with ``size_source='flow'``, the re-locked box's size is the last
            trusted box's times the flow's scale from that frame to the re-lock frame (when it
            measures one within ``reacquire_max_growth``), instead of the size searched for:
            the vehicle coasts on while lost, so the target has grown since (stress profile,
            selection seeds: re-locked boxes 8 to 20 % small before, a range that long for the
            rest of the approach). False: the size searched for.
    """

    exemplar_size: int = geometry.EXEMPLAR_SIZE
    instance_size: int = geometry.INSTANCE_SIZE
    context_amount: float = geometry.CONTEXT_AMOUNT
    stride: int = geometry.STRIDE
    penalty_k: float = 0.079
    window_influence: float = 0.44
    lr: float = 0.31
    score_weights: Tuple[float, float, float] = _SCORE_WEIGHTS['iros22']
    clamp_lr: bool = False
    min_size_px: float = 10.0
    low_confidence_score: float = 0.3
    lost_score: float = 0.15
    lost_patience: int = 3
    size_rate_gain: float = 0.0
    max_size_rate: float = 0.2
    aspect_rate: float = 1.0
    size_source: str = 'network'
    flow_turn_frames: float = 100.0
    max_flow_turn: float = 0.3
    size_calibration: float = 0.0
    size_calibration_fade: float = 0.7
    template_update_rate: float = 0.0
    template_update_score: float = 0.8
    template_update_every: int = 5
    max_jump: float = 0.0
    max_scale_jump: float = 0.0
    cue_patience: int = 1
    reacquire_score: float = 0.0
    reacquire_size_tolerance: float = 0.1
    reacquire_frames: int = 2
    reacquire_scale_step: float = 0.5
    reacquire_scale_margin: float = 0.0
    reacquire_max_growth: float = 0.7
    reacquire_growth_step: float = 0.0
    reacquire_growth_rounds: int = 1
    reacquire_wide_scales: int = 1
    reacquire_windows: int = 1
    appearance_ratio: float = 0.0
    appearance_frames: int = 5
    reacquire_rescale: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, 'score_weights', tuple(float(w) for w in self.score_weights))
        if len(self.score_weights) != 3:
            raise ConfigError(f'score_weights needs 3 values, got {self.score_weights}')
        if self.exemplar_size < 1 or self.instance_size <= self.exemplar_size:
            raise ConfigError('instance_size must exceed exemplar_size, both positive')
        if self.stride < 1 or (self.instance_size - self.exemplar_size) % self.stride:
            raise ConfigError('instance_size - exemplar_size must be a multiple of stride')
        for name in ('size_rate_gain', 'aspect_rate', 'size_calibration',
                     'template_update_rate'):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ConfigError(f'{name} must be in [0, 1], got {getattr(self, name)}')
        require_finite_non_negative(self, ('context_amount', 'penalty_k', 'lr', 'min_size_px',
                                           'max_size_rate', 'flow_turn_frames',
                                           'max_flow_turn', 'max_jump', 'max_scale_jump',
                                           'reacquire_score', 'reacquire_size_tolerance',
                                           'reacquire_scale_step', 'reacquire_scale_margin',
                                           'reacquire_max_growth',
                                           'reacquire_growth_step', 'appearance_ratio'))
        if self.reacquire_growth_rounds < 1:
            raise ConfigError(f'reacquire_growth_rounds must be >= 1, got '
                              f'{self.reacquire_growth_rounds}')
        if self.reacquire_windows < 1:
            raise ConfigError(f'reacquire_windows must be >= 1, got {self.reacquire_windows}')
        if self.reacquire_wide_scales < 1:
            raise ConfigError(f'reacquire_wide_scales must be >= 1, got '
                              f'{self.reacquire_wide_scales}')
        if self.cue_patience < 1:
            raise ConfigError(f'cue_patience must be >= 1, got {self.cue_patience}')
        if self.appearance_frames < 1:
            raise ConfigError(f'appearance_frames must be >= 1, got {self.appearance_frames}')
        if self.reacquire_frames < 1:
            raise ConfigError(f'reacquire_frames must be >= 1, got {self.reacquire_frames}')
        if not self.size_calibration_fade > 0:
            raise ConfigError(f'size_calibration_fade must be positive, got '
                              f'{self.size_calibration_fade}')
        if not 0.0 <= self.window_influence <= 1.0:
            raise ConfigError(f'window_influence must be in [0, 1], got {self.window_influence}')
        if self.lost_score > self.low_confidence_score:
            raise ConfigError('lost_score must not exceed low_confidence_score')
        if self.template_update_every < 1:
            raise ConfigError(f'template_update_every must be >= 1, got '
                              f'{self.template_update_every}')
        if not math.isfinite(self.template_update_score):
            raise ConfigError(f'template_update_score must be finite, got '
                              f'{self.template_update_score}')
        if self.lost_patience < 1:
            raise ConfigError(f'lost_patience must be >= 1, got {self.lost_patience}')
        if self.size_source not in SIZE_SOURCES:
            raise ConfigError(f'size_source must be one of {SIZE_SOURCES}, got '
                              f'{self.size_source!r}')

    @property
    def score_size(self) -> int:
        """Side of the score map: ``(instance - exemplar) // stride + 1`` (21 as released)."""
        return geometry.score_size(self.exemplar_size, self.instance_size, self.stride)

    @property
    def anchor_scale_px(self) -> int:
        """Scale of the APN shape output in search-crop px (``instance // 4``, 71 as released)."""
        return self.instance_size // 4

    @property
    def grid_offset_px(self) -> int:
        """Offset of score-map cell (0, 0) from the search-crop centre, px (-80 as released)."""
        return self.exemplar_size // 2 - self.instance_size // 2

    @classmethod
    def preset(cls, variant: str, model_defaults: Optional[Mapping[str, Any]] = None,
               **overrides: Any) -> 'TrackerConfig':
        """Return the released tracker settings of ``variant``, then the settings recorded
        with the model (``model_defaults``: a checkpoint's or graph's ``tracker_defaults``,
        :func:`check_tracker_defaults`), then ``overrides``, each replacing the one before."""
        _check_variant(variant)
        try:
            return cls(**{'score_weights': _SCORE_WEIGHTS[variant], **(model_defaults or {}),
                          **overrides})
        except TypeError as exc:
            raise ConfigError(f'bad tracker config override: {exc}') from None

    def to_dict(self) -> dict:
        """Return the config as JSON-compatible plain data."""
        data = dataclasses.asdict(self)
        data['score_weights'] = list(self.score_weights)
        return data


# Key of the tracker settings a model records: in a checkpoint (top level) and, as
# ``siamsa.tracker_defaults`` (JSON), in the metadata of its exported graphs.
TRACKER_DEFAULTS_KEY = 'tracker_defaults'


def tracker_defaults_as_json(values: Mapping[str, Any]) -> Dict[str, Any]:
    """Recorded tracker settings in JSON-compatible form (tuples as lists), as checkpoints
    and graph metadata store them; :func:`check_tracker_defaults` reads them back."""
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in values.items()}


def check_tracker_defaults(data: Any, source: str) -> Dict[str, Any]:
    """Check the tracker settings a model records (``tracker_defaults`` of a checkpoint or of
    exported graphs): the settings it was validated with, which the tracker uses unless the
    caller sets them (:meth:`TrackerConfig.preset`). Empty for the release's checkpoints.

    Args:
        data: ``{field of TrackerConfig: value}`` as read (JSON-compatible).
        source: what it was read from, for the error.

    Returns:
        A copy (``score_weights`` as a tuple).

    Raises:
        ConfigError: not a mapping, an unknown field, or a value :class:`TrackerConfig`
            refuses.
    """
    if not isinstance(data, Mapping):
        raise ConfigError(f'{source}: tracker_defaults must be a mapping of tracker settings, '
                          f'got {type(data).__name__}')
    names = {f.name for f in dataclasses.fields(TrackerConfig)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f'{source}: tracker_defaults has unknown tracker settings {unknown}')
    values = {k: (tuple(v) if isinstance(v, list) else v) for k, v in data.items()}
    try:
        TrackerConfig(**values)
    except (ConfigError, TypeError) as exc:
        raise ConfigError(f'{source}: bad tracker_defaults: {exc}') from None
    return values
