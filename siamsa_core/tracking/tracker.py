"""The SiamSA tracker: crops, network outputs and explicit state to a box (spec section 7).

Boxes are ``(x, y, w, h)`` in image px (top-left corner and size); centres ``(cx, cy)`` use the
release's convention ``cx = x + (w - 1) / 2`` at init. Per-target state is a
:class:`TrackerState` value that :meth:`SiamSATracker.step` takes and returns, so it can be
inspected, copied and restored; :meth:`SiamSATracker.init` / :meth:`SiamSATracker.update` keep
one such state for the common single-target use.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from siamsa_core.tracking.anchors import anchors_from_shape, decode_boxes, grid_xy_px
from siamsa_core.tracking.backend import InferenceBackend, as_backend, model_tracker_config
from siamsa_core.config import BOX_ANCHORS, TrackerConfig, TrackStatus
from siamsa_core.tracking import flow_scale
from siamsa_core.geometry import CONTEXT_AMOUNT, context_size
from siamsa_core.tracking.crop import CROP_FORMATS, CROP_NCHW_FLOAT32, crop_in_format
from siamsa_core.errors import ConfigError, NotInitializedError
from siamsa_core.tracking.validation import check_box_xywh, check_image_bgr


def _copied(array: Optional[np.ndarray]) -> Optional[np.ndarray]:
    return None if array is None else array.copy()


@dataclass
class TrackerState:
    """Everything the tracker knows about one target between frames.

    Attributes:
        center_xy: target centre ``(cx, cy)``, image px, float64 ``(2,)``.
        size_wh: target size ``(w, h)``, image px, float64 ``(2,)``.
        pad_color_bgr: per-channel mean of the init image, used to fill crops beyond the image,
            float64 ``(3,)``.
        features: backend template features in use (read-only): the init's, or with
            ``TrackerConfig.template_update_rate > 0`` their blend with a later frame's.
        init_features: the template features of the init box (read-only; None before
            :meth:`SiamSATracker.start`).
        score: score of the last step (1.0 right after init).
        frames_below_lost: consecutive frames whose score was below ``lost_score``.
        frame_index: frames processed since init (0 at init).
        size_rate: growth rate of ``(w, h)``, log size per frame, float64 ``(2,)``; only
            ``TrackerConfig.size_rate_gain > 0`` updates and uses it (zero otherwise).
        gray: the last frame in 8-bit grey ``(H, W)``, kept only for
            ``TrackerConfig.size_source == 'flow'`` (``None`` otherwise; read-only).
        flow_frames: steps whose scale came from the flow since init (``'flow'`` only).
        flow_shape: the product of the flow's maps since init (their linear parts), divided by
            the square root of its determinant, its anisotropy decayed and bounded
            (``TrackerConfig.flow_turn_frames``, ``max_flow_turn``): the target's in-plane
            rotation and foreshortening (a target that turns away shrinks along one axis),
            float64 ``(2, 2)``, identity at init (``'flow'`` only).
        size_bias_log: the network's size bias on this target, ``log(regressed / true)`` of
            ``(w, h)`` measured at init, float64 ``(2,)``; only
            ``TrackerConfig.size_calibration > 0`` measures and uses it (zero otherwise).
        init_scale: the init box's scale ``sqrt(w h)``, image px.
        template_updates: template updates since init (``template_update_rate > 0`` only).
        searching: lost and searching for the target (``TrackerConfig.reacquire_score > 0``
            only): the step runs the wide search and the verifier instead of tracking.
        lost_center_xy: centre ``(cx, cy)`` at the loss, image px, float64 ``(2,)`` (while
            ``searching``).
        lost_size_wh: size ``(w, h)`` at the loss, image px, float64 ``(2,)``: the size the
            wide search looks for and the verifier checks against (grown while a candidate
            looks best larger, ``TrackerConfig.reacquire_max_growth``).
        lost_scale0: the scale ``sqrt(w h)`` at the loss itself, image px (the growth's base).
        search_index: the next window of the wide search's grid.
        candidate_hits: consecutive frames the present candidate passed the verifier.
        trusted_center_xy: centre ``(cx, cy)`` of the last frame whose score reached
            ``reacquire_score`` (re-acquisition on only; None before one), image px: where the
            search starts at a loss (the frames just before a loss are often already wrong).
        trusted_size_wh: its size ``(w, h)``, image px: the size searched for at a loss.
        trusted_gray: that frame in grey (``size_source == 'flow'`` with re-acquisition only;
            read-only): the re-locked box's scale is measured against it
            (``TrackerConfig.reacquire_rescale``).
        appearance: the last tracked frame's appearance similarity to the init
            (``TrackerConfig.appearance_ratio > 0`` only; None before one), cosine.
        appearance_ref: the mean of the first ``appearance_frames`` similarities (None until
            they are in; the cue decides nothing before), cosine.
        appearance_count: similarities that went into ``appearance_ref`` so far.
        appearance_sum: their sum.
        cue_frames: consecutive frames the jump or appearance cues found the box wrong
            (``TrackerConfig.cue_patience``).
        init_brightness: the init box's mean intensity, 0..255 over its BGR pixels: the
            appearance test brings a box's crop to it before comparing (a shadow's gain).
    """

    center_xy: np.ndarray
    size_wh: np.ndarray
    pad_color_bgr: np.ndarray
    features: Any
    score: float = 1.0
    frames_below_lost: int = 0
    frame_index: int = 0
    size_rate: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))
    gray: Optional[np.ndarray] = None
    flow_frames: int = 0
    flow_shape: np.ndarray = dataclasses.field(default_factory=lambda: np.eye(2))
    size_bias_log: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(2))
    init_scale: float = 0.0
    init_features: Any = None
    template_updates: int = 0
    searching: bool = False
    lost_center_xy: Optional[np.ndarray] = None
    lost_size_wh: Optional[np.ndarray] = None
    lost_scale0: Optional[float] = None
    search_index: int = 0
    candidate_hits: int = 0
    trusted_center_xy: Optional[np.ndarray] = None
    trusted_size_wh: Optional[np.ndarray] = None
    trusted_gray: Optional[np.ndarray] = None
    appearance: Optional[float] = None
    appearance_ref: Optional[float] = None
    appearance_count: int = 0
    appearance_sum: float = 0.0
    cue_frames: int = 0
    init_brightness: float = 0.0

    def copy(self) -> 'TrackerState':
        """Return an independent copy (the template features and the grey frames are shared:
        they are replaced, never changed in place)."""
        return dataclasses.replace(self, center_xy=self.center_xy.copy(),
                                   size_wh=self.size_wh.copy(),
                                   lost_center_xy=_copied(self.lost_center_xy),
                                   lost_size_wh=_copied(self.lost_size_wh),
                                   trusted_center_xy=_copied(self.trusted_center_xy),
                                   trusted_size_wh=_copied(self.trusted_size_wh),
                                   pad_color_bgr=self.pad_color_bgr.copy(),
                                   size_rate=self.size_rate.copy(),
                                   flow_shape=self.flow_shape.copy(),
                                   size_bias_log=self.size_bias_log.copy())

    @property
    def box_xywh(self) -> Tuple[float, float, float, float]:
        """Current box ``(cx - w/2, cy - h/2, w, h)``, image px."""
        (cx, cy), (w, h) = self.center_xy, self.size_wh
        return float(cx - w / 2), float(cy - h / 2), float(w), float(h)


class LostCandidate(NamedTuple):
    """One search of a lost frame that found something (:meth:`SiamSATracker._lost_candidate`).

    Attributes:
        local: the search around the present centre (not a window of the wide search).
        score: the searched cell's score.
        found_xy: the regressed box's centre, image px ``(2,)``.
        regressed_wh: the regressed box's size, image px ``(2,)`` (clipped to the image).
        searched_wh: the size searched for, image px ``(2,)``.
        size_log: ``ln`` of the regressed scale over the searched one.
    """

    local: bool
    score: float
    found_xy: np.ndarray
    regressed_wh: np.ndarray
    searched_wh: np.ndarray
    size_log: float


@dataclass(frozen=True)
class TrackResult:
    """The tracker's answer for one frame.

    Attributes:
        box_xywh: ``(x, y, w, h)`` of the target, image px.
        score: fused score of the chosen position, as released (not a probability: ``cls3`` enters
            as a raw logit, so it can leave [0, 1]).
        status: see :meth:`SiamSATracker.status_for`; it never changes the box.
        frame_index: frames since init (1 for the first update).
    """

    box_xywh: Tuple[float, float, float, float]
    score: float
    status: TrackStatus
    frame_index: int

    def as_dict(self) -> Dict[str, Any]:
        """Return the result as plain data (box, score, status string, frame index)."""
        return {'box_xywh': list(self.box_xywh), 'score': self.score,
                'status': self.status.value, 'frame_index': self.frame_index}


def blend_features(first: Any, second: Any, rate: float) -> Any:
    """``(1 - rate) * first + rate * second`` of two backends' template features of one
    structure: an array or tensor, or a tuple / named tuple / list / dict of them."""
    if isinstance(first, dict):
        return {k: blend_features(first[k], second[k], rate) for k in first}
    if isinstance(first, (tuple, list)):
        if len(first) != len(second):
            raise ValueError(f'template features of {len(first)} and {len(second)} parts')
        parts = [blend_features(a, b, rate) for a, b in zip(first, second)]
        return type(first)(*parts) if hasattr(first, '_fields') else type(first)(parts)
    return first * (1.0 - rate) + second * rate


def _first_array(features: Any, core: bool = False) -> np.ndarray:
    """The first array of a backend's template features (an array or tensor, or a tuple /
    named tuple / list / dict of them), flattened to float64.

    ``core``: of a map ``(..., H, W)`` only its central cells, a quarter of each side in
    from every edge (the template crop's box: its context fills the rest)."""
    while isinstance(features, (dict, tuple, list)):
        features = next(iter(features.values())) if isinstance(features, dict) else features[0]
    if hasattr(features, 'detach'):
        features = features.detach().cpu().numpy()
    array = np.asarray(features, np.float64)
    if core and array.ndim >= 2:
        dy, dx = array.shape[-2] // 4, array.shape[-1] // 4
        array = array[..., dy:array.shape[-2] - dy, dx:array.shape[-1] - dx]
    return array.ravel()


def appearance_similarity(first: Any, second: Any, core: bool = False) -> float:
    """Cosine similarity of the first parts (the backbone's map) of two template features
    of one backend; 0 when either is all zero. ``core``: of the map's central cells only
    (the box without its context, :func:`_first_array`)."""
    a, b = _first_array(first, core), _first_array(second, core)
    norm = float(np.linalg.norm(a) * np.linalg.norm(b))
    return float(a @ b) / norm if norm > 0 else 0.0


def _box_brightness(image: np.ndarray, center_xy: np.ndarray, size_wh: np.ndarray) -> float:
    """Mean intensity (0..255, over B, G and R) of the box at ``center_xy`` with ``size_wh``
    (image px) inside ``image``; 0 when the box holds no pixel."""
    img_h, img_w = image.shape[:2]
    x0 = int(max(0, round(center_xy[0] - size_wh[0] / 2)))
    y0 = int(max(0, round(center_xy[1] - size_wh[1] / 2)))
    x1 = int(min(img_w, round(center_xy[0] + size_wh[0] / 2)))
    y1 = int(min(img_h, round(center_xy[1] + size_wh[1] / 2)))
    if x1 <= x0 or y1 <= y0:
        return 0.0
    return float(image[y0:y1, x0:x1].mean())


def _softmax_foreground(logits: np.ndarray) -> np.ndarray:
    """Foreground probability of ``(2, H, W)`` two-class logits, flattened row-major."""
    flat = logits.reshape(2, -1)
    shifted = np.exp(flat - flat.max(axis=0, keepdims=True))
    return shifted[1] / shifted.sum(axis=0)


# Largest anisotropy ln(s1 / s2) of one frame's flow map that enters the target's shape.
_FLOW_TURN_STEP_MAX = 0.1


def _change(ratio: np.ndarray) -> np.ndarray:
    return np.maximum(ratio, 1.0 / (ratio + 1e-5))


class SiamSATracker:
    """Single-target SiamSA tracker over any :class:`InferenceBackend`.

    Args:
        model: a :class:`siamsa_core.SiamSA` module (run with torch) or an inference backend.
        config: tracker hyper-parameters; defaults to the preset of the model's variant with
            the settings its checkpoint or graphs record (``tracker_defaults``).
    """

    def __init__(self, model: Any, config: Optional[TrackerConfig] = None) -> None:
        self.backend: InferenceBackend = as_backend(model)
        self.config = config if config is not None else model_tracker_config(self.backend)
        cfg = self.config
        if (cfg.exemplar_size, cfg.instance_size) != (self.backend.template_size,
                                                      self.backend.search_size):
            raise ConfigError(
                f'tracker crops {cfg.exemplar_size}/{cfg.instance_size} px do not match the '
                f'network inputs {self.backend.template_size}/{self.backend.search_size} px')
        size = cfg.score_size
        hanning = np.hanning(size)
        self._window = np.outer(hanning, hanning).reshape(-1)
        # Score-map cell centres relative to the search-crop centre, px, row-major.
        self._grid_x, self._grid_y = grid_xy_px(size, cfg.stride, cfg.grid_offset_px)
        # What ``loc`` is relative to (ModelConfig.box_anchor); backends without it are 'apn'.
        self.box_anchor = getattr(self.backend, 'box_anchor', 'apn')
        if self.box_anchor not in BOX_ANCHORS:
            raise ConfigError(f'the network\'s box_anchor {self.box_anchor!r} is not one of '
                              f'{BOX_ANCHORS}')
        # How the backend takes its crops (InferenceBackend.crop_format; default the network's
        # own NCHW float32 input).
        self.crop_format = getattr(self.backend, 'crop_format', CROP_NCHW_FLOAT32)
        if self.crop_format not in CROP_FORMATS:
            raise ConfigError(f'the backend\'s crop_format {self.crop_format!r} is not one of '
                              f'{CROP_FORMATS}')
        # What the template crop's context is dimmed by (ModelConfig.template_context_dim).
        self.template_context_dim = float(getattr(self.backend, 'template_context_dim', 0.0))
        if not 0.0 <= self.template_context_dim < 1.0:
            raise ConfigError(f'the backend\'s template_context_dim '
                              f'{self.template_context_dim} is not in [0, 1)')
        self.state: Optional[TrackerState] = None

    # -- functional interface -------------------------------------------------------------
    def start(self, image_bgr: np.ndarray, box_xywh: Sequence[float]) -> TrackerState:
        """Encode the target in ``box_xywh`` of ``image_bgr`` and return its initial state."""
        image = check_image_bgr(image_bgr)
        x, y, w, h = check_box_xywh(box_xywh, image.shape, 'init box')
        center = np.array([x + (w - 1) / 2, y + (h - 1) / 2])
        size = np.array([w, h])
        pad_color = np.mean(image, axis=(0, 1))
        features = self._template_features(image, center, size, pad_color)
        state = TrackerState(center, size, pad_color, features, gray=self._gray(image),
                             init_scale=float(np.sqrt(w * h)), init_features=features,
                             init_brightness=_box_brightness(image, center, size))
        if self.config.size_calibration > 0:
            state.size_bias_log = self._size_bias_log(state, image)
        return state

    def _template_features(self, image: np.ndarray, center: np.ndarray, size: np.ndarray,
                           pad_color: np.ndarray, gain: float = 1.0) -> Any:
        """The backend's template features of the target at ``center`` ``(cx, cy)`` with
        ``size`` ``(w, h)`` (image px) in ``image``, its crop's pixels times ``gain``."""
        s_z = self._context_size(size)
        # max(1, .) only matters for sub-pixel boxes, where the release would crash.
        crop_size = max(1, round(s_z))
        # ModelConfig.template_context_dim: the target box in the template crop's px.
        box_wh_out = size * (self.config.exemplar_size / s_z)
        z_crop = crop_in_format(image, center, self.config.exemplar_size, crop_size, pad_color,
                                self.crop_format, context_dim=self.template_context_dim,
                                box_wh_out=box_wh_out, gain=gain)
        return self.backend.template(z_crop)

    def _updated_template(self, state: TrackerState, image: np.ndarray,
                          result: 'TrackResult') -> TrackerState:
        """``state`` with its template blended towards the target's look in ``image``
        (``TrackerConfig.template_update_rate``), when this frame qualifies."""
        cfg = self.config
        if not (cfg.template_update_rate > 0 and result.status is TrackStatus.TRACKING
                and result.score >= cfg.template_update_score
                and state.frame_index % cfg.template_update_every == 0
                and state.init_features is not None):
            return state
        latest = self._template_features(image, state.center_xy, state.size_wh,
                                         state.pad_color_bgr)
        blended = blend_features(state.init_features, latest, cfg.template_update_rate)
        return dataclasses.replace(state, features=blended,
                                   template_updates=state.template_updates + 1)

    def step(self, state: TrackerState, image_bgr: np.ndarray) -> Tuple[TrackerState,
                                                                        TrackResult]:
        """Track the target of ``state`` into ``image_bgr``; return the new state and result.

        ``state`` is not modified.
        """
        cfg = self.config
        image = check_image_bgr(image_bgr)
        gray = self._gray(image)
        if state.searching:
            return self._reacquire_step(state, image, gray)
        size_wh = state.size_wh
        if cfg.size_rate_gain > 0:
            # Approach-aware: search at the size the growth rate predicts for this frame.
            size_wh = size_wh * np.exp(state.size_rate)
        # An untrained or diverging network can give negative anchor sizes or NaN outputs; a
        # NaN wins np.argmax as in the release, and the step is then "lost" (below), without a
        # warning per frame.
        with np.errstate(invalid='ignore', over='ignore', divide='ignore'):
            box, score, penalty, pscore, best = self._search(
                state, image, size_wh, self._size_correction_log(state, size_wh))
            width, height = size_wh
            lr = penalty[best] * score[best] * cfg.lr
        if not (np.all(np.isfinite(box)) and np.isfinite(lr) and np.isfinite(pscore[best])):
            return self._lost_on_non_finite(state, float(score[best]), gray)
        if cfg.clamp_lr:
            lr = min(max(lr, 0.0), 1.0)
        img_h, img_w = image.shape[:2]
        cx = max(0.0, min(float(box[0] + state.center_xy[0]), img_w))
        cy = max(0.0, min(float(box[1] + state.center_xy[1]), img_h))
        new_w = float(width * (1 - lr) + box[2] * lr)
        new_h = float(height * (1 - lr) + box[3] * lr)
        if cfg.aspect_rate < 1 and new_w > 0 and new_h > 0:
            new_w, new_h = self._aspect_limited(size_wh, new_w, new_h)
        new_w, new_h = self._clipped_size(new_w, new_h, img_w, img_h)

        best_score = float(score[best])
        flow_frames, flow_shape = state.flow_frames, state.flow_shape
        if gray is not None:
            flow = self._flow_size(state, gray, (cx, cy), (new_w, new_h), best_score)
            if flow is not None:
                (flow_w, flow_h), flow_shape = flow
                new_w, new_h = self._clipped_size(flow_w, flow_h, img_w, img_h)
                flow_frames += 1
        below = state.frames_below_lost + 1 if best_score < cfg.lost_score else 0
        new_size = np.array([new_w, new_h])
        size_rate = state.size_rate
        if cfg.size_rate_gain > 0:
            size_rate = self._updated_size_rate(state, new_size, best_score)
        new_state = dataclasses.replace(state, center_xy=np.array([cx, cy]),
                                        size_wh=new_size, score=best_score,
                                        frames_below_lost=below,
                                        frame_index=state.frame_index + 1, size_rate=size_rate,
                                        gray=gray, flow_frames=flow_frames,
                                        flow_shape=flow_shape)
        status = self.status_for(best_score, below)
        looks_wrong = False
        if cfg.appearance_ratio > 0 and status != TrackStatus.LOST:
            new_state, looks_wrong = self._appearance_checked(new_state, image)
        if looks_wrong or self._jumped(state, size_wh, new_state):
            # The box is taken as wrong: it stays where it was; the status is lost once the
            # cues have said so cue_patience frames in a row.
            cue_frames = state.cue_frames + 1
            if cue_frames >= cfg.cue_patience:
                below = max(below, cfg.lost_patience)
                status = TrackStatus.LOST
            elif status != TrackStatus.LOST:
                status = TrackStatus.LOW_CONFIDENCE
            new_state = dataclasses.replace(state, score=best_score, frames_below_lost=below,
                                            frame_index=state.frame_index + 1, gray=gray,
                                            size_rate=np.zeros(2),
                                            appearance=new_state.appearance,
                                            cue_frames=0 if status == TrackStatus.LOST
                                            else cue_frames)
        elif state.cue_frames:
            new_state = dataclasses.replace(new_state, cue_frames=0)
        if status == TrackStatus.LOST and cfg.reacquire_score > 0:
            new_state = self._start_search(new_state, state)
        elif cfg.reacquire_score > 0 and best_score >= cfg.reacquire_score:
            new_state = dataclasses.replace(new_state,
                                            trusted_center_xy=new_state.center_xy.copy(),
                                            trusted_size_wh=new_state.size_wh.copy(),
                                            trusted_gray=gray)
        result = TrackResult(new_state.box_xywh, best_score, status, new_state.frame_index)
        return self._updated_template(new_state, image, result), result

    @staticmethod
    def _start_search(new_state: TrackerState, before: TrackerState) -> TrackerState:
        """``new_state`` searching from the last trusted box (else the box before the loss)."""
        center = before.trusted_center_xy if before.trusted_center_xy is not None else \
            before.center_xy
        size = before.trusted_size_wh if before.trusted_size_wh is not None else before.size_wh
        return dataclasses.replace(new_state, searching=True,
                                   center_xy=np.array(center, np.float64),
                                   size_wh=np.array(size, np.float64),
                                   lost_center_xy=np.array(center, np.float64),
                                   lost_size_wh=np.array(size, np.float64),
                                   lost_scale0=float(np.sqrt(size[0] * size[1])),
                                   candidate_hits=0)

    def _jumped(self, state: TrackerState, size_wh: np.ndarray, new_state: TrackerState) -> bool:
        """``max_jump`` / ``max_scale_jump``: did the box move or rescale implausibly since
        ``state``'s box? ``size_wh`` is the size the step searched at (the predicted one).

        A box held by the cues (``state.cue_frames`` frames, ``cue_patience``) is that many
        frames old, so the bounds are per frame: ``cue_frames + 1`` times each.
        """
        cfg = self.config
        frames = 1 + state.cue_frames
        side = float(np.sqrt(state.size_wh[0] * state.size_wh[1]))
        if cfg.max_jump > 0 and side > 0:
            moved = float(np.hypot(*(new_state.center_xy - state.center_xy)))
            if moved > cfg.max_jump * side * frames:
                return True
        if cfg.max_scale_jump > 0:
            change = 0.5 * float(np.log(new_state.size_wh[0] * new_state.size_wh[1]
                                        / (size_wh[0] * size_wh[1])))
            if abs(change) > cfg.max_scale_jump * frames:
                return True
        return False

    def _scale_verified(self, state: TrackerState, image: np.ndarray, center_xy: np.ndarray,
                        expected_wh: np.ndarray, score: float) -> str:
        """``reacquire_scale_step``: does the candidate at ``center_xy`` score best at the size
        at the loss? Searches around it at that size times ``exp(-step)`` and ``exp(+step)``;
        ``'same'`` when neither scores higher than ``score`` by more than
        ``reacquire_scale_margin`` (the candidate passes), else
        ``'smaller'`` / ``'larger'``, the first that does (a similar object at another range
        looks best at another size; the network's size regression alone follows a size change
        only part of the way)."""
        step = self.config.reacquire_scale_step
        if step <= 0:
            return 'same'
        probe = dataclasses.replace(state, center_xy=np.asarray(center_xy, np.float64))
        for name, factor in (('smaller', np.exp(-step)), ('larger', np.exp(step))):
            size = expected_wh * factor
            with np.errstate(invalid='ignore', over='ignore', divide='ignore'):
                _, scores, _, _, cell = self._search(probe, image, size,
                                                     self._size_correction_log(state, size))
            if float(scores[cell]) > score + self.config.reacquire_scale_margin:
                return name
        return 'same'

    def search_windows(self, size_wh: Sequence[float], image_wh: Tuple[int, int]) -> np.ndarray:
        """Centres ``(N, 2)`` image px of the wide search's grid for a target of ``size_wh``.

        The windows are search regions of that size (their score maps cover about two thirds
        of each), spaced by 0.6 of the region's side so that the maps overlap, over the whole
        image of ``image_wh`` ``(width, height)`` px; row-major.
        """
        cfg = self.config
        region = self._context_size(np.asarray(size_wh, np.float64)) * (
            cfg.instance_size / cfg.exemplar_size)
        axes = []
        for extent in image_wh:
            count = max(1, int(np.ceil((extent - 0.6 * region) / (0.6 * region))) + 1)
            if count == 1 or region >= extent:
                axes.append(np.array([(extent - 1) / 2]))
            else:
                axes.append(np.linspace(0.3 * region, extent - 1 - 0.3 * region, count))
        xs, ys = np.meshgrid(axes[0], axes[1])
        return np.stack([xs.ravel(), ys.ravel()], axis=1)

    def _reacquire_step(self, state: TrackerState, image: np.ndarray,
                        gray: Optional[np.ndarray]) -> Tuple[TrackerState, TrackResult]:
        """A lost frame with re-acquisition on (``TrackerConfig.reacquire_score``).

        Two searches at the size at the loss: around the present centre (the loss's, or the
        candidate's) and in the next window of :meth:`search_windows`. The verifier passes the
        better search whose score is at least ``reacquire_score`` and whose regressed scale is
        within ``reacquire_size_tolerance`` of the size at the loss; ``reacquire_frames``
        passes in a row (the later ones around the candidate) re-lock the target. A candidate
        regressed larger grows the size searched for (``reacquire_growth_step``), up to
        ``reacquire_growth_rounds`` times in the frame (:meth:`_grown_in_frame`).
        """
        cfg = self.config
        expected = state.lost_size_wh
        img_h, img_w = image.shape[:2]
        windows, next_window = self._wide_windows(state, (img_w, img_h), cfg.reacquire_windows)
        searches = [(True, state.center_xy, expected)] + [
            (False, centre, size) for centre, size in windows]
        best = None
        growing = None  # the best candidate whose regressed scale is larger (growth_step)
        for local, center, size_wh in searches:
            kind, candidate = self._lost_candidate(state, image, center, size_wh, local)
            if kind == 'larger' and (growing is None or candidate.score > growing.score):
                growing = candidate
            elif kind == 'fits' and (best is None or candidate.score > best.score):
                best = candidate
        index = state.frame_index + 1
        if best is not None and not self._appearance_passes(state, image, best.found_xy,
                                                            best.regressed_wh):
            best = None
        if (best is None and growing is not None
                and not self._appearance_passes(state, image, growing.found_xy,
                                                growing.regressed_wh)):
            growing = None
        best, growing = self._grown_in_frame(state, image, best, growing)
        if best is None and growing is not None:
            grown = self._grown_search_size(state, growing.searched_wh, growing.size_log)
            if grown is not None:
                value, found = growing.score, growing.found_xy
                new_state = dataclasses.replace(
                    state, center_xy=found, size_wh=grown, lost_size_wh=grown.copy(),
                    score=value, frame_index=index, gray=gray, search_index=next_window,
                    candidate_hits=0)
                return new_state, TrackResult(new_state.box_xywh, value, TrackStatus.LOST,
                                              index)
        if best is None:
            new_state = dataclasses.replace(
                state, center_xy=state.lost_center_xy.copy(), size_wh=expected.copy(),
                score=float('nan'), frame_index=index, gray=gray, search_index=next_window,
                candidate_hits=0)
            return new_state, TrackResult(new_state.box_xywh, float('nan'), TrackStatus.LOST,
                                          index)
        local, value, found, searched = best.local, best.score, best.found_xy, best.searched_wh
        if searched is not expected:
            # A window of the wide search at another size: that size is the one looked for.
            state = dataclasses.replace(state, lost_size_wh=np.array(searched, np.float64))
            expected = state.lost_size_wh
        verdict = self._scale_verified(state, image, found, expected, value)
        if verdict != 'same':
            # A candidate that looks best larger may be the target grown while lost (the
            # vehicle drifts on): the search size grows by half a step, up to
            # reacquire_max_growth over the size at the loss. Smaller ones are refused: the
            # similar objects that matter are farther away.
            grown = expected
            if verdict == 'larger':
                grown = expected * max(1.0, self._growth_factor(
                    state, expected, cfg.reacquire_scale_step / 2))
            new_state = dataclasses.replace(
                state, center_xy=state.lost_center_xy.copy(), size_wh=grown.copy(),
                lost_size_wh=grown.copy(), score=value, frame_index=index, gray=gray,
                search_index=next_window, candidate_hits=0)
            return new_state, TrackResult(new_state.box_xywh, value, TrackStatus.LOST, index)
        hits = state.candidate_hits + 1 if (local and state.candidate_hits > 0) else 1
        if hits < cfg.reacquire_frames:
            new_state = dataclasses.replace(state, center_xy=found, score=value,
                                            frame_index=index, gray=gray,
                                            search_index=next_window, candidate_hits=hits)
            return new_state, TrackResult(new_state.box_xywh, value, TrackStatus.LOST, index)
        # The re-locked box takes the size at the loss, not the regressed one: the network's
        # regression follows a size change only part of the way and reads this model's boxes
        # 5 to 15 % small, which the range would inherit. The vehicle coasts on while lost,
        # though (10 % closer over a half-second loss at the approach speed), so with the flow
        # that size is rescaled by the flow from the last trusted frame to this one.
        size = self._relocked_size(state, gray, found, expected, img_w, img_h)
        new_state = dataclasses.replace(
            state, center_xy=found, size_wh=size, score=value, frames_below_lost=0,
            frame_index=index, size_rate=np.zeros(2), gray=gray, searching=False,
            lost_center_xy=None, lost_size_wh=None, lost_scale0=None, search_index=0,
            candidate_hits=0,
            trusted_center_xy=found.copy(), trusted_size_wh=size.copy(), trusted_gray=gray)
        return new_state, TrackResult(new_state.box_xywh, value, TrackStatus.REACQUIRED, index)

    def _lost_probe(self, state: TrackerState, image: np.ndarray, center_xy: np.ndarray,
                    size_wh: np.ndarray) -> Optional[Tuple[float, np.ndarray, float, np.ndarray]]:
        """One search of a lost frame around ``center_xy`` at ``size_wh`` (image px):
        ``(score, found centre (2,), ln(regressed scale / size_wh's), regressed (w, h))``,
        or ``None`` when the box is not finite or the score is below ``reacquire_score``."""
        img_h, img_w = image.shape[:2]
        probe = dataclasses.replace(state, center_xy=np.asarray(center_xy, np.float64))
        with np.errstate(invalid='ignore', over='ignore', divide='ignore'):
            box, score, _, _, cell = self._search(
                probe, image, size_wh, self._size_correction_log(state, size_wh))
        value = float(score[cell])
        if not (np.all(np.isfinite(box)) and np.isfinite(value)) or min(box[2:]) <= 0:
            return None
        if value < self.config.reacquire_score:
            return None
        size_log = 0.5 * float(np.log(box[2] * box[3] / (size_wh[0] * size_wh[1])))
        found = np.array([min(max(float(center_xy[0] + box[0]), 0.0), img_w),
                          min(max(float(center_xy[1] + box[1]), 0.0), img_h)])
        regressed = np.array(self._clipped_size(float(box[2]), float(box[3]), img_w, img_h))
        return value, found, size_log, regressed

    def _lost_candidate(self, state: TrackerState, image: np.ndarray, center_xy: np.ndarray,
                        size_wh: np.ndarray, local: bool
                        ) -> Tuple[Optional[str], Optional[LostCandidate]]:
        """One search of a lost frame (:meth:`_lost_probe`), classed: ``('fits', candidate)``
        within ``reacquire_size_tolerance``, ``('larger', candidate)`` regressed larger beyond
        it with ``reacquire_growth_step`` on, else ``(None, None)``."""
        cfg = self.config
        hit = self._lost_probe(state, image, center_xy, size_wh)
        if hit is None:
            return None, None
        value, found, size_log, regressed = hit
        candidate = LostCandidate(local, value, found, regressed, size_wh, size_log)
        if abs(size_log) <= cfg.reacquire_size_tolerance:
            return 'fits', candidate
        if size_log > 0 and cfg.reacquire_growth_step > 0:
            return 'larger', candidate
        return None, None

    def _grown_in_frame(self, state: TrackerState, image: np.ndarray,
                        best: Optional[LostCandidate], growing: Optional[LostCandidate]
                        ) -> Tuple[Optional[LostCandidate], Optional[LostCandidate]]:
        """``reacquire_growth_rounds``: while there is no candidate but one regressed larger
        (``growing``, which passed the look), search again around it at the grown size, up to
        ``reacquire_growth_rounds`` searches in all. Returns the new ``(best, growing)``: a
        search within the size tolerance that passes the look becomes ``best`` (at the grown
        size); one regressed larger again the next ``growing``; otherwise ``growing`` stays the
        last one (the next frame grows towards it)."""
        cfg = self.config
        for _ in range(cfg.reacquire_growth_rounds - 1):
            if best is not None or growing is None:
                break
            grown = self._grown_search_size(state, growing.searched_wh, growing.size_log)
            if grown is None:
                break
            kind, candidate = self._lost_candidate(state, image, growing.found_xy, grown,
                                                   growing.local)
            if kind is None:
                break
            if not self._appearance_passes(state, image, candidate.found_xy,
                                           candidate.regressed_wh):
                break
            if kind == 'fits':
                best = candidate
                break
            growing = candidate
        return best, growing

    def _appearance(self, state: TrackerState, image: np.ndarray, center_xy: np.ndarray,
                    size_wh: np.ndarray) -> float:
        """Cosine similarity of the backbone template features at ``center_xy`` with
        ``size_wh`` (image px) to the init's (``TrackerConfig.appearance_ratio``).

        The template crop is first brought to the init box's brightness (a gain, from the
        box's mean intensity, bounded to ``[1/4, 4]``): the look is compared, not the light
        (in a shadow the cosine of the raw crop falls below the cue's ratio on the target).
        """
        center = np.asarray(center_xy, np.float64)
        size = np.asarray(size_wh, np.float64)
        now = _box_brightness(image, center, size)
        gain = 1.0
        if state.init_brightness > 0 and now > 0:
            gain = float(np.clip(state.init_brightness / now, 0.25, 4.0))
        if abs(gain - 1.0) <= 0.05:
            gain = 1.0
        features = self._template_features(image, center, size, state.pad_color_bgr, gain)
        return appearance_similarity(state.init_features, features, core=True)

    def _appearance_checked(self, state: TrackerState, image: np.ndarray
                            ) -> Tuple[TrackerState, bool]:
        """``state`` (the new box) with its appearance similarity recorded (and the reference
        while it forms), and whether the box looks wrong (below ``appearance_ratio`` times the
        reference)."""
        value = self._appearance(state, image, state.center_xy, state.size_wh)
        if state.appearance_ref is None:
            count, total = state.appearance_count + 1, state.appearance_sum + value
            ref = total / count if count >= self.config.appearance_frames else None
            return dataclasses.replace(state, appearance=value, appearance_count=count,
                                       appearance_sum=total, appearance_ref=ref), False
        return (dataclasses.replace(state, appearance=value),
                value < self.config.appearance_ratio * state.appearance_ref)

    def _appearance_passes(self, state: TrackerState, image: np.ndarray,
                           center_xy: np.ndarray, size_wh: np.ndarray) -> bool:
        """The verifier's appearance test of a candidate (True when the cue is off).

        Before the reference has formed (a loss in the first ``appearance_frames`` frames) the
        candidate is held to the init's own similarity, 1: the most demanding reference (a
        formed one is 0.9 to 0.95), so that a loss right after the init does not re-lock on
        whatever scores well (over DDS, default profile, seed 35 re-locked on a card 0.8 m
        away on frame 6 and approached it)."""
        if self.config.appearance_ratio <= 0:
            return True
        reference = 1.0 if state.appearance_ref is None else state.appearance_ref
        value = self._appearance(state, image, center_xy, size_wh)
        return value >= self.config.appearance_ratio * reference

    def _wide_windows(self, state: TrackerState, image_wh: Tuple[int, int], count: int
                      ) -> Tuple[List[Tuple[np.ndarray, np.ndarray]], int]:
        """The wide search's next ``count`` windows from ``state.search_index``: ``([(centre
        (2,), size (w, h)), ...], next search_index)``, image px. The grid passes cycle over
        ``reacquire_wide_scales`` sizes from the size searched for to
        ``reacquire_max_growth`` over the size at the loss (one pass of
        :meth:`search_windows` per size; a larger size has fewer windows)."""
        cfg = self.config
        expected = np.asarray(state.lost_size_wh, np.float64)
        sizes = [expected]
        if cfg.reacquire_wide_scales > 1 and state.lost_scale0 is not None:
            base = expected * (state.lost_scale0 / float(np.sqrt(expected[0] * expected[1])))
            for k in range(1, cfg.reacquire_wide_scales):
                sizes.append(base * np.exp(cfg.reacquire_max_growth * k
                                           / (cfg.reacquire_wide_scales - 1)))
        grid = [(centre, size) for size in sizes
                for centre in self.search_windows(size, image_wh)]
        chosen = [grid[(state.search_index + k) % len(grid)] for k in range(count)]
        return chosen, (state.search_index + count) % len(grid)

    def _growth_factor(self, state: TrackerState, expected_wh: np.ndarray,
                       size_log: float) -> float:
        """The factor growing the search size ``expected_wh`` (w, h) px by ``size_log`` (ln),
        bounded to ``reacquire_max_growth`` over the size at the loss (1.0 without one)."""
        if state.lost_scale0 is None:
            return 1.0
        scale = float(np.sqrt(expected_wh[0] * expected_wh[1]))
        limit = state.lost_scale0 * np.exp(self.config.reacquire_max_growth)
        return float(min(np.exp(size_log), limit / scale))

    def _grown_search_size(self, state: TrackerState, expected_wh: np.ndarray,
                           size_log: float) -> Optional[np.ndarray]:
        """``reacquire_growth_step``: the search size ``(w, h)`` px grown towards a candidate
        regressed ``size_log`` (ln) larger than ``expected_wh``, by at most the step
        (:meth:`_growth_factor`); ``None`` when it cannot grow."""
        factor = self._growth_factor(state, expected_wh,
                                     min(size_log, self.config.reacquire_growth_step))
        if factor <= 1.0 + 1e-6:
            return None
        return np.asarray(expected_wh, np.float64) * factor

    def _aspect_limited(self, size_wh: np.ndarray, new_w: float, new_h: float
                        ) -> Tuple[float, float]:
        """``(w, h)`` with the scale ``sqrt(new_w new_h)`` and an aspect ratio moved from the
        previous one towards ``new_w / new_h`` by ``aspect_rate`` (in log aspect)."""
        scale = np.sqrt(new_w * new_h)
        log_aspect = ((1 - self.config.aspect_rate) * np.log(size_wh[0] / size_wh[1])
                      + self.config.aspect_rate * np.log(new_w / new_h))
        root = float(np.exp(log_aspect / 2))
        return float(scale * root), float(scale / root)

    def _gray(self, image: np.ndarray) -> Optional[np.ndarray]:
        """The frame in grey for ``size_source='flow'`` (once per frame), else ``None``."""
        return flow_scale.to_gray(image) if self.config.size_source == 'flow' else None

    def _relocked_size(self, state: TrackerState, gray: Optional[np.ndarray],
                       found_xy: np.ndarray, expected_wh: np.ndarray, img_w: int,
                       img_h: int) -> np.ndarray:
        """The re-locked box's size ``(w, h)``, px: ``expected_wh`` (the size searched for),
        or with ``reacquire_rescale`` the last trusted box's size times the flow's scale from
        that frame to this one, at the candidate ``found_xy`` (when the flow measures it within
        ``reacquire_max_growth`` of the trusted size; the aspect ratio stays the trusted one).
        """
        size = np.array(expected_wh, np.float64)
        trusted_gray, center, trusted = (state.trusted_gray, state.trusted_center_xy,
                                         state.trusted_size_wh)
        if (not self.config.reacquire_rescale or gray is None or trusted_gray is None
                or center is None or trusted is None or trusted_gray.shape != gray.shape):
            return size
        box = (center[0] - trusted[0] / 2, center[1] - trusted[1] / 2, trusted[0], trusted[1])
        shift = (float(found_xy[0] - center[0]), float(found_xy[1] - center[1]))
        measured = flow_scale.measure_scale(trusted_gray, gray, box, shift)
        if measured is None or abs(np.log(measured.scale)) > self.config.reacquire_max_growth:
            return size
        return np.array(self._clipped_size(float(trusted[0] * measured.scale),
                                           float(trusted[1] * measured.scale), img_w, img_h))

    def _clipped_size(self, w: float, h: float, img_w: int, img_h: int) -> Tuple[float, float]:
        """``(w, h)`` bounded to ``[min_size_px, image size]``, px."""
        return (max(self.config.min_size_px, min(w, img_w)),
                max(self.config.min_size_px, min(h, img_h)))

    def _flow_size(self, state: TrackerState, gray: np.ndarray, center_xy: Tuple[float, float],
                   network_wh: Tuple[float, float], score: float
                   ) -> Optional[Tuple[Tuple[float, float], np.ndarray]]:
        """``((w, h), flow_shape)`` of ``size_source='flow'``; ``None`` (keep the network's
        size and the shape) when the score is below ``low_confidence_score`` or the flow fails.

        The scale is the previous one times the flow's area scale times the change of the
        shape's larger singular value: the box follows the target's range, not its projected
        area, so a card that turns by 35 degrees (area ``cos 35 = 0.82``) keeps the box of its
        unforeshortened side instead of shrinking by ``sqrt(0.82)``. The aspect ratio is the
        network's update's.
        """
        if state.gray is None or state.gray.shape != gray.shape or not (
                score >= self.config.low_confidence_score
                and network_wh[0] > 0 and network_wh[1] > 0):
            return None
        shift = (center_xy[0] - state.center_xy[0], center_xy[1] - state.center_xy[1])
        measured = flow_scale.measure_scale(state.gray, gray, state.box_xywh, shift)
        if measured is None:
            return None
        shape, stretch = self._next_flow_shape(state.flow_shape, measured.linear)
        scale = float(np.sqrt(state.size_wh[0] * state.size_wh[1]) * measured.scale * stretch)
        root_aspect = float(np.sqrt(network_wh[0] / network_wh[1]))
        return (scale * root_aspect, scale / root_aspect), shape

    def _next_flow_shape(self, shape: np.ndarray, linear: np.ndarray
                         ) -> Tuple[np.ndarray, float]:
        """``TrackerState.flow_shape`` after one flow map ``linear`` ``(2, 2)`` (see
        ``TrackerConfig.flow_turn_frames``): composed, normalised to determinant 1, its
        anisotropy decayed and bounded; a map that is itself too anisotropic is left out.
        Also returns the growth of its larger singular value (1 when left out)."""
        cfg = self.config
        step = np.linalg.svd(linear, compute_uv=False)
        if not np.log(step[0] / step[1]) <= _FLOW_TURN_STEP_MAX:
            return shape, 1.0
        u, singular, vt = np.linalg.svd(linear @ shape)
        keep = np.exp(-1.0 / cfg.flow_turn_frames) if cfg.flow_turn_frames > 0 else 0.0
        half = min(keep * np.log(singular[0] / singular[1]), cfg.max_flow_turn) / 2
        stretch = float(np.exp(half) / np.linalg.norm(shape, ord=2))
        return u @ np.diag([np.exp(half), np.exp(-half)]) @ vt, stretch

    def _updated_size_rate(self, state: TrackerState, new_size: np.ndarray,
                           score: float) -> np.ndarray:
        """Running mean of the measured growth ``log(new / previous size)``, bounded.

        Below ``low_confidence_score`` the measured growth is not trusted: the rate decays
        towards zero instead, so a target the tracker is unsure of never keeps growing.
        """
        cfg = self.config
        if not score >= cfg.low_confidence_score:
            return state.size_rate * (1 - cfg.size_rate_gain)
        growth = np.log(new_size / state.size_wh)
        rate = state.size_rate + cfg.size_rate_gain * (growth - state.size_rate)
        return np.clip(rate, -cfg.max_size_rate, cfg.max_size_rate)

    def _lost_on_non_finite(self, state: TrackerState, score: float,
                            gray: Optional[np.ndarray]) -> Tuple[TrackerState, TrackResult]:
        """A step whose chosen output is NaN / inf: the box stays and the status is ``lost``.

        NaN never reaches the state (it would poison every later crop), and a diverged network
        is never reported as ``tracking``. The score is the chosen cell's when finite (the box
        may be the non-finite part), else NaN.
        """
        score = score if np.isfinite(score) else float('nan')
        below = max(state.frames_below_lost + 1, self.config.lost_patience)
        new_state = dataclasses.replace(state, score=score, frames_below_lost=below,
                                        frame_index=state.frame_index + 1, gray=gray)
        if self.config.reacquire_score > 0:
            new_state = self._start_search(new_state, state)
        return new_state, TrackResult(new_state.box_xywh, score, TrackStatus.LOST,
                                      new_state.frame_index)

    def _search(self, state: TrackerState, image: np.ndarray, size_wh: np.ndarray,
                size_correction_log: Optional[np.ndarray] = None
                ) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
        """One search around ``state.center_xy`` at the target size ``size_wh`` (image px).

        Returns the chosen box ``(dx, dy, w, h)`` relative to the centre in image px, the
        score, penalty and penalised score of every cell ``(K,)`` and the chosen cell's index.
        ``size_correction_log`` ``(2,)`` divides every regressed ``(w, h)`` by its ``exp``
        (``size_calibration``; ``None``: the release). Call inside ``np.errstate`` (the
        network may give NaN).
        """
        cfg = self.config
        s_z = self._context_size(size_wh)
        scale_z = cfg.exemplar_size / s_z
        s_x = s_z * (cfg.instance_size / cfg.exemplar_size)
        x_crop = crop_in_format(image, state.center_xy, cfg.instance_size, max(1, round(s_x)),
                                state.pad_color_bgr, self.crop_format)
        outputs = self.backend.track(x_crop, state.features)
        self._check_outputs(outputs)
        if self.box_anchor == 'previous':
            anchors = self._previous_anchors(size_wh * scale_z)
        else:
            anchors = self._anchors(outputs['shape'][0])
        boxes = self._decode(outputs['loc'][0], anchors)
        if size_correction_log is not None:
            boxes[2:] *= np.exp(-size_correction_log).astype(boxes.dtype)[:, None]
        w1, w2, w3 = cfg.score_weights
        # cls3 enters raw (a logit, no sigmoid), as released.
        score = (_softmax_foreground(outputs['cls1'][0]) * np.float32(w1)
                 + _softmax_foreground(outputs['cls2'][0]) * np.float32(w2)
                 + outputs['cls3'][0].reshape(-1) * np.float32(w3)) / 3

        width, height = size_wh
        # The release's scale penalty uses context 0.5 whatever context_amount is.
        scale_change = _change(context_size(boxes[2], boxes[3], CONTEXT_AMOUNT)
                               / context_size(width * scale_z, height * scale_z,
                                              CONTEXT_AMOUNT))
        ratio_change = _change((width / (height + 1e-5)) / (boxes[2] / (boxes[3] + 1e-5)))
        penalty = np.exp(-(ratio_change * scale_change - 1) * cfg.penalty_k)
        pscore = (penalty * score * (1 - cfg.window_influence)
                  + self._window * cfg.window_influence)
        best = int(np.argmax(pscore))
        return boxes[:, best] / scale_z, score, penalty, pscore, best

    def search_box(self, state: TrackerState, image_bgr: np.ndarray,
                   size_wh: Optional[Sequence[float]] = None) -> np.ndarray:
        """The box one search would choose, without a size update or a new state.

        Searches around ``state.center_xy`` at ``size_wh`` (``(w, h)``, image px; default
        ``state.size_wh``) as a step does, and returns the chosen cell's box ``(dx, dy, w, h)``
        float64: the centre's offset from ``state.center_xy`` and the regressed size, image
        px (NaN where the network gives NaN). For measuring the regression alone (teacher
        forcing: ``scripts/size_bias_report.py``, docs/probes.md) and for ``size_calibration``.
        """
        image = check_image_bgr(image_bgr)
        size = np.asarray(state.size_wh if size_wh is None else size_wh, np.float64)
        with np.errstate(invalid='ignore', over='ignore', divide='ignore'):
            return self._search(state, image, size)[0].astype(np.float64)

    def _size_bias_log(self, state: TrackerState, image: np.ndarray) -> np.ndarray:
        """``size_calibration``'s measurement: ``log(regressed / true)`` of ``(w, h)`` of one
        search on the init frame around the init box, whose size is the truth; zero where the
        network's box there is not finite and positive."""
        with np.errstate(invalid='ignore', divide='ignore'):
            bias = np.log(self.search_box(state, image)[2:] / state.size_wh)
        return bias if np.all(np.isfinite(bias)) else np.zeros(2)

    def _size_correction_log(self, state: TrackerState, size_wh: np.ndarray
                             ) -> Optional[np.ndarray]:
        """What divides this step's regressed sizes (log): ``size_calibration`` times the
        init bias, faded with the scale's distance from the init scale; ``None`` when off."""
        cfg = self.config
        if not cfg.size_calibration > 0 or state.init_scale <= 0:
            return None
        distance = abs(np.log(np.sqrt(size_wh[0] * size_wh[1]) / state.init_scale))
        return (cfg.size_calibration * np.exp(-distance / cfg.size_calibration_fade)
                * state.size_bias_log)

    # -- stateful convenience -------------------------------------------------------------
    def init(self, image_bgr: np.ndarray, box_xywh: Sequence[float]) -> None:
        """Start tracking the target in ``box_xywh`` ``(x, y, w, h)`` of ``image_bgr``."""
        self.state = self.start(image_bgr, box_xywh)

    def update(self, image_bgr: np.ndarray) -> TrackResult:
        """Track the current target into the next frame and return its result."""
        if self.state is None:
            raise NotInitializedError('call init(image, box) before update(image)')
        self.state, result = self.step(self.state, image_bgr)
        return result

    def reset(self) -> None:
        """Forget the current target."""
        self.state = None

    # -- rules ----------------------------------------------------------------------------
    def status_for(self, score: float, frames_below_lost: int) -> TrackStatus:
        """Status rule: ``lost`` after ``lost_patience`` consecutive frames with score below
        ``lost_score``; else ``low_confidence`` when the score is below
        ``low_confidence_score``; else ``tracking``.
        """
        cfg = self.config
        if frames_below_lost >= cfg.lost_patience:
            return TrackStatus.LOST
        if score < cfg.low_confidence_score:
            return TrackStatus.LOW_CONFIDENCE
        return TrackStatus.TRACKING

    def _context_size(self, size_wh: np.ndarray) -> float:
        """Side of the template context square (:func:`siamsa_core.geometry.context_size`)."""
        return float(context_size(size_wh[0], size_wh[1], self.config.context_amount))

    def _check_outputs(self, outputs: Dict[str, np.ndarray]) -> None:
        size = self.config.score_size
        for name, channels in (('cls1', 2), ('cls2', 2), ('cls3', 1), ('loc', 4), ('shape', 4)):
            shape = getattr(outputs.get(name), 'shape', None)
            if shape is None or tuple(shape[1:]) != (channels, size, size):
                raise ConfigError(f'network output {name} has shape {shape}; the tracker '
                                  f'config expects (1, {channels}, {size}, {size})')

    def _anchors(self, shape: np.ndarray) -> np.ndarray:
        """Scale-aware anchors ``(4, K)`` ``(cx, cy, w, h)`` from the SA-APN shape map.

        ``shape`` is ``(4, S, S)`` left/right/top/bottom distances in units of
        ``instance // 4`` px; the anchor centre is offset from its grid cell by them.
        """
        return anchors_from_shape(shape.reshape(4, -1), self._grid_x, self._grid_y,
                                  self.config.anchor_scale_px)

    def _previous_anchors(self, size_wh_crop: np.ndarray) -> np.ndarray:
        """Anchors ``(4, K)`` of ``box_anchor='previous'``: every cell centre with the
        previous target size ``size_wh_crop`` ``(w, h)`` in search-crop px."""
        ones = np.ones_like(self._grid_x)
        return np.stack([self._grid_x, self._grid_y, ones * size_wh_crop[0],
                         ones * size_wh_crop[1]]).astype(np.float32)

    @staticmethod
    def _decode(loc: np.ndarray, anchors: np.ndarray) -> np.ndarray:
        """Boxes ``(4, K)`` ``(dx, dy, w, h)`` relative to the search-crop centre, crop px.

        Stored in float32, as the release's in-place decoding into the float32 output does.
        """
        return decode_boxes(loc.reshape(4, -1), anchors)


__all__ = ['SiamSATracker', 'TrackResult', 'TrackerState']
