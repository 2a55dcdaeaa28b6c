"""Grade one submitted notebook (runs in its own process, so a crash costs one notebook only).

``python -m q1course.grading.worker NOTEBOOK LESSON RESULT.json [--folder DIR] [--edition DIR]
[--no-sandbox] --timeout S --cell-timeout S --call-timeout S [--cases DIR]`` writes ``{"tasks": {id:
{"points", "max", "reason"}}, "notes": [...], "seconds": s}`` to RESULT.json. The worker is
trusted: it holds the cases and computes the expected answers; the student's kernel runs in the
sandbox and sees only the inputs of the call in flight. RESULT.json is in a folder the sandbox
never mounts.
"""

import argparse
import json
import os
import resource
import stat
import sys
import tempfile
import time
from pathlib import Path

import nbformat

from . import sandbox, static
from .batch import NotAFile, read_submitted, real_folder, walk_submitted
from .tasks import tasks_of, use_cases

WORKER_MEMORY_BYTES = 4 << 30
"""Address space of the worker process (bytes)."""
MAX_FOLDER_BYTES = 50 << 20
"""A student's folder larger than this is not copied into the sandbox (the notebook still runs)."""


def _zero(tasks, reason):
    return {task.id: {"points": 0, "max": task.points, "reason": reason} for task in tasks}


def _score(task, outcome):
    points = round(task.points * outcome.passed / outcome.total, 2) if outcome.total else 0
    return {"points": points, "max": task.points, "reason": outcome.reason}


def _working_copy(folder, workdir, notes):
    """Copy the student's own folder (their data files) into the kernel's working directory.

    Only regular files under the real folder, read without following any link (the worker runs
    as the instructor, outside the sandbox): a link, FIFO or device in the folder is left out.
    """
    if folder is None or not real_folder(folder):
        return
    folder = Path(folder)
    files, total = [], 0
    for parent, names in walk_submitted(folder):
        for name in names:
            info = os.lstat(parent / name)
            if stat.S_ISREG(info.st_mode):
                files.append(parent / name)
                total += info.st_size
    if total > MAX_FOLDER_BYTES:
        notes.append(
            f"the submission's folder holds more than {MAX_FOLDER_BYTES >> 20} MB; "
            "it was not copied"
        )
        return
    for path in files:
        try:
            data = read_submitted(path, MAX_FOLDER_BYTES)
        except NotAFile:
            continue  # replaced by a link or a FIFO since it was listed
        target = Path(workdir) / path.relative_to(folder)
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(data)


def _read_notebook(path):
    """The submitted notebook, or a reason it is not one that quotes nothing of the file."""
    try:
        return nbformat.reads(read_submitted(path).decode("utf-8"), as_version=4), None
    except NotAFile as error:
        return None, f"not a readable notebook (it {error})"
    except UnicodeDecodeError:
        return None, "not a readable notebook (not UTF-8 text)"
    except Exception as error:  # not JSON, not a notebook: say which, never what the file holds
        return None, f"not a readable notebook ({type(error).__name__})"


def grade_notebook(
    path,
    lesson,
    timeout=300.0,
    cell_timeout=60.0,
    call_timeout=10.0,
    jail=True,
    edition=None,
    folder=None,
):
    """Grade the notebook at ``path`` as exercise ``lesson``.

    Parameters
    ----------
    jail : bool
        Run the kernel in the :mod:`.sandbox` (False: ``--no-sandbox``).
    edition : path, optional
        A student edition of q1course already built for ``lesson`` (else one is built here).
    folder : path, optional
        The student's folder, copied as the kernel's working directory.

    Returns
    -------
    dict
        ``tasks`` (task id -> points, max, reason), ``notes`` (list of str), ``seconds``.
    """
    started = time.monotonic()
    notes = []
    notebook, reason = _read_notebook(path)
    if notebook is None:  # not JSON, not a notebook, not a regular file: it earns nothing
        return {"tasks": _zero(tasks_of(lesson), reason), "notes": notes, "seconds": 0.0}

    from .kernel import KernelDidNotStart, Session

    with tempfile.TemporaryDirectory(prefix="q1grade-") as scratch:
        workdir = Path(scratch) / "work"
        workdir.mkdir()
        _working_copy(folder, workdir, notes)
        limits = None
        if jail:
            if edition is None:
                from .edition import build

                edition = build(lesson, Path(scratch) / "edition")
            limits = {
                "edition": str(edition),
                "limits": sandbox.Limits(cpu_seconds=int(timeout) + 30),
            }
        session = Session(notebook, workdir, cell_timeout, call_timeout, started + timeout, limits)
        results = {}
        try:
            session.launch()  # the kernel boots while the lint reads the code and the tasks load
            tasks = tasks_of(lesson)
            report = static.analyse(notebook, folder)
            notes += [f"cell {i + 1} is not valid Python ({m[:100]})" for i, m in report.unparsable]
            to_run = []
            for task in tasks:
                used = static.uses_of(task.function, task.forbidden, report)
                if used:
                    # name the student's own class when the graded function is given code around it
                    owners = static.classes_using(task.function, task.forbidden, report)
                    subject = ", ".join(f"`{n}`" for n in owners) or f"`{task.function}`"
                    reason = f"{subject} {'uses' if owners else 'calls'} {', '.join(used)}, "
                    reason += "which is what it should implement (a call through your own "
                    reason += "functions counts)"
                    results[task.id] = {"points": 0, "max": task.points, "reason": reason}
                else:
                    to_run.append(task)
            try:
                session.start()
            except KernelDidNotStart:
                raise
            except RuntimeError as error:  # the notebook kept killing its kernel: the rest earns 0
                for task in to_run:
                    reason = f"not graded: {str(error)[:150]}"
                    results[task.id] = {"points": 0, "max": task.points, "reason": reason}
                to_run = []
            for task in to_run:
                results[task.id] = _score(task, task.grade(session))
        except KernelDidNotStart as error:  # the machine's fault, not the notebook's: retry later
            return _failed(f"{error}", notes + session.notes, started)
        except Exception as error:  # the grader's own code failed on this submission: a bug
            return _failed(
                f"grader error, please report it ({type(error).__name__}: {error})",
                notes + session.notes,
                started,
            )
        finally:
            notes += session.notes
            session.dispose()
    ordered = {task.id: results[task.id] for task in tasks_of(lesson)}
    # A restart runs the notebook again and meets the same problems: report each once.
    return {
        "tasks": ordered,
        "notes": list(dict.fromkeys(notes)),
        "seconds": time.monotonic() - started,
    }


def _failed(reason, notes, started):
    """A result for a notebook that could not be graded: empty cells, retried by the next run."""
    return {
        "failed": f"not graded: {reason}",
        "notes": list(dict.fromkeys(notes)),
        "seconds": time.monotonic() - started,
    }


def main(argv=None):
    parser = argparse.ArgumentParser(prog="q1course.grading.worker")
    parser.add_argument("notebook")
    parser.add_argument("lesson")
    parser.add_argument("result")
    parser.add_argument("--timeout", type=float, default=300.0)
    parser.add_argument("--cell-timeout", type=float, default=60.0)
    parser.add_argument("--call-timeout", type=float, default=10.0)
    parser.add_argument("--cases", default=None, help="folder of the instructor's case files")
    parser.add_argument(
        "--edition", default=None, help="student edition of q1course built for LESSON"
    )
    parser.add_argument(
        "--folder", default=None, help="the student's folder (copied as the working directory)"
    )
    parser.add_argument("--no-sandbox", action="store_true")
    args = parser.parse_args(argv)
    # The worker reads what the kernel sends: whatever slips past the output budgets, it cannot
    # take more than this much memory (lesson 04's simulation peaks at 1.6 GB of address space).
    resource.setrlimit(resource.RLIMIT_AS, (WORKER_MEMORY_BYTES, WORKER_MEMORY_BYTES))
    use_cases(
        args.cases
    )  # a command-line argument, not an environment variable the kernel would inherit
    result = grade_notebook(
        args.notebook,
        args.lesson,
        args.timeout,
        args.cell_timeout,
        args.call_timeout,
        jail=not args.no_sandbox,
        edition=args.edition,
        folder=args.folder,
    )
    with open(args.result, "w", encoding="utf-8") as handle:
        json.dump(result, handle)
    return 0


if __name__ == "__main__":
    sys.exit(main())
