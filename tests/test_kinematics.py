"""q1course.kinematics against closed forms: differential drive and the angle wrap."""

import math

import numpy as np
import pytest

from q1course import kinematics, loop, sim
from q1course.controller import Twist

R, B = 0.033, 0.15  # the Q1's wheel radius and track (m), checked against the model below


# --- kinematics: closed forms ----------------------------------------------------------------
def test_model_geometry_is_what_the_kinematics_tests_assume():
    with sim.World(seed=0, width=32, height=24) as world:
        assert world.wheel_radius == pytest.approx(R)
        assert world.track_width == pytest.approx(B)


def test_straight_ahead_turns_both_wheels_at_v_over_r():
    left, right = kinematics.wheel_speeds(Twist(0.2, 0.0), R, B)
    assert left == pytest.approx(0.2 / R) and right == pytest.approx(0.2 / R)


def test_turning_in_place_turns_the_wheels_opposite():
    left, right = kinematics.wheel_speeds(Twist(0.0, 1.0), R, B)  # 1 rad/s to the left
    assert right == pytest.approx(1.0 * B / 2 / R)
    assert left == pytest.approx(-right)


def test_an_arc_of_radius_v_over_omega():
    v, w = 0.1, 0.5  # radius 0.2 m: the wheels ride on radii 0.2 -+ b/2
    left, right = kinematics.wheel_speeds(Twist(v, w), R, B)
    assert left * R == pytest.approx(w * (v / w - B / 2))
    assert right * R == pytest.approx(w * (v / w + B / 2))


def test_the_speed_limit_scales_both_wheels_and_keeps_the_curvature():
    twist = Twist(0.3, 1.0)  # right wheel would need (0.3 + 0.075) / 0.033 = 11.4 rad/s
    left, right = kinematics.wheel_speeds(twist, R, B, max_wheel_speed=10.0)
    assert max(abs(left), abs(right)) == pytest.approx(10.0)
    achieved = kinematics.body_twist(left, right, R, B)
    assert achieved.angular_z / achieved.linear_x == pytest.approx(twist.angular_z / twist.linear_x)
    assert kinematics.wheel_speeds(Twist(0.1, 0.2), R, B, 10.0) == pytest.approx(
        kinematics.wheel_speeds(Twist(0.1, 0.2), R, B)
    )


def test_body_twist_inverts_wheel_speeds():
    for v, w in [(0.2, 0.0), (0.0, -0.7), (0.05, 1.0), (-0.1, 0.3)]:
        back = kinematics.body_twist(*kinematics.wheel_speeds(Twist(v, w), R, B), R, B)
        assert (back.linear_x, back.angular_z) == pytest.approx((v, w))


@pytest.mark.parametrize(
    "args, error",
    [
        ((None, R, B), TypeError),
        ((Twist(0.1, 0.0), 0.0, B), ValueError),
        ((Twist(0.1, 0.0), R, -1.0), ValueError),
        ((Twist(math.nan, 0.0), R, B), ValueError),
        ((Twist(0.1, 0.0), R, B, 0.0), ValueError),
        ((Twist(0.1, 0.0), "r", B), TypeError),
    ],
)
def test_kinematics_reject_bad_input(args, error):
    with pytest.raises(error):
        kinematics.wheel_speeds(*args)


def test_loop_still_offers_the_kinematics_lessons_use():
    assert loop.wheel_speeds is kinematics.wheel_speeds and loop.body_twist is kinematics.body_twist


def test_kinematics_accept_numpy_scalars():
    left, right = kinematics.wheel_speeds(Twist(np.float32(0.2), np.float64(0.0)), np.float32(R), B)
    assert left == pytest.approx(0.2 / R, rel=1e-6) and right == pytest.approx(left)


@pytest.mark.parametrize(
    "angle, wrapped",
    [
        (0.0, 0.0),
        (1.0, 1.0),
        (-1.0, -1.0),
        (math.pi, math.pi),
        (-math.pi, math.pi),
        (3 * math.pi / 2, -math.pi / 2),
        (-3 * math.pi / 2, math.pi / 2),
        (7.0, 7.0 - 2 * math.pi),
        (-7.0, -7.0 + 2 * math.pi),
        (4 * math.pi + 0.5, 0.5),
    ],
)
def test_wrap_angle_lands_in_minus_pi_exclusive_to_pi(angle, wrapped):
    assert kinematics.wrap_angle(angle) == pytest.approx(wrapped, abs=1e-12)


def test_wrap_angle_works_on_arrays_and_keeps_the_direction():
    angles = np.linspace(-20, 20, 1001)
    wrapped = kinematics.wrap_angle(angles)
    assert np.all((wrapped > -math.pi) & (wrapped <= math.pi))
    np.testing.assert_allclose(np.cos(wrapped), np.cos(angles), atol=1e-12)
    np.testing.assert_allclose(np.sin(wrapped), np.sin(angles), atol=1e-12)
