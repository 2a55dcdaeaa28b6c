"""exercises/ is generated from solutions/ and must stay so; the generator changes only what it should."""

import shutil
from pathlib import Path

import nbformat
import pytest

from q1course import exercises
from q1course.grading.tasks import LESSONS, tasks_of

ROOT = Path(__file__).resolve().parent.parent
SOLUTIONS = sorted((ROOT / "solutions").glob("[0-9][0-9]_*.ipynb"))


def _has_region(source):
    return any(exercises.BEGIN.match(line) for line in source.splitlines())


def test_committed_exercises_are_up_to_date_with_the_solutions():
    assert exercises.stale(ROOT / "solutions", ROOT / "exercises") == []


def test_check_mode_reports_a_stale_exercise_and_generation_fixes_it(tmp_path, capsys):
    shutil.copytree(ROOT / "solutions", tmp_path / "solutions")
    shutil.copytree(ROOT / "exercises", tmp_path / "exercises")
    dirs = ["--solutions", str(tmp_path / "solutions"), "--exercises", str(tmp_path / "exercises")]
    assert exercises.main(["--check", *dirs]) == 0
    solution = tmp_path / "solutions" / SOLUTIONS[0].name
    notebook = nbformat.read(str(solution), as_version=4)
    notebook.cells[0].source += "\n\nA new sentence in the introduction."
    nbformat.write(notebook, str(solution))
    (tmp_path / "exercises" / "99_orphan.ipynb").write_text("{}")
    assert exercises.main(["--check", *dirs]) == 1
    err = capsys.readouterr().err
    assert f"{SOLUTIONS[0].name}: stale" in err and "99_orphan.ipynb: has no solution" in err
    assert exercises.main(dirs) == 0
    (tmp_path / "exercises" / "99_orphan.ipynb").unlink()
    assert exercises.main(["--check", *dirs]) == 0


def test_a_region_becomes_the_placeholder_at_its_indentation_and_nothing_else_changes():
    source = (
        'def f(x):\n    """Doc."""\n    ### BEGIN SOLUTION\n    y = x + 1\n    return y\n'
        "    ### END SOLUTION\n\n\nLIMIT = 3\n### BEGIN SOLUTION\nanswer = 42\n### END SOLUTION"
    )
    assert exercises.strip_solutions(source) == (
        'def f(x):\n    """Doc."""\n    # YOUR CODE HERE\n    raise NotImplementedError()\n'
        "\n\nLIMIT = 3\n# YOUR CODE HERE\nraise NotImplementedError()"
    )
    assert exercises.strip_solutions("x = 1\n") == "x = 1\n"


@pytest.mark.parametrize(
    "source, message",
    [
        ("### BEGIN SOLUTION\nx = 1\n", "never closed"),
        ("x = 1\n### END SOLUTION\n", "without BEGIN"),
        ("### BEGIN SOLUTION\n### BEGIN SOLUTION\n### END SOLUTION\n", "inside another"),
    ],
)
def test_unbalanced_markers_are_errors_that_say_where(source, message):
    with pytest.raises(ValueError, match=message):
        exercises.strip_solutions(source, "cell 3")


@pytest.mark.parametrize("solution_path", SOLUTIONS, ids=lambda p: p.stem)
def test_generated_exercise_differs_from_its_solution_only_in_regions_and_outputs(solution_path):
    solution = nbformat.read(str(solution_path), as_version=4)
    exercise = nbformat.read(str(ROOT / "exercises" / solution_path.name), as_version=4)
    assert exercise.metadata == solution.metadata
    assert len(exercise.cells) == len(solution.cells)
    for theirs, ours in zip(solution.cells, exercise.cells):
        assert (ours.cell_type, ours.id) == (theirs.cell_type, theirs.id)
        if ours.cell_type == "code":
            assert ours.outputs == [] and ours.execution_count is None
        if _has_region(theirs.source):
            assert not _has_region(ours.source)
            assert (
                "raise NotImplementedError()" in ours.source
                if ours.cell_type == "code"
                else "_YOUR ANSWER HERE_" in ours.source
            )
        else:
            assert ours.source == theirs.source


@pytest.mark.parametrize("solution_path", SOLUTIONS, ids=lambda p: p.stem)
def test_each_graded_function_is_a_solution_region_with_a_selfcheck(solution_path):
    solution = nbformat.read(str(solution_path), as_version=4)
    assert solution.metadata["q1course"]["exercise"] == solution_path.stem in LESSONS
    code = [c for c in solution.cells if c.cell_type == "code"]
    assert all(c.outputs or c.execution_count for c in code if c.source.strip()), (
        "solutions are committed executed"
    )
    for task in tasks_of(solution_path.stem):
        definition = [
            c
            for c in code
            if f"def {task.function}(" in c.source or f"class {task.function}" in c.source
        ]
        assert len(definition) == 1 and _has_region(definition[0].source), task.id
        checks = [
            c
            for c in code
            if c.metadata.get("q1course", {}).get("selfcheck") and task.function in c.source
        ]
        assert checks, f"{task.id} has no self-check cell"
