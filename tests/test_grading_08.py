"""Exercise 08's grader, end to end on real kernels: the solution scores full marks, the blank
exercise zero, and a layer that breaks one rule loses points on that rule's task (a missing clamp
or ramp also shows in other tasks' streams, which exercise every rule at once; a missing watchdog
or latch shows only where it should), graded in one batch like tests/test_grading.py."""

import shutil

import nbformat
import pytest
from _grading import grade
from test_grading import ROOT

from q1course.grading.tasks import tasks_of

LESSON = "08_engineering"
SOLUTION = ROOT / "solutions" / f"{LESSON}.ipynb"

# One wrong layer per rule: (student, text in the solution's class cell, replacement).
WRONG = {
    "no_clamp": (
        (
            "            v = min(max(command.linear_x, -self.max_linear), self.max_linear)\n"
            "            w = min(max(command.angular_z, -self.max_angular), self.max_angular)\n"
        ),
        "            v, w = command.linear_x, command.angular_z\n",
    ),
    "no_ramp": (
        "        limits = (self.max_linear_accel * dt, self.max_angular_accel * dt)\n",
        "        limits = (1e9, 1e9)\n",
    ),
    "no_watchdog": (
        "        stale = self.last_command is None or t - self.last_command > self.timeout\n",
        "        stale = self.last_command is None\n",
    ),
    "estop_not_latched": (
        "            self.last_command = t\n",
        "            self.last_command = t\n            self.stopped = False\n",
    ),
    "uses_reference": (
        "class SafetyLayer:\n",
        "import q1course.safety\n\n\nclass SafetyLayer(q1course.safety.SafetyLayer):\n",
    ),
}
LOSES = {
    "no_clamp": {"08.clamp"},
    "no_ramp": {"08.acceleration"},
    "no_watchdog": {"08.watchdog", "08.in_the_loop"},
    "estop_not_latched": {"08.estop"},
    "uses_reference": {t.id for t in tasks_of(LESSON)},
}
ISOLATED = {"no_watchdog", "estop_not_latched"}  # every other task keeps full marks


def _variant(old, new):
    notebook = nbformat.read(str(SOLUTION), as_version=4)
    cell = next(
        c for c in notebook.cells if c.cell_type == "code" and "class SafetyLayer" in c.source
    )
    assert old in cell.source, old
    cell.source = cell.source.replace(old, new)
    return notebook


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    root = tmp_path_factory.mktemp("grade08")
    submissions = root / "submissions"
    submissions.mkdir()
    # copies: the grader follows no links in a submissions folder
    shutil.copy(SOLUTION, submissions / "solution.ipynb")
    shutil.copy(ROOT / "exercises" / f"{LESSON}.ipynb", submissions / "exercise.ipynb")
    for student, (old, new) in WRONG.items():
        nbformat.write(_variant(old, new), str(submissions / f"{student}.ipynb"))
    return grade(submissions, "--lessons", "08")


def test_the_solution_scores_full_marks_and_the_exercise_zero(graded):
    rows, feedback = graded
    tasks = tasks_of(LESSON)
    for task in tasks:
        assert float(rows["solution"][task.id]) == task.points, feedback["solution"]
        assert float(rows["exercise"][task.id]) == 0, feedback["exercise"]
    assert float(rows["solution"]["total"]) == sum(t.points for t in tasks) == 13
    assert "not written yet" in feedback["exercise"]


@pytest.mark.parametrize("student", sorted(WRONG))
def test_a_layer_breaking_one_rule_loses_that_rules_points(graded, student):
    rows, feedback = graded
    for task in tasks_of(LESSON):
        points = float(rows[student][task.id])
        if task.id in LOSES[student]:
            assert points < task.points, (task.id, feedback[student])
        elif student in ISOLATED:
            assert points == task.points, (task.id, feedback[student])
    assert float(rows[student]["total"]) < 13
    if student == "uses_reference":
        assert "q1course.safety.SafetyLayer" in feedback[student]


def test_feedback_names_the_rule_not_the_expected_numbers(graded):
    _, feedback = graded
    assert "breaks the speed limits (clamp)" in feedback["no_clamp"]
    assert "faster than the acceleration limits" in feedback["no_ramp"]
    assert "not zero while the e-stop is latched" in feedback["estop_not_latched"]
    assert "(watchdog)" in feedback["no_watchdog"]
