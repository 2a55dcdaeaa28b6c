"""What a graded task is, how its cases are run, and which tasks each exercise notebook has.

A :class:`Task` names the student's function, its points, the reference paths its solution may
not call, and builds its hidden :class:`Case` s in the grader's process, where the expected
answers are computed from q1course. ``check(returned, case)`` compares one returned value (plain
data decoded from JSON) with the case and explains a failure without revealing the answer.
"""

import importlib
import json
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

LESSONS = {
    "01_hsv_segmentation": "q1course.grading.lesson01",
    "02_centroid": "q1course.grading.lesson02",
    "03_p_control_analysis": "q1course.grading.lesson03",
    "04_closed_loop_sim": "q1course.grading.lesson04",
    "05_robustness_and_data": "q1course.grading.lesson05",
    "06_roi_tracker": "q1course.grading.lesson06",
    "07_depth_and_point_clouds": "q1course.grading.lesson07",
    "08_engineering": "q1course.grading.lesson08",
}
"""Exercise notebook stem -> module defining its ``TASKS``."""


@dataclass(frozen=True)
class Case:
    """One hidden case: a label the student may see, the inputs, and the expected answer."""

    label: str
    args: tuple
    expected: object = None


@dataclass
class Outcome:
    """How a task went: cases passed out of cases run, and why points were lost."""

    passed: int
    total: int
    reason: str = ""


@dataclass(frozen=True)
class Task:
    """A graded task of an exercise notebook.

    Attributes
    ----------
    id : str
        Column name in the gradebook, ``"<lesson number>.<function>"``.
    function : str
        Name of the student's function (or class) in the notebook.
    points : int
    cases : callable
        ``cases() -> list[Case]``, computed in the grader's process.
    check : callable
        ``check(returned, case) -> None`` when right, else a reason (no expected values in it).
    forbidden : tuple of str
        Dotted paths a solution may not reach (the reference it re-implements).
    run : callable, optional
        ``run(task, caller) -> Outcome`` for tasks that are not "call once per case".
    """

    id: str
    function: str
    points: int
    cases: Callable
    check: Callable = None
    forbidden: tuple = ()
    run: Callable = None
    call_timeout: float = None  # seconds per call when the task needs more than the default

    def grade(self, caller):
        return (self.run or run_cases)(self, caller)


def run_cases(task, caller):
    """Call the student's function once per case; a timeout or a dead kernel ends the task."""
    cases = task.cases()
    passed, failures = 0, []
    for number, case in enumerate(cases, 1):
        status, value = caller(task.function, case.args, timeout=task.call_timeout)
        if status == "missing":
            return Outcome(0, len(cases), value)
        if status == "ok":
            problem = checked(task, value, case)
            if problem is None:
                passed += 1
                continue
        else:
            problem = value
        failures.append(f"case {number} ({case.label}): {problem}")
        if status in ("timeout", "died"):
            break
    return Outcome(passed, len(cases), summary(passed, len(cases), failures))


UNREADABLE = "the grader could not evaluate the returned value"


def checked(task, value, case):
    """``task.check(value, case)``; a check that raises on the returned value fails the case.

    The value is the student's (``choose_kp`` returning 1e200 makes a margin computation raise):
    it must cost that case, not leave the notebook "not graded" for ever. An error anywhere else
    in the grader is still the grader's.
    """
    try:
        return task.check(value, case)
    except Exception as error:  # noqa: BLE001 - any failure on a student's value is that value's
        return f"{UNREADABLE} ({type(error).__name__})"


def summary(passed, total, failures, noun="cases"):
    """``"N of M cases right; first wrong: ... (and K more)"``, or ``""`` when nothing failed."""
    if not failures:
        return ""
    more = f" (and {len(failures) - 1} more)" if len(failures) > 1 else ""
    return f"{passed} of {total} {noun} right; first wrong: {failures[0]}{more}"


_CASES_DIR = None
"""Folder of the instructor's own case files (``q1course grade --cases DIR``); None: the shipped ones."""


def use_cases(folder):
    """Read hidden cases from ``folder`` (``NN_*.json`` like the shipped ones) instead of the package's.

    Call it before any task's cases are built (the worker does, once, in its own process).
    """
    global _CASES_DIR
    _CASES_DIR = None if folder is None else Path(folder)


def case_file(lesson, folder=None):
    """Where the cases of ``lesson`` are read from: ``folder``, else ``--cases``, else the package."""
    folder = folder if folder is not None else _CASES_DIR
    if folder is not None:
        return Path(folder) / f"{lesson}.json"
    return resources.files("q1course.grading").joinpath("cases", f"{lesson}.json")


def load_cases(lesson):
    """The hidden case data of ``lesson``, read in the grader's process only.

    The shipped files (package data) are public, like the rest of the course; instructors who
    want cases their students cannot have seen keep their own files and grade with ``--cases DIR``.
    """
    return json.loads(case_file(lesson).read_text())


def tasks_of(lesson):
    """The tasks of exercise notebook ``lesson`` (e.g. ``"01_hsv_segmentation"``)."""
    if lesson not in LESSONS:
        raise ValueError(f"lesson must be one of {sorted(LESSONS)}, got {lesson!r}")
    return importlib.import_module(LESSONS[lesson]).TASKS


def describe(value):
    """A short description of a returned value's type and shape (never its contents)."""
    import numpy as np

    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape} and dtype {value.dtype}"
    if isinstance(value, dict) and "__object__" in value:
        return f"a {value['__object__']} object"
    if isinstance(value, dict):
        return f"a dict with keys {sorted(value)[:6]}"
    if isinstance(value, list):
        return f"a sequence of {len(value)} items"
    return f"a {type(value).__name__}"
