"""The safety layer (q1course.safety) against hand-computed sequences and random command streams,
and in the loop: a controller that goes silent brings the simulated robot to a stop."""

import math

import numpy as np
import pytest

from q1course import loop, sim
from q1course.controller import PController, Twist
from q1course.safety import SafetyLayer

DT = 0.1


def _run(layer, commands, dt=DT):
    """Outputs of ``layer`` for ``commands`` (a Twist, None, or "estop"/"reset"), one per dt."""
    out = []
    for k, command in enumerate(commands):
        if command == "estop":
            layer.estop()
        elif command == "reset":
            layer.reset()
        else:
            twist = layer.step(command, k * dt)
            out.append((round(twist.linear_x, 12), round(twist.angular_z, 12)))
    return out


def test_ramps_up_at_the_acceleration_limit_and_clamps():
    layer = SafetyLayer(
        max_linear=0.2, max_angular=1.0, max_linear_accel=0.5, max_angular_accel=4.0, timeout=0.5
    )
    # steps of 0.1 s: 0.05 m/s and 0.4 rad/s per step; the first step has dt = 0
    out = _run(layer, [Twist(1.0, -5.0)] * 6)
    assert out == [(0.0, 0.0), (0.05, -0.4), (0.1, -0.8), (0.15, -1.0), (0.2, -1.0), (0.2, -1.0)]


def test_the_watchdog_ramps_to_a_stop_after_the_timeout_and_recovers():
    layer = SafetyLayer(
        max_linear=0.2, max_angular=1.0, max_linear_accel=0.5, max_angular_accel=4.0, timeout=0.35
    )
    commands = [Twist(0.2, 0.5)] * 6 + [None] * 9 + [Twist(0.2, 0.5)] * 2
    out = _run(layer, commands)
    # last fresh command at t = 0.5; stale from t = 0.9 (0.4 s > 0.35 s): ramp down 0.05 per step
    assert out[5] == (0.2, 0.5) and out[8] == (0.2, 0.5)
    assert [v for v, _ in out[9:15]] == [0.15, 0.1, 0.05, 0.0, 0.0, 0.0]
    assert [w for _, w in out[9:15]] == [0.1, 0.0, 0.0, 0.0, 0.0, 0.0]
    assert not layer.timed_out or out[14] == (0.0, 0.0)
    assert out[15] == (0.05, 0.4)  # a fresh command: ramping up again from rest
    assert not layer.timed_out


def test_the_estop_latches_until_reset_and_reset_waits_for_a_fresh_command():
    layer = SafetyLayer()
    go = Twist(0.2, 0.0)
    out = _run(layer, [go] * 5 + ["estop"] + [go] * 3 + ["reset", None, None, go, go])
    assert out[4] == (0.2, 0.0)
    assert out[5:8] == [(0.0, 0.0)] * 3  # immediately zero, whatever is commanded
    assert layer.stopped is False  # reset released it
    assert out[8:10] == [(0.0, 0.0)] * 2  # after reset: no command yet, at rest
    assert out[10:12] == [(0.05, 0.0), (0.1, 0.0)]  # ramping up from rest again


def test_random_command_streams_never_break_the_limits():
    rng = np.random.default_rng(8)
    for _ in range(30):
        limits = {
            "max_linear": rng.uniform(0.05, 0.5),
            "max_angular": rng.uniform(0.2, 3),
            "max_linear_accel": rng.uniform(0.1, 2),
            "max_angular_accel": rng.uniform(0.5, 20),
            "timeout": rng.uniform(0.05, 1),
        }
        layer = SafetyLayer(**limits)
        t, previous, stopped = 0.0, (0.0, 0.0), False
        last_fresh = None
        for _ in range(300):
            t += rng.choice([0.0, rng.uniform(0.001, 0.2)])
            roll = rng.random()
            if roll < 0.01:
                layer.estop()
                stopped = True
                continue
            if roll < 0.02:
                layer.reset()
                stopped, previous, last_fresh = False, (0.0, 0.0), None
            command = None if roll < 0.3 else Twist(*rng.normal(0, 2, size=2))
            dt = 0.0 if layer._last_step is None else t - layer._last_step
            out = layer.step(command, t)
            if command is not None:
                last_fresh = t
            v, w = out.linear_x, out.angular_z
            assert abs(v) <= limits["max_linear"] + 1e-12
            assert abs(w) <= limits["max_angular"] + 1e-12
            if stopped:
                assert (v, w) == (0.0, 0.0)
            else:
                assert abs(v - previous[0]) <= limits["max_linear_accel"] * dt + 1e-12
                assert abs(w - previous[1]) <= limits["max_angular_accel"] * dt + 1e-12
                if last_fresh is None or t - last_fresh > limits["timeout"]:
                    assert abs(v) <= abs(previous[0]) and abs(w) <= abs(previous[1])  # ramping down
            previous = (v, w)


def test_bad_arguments_and_bad_commands():
    with pytest.raises(ValueError, match="max_linear must be > 0, got -0.1"):
        SafetyLayer(max_linear=-0.1)
    with pytest.raises(TypeError, match="timeout must be a real number"):
        SafetyLayer(timeout="1")
    layer = SafetyLayer()
    layer.step(Twist(0.1, 0.0), 0.0)
    assert layer.step(Twist(0.1, 0.0), 1.0).linear_x == pytest.approx(0.1)
    with pytest.raises(ValueError, match="must not go back in time"):
        layer.step(None, 0.5)
    with pytest.raises(TypeError, match="command must be a Twist"):
        layer.step((0.3, 0.0), 1.1)
    assert layer.step(Twist(math.nan, 0.0), 1.2).linear_x == pytest.approx(0.1)  # rejected
    assert layer.step(None, 1.45).linear_x == pytest.approx(0.1)  # 1.0 was the last good one
    assert layer.step(None, 1.6).linear_x == pytest.approx(0.025)  # stale: ramping down


def test_in_the_loop_a_silent_controller_stops_the_robot():
    class GoesSilent:
        """The article's controller until t = 2 s, then nothing (a dead node)."""

        def __init__(self):
            self.inner = PController(kp=0.02, image_width=320, center_tolerance=15)
            self.frames = 0

        def reset(self):
            self.frames = 0

        def __call__(self, target):
            self.frames += 1
            return self.inner(target) if self.frames <= 60 else None

    layer = SafetyLayer()
    with sim.World(seed=3, width=320, height=240) as world:
        without = loop.follow(world, controller=GoesSilent(), duration=4.0)
        world.reset()
        with_layer = loop.follow(world, controller=GoesSilent(), duration=4.0, safety=layer)
    late = with_layer.time - with_layer.time[0] > 2.0 + 0.5 + 0.2 / 0.5 + 0.05
    assert np.all(with_layer.linear_x[late] == 0) and np.all(with_layer.angular_z[late] == 0)
    assert without.linear_x[-1] > 0  # the article's robot drives on with its last command
    step = np.abs(np.diff(with_layer.linear_x))
    assert np.all(step <= 0.5 * np.diff(with_layer.time) + 1e-9)  # the acceleration limit
    speed = np.hypot(np.diff(with_layer.robot_x), np.diff(with_layer.robot_y)) * 30
    assert speed[-15:].max() < 0.001  # and the robot really stands still (ground truth)


def test_follow_refuses_a_safety_without_step():
    with (
        sim.World(seed=3, width=32, height=24) as world,
        pytest.raises(TypeError, match=r"safety must have a step\(command, t\)"),
    ):
        loop.follow(world, duration=0.1, safety=lambda command, t: command)  # no .step
