"""Exercise 07's grading: the solution scores full marks and the blank exercise zero on real
kernels; a deliberately wrong answer to each task loses that task's points (in process, through
the grader's own JSON wire format)."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from _grading import grade

from q1course.grading import prelude
from q1course.grading.tasks import tasks_of

ROOT = Path(__file__).resolve().parent.parent

LESSON = "07_depth_and_point_clouds"


def test_solution_full_marks_exercise_zero(tmp_path):
    for name, folder in (("solution", "solutions"), ("exercise", "exercises")):
        (tmp_path / "submissions" / name).mkdir(parents=True)
        notebook = f"{LESSON}.ipynb"
        # a copy: the grader follows no links in a submissions folder
        shutil.copy(ROOT / folder / notebook, tmp_path / "submissions" / name / notebook)
    rows, feedbacks = grade(tmp_path / "submissions", "--lessons", LESSON)
    feedback = feedbacks["solution"]
    for task in tasks_of(LESSON):
        assert float(rows["solution"][task.id]) == task.points, feedback
        assert float(rows["exercise"][task.id]) == 0
    assert float(rows["solution"]["total"]) == 8


def _backproject(depth, fx, fy, cx, cy):
    rows, cols = np.nonzero(np.isfinite(depth) & (depth > 0))
    z = depth[rows, cols].astype(float)
    return np.column_stack(((cols - cx) * z / fx, (rows - cy) * z / fy, z))


def _y_up(depth, fx, fy, cx, cy):  # a common slip: y measured upwards, not ROS's y down
    return _backproject(depth, fx, fy, cx, cy) * [1.0, -1.0, 1.0]


def _pick(labels, red):
    counted = labels[red & (labels >= 0)]
    return None if counted.size == 0 else int(np.argmax(np.bincount(counted)))


def _pick_counting_noise(labels, red):  # forgets that noise (-1) and floor (-2) are no cluster
    values, counts = np.unique(labels[red], return_counts=True)
    return None if values.size == 0 else int(values[np.argmax(counts)])


def _centre(points, radius):
    from q1course.points import fit_sphere

    return tuple(fit_sphere(points, radius)[0])


def _surface_mean(points, radius):
    return tuple(points.mean(axis=0))


def _caller(functions):
    """The grader's caller, without a kernel: inputs and results cross the same JSON wire."""

    def call(name, args, timeout=None, instantiate=False):
        decoded = [
            prelude.decode(json.loads(json.dumps(prelude.encode(a))), live=True) for a in args
        ]
        value = functions[name](*decoded)
        return "ok", prelude.decode(json.loads(json.dumps(prelude.encode(value))))

    return call


@pytest.mark.parametrize(
    "task_id, right, wrong",
    [
        ("07.backproject", _backproject, _y_up),
        ("07.pick_ball_cluster", _pick, _pick_counting_noise),
        ("07.ball_position", _centre, _surface_mean),
    ],
)
def test_a_wrong_answer_loses_the_tasks_points(task_id, right, wrong):
    task = next(t for t in tasks_of(LESSON) if t.id == task_id)
    good = task.grade(_caller({task.function: right}))
    assert good.passed == good.total > 0 and good.reason == ""
    bad = task.grade(_caller({task.function: wrong}))
    assert bad.passed < bad.total and bad.reason
