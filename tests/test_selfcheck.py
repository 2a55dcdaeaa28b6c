"""Each self-check catches the deliberate mistakes of ``tests/_mistakes.py``; the solution passes.

A self-check should mark down what the grader marks down, and say so in the grader's words: every
mistake here loses points in the grader too (``tests/test_grading_cases.py``). The functions run
in this process, as they would in the student's kernel.
"""

import contextlib
import importlib
import io
import linecache
import math

import pytest
from _mistakes import MISTAKES, WORDS, solution_cells

from q1course.grading import selfcheck
from q1course.grading.tasks import LESSONS, tasks_of

_NAMESPACES = {}
SELFCHECK_LESSONS = sorted(
    lesson
    for lesson in LESSONS
    if all(hasattr(selfcheck, f"check_{t.function}") for t in tasks_of(lesson))
)
"""Lessons whose self-checks are ``selfcheck.check_<function>`` (exercises 05-08 have their own)."""


def _run_cell(source, namespace, name):
    """Run ``source`` as a notebook cell does: ``inspect.getsource`` finds its definitions."""
    filename = f"<cell {name}>"
    linecache.cache[filename] = (len(source), None, source.splitlines(True), filename)
    exec(compile(source, filename, "exec"), namespace)  # noqa: S102 - the course's own code


def _namespace(lesson):
    """The solution's definitions of ``lesson`` (a fresh copy each call), run once."""
    if lesson not in _NAMESPACES:
        namespace = {"__name__": "__main__"}
        with contextlib.redirect_stdout(io.StringIO()):  # the set-up cells print
            for index, cell in enumerate(solution_cells(lesson)):
                _run_cell(cell, namespace, f"{lesson} {index}")
        _NAMESPACES[lesson] = namespace
    return dict(_NAMESPACES[lesson])


_CATCHING_START = {
    "stop_never_searches": ("behind", 1),
    "stop_by_publishing_nothing": ("static", 1),
}
"""The public start of the StopAtBall self-check that shows each mistake (the others take time)."""


def _self_check(function_name, function, mistake=None, check=""):
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        if check:
            module, name = check.split(".")
            checker = getattr(importlib.import_module(f"q1course.grading.{module}"), name)
            assert checker(function) is None
        elif function_name == "StopAtBall":
            start = _CATCHING_START.get(mistake)
            assert start is None or start in selfcheck._PUBLIC_STARTS
            starts = selfcheck._PUBLIC_STARTS if start is None else (start,)
            assert selfcheck.check_stop_at_ball(function, starts) is None
        else:
            assert getattr(selfcheck, f"check_{function_name}")(function) is None
    return printed.getvalue()


@pytest.mark.parametrize("mistake", MISTAKES, ids=lambda m: m.name)
def test_the_self_check_catches_the_mistake_in_the_graders_words(mistake):
    namespace = _namespace(mistake.lesson)
    exec(mistake.source, namespace)  # noqa: S102
    printed = _self_check(
        mistake.function, namespace[mistake.function], mistake.name, mistake.check
    )
    failed = ("✗ not yet", "✗ fix the error first", "✗ some checks failed")
    assert any(verdict in printed for verdict in failed), printed
    assert WORDS[mistake.name] in printed, printed


@pytest.mark.parametrize("lesson", SELFCHECK_LESSONS)
def test_the_solution_passes_every_self_check(lesson):
    namespace = _namespace(lesson)
    for task in tasks_of(lesson):
        printed = _self_check(task.function, namespace[task.function])
        assert "✗" not in printed and "✓ passes the self-check" in printed, printed
        assert "⚠" not in printed, printed  # the solution's own code is what the lint reads too


def test_every_graded_task_has_a_mistake():
    covered = {(m.lesson, m.function) for m in MISTAKES if m.lesson in SELFCHECK_LESSONS}
    assert covered == {
        (lesson, t.function) for lesson in SELFCHECK_LESSONS for t in tasks_of(lesson)
    }
    assert len({m.name for m in MISTAKES}) == len(MISTAKES) and set(WORDS) == {
        m.name for m in MISTAKES
    }


def test_a_failed_expectation_prints_its_reason_and_a_crash_is_no_pass(capsys):
    selfcheck._run("t", "g", lambda: 2, (), [("is one", lambda v: v == 1 or "it is not one")])
    selfcheck._run("t", "g", lambda: 1, (), [("crashes", lambda v: v.missing)])
    printed = capsys.readouterr().out
    assert "NO\n            it is not one" in printed
    assert printed.count("✗ not yet") == 2 and "✓" not in printed


def test_the_solution_passes_exercise_08s_stream_self_checks():
    namespace = _namespace("08_engineering")
    for name in ("check_clamp", "check_acceleration", "check_watchdog", "check_estop"):
        printed = _self_check("drive", namespace["drive"], check=f"selfcheck08.{name}")
        assert "✗" not in printed and "✓ all public checks passed" in printed, printed
        assert "⚠" not in printed, printed


def test_a_rule_broken_late_in_the_stream_shows_its_step_without_the_expected_value():
    mistake = next(m for m in MISTAKES if m.name == "watchdog_stale_at_the_timeout")
    namespace = _namespace(mistake.lesson)
    exec(mistake.source, namespace)  # noqa: S102
    printed = _self_check("drive", namespace["drive"], check=mistake.check)
    # step 13 is past the 8 outputs the "returned" line shows: its input and output are printed
    assert (
        "first broken at step 13 (t = 1.5 s): no command -> returned (0.1375, +0.0000)" in printed
    )
    assert "expected" not in printed.split("first broken at", 1)[1].splitlines()[0]


def test_choose_kp_is_checked_at_a_margin_passed_to_it():
    printed = _self_check("choose_kp", _namespace("03_p_control_analysis")["choose_kp"])
    assert "min_phase_margin_deg=45" in printed and "✗" not in printed, printed


def test_a_gain_far_too_large_gets_no_ok_for_being_the_fastest():
    def fifty_seven_times(fx, delay, min_phase_margin_deg=60.0):
        return 57 * math.radians(90.0 - min_phase_margin_deg) / delay / fx

    printed = _self_check("choose_kp", fifty_seven_times)
    lines = [line for line in printed.splitlines() if "the fastest gain that keeps" in line]
    assert lines and all(line.rstrip().endswith("NO") for line in lines), printed
    assert "✓" not in printed


@pytest.mark.parametrize(
    "check, answer",
    [
        ("pixel_to_bearing", "0.543961"),
        ("max_stable_kp", "0.0742"),
        ("heading_margins", "5.291"),
        ("heading_margins", "74.8"),
        ("heading_margins", "5.93"),
        ("bgr_to_hsv", "hue 60"),
    ],
)
def test_the_self_checks_do_not_print_the_numbers_asked_for(check, answer):
    for lesson in SELFCHECK_LESSONS:
        namespace = _namespace(lesson)
        if check in namespace:
            printed = _self_check(check, namespace[check])
            # what came back is the student's own; the expectations must not give it away
            expectations = [line for line in printed.splitlines() if "expected:" in line]
            assert expectations and not any(answer in line for line in expectations), printed
            return
    raise AssertionError(f"no solution defines {check}")


@pytest.mark.parametrize(
    "lesson, function, source, used",
    [
        (
            "01_hsv_segmentation",
            "red_mask",
            "from q1course import vision\n\n\n"
            "def red_mask(bgr):\n    return vision.hsv_mask(bgr)\n",
            "q1course.vision.hsv_mask",
        ),
        (
            "01_hsv_segmentation",
            "bgr_to_hsv",
            "def bgr_to_hsv(b, g, r):\n"
            "    hsv = cv2.cvtColor(np.array([[[b, g, r]]], np.uint8), cv2.COLOR_BGR2HSV)\n"
            "    return tuple(int(x) for x in hsv[0, 0])\n",
            "cv2.cvtColor",
        ),
        (
            "03_p_control_analysis",
            "max_stable_kp",
            "from q1course import analysis\n\n\ndef _limit(fx, delay):\n"
            "    return analysis.max_stable_kp(fx, delay)\n\n\n"
            "def max_stable_kp(fx, delay):\n    return _limit(fx, delay)\n",
            "q1course.analysis.max_stable_kp",
        ),
    ],
)
def test_a_forbidden_implementation_passes_but_is_warned_about_as_the_grader_lints(
    lesson, function, source, used
):
    namespace = _namespace(lesson)
    _run_cell(source, namespace, f"forbidden {function}")
    printed = _self_check(function, namespace[function])
    assert "✓ passes the self-check" in printed, printed
    warning = f"⚠ the grader will not count this: `{function}` calls {used}"
    assert warning in printed, printed


def test_a_layer_built_on_the_reference_is_warned_about_by_its_class_name():
    namespace = _namespace("08_engineering")
    cell = next(c for c in solution_cells("08_engineering") if "class SafetyLayer:" in c)
    source = cell.replace(
        "class SafetyLayer:\n",
        "import q1course.safety\n\n\nclass SafetyLayer(q1course.safety.SafetyLayer):\n",
    )
    _run_cell(source, namespace, "subclassed SafetyLayer")
    printed = _self_check("drive", namespace["drive"], check="selfcheck08.check_clamp")
    assert "✓ all public checks passed" in printed, printed
    assert (
        "⚠ the grader will not count this: `SafetyLayer` uses q1course.safety.SafetyLayer"
        in printed
    ), printed
