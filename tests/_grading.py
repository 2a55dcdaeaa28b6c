"""Grade a submissions folder with the real batch and read back what an instructor gets."""

import csv

from q1course.grading import batch


def grade(submissions, *options):
    """Run ``q1course grade SUBMISSIONS --jobs 2 OPTIONS`` into ``gradebook.csv`` beside the folder.

    Returns ``(rows, feedback)``: the gradebook's rows and the feedback texts, by student.
    """
    root = submissions.parent
    out = root / "gradebook.csv"
    assert batch.main([str(submissions), "--out", str(out), "--jobs", "2", *options]) == 0
    with open(out, newline="") as handle:
        rows = {row["student"]: row for row in csv.DictReader(handle)}
    feedback = {p.stem: p.read_text() for p in (root / "gradebook_feedback").glob("*.txt")}
    return rows, feedback
