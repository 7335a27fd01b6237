"""Closed-loop approach: the simulator's camera flown by velocity commands (numpy / OpenCV).

The pieces that need no ROS: the vehicle (:class:`Vehicle`: a first-order velocity response to
the commanded camera velocity, actuation latency, wind as an Ornstein-Uhlenbeck velocity
gust), the camera (:class:`ClosedLoopCamera`: renders the target at any relative position with
the approach renderer's scene, camera model and image disturbances) and the scoring of an
episode (:func:`score_episode`) and of a run (:func:`summarise`). ``siamsa_ros.closed_loop``
puts the tracker and the controller nodes in the loop over DDS.

Frames: the target is fixed in the world; the camera keeps its orientation (the controller
commands only linear velocity), so the target's position in the camera optical frame (REP 103:
x right, y down, z forward, m) changes by ``-(v_camera + v_wind) dt``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import cv2
import numpy as np

from siamsa_core.errors import ConfigError
from siamsa_core.sim import approach as _approach
from siamsa_core.sim.approach import PROFILES, ApproachConfig, CameraIntrinsics

CLOSED_LOOP_PROFILES = ('calm', 'default', 'stress')


@dataclass(frozen=True)
class ClosedLoopConfig:
    """One closed-loop episode.

    Attributes:
        profile: the simulator profile of the image disturbances (``calm``, ``default``,
            ``stress``) and of the wind (none, gusts, strong gusts).
        seed: seed of the scene, the start position, the wind and the sensor noise.
        duration_s: length of the episode, s.
        rate_hz: camera frame rate, Hz.
        start_range_m: range at the start, m; the start is also offset laterally by up to
            ``start_lateral_m`` in X and Y.
        standoff_m: the controller's goal range, m (success is judged against it).
        latency_s: actuation latency: a command acts this long after its image was taken, s.
        velocity_tau_s: time constant of the vehicle's first-order velocity response, s.
        wind_mps: standard deviation of the wind gust velocity (0 for ``calm``), m/s; ``None``:
            0.02 m/s for ``default``, 0.05 m/s for ``stress``.
        wind_tau_s: correlation time of the gusts, s.
        contact_m: a true range below this is contact (a failure), m.
        range_tolerance_m / lateral_tolerance_m: success at the end: ``|Z - standoff|`` and
            ``sqrt(X^2 + Y^2)`` within these, m.
        camera: intrinsics (default 800x600, fx = fy = 620 px).
    """

    profile: str = 'default'
    seed: int = 0
    duration_s: float = 15.0
    rate_hz: float = 10.0
    start_range_m: float = 2.5
    start_lateral_m: float = 0.15
    standoff_m: float = 0.5
    latency_s: float = 0.1
    velocity_tau_s: float = 0.3
    wind_mps: Optional[float] = None
    wind_tau_s: float = 2.0
    contact_m: float = 0.2
    range_tolerance_m: float = 0.05
    lateral_tolerance_m: float = 0.03
    camera: CameraIntrinsics = dataclasses.field(default_factory=CameraIntrinsics)

    def __post_init__(self) -> None:
        if self.profile not in CLOSED_LOOP_PROFILES:
            raise ConfigError(f'profile must be one of {CLOSED_LOOP_PROFILES}, got '
                              f'{self.profile!r}')
        if not (self.duration_s > 0 and self.rate_hz > 0 and self.start_range_m
                > self.standoff_m > self.contact_m > 0 and self.velocity_tau_s > 0
                and self.latency_s >= 0):
            raise ConfigError('need duration_s, rate_hz, velocity_tau_s > 0, latency_s >= 0 '
                              'and start_range_m > standoff_m > contact_m > 0')

    @property
    def frames(self) -> int:
        """Frames of the episode (the first one at t = 0)."""
        return int(round(self.duration_s * self.rate_hz)) + 1

    @property
    def wind_sigma_mps(self) -> float:
        """The wind gust standard deviation of this config, m/s."""
        if self.wind_mps is not None:
            return float(self.wind_mps)
        return {'calm': 0.0, 'default': 0.02, 'stress': 0.05}[self.profile]


class Vehicle:
    """The camera's motion: commanded velocity -> (latency) -> first-order response + wind.

    ``position_m`` is the target's position in the camera optical frame, m; ``velocity_mps``
    the camera's velocity, m/s. Commands are ``(time_s, (3,) m/s)``; each acts from
    ``time_s + latency_s`` on.
    """

    def __init__(self, config: ClosedLoopConfig, rng: np.random.Generator) -> None:
        self.config = config
        lateral = rng.uniform(-1, 1, 2) * config.start_lateral_m
        self.position_m = np.array([lateral[0], lateral[1], config.start_range_m])
        self.velocity_mps = np.zeros(3)
        self.wind_mps = np.zeros(3)
        self.time_s = 0.0
        self._rng = rng
        self._commands: List = []

    def command(self, time_s: float, velocity_mps: Sequence[float]) -> None:
        """Queue a command issued for the image of ``time_s``."""
        self._commands.append((time_s + self.config.latency_s,
                               np.asarray(velocity_mps, np.float64)))

    def _active(self, time_s: float) -> np.ndarray:
        active = np.zeros(3)
        for start_s, velocity in self._commands:
            if start_s <= time_s + 1e-9:
                active = velocity
        return active

    def advance(self, dt_s: float, substeps: int = 10) -> None:
        """Integrate ``dt_s`` seconds (exact first-order response per substep)."""
        cfg = self.config
        h = dt_s / substeps
        decay = math.exp(-h / cfg.velocity_tau_s)
        wind_decay = math.exp(-h / cfg.wind_tau_s)
        wind_kick = cfg.wind_sigma_mps * math.sqrt(1 - wind_decay ** 2)
        for _ in range(substeps):
            target = self._active(self.time_s)
            self.velocity_mps = target + (self.velocity_mps - target) * decay
            self.wind_mps = self.wind_mps * wind_decay + wind_kick * self._rng.standard_normal(3)
            self.position_m = self.position_m - (self.velocity_mps + self.wind_mps) * h
            self.time_s += h
        self._commands = [c for c in self._commands if c[0] > self.time_s - 1.0] or \
            self._commands[-1:]


class ClosedLoopCamera:
    """Renders the target at any position with the approach renderer's scene and camera.

    Uses the photo scene, camera noise, vignette, blur and (per ``profile``) the image
    disturbances of :mod:`siamsa_core.sim.approach` (illumination, motion blur, viewpoint,
    and for ``stress`` occlusion, low light, the stick, distractors). The renderer's per-frame
    steps are its private helpers, reused here as they are.
    """

    def __init__(self, config: ClosedLoopConfig) -> None:
        self.config = config
        frames = config.frames
        dist = PROFILES[config.profile]
        self.disturbances = dist
        self.approach = ApproachConfig(camera=config.camera, frames=frames,
                                       start_range_m=config.start_range_m,
                                       end_range_m=config.standoff_m * 0.9,
                                       disturbances=dist, seed=config.seed)
        motion_rng, texture_rng, self._noise_rng = (
            np.random.default_rng(s) for s in np.random.SeedSequence(
                [config.seed, 15]).spawn(3))
        self.scene = _approach.photo_scene(self.approach, texture_rng)
        cam = config.camera
        self._vignette = _approach.vignette(cam)
        self._margin = 32
        self._noise = self._noise_rng.standard_normal(
            (cam.height + 2 * self._margin, cam.width + 2 * self._margin, 3), dtype=np.float32)
        # Viewpoint: the card turns by up to 25 deg and back over the episode's first half.
        self._yaw_sign = motion_rng.choice([-1.0, 1.0])
        first_half = max(2, frames // 2)
        self.occlusion = (_approach.Episode(motion_rng, first_half, 6, 10)
                          if dist.occlusion else None)
        self.stick = (_approach.Episode(motion_rng, first_half, 4, 6)
                      if dist.stick_attack else None)
        self.shadow = (_approach.Episode(motion_rng, first_half, 8, 14)
                       if dist.low_light else None)
        self._lights = motion_rng.uniform(0, 2 * np.pi)
        self._previous = None
        half_w, half_h = (s / 2 for s in self.approach.object_size_m)
        self._corners = np.array([[-half_w, -half_h, 0], [half_w, -half_h, 0],
                                  [half_w, half_h, 0], [-half_w, half_h, 0]])

    def yaw(self, index: int) -> float:
        """The card's yaw at frame ``index``, rad."""
        if not self.disturbances.viewpoint:
            return 0.0
        phase = min(1.0, index / max(1, self.config.frames // 2))
        return float(np.deg2rad(25.0) * np.sin(np.pi * phase) * self._yaw_sign)

    def render(self, index: int, position_m: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """``(image (H, W, 3) uint8 BGR, truth box xywh px (NaN out of view))`` of one frame."""
        cam, dist, scene = self.config.camera, self.disturbances, self.scene
        position = np.asarray(position_m, np.float64)
        wall_z = position[2] + self.approach.background_range_m
        frame = _approach.render_wall(scene, position, wall_z, cam)
        if dist.distractors:
            for offset, mip in zip((-0.55, 0.6), scene.distractors):
                center = np.array([position[0] + offset, position[1] + 0.1 * offset,
                                   wall_z - 0.05])
                _approach.composite(frame, mip,
                                    _approach.project_points(self._corners + center, cam))
        corners = self._corners @ _approach.rotation_y(self.yaw(index)).T + position
        projected = _approach.project_points(corners, cam)
        _approach.composite(frame, scene.target, projected)
        if self.occlusion is not None and self.occlusion.phase(index) is not None:
            box = _approach.box_from_position(position, self.approach.object_size_m, cam)
            cover = 0.25 + 0.35 * np.sin(np.pi * self.occlusion.phase(index))
            _approach._paste(frame, scene.occluder, int(box[0] + box[2] * (1 - cover)),
                             int(box[1] - 0.2 * box[3]), int(box[0] + 1.3 * box[2]),
                             int(box[1] + 1.2 * box[3]))
        if self.stick is not None and self.stick.phase(index) is not None:
            _approach._draw_stick(frame, self.stick.phase(index), cam)
        gain, noise_scale = 1.0, 1.0
        if dist.illumination:
            gain *= 0.8 + 0.25 * np.sin(2 * np.pi * index / self.config.frames * 1.5
                                        + self._lights)
        if self.shadow is not None and self.shadow.phase(index) is not None:
            gain *= 0.3 + 0.3 * abs(2 * self.shadow.phase(index) - 1)
            noise_scale = 2.4
        frame *= self._vignette * np.float32(gain)
        sigma = np.sqrt(frame * np.float32(0.05) + np.float32(2.25)) * np.float32(noise_scale)
        dy, dx = (int(v) for v in self._noise_rng.integers(0, 2 * self._margin + 1, 2))
        frame += sigma * self._noise[dy:dy + cam.height, dx:dx + cam.width]
        frame = np.clip(frame, 0, 255).astype(np.uint8)
        if dist.motion_blur and self._previous is not None:
            moves = projected - self._previous
            frame = _approach._motion_blur(frame, moves[np.argmax(np.hypot(*moves.T))])
        self._previous = projected
        frame = cv2.GaussianBlur(frame, (3, 3), 0.5)
        box, _ = _approach._clipped_box(projected, cam)
        return frame, box


# Tracker statuses with a box the controller acts on (siamsa_core.control.controller).
VALID_STATUSES = ('tracking', 'low_confidence', 'reacquired')


def _entries(values: Sequence[str], name: str) -> int:
    """How many times ``values`` changed to ``name``."""
    return sum(1 for a, b in zip([''] + list(values[:-1]), values) if b == name and a != name)


def score_episode(config: ClosedLoopConfig, times_s: Sequence[float],
                  true_m: np.ndarray, statuses: Sequence[str],
                  modes: Optional[Sequence[str]] = None) -> Dict[str, object]:
    """Figures of one episode from the true target positions ``(n, 3)`` per frame.

    ``success``: the final range within ``range_tolerance_m`` of the standoff, the final
    lateral error within ``lateral_tolerance_m`` and no contact (minimum range above
    ``contact_m``). ``time_to_standoff_s``: the first time both tolerances held (None if
    never). ``tracking_losses``: how many times the tracker's status became ``lost``;
    ``reacquisitions``: frames with status ``reacquired``; ``time_without_estimate_s``: the
    frames after the first whose status is not one the controller acts on
    (:data:`VALID_STATUSES`; ``none``, a status the DDS harness did not receive in time, is
    left out), times the frame period. With the controller's ``modes`` per
    frame: ``ttc_guard_triggers`` and ``backoffs``, how many times the mode became
    ``ttc_guard`` / ``backing_off`` (None without modes).
    """
    true_m = np.asarray(true_m, np.float64)
    ranges = true_m[:, 2]
    lateral = np.hypot(true_m[:, 0], true_m[:, 1])
    within = ((np.abs(ranges - config.standoff_m) <= config.range_tolerance_m)
              & (lateral <= config.lateral_tolerance_m))
    first = int(np.argmax(within)) if within.any() else None
    losses = sum(1 for a, b in zip(['tracking'] + list(statuses[:-1]), statuses)
                 if b == 'lost' and a != 'lost')
    final_range, final_lateral = float(ranges[-1]), float(lateral[-1])
    min_range = float(ranges.min())
    contact = min_range < config.contact_m
    success = (abs(final_range - config.standoff_m) <= config.range_tolerance_m
               and final_lateral <= config.lateral_tolerance_m and not contact)
    # 'none': the DDS harness had not received that frame's status (not the tracker's answer)
    blind = sum(1 for s in statuses[1:] if s not in VALID_STATUSES and s != 'none')
    return {'seed': config.seed, 'success': bool(success), 'final_range_m': final_range,
            'final_range_error_m': final_range - config.standoff_m,
            'final_lateral_m': final_lateral, 'min_range_m': min_range, 'contact': contact,
            'time_to_standoff_s': None if first is None else float(times_s[first]),
            'tracking_losses': losses, 'frames': len(ranges),
            'reacquisitions': sum(1 for s in statuses if s == 'reacquired'),
            'time_without_estimate_s': blind / config.rate_hz,
            'ttc_guard_triggers': None if modes is None else _entries(modes, 'ttc_guard'),
            'backoffs': None if modes is None else _entries(modes, 'backing_off')}


def summarise(episodes: Sequence[Dict[str, object]]) -> Dict[str, object]:
    """Run figures: ``success_rate`` in 0..1 and medians / extremes over the episodes."""
    def values(name):
        return np.array([e[name] for e in episodes if e[name] is not None], np.float64)

    times = values('time_to_standoff_s')
    return {'episodes': len(episodes),
            'success_rate': float(np.mean([e['success'] for e in episodes])),
            'contacts': int(sum(e['contact'] for e in episodes)),
            'final_range_error_median_m': float(np.median(np.abs(values('final_range_error_m')))),
            'final_range_error_max_m': float(np.max(np.abs(values('final_range_error_m')))),
            'final_lateral_median_m': float(np.median(values('final_lateral_m'))),
            'final_lateral_max_m': float(np.max(values('final_lateral_m'))),
            'min_range_m': float(np.min(values('min_range_m'))),
            'time_to_standoff_median_s': float(np.median(times)) if times.size else None,
            'reached_standoff': int(times.size),
            'tracking_losses': int(sum(e['tracking_losses'] for e in episodes)),
            'reacquisitions': int(sum(e.get('reacquisitions', 0) for e in episodes)),
            'time_without_estimate_s': float(sum(e.get('time_without_estimate_s', 0.0)
                                                 for e in episodes)),
            'time_without_estimate_max_s': float(max(e.get('time_without_estimate_s', 0.0)
                                                     for e in episodes)),
            'ttc_guard_triggers': _total(episodes, 'ttc_guard_triggers'),
            'backoffs': _total(episodes, 'backoffs')}


def _total(episodes: Sequence[Dict[str, object]], name: str) -> Optional[int]:
    """The sum of ``name`` over the episodes (None when no episode has it)."""
    values = [e.get(name) for e in episodes if e.get(name) is not None]
    return int(sum(values)) if values else None


__all__ = ['CLOSED_LOOP_PROFILES', 'VALID_STATUSES', 'ClosedLoopCamera', 'ClosedLoopConfig',
           'Vehicle', 'score_episode', 'summarise']
