"""Exercise 06 graded end to end: the solution scores full marks, the blank exercise zero, and a
notebook with one deliberate mistake per task loses that task's points; plus the checks alone."""

import json
from pathlib import Path

import nbformat
import pytest
from _grading import grade

from q1course import fast, vision
from q1course.grading import lesson06, prelude

ROOT = Path(__file__).resolve().parent.parent
NAME = "06_roi_tracker.ipynb"
MISTAKES = {  # one per task: what a student might get wrong
    "+ margin\n": "+ margin - 1\n",  # search_window: a window one pixel short on each side
    "    if mask[band].any():\n        return None\n": "",  # find_in_window: trusts a cut blob
    # RoiTracker: never uses its window, so it searches the full frame every time
    "        if self.last is not None:": "        if False:",
}


def _wrong_notebook(path):
    notebook = nbformat.read(ROOT / "solutions" / NAME, as_version=4)
    for cell in notebook.cells:
        for old, new in MISTAKES.items():
            if cell.cell_type == "code" and old in cell.source:
                cell.source = cell.source.replace(old, new)
    nbformat.write(notebook, path)


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    root = tmp_path_factory.mktemp("grading06")
    subs = root / "submissions"
    for student in ("solution", "exercise", "wrong"):
        (subs / student).mkdir(parents=True)
    (subs / "solution" / NAME).write_bytes((ROOT / "solutions" / NAME).read_bytes())
    (subs / "exercise" / NAME).write_bytes((ROOT / "exercises" / NAME).read_bytes())
    _wrong_notebook(subs / "wrong" / NAME)
    return grade(subs, "--lessons", "06")


def test_solution_scores_full_marks(graded):
    rows, feedback = graded
    for task in lesson06.TASKS:
        assert float(rows["solution"][task.id]) == task.points, feedback["solution"]


def test_blank_exercise_scores_zero(graded):
    rows, feedback = graded
    assert all(float(rows["exercise"][task.id]) == 0 for task in lesson06.TASKS)
    assert "not written yet" in feedback["exercise"]


def test_each_mistake_loses_its_task(graded):
    rows, feedback = graded
    for task in lesson06.TASKS:
        assert float(rows["wrong"][task.id]) < task.points, (task.id, feedback["wrong"])
    assert "searched the full frame" in feedback["wrong"]  # the tracker that never tracks


def _wire(value):
    return prelude.decode(json.loads(json.dumps(prelude.encode(value))))


def test_track_check_wants_the_tracked_ball_not_the_biggest_blob():
    task = next(t for t in lesson06.TASKS if t.id == "06.track")
    case = next(c for c in task.cases() if "bigger red blob" in c.label)
    frames = case.args[0]
    reference = fast.Tracker()
    right = [reference.find_target(f) for f in frames]
    assert task.check(_wire([right, reference.full_searches]), case) is None
    # the article's detector on every frame: jumps to the bigger blob, and never tracks
    article = [vision.find_target(f) for f in frames]
    assert task.check(_wire([article, reference.full_searches]), case) is not None
    assert task.check(_wire([right, len(frames) + 5]), case) is not None
    assert task.check(_wire([right, 0]), case) is not None
