"""The grader's hidden cases mark down the mistakes its cases used to let through (issue 9).

Notebooks made of the solution with deliberate mistakes (``tests/_mistakes.py``) are graded in
one batch through ``q1course.grading``, as ``tests/test_grading.py`` grades the fixtures: each
mistake loses points on its task, with the reason its self-check gives, and the notebook's
other tasks keep full marks. The mistakes chosen are those the grader passed before (an
unrounded HSV, a hue of 180, a StopAtBall that never searches) or that its changed cases and
rules are about (the speed switch at exactly 30 px, the 60 degree design rule), and the two
cleaning mistakes the issue names.
"""

import nbformat
import pytest
from _grading import grade
from _mistakes import (
    FIRST_CASE_FAILS_OTHERWISE,
    MISTAKES,
    ROOT,
    WORDS,
    with_mistakes,
    write_notebook,
)

from q1course.grading.tasks import tasks_of

_BY_NAME = {m.name: m for m in MISTAKES}
NOTEBOOKS = {  # student -> mistakes in one notebook (one per task at most)
    "unrounded_hsv_and_close_then_open": ["hsv_unrounded_floats", "clean_close_then_open"],
    "hue_180_and_3x3_kernel": ["hsv_hue_180_not_wrapped", "clean_3x3_kernel"],
    "switch_inclusive_45_degrees_no_fx": [
        "command_switch_at_30_inclusive",
        "choose_kp_for_45_degrees",
        "max_kp_without_fx",
    ],
    "never_searches": ["stop_never_searches"],
    "second_range_from_170": ["red_mask_second_range_from_170"],
    "first_contour_and_no_m00_guard": ["detect_first_contour", "blob_without_m00_guard"],
    "choose_kp_ignores_its_margin": ["choose_kp_ignores_its_margin"],
    "watchdog_stale_at_the_timeout": ["watchdog_stale_at_the_timeout"],
}


@pytest.fixture(scope="module")
def graded(tmp_path_factory):
    root = tmp_path_factory.mktemp("mistakes")
    submissions = root / "submissions"
    for student, names in NOTEBOOKS.items():
        mistakes = [_BY_NAME[name] for name in names]
        assert len({m.lesson for m in mistakes}) == 1 and len(
            {m.task or m.function for m in mistakes}
        ) == len(names)
        (submissions / student).mkdir(parents=True)
        lesson = mistakes[0].lesson
        write_notebook(
            submissions / student / f"{lesson}.ipynb", lesson, with_mistakes(lesson, mistakes)
        )
    # exercise 08's layer built on the reference: its feedback must name the student's class
    notebook = nbformat.read(str(ROOT / "solutions" / "08_engineering.ipynb"), as_version=4)
    cell = next(c for c in notebook.cells if "class SafetyLayer:" in c.source)
    cell.source = cell.source.replace(
        "class SafetyLayer:\n",
        "import q1course.safety\n\n\nclass SafetyLayer(q1course.safety.SafetyLayer):\n",
    )
    (submissions / "subclasses_the_reference").mkdir()
    nbformat.write(notebook, str(submissions / "subclasses_the_reference" / "08_engineering.ipynb"))
    return grade(submissions)


@pytest.mark.parametrize("student", sorted(NOTEBOOKS))
def test_each_mistake_loses_points_and_the_rest_keeps_full_marks(graded, student):
    rows, feedback = graded
    row, text = rows[student], feedback[student]
    mistakes = [_BY_NAME[name] for name in NOTEBOOKS[student]]
    for task in tasks_of(mistakes[0].lesson):
        mistake = next(
            (m for m in mistakes if (m.task == task.id if m.task else m.function == task.function)),
            None,
        )
        line = next(line for line in text.splitlines() if line.startswith(task.id))
        if mistake is None:
            assert float(row[task.id]) == task.points, line
            continue
        assert float(row[task.id]) < task.points, line
        if mistake.name not in FIRST_CASE_FAILS_OTHERWISE:
            assert WORDS[mistake.name] in line, line


def test_a_stop_at_ball_that_never_searches_fails_only_the_starts_behind_the_robot(graded):
    rows, feedback = graded
    line = next(
        line
        for line in feedback["never_searches"].splitlines()
        if line.startswith("04.stop_at_ball")
    )
    task = next(t for t in tasks_of("04_closed_loop_sim") if t.id == "04.stop_at_ball")
    starts = [case.args[0] for case in task.cases()]
    behind = starts.count("behind")
    assert behind >= 2 and f"{len(starts) - behind} of {len(starts)} starts right" in line, line
    assert "(behind start" in line and float(rows["never_searches"][task.id]) == round(
        task.points * (len(starts) - behind) / len(starts), 2
    )


def test_the_hidden_cases_hold_a_hue_that_rounds_to_180_and_the_exact_speed_switch():
    hsv = next(t for t in tasks_of("01_hsv_segmentation") if t.function == "bgr_to_hsv")
    halved = []
    for b, g, r in (case.args for case in hsv.cases()):
        spread = max(b, g, r) - min(b, g, r)
        if r == max(b, g, r) and spread and g < b:  # red with some blue: angle just below 360
            halved.append(round((360 + 60 * (g - b) / spread) / 2))
    assert 180 in halved  # which is hue 0, as OpenCV's expected value there says
    assert next(c.expected[0] for c in hsv.cases() if c.args == (2, 0, 230)) == 0
    command = next(t for t in tasks_of("03_p_control_analysis") if t.function == "article_command")
    assert any(abs(320 - case.args[0]) == 30 for case in command.cases())


def test_a_layer_built_on_the_reference_is_named_not_the_given_drive(graded):
    rows, feedback = graded
    for task in tasks_of("08_engineering"):
        line = next(
            line
            for line in feedback["subclasses_the_reference"].splitlines()
            if line.startswith(task.id)
        )
        assert float(rows["subclasses_the_reference"][task.id]) == 0, line
        assert "`SafetyLayer` uses q1course.safety.SafetyLayer" in line and "`drive`" not in line
