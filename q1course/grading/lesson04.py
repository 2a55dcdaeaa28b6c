"""Exercise 04 (closed loop in simulation): differential drive both ways, and stopping at the ball.

The stop-at-the-ball task is judged on the simulator's ground truth, not on expected values:
the grader runs :func:`q1course.loop.follow` in its own process (world, renderer, the reference
detector) and only the student's controller runs in the kernel, one call per camera frame with
the detected :class:`~q1course.vision.Target` (or ``None``) as JSON, its ``Twist`` coming back
as JSON. So the student's code cannot see or move the world, and the verdict is the physics'.
"""

import contextlib
import functools

from q1course import loop, sim
from q1course.controller import Twist

from .checks import close, number
from .stopping import judge
from .tasks import Case, Outcome, Task, describe, load_cases, summary

LESSON = "04_closed_loop_sim"
INSTANCE = "__q1grade_instance__"


@functools.cache
def _data():
    return load_cases(LESSON)


def _pair_problem(value, expected, what):
    if not isinstance(value, list) or len(value) != 2 or any(number(v) is None for v in value):
        return f"returned {describe(value)}; a tuple {what} of two finite numbers was expected"
    if not all(
        close(number(v), e, abs_tol=1e-9 * max(1.0, abs(e))) for v, e in zip(value, expected)
    ):
        return f"{what} differs from the kinematics by more than 1e-9"
    return None


def _wheel_cases():
    return [
        Case(
            f"v={v} m/s, w={w} rad/s, r={r} m, b={b} m",
            (v, w, r, b),
            loop.wheel_speeds(Twist(v, w), r, b),
        )
        for v, w, r, b in _data()["wheel_speeds"]
    ]


def _twist_cases():
    cases = []
    for left, right, r, b in _data()["body_twist"]:
        twist = loop.body_twist(left, right, r, b)
        cases.append(
            Case(
                f"left={left}, right={right} rad/s, r={r} m, b={b} m",
                (left, right, r, b),
                (twist.linear_x, twist.angular_z),
            )
        )
    return cases


class _Broken(Exception):
    """The student's controller failed during an episode (the reason is the message)."""


class _Remote:
    """A controller for :func:`loop.follow` whose decisions are made in the student's kernel."""

    def __init__(self, call):
        self.call = call  # (args) -> (status, value)
        self.frame = 0

    def __call__(self, target):
        self.frame += 1
        status, value = self.call((target,))
        if status != "ok":
            raise _Broken(f"frame {self.frame}: {value}")
        if value is None:
            return None  # publishes nothing: loop.follow keeps the last command
        fields = value.get("fields") if isinstance(value, dict) and "__object__" in value else None
        speeds = [number((fields or {}).get(k)) for k in ("linear_x", "angular_z")]
        if not fields or any(s is None for s in speeds):
            raise _Broken(
                f"frame {self.frame}: returned {describe(value)}; a Twist of finite numbers was expected"
            )
        return Twist(*speeds)


def _frames(caller):
    """One call per frame: over the session's stream if it has one (fast), else one by one."""
    if hasattr(caller, "stream"):
        return caller.stream(INSTANCE)
    return contextlib.nullcontext(lambda args: caller(INSTANCE, args))


def _episode_cases():
    return [
        Case(f"{scenario} start, seed {seed}", (scenario, seed))
        for scenario, seed in _data()["episodes"]["starts"]
    ]


def _run_episodes(task, caller):
    settings = _data()["episodes"]
    cases = task.cases()
    passed, failures = 0, []
    for number_, case in enumerate(cases, 1):
        status, value = caller(task.function, (), instantiate=True)
        if status == "missing":
            return Outcome(0, len(cases), value)
        problem = None if status == "ok" else f"creating {task.function}() failed: {value}"
        if problem is None:
            scenario, seed = case.args
            with (
                sim.World(
                    seed=seed, scenario=scenario, width=settings["width"], height=settings["height"]
                ) as world,
                _frames(caller) as call,
            ):
                try:
                    duration = settings.get("durations", {}).get(scenario, settings["duration"])
                    episode = loop.follow(
                        world,
                        controller=_Remote(call),
                        duration=duration,
                        camera_hz=settings["camera_hz"],
                    )
                    problem = judge(episode, settings["camera_hz"])
                except _Broken as error:
                    problem = str(error)
        if problem is None:
            passed += 1
        else:
            failures.append(f"case {number_} ({case.label}): {problem}")
    return Outcome(passed, len(cases), summary(passed, len(cases), failures, noun="starts"))


TASKS = (
    Task(
        "04.wheel_speeds",
        "wheel_speeds",
        2,
        _wheel_cases,
        lambda value, case: _pair_problem(value, case.expected, "(left, right)"),
        forbidden=("q1course.kinematics.wheel_speeds", "q1course.kinematics.body_twist"),
    ),
    Task(
        "04.body_twist",
        "body_twist",
        2,
        _twist_cases,
        lambda value, case: _pair_problem(value, case.expected, "(linear_x, angular_z)"),
        forbidden=("q1course.kinematics.wheel_speeds", "q1course.kinematics.body_twist"),
    ),
    Task(
        "04.stop_at_ball",
        "StopAtBall",
        4,
        _episode_cases,
        forbidden=("q1course.controller.PController",),
        run=_run_episodes,
    ),
)
