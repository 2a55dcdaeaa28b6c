"""Exercise 03 (P control analysis): the article's rule, margins, the stable-gain limit, choosing kp."""

import functools
import math

from q1course import analysis
from q1course.controller import PController
from q1course.vision import Target

from .checks import close, number
from .tasks import Case, Task, describe, load_cases

LESSON = "03_p_control_analysis"
PHASE_MARGIN_DEG = 60.0
"""The design rule of task 4 (the course's, as in lesson 03; the article gives none): the fastest
gain that keeps at least this much phase margin."""

_REFERENCES = (
    "q1course.analysis.margins",
    "q1course.analysis.margins_of",
    "q1course.analysis.max_stable_kp",
    "q1course.analysis.max_stable_kp_sampled",
    "q1course.analysis.recommended_kp",
    # the loops the task text asks the student to build with python-control
    "q1course.analysis.heading_loop",
    "q1course.analysis.closed_loop",
    "q1course.analysis.sampled_heading_loop",
)


@functools.cache
def _data():
    return load_cases(LESSON)


def _command_cases():
    controller = PController()  # the article's parameters
    return [
        Case(f"target at x={x} px", (x,), controller(Target(float(x), 240.0, 500.0)))
        for x in _data()["target_x"]
    ]


def _check_command(value, case):
    fields = value.get("fields") if isinstance(value, dict) and "__object__" in value else None
    if not fields or not {"linear_x", "angular_z"} <= set(fields):
        return f"returned {describe(value)}; a controller.Twist(linear_x, angular_z) was expected"
    linear, angular = number(fields["linear_x"]), number(fields["angular_z"])
    if linear is None or angular is None:
        return "linear_x and angular_z must be finite numbers"
    if not close(linear, case.expected.linear_x, abs_tol=1e-9):
        return "linear_x is not the article's speed for this error"
    if not close(angular, case.expected.angular_z, abs_tol=1e-9):
        return "angular_z is not the article's clamped kp * error"
    return None


def _margin_cases():
    cases = []
    for kp, fx, delay in _data()["margins"]:
        m = analysis.margins(kp, fx, delay)
        cases.append(
            Case(
                f"kp={kp}, fx={fx}, delay={delay} s",
                (kp, fx, delay),
                (m.phase_margin_deg, m.crossover_rad_s, m.gain_margin),
            )
        )
    return cases


def _check_margins(value, case):
    if not isinstance(value, list) or len(value) != 3 or any(number(v) is None for v in value):
        return f"returned {describe(value)}; a tuple (phase_margin_deg, crossover_rad_s, gain_margin) was expected"
    pm, wc, gm = (number(v) for v in value)
    e_pm, e_wc, e_gm = case.expected
    if not close(pm, e_pm, abs_tol=0.5):
        return "phase margin off by more than 0.5 degree" + (
            " (degrees, not radians?)" if close(math.degrees(pm), e_pm, abs_tol=1) else ""
        )
    if not close(wc, e_wc, abs_tol=0.01 * abs(e_wc)):
        return "crossover frequency off by more than 1 %"
    if not close(gm, e_gm, abs_tol=0.01 * abs(e_gm)):
        return "gain margin off by more than 1 % (a factor, not dB)"
    return None


def _limit_cases():
    return [
        Case(f"fx={fx} px, delay={delay} s", (fx, delay), analysis.max_stable_kp(fx, delay))
        for fx, delay in _data()["latencies"]
    ]


def _check_limit(value, case):
    kp = number(value)
    if kp is None:
        return f"returned {describe(value)}; a finite gain in rad/s per pixel (float) was expected"
    if not close(kp, case.expected, abs_tol=0.01 * abs(case.expected)):
        return "off by more than 1 %"
    return None


def _choice_cases():
    return [
        Case(
            f"fx={fx} px, delay={delay} s",
            (fx, delay),
            analysis.recommended_kp(fx, delay, min_phase_margin_deg=PHASE_MARGIN_DEG),
        )
        for fx, delay in _data()["latencies"]
    ]


def _check_choice(value, case):
    kp = number(value)
    if kp is None or not kp > 0:
        return f"returned {describe(value)}; a positive gain in rad/s per pixel was expected"
    fx, delay = case.args
    if analysis.margins(kp, fx, delay).phase_margin_deg < PHASE_MARGIN_DEG - 0.1:
        return f"this gain leaves less than {PHASE_MARGIN_DEG:g} degrees of phase margin"
    if kp < 0.98 * case.expected:
        return f"a faster gain still keeps {PHASE_MARGIN_DEG:g} degrees (more than 2 % higher)"
    return None


TASKS = (
    Task(
        "03.article_command",
        "article_command",
        2,
        _command_cases,
        _check_command,
        forbidden=("q1course.controller.PController",),
    ),
    Task(
        "03.heading_margins",
        "heading_margins",
        3,
        _margin_cases,
        _check_margins,
        forbidden=_REFERENCES,
    ),
    Task("03.max_stable_kp", "max_stable_kp", 2, _limit_cases, _check_limit, forbidden=_REFERENCES),
    Task("03.choose_kp", "choose_kp", 3, _choice_cases, _check_choice, forbidden=_REFERENCES),
)
