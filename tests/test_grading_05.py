"""Exercise 05 grades: the solution scores full marks, the blank exercise 0, wrong answers lose."""

import shutil
from pathlib import Path

import nbformat
import pytest
from _grading import grade

from q1course.grading import lesson05

ROOT = Path(__file__).resolve().parent.parent
NAME = "05_robustness_and_data"

# One deliberate mistake per task: (task id, text in the solution, its wrong replacement).
WRONG = [
    (
        "05.iou",
        "        return 1.0\n    return np.count_nonzero(a & b) / union",
        "        return 0.0\n    return np.count_nonzero(a & b) / union",
    ),
    (
        "05.score_frame",
        'return "hit" if error <= 8 else "miss"',
        'return "hit" if error <= 5 else "miss"',
    ),
    ("05.best_threshold", "if score > best_score:", "if score >= best_score:"),
]


def _student(root, name, notebook):
    folder = root / name
    folder.mkdir()
    nbformat.write(notebook, str(folder / f"{NAME}.ipynb"))


@pytest.fixture(scope="module")
def gradebook(tmp_path_factory):
    root = tmp_path_factory.mktemp("grade05")
    subs = root / "submissions"
    subs.mkdir()
    (subs / "solution").mkdir()
    shutil.copy(ROOT / "solutions" / f"{NAME}.ipynb", subs / "solution")
    (subs / "exercise").mkdir()
    shutil.copy(ROOT / "exercises" / f"{NAME}.ipynb", subs / "exercise")
    for task_id, right, wrong in WRONG:
        notebook = nbformat.read(str(ROOT / "solutions" / f"{NAME}.ipynb"), as_version=4)
        hits = [c for c in notebook.cells if c.cell_type == "code" and right in c.source]
        assert len(hits) == 1, task_id
        hits[0].source = hits[0].source.replace(right, wrong)
        _student(subs, task_id.replace(".", "_"), notebook)
    return grade(subs, "--lessons", NAME)


def test_solution_scores_full_marks(gradebook):
    rows, feedback = gradebook
    for task in lesson05.TASKS:
        assert float(rows["solution"][task.id]) == task.points, feedback["solution"]


def test_blank_exercise_scores_zero(gradebook):
    rows, feedback = gradebook
    assert all(float(rows["exercise"][t.id]) == 0 for t in lesson05.TASKS), feedback["exercise"]


@pytest.mark.parametrize("task_id", [w[0] for w in WRONG])
def test_each_wrong_answer_loses_points_on_its_task_only(gradebook, task_id):
    rows, feedback = gradebook
    row, text = rows[task_id.replace(".", "_")], feedback[task_id.replace(".", "_")]
    for task in lesson05.TASKS:
        if task.id == task_id:
            assert float(row[task.id]) < task.points, text
        elif not (
            task_id == "05.iou" and task.id == "05.best_threshold"
        ):  # it uses the student's iou
            assert float(row[task.id]) == task.points, (task.id, text)
