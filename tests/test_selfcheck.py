"""Each self-check catches the deliberate mistakes of ``tests/_mistakes.py``; the solution passes.

A self-check should mark down what the grader marks down, and say so in the grader's words: every
mistake here loses points in the grader too (``tests/test_grading_cases.py``). The functions run
in this process, as they would in the student's kernel.
"""

import contextlib
import io

import pytest
from _mistakes import MISTAKES, WORDS, solution_cells

from q1course.grading import selfcheck
from q1course.grading.tasks import LESSONS, tasks_of

_NAMESPACES = {}


def _namespace(lesson):
    """The solution's definitions of ``lesson`` (a fresh copy each call), run once."""
    if lesson not in _NAMESPACES:
        namespace = {}
        with contextlib.redirect_stdout(io.StringIO()):  # the set-up cells print
            for cell in solution_cells(lesson):
                exec(cell, namespace)  # noqa: S102 - the course's own solution code
        _NAMESPACES[lesson] = namespace
    return dict(_NAMESPACES[lesson])


_CATCHING_START = {
    "stop_never_searches": ("behind", 1),
    "stop_by_publishing_nothing": ("static", 1),
}
"""The public start of the StopAtBall self-check that shows each mistake (the others take time)."""


def _self_check(function_name, function, mistake=None):
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        if function_name == "StopAtBall":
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
    printed = _self_check(mistake.function, namespace[mistake.function], mistake.name)
    assert "✗ not yet" in printed, printed
    assert WORDS[mistake.name] in printed, printed


@pytest.mark.parametrize("lesson", sorted(LESSONS))
def test_the_solution_passes_every_self_check(lesson):
    namespace = _namespace(lesson)
    for task in tasks_of(lesson):
        printed = _self_check(task.function, namespace[task.function])
        assert "✗" not in printed and "✓ passes the self-check" in printed, printed


def test_every_graded_task_has_a_mistake():
    covered = {(m.lesson, m.function) for m in MISTAKES}
    assert covered == {(lesson, t.function) for lesson in LESSONS for t in tasks_of(lesson)}
    assert len({m.name for m in MISTAKES}) == len(MISTAKES) and set(WORDS) == {
        m.name for m in MISTAKES
    }


def test_a_failed_expectation_prints_its_reason_and_a_crash_is_no_pass(capsys):
    selfcheck._run("t", "g", lambda: 2, (), [("is one", lambda v: v == 1 or "it is not one")])
    selfcheck._run("t", "g", lambda: 1, (), [("crashes", lambda v: v.missing)])
    printed = capsys.readouterr().out
    assert "NO\n            it is not one" in printed
    assert printed.count("✗ not yet") == 2 and "✓" not in printed
