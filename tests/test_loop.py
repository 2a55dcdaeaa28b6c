"""The closed loop (q1course.loop): the Episode summary against hand-made episodes, seeded MuJoCo
episodes against the world's ground truth, the safety and on_frame hooks; lesson 4's measurements
(q1course.experiments) against closed forms and lesson 3; video and the command line
(q1course.replay).

Episodes run at 320x240 (about 3x cheaper to render than 640x480; the controller is scaled to
the width, so the loop steers the same) and stop when the ball is reached.
"""

import math

import numpy as np
import pytest

from q1course import analysis, experiments, loop, replay, sim, vision
from q1course.controller import PController, Twist

R, B = 0.033, 0.15  # the Q1's wheel radius and track (m), checked in test_kinematics.py


def _constant(twist):
    return lambda target: twist


def test_the_simulated_robot_moves_as_the_kinematics_say():
    # Ground truth from MuJoCo: 2 s at 0.1 m/s is 0.2 m straight; 2 s at 0.5 rad/s is 1 rad.
    with sim.World(seed=0, width=64, height=48) as world:
        world.place_robot(0.0, 0.0, 0.0)
        world.place_ball(2.0, 2.0)
        episode = loop.follow(
            world, detector=lambda image: None, controller=_constant(Twist(0.1, 0.0)), duration=2.0
        )
        pose = world.robot_pose()
        assert (
            pose.x == pytest.approx(0.2, rel=0.05) and abs(pose.y) < 0.01 and abs(pose.yaw) < 0.02
        )
        assert episode.wheel_left == pytest.approx(np.full(episode.frames, 0.1 / R))
        world.place_robot(0.0, 0.0, 0.0)
        loop.follow(
            world, detector=lambda image: None, controller=_constant(Twist(0.0, 0.5)), duration=2.0
        )
        pose = world.robot_pose()
        assert pose.yaw == pytest.approx(1.0, rel=0.1) and math.hypot(pose.x, pose.y) < 0.01


# --- the Episode summary ---------------------------------------------------------------------
def _episode(distance, target_x, t0=5.0, hz=10.0):
    n = len(distance)
    zeros = np.zeros(n)
    return loop.Episode(
        time=t0 + np.arange(n) / hz,
        robot_x=zeros,
        robot_y=zeros,
        robot_yaw=zeros,
        ball_x=zeros,
        ball_y=zeros,
        distance=distance,
        bearing=zeros,
        target_x=target_x,
        target_y=zeros,
        target_area=zeros,
        linear_x=zeros,
        angular_z=zeros,
        wheel_left=zeros,
        wheel_right=zeros,
        camera_hz=hz,
    )


def test_summary_of_an_episode_that_reaches_the_ball():
    episode = _episode([1.0, 0.5, 0.2, 0.125, 0.12, 0.3], [320, np.nan, 300, np.nan, np.nan, 310])
    s = episode.summary()
    assert s["reached"] is True and episode.reach_index == 3
    assert s["time_to_reach"] == pytest.approx(
        0.3
    )  # counted from the first frame, not the world's clock
    assert s["frames_lost"] == 3 and s["frames"] == 6
    assert (s["start_distance"], s["min_distance"], s["final_distance"]) == (1.0, 0.12, 0.3)
    assert episode.pixel_error[0] == 0.0 and np.isnan(episode.pixel_error[1])
    assert "reached the ball after 0.30 s" in episode.summary_text()


def test_summary_of_an_episode_that_never_gets_there():
    episode = _episode([1.0, 0.9, 0.8], [100.0, 200.0, 300.0])
    assert not episode.reached and math.isnan(episode.time_to_reach) and episode.reach_index is None
    assert episode.frames_lost == 0
    assert "did not reach" in episode.summary_text()


def test_success_row_counts_over_episodes():
    reached = _episode([1.0, 0.5, 0.12, 0.2], [1.0, 2.0, np.nan, 3.0])  # reaches after 0.2 s
    slower = _episode([1.0, 0.6, 0.3, 0.125, 0.13, 0.14], [1.0] * 6)  # after 0.3 s
    never = _episode([1.0, 0.9], [np.nan, np.nan])
    row = experiments.success_row([reached, slower, never], "test")
    assert row["runs"] == 3 and row["reached_pct"] == pytest.approx(200 / 3)
    assert row["median_time"] == pytest.approx(0.25) and row["max_time"] == pytest.approx(0.3)
    assert row["lost_pct"] == pytest.approx(100 * 3 / 12)
    assert row["mean_abs_error_px"] == pytest.approx(
        np.mean([319, 318, 317] + [319] * 6)
    )  # width 640: 320 - x
    after = [0.12, 0.2, 0.125, 0.13, 0.14]
    assert row["mean_dist_after"] == pytest.approx(np.mean(after)) and row["max_dist_after"] == 0.2
    with pytest.raises(ValueError):
        experiments.success_row([])


def test_episode_arrays_must_have_one_length():
    with pytest.raises(ValueError, match="same length"):
        _episode([1.0, 0.5], [1.0, 2.0, 3.0])


# --- seeded episodes in MuJoCo ---------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_the_robot_reaches_a_static_ball(seed):
    with sim.World(seed=seed, width=320, height=240) as world:
        start = world.ball_distance()
        episode = loop.follow(world, duration=20.0, stop_when_reached=True)
        assert episode.reached and episode.time_to_reach < 20.0
        # Ground truth at the end of the run, independent of the episode's own record.
        assert world.ball_distance() <= loop.TOUCH_DISTANCE + 0.01
        # It cannot be faster than driving straight at the article's top speed, 0.2 m/s.
        assert episode.time_to_reach > (start - loop.TOUCH_DISTANCE) / 0.2
        assert episode.frames_lost == 0 and episode.distance[0] == pytest.approx(start)


def test_searching_finds_a_ball_behind_the_robot():
    with sim.World(seed=0, scenario="behind", width=320, height=240) as world:
        episode = loop.follow(world, duration=20.0, stop_when_reached=True)
    assert np.isnan(episode.target_x[0])  # it starts with nothing in view
    assert episode.reached


def test_a_ground_truth_detector_plugs_in():
    # A student's detector is any callable image -> Target | None; this one reads MuJoCo's
    # segmentation of the ball instead of colours.
    with sim.World(seed=2, width=320, height=240) as world:

        def truth(image):
            ys, xs = np.nonzero(world.ball_mask())
            return (
                vision.Target(float(xs.mean()), float(ys.mean()), float(len(xs)))
                if len(xs)
                else None
            )

        episode = loop.follow(world, detector=truth, duration=20.0, stop_when_reached=True)
    assert episode.reached


def test_same_seed_same_episode():
    episodes = []
    for seed in (3, 3, 4):
        with sim.World(seed=seed, width=320, height=240) as world:
            episodes.append(loop.follow(world, duration=2.0))
    first, again, other = episodes
    assert first.same_as(again)
    assert not first.same_as(other)
    assert first.frames == 60 and np.allclose(np.diff(first.time), 1 / 30, atol=0.0021)


def test_latency_delays_the_commands_by_whole_frames():
    with sim.World(seed=0, width=64, height=48) as world:
        episode = loop.follow(
            world,
            detector=lambda image: None,
            controller=_constant(Twist(0.1, 0.0)),
            duration=0.5,
            latency_frames=3,
        )
    assert np.all(episode.wheel_left[:3] == 0) and np.all(
        episode.wheel_left[3:] == pytest.approx(0.1 / R)
    )
    assert np.all(episode.linear_x == 0.1)  # computed at once, applied 3 frames later


def test_a_fractional_latency_lands_between_frames():
    # 1.5 frames at 30 Hz: frame 0's command reaches the wheels at 50 ms, inside frame 1's interval.
    with sim.World(seed=0, width=64, height=48) as world:
        episode = loop.follow(
            world,
            detector=lambda image: None,
            controller=_constant(Twist(0.1, 0.0)),
            duration=0.2,
            latency_frames=1.5,
        )
    assert episode.wheel_left[0] == 0 and np.all(episode.wheel_left[1:] == pytest.approx(0.1 / R))
    assert episode.latency_frames == 1.5


def test_a_controller_that_publishes_nothing_keeps_the_last_command():
    commands = iter([Twist(0.0, 0.4)] + [None] * 20)
    with sim.World(seed=0, width=64, height=48) as world:
        episode = loop.follow(
            world,
            detector=lambda image: None,
            controller=lambda target: next(commands),
            duration=0.5,
        )
    assert np.all(episode.angular_z == 0.4)
    assert np.all(episode.wheel_right == pytest.approx(0.4 * B / 2 / R))


def test_follow_rejects_bad_arguments():
    with sim.World(seed=0, width=320, height=240) as world:
        with pytest.raises(ValueError, match="image_width"):
            loop.follow(world, controller=PController(), duration=1.0)  # built for 640 px
        with pytest.raises(ValueError, match="duration"):
            loop.follow(world, duration=-1.0)
        with pytest.raises(ValueError, match="latency_frames"):
            loop.follow(world, latency_frames=-1)
        with pytest.raises(TypeError, match="detector"):
            loop.follow(world, detector=lambda image: (1, 2), duration=0.1)
        with pytest.raises(TypeError, match="controller"):
            loop.follow(world, controller=lambda target: 0.5, duration=0.1)
        with pytest.raises(TypeError, match="world"):
            loop.follow("world")


# --- theory meets simulation -----------------------------------------------------------------
def test_decay_rate_recovers_closed_forms():
    t = np.arange(0, 3, 1 / 30)
    assert experiments.decay_rate(t, 0.1 * np.exp(-2.0 * t)) == pytest.approx(-2.0)
    assert experiments.decay_rate(
        t, 0.01 * np.exp(0.5 * t) * np.cos(6.0 * t + 0.3)
    ) == pytest.approx(0.5, abs=0.05)


def test_step_metrics_of_closed_forms():
    t = np.arange(0, 2, 0.001)
    first_order = experiments.step_metrics(t, np.exp(-t / 0.2))
    assert first_order["rise_time"] == pytest.approx(
        0.2 * math.log(9), abs=0.002
    )  # 10-90 % of 1 - e^(-t/tau)
    assert first_order["overshoot_pct"] == 0
    zeta, wn = 0.5, 10.0  # second order: overshoot exp(-pi zeta / sqrt(1 - zeta^2)) = 16.3 %
    wd = wn * math.sqrt(1 - zeta**2)
    error = np.exp(-zeta * wn * t) * (
        np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t)
    )
    assert experiments.step_metrics(t, error)["overshoot_pct"] == pytest.approx(16.3, abs=0.1)


def test_step_response_refuses_bad_arguments():
    with sim.World(seed=0, width=64, height=48) as world:
        with pytest.raises(TypeError, match="bearing"):
            experiments.step_response(world, "3 degrees")
        with pytest.raises(ValueError, match="distance"):
            experiments.step_response(world, 0.1, distance=0.0)
    with sim.World(seed=0, scenario="moving", width=64, height=48) as world:
        with pytest.raises(ValueError, match="moving"):
            experiments.step_response(world, 0.1)


def test_heading_loop_stable_and_unstable_where_lesson_3_says():
    # Lesson 3's sampled model: at 320 px the article's loop (K = 5.3 /s) is stable up to 8
    # frames of latency and unstable from 9. Check well inside either side, in MuJoCo.
    with sim.World(seed=0, width=320, height=240) as world:
        fx, kp = world.intrinsics.fx, 0.02
        assert (
            analysis.max_stable_kp_sampled(fx, 30.0, 4)
            > kp
            > analysis.max_stable_kp_sampled(fx, 30.0, 12)
        )
        rates = {}
        for frames in (0, 4, 12):
            episode = experiments.step_response(
                world, math.radians(2), latency_frames=frames, duration=5.0
            )
            rates[frames] = experiments.decay_rate(
                episode.time,
                episode.heading_error,
                floor=math.radians(0.1),
                ceiling=math.atan(1 / (kp * fx)),
            )
    # No latency: time constant near 1 / K (0.19 s; the 30 Hz sampled model says 0.17 s).
    assert -1 / rates[0] == pytest.approx(1 / (kp * fx), rel=0.25)
    assert rates[12] > 0.2  # growing oscillation


# --- recording and the command line ----------------------------------------------------------
def test_recorded_frames_and_video(tmp_path):
    with sim.World(seed=1, width=320, height=240) as world:
        episode = loop.follow(world, duration=1.0, record=True, record_fps=10, record_width=160)
    assert episode.camera_frames.shape == (10, 120, 160, 3) and episode.top_frames.shape == (
        10,
        120,
        120,
        3,
    )
    assert episode.video_frames().shape == (10, 120, 280, 3)
    path = replay.write_video(episode, tmp_path / "run.mp4")
    assert path.stat().st_size > 1000
    with sim.World(seed=1, width=321, height=241) as world:  # odd sizes: H.264 needs even frames
        odd = loop.follow(world, duration=0.2, record=True, record_width=161)
    assert odd.camera_frames.shape[1:3] == (120, 160) and odd.top_frames.shape[1:3] == (120, 120)


def test_cli_runs_an_episode_and_writes_video_and_plot(tmp_path, capsys):
    out = tmp_path / "run.mp4"
    status = replay.main(
        [
            "--scenario",
            "static",
            "--seed",
            "3",
            "--duration",
            "1",
            "--width",
            "160",
            "--height",
            "120",
            "--out",
            str(out),
        ]
    )
    assert status == 0
    assert out.stat().st_size > 1000 and out.with_suffix(".png").stat().st_size > 1000
    assert "scenario static, seed 3" in capsys.readouterr().out


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--scenario", "flying"], "invalid choice"),
        (["--duration", "-2"], "expected a number > 0"),
        (["--seed", "x"], "expected a whole number"),
        (["--out", "run.avi"], ".mp4"),
        (["--out", "/no/such/folder/run.mp4"], "does not exist"),
    ],
)
def test_cli_bad_arguments_get_a_clear_message(argv, message, capsys):
    assert replay.main(argv) == 2
    assert message in capsys.readouterr().err


def test_a_wide_recording_upscales_the_top_view():
    # Regression: record_width=1000 raised at frame 0 (the top view is rendered at most 640 px).
    with sim.World(seed=1, width=64, height=48) as world:
        episode = loop.follow(world, duration=0.1, record=True, record_width=1000)
    assert episode.camera_frames.shape[1:3] == (750, 1000)
    assert episode.top_frames.shape[1:3] == (750, 750)
    with (
        sim.World(seed=1, width=64, height=48) as world,
        pytest.raises(ValueError, match="record_width"),
    ):
        loop.follow(world, duration=0.1, record=True, record_width=1282)


# --- the safety and on_frame hooks -----------------------------------------------------------
class _SpeedCap:
    """A safety layer for the tests: caps linear_x, stops when the controller is silent, logs."""

    def __init__(self, cap):
        self.cap, self.calls, self.resets = cap, [], 0

    def reset(self):
        self.resets += 1

    def step(self, command, t):
        self.calls.append((command, t))
        if command is None:
            return Twist(0.0, 0.0)
        return Twist(min(command.linear_x, self.cap), command.angular_z)


def test_the_safety_layer_decides_what_reaches_the_wheels():
    published = iter([Twist(0.2, 0.3), None, Twist(0.05, -0.2)] * 10)
    safety = _SpeedCap(0.1)
    with sim.World(seed=0, width=64, height=48) as world:
        episode = loop.follow(
            world,
            detector=lambda image: None,
            duration=0.5,
            controller=lambda target: next(published),
            safety=safety,
        )
    assert safety.resets == 1 and len(safety.calls) == episode.frames == 15
    # It sees the controller's own output, None included, at the frame's simulated time.
    assert [c for c, _ in safety.calls[:3]] == [Twist(0.2, 0.3), None, Twist(0.05, -0.2)]
    np.testing.assert_array_equal([t for _, t in safety.calls], episode.time)
    # Its output is what the episode records and what drives the wheels (no latency here).
    np.testing.assert_allclose(episode.linear_x[:3], [0.1, 0.0, 0.05])
    np.testing.assert_allclose(episode.angular_z[:3], [0.3, 0.0, -0.2])
    expected = [(v - w * B / 2) / R for v, w in zip(episode.linear_x, episode.angular_z)]
    np.testing.assert_allclose(episode.wheel_left, expected)


def test_without_safety_a_silent_controller_still_holds_its_command():
    published = iter([Twist(0.2, 0.3), None, None] * 5)
    with sim.World(seed=0, width=64, height=48) as world:
        episode = loop.follow(
            world,
            detector=lambda image: None,
            duration=0.5,
            controller=lambda target: next(published),
            safety=None,
        )
    np.testing.assert_array_equal(episode.linear_x, 0.2)


def test_a_safety_layer_must_return_a_twist():
    class Broken:
        def step(self, command, t):
            return "stop"

    with sim.World(seed=0, width=64, height=48) as world:
        with pytest.raises(TypeError, match="safety.step must return a Twist"):
            loop.follow(world, duration=0.1, safety=Broken())
        with pytest.raises(TypeError, match="safety"):
            loop.follow(world, duration=0.1, safety=lambda command, t: command)


def test_on_frame_sees_each_frame_its_detection_and_the_command_sent():
    seen = []

    def on_frame(t, image, target, command):
        seen.append((t, image.shape, image.dtype, target, command))
        return "ignored"

    with sim.World(seed=2, width=320, height=240) as world:
        episode = loop.follow(
            world, duration=1.0, on_frame=on_frame, safety=_SpeedCap(0.1), latency_frames=2
        )
    assert len(seen) == episode.frames == 30
    np.testing.assert_array_equal([s[0] for s in seen], episode.time)
    assert all(shape == (240, 320, 3) and dtype == np.uint8 for _, shape, dtype, _, _ in seen)
    xs = [math.nan if s[3] is None else s[3].x for s in seen]
    np.testing.assert_array_equal(xs, episode.target_x)
    assert not np.isnan(episode.target_x).all()
    # The command after safety (capped at 0.1 m/s), computed at once though applied 2 frames late.
    np.testing.assert_array_equal([s[4].linear_x for s in seen], episode.linear_x)
    np.testing.assert_array_equal([s[4].angular_z for s in seen], episode.angular_z)
    assert episode.linear_x.max() <= 0.1 and episode.wheel_left[0] == 0


def test_on_frame_gets_the_frame_the_detector_saw():
    with sim.World(seed=3, width=64, height=48) as world:
        images = []
        loop.follow(
            world,
            detector=lambda image: images.append(image.copy()),
            duration=0.2,
            on_frame=lambda t, image, target, command: images.append(image.copy()),
        )
    for detected, observed in zip(images[::2], images[1::2]):
        np.testing.assert_array_equal(detected, observed)
    with (
        sim.World(seed=3, width=64, height=48) as world,
        pytest.raises(TypeError, match="on_frame"),
    ):
        loop.follow(world, duration=0.1, on_frame="print")
