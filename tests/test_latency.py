"""q1course.latency: the profiler's stages are the article's detector, its latency is the sum of
the stages between capture and command, stamps are the capture times, the pipelined loop lags one
frame, and the latency budget is lesson 3's model."""

import math

import numpy as np
import pytest

from q1course import ASSETS, images, latency, sim, vision

NAMES = sorted(p.stem for p in (ASSETS / "images").glob("*.png") if not p.stem.endswith("_mask"))


@pytest.mark.parametrize("name", NAMES)
def test_profiled_stages_are_the_article_detector(name):
    image = images.load(name)
    laps = []
    got = latency._article_stages(image, laps.append)
    assert laps == ["colour", "inrange", "morphology", "contours"]
    assert got == vision.find_target(image)


def test_profile_loop_latency_is_capture_to_command():
    profile = latency.profile_loop(160, 120, frames=6, seed=2)
    assert profile.frames == 6 and set(profile.seconds) == set(latency.STAGES)
    before_command = ("render", "colour", "inrange", "morphology", "contours", "control")
    total = sum(profile.seconds[s] for s in before_command)
    np.testing.assert_allclose(profile.latency, total, rtol=1e-9, atol=1e-9)
    stamps = [t.stamp for t in profile.targets]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))  # capture times, in order
    medians, p95 = profile.median_ms(), profile.p95_ms()
    assert all(p95[s] >= medians[s] > 0 for s in latency.STAGES)


def test_stamped_keeps_the_detection():
    target = vision.Target(10.0, 20.0, 30.0)
    stamped = latency.stamped(target, 12.5)
    assert stamped.stamp == 12.5 and stamped == target and repr(stamped) == repr(target)
    assert latency.stamped(None, 1.0) is None
    with pytest.raises(ValueError, match="stamp"):
        latency.stamped(target, math.nan)


@pytest.mark.parametrize("pipelined", [False, True])
def test_run_loop_lags_one_frame_when_pipelined(pipelined):
    seen = []

    def detector(bgr):
        seen.append(bgr.copy())
        return vision.find_target(bgr)

    with sim.World(seed=4, width=160, height=120) as world:
        run = latency.run_loop(world, detector, frames=8, pipelined=pipelined)
    expected_lag = [1] * 7 + [0] if pipelined else [0] * 8
    assert run.lag_frames.tolist() == expected_lag
    # every frame's target is the article detector's on that frame (seen[0] is the warm-up)
    assert len(seen) == 9 and len(run.targets) == 8
    for image, target in zip(seen[1:], run.targets):
        assert target == vision.find_target(image)
    assert run.frames_per_second > 0 and np.all(run.latency > 0)


def test_slow_detector_gives_the_article_answer():
    for name in ("test_ball", "near", "half_out", "no_ball"):
        image = images.load(name)
        slow, expected = latency.slow_detector(3)(image), vision.find_target(image)
        if expected is None:
            assert slow is None
            continue
        assert abs(slow.x - expected.x) <= 1 and abs(slow.y - expected.y) <= 1


def test_budget_is_lesson3s_sampled_model():
    fx = 529.08
    one_frame = latency.budget(fx, 1 / 30)
    assert one_frame.delay_frames == pytest.approx(1.0)
    # one whole frame of delay: z^2 - z + K Ts, stable for K Ts < 1, so kp < camera_hz / fx
    assert one_frame.max_stable_kp == pytest.approx(30 / fx, rel=1e-6)
    # 60 degrees of margin in L = K exp(-tau s) / s: K tau = 30 degrees, tau = 1.5 frames
    assert one_frame.recommended_kp == pytest.approx(math.radians(30) / (1.5 / 30) / fx, rel=0.01)
    faster = latency.budget(fx, 0.002)
    assert faster.phase_margin_deg > one_frame.phase_margin_deg
    assert faster.recommended_kp > one_frame.recommended_kp
    with pytest.raises(ValueError, match="seconds"):
        latency.budget(fx, -1.0)


def test_record_frames_are_the_episode_frames():
    with sim.World(seed=1, width=160, height=120) as world:
        frames, episode = latency.record_frames(world, duration=0.3)
    assert frames.shape == (episode.frames, 120, 160, 3)
    for image, x in zip(frames, episode.target_x):
        target = vision.find_target(image)
        assert (math.isnan(x) and target is None) or target.x == x
