"""Differential-drive kinematics: Twist <-> wheel speeds, and planar angles."""

import math

from q1course._checks import real_number
from q1course.controller import Twist


def _twist_parts(twist):
    if not (hasattr(twist, "linear_x") and hasattr(twist, "angular_z")):
        raise TypeError(
            f"twist must be a Twist (linear_x in m/s, angular_z in rad/s), got {twist!r}"
        )
    return (
        real_number("twist.linear_x", twist.linear_x),
        real_number("twist.angular_z", twist.angular_z),
    )


def wheel_speeds(twist, wheel_radius, track_width, max_wheel_speed=math.inf):
    """Wheel speeds that drive a differential-drive base at ``twist``.

    ``left = (v - w b / 2) / r``, ``right = (v + w b / 2) / r``. When either exceeds
    ``max_wheel_speed``, both are scaled by the same factor, which keeps the curvature ``w / v``.

    Parameters
    ----------
    twist : Twist
        ``linear_x`` (m/s, forward) and ``angular_z`` (rad/s, positive turns left).
    wheel_radius : float
        Wheel radius ``r`` in metres, > 0.
    track_width : float
        Distance ``b`` between the wheel contact points in metres, > 0.
    max_wheel_speed : float
        Largest wheel speed in rad/s, > 0 (default: no limit).

    Returns
    -------
    (float, float)
        ``(left, right)`` in rad/s, positive rolls the robot forward.
    """
    v, w = _twist_parts(twist)
    r = real_number("wheel_radius", wheel_radius, minimum=0, strict=True)
    b = real_number("track_width", track_width, minimum=0, strict=True)
    limit = real_number("max_wheel_speed", max_wheel_speed, minimum=0, strict=True, allow_inf=True)
    left, right = (v - w * b / 2) / r, (v + w * b / 2) / r
    largest = max(abs(left), abs(right))
    if largest > limit:
        left, right = left * limit / largest, right * limit / largest
    return left, right


def body_twist(left, right, wheel_radius, track_width):
    """The Twist that wheel speeds ``left``, ``right`` (rad/s) produce: :func:`wheel_speeds` undone.

    ``linear_x = r (left + right) / 2`` in m/s, ``angular_z = r (right - left) / b`` in rad/s.
    """
    left, right = real_number("left", left), real_number("right", right)
    r = real_number("wheel_radius", wheel_radius, minimum=0, strict=True)
    b = real_number("track_width", track_width, minimum=0, strict=True)
    return Twist(linear_x=r * (left + right) / 2, angular_z=r * (right - left) / b)


def wrap_angle(angle):
    """``angle`` (radians, float or ndarray) wrapped to (-pi, pi]: exactly behind stays +pi."""
    return math.pi - (math.pi - angle) % (2 * math.pi)
