"""The autograder: ``q1course grade SUBMISSIONS --out gradebook.csv [--jobs N]``.

Modules, in the order a submission meets them: :mod:`.batch` (find submissions, build a student
edition of q1course per exercise with :mod:`.edition`, run the notebooks in parallel, validate
results, write the gradebook and feedback), :mod:`.worker` (one notebook, own process, trusted),
:mod:`.static` (a lint read with ``ast``), :mod:`.kernel` (a fresh kernel inside the
:mod:`.sandbox`, calls that return JSON), :mod:`.prelude` (the kernel-side half of that wire),
:mod:`.tasks` and ``lessonNN`` (tasks, hidden cases, expected answers from q1course),
:mod:`.selfcheck` (what students run themselves). Kept light: the kernel imports
``q1course.grading.selfcheck`` and should load nothing else.
"""

import sys

# nbformat (in every worker) imports jsonschema, which imports the optional rfc3987_syntax if
# installed; building its grammar costs seconds (nbformat's import: 4.5 s -> 0.3 s here), and no
# notebook uses the "iri" formats it checks. A module set to None in sys.modules is an ImportError.
sys.modules.setdefault("rfc3987_syntax", None)


def main(argv=None):
    """Entry point of ``q1course grade``; returns the process exit code."""
    from .batch import main as batch_main

    return batch_main(argv)
