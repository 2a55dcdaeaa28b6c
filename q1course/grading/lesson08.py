"""Exercise 08 (engineering the follower): the student's safety layer, on streams and in the loop.

The student writes ``SafetyLayer`` (clamp, acceleration limit, watchdog, e-stop, exactly the
rules of :mod:`q1course.safety`); the notebook's given ``drive(settings)`` turns it into one
function the grader can call: ``drive(settings)`` builds the layer, and the function it returns
takes one event at a time, ``("step", command, t)``, ``("estop", None, t)`` or
``("reset", None, t)``. Hidden command streams are played event by event and every step's output
is compared with q1course's :class:`~q1course.safety.SafetyLayer` on the same stream. For the
last task the grader runs the loop itself (:func:`q1course.loop.follow`) with faults injected
(:class:`q1course.faults.Silence`: the camera freezing, the detector dying) and the student's
layer between controller and wheels, one kernel call per frame, and judges the run on the
recorded commands and the simulator's ground truth.
"""

import functools
import math

import numpy as np

from q1course import faults, loop, params, sim
from q1course.controller import Twist
from q1course.safety import SafetyLayer

from .checks import close, number
from .tasks import Case, Outcome, Task, describe, load_cases, summary

LESSON = "08_engineering"
FUNCTION = "drive"
INSTANCE = "__q1grade_instance__"
TOLERANCE = 1e-9


@functools.cache
def _data():
    return load_cases(LESSON)


def _command(value):
    return None if value is None else Twist(float(value[0]), float(value[1]))


def _reference(settings, events):
    """What q1course's layer returns for every ``step`` event of the stream."""
    layer = SafetyLayer(**settings)
    outputs = []
    for kind, command, t in events:
        if kind == "estop":
            layer.estop()
        elif kind == "reset":
            layer.reset()
        else:
            twist = layer.step(_command(command), t)
            outputs.append((twist.linear_x, twist.angular_z))
    return outputs


def _stream_cases(group):
    return [
        Case(
            stream["label"],
            (stream["settings"], stream["events"]),
            _reference(stream["settings"], stream["events"]),
        )
        for stream in _data()["streams"][group]
    ]


def _twist_of(value):
    """``(linear_x, angular_z)`` of a returned Twist-like object, or None."""
    fields = value.get("fields") if isinstance(value, dict) and "__object__" in value else None
    speeds = [number((fields or {}).get(key)) for key in ("linear_x", "angular_z")]
    return None if not fields or any(s is None for s in speeds) else tuple(speeds)


def _step_problem(got, expected, previous, settings, t, dt, stopped):
    """Why one step's output is wrong, in terms of the rules (never the expected value)."""
    v, w = got
    if abs(v) > settings["max_linear"] + TOLERANCE or abs(w) > settings["max_angular"] + TOLERANCE:
        return "the output breaks the speed limits (clamp)"
    if stopped and (v, w) != (0.0, 0.0):
        return "the output is not zero while the e-stop is latched"
    if (
        previous is not None
        and not stopped
        and (
            abs(v - previous[0]) > settings["max_linear_accel"] * dt + TOLERANCE
            or abs(w - previous[1]) > settings["max_angular_accel"] * dt + TOLERANCE
        )
    ):
        return "the output changes faster than the acceleration limits allow"
    if not all(close(a, b, abs_tol=TOLERANCE) for a, b in zip(got, expected)):
        return "the output differs from the rules in the task (by more than 1e-9)"
    return None


def _play(task, caller):
    """Play every stream of ``task`` through the student's layer, one event per kernel call."""
    cases = task.cases()
    passed, failures = 0, []
    for number_, case in enumerate(cases, 1):
        settings, events = case.args
        status, value = caller(FUNCTION, (settings,), instantiate=True)
        if status == "missing":
            return Outcome(0, len(cases), value)
        problem = None if status == "ok" else f"drive(settings) failed: {value}"
        outputs = iter(case.expected)
        previous, last_t, stopped = None, None, False
        for index, (kind, command, t) in enumerate(events, 1):
            if problem is not None:
                break
            status, value = caller(INSTANCE, (kind, _command(command), t))
            if status != "ok":
                problem = f"event {index} ({kind} at t = {t:g} s): {value}"
                break
            if kind != "step":
                stopped = kind == "estop" or (stopped and kind != "reset")
                if kind == "reset":
                    previous, last_t = None, None
                continue
            got = _twist_of(value)
            if got is None:
                problem = (
                    f"event {index} (step at t = {t:g} s): returned {describe(value)}; "
                    f"a Twist of finite numbers was expected"
                )
                break
            dt = 0.0 if last_t is None else t - last_t
            reason = _step_problem(got, next(outputs), previous, settings, t, dt, stopped)
            if reason:
                problem = f"event {index} (step at t = {t:g} s): {reason}"
            previous, last_t = got, t
        if problem is None:
            passed += 1
        else:
            failures.append(f"case {number_} ({case.label}): {problem}")
    return Outcome(passed, len(cases), summary(passed, len(cases), failures, noun="streams"))


class _Broken(Exception):
    """The student's layer failed during an episode (the reason is the message)."""


class _RemoteLayer:
    """A safety layer for :func:`loop.follow` whose decisions are made in the student's kernel."""

    def __init__(self, caller, settings):
        self.caller, self.settings = caller, settings
        self.frame = 0

    def reset(self):
        status, value = self.caller(FUNCTION, (self.settings,), instantiate=True)
        if status != "ok":
            raise _Broken(f"drive(settings) failed: {value}")
        self.frame = 0

    def step(self, command, t):
        self.frame += 1
        status, value = self.caller(INSTANCE, ("step", command, t))
        if status != "ok":
            raise _Broken(f"frame {self.frame}: {value}")
        got = _twist_of(value)
        if got is None:
            raise _Broken(
                f"frame {self.frame}: returned {describe(value)}; a Twist of finite "
                f"numbers was expected"
            )
        return Twist(*got)


def _judge(episode, settings, fault, camera_hz):
    """None if the layer kept the robot safe through the fault, else why not (ground truth)."""
    t = episode.time - episode.time[0]
    v, w = episode.linear_x, episode.angular_z
    if np.any(np.abs(v) > settings["max_linear"] + TOLERANCE) or np.any(
        np.abs(w) > settings["max_angular"] + TOLERANCE
    ):
        return "a command on the wheels broke the speed limits"
    dt = np.diff(t)
    if np.any(np.abs(np.diff(v)) > settings["max_linear_accel"] * dt + TOLERANCE) or np.any(
        np.abs(np.diff(w)) > settings["max_angular_accel"] * dt + TOLERANCE
    ):
        return "the wheels' command jumped faster than the acceleration limits"
    start, end = fault["start"], fault["start"] + fault["duration"]
    ramp = (
        settings["max_linear"] / settings["max_linear_accel"]
        + settings["max_angular"] / settings["max_angular_accel"]
    )
    # Frame times are the physics clock's (whole steps), so keep half a frame off the end.
    held = (t >= start + settings["timeout"] + ramp + 2 / camera_hz) & (t < end - 0.5 / camera_hz)
    if not held.any():
        raise ValueError("the fault is shorter than timeout plus ramp: fix the case file")
    if np.any(v[held] != 0) or np.any(w[held] != 0):
        return "the robot was still commanded to move after the timeout (watchdog)"
    if not np.any(v[t < start] != 0):
        return "the robot never moved before the fault (a fresh command must pass)"
    if math.isinf(fault["duration"]):
        last = t >= t[-1] - 1.0
        moved = math.hypot(
            episode.robot_x[last][-1] - episode.robot_x[last][0],
            episode.robot_y[last][-1] - episode.robot_y[last][0],
        )
        if moved > 0.01:
            return f"the robot still moved {100 * moved:.0f} cm in the last second (ground truth)"
    elif not np.any(v[t >= end] != 0):
        return "the robot did not drive again when commands came back"
    return None


def _simulation_cases():
    runs = _data()["simulation"]["runs"]
    return [Case(run["label"], (run,)) for run in runs]


def _controller(width):
    p = params.load().replace(
        "simple_controller",
        kp=0.01 * 640 / width,
        image_width=width,
        image_center_x=width / 2,
        center_tolerance=30.0 * width / 640,
    )
    return p.controller()


def _run_simulation(task, caller):
    setting = _data()["simulation"]
    cases = task.cases()
    passed, failures = 0, []
    for number_, case in enumerate(cases, 1):
        (run,) = case.args
        fault = {
            "start": run["start"],
            "duration": math.inf if run["duration"] is None else run["duration"],
        }
        status, value = caller(FUNCTION, (setting["settings"],), instantiate=True)
        if status == "missing":
            return Outcome(0, len(cases), value)
        problem = None if status == "ok" else f"drive(settings) failed: {value}"
        if problem is None:
            controller = faults.Silence(
                _controller(setting["width"]),
                fault["start"],
                fault["duration"],
                setting["camera_hz"],
                run["label"],
            )
            with sim.World(
                seed=run["seed"],
                scenario=run["scenario"],
                width=setting["width"],
                height=setting["height"],
            ) as world:
                try:
                    episode = loop.follow(
                        world,
                        controller=controller,
                        duration=run["episode_seconds"],
                        camera_hz=setting["camera_hz"],
                        safety=_RemoteLayer(caller, setting["settings"]),
                    )
                    problem = _judge(episode, setting["settings"], fault, setting["camera_hz"])
                except _Broken as error:
                    problem = str(error)
        if problem is None:
            passed += 1
        else:
            failures.append(f"case {number_} ({case.label}): {problem}")
    return Outcome(passed, len(cases), summary(passed, len(cases), failures, noun="runs"))


_FORBIDDEN = ("q1course.safety.SafetyLayer",)

TASKS = (
    Task("08.clamp", FUNCTION, 2, lambda: _stream_cases("clamp"), forbidden=_FORBIDDEN, run=_play),
    Task(
        "08.acceleration",
        FUNCTION,
        3,
        lambda: _stream_cases("acceleration"),
        forbidden=_FORBIDDEN,
        run=_play,
    ),
    Task(
        "08.watchdog",
        FUNCTION,
        3,
        lambda: _stream_cases("watchdog"),
        forbidden=_FORBIDDEN,
        run=_play,
    ),
    Task("08.estop", FUNCTION, 2, lambda: _stream_cases("estop"), forbidden=_FORBIDDEN, run=_play),
    Task(
        "08.in_the_loop", FUNCTION, 3, _simulation_cases, forbidden=_FORBIDDEN, run=_run_simulation
    ),
)
