"""What "stopped at the ball" means, measured on the simulator's ground truth (public rule).

Students read this rule in exercise 04 and their self-check applies it; the grader applies the
same function to its own seeded starts.
"""

import math

NEAR_M = 0.35
"""The robot's centre must end at most this far from the ball's centre (metres)."""
FINAL_SECONDS = 1.0
"""The last stretch of the episode (seconds) in which the robot must stand still."""
STILL_M, STILL_RAD = 0.01, 0.05
"""Largest drift (metres) and turn (radians) over that stretch that still counts as stopped."""
PUSH_M = 0.02
"""The ball may move at most this far (metres) from where it started: stop *before* it."""
FACING_RAD = 0.25
"""The ball's bearing at the end, at most this far off the robot's heading (radians)."""


def judge(episode, camera_hz):
    """None if ``episode`` (a :class:`q1course.loop.Episode`) ends stopped at the ball, else why not.

    Stopped at the ball: within :data:`NEAR_M` of it, still for the last :data:`FINAL_SECONDS`,
    facing it within :data:`FACING_RAD`, and the ball moved no more than :data:`PUSH_M`.
    """
    last = max(1, int(round(FINAL_SECONDS * camera_hz)))
    moved = math.hypot(
        episode.robot_x[-1] - episode.robot_x[-last], episode.robot_y[-1] - episode.robot_y[-last]
    )
    turned = abs(math.remainder(episode.robot_yaw[-1] - episode.robot_yaw[-last], 2 * math.pi))
    pushed = math.hypot(
        episode.ball_x[-1] - episode.ball_x[0], episode.ball_y[-1] - episode.ball_y[0]
    )
    if pushed > PUSH_M:
        return f"pushed the ball {100 * pushed:.0f} cm: it must stop before touching it"
    if episode.distance[-1] > NEAR_M:
        return f"ended {episode.distance[-1]:.2f} m from the ball; within {NEAR_M:g} m was asked"
    if moved > STILL_M or turned > STILL_RAD:
        return f"still moving in the last {FINAL_SECONDS:g} s (it should have stopped at the ball)"
    if abs(episode.bearing[-1]) > FACING_RAD:
        return "stopped near the ball but not facing it"
    return None
