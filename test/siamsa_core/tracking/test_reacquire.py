"""Knowing when the track is wrong and finding the target again (TrackerConfig.max_jump,
max_scale_jump, reacquire_score): scripted network outputs, so every case is exact."""

import numpy as np
import pytest

from siamsa_core import ConfigError, SiamSATracker, TrackerConfig, TrackStatus

BOX = (100.0, 80.0, 40.0, 30.0)


class ScriptedSequence:
    """A test double: per ``track`` call the next ``(peak cell, cls3, log size)`` of a script
    (the last one repeats); fixed anchors, a foreground peak at the cell."""

    variant = 'iros22'
    template_size = 127
    search_size = 287

    def __init__(self, script):
        self.script, self.calls = list(script), 0

    def template(self, z_crop):
        return 'features'

    def track(self, x_crop, features):
        peak, cls3, log_size = self.script[min(self.calls, len(self.script) - 1)]
        self.calls += 1
        cls = np.zeros((1, 2, 21, 21), np.float32)
        cls[0, 1][peak] = 8.0
        loc = np.zeros((1, 4, 21, 21), np.float32)
        loc[0, 2:] = log_size
        return {'cls1': cls, 'cls2': cls.copy(), 'cls3': np.full((1, 1, 21, 21), cls3, np.float32),
                'loc': loc, 'shape': np.full((1, 4, 21, 21), 0.5, np.float32)}


def _frame(h=240, w=320):
    return np.random.default_rng(0).integers(0, 256, (h, w, 3), dtype=np.uint8)


def _run(script, frames, **settings):
    tracker = SiamSATracker(ScriptedSequence(script), TrackerConfig.preset('iros22', **settings))
    state = tracker.start(_frame(), BOX)
    results = []
    for _ in range(frames):
        state, result = tracker.step(state, _frame())
        results.append(result)
    return tracker, state, results


CENTRE, FAR = (10, 10), (8, 14)  # FAR: 0.57 box sides away, inside the window


def test_a_jump_with_a_high_score_is_lost_and_the_box_stays():
    script = [(CENTRE, 3.0, 0.0), (FAR, 3.0, 0.0), (CENTRE, 3.0, 0.0)]
    _, _, plain = _run(script, 3)
    assert [r.status for r in plain] == [TrackStatus.TRACKING] * 3
    assert plain[1].box_xywh != plain[0].box_xywh
    _, _, guarded = _run(script, 3, max_jump=0.3)
    assert [r.status for r in guarded] == [TrackStatus.TRACKING, TrackStatus.LOST,
                                           TrackStatus.TRACKING]
    assert guarded[1].box_xywh == guarded[0].box_xywh  # the jump is not followed
    assert guarded[1].score > 0.9  # the score alone would have said tracking


def test_a_scale_jump_is_lost():
    script = [(CENTRE, 3.0, 0.0), (CENTRE, 3.0, 1.5)]
    _, _, plain = _run(script, 2, lr=1.0)
    assert plain[1].status == TrackStatus.TRACKING
    _, _, guarded = _run(script, 2, lr=1.0, max_scale_jump=0.2)
    assert guarded[1].status == TrackStatus.LOST
    assert guarded[1].box_xywh[2:] == guarded[0].box_xywh[2:]


def test_lost_holds_until_a_verified_candidate_then_reacquired():
    # 3 frames of a low score (lost after lost_patience 3), then the target back: every later
    # step runs two searches (around the loss, and the next wide window).
    low, back = (CENTRE, -3.0, 0.0), (CENTRE, 3.0, 0.0)
    script = [low] * 3 + [back] * 20
    settings = dict(reacquire_score=0.8, reacquire_size_tolerance=0.5, reacquire_frames=2)
    tracker, state, results = _run(script, 6, **settings)
    statuses = [r.status for r in results]
    assert statuses[:3] == [TrackStatus.LOW_CONFIDENCE, TrackStatus.LOW_CONFIDENCE,
                            TrackStatus.LOST]
    # frame 4: the first verified pass, frame 5: the second, around the candidate: re-locked
    assert statuses[3:] == [TrackStatus.LOST, TrackStatus.REACQUIRED, TrackStatus.TRACKING]
    assert not state.searching and state.frames_below_lost == 0
    # the re-locked box keeps the size at the loss (the regression's is biased)
    np.testing.assert_allclose(results[4].box_xywh[2:], results[2].box_xywh[2:])
    # without re-acquisition the score rule alone ends lost as soon as the score is back
    _, _, plain = _run(script, 4)
    assert plain[3].status == TrackStatus.TRACKING


def test_the_verifier_refuses_a_candidate_of_another_size():
    low, other = (CENTRE, -3.0, 0.0), (CENTRE, 3.0, 1.0)  # e times larger: not our target
    tracker, state, results = _run([low] * 3 + [other] * 20, 10, reacquire_score=0.8,
                                   reacquire_size_tolerance=0.5)
    assert all(r.status == TrackStatus.LOST for r in results[2:])
    assert state.searching and state.candidate_hits == 0
    # the box waits where the target was lost, at its size then
    np.testing.assert_allclose(state.center_xy, state.lost_center_xy)
    np.testing.assert_allclose(state.size_wh, state.lost_size_wh)


def test_the_wide_search_visits_the_whole_image():
    tracker = SiamSATracker(ScriptedSequence([(CENTRE, 3.0, 0.0)]))
    small = tracker.search_windows((20.0, 15.0), (800, 600))
    assert len(small) > 4
    assert small[:, 0].min() >= 0 and small[:, 0].max() <= 799
    assert small[:, 1].min() >= 0 and small[:, 1].max() <= 599
    # neighbours closer than a search region (so that their score maps overlap)
    region = np.sqrt((20 + 17.5) * (15 + 17.5)) * 287 / 127
    steps = np.diff(np.unique(small[:, 0]))
    assert np.all(steps <= 0.6 * region + 1e-6)
    assert len(tracker.search_windows((400.0, 300.0), (800, 600))) == 1
    # one window per lost step, in turn
    _, state, _ = _run([(CENTRE, -3.0, 0.0)] * 10, 6, reacquire_score=0.8)
    assert state.searching and state.search_index == 3


def test_bad_settings_fail():
    for changes in ({'max_jump': -1.0}, {'reacquire_score': float('nan')},
                    {'reacquire_frames': 0}, {'reacquire_size_tolerance': -0.1}):
        with pytest.raises(ConfigError):
            TrackerConfig(**changes)


def test_a_candidate_that_looks_best_larger_grows_the_search_size_smaller_is_refused():
    low, back, better = (CENTRE, -3.0, 0.0), (CENTRE, 3.0, 0.0), (CENTRE, 4.0, 0.0)
    settings = dict(reacquire_score=0.8, reacquire_size_tolerance=0.5, reacquire_scale_step=0.5,
                    reacquire_max_growth=0.3)
    # frame 4's calls: the local search, the wide window, the scale test smaller then larger
    tracker, state, results = _run([low] * 3 + [back, back, back, better], 4, **settings)
    _, at_loss, _ = _run([low] * 3, 3, **settings)
    assert results[3].status == TrackStatus.LOST and state.searching
    np.testing.assert_allclose(state.lost_size_wh, at_loss.lost_size_wh * np.exp(0.25))
    # bounded by reacquire_max_growth over the size at the loss
    _, grown, _ = _run([low] * 3 + [back, back, back, better] * 3, 6, **settings)
    np.testing.assert_allclose(np.sqrt(np.prod(grown.lost_size_wh)),
                               at_loss.lost_scale0 * np.exp(0.3))
    # a candidate that looks best smaller is refused and the size stays
    _, refused, _ = _run([low] * 3 + [back, back, better], 4, **settings)
    np.testing.assert_allclose(refused.lost_size_wh, at_loss.lost_size_wh)
    assert refused.candidate_hits == 0


def _textured(h=240, w=320):
    """A smooth random texture (corners the flow can follow), BGR uint8."""
    import cv2

    noise = np.random.default_rng(3).uniform(0, 255, (h // 4, w // 4)).astype(np.float32)
    grey = cv2.resize(cv2.GaussianBlur(noise, (0, 0), 1.0), (w, h),
                      interpolation=cv2.INTER_CUBIC)
    return np.repeat(np.clip(grey, 0, 255).astype(np.uint8)[..., None], 3, axis=2)


def _zoomed(image, factor, center_xy):
    """``image`` magnified by ``factor`` about ``center_xy`` (the target came closer)."""
    import cv2

    matrix = cv2.getRotationMatrix2D(tuple(float(c) for c in center_xy), 0.0, factor)
    return cv2.warpAffine(image, matrix, image.shape[1::-1], flags=cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REFLECT)


@pytest.mark.parametrize('rescale', [True, False])
def test_the_relocked_box_is_rescaled_by_the_flow_since_the_last_trusted_frame(rescale):
    # Trusted on frame 1, lost on frames 2-4 while the target grows by 15 % (the vehicle
    # coasts on), found again on 5 and re-locked on 6: with reacquire_rescale the re-locked
    # box has grown with the target, without it it keeps the size searched for.
    low, back = (CENTRE, -3.0, 0.0), (CENTRE, 3.0, 0.0)
    box = (110.0, 80.0, 100.0, 80.0)
    center = (box[0] + box[2] / 2, box[1] + box[3] / 2)
    base = _textured()
    settings = dict(reacquire_score=0.8, reacquire_size_tolerance=0.5,
                    reacquire_scale_step=0.0, size_source='flow', reacquire_rescale=rescale)
    tracker = SiamSATracker(ScriptedSequence([back] + [low] * 3 + [back] * 10),
                            TrackerConfig.preset('iros22', **settings))
    state = tracker.start(base, box)
    results = []
    for index in range(1, 7):
        image = base if index == 1 else _zoomed(base, 1.15, center)
        state, result = tracker.step(state, image)
        results.append(result)
    assert [r.status for r in results] == [TrackStatus.TRACKING] + [
        TrackStatus.LOW_CONFIDENCE] * 2 + [TrackStatus.LOST] * 2 + [TrackStatus.REACQUIRED]
    trusted = np.sqrt(np.prod(results[0].box_xywh[2:]))
    relocked = np.sqrt(np.prod(results[-1].box_xywh[2:]))
    assert relocked / trusted == pytest.approx(1.15 if rescale else 1.0, abs=0.02)
    assert state.trusted_gray is state.gray  # the re-lock frame is the new trusted one


class LookingSequence(ScriptedSequence):
    """ScriptedSequence whose template features are the crop's mean colours over a 4 x 4 grid,
    centred on mid-grey (a network's maps are signed): the appearance cue sees what is in the
    box."""

    def template(self, z_crop):
        crop = np.asarray(z_crop, np.float64)[0].mean(axis=0)  # (1, 3, H, W) -> (H, W)
        h, w = crop.shape
        cells = [crop[i * h // 4:(i + 1) * h // 4, j * w // 4:(j + 1) * w // 4]
                 for i in range(4) for j in range(4)]
        return (np.array([c.mean() for c in cells]) - 128.0,)


def _target_frame(occluded=False):
    """A grey frame with the target (a bright patch in ``BOX``), or an occluder (dark) there."""
    frame = np.full((240, 320, 3), 128, np.uint8)
    x, y, w, h = (int(v) for v in BOX)
    frame[y:y + h, x:x + w] = 40 if occluded else 230
    return frame


def _run_images(sequence, images, **settings):
    tracker = SiamSATracker(sequence, TrackerConfig.preset('iros22', **settings))
    state = tracker.start(_target_frame(), BOX)
    results = []
    for image in images:
        state, result = tracker.step(state, image)
        results.append(result)
    return tracker, state, results


def test_appearance_similarity_is_the_cosine_of_the_first_parts():
    from siamsa_core.tracking.tracker import appearance_similarity

    a, b = np.array([1.0, 0.0, 1.0]), np.array([1.0, 1.0, 1.0])
    assert appearance_similarity((a, 'rest'), (b, 'other')) == pytest.approx(2 / np.sqrt(6))
    assert appearance_similarity({'z': a}, {'z': a}) == pytest.approx(1.0)
    assert appearance_similarity(a, np.zeros(3)) == 0.0


def test_an_occluder_with_a_high_score_is_lost_by_its_look_and_the_box_stays():
    script = [(CENTRE, 3.0, 0.0)]
    images = [_target_frame()] * 3 + [_target_frame(occluded=True)] + [_target_frame()]
    _, _, plain = _run_images(LookingSequence(script), images)
    assert all(r.status == TrackStatus.TRACKING for r in plain)  # the score says tracking
    _, state, cued = _run_images(LookingSequence(script), images, appearance_ratio=0.9,
                                 appearance_frames=2)
    assert [r.status for r in cued] == ([TrackStatus.TRACKING] * 3
                                        + [TrackStatus.LOST, TrackStatus.TRACKING])
    assert cued[3].box_xywh == cued[2].box_xywh
    assert state.appearance_ref == pytest.approx(1.0, abs=0.02) and state.appearance_count == 2
    # the reference forms over appearance_frames first: an occluder before it decides nothing
    _, early, _ = _run_images(LookingSequence(script), [_target_frame(occluded=True)],
                              appearance_ratio=0.9, appearance_frames=2)
    assert early.appearance_ref is None and not early.searching


def test_the_verifier_refuses_a_candidate_that_does_not_look_like_the_target():
    low, back = (CENTRE, -3.0, 0.0), (CENTRE, 3.0, 0.0)
    script = [back] * 2 + [low] * 3 + [back] * 10
    settings = dict(reacquire_score=0.8, reacquire_size_tolerance=0.5, reacquire_frames=1,
                    reacquire_scale_step=0.0, appearance_ratio=0.9, appearance_frames=2)
    images = [_target_frame()] * 5 + [_target_frame(occluded=True)] * 3 + [_target_frame()]
    _, state, results = _run_images(LookingSequence(script), images, **settings)
    assert [r.status for r in results[5:]] == [TrackStatus.LOST] * 3 + [TrackStatus.REACQUIRED]
    assert not state.searching


def test_cue_patience_holds_the_box_as_low_confidence_before_lost():
    one = [(CENTRE, 3.0, 0.0), (FAR, 3.0, 0.0), (CENTRE, 3.0, 0.0)]
    _, _, results = _run(one, 3, max_jump=0.3, cue_patience=2)
    assert [r.status for r in results] == [TrackStatus.TRACKING, TrackStatus.LOW_CONFIDENCE,
                                           TrackStatus.TRACKING]
    assert results[1].box_xywh == results[0].box_xywh  # held, not followed
    two = [(CENTRE, 3.0, 0.0), (FAR, 3.0, 0.0), (FAR, 3.0, 0.0), (CENTRE, 3.0, 0.0)]
    _, _, results = _run(two, 3, max_jump=0.25, cue_patience=2)
    assert [r.status for r in results] == [TrackStatus.TRACKING, TrackStatus.LOW_CONFIDENCE,
                                           TrackStatus.LOST]


def test_a_held_box_allows_the_motion_of_the_frames_it_was_held():
    # FAR is 0.57 box sides from the search centre. Held for one frame, the box is two frames
    # old on the next, so max_jump 0.3 allows 0.6 sides there: the target moved on meanwhile.
    two = [(CENTRE, 3.0, 0.0), (FAR, 3.0, 0.0), (FAR, 3.0, 0.0), (CENTRE, 3.0, 0.0)]
    _, state, results = _run(two, 3, max_jump=0.3, cue_patience=2)
    assert [r.status for r in results] == [TrackStatus.TRACKING, TrackStatus.LOW_CONFIDENCE,
                                           TrackStatus.TRACKING]
    assert results[2].box_xywh != results[1].box_xywh and state.cue_frames == 0


@pytest.mark.parametrize('step', [0.0, 0.2])
def test_a_larger_candidate_grows_the_search_towards_its_size(step):
    # Lost on frame 3; on frame 4 a candidate regressed about e^0.5 larger than the size
    # searched for (beyond the 0.2 tolerance); from frame 5 on one of that size.
    low, larger, fits = (CENTRE, -3.0, 0.0), (CENTRE, 3.0, 0.5), (CENTRE, 3.0, 0.0)
    settings = dict(reacquire_score=0.8, reacquire_size_tolerance=0.2, reacquire_frames=1,
                    reacquire_scale_step=0.0, reacquire_growth_step=step)
    _, at_loss, _ = _run([low] * 3, 3, **settings)
    # frame 4: two searches (around the loss, a wide window) see the larger candidate
    _, state, results = _run([low] * 3 + [larger] * 2 + [fits] * 4, 5, **settings)
    if step == 0:  # refused: the size stays, and the later fitting candidate re-locks
        _, refused, _ = _run([low] * 3 + [larger] * 2, 4, **settings)
        assert refused.searching
        np.testing.assert_allclose(refused.lost_size_wh, at_loss.lost_size_wh)
        np.testing.assert_allclose(results[4].box_xywh[2:], at_loss.lost_size_wh)
        return
    assert [r.status for r in results[3:]] == [TrackStatus.LOST, TrackStatus.REACQUIRED]
    np.testing.assert_allclose(results[4].box_xywh[2:],
                               np.array(at_loss.lost_size_wh) * np.exp(0.2))


def test_growth_rounds_search_again_at_the_grown_size_in_the_same_frame():
    # Frame 4 (lost since frame 3): two searches see a candidate regressed e^0.5 larger; with
    # reacquire_growth_rounds 2 a third search around it at the size grown by the 0.2 step
    # follows in that frame. When it fits, frame 4 re-locks at the grown size.
    low, larger, fits = (CENTRE, -3.0, 0.0), (CENTRE, 3.0, 0.5), (CENTRE, 3.0, 0.0)
    settings = dict(reacquire_score=0.8, reacquire_size_tolerance=0.2, reacquire_frames=1,
                    reacquire_scale_step=0.0, reacquire_growth_step=0.2)
    _, at_loss, _ = _run([low] * 3, 3, **settings)
    grown = np.array(at_loss.lost_size_wh) * np.exp(0.2)
    script = [low] * 3 + [larger] * 2 + [fits] * 4
    _, _, once = _run(script, 4, **settings)
    assert once[3].status == TrackStatus.LOST  # one growth a frame: the fit is searched later
    _, _, twice = _run(script, 4, reacquire_growth_rounds=2, **settings)
    assert twice[3].status == TrackStatus.REACQUIRED
    np.testing.assert_allclose(twice[3].box_xywh[2:], grown)
    # Still larger at the grown size: grown once more for the next frame, which re-locks.
    _, state, later = _run([low] * 3 + [larger] * 3 + [fits] * 4, 4, reacquire_growth_rounds=2,
                           **settings)
    assert later[3].status == TrackStatus.LOST
    np.testing.assert_allclose(state.lost_size_wh, grown * np.exp(0.2))
    _, _, after = _run([low] * 3 + [larger] * 3 + [fits] * 4, 5, reacquire_growth_rounds=2,
                       **settings)
    assert after[4].status == TrackStatus.REACQUIRED
    np.testing.assert_allclose(after[4].box_xywh[2:], grown * np.exp(0.2))


def test_the_wide_search_cycles_over_larger_sizes():
    tracker = SiamSATracker(ScriptedSequence([(CENTRE, -3.0, 0.0)]), TrackerConfig.preset(
        'iros22', reacquire_score=0.8, reacquire_wide_scales=3, reacquire_max_growth=0.6))
    _, state, _ = _run([(CENTRE, -3.0, 0.0)] * 3, 3, reacquire_score=0.8)
    size = state.lost_size_wh
    counts = [len(tracker.search_windows(size * np.exp(g), (320, 240))) for g in (0, 0.3, 0.6)]
    seen = []
    for index in range(sum(counts) + 1):
        probe = state.copy()
        probe.search_index = index
        [(_, searched)], following = tracker._wide_windows(probe, (320, 240), 1)
        seen.append(round(float(np.sqrt(np.prod(searched / size))), 6))
        assert following == (index + 1) % sum(counts)
    expected = [round(float(np.exp(g)), 6) for g, n in zip((0, 0.3, 0.6), counts)
                for _ in range(n)]
    assert seen == expected + expected[:1]


def test_bad_cue_settings_fail():
    for changes in ({'cue_patience': 0}, {'appearance_frames': 0}, {'appearance_ratio': -0.5},
                    {'reacquire_wide_scales': 0}, {'reacquire_growth_step': float('nan')},
                    {'reacquire_growth_rounds': 0}):
        with pytest.raises(ConfigError):
            TrackerConfig(**changes)


def test_a_scale_probe_must_beat_the_candidate_by_the_margin():
    # frame 4's calls: the local search, the wide window, the scale test smaller then larger;
    # the larger probe scores a little higher (cls3 3.1 against 3.0).
    low, back, slightly = (CENTRE, -3.0, 0.0), (CENTRE, 3.0, 0.0), (CENTRE, 3.1, 0.0)
    settings = dict(reacquire_score=0.8, reacquire_size_tolerance=0.5, reacquire_frames=1,
                    reacquire_scale_step=0.5)
    script = [low] * 3 + [back, back, back, slightly] + [back] * 10
    _, refused, results = _run(script, 4, **settings)
    assert results[3].status == TrackStatus.LOST and refused.searching
    w3 = TrackerConfig.preset('iros22').score_weights[2]
    _, state, results = _run(script, 4, reacquire_scale_margin=0.2 * w3 / 3, **settings)
    assert results[3].status == TrackStatus.REACQUIRED and not state.searching
    with pytest.raises(ConfigError):
        TrackerConfig(reacquire_scale_margin=-0.1)


def test_the_appearance_compares_the_box_cells_and_the_look_not_the_light():
    from siamsa_core.tracking.tracker import appearance_similarity

    # core: only the central cells of a map (a quarter of each side in from the edges)
    a = np.zeros((1, 2, 8, 8))
    a[..., 2:6, 2:6] = 1.0
    b = a.copy()
    b[..., 0, :] = 5.0  # context only
    assert appearance_similarity((a,), (b,)) < 0.9
    assert appearance_similarity((a,), (b,), core=True) == pytest.approx(1.0)
    # the same target at half the light: the crop is brought to the init's brightness first
    tracker = SiamSATracker(LookingSequence([(CENTRE, 3.0, 0.0)]),
                            TrackerConfig.preset('iros22', appearance_ratio=0.9))
    lit = _textured()
    state = tracker.start(lit, BOX)
    centre = np.array([BOX[0] + (BOX[2] - 1) / 2, BOX[1] + (BOX[3] - 1) / 2])
    dark = (lit * 0.5).astype(np.uint8)
    assert tracker._appearance(state, lit, centre, np.array(BOX[2:])) == pytest.approx(1.0)
    assert tracker._appearance(state, dark, centre, np.array(BOX[2:])) > 0.99
    raw = appearance_similarity(state.init_features, tracker._template_features(
        dark, centre, np.array(BOX[2:]), state.pad_color_bgr))
    assert raw < 0.9  # the double's raw look of the dark crop differs


def test_more_wide_windows_per_lost_frame():
    _, state, _ = _run([(CENTRE, -3.0, 0.0)] * 10, 6, reacquire_score=0.8, reacquire_windows=3)
    assert state.searching and state.search_index == 9  # 3 lost steps, 3 windows each
    with pytest.raises(ConfigError):
        TrackerConfig(reacquire_windows=0)


def test_a_loss_before_the_look_is_known_holds_candidates_to_the_init_look():
    # lost on the first frames (appearance_frames 10: no reference yet); the dark occluder
    # scores like the target and is refused, the target itself re-locks
    low, back = (CENTRE, -3.0, 0.0), (CENTRE, 3.0, 0.0)
    script = [low] * 3 + [back] * 10
    settings = dict(reacquire_score=0.8, reacquire_size_tolerance=0.5, reacquire_frames=1,
                    reacquire_scale_step=0.0, appearance_ratio=0.9, appearance_frames=10)
    images = [_target_frame()] * 3 + [_target_frame(occluded=True)] * 3 + [_target_frame()]
    _, state, results = _run_images(LookingSequence(script), images, **settings)
    assert state.appearance_ref is None
    assert [r.status for r in results[2:]] == [TrackStatus.LOST] * 4 + [TrackStatus.REACQUIRED]
