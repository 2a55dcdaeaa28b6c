"""The autograder: ``q1course grade SUBMISSIONS --out gradebook.csv [--jobs N]``.

Modules, in the order a submission meets them: :mod:`.batch` (find submissions, run them in
parallel, write the gradebook and feedback), :mod:`.worker` (one notebook, own process),
:mod:`.static` (read the code with ``ast``), :mod:`.kernel` (fresh kernel, calls that return JSON),
:mod:`.prelude` (the kernel-side half of that wire), :mod:`.tasks` and ``lessonNN`` (tasks, hidden
cases, expected answers from q1course), :mod:`.selfcheck` (what students run themselves).
Kept light: the kernel imports ``q1course.grading.selfcheck`` and should load nothing else.
"""


def main(argv=None):
    """Entry point of ``q1course grade``; returns the process exit code."""
    from .batch import main as batch_main

    return batch_main(argv)
