"""Lesson 8's fault injection (q1course.faults), checks (q1course.troubleshoot) and health topics
(q1course.health) against hand-made episodes, closed forms and the simulator; and
``q1course follow --params``."""

import math

import numpy as np
import pytest

from q1course import faults, health, loop, replay, sim, troubleshoot
from q1course.camera import Q1_CAMERA
from q1course.controller import PController, Twist
from q1course.safety import SafetyLayer
from q1course.vision import Target


def _by_name(findings):
    return {f.check: f.ok for f in findings}


# --- model checks against the shipped and the broken models -----------------------------------
@pytest.mark.parametrize(
    "what, failing",
    [
        (None, set()),
        ("tiny_wheel_inertia", {"inertias"}),
        ("large_timestep", {"timestep", "steps per camera frame"}),
        ("wheel_speed_limit", set()),  # a limit, not a physics error: the model checks pass
    ],
)
def test_check_model_finds_what_break_model_broke(what, failing):
    with sim.World(seed=0, width=32, height=24) as world:
        if what is not None:
            faults.break_model(world, what)
        results = _by_name(troubleshoot.check_model(world.model))
        if what == "wheel_speed_limit":
            assert world.max_wheel_speed == pytest.approx(0.1)
        if what == "large_timestep":
            assert world.timestep == pytest.approx(1 / 30)
    assert {name for name, ok in results.items() if not ok} == failing


def test_check_gain_against_the_one_frame_closed_form():
    # One whole frame of latency: z^2 - z + K Ts has its roots inside the unit circle for K Ts < 1,
    # i.e. kp < camera_hz / fx.
    fx, hz = Q1_CAMERA.fx, 30.0
    assert troubleshoot.check_gain(0.99 * hz / fx, fx, hz, latency_frames=1).ok
    assert not troubleshoot.check_gain(1.01 * hz / fx, fx, hz, latency_frames=1).ok
    assert "stable with >= 60°" in troubleshoot.check_gain(0.01).detail


def test_doctor_checks_pass_on_the_shipped_course():
    checks = troubleshoot.doctor_checks()
    assert [name for name, ok, _ in checks if not ok] == []
    assert any(name == "model: gain" for name, _, _ in checks)


# --- episode checks on hand-made episodes -------------------------------------------------------
def _episode(n=30, **overrides):
    t = np.arange(n) / 30
    rows = {name: np.zeros(n) for name in loop._PER_TICK}
    rows.update(
        time=t,
        robot_x=0.2 * t,
        target_x=np.full(n, 160.0),
        target_y=np.full(n, 120.0),
        target_area=np.full(n, 500.0),
        linear_x=np.full(n, 0.2),
        wheel_left=np.full(n, 0.2 / 0.033),
        wheel_right=np.full(n, 0.2 / 0.033),
    )
    rows.update(overrides)
    return loop.Episode(**rows, camera_hz=30.0, image_width=320, image_height=240)


def test_trace_command_names_the_first_broken_stage():
    rows, verdict = troubleshoot.trace_command(_episode(), 0.033, 0.15)
    assert verdict == "every stage passes the command on" and all(r["share"] > 0.9 for r in rows)
    silent = _episode(
        linear_x=np.zeros(30),
        wheel_left=np.zeros(30),
        wheel_right=np.zeros(30),
        robot_x=np.zeros(30),
    )
    assert "/cmd_vel" in troubleshoot.trace_command(silent, 0.033, 0.15)[1]
    clipped = _episode(
        wheel_left=np.full(30, 0.1), wheel_right=np.full(30, 0.1), robot_x=np.zeros(30)
    )
    assert "wheels" in troubleshoot.trace_command(clipped, 0.033, 0.15)[1]
    blind = _episode(target_x=np.full(30, np.nan))
    assert "detector" in troubleshoot.trace_command(blind, 0.033, 0.15)[1]


def test_frame_budget_and_jitter_on_known_numbers():
    episode = _episode()
    episode.stage_seconds = {"render": 30 * 0.030, "detect": 30 * 0.005}  # 35 ms a frame
    finding = troubleshoot.frame_budget(episode)
    assert not finding.ok and "35.0 ms per frame against 33.3 ms" in finding.detail
    episode.stage_seconds = {"render": 30 * 0.010}
    assert troubleshoot.frame_budget(episode).ok
    turning = _episode(robot_yaw=0.5 * np.arange(30) / 30)  # a steady 0.5 rad/s turn
    assert troubleshoot.jitter(turning) == pytest.approx(0.0, abs=1e-9)
    # yaw rate alternating +w, -w: the rate changes by 2w every frame
    zigzag = _episode(robot_yaw=np.tile([0.0, 0.01], 15))
    assert troubleshoot.jitter(zigzag) == pytest.approx(2 * 0.01 * 30)


# --- fault wrappers -----------------------------------------------------------------------------
def test_silence_publishes_nothing_in_its_window_and_resets():
    silent = faults.Silence(PController(), start=0.1, duration=0.1, camera_hz=10)
    target = Target(300.0, 240.0, 100.0)
    out = [silent(target) for _ in range(4)]
    assert out[0] is not None and out[1] is None and out[2] is not None  # frames at 0, 0.1, 0.2 s
    silent.reset()
    assert silent(target) is not None
    dead = faults.Silence(PController(), start=0.0, duration=math.inf)
    assert all(dead(target) is None for _ in range(100))


def test_miswired_never_publishes_and_estop_at_presses_on_time():
    wired = faults.Miswired(PController())
    assert wired(Target(100.0, 100.0, 10.0)) is None and wired.published == 1
    pressed = faults.EStopAt(SafetyLayer(max_linear_accel=100.0), at=0.15)
    pressed.reset()
    out = [pressed.step(Twist(0.2, 0.0), 1.0 + k / 10).linear_x for k in range(5)]
    assert out[:2] == [0.0, 0.2] and out[2:] == [0.0, 0.0, 0.0] and pressed.layer.stopped
    with (
        sim.World(seed=0, width=32, height=24) as world,
        pytest.raises(ValueError, match="what must be one of"),
    ):
        faults.break_model(world, "no_wheels")


# --- health against its model's closed forms ----------------------------------------------------
def test_health_temperature_and_battery_follow_their_models():
    with sim.World(seed=0, width=32, height=24) as world:
        monitor = health.HealthMonitor(world)
        rest = monitor.sample()
        battery = health.BATTERY
        assert rest["battery_voltage"] == pytest.approx(
            battery["full"] - battery["board_current"] * battery["resistance"]
        )
        assert rest["tilt"] == pytest.approx(0.0, abs=0.5)
        motors = [world.model.actuator(f"{s}_wheel_motor").id for s in ("left", "right")]
        motor, dt, steps = health.MOTOR, 0.05, 400
        for k in range(1, steps + 1):  # a stalled motor: full torque, no speed, 20 s
            world.data.actuator_force[motors] = 0.08
            world.data.time = k * dt
            row = monitor.sample()
    assert np.allclose(row["effort"], 1.0)
    watts = (0.08 / motor["torque_constant"]) ** 2 * motor["resistance"]
    tau = motor["thermal_resistance"] * motor["heat_capacity"]
    rise = watts * motor["thermal_resistance"] * (1 - math.exp(-steps * dt / tau))
    assert row["motor_temperature"] - motor["ambient"] == pytest.approx([rise, rise], rel=0.01)
    log = monitor.log()
    assert log.effort.shape == (steps + 1, 2) and log.battery_voltage[-1] < rest["battery_voltage"]


# --- q1course follow --params -------------------------------------------------------------------
def test_follow_with_a_parameters_file(tmp_path, capsys):
    small = tmp_path / "small.yaml"
    small.write_text(
        "simple_controller:\n  ros__parameters:\n    kp: 0.02\n    image_width: 320\n"
        "    image_center_x: 160.0\n    center_tolerance: 15.0\n"
    )
    out = str(tmp_path / "run.mp4")
    assert (
        replay.main(
            [
                "--params",
                str(small),
                "--width",
                "320",
                "--height",
                "240",
                "--no-video",
                "--duration",
                "1",
                "--out",
                out,
            ]
        )
        == 0
    )
    assert "scenario static" in capsys.readouterr().out
    assert replay.main(["--params", str(small), "--no-video", "--out", out]) == 2
    assert "image_width is 320 px but --width is 640" in capsys.readouterr().err
    small.write_text("simple_controller:\n  ros__parameters:\n    kp: 2.0\n")
    assert replay.main(["--params", str(small), "--no-video", "--out", out]) == 2
    assert "line 3: simple_controller.kp = 2.0 is out of range" in capsys.readouterr().err
