"""Grade one submitted notebook (runs in its own process, so a crash costs one notebook only).

``python -m q1course.grading.worker NOTEBOOK LESSON RESULT.json --timeout S --cell-timeout S
--call-timeout S [--cases DIR]`` writes ``{"tasks": {id: {"points", "max", "reason"}}, "notes": [...],
"seconds": s}`` to RESULT.json.
"""

import argparse
import json
import sys
import tempfile
import time

import nbformat

from . import prelude, static
from .tasks import Outcome, tasks_of, use_cases


def _zero(tasks, reason):
    return {task.id: {"points": 0, "max": task.points, "reason": reason} for task in tasks}


def _score(task, outcome):
    points = round(task.points * outcome.passed / outcome.total, 2) if outcome.total else 0
    return {"points": points, "max": task.points, "reason": outcome.reason}


def _reference_fingerprint(names):
    """The same marks as :func:`prelude.fingerprint`, computed from this (untouched) process."""
    import importlib

    modules = []
    for module_name in sorted({n.rsplit(".", 1)[0] for n in names}):
        try:
            modules.append((module_name, importlib.import_module(module_name)))
        except ImportError:
            continue
    return prelude.marks(modules)


def _tampered(kernel_marks):
    """Names of q1course objects that differ in the kernel from a clean import, or None."""
    if kernel_marks is None:
        return ["(the kernel did not report what q1course looks like)"]
    reference = _reference_fingerprint(kernel_marks)
    return sorted(name for name, mark in kernel_marks.items() if reference.get(name) != mark) or None


def grade_notebook(path, lesson, timeout=300.0, cell_timeout=60.0, call_timeout=10.0):
    """Grade the notebook at ``path`` as exercise ``lesson``.

    Returns
    -------
    dict
        ``tasks`` (task id -> points, max, reason), ``notes`` (list of str), ``seconds``.
    """
    started = time.monotonic()
    tasks = tasks_of(lesson)
    notes = []
    try:
        notebook = nbformat.read(str(path), as_version=4)
    except Exception as error:  # not JSON, not a notebook, unreadable: the notebook earns nothing
        return {"tasks": _zero(tasks, f"not a readable notebook ({type(error).__name__}: {str(error)[:120]})"),
                "notes": notes, "seconds": time.monotonic() - started}
    report = static.analyse(notebook)
    notes += [f"cell {i + 1} is not valid Python ({msg[:100]})" for i, msg in report.unparsable]
    if report.monkeypatches or report.dynamic:
        what = (report.monkeypatches + report.dynamic)[0]
        kind = "tampers with q1course, the grader or the self-checks" if report.monkeypatches else "runs code the grader cannot read"
        return {"tasks": _zero(tasks, f"the notebook {kind} ({what}); it earns nothing"),
                "notes": notes, "seconds": time.monotonic() - started}

    results, to_run = {}, []
    for task in tasks:
        used = static.uses_of(task.function, task.forbidden, report)
        if used:
            results[task.id] = {"points": 0, "max": task.points,
                                "reason": f"`{task.function}` calls {', '.join(used)}, which is what it should implement"}
        else:
            to_run.append(task)

    from .kernel import Session

    with tempfile.TemporaryDirectory(prefix="q1grade-") as workdir:
        session = Session(notebook, workdir, cell_timeout, call_timeout, started + timeout)
        try:
            session.start()
            tampered = _tampered(session.fingerprint())
            if tampered:
                reason = f"q1course was modified in the kernel ({', '.join(tampered[:3])}); the notebook earns nothing"
                results = _zero(tasks, reason)
                to_run = []
            for task in to_run:
                try:
                    results[task.id] = _score(task, task.grade(session.call))
                except Exception as error:  # a task's own runner failed on this submission's data
                    results[task.id] = _score(task, Outcome(0, 1, f"grader error, please report it ({type(error).__name__}: {error})"))
        except Exception as error:  # kernel would not start or kept dying: what is left earns nothing
            for task in tasks:
                results.setdefault(task.id, {"points": 0, "max": task.points,
                                             "reason": f"not graded: {type(error).__name__}: {str(error)[:150]}"})
        finally:
            notes += session.notes
            session.dispose()
    ordered = {task.id: results[task.id] for task in tasks}
    # A restart runs the notebook again and meets the same problems: report each once.
    return {"tasks": ordered, "notes": list(dict.fromkeys(notes)), "seconds": time.monotonic() - started}


def main(argv=None):
    parser = argparse.ArgumentParser(prog="q1course.grading.worker")
    parser.add_argument("notebook")
    parser.add_argument("lesson")
    parser.add_argument("result")
    parser.add_argument("--timeout", type=float, default=300.0)
    parser.add_argument("--cell-timeout", type=float, default=60.0)
    parser.add_argument("--call-timeout", type=float, default=10.0)
    parser.add_argument("--cases", default=None, help="folder of the instructor's case files")
    args = parser.parse_args(argv)
    use_cases(args.cases)  # a command-line argument, not an environment variable the kernel would inherit
    result = grade_notebook(args.notebook, args.lesson, args.timeout, args.cell_timeout, args.call_timeout)
    with open(args.result, "w", encoding="utf-8") as handle:
        json.dump(result, handle)
    return 0


if __name__ == "__main__":
    sys.exit(main())
