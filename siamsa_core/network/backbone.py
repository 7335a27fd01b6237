"""SiamSA backbones: AlexNet-BN as released (spec section 2) and pretrained alternatives.

Every backbone maps a BGR 0..255 crop and the wanted number of ``f4`` cells (see
:mod:`siamsa_core.network.geometry`) to ``(f4, f5)``; :data:`BACKBONES` is the registry that
``ModelConfig.backbone`` names.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Optional, Sequence, Tuple

import torch
import torch.nn.functional as F
from torch import nn


class BackboneStage(nn.Module):
    """``conv (bias) -> BN [-> maxpool 3/2] [-> ReLU]``, no padding."""

    def __init__(self, in_channels: int, out_channels: int, kernel_size: int, stride: int = 1,
                 pool: bool = False, relu: bool = True) -> None:
        super().__init__()
        self.conv = nn.Conv2d(in_channels, out_channels, kernel_size, stride=stride)
        self.bn = nn.BatchNorm2d(out_channels)
        self.pool = pool
        self.relu = relu

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.bn(self.conv(x))
        if self.pool:
            x = F.max_pool2d(x, kernel_size=3, stride=2)
        if self.relu:
            x = F.relu(x)
        return x


class AlexNetBackbone(nn.Module):
    """AlexNet-BN returning the layer4 and layer5 features.

    Input ``(N, 3, H, W)`` BGR float 0..255. For a 127 px template the outputs are ``f4``
    ``(N, c4, 8, 8)`` and ``f5`` ``(N, c5, 6, 6)``; for a 287 px search region ``(N, c4, 28, 28)``
    and ``(N, c5, 26, 26)``.
    """

    def __init__(self, channels: Sequence[int]) -> None:
        super().__init__()
        c1, c2, c3, c4, c5 = channels
        self.layer1 = BackboneStage(3, c1, 11, stride=2, pool=True)
        self.layer2 = BackboneStage(c1, c2, 5, pool=True)
        self.layer3 = BackboneStage(c2, c3, 3)
        self.layer4 = BackboneStage(c3, c4, 3)
        self.layer5 = BackboneStage(c4, c5, 3, relu=False)

    def forward(self, x: torch.Tensor, cells: Optional[int] = None
                ) -> Tuple[torch.Tensor, torch.Tensor]:
        f4 = self.layer4(self.layer3(self.layer2(self.layer1(x))))
        if cells is not None and int(f4.shape[-1]) != cells:
            raise ValueError(f'AlexNet gives {int(f4.shape[-1])} f4 cells, {cells} were needed')
        return f4, self.layer5(f4)


class EfficientNetBackbone(nn.Module):
    """EfficientNet-Lite0 features (stride 8) and an adapter neck giving SiamSA's ``f4`` / ``f5``.

    ``f4 = ReLU(BN(conv1x1(centre_crop(features))))`` with ``c4`` channels and
    ``f5 = BN(conv3x3_valid(f4))`` with ``c5`` channels (no ReLU, like AlexNet's layer5). The
    centre crop keeps ``cells`` feature cells, so the template gives ``(N, c4, 8, 8)`` /
    ``(N, c5, 6, 6)`` and the search region ``(N, c4, 28, 28)`` / ``(N, c5, 26, 26)`` exactly as
    AlexNet does, and the heads, score map and anchors stay the release's.

    Alignment: with "same" padding, cell ``j`` of a stride-8 map of a 127 or 287 px crop is
    centred on crop pixel ``8 j + 6``; the template's and the search region's crops are both
    3 px right / below of the crop centre, so the correlation grid is the release's
    (score cell ``r`` at search pixel ``8 r + 63``).
    """

    def __init__(self, spec: 'BackboneSpec', channels: Sequence[int]) -> None:
        super().__init__()
        from siamsa_core.network.efficientnet import EfficientNetLiteFeatures

        from siamsa_core.network.efficientnet import LITE0_STAGES

        c4, c5 = channels
        taps = tuple(stage for stage in (spec.fine_skip_stage, spec.skip_stage)
                     if stage is not None)
        self.features = EfficientNetLiteFeatures(spec.last_stage, spec.dilate_from, taps)
        self.upsample = spec.upsample
        self.neck4 = nn.Sequential(nn.Conv2d(self.features.out_channels, c4, 1, bias=False),
                                   nn.BatchNorm2d(c4), nn.ReLU())
        self.neck5 = nn.Sequential(nn.Conv2d(c4, c5, 3, bias=False), nn.BatchNorm2d(c5))
        self.skip_stage = spec.skip_stage
        if spec.skip_stage is not None:
            if self.upsample != 2:
                raise ValueError('a skip stage needs the stride-16 cut upsampled 2x')
            # Zero at the start: a checkpoint of the backbone it extends computes the same.
            self.skip = nn.Conv2d(LITE0_STAGES[spec.skip_stage].out_channels, c4, 2)
            nn.init.zeros_(self.skip.weight)
            nn.init.zeros_(self.skip.bias)
        self.fine_skip_stage = spec.fine_skip_stage
        if spec.fine_skip_stage is not None:
            if spec.skip_stage is None:
                raise ValueError('a fine skip stage needs a skip stage')
            # Zero at the start, like the skip conv.
            self.fine_skip = nn.Conv2d(LITE0_STAGES[spec.fine_skip_stage].out_channels, c4, 3,
                                       stride=2)
            nn.init.zeros_(self.fine_skip.weight)
            nn.init.zeros_(self.fine_skip.bias)

    def forward(self, x: torch.Tensor, cells: int) -> Tuple[torch.Tensor, torch.Tensor]:
        fine_tap = None
        if self.skip_stage is None:
            feat = self.features(x)
        elif self.fine_skip_stage is None:
            tap, feat = self.features(x)
        else:
            fine_tap, tap, feat = self.features(x)
        conv, norm, relu = self.neck4
        if self.upsample > 1:
            # The neck's 1x1 conv and batch norm are linear per pixel and bilinear weights sum
            # to 1, so they run before the upsampling, on 1 / u**2 of the cells and c4 instead
            # of the backbone's channels; the ReLU after it. Bilinear, half-pixel centres:
            # cell k of the result sits at input cell (k + 0.5) / u - 0.5, the same shift for
            # template and search, so the two stay centred alike (see the alignment note).
            feat = F.interpolate(norm(conv(feat)), scale_factor=float(self.upsample),
                                 mode='bilinear', align_corners=False)
        size = int(feat.shape[-1])
        if size < cells:
            raise ValueError(f'backbone map of {size} cells is smaller than the {cells} needed')
        start = (size - cells) // 2
        feat = feat[:, :, start:start + cells, start:start + cells]
        if self.skip_stage is not None:
            # Stage cell j (stride 8) is centred on crop pixel 8 j + 6, upsampled cell k on
            # 8 k + 10 (16 i + 14 at stride 16, half-pixel bilinear): the 2x2 valid conv's
            # output k covers cells k and k + 1, centred on 8 k + 10 like the upsampled map.
            skip = self.skip(tap)
            if fine_tap is not None:
                # Stride-4 cell m is centred on crop pixel 4 m + 2: the 3x3 stride-2 conv from
                # cell 1 covers cells 2 k + 1 .. 2 k + 3 for output k, centred on 8 k + 10 too.
                fine = self.fine_skip(fine_tap[:, :, 1:, 1:])
                # (an odd stride-4 size leaves the fine map one cell short at the far end)
                n = min(int(skip.shape[-1]), int(fine.shape[-1]))
                skip = skip[..., :n, :n] + fine[..., :n, :n]
            if int(skip.shape[-1]) < start + cells:
                raise ValueError(f'skip map of {int(skip.shape[-1])} cells is smaller than the '
                                 f'{start + cells} needed')
            feat = feat + skip[:, :, start:start + cells, start:start + cells]
        f4 = relu(feat) if self.upsample > 1 else self.neck4(feat)
        return f4, self.neck5(f4)


@dataclass(frozen=True)
class BackboneSpec:
    """A registered backbone: how many channel counts it takes and how it is built.

    Attributes:
        name: the ``ModelConfig.backbone`` value.
        channel_names: what ``ModelConfig.backbone_channels`` lists, in order.
        pretrained: name of the ImageNet weights it starts training from ('' for none).
        last_stage / dilate_from: (EfficientNet) cut point and first dilated stage.
        upsample: (EfficientNet) bilinear factor applied to the features to reach stride 8
            (2 for a plain stride-16 cut: stages 3-4 run on a quarter of the cells).
        skip_stage: (EfficientNet, with ``upsample`` 2) a stride-8 stage whose features a 2x2
            conv adds to the upsampled neck before its ReLU (finer detail for the boxes); the
            conv starts at zero.
        fine_skip_stage: (with ``skip_stage``) a stride-4 stage added the same way through a
            3x3 stride-2 conv (starting at zero).
        extends: the backbone whose checkpoints can initialise this one (every parameter but
            the skip conv it adds, which keeps its zero start); '' for none.
        description: one line for ``siamsa info`` and model cards.
    """

    name: str
    channel_names: Tuple[str, ...]
    pretrained: str = ''
    last_stage: int = 0
    dilate_from: Optional[int] = None
    upsample: int = 1
    skip_stage: Optional[int] = None
    fine_skip_stage: Optional[int] = None
    extends: str = ''
    description: str = ''

    def build(self, channels: Sequence[int]) -> nn.Module:
        """The backbone module for ``channels`` (see ``channel_names``)."""
        if self.name == 'alexnet':
            return AlexNetBackbone(channels)
        return EfficientNetBackbone(self, channels)


BACKBONES: Dict[str, BackboneSpec] = {spec.name: spec for spec in (
    BackboneSpec('alexnet', ('conv1', 'conv2', 'conv3', 'conv4', 'conv5'),
                 description='AlexNet-BN (the release), no padding, stride 8'),
    BackboneSpec('efficientnet_lite0', ('neck_f4', 'neck_f5'), pretrained='efficientnet_lite0',
                 last_stage=2, dilate_from=None,
                 description='EfficientNet-Lite0 stages 0-2 (40 ch, stride 8, ImageNet) + neck'),
    BackboneSpec('efficientnet_lite0_s4', ('neck_f4', 'neck_f5'),
                 pretrained='efficientnet_lite0', last_stage=4, dilate_from=3,
                 description='EfficientNet-Lite0 stages 0-4 (112 ch, stages 3-4 dilated to '
                             'stride 8, ImageNet) + neck'),
    BackboneSpec('efficientnet_lite0_s4s16', ('neck_f4', 'neck_f5'),
                 pretrained='efficientnet_lite0', last_stage=4, dilate_from=None, upsample=2,
                 description='EfficientNet-Lite0 stages 0-4 (112 ch, plain stride 16, '
                             'ImageNet) upsampled 2x to stride 8 + neck'),
    BackboneSpec('efficientnet_lite0_s4s16_skip2', ('neck_f4', 'neck_f5'),
                 pretrained='efficientnet_lite0', last_stage=4, dilate_from=None, upsample=2,
                 skip_stage=2, extends='efficientnet_lite0_s4s16',
                 description='EfficientNet-Lite0 stages 0-4 (112 ch, plain stride 16, '
                             'ImageNet) upsampled 2x to stride 8, plus stage 2 (40 ch, stride 8) '
                             'through a 2x2 conv, + neck'),
    BackboneSpec('efficientnet_lite0_s4s16_skip21', ('neck_f4', 'neck_f5'),
                 pretrained='efficientnet_lite0', last_stage=4, dilate_from=None, upsample=2,
                 skip_stage=2, fine_skip_stage=1, extends='efficientnet_lite0_s4s16_skip2',
                 description='EfficientNet-Lite0 stages 0-4 upsampled 2x to stride 8, plus '
                             'stage 2 (40 ch, stride 8) through a 2x2 conv and stage 1 (24 ch, '
                             'stride 4) through a 3x3 stride-2 conv, + neck'),
)}
